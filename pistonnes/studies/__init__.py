"""Studies built on sweeps and the optimiser: the reproduction of the seed paper
(``reproduction``, ``pistonnes reproduce``), the robust-design study (``robust``,
``pistonnes robust-study``) and the Sobol sensitivity study (``sensitivity``,
``pistonnes analyze``). May import: every layer up to pistonnes.optimize and
pistonnes.service (docs/architecture.md)."""
