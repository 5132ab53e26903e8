"""The model slot (issue 21): one description of a model (layout.Model) from which the
2-DOF baseline, the one-pendulum model and n pendulums are instances. The baseline and
the one-pendulum model keep the seed model's layouts and compute its numbers bit for
bit; n pendulums append one block per pendulum to every layout, and the stationarity
kernels watch every pendulum's peak angles as they watch the first's."""

import numpy as np
import pytest

from pistonnes.kernels import Tuning, trig, wp
from pistonnes.kernels import eom as kernel_eom
from pistonnes.kernels.series import RUNNING, SETTLED
from pistonnes.kernels.series import build as series_kernels
from pistonnes.model.layout import (
    BASELINE,
    HISTORY,
    MEAN,
    METRIC_NAMES,
    N_STATS,
    ONE_PENDULUM,
    PARAMS,
    S_BORE_MIN,
    S_LOCKED_END,
    S_STATIONARY,
    S_WARMUP,
    SE,
    SERIES,
    STD,
    H,
    Model,
    pendulums,
    stat_column,
)
from pistonnes.solver.runner import REALS, Batch, integrate, launch_inputs, model_row

from .helpers import constant_drive, params_array, params_dict, pendulum_design, solver
from .reference import eom_one_pendulum, series_numpy

PENDULUM = ("mass_ratio", "L_t", "k_t", "k_l", "c_t")


def test_the_baseline_and_one_pendulum_keep_the_seed_model_s_layouts():
    """Parameter row, series, statistics and history of the 2-DOF baseline and of the
    one-pendulum model are the module constants the host code has always used, with the
    plain column names."""
    for model in (BASELINE, ONE_PENDULUM):
        assert model.params == PARAMS and model.series == SERIES and model.n_stats == N_STATS
        assert model.history == HISTORY and model.H == H and model.dofs == 3
        assert [model.stat_column(m, w) for m in METRIC_NAMES for w in (MEAN, STD, SE)] == [
            stat_column(m, w) for m in METRIC_NAMES for w in (MEAN, STD, SE)
        ]
    assert PARAMS[11:16] == PENDULUM and PARAMS[16] == "bore"
    assert (BASELINE.name, ONE_PENDULUM.name, pendulums(3).name) == ("2dof", "3dof", "5dof")


def test_a_model_is_a_layout_model_not_a_with_absorber_flag():
    """integrate and evaluate_accelerations take a layout.Model; the with_absorber flag
    of the earliest calls (True for one pendulum) is refused with the models to use."""
    from pistonnes.solver.runner import evaluate_accelerations

    batch = Batch(params_array(params_dict()), np.zeros(1, np.int64), (constant_drive(10, 1e-6),))
    expected = r"model = True: expected a pistonnes.model.layout.Model \(BASELINE, ONE_PENDULUM or pendulums\(n\)\)"
    with pytest.raises(TypeError, match=expected):
        integrate(batch, solver(warmup_cycles=0, eval_cycles=1), True, "cpu")
    with pytest.raises(TypeError, match=expected):
        evaluate_accelerations(batch.params, np.zeros((1, 6)), np.zeros((1, 3)), True)


@pytest.mark.parametrize("n", [2, 3])
def test_n_pendulums_append_one_block_per_pendulum_to_every_layout(n):
    """Pendulum 1 stays where the one-pendulum model has it and pendulums 2..n follow at
    the end of each layout, under numbered names: parameter row (5 columns each after
    the bore), series (2 peak angles each after the excursion), statistics (3 columns a
    metric after the counters, which keep their columns) and history (angle, rate,
    acceleration after the iteration count)."""
    m = pendulums(n)
    assert m.dofs == 2 + n and len(m.params) == len(PARAMS) + 5 * (n - 1)
    assert m.params[:11] == PARAMS[:11] and m.params[16] == "bore"
    for j in range(1, n + 1):
        columns = m.absorber_params(j)
        assert [m.params[columns[p]] for p in PENDULUM] == [f"{p}_{j}" for p in PENDULUM]
        first = 11 if j == 1 else 17 + 5 * (j - 2)
        assert sorted(columns.values()) == list(range(first, first + 5))
    assert m.series[:9] == SERIES[:9] and m.series[11] == "excursion" and m.n_series == 12 + 2 * (n - 1)
    assert m.series[12:14] == ("gamma_peak_2", "rel_angle_peak_2")
    assert m.n_stats == N_STATS + 6 * (n - 1)
    assert m.stat_column("gamma_peak_1", SE) == stat_column("gamma_peak", SE)
    assert m.stat_column("gamma_peak_2", MEAN) == N_STATS
    assert m.stat_column(f"rel_angle_peak_{n}", SE) == m.n_stats - 1
    columns = sorted(m.stat_column(name, w) for name in m.metric_names for w in (MEAN, STD, SE))
    assert columns == [c for c in range(m.n_stats) if not S_BORE_MIN <= c <= S_LOCKED_END]
    assert m.history_columns(2) == (m.H["gamma_1"], m.H["gamma_d_1"], m.H["gamma_dd_1"]) == (2, 5, 8)
    assert m.history_columns(3) == tuple(m.H[f"{f}_2"] for f in ("gamma", "gamma_d", "gamma_dd"))
    assert m.history[: len(HISTORY)][9:] == HISTORY[9:]


def test_bad_model_descriptions_and_rows_are_refused():
    """A model of a negative or fractional number of absorbers, or of an unknown type or
    contact law, and a parameter row missing an absorber or one of its parameters, are
    refused with a message naming what was expected."""
    for bad, expected in (
        (dict(absorbers=-1), "expected an integer from 0 to 8"),
        (dict(absorbers=1.5), "expected an integer from 0 to 8"),
        (dict(absorber="spring"), "expected one of pendulum"),
        (dict(contact="linear"), "expected one of hertz"),
    ):
        with pytest.raises(ValueError, match=expected):
            Model(**bad)
    base = params_dict()
    one = {p: base[p] for p in PENDULUM}
    with pytest.raises(ValueError, match="model 4dof has 2 absorbers: got parameters for 1"):
        model_row(pendulums(2), base, [one], base["bore"])
    with pytest.raises(ValueError, match="absorber 2 of model 4dof: missing k_t"):
        model_row(pendulums(2), base, [one, {p: 1.0 for p in PENDULUM if p != "k_t"}], base["bore"])
    np.testing.assert_array_equal(model_row(ONE_PENDULUM, base, [one], base["bore"]), params_array(base)[0])


def test_integrate_refuses_rows_and_states_of_another_layout():
    """Rows of the one-pendulum layout cannot run as two pendulums, nor the other way
    round, and initial states must have the model's size; the baseline reads any
    model's rows (it takes the piston's columns, which every layout shares)."""
    drive = constant_drive(40, 1e-6)
    two = pendulums(2)
    base = params_dict()
    row2 = params_array(pendulum_design(two, base, {}, {}), model=two)
    s = solver(warmup_cycles=0, eval_cycles=1)
    with pytest.raises(ValueError, match=r"params for model 4dof must be \[n, 22\], got \[n, 17\]"):
        integrate(Batch(params_array(base), np.zeros(1, int), (drive,)), s, two, "cpu")
    with pytest.raises(ValueError, match=r"params for model 3dof must be \[n, 17\], got \[n, 22\]"):
        integrate(Batch(row2, np.zeros(1, int), (drive,)), s, ONE_PENDULUM, "cpu")
    with pytest.raises(ValueError, match=r"initial states for model 4dof must be \[n, 8\], got \[1, 6\]"):
        integrate(Batch(row2, np.zeros(1, int), (drive,), np.zeros((1, 6))), s, two, "cpu")
    wide = integrate(Batch(row2, np.zeros(1, int), (drive,)), s, BASELINE, "cpu")
    narrow = integrate(Batch(params_array(base), np.zeros(1, int), (drive,)), s, BASELINE, "cpu")
    np.testing.assert_array_equal(wide.stats, narrow.stats)


def _states(rng, designs, n):
    c = np.array([d["clearance"] for d in designs])
    return np.column_stack(
        [
            rng.uniform(-2, 2, n) * c,
            rng.uniform(-2, 2, n) * c,
            rng.uniform(-1.2, 1.2, n),
            rng.normal(0, 0.3, n),
            rng.normal(0, 0.3, n),
            rng.normal(0, 20, n),
        ]
    )


@pytest.mark.parametrize("precision", ["float64", "float32"])
@pytest.mark.parametrize("n", [0, 1])
def test_the_baseline_and_one_pendulum_instances_compute_the_seed_model_s_numbers(n, precision):
    """The n-absorber equations of motion with no pendulum and with one perform, operation
    for operation, the hand-written 2-DOF and 3-DOF solve they replaced
    (tests/reference/eom_one_pendulum.py): built side by side with the integrator's
    compiler flags, they give bit-identical accelerations and corner loads at 400 random
    states and designs, contacts open and closed."""
    real, np_real = REALS[precision]
    model = pendulums(n)
    E = kernel_eom.build(real, model)
    T = trig.build(real)
    seed = eom_one_pendulum.build(real, T)
    vec3 = wp.types.vector(3, real)

    @wp.kernel(module="unique", enable_backward=False, **Tuning().kernel_options(precision))
    def side_by_side(
        params: wp.array2d(dtype=real),
        state: wp.array2d(dtype=real),
        drive: wp.array(dtype=vec3),
        now: wp.array2d(dtype=real),
        before: wp.array2d(dtype=real),
        poly: T.SinCosPoly,
    ):
        i = wp.tid()
        q = vec3(state[i, 0], state[i, 1], state[i, 2])
        v = vec3(state[i, 3], state[i, 4], state[i, 5])
        acc, W_t, W_b, sines = E.accelerations(q, v, drive[i], E.load_design(params, i), poly)
        acc0, W_t0, W_b0 = seed(params, i, q, v, drive[i], poly, wp.static(n))
        for j in range(3):
            now[i, j] = acc[j]
            before[i, j] = acc0[j]
        now[i, 3] = W_t
        now[i, 4] = W_b
        before[i, 3] = real(W_t0)  # (real appears in the body, so that Warp finds it for the annotations)
        before[i, 4] = W_b0

    rng = np.random.default_rng(21 + n)
    designs = [
        params_dict(
            k_t=rng.uniform(10, 110),
            c_t=rng.uniform(0, 0.045),
            k_l=rng.uniform(0, 5),
            mass_ratio=rng.uniform(0.05, 0.2),
            L_t=rng.uniform(0.04, 0.06),
            zeta_H=rng.uniform(0.0, 0.02),
            C_p=rng.uniform(-1e-3, 1e-3),
            C_g=rng.uniform(-1e-3, 1e-3),
        )
        for _ in range(400)
    ]
    states = _states(rng, designs, 400)
    drives = np.column_stack(
        [rng.uniform(-6000, 6000, 400), rng.uniform(-0.32, 0.32, 400), rng.uniform(-200, 4e4, 400)]
    )
    arrays = [wp.array(a.astype(np_real), dtype=real, device="cpu") for a in (params_array(*designs), states)]
    now, before = (wp.zeros((400, 5), dtype=real, device="cpu") for _ in range(2))
    inputs = [*arrays, wp.array(drives.astype(np_real), dtype=vec3, device="cpu"), now, before, T.sincos_poly()]
    wp.launch(side_by_side, dim=400, inputs=inputs, device="cpu")
    assert np.mean(now.numpy()[:, 3] + now.numpy()[:, 4] > 0) > 0.3, "contacts are exercised"
    np.testing.assert_array_equal(now.numpy(), before.numpy())


def _synthetic_series(rng, model, n_designs, cycles, period=None):
    """Per-cycle series of a model: noise around a constant, or with ``period`` the same
    pattern of values repeated every ``period`` cycles (windows of that length alike)."""
    shape = (n_designs, cycles, model.n_series)
    if period is None:
        return (1.0 + 0.1 * rng.standard_normal(shape)).astype(np.float32)
    pattern = 0.1 * rng.standard_normal((n_designs, period, model.n_series))
    return (1.0 + np.tile(pattern, (1, cycles // period + 1, 1))[:, :cycles]).astype(np.float32)


@pytest.mark.parametrize("n", [2, 5])
def test_the_stationarity_check_watches_every_pendulum_s_peak_angles(n):
    """With two pendulums (and with five, whose 20 series columns the kernel loops over
    without unrolling), a window is accepted only when every pendulum's peak angles
    agree with the check window, as the first's do: a drifting gamma_peak of the last
    pendulum, a drifting rel_angle_peak, or a spread of gamma_peak that collapses (that
    pendulum locking into a periodic orbit) each hold a design back, while a drift in
    a metric the check does not watch (slap_ke) does not; the verdicts are those of
    the numpy reference (tests/reference/series_numpy.py) with every pendulum's
    columns watched like the first's."""
    model = pendulums(n)
    warmup, n_eval = 2, 5
    cycles = warmup + 2 * n_eval
    rng = np.random.default_rng(5)
    series = _synthetic_series(rng, model, 5, cycles, period=n_eval)
    ramp = np.linspace(0.0, 2.0, cycles, dtype=np.float32)
    series[1, :, model.series_column(f"gamma_peak_{n}")] += ramp
    series[2, :, model.series_column(f"rel_angle_peak_{n}")] += ramp
    series[3, -n_eval:, model.series_column(f"gamma_peak_{n}")] = 1.0 + 1e-3 * rng.standard_normal(n_eval)
    series[4, :, model.series_column("slap_ke")] += ramp
    watched = [model.series_column(m) for m in ("severity_top", "severity_bottom", "energy")]
    angles = [model.series_column(f"{m}_{j}") for j in range(1, n + 1) for m in ("gamma_peak", "rel_angle_peak")]
    want = [
        series_numpy.settle(series[i], warmup, n_eval, cycles, detect=watched + angles, collapse=angles)[1]
        for i in range(5)
    ]
    assert want == [1.0, 0.0, 0.0, 0.0, 1.0]

    settle, _ = series_kernels(wp.float64, model)
    stats = np.zeros((5, model.n_stats))
    stats[:, S_STATIONARY] = np.nan
    arrays = dict(
        series=wp.array(series, dtype=wp.float32, device="cpu"),
        active=wp.array(np.arange(5, dtype=np.int32), dtype=wp.int32, device="cpu"),
        first=0,
        running=wp.array([5], dtype=wp.int32, device="cpu"),
        queue=0,
        flags=wp.zeros(5, dtype=wp.int32, device="cpu"),
        begin=wp.zeros(5, dtype=wp.int32, device="cpu"),  # every design began at the first launch cycle
        stats=wp.array(stats, dtype=wp.float64, device="cpu"),
        state=wp.zeros(5, dtype=wp.int32, device="cpu"),
    )
    # the check after the first cycle that can close a window: a budget of one more cycle
    k = cycles - 1
    least = wp.full(5, warmup, dtype=wp.int32, device="cpu")  # every design's least warm-up [cycles]
    inputs = launch_inputs(
        settle, **arrays, k=k, warmup=least, eval_cycles=n_eval, max_cycles=cycles + 1, budget=cycles + 1
    )
    wp.launch(settle, dim=5, inputs=inputs, device="cpu")
    verdict = arrays["state"].numpy()
    assert list(verdict) == [SETTLED if w == 1.0 else RUNNING for w in want]
    assert arrays["stats"].numpy()[0, S_WARMUP] == cycles - n_eval


def test_window_statistics_of_every_pendulum():
    """The window statistics of two, three and five pendulums (25 metrics: a loop the
    kernel does not unroll): each pendulum's peak angles get
    their mean, standard deviation and standard error, in their own stats columns, by
    the same definitions as the first pendulum's (tests/reference/series_numpy.py), and
    the bore margin is half the bore minus the window's largest excursion (a cycle's
    excursion is the largest of any pendulum mass: tests/test_metrics.py)."""
    rng = np.random.default_rng(11)
    for n in (2, 3, 5):
        model = pendulums(n)
        warmup, n_eval = 4, 4
        series = _synthetic_series(rng, model, 3, warmup + n_eval)
        stats = np.zeros((3, model.n_stats))
        stats[:, S_WARMUP], stats[:, S_STATIONARY] = warmup, 1.0
        bore = 0.096
        params = np.zeros((3, len(model.params)))
        params[:, model.P["bore"]] = bore
        _, window_stats = series_kernels(wp.float64, model)
        out = wp.array(stats, dtype=wp.float64, device="cpu")
        inputs = launch_inputs(
            window_stats,
            series=wp.array(series, dtype=wp.float32, device="cpu"),
            params=wp.array(params, dtype=wp.float64, device="cpu"),
            flags=wp.zeros(3, dtype=wp.int32, device="cpu"),
            eval_cycles=n_eval,
            stats=out,
        )
        wp.launch(window_stats, dim=3, inputs=inputs, device="cpu")
        got = out.numpy()
        columns = [model.series_column(name) for name in model.metric_names]
        for i in range(3):
            want = series_numpy.window_stats(series[i], warmup, n_eval, checked=True, metrics=columns)
            for name, column in zip(model.metric_names, columns, strict=True):
                for which, value in zip((MEAN, STD, SE), want[column], strict=True):
                    assert got[i, model.stat_column(name, which)] == pytest.approx(value, rel=1e-12), (n, name)
            widest = series[i, warmup:, model.series_column("excursion")].max()
            assert got[i, S_BORE_MIN] == 0.5 * bore - float(widest)


@pytest.mark.parametrize("precision", ["float64", "float32"])
@pytest.mark.parametrize("n", [2, 3])
def test_n_pendulums_take_a_step_by_selects_as_by_the_branch(n, precision):
    """Two and three pendulums under either acceptance of a converged step (Tuning.accept:
    the GPU's selects, the CPU's branch) compute the same numbers: the state, counters
    and cycle metrics bit for bit over three engine cycles of 8 random designs
    (benchmarks/integrator.py's), contact onsets and the carry between launches
    included, and every recorded step of a whole engine cycle bit for bit. In float64
    this rests on the CPU build fusing each a * b + c as its own expression has it
    (tuning.CPU_FLAGS), not as the code around it happens to be shaped."""
    from benchmarks.integrator import random_designs

    from .helpers import engine_drive

    model = pendulums(n)
    params = random_designs(8, seed=3, pendulums_on_pin=n)
    batch = Batch(params, np.zeros(8, dtype=np.int64), (engine_drive(n_cycles=3),))
    s = solver(warmup_cycles=1, eval_cycles=2, precision=precision)
    branch = integrate(batch, s, model, "cpu", tuning=Tuning(accept="branch"))
    select = integrate(batch, s, model, "cpu", tuning=Tuning(accept="select"))
    assert np.all(branch.flags == 0) and np.all(branch.stats[:, model.stat_column("contacts_top", MEAN)] > 0)
    assert np.all(branch.stats[:, model.stat_column(f"gamma_peak_{n}", MEAN)] > 0)
    np.testing.assert_array_equal(select.stats, branch.stats)
    short = Batch(params[:4], np.zeros(4, dtype=np.int64), (engine_drive(n_cycles=1),))
    one = solver(warmup_cycles=0, eval_cycles=1, precision=precision)
    h_branch = integrate(short, one, model, "cpu", record_stride=1, tuning=Tuning(accept="branch")).history
    h_select = integrate(short, one, model, "cpu", record_stride=1, tuning=Tuning(accept="select")).history
    assert np.all(np.isfinite(h_branch)) and h_branch.shape[1] > 6000, "a whole engine cycle recorded"
    np.testing.assert_array_equal(h_select, h_branch)


def test_a_two_pendulum_design_s_result_does_not_depend_on_the_designs_beside_it():
    """MODEL.md §7 item 9 for two pendulums: four designs that settle at different cycles
    (the active list compacted after each) give, each, the statistics it gives alone, bit
    for bit, under the default warm-up rule."""
    from pistonnes.config import Config
    from pistonnes.drive.tables import OperatingPoint, build_drive

    model = pendulums(2)
    cfg = Config()
    s = cfg.solver
    drive = build_drive(OperatingPoint.from_config(cfg), s.dt, s.max_cycles)
    base = params_dict()
    pairs = [(20.0, 0.0025), (65.0, 0.045), (110.0, 0.01), (40.0, 0.0)]
    designs = [
        pendulum_design(model, base, dict(k_t=k, c_t=c), dict(mass_ratio=0.04, L_t=0.04, k_t=0.5 * k, c_t=c))
        for k, c in pairs
    ]
    params = params_array(*designs, model=model)
    together = integrate(Batch(params, np.zeros(4, np.int64), (drive,)), s, model, "cpu")
    assert len(set(together.stats[:, S_WARMUP])) > 1, "the designs settle at different cycles"
    for i in range(4):
        alone = integrate(Batch(params[i : i + 1], np.zeros(1, np.int64), (drive,)), s, model, "cpu")
        np.testing.assert_array_equal(alone.stats[0], together.stats[i])
