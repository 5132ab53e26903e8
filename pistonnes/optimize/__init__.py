"""Robust absorber design: ``pistonnes optimize`` (CMA-ES or NSGA-II over scenarios,
pistonnes.optimize.run) and its ``[optimize]`` section (pistonnes.optimize.spec), and the evaluator of its candidates on the sweep's
chunks (pistonnes.optimize.evaluate). May import: every layer up to pistonnes.plots
(docs/architecture.md)."""
