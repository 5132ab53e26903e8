"""Numbers from numbers, no integration: a design's estimates over its window and its
replicates, their standard errors and significance (``estimates``), the robust
objectives over scenarios (``objectives``), the ranking of a dataset's designs
(``best``, with ``table_rows``), and spectra of time series (``spectra``). May import:
pistonnes.errors, model, config, io (docs/architecture.md)."""
