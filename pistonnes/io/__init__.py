"""File formats only: Parquet tables with units and provenance (``parquet``), a sweep's
dataset and manifest (``dataset``, ``manifest``), TOML configs read into the plain dicts
that pistonnes.config validates (``config``, ``default_file``), time traces
(``traces``), atomic writes (``atomic``) and the results folder's lock (``pid_lock``).
No physics, no figures. May import: pistonnes.errors, model, config
(docs/architecture.md)."""
