"""One table of metrics (pistonnes/model/metrics.py) and every list derived from it: the
layout's columns, what the kernel records for each cycle, the stationarity check's and
the counts' columns, the improvements, the maps' and best's criteria, the robust
objectives' metrics, the Parquet units, the display names; the independent references
(tests/reference) and the peers name the same columns; and a toy metric written in the
table alone reaches the Parquet tables, the maps and ``pistonnes best``."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
import warp as wp

from pistonnes.model import metrics as registry
from pistonnes.model.layout import BASELINE, EXCURSION, ONE_PENDULUM, PISTON_METRICS, pendulums
from pistonnes.model.metrics import COUNT, MAX, PISTON, SUM, Metric, criteria, is_count, owned_by, piston_metrics

from .reference import metrics_numpy, series_numpy

ROOT = Path(__file__).resolve().parents[1]


def test_the_layout_and_the_lists_of_metrics_are_the_tables():
    from benchmarks.peers.common import METRIC_NAMES as PEER_METRICS
    from pistonnes.analysis import best, estimates, objectives
    from pistonnes.config import plots
    from pistonnes.io.parquet import UNITS
    from pistonnes.kernels import series
    from pistonnes.model.display import PER_PENDULUM, display

    table = registry.table()
    assert PISTON_METRICS == tuple((m.name, m.unit) for m in table if m.owner == PISTON)
    assert ONE_PENDULUM.metrics == tuple((m.name, m.unit) for m in table)  # the piston's first: table order
    assert ONE_PENDULUM.kind.metrics == tuple((m.name, m.unit) for m in owned_by("pendulum"))
    assert pendulums(2).metric_names[-2:] == ("gamma_peak_2", "rel_angle_peak_2")

    named = criteria()
    assert named == ("severity_top", "severity_bottom", "impacts_top", "impacts_bottom", "energy")
    assert estimates.IMPROVED == plots.CRITERIA == best.CRITERIA == named
    assert estimates.PENDULUM_ONLY == ("gamma_peak", "rel_angle_peak")
    assert objectives.METRICS == (
        *(f"dV_{m}" for m in named),
        *named,
        *(m.name for m in piston_metrics() if m.lower_is_better and not m.improved),
    )
    assert series.DETECT_PISTON == tuple(m.name for m in piston_metrics() if m.watched)
    assert series.COUNT_METRICS == ("impacts_top", "impacts_bottom", "contacts_top", "contacts_bottom")
    assert series.collapsing(ONE_PENDULUM) == tuple(ONE_PENDULUM.series_column(m.name) for m in owned_by("pendulum"))
    assert PEER_METRICS == (*ONE_PENDULUM.metric_names, "bore_min")

    for m in table:
        for suffix in ("", "_std", "_se", "_sd_starts"):
            assert UNITS[m.name + suffix] == m.unit, m.name
        shown = display(m.name)
        assert (shown.name, shown.symbol, shown.unit, shown.scale) == (m.words, m.symbol, m.shown_unit, m.scale)
        assert (m.name in PER_PENDULUM) == (m.owner != PISTON)
    for name in named:
        assert UNITS[f"dV_{name}"] == UNITS[f"dV_{name}_se"] == "%" and UNITS[f"dV_{name}_significant"] == "1"
    improvements = {k for k in UNITS if k.startswith("dV_") and not k.endswith(("_se", "_significant"))}
    assert improvements == {f"dV_{name}" for name in named}


def test_the_references_name_the_tables_columns():
    """tests/reference stays independent of pistonnes (it is what the kernels are checked
    against), so its column lists are written there by hand: they must be the table's."""
    from pistonnes.kernels import series

    assert series_numpy.DETECT == series.detected(ONE_PENDULUM)
    assert series_numpy.COLLAPSE == series.collapsing(ONE_PENDULUM)
    assert series_numpy.COUNTS == series.counts(ONE_PENDULUM)
    assert series_numpy.N_METRICS == ONE_PENDULUM.n_metrics
    steps = 4
    history = {k: np.zeros(steps) for k in ("gamma", "e_t_d", "e_b_d", "e_t_dd", "e_b_dd", "W_t", "W_b")}
    history["e_t"] = history["e_b"] = np.array([0.0, 2e-5, 0.0, -2e-5])  # two onsets at each end, one impact
    geometry = dict(L=0.04, a=0.02, L_t=0.05, C_p=0.0, bore=0.08)
    computed = metrics_numpy.per_cycle_metrics(history, [0, steps], 1e-5, 0.3, 1e-6, geometry)
    assert set(computed) == {*ONE_PENDULUM.metric_names, "bore_margin"}


def test_a_count_is_a_count_or_a_sum_of_counts():
    assert [m.name for m in piston_metrics() if is_count(m)] == [
        "impacts_top",
        "impacts_bottom",
        "contacts_top",
        "contacts_bottom",
    ]
    both = Metric("both", "1/cycle", "", SUM, words="w", derived_from=("impacts_top", "contacts_top"))
    larger = Metric("larger", "1/cycle", "", MAX, words="w", derived_from=("impacts_top", "contacts_top"))
    assert is_count(both) and not is_count(larger)


@pytest.mark.parametrize(
    "entry, message",
    [
        (Metric("energy", "J", "", SUM, words="w"), "expected a new identifier"),
        (Metric("toy", "J", "", "mean", words="w"), "accumulation 'mean'"),
        (Metric("toy", "J", "", SUM, words="w", improved=True, lower_is_better=False), "needs lower_is_better"),
        (Metric("toy", "J", "", SUM, words="w", spread_watched=True), "spread_watched needs watched"),
        (Metric("toy", "J", "", COUNT, words="w", derived_from=("energy",)), "the sum or the maximum"),
        (Metric("toy", "J", "", SUM, words="w", derived_from=("nothing",)), "derived from 'nothing'"),
        (Metric("toy", "rad", "", MAX, words="w", owner="pendulum", derived_from=("gamma_peak",)), "the piston's"),
        (Metric("toy", "rad", "", MAX, words="w", derived_from=("gamma_peak",)), "an accumulated metric of piston"),
    ],
)
def test_the_table_refuses_an_entry_that_contradicts_it(entry, message):
    with pytest.raises(ValueError, match=message):
        registry.check((*registry.table(), entry))


def test_a_metric_registered_after_the_layout_was_read_is_refused():
    with pytest.raises(RuntimeError, match="before pistonnes.model.layout is imported"):
        registry.register(Metric("toy", "J", "", SUM, words="w"))
    assert "toy" not in [m.name for m in registry.table()]


def test_the_model_docs_define_every_metric():
    text = (ROOT / "docs" / "model.md").read_text()
    table = text.split("## What is measured")[1].split("**Warm-up until stationary**")[0]
    for m in registry.table():
        assert f"`{m.name}`" in table, m.name


def _recorded_row(model):
    """The series row record_cycle writes for a Cycle whose every value differs (the
    accumulated metrics 1, 2, ... in table order, the absorbers' peaks 100 + ...), every
    other row left at -1."""
    from pistonnes.kernels.metrics import accumulated
    from pistonnes.kernels.metrics import build as build_metrics

    real = wp.float64
    built = build_metrics(real, model)
    Cycle, record_cycle = built.Cycle, built.record_cycle

    @wp.kernel(module="unique", enable_backward=False)
    def record(series: wp.array3d(dtype=wp.float32), cycles: wp.array(dtype=Cycle)):
        record_cycle(series, 0, 1, cycles[0])

    cycle = Cycle()
    wanted = {}
    for j, m in enumerate(accumulated(), start=1):
        setattr(cycle, m.name, j if m.accumulation == COUNT else float(j))
        wanted[m.name] = float(j)
    peaks = wp.types.vector(model.slots, wp.float32)
    gamma = [100.0 + j for j in range(model.slots)]
    relative = [200.0 + j for j in range(model.slots)]
    cycle.absorber.gamma_peak = peaks(*gamma)
    cycle.absorber.rel_angle_peak = peaks(*relative)
    cycle.absorber.excursion = 300.0
    for j in range(1, model.slots + 1):
        wanted[model.column("gamma_peak", j)] = gamma[j - 1]
        wanted[model.column("rel_angle_peak", j)] = relative[j - 1]
    wanted[EXCURSION] = 300.0
    series = wp.array(np.full((1, 3, model.n_series), -1.0, dtype=np.float32), device="cpu")
    wp.launch(record, dim=1, inputs=[series, wp.array([cycle], dtype=Cycle, device="cpu")], device="cpu")
    out = series.numpy()[0]
    assert (out[[0, 2]] == -1).all(), "only cycle 1's row is written"
    return out[1], wanted


@pytest.mark.parametrize("model", [BASELINE, ONE_PENDULUM, pendulums(2)], ids=["2dof", "3dof", "4dof"])
def test_the_kernel_records_exactly_the_tables_metrics_in_the_tables_order(model):
    """The Cycle struct holds the table's accumulated metrics, in order, each in its
    accumulation's type (checked when it is built); record_cycle writes each one, and
    each absorber's, at the table's series column, and no column is left unwritten."""
    from pistonnes.kernels.metrics import FIELD_TYPES, accumulated
    from pistonnes.kernels.metrics import structs as metric_structs

    Cycle = metric_structs(wp.float64, model.shape).Cycle
    fields = [(name, var.type) for name, var in Cycle.vars.items()]
    assert fields[:-1] == [(m.name, FIELD_TYPES[m.accumulation]) for m in accumulated()]
    assert fields[-1][0] == "absorber"
    row, wanted = _recorded_row(model.shape)
    got = {name: float(row[model.shape.series_column(name)]) for name in model.shape.series}
    assert got == wanted
    assert model.shape.series[: len(PISTON_METRICS)] == tuple(m.name for m in piston_metrics())


def test_a_table_entry_without_its_kernel_code_is_refused_when_the_kernel_is_built():
    from pistonnes.kernels.metrics import check_cycle_fields

    @wp.struct
    class Cycle:
        severity_top: wp.float32
        energy: wp.float32  # a sum is held in float64

    with pytest.raises(RuntimeError, match="asks for severity_top: float32, severity_bottom: float32"):
        check_cycle_fields(Cycle)


def test_a_toy_metric_written_in_the_table_alone_reaches_parquet_the_maps_and_best(tmp_path):
    """tests/toy_metric.py registers two derived metrics in the table (the larger of the
    two severities, cycle by cycle, and the impacts at both ends) and nothing else, and
    runs a sweep of 4 designs: the kernel writes them to the series, the stationarity
    statistics hold them (a count's standard error floor for the impacts), the Parquet
    tables have their columns with their units, [plots] asks for a map of one, and
    ``pistonnes best`` ranks by it."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    run = subprocess.run(
        [sys.executable, str(ROOT / "tests" / "toy_metric.py"), str(tmp_path / "out")],
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
        cwd=tmp_path,
    )
    assert run.returncode == 0, run.stderr[-3000:]
    answer = json.loads(run.stdout.splitlines()[-1])
    assert answer["sweep"] == 0 and answer["best"] == 0

    out = tmp_path / "out"
    designs = pd.read_parquet(out / "designs")
    schema = pq.read_schema(sorted((out / "designs").glob("*.parquet"))[0])
    units = json.loads(schema.metadata[b"pistonnes.units"])
    for name, unit in (("severity_max", "m/s^2"), ("impacts_both", "1/cycle")):
        for column, want in ((name, unit), (f"{name}_se", unit), (f"dV_{name}", "%"), (f"base_{name}", unit)):
            assert schema.field(column).metadata[b"unit"].decode() == want == units[column], column
    columns = list(designs.columns)
    assert columns.index("severity_max") == columns.index("force_peak_sd_starts") + 1  # the table's order
    assert (designs["status"] == "ok").all()
    np.testing.assert_allclose(designs["impacts_both"], designs["impacts_top"] + designs["impacts_bottom"], rtol=1e-12)
    replicates = pd.read_parquet(out / "replicates")
    assert (replicates["impacts_both_se"] > 0).all(), "a count's standard error never falls to zero"
    larger = np.maximum(designs["severity_top"], designs["severity_bottom"])
    assert (designs["severity_max"] >= larger * (1 - 1e-6)).all()
    assert (designs["severity_max"] <= designs["severity_top"] + designs["severity_bottom"]).all()
    baselines = pd.read_parquet(out / "baselines.parquet")
    assert np.isfinite(baselines["severity_max"]).all() and "dV_severity_max" not in baselines

    assert answer["maps"] == ["map_k_t-c_t_at_speed_rpm-3000_mass_ratio-0.12.png"]
    assert answer["map_metrics"] == ["severity_max"]
    assert "larger severity of the skirt ends" in answer["map_text"]
    assert "best designs for larger severity of the skirt ends" in answer["best_text"]
    best = designs.loc[designs["dV_severity_max"].idxmax()]  # one operating point: the robust design is the best
    assert answer["robust"] == {"k_t": best["k_t"], "c_t": best["c_t"], "dV": best["dV_severity_max"]}
