"""pistonnes: piston secondary motion with a pendulum nonlinear energy sink, integrated
for many designs at once on CPU or CUDA with Warp.

The public API is re-exported lazily, so that ``import pistonnes.io`` (configs,
Parquet, plots) does not load Warp.
"""

__version__ = "0.1.0"

_API = {
    "Config": ("pistonnes.config", "Config"),
    "load_config": ("pistonnes.io.config", "load_config"),
    "run_single": ("pistonnes.sweep.single", "run_single"),
    "build_drive": ("pistonnes.drive.tables", "build_drive"),
    "OperatingPoint": ("pistonnes.drive.tables", "OperatingPoint"),
    "Batch": ("pistonnes.sweep.runner", "Batch"),
    "integrate": ("pistonnes.sweep.runner", "integrate"),
}

__all__ = ["__version__", *_API]


def __getattr__(name):
    if name in _API:
        import importlib

        module, attr = _API[name]
        return getattr(importlib.import_module(module), attr)
    raise AttributeError(f"module 'pistonnes' has no attribute {name!r}")
