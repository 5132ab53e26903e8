"""One batch of designs on one device: the arrays and the launches (``runner``: Batch,
integrate, Workspace), how a batch's engine cycles are launched (``launch_plan``, with
the conveyor), each design's least warm-up (``warmup``), the replicates' starts
(``starts``), which device and kernel tuning (``devices``, ``kernel_tuning``), the host's
cores and worker processes (``host``), one design's run with its traces (``single``,
``pistonnes run``), and what every run's files record of how they were made
(``provenance``). May import: pistonnes.errors, model, config, io,
analysis, drive, kernels (docs/architecture.md)."""
