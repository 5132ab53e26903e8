"""How the kernel is built and launched (kernels.Tuning) changes its speed, not what it
computes; the predictor's order ([solver] predictor) changes the corrector's work, not
the statistics; and the corrector's way out of a stalled step."""

import dataclasses

import numpy as np
import pytest

from pistonnes.kernels import Tuning
from pistonnes.kernels.corrector import MAX_PREDICTOR, predictor_weights
from pistonnes.model.layout import MEAN, ONE_PENDULUM, S_BRACKETED, S_MAXITER_STEPS, S_STEPS, P, stat_column
from pistonnes.solver.runner import Batch, integrate

from .helpers import engine_drive, params_array, params_dict, replicate_z, replicated, solver


def random_absorbers(n: int, seed: int) -> np.ndarray:
    """Absorber designs around the defaults (k_t 20-110 N m/rad^3, c_t 0.005-0.03 N m s/rad,
    mass ratio 0.08-0.15, L_t 0.045-0.055 m)."""
    rng = np.random.default_rng(seed)
    params = np.repeat(params_array(params_dict()), n, axis=0)
    params[:, P["k_t"]] = rng.uniform(20.0, 110.0, n)
    params[:, P["c_t"]] = rng.uniform(0.005, 0.03, n)
    params[:, P["mass_ratio"]] = rng.uniform(0.08, 0.15, n)
    params[:, P["L_t"]] = rng.uniform(0.045, 0.055, n)
    return params


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_taking_a_step_by_selects_computes_what_the_accept_branch_computes(precision):
    """Tuning.accept = "select" takes an accepted step by selects instead of a branch: the
    state, the counters and the cycle's metrics it keeps are those of the branch, bit for
    bit, with the compiler flags of each precision (float64 contracts a * b + c into
    fused multiply-adds, which fall the same in both code shapes). Three engine cycles of
    24 random designs: warm-up and evaluation cycles, contact onsets and impacts, the carry
    between launches; and the recorded time histories."""
    params = random_absorbers(24, seed=5)
    s = solver(precision=precision, warmup_cycles=1, eval_cycles=2)
    batch = Batch(params, np.zeros(len(params), dtype=np.int64), (engine_drive(n_cycles=3),))
    branch = integrate(batch, s, ONE_PENDULUM, "cpu", tuning=Tuning(accept="branch"))
    select = integrate(batch, s, ONE_PENDULUM, "cpu", tuning=Tuning(accept="select"))
    assert np.all(branch.flags == 0) and np.all(branch.stats[:, stat_column("contacts_top", MEAN)] > 0), (
        "designs that finish and touch the walls"
    )
    np.testing.assert_array_equal(select.stats, branch.stats)
    np.testing.assert_array_equal(select.flags, branch.flags)
    # and the recorded histories (pistonnes run), every 5th step of 3 designs
    few = Batch(params[:3], np.zeros(3, dtype=np.int64), (engine_drive(n_cycles=1),))
    one = solver(precision=precision, warmup_cycles=0, eval_cycles=1)
    h_branch = integrate(few, one, ONE_PENDULUM, "cpu", record_stride=5, tuning=Tuning(accept="branch")).history
    h_select = integrate(few, one, ONE_PENDULUM, "cpu", record_stride=5, tuning=Tuning(accept="select")).history
    assert np.isfinite(h_branch).all()
    np.testing.assert_array_equal(h_select, h_branch)


@pytest.mark.parametrize(
    ("device", "plan"),
    [
        ("cpu", dict(slices=4)),
        ("cpu", dict(in_flight=5)),
        pytest.param("cuda:0", dict(slices=3, streams=2), marks=pytest.mark.cuda),
        pytest.param("cuda:0", dict(slices=3, streams=2, in_flight=9000), marks=pytest.mark.cuda),
    ],
)
def test_a_cycle_cut_into_slices_and_streams_computes_what_one_launch_computes(device, plan):
    """Integrating each engine cycle in several launches (the cycle's metrics so far and
    the state in the carry), over designs split between CUDA streams, or with fewer designs
    in flight than the batch holds (Tuning.in_flight: the others start when places free
    up), is a launch plan: every design's statistics and flags are those of one launch
    per cycle, bit for bit.
    Three cycles (one warm-up) of 24 random designs; on a GPU 32,775 of them, so that each
    stream holds more than its minimum of designs."""
    from pistonnes.solver.runner import MIN_STREAM_DESIGNS

    n = 24 if device == "cpu" else 2 * MIN_STREAM_DESIGNS + 7
    params = random_absorbers(n, seed=6)
    s = solver(warmup_cycles=1, eval_cycles=2)
    batch = Batch(params, np.zeros(n, dtype=np.int64), (engine_drive(n_cycles=3),))
    whole = integrate(batch, s, ONE_PENDULUM, device, tuning=Tuning(slices=1, streams=1))
    cut = integrate(batch, s, ONE_PENDULUM, device, tuning=Tuning(**plan))
    assert np.all(whole.flags == 0) and np.all(whole.stats[:, S_STEPS] > 0)
    np.testing.assert_array_equal(cut.stats, whole.stats)
    np.testing.assert_array_equal(cut.flags, whole.flags)


def test_the_conveyor_starts_the_longest_warm_ups_first_and_computes_the_same_bits():
    """With 4 of 16 designs in flight (Tuning.in_flight), the designs with the longest
    least warm-up (4 decay times of their pendulums, 1-6 cycles at 3500 rpm) start first,
    each place a finished design frees goes to a waiting one, and a late design runs its
    own cycles from its own start (the drive of its own cycle 0 on): every design's
    statistics, warm-up and flags are those of all 16 in flight at once, bit for bit."""
    from pistonnes.config import Config
    from pistonnes.solver.runner import Workspace
    from pistonnes.solver.warmup import cycle_seconds, least_warmup

    n = 16
    params = random_absorbers(n, seed=9)
    s = solver(warmup_cycles=1, eval_cycles=2, warmup_decay_times=4.0, max_warmup_cycles=14, settle_budget_cycles=3)
    drive = engine_drive(Config().replace(**{"speed.speed_rpm": 3500.0}), n_cycles=14)
    batch = Batch(params, np.zeros(n, dtype=np.int64), (drive,))
    least = least_warmup(params, cycle_seconds(batch.drives, batch.op_index), ONE_PENDULUM, s, 14)
    assert len(set(least)) >= 3, least
    together = integrate(batch, s, ONE_PENDULUM, "cpu", tuning=Tuning(in_flight=0))
    ws = Workspace(n, "cpu", s.precision, 14)
    conveyed = integrate(batch, s, ONE_PENDULUM, "cpu", tuning=Tuning(in_flight=4), workspace=ws)
    assert np.all(together.flags == 0) and np.all(together.stats[:, S_STEPS] > 0)
    np.testing.assert_array_equal(conveyed.stats, together.stats)
    np.testing.assert_array_equal(conveyed.flags, together.flags)
    begin = ws.begin.numpy()[:n]
    first = np.flatnonzero(begin == 0)
    assert len(first) == 4 and begin.max() > 0, begin
    assert least[first].min() >= np.sort(least)[-4], (least[first], np.sort(least))


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("accept=maybe", "kernel tuning 'accept=maybe': expected accept one of branch, select"),
        ("block_dim=big", "kernel tuning 'block_dim=big': expected an integer or none"),
        ("slices=0", "kernel tuning slices=0: expected an integer >= 1"),
        ("in_flight=-1", "kernel tuning in_flight=-1: expected an integer >= 0"),
        ("smem_spilling=maybe", "kernel tuning 'smem_spilling=maybe': expected smem_spilling true or false"),
        ("predictor=4", "kernel tuning 'predictor=4': expected key=value with key one of"),
        ("warps=4", "kernel tuning 'warps=4': expected key=value with key one of"),
    ],
)
def test_a_bad_tuning_spec_is_a_one_line_error_naming_the_item(spec, message):
    with pytest.raises(ValueError) as err:
        Tuning.from_spec(spec)
    assert str(err.value).startswith(message) and "\n" not in str(err.value)


@pytest.mark.parametrize("order", range(1, MAX_PREDICTOR + 1))
def test_the_predictor_of_order_p_extrapolates_polynomials_of_degree_p_exactly(order):
    """sum_j w_j f(-j) = f(1) for every polynomial f of degree <= order (here (t + 3)^k,
    whose values are exact integers), and not for degree order + 1: the predictor is the
    polynomial through the last order + 1 accelerations, taken one step on."""
    w = predictor_weights(order)
    assert len(w) == order + 1
    for degree in range(order + 2):
        extrapolated = sum(wj * (3.0 - j) ** degree for j, wj in enumerate(w))
        if degree <= order:
            assert extrapolated == 4.0**degree
        else:
            assert extrapolated != 4.0**degree


@pytest.mark.statistical
def test_a_higher_predictor_order_starts_the_corrector_closer_and_keeps_the_statistics(start_seed):
    """The predictor only decides where the fixed-point iteration starts. From order 1
    (linear) to 2 and 4 (quartic, the float64 default) it lands closer to the fixed
    point, so each order takes fewer iterations a step; the converged steps, and so the
    cycle statistics, stay those of the same tolerance: 8 random designs (drawn from the
    statistical tests' seed), each from the default replicates' eight starts (drawn from
    it too), 2 warm-up and 8 evaluation cycles; the means over the starts of severity,
    energy and impacts at orders 2 and 4 differ by z = (mean_4 - mean_2) / sqrt(se_2^2 +
    se_4^2) with rms below 1.5 over the 32 comparisons and no |z| above 6.4 (the
    response is not periodic, so single cycles differ).

    Each z is a Welch t of two sets of eight starts with the same spread, 14 degrees of
    freedom (the shared starts can only narrow it). Over 40 other seeds (320 designs)
    the z's had rms 0.90 (0.73-1.00 by metric); the rms of 8 designs resampled from
    them exceeded 1.5 in 7e-5 of draws. |t_14| > 6.4 has probability 1.7e-5, 5.3e-4 for
    the 32; more than one failed start in a design (a step at max_iter, about one
    trajectory in 5000), about 1e-6."""
    params = random_absorbers(8, seed=[11, start_seed])
    cycles = 8
    s = solver(warmup_cycles=2, max_warmup_cycles=2, eval_cycles=cycles)
    batch = Batch(params, np.zeros(len(params), dtype=np.int64), (engine_drive(n_cycles=2 + cycles),))
    runs = {
        order: replicated(batch, dataclasses.replace(s, predictor=order), ONE_PENDULUM, s.replicates, start_seed)
        for order in (1, 2, 4)
    }
    assert all((r["starts_ok"] >= s.replicates - 1).all() for r in runs.values())
    iterations = {order: r["iterations_per_step"].mean() for order, r in runs.items()}
    assert iterations[1] > iterations[2] > iterations[4], iterations
    z = replicate_z(runs[2], runs[4], ("severity_top", "severity_bottom", "energy", "impacts_bottom"))
    assert np.isfinite(z).all() and np.sqrt(np.mean(z**2)) < 1.5 and np.abs(z).max() < 6.4, np.round(z, 2)


def test_a_stalled_float32_step_ends_by_bisection_not_at_max_iter():
    """At a contact onset the float32 map can jump across the fixed point, so that no
    iterate passes the change test; bisection then narrows a bracket below the tolerance,
    which locates the fixed point as closely as the test asks. Over one engine cycle of 256
    random designs, 14 steps were bracketed and none ran to max_iter (15 with the linear
    predictor; without the bracket test, 5 of these designs had a step at max_iter)."""
    params = random_absorbers(256, seed=0)
    s = solver(precision="float32", warmup_cycles=0, eval_cycles=1)
    batch = Batch(params, np.zeros(len(params), dtype=np.int64), (engine_drive(n_cycles=1),))
    res = integrate(batch, s, ONE_PENDULUM, "cpu")
    assert res.stats[:, S_BRACKETED].sum() > 0, "the sample has stalled steps"
    assert res.stats[:, S_MAXITER_STEPS].sum() == 0


# --- a whole sweep under each knob --------------------------------------------------

# two replicates (rows of the batch like any other) and the warm-up rule without decay
# times (a budget of 40 cycles) keep it quick
FAST = {"warmup_cycles": 1, "eval_cycles": 2, "max_warmup_cycles": 40, "warmup_decay_times": 0.0, "replicates": 2}
TUNING_SWEEP = {
    "solver": FAST,
    "sweep": {"speed_rpm": [3000.0, 4000.0], "k_t": [20.0, 65.0, 110.0], "c_t": [0.0, 0.01]},
}
# a GPU-sized sweep: 33,024 designs in one chunk, so that two CUDA streams each get more
# than their minimum (runner.MIN_STREAM_DESIGNS)
TUNING_SWEEP_CUDA = {
    "solver": FAST,
    "sweep": {
        "speed_rpm": [3000.0, 4000.0],
        "k_t": {"start": 10.0, "stop": 110.0, "num": 129},
        "c_t": {"start": 0.0, "stop": 0.04, "num": 128},
    },
}
# each knob of Tuning moved off its default (and off the device's default where it has one:
# CUDA_KNOBS)
KNOBS = {
    "accept": "select",  # the CPU's default is branch
    "slices": 3,
    "streams": 2,
    "block_dim": 32,
    "min_blocks": 2,
    "max_registers": 128,
    "smem_spilling": False,
    "in_flight": 5,  # the conveyor: 5 of a chunk's designs at once, the others as places free up
}
CUDA_KNOBS = {**KNOBS, "accept": "branch", "in_flight": 9000}  # CUDA's default accept is select


def sweep_dataset(out, config, device, tuning):
    import pandas as pd

    import pistonnes

    pistonnes.run_sweep(config, out, device=device, tuning=tuning, workers=1)
    base = pd.read_parquet(out / "baselines.parquet").sort_values("op_id").reset_index(drop=True)
    return pistonnes.read_sweep(out), base


@pytest.fixture(scope="module")
def default_tuning_datasets(tmp_path_factory):
    """Per device, the tuning sweep's dataset under the default Tuning (run once)."""
    cache = {}

    def get(device):
        if device not in cache:
            config = TUNING_SWEEP if device == "cpu" else TUNING_SWEEP_CUDA
            cache[device] = sweep_dataset(tmp_path_factory.mktemp(f"default-{device}"), config, device, Tuning())
        return cache[device]

    return get


@pytest.mark.parametrize(
    "device, knob",
    [("cpu", k) for k in KNOBS] + [pytest.param("cuda", k, marks=pytest.mark.cuda) for k in KNOBS],
)
def test_each_tuning_knob_gives_a_bit_identical_dataset(tmp_path, default_tuning_datasets, device, knob):
    """A Tuning changes how the kernel is built and launched, never a number: a sweep run
    with one knob moved off its default gives the default tuning's dataset, designs and
    baselines, bit for bit, and records the tuning it ran with. KNOBS holds every field
    of Tuning. On the CPU the selects of accept and the slices of each cycle are real
    code paths; streams (always 1 on the CPU) and the CUDA build options (block_dim,
    min_blocks, max_registers, smem_spilling) build another kernel module from the same
    code, so there they are inert: the CUDA cases (pytest -m cuda) are the ones that
    test them."""
    assert set(KNOBS) == {f.name for f in dataclasses.fields(Tuning)}
    config = TUNING_SWEEP if device == "cpu" else TUNING_SWEEP_CUDA
    designs, base = default_tuning_datasets(device)
    assert (designs["status"] == "ok").mean() > 0.9
    value = (KNOBS if device == "cpu" else CUDA_KNOBS)[knob]
    tuning = Tuning(**{knob: value})
    import pandas as pd

    if device == "cuda":  # every knob is live there (on the CPU streams resolve to 1 whatever is asked)
        assert tuning.for_device(True) != Tuning().for_device(True)
    got_designs, got_base = sweep_dataset(tmp_path / knob, config, device, tuning)
    for got, want in ((got_base, base), (got_designs, designs)):
        assert list(got.columns) == list(want.columns)
        for column in want.columns:  # null and NaN where the reference has them, else equal values
            pd.testing.assert_series_equal(got[column], want[column], check_exact=True, obj=column)
    recorded = got_designs.attrs["metadata"]["tuning"]
    assert recorded["spec"] == tuning.spec() and recorded["requested"][knob] == value


def test_the_command_line_honours_and_records_pistonnes_tuning(tmp_path):
    """PISTONNES_TUNING reaches the kernels and every file written: the Parquet files'
    schema metadata (pistonnes.tuning) and the manifest's tuning entry."""
    import json
    import os
    import subprocess
    import sys

    import pyarrow.parquet as pq

    cfg = tmp_path / "tiny.toml"
    cfg.write_text("[solver]\nwarmup_cycles = 0\neval_cycles = 1\n[sweep]\nk_t = [20.0, 65.0]\n")
    env = dict(os.environ, PISTONNES_TUNING="accept=select,slices=2")
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "pistonnes", "sweep", str(cfg), "--out", str(out), "--device", "cpu"],
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
    )
    assert proc.returncode == 0, proc.stderr
    assert "kernel tuning: accept=select,slices=2" in proc.stdout
    files = sorted((out / "designs").glob("*.parquet")) + [out / "baselines.parquet"]
    for path in files:
        recorded = json.loads(pq.read_schema(path).metadata[b"pistonnes.tuning"])
        assert recorded["spec"] == "accept=select,slices=2"
        assert recorded["resolved"] == dict(Tuning(accept="select", slices=2).for_device(False).to_dict())
    assert json.loads((out / "manifest.json").read_text())["tuning"]["spec"] == "accept=select,slices=2"
    run = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, "-m", "pistonnes", "run", str(cfg), "--out", str(run), "--device", "cpu", "--quiet"],
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
    )
    assert proc.returncode == 0, proc.stderr
    for name in ("drive", "history", "metrics"):
        meta = json.loads(pq.read_schema(run / f"{name}.parquet").metadata[b"pistonnes.tuning"])
        assert meta["spec"] == "accept=select,slices=2"
