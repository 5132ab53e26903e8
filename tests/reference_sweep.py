"""The reference sweep (tests/data/reference_sweep.toml) on the CPU and a SHA-256 of its
numbers, for tests/test_reference_sweep.py; run as a script, it prints the digests and,
with ``--write``, records them in tests/data/reference_sweep.sha256.

    python tests/reference_sweep.py            # this checkout's digests against the committed ones
    python tests/reference_sweep.py --write    # record them (a result meant to change)

The digest is of numbers, not of Parquet bytes (which hold timestamps and versions): for
the designs' files and the baselines' file, the rows in design_id (op_id) order and the
columns the kernels compute, each metric's mean, _std and _se and the run's own columns
(RUN_COLUMNS), in name order, each as its name, its kind and its values' bytes
(little-endian float64 with one NaN pattern, int64, bool, UTF-8 text) with its nulls.
The columns derived from those (dV_*, base_*: pistonnes.analysis.estimates) and any column added
later are left out, so that the digest changes when what the kernels compute changes.
"""

from __future__ import annotations

import argparse
import hashlib
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "tests" / "data" / "reference_sweep.toml"
DIGESTS = ROOT / "tests" / "data" / "reference_sweep.sha256"
PRECISIONS = ("float64", "float32")
RUN_COLUMNS = (
    "bore_margin",
    "stationary",
    "warmup_used",
    "cycles",
    "iterations_per_step",
    "maxiter_steps",
    "bracketed_steps",
    "status",
)


def run(precision: str, out: Path) -> Path:
    """The reference sweep in ``precision`` on the CPU, one worker, into ``out``."""
    import pistonnes
    from pistonnes.io.config import load_config

    cfg = load_config(CONFIG).replace(**{"solver.precision": precision})
    pistonnes.run_sweep(cfg, out, device="cpu", workers=1)
    return out


def digest(folder: Path) -> str:
    """SHA-256 of a sweep folder's numbers (the module docstring says which)."""
    import pyarrow.dataset as ds

    h = hashlib.sha256()
    for name, source, key in (
        ("designs", folder / "designs", "design_id"),
        ("baselines", folder / "baselines.parquet", "op_id"),
    ):
        table = ds.dataset(source, format="parquet").to_table().sort_by(key)
        h.update(f"{name} {table.num_rows}\n".encode())
        for column in [key, *sorted(c for c in table.column_names if _computed(c))]:
            h.update(_column_bytes(column, table.column(column).combine_chunks()))
    return h.hexdigest()


def committed() -> dict[str, str]:
    """The digests of DIGESTS, by precision."""
    lines = DIGESTS.read_text().splitlines()
    return {precision: value for value, precision in (line.split() for line in lines if line.strip())}


def _computed(column: str) -> bool:
    from pistonnes.model.layout import METRIC_NAMES

    base = column.removesuffix("_std").removesuffix("_se")
    return base in METRIC_NAMES or column in RUN_COLUMNS


def _column_bytes(name: str, values) -> bytes:
    import pyarrow as pa
    import pyarrow.compute as pc

    kind = values.type
    nulls = np.asarray(values.is_null(), dtype=np.uint8).tobytes()
    if pa.types.is_floating(kind):
        a = pc.fill_null(values, 0.0).to_numpy().astype("<f8")
        a[np.isnan(a)] = np.nan  # one NaN bit pattern
        tag, data = "float", a.tobytes()
    elif pa.types.is_integer(kind):
        tag, data = "int", pc.fill_null(values, 0).to_numpy().astype("<i8").tobytes()
    elif pa.types.is_boolean(kind):
        tag, data = "bool", pc.fill_null(values, False).to_numpy(zero_copy_only=False).astype(np.uint8).tobytes()
    elif pa.types.is_string(kind) or pa.types.is_large_string(kind):
        tag, data = "text", "\0".join(pc.fill_null(values, "").to_pylist()).encode()
    else:
        raise TypeError(f"column {name}: {kind} has no canonical bytes here")
    return f"{name} {tag} {len(values)}\n".encode() + nulls + data


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", action="store_true", help=f"record the digests in {DIGESTS.relative_to(ROOT)}")
    args = ap.parse_args(argv)
    from pistonnes.kernels.cpu_target import cpu_target
    from pistonnes.solver.devices import init_warp

    init_warp("cpu")  # before the target is chosen: LLVM's reading of the CPU, on any OS
    target = cpu_target()
    if target.fallback and args.write:
        raise SystemExit(f"this host compiles for {target.name} ({target.reason}): the reference is x86-64-v3's bits")
    old = committed() if DIGESTS.exists() else {}
    new = {}
    with tempfile.TemporaryDirectory(prefix="pistonnes-reference-") as work:
        for precision in PRECISIONS:
            new[precision] = digest(run(precision, Path(work) / precision))
            same = "committed" if old.get(precision) == new[precision] else f"committed: {old.get(precision)}"
            print(f"{new[precision]}  {precision}  ({same})")
    if args.write:
        DIGESTS.write_text("".join(f"{new[p]}  {p}\n" for p in PRECISIONS))
        print(f"wrote {DIGESTS.relative_to(ROOT)}")
    return 0 if args.write or new == old else 1


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    sys.exit(main())
