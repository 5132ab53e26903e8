"""A sweep: its grid of designs (``grid``), the batches and chunks it is cut into
(``batches``, ``chunk_runs``, ``chunk_integrator``), where chunks run (``executors``:
local threads, processes, Ray), the run and its dataset (``scan``: run_sweep), the
tables of designs and replicates (``tables``), the progress it reports (``progress``)
and the re-evaluation of its winners on fresh starts (``reevaluate``). May import:
every layer up to pistonnes.solver (docs/architecture.md)."""
