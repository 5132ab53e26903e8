"""Every figure pistonnes draws: a sweep's maps (``sweep``, ``map_figure``,
``map_panels``), one design's run (``run``), the reproduction report (``report``), the
optimiser (``optimize``), the robust study (``robust``) and the sensitivity study
(``sensitivity``); and the pool of processes that draws them (``drawing_pool``).
matplotlib only here. May import: every layer up to pistonnes.sweep
(docs/architecture.md)."""
