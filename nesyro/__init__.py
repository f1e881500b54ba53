"""nesyro: reliable code-as-policies for embodied task planning (NeSyRo)."""

__version__ = "0.1.0"
