"""Robust absorber design: ``pistonnes optimize`` (CMA-ES or NSGA-II over scenarios,
pistonnes.optimize.run) and its ``[optimize]`` section (pistonnes.optimize.spec)."""
