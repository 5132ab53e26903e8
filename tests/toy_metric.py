"""A toy metric defined in one place, followed to the Parquet tables, the maps and
``pistonnes best``: run as a script by tests/test_metric_registry.py, in a process of its
own (the table is read once, when the layout is imported).

    python tests/toy_metric.py OUT

registers two derived metrics in the metrics table (pistonnes.model.metrics.register),
and nowhere else, then runs a sweep of four designs of two evaluation cycles on the CPU
with ``[plots] metrics`` asking for a map of the first, ``pistonnes best`` ranking by it,
and prints one JSON line: the exit statuses, what best picked and the map's text.
"""

from __future__ import annotations

import contextlib
import io
import json
import sys
from pathlib import Path

import pandas as pd

from pistonnes.model.metrics import MAX, SUM, Metric, register

SEVERITY_MAX = Metric(
    "severity_max",
    "m/s^2",
    "the larger of the two skirt ends' severities, cycle by cycle",
    MAX,
    words="larger severity of the skirt ends",
    symbol="S_max",
    shown_unit="m/s²",
    improved=True,
    derived_from=("severity_top", "severity_bottom"),
)
IMPACTS_BOTH = Metric(
    "impacts_both",
    "1/cycle",
    "impacts at either skirt end, cycle by cycle",
    SUM,
    words="impacts at both skirt ends",
    shown_unit="1/cycle",
    improved=True,
    derived_from=("impacts_top", "impacts_bottom"),
)
CONFIG = """
[solver]
warmup_cycles = 1
max_warmup_cycles = 1
eval_cycles = 2
replicates = 2

[sweep]
speed_rpm = [3000.0]
k_t = [65.0, 110.0]
c_t = [0.01, 0.02]
mass_ratio = [0.125]

[plots]
maps = [["k_t", "c_t"]]
metrics = ["severity_max"]
"""


def main(out: Path) -> dict:
    register(SEVERITY_MAX)
    register(IMPACTS_BOTH)
    from pistonnes.analysis.best import best_from_folder
    from pistonnes.cli.main import main as cli
    from pistonnes.io.dataset import finished_metadata
    from pistonnes.plots.sweep import figure, map_tasks

    config = out.parent / "toy.toml"
    config.write_text(CONFIG)
    sweep = cli(["sweep", str(config), "--out", str(out), "--device", "cpu", "--workers", "1", "--quiet"])
    text = io.StringIO()
    with contextlib.redirect_stdout(text):
        best = cli(["best", str(out), "--metric", "severity_max", "--no-reevaluate"])
    picked = best_from_folder(out, metric="severity_max")
    robust = picked.robust.iloc[0]
    designs = pd.read_parquet(out / "designs")
    meta = finished_metadata(out)
    tasks, _ = map_tasks(designs, meta["config"], meta["axes"], meta["units"], out / "redrawn")
    fig = figure(tasks[0])
    words = [t.get_text() for t in fig.findobj(lambda a: hasattr(a, "get_text"))]
    return {
        "sweep": sweep,
        "best": best,
        "best_text": text.getvalue(),
        "robust": {"k_t": float(robust["k_t"]), "c_t": float(robust["c_t"]), "dV": float(robust["dV"])},
        "map_metrics": list(tasks[0].metrics),
        "map_text": " ".join(words),
        "maps": sorted(p.name for p in (out / "plots").glob("*.png")),
    }


if __name__ == "__main__":
    print(json.dumps(main(Path(sys.argv[1]))))
