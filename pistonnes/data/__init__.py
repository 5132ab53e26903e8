"""Package data: the embedded default sweep (``default_sweep.toml``) that ``pistonnes
sweep`` runs without a config. No code; imports nothing (docs/architecture.md, layer 0)."""
