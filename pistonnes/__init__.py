"""pistonnes: piston secondary motion with a pendulum nonlinear energy sink, integrated
for many designs at once on CPU or CUDA with Warp.

From Python (README, "From Python"):

    cfg = pistonnes.load_config("configs/smoke.toml")   # a path, TOML text or a dict
    result = pistonnes.run_sweep(cfg, "results/smoke", progress=print, cancel=event)
    df = pistonnes.read_sweep("results/smoke")          # units in df.attrs["units"]

The public API is re-exported lazily, so that ``import pistonnes`` (and
``pistonnes.io``: configs, Parquet, plots) does not load Warp until a run needs it.
Errors are the typed exceptions of ``pistonnes.errors``, also exported here. At import
time this module imports nothing of the package (layer 0 of docs/architecture.md).
"""

__version__ = "0.1.0"

_API = {
    "Config": ("pistonnes.config", "Config"),
    "load_config": ("pistonnes.io.config", "load_config"),
    "run_sweep": ("pistonnes.sweep.scan", "run_sweep"),
    "SweepResult": ("pistonnes.sweep.scan", "SweepResult"),
    "SweepProgress": ("pistonnes.sweep.progress", "SweepProgress"),
    "read_sweep": ("pistonnes.io.dataset", "read_sweep"),
    "PartialSweepWarning": ("pistonnes.io.dataset", "PartialSweepWarning"),
    "run_single": ("pistonnes.solver.single", "run_single"),
    "Executor": ("pistonnes.sweep.executors", "Executor"),
    "Job": ("pistonnes.sweep.executors", "Job"),
    "executor_names": ("pistonnes.sweep.executors", "executor_names"),
    "Tuning": ("pistonnes.kernels.tuning", "Tuning"),
    "build_drive": ("pistonnes.drive.tables", "build_drive"),
    "OperatingPoint": ("pistonnes.drive.tables", "OperatingPoint"),
    "Batch": ("pistonnes.solver.runner", "Batch"),
    "integrate": ("pistonnes.solver.runner", "integrate"),
}
_ERRORS = (
    "PistonnesError",
    "ConfigError",
    "TuningError",
    "DeviceError",
    "ExecutorError",
    "OutputError",
    "FolderBusy",
    "ForeignResults",
    "ConfigMismatch",
    "DeviceKindMismatch",
    "ChunkSizeMismatch",
    "UnfinishedSweep",
    "WriteFailed",
    "NotASweep",
    "SweepUnfinished",
    "SweepCancelled",
    "WorkersLost",
)
_API.update({name: ("pistonnes.errors", name) for name in _ERRORS})

__all__ = ["__version__", *_API]


def __getattr__(name):
    if name in _API:
        import importlib

        module, attr = _API[name]
        return getattr(importlib.import_module(module), attr)
    raise AttributeError(f"module 'pistonnes' has no attribute {name!r}")


def __dir__():
    return sorted(__all__)
