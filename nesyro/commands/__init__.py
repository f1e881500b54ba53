"""The command line's commands, one module each; :mod:`nesyro.cli` names them. The top layer:
nothing in the package imports these modules but the CLI."""
