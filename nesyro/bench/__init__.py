"""Benchmark sweeps: the episode grid (:mod:`.suite`), SQLite results (:mod:`.store`),
executors with resume (:mod:`.runner`), paper-style tables and plots (:mod:`.report`) and the
``bench``/``report`` command functions (:mod:`.commands`). Submodules import lazily, so
``import nesyro.bench`` stays cheap."""
