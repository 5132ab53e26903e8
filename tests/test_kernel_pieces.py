"""The integrator kernel's pieces, each on its own (kernels/integrator.py lists them): a
small test kernel calls one Warp function of the time loop on a handful of hand-made
lanes and designs, and the test checks what it returns against what its docstring says.
The kernel as a whole is checked elsewhere (tests/test_integrator.py, the reference
sweep's bits); these say which piece is wrong when one is."""

import functools

import numpy as np
import warp as wp

from pistonnes.kernels.corrector import BRACKET_AFTER, predictor_weights
from pistonnes.kernels.eom import build as build_eom
from pistonnes.kernels.lane import DIVERGED, DONE, RUNNING, carry_struct, lane_struct
from pistonnes.kernels.lane_start import build as build_start_lane
from pistonnes.kernels.launch_close import build as build_close_launch
from pistonnes.kernels.probe import acceleration_kernel
from pistonnes.kernels.step_acceptance import build as build_accept_step
from pistonnes.kernels.tuning import Tuning
from pistonnes.model.layout import (
    DIVERGENCE_FACTOR,
    FLAG_DIVERGED,
    N_STATS,
    ONE_PENDULUM,
    S_BRACKETED,
    S_EVALS,
    S_MAXITER_STEPS,
    S_STEPS,
)

from .helpers import params_array, params_dict

MODEL = ONE_PENDULUM
ORDER = 4  # the default predictor's ([solver] predictor)
REAL = wp.float64
DOFS = MODEL.dofs
OPTIONS = Tuning().kernel_options("float64")  # the integrator's compiler flags


def _lanes(n):
    """n lanes (kernels/lane.py) as host structs."""
    Lane = lane_struct(REAL, MODEL.shape, ORDER)
    return [Lane() for _ in range(n)]


def _design_rows(n: int) -> tuple[wp.array, float]:
    p = params_dict()
    return wp.array(params_array(*[p] * n), dtype=REAL, device="cpu"), p["clearance"]


def _predicted(acc, previous):
    """The predictor's a_(n+1) from a_n = acc and the previous accelerations (predictor_weights)."""
    weights = predictor_weights(ORDER)
    return weights[0] * acc + sum(w * row for w, row in zip(weights[1:], previous, strict=True))


def _poly():
    return build_eom(REAL, MODEL).sincos_poly()


@functools.cache
def _start_kernel():
    eom = build_eom(REAL, MODEL)
    start_lane = build_start_lane(REAL, MODEL, False, ORDER)
    Carry = carry_struct(REAL, MODEL)
    Lane = lane_struct(REAL, MODEL.shape, ORDER)

    @wp.kernel(module="unique", enable_backward=False, **OPTIONS)
    def start_each(
        params: wp.array2d(dtype=REAL),
        initial: wp.array2d(dtype=REAL),
        drive: wp.array2d(dtype=eom.vec3),
        cycle_start: wp.array2d(dtype=wp.int32),
        k_of: wp.array(dtype=wp.int32),
        part_of: wp.array(dtype=wp.int32),
        parts_of: wp.array(dtype=wp.int32),
        dt: REAL,
        carry: wp.array(dtype=Carry),
        history: wp.array3d(dtype=wp.float64),
        poly: eom.SinCosPoly,
        lanes: wp.array(dtype=Lane),
    ):
        i = wp.tid()
        d = eom.load_design(params, i)
        k, part, parts = int(k_of[i]), int(part_of[i]), int(parts_of[i])
        lanes[i] = start_lane(i, d, 0, params, initial, drive, cycle_start, k, part, parts, dt, carry, history, poly)

    return start_each


def test_start_lane_loads_the_initial_state_at_cycle_0_and_the_carry_later():
    """start_lane takes a design's state from ``initial`` at the first slice of its cycle
    0 (q and v as given, acc and every previous acceleration the accelerations there) and
    from its carry at every other slice (q, v, acc and the previous accelerations bit for
    bit, ``initial`` unread: NaN there). Its steps are slice ``part`` of ``parts`` of its
    cycle k; its cycle's metrics are new at a slice 0 and the carry's at a later slice,
    with the first state folded in; the corrector starts from the predictor; a slice
    without steps is DONE at once."""
    rng = np.random.default_rng(7)
    # design: (own cycle k, slice part, of parts); cycle 0 is 3 steps long, 1 and 2 200
    cases = [(0, 0, 1), (0, 0, 1), (0, 1, 2), (2, 0, 1), (1, 5, 8), (0, 0, 8)]
    n = len(cases)
    params, c = _design_rows(n)
    cycle_start = np.array([[0, 3, 203, 403]], dtype=np.int32)
    t = np.arange(404) * 5e-6
    drive = np.stack([9.81 + 2000 * np.sin(900 * t), 0.1 * np.cos(900 * t), 3000 + 0 * t], axis=-1)[None]
    from_initial = np.array([k == 0 and part == 0 for k, part, _ in cases])

    initial = np.full((n, 2 * DOFS), np.nan)
    initial[from_initial] = rng.uniform(-0.5, 0.5, (from_initial.sum(), 2 * DOFS)) * [c, c, 0.3, 0.01, 0.01, 1.0]
    Carry = carry_struct(REAL, MODEL)
    carries = []
    for _ in range(n):  # within the clearance: no contact onset when the first state is folded in
        one = Carry()
        one.q = rng.uniform(-0.5, 0.5, DOFS) * [c, c, 0.3]
        one.v = rng.uniform(-0.5, 0.5, DOFS) * [0.01, 0.01, 1.0]
        one.acc = rng.uniform(-1000, 1000, DOFS)
        one.history = rng.uniform(-1000, 1000, (5, DOFS))
        one.cycle.contacts_top = 7
        one.cycle.severity_top = 1e6
        carries.append(one)
    carry = wp.array(carries, dtype=Carry, device="cpu")
    lanes = wp.array(_lanes(n), dtype=lane_struct(REAL, MODEL.shape, ORDER), device="cpu")
    k_of, part_of, parts_of = (
        wp.array(np.array(col, dtype=np.int32), device="cpu") for col in zip(*cases, strict=True)
    )
    inputs = [params, wp.array(initial, dtype=REAL, device="cpu")]
    inputs += [wp.array(drive, dtype=wp.types.vector(3, REAL), device="cpu"), wp.array(cycle_start, device="cpu")]
    inputs += [k_of, part_of, parts_of, 5e-6, carry, wp.zeros((1, 1, 1), dtype=wp.float64, device="cpu"), _poly()]
    wp.launch(_start_kernel(), dim=n, inputs=[*inputs, lanes], device="cpu")
    lane, held = lanes.numpy(), carry.numpy()  # one named field per struct field

    # the accelerations at the initial states, from the probe kernel (the same eom functions)
    at_start = wp.zeros((n, DOFS + 2), dtype=REAL, device="cpu")
    state = wp.array(np.nan_to_num(initial), dtype=REAL, device="cpu")
    drive0 = wp.array(np.repeat(drive[0, :1], n, axis=0), dtype=wp.types.vector(3, REAL), device="cpu")
    wp.launch(acceleration_kernel(REAL, MODEL), dim=n, inputs=[params, state, drive0, at_start, _poly()], device="cpu")
    acc_0 = at_start.numpy()[:, :DOFS]

    for i, (k, part, parts) in enumerate(cases):
        first, length = cycle_start[0, k], cycle_start[0, k + 1] - cycle_start[0, k]
        assert (lane["n"][i], lane["n_end"][i]) == (
            first + part * length // parts,
            first + (part + 1) * length // parts,
        )
        assert lane["state"][i] == (DONE if length * (part + 1) // parts == length * part // parts else RUNNING)
        if from_initial[i]:
            np.testing.assert_array_equal(lane["q"][i], initial[i, :DOFS])
            np.testing.assert_array_equal(lane["v"][i], initial[i, DOFS:])
            np.testing.assert_allclose(lane["acc"][i], acc_0[i], rtol=1e-12)
            np.testing.assert_array_equal(lane["previous"][i], np.tile(lane["acc"][i], (ORDER, 1)))
        else:
            for name in ("q", "v", "acc"):
                np.testing.assert_array_equal(lane[name][i], held[name][i])
            np.testing.assert_array_equal(lane["previous"][i], held["history"][i][:ORDER])
        cycle = lane["cycle"][i]
        if part == 0:  # a new cycle, with the first state's |e_t_dd| as its severity so far
            assert cycle["contacts_top"] == 0
            assert cycle["severity_top"] == np.float32(abs(lane["acc"][i][0]))
        else:  # the carry's cycle goes on
            assert (cycle["contacts_top"], cycle["severity_top"]) == (7, np.float32(1e6))
        np.testing.assert_allclose(lane["guess"][i], _predicted(lane["acc"][i], lane["previous"][i]), rtol=1e-12)
        assert (lane["iterations"][i], lane["evals"][i], lane["maxiter_steps"][i], lane["bracketed"][i]) == (0, 0, 0, 0)
    assert lane["state"][-1] == DONE, "a slice of a 3-step cycle in 8 can hold no step"


@functools.cache
def _accept_kernel(accept: str):
    eom = build_eom(REAL, MODEL)
    accept_step = build_accept_step(REAL, MODEL, False, accept, ORDER)
    Lane = lane_struct(REAL, MODEL.shape, ORDER)
    Vec = eom.state

    @wp.kernel(module="unique", enable_backward=False, **OPTIONS)
    def accept_each(
        params: wp.array2d(dtype=REAL),
        before: wp.array(dtype=Lane),
        converged: wp.array(dtype=wp.int32),
        take: wp.array(dtype=wp.int32),
        q1: wp.array(dtype=Vec),
        v1: wp.array(dtype=Vec),
        loads: wp.array2d(dtype=REAL),
        sines: wp.array(dtype=eom.absorber.vec),
        dt: REAL,
        history: wp.array3d(dtype=wp.float64),
        after: wp.array(dtype=Lane),
    ):
        i = wp.tid()
        d = eom.load_design(params, i)
        taken = take[i] != 0
        lane = accept_step(
            before[i],
            i,
            d,
            params,
            dt,
            int(converged[i]),
            taken,
            q1[i],
            v1[i],
            loads[i, 0],
            loads[i, 1],
            sines[i],
            history,
            1,
        )
        after[i] = lane

    return accept_each


def _accept(accept, params, lanes, converged, take, q1, v1):
    n = len(lanes)
    Lane = lane_struct(REAL, MODEL.shape, ORDER)
    after = wp.array(_lanes(n), dtype=Lane, device="cpu")
    vec = wp.types.vector(DOFS, REAL)
    inputs = [params, wp.array(lanes, dtype=Lane, device="cpu")]
    inputs += [wp.array(np.array(x, dtype=np.int32), device="cpu") for x in (converged, take)]
    inputs += [wp.array(x, dtype=vec, device="cpu") for x in (q1, v1)]
    inputs += [wp.array(np.full((n, 2), 10.0), dtype=REAL, device="cpu")]
    inputs += [wp.array(np.sin(q1[:, 2:]), dtype=wp.types.vector(1, REAL), device="cpu"), 5e-6]
    inputs += [wp.zeros((1, 1, 1), dtype=wp.float64, device="cpu")]
    wp.launch(_accept_kernel(accept), dim=n, inputs=[*inputs, after], device="cpu")
    return after.numpy()


def test_accept_step_takes_a_converged_step_keeps_an_open_one_and_stops_a_diverged_lane():
    """accept_step, in both acceptances (Tuning.accept "branch" and "select", with the
    same bits): a pass that does not take its step leaves the lane as it is; a taken step
    moves the state to the candidate (q1, v1, and the corrector's iterate as its
    acceleration), shifts the previous accelerations, counts the step's evaluations (and
    it as run out of iterations where not converged, bracketed past BRACKET_AFTER),
    folds the state into the cycle and predicts the next step, unless it reached the
    slice's end (DONE: neither) or its state is non-finite or beyond DIVERGENCE_FACTOR
    clearances (DIVERGED: neither)."""
    rng = np.random.default_rng(11)
    # (take, converged, iterations, n, what q1 / v1 hold)
    cases = [
        (0, 0, 3, 10, "fine"),
        (1, 1, 3, 10, "fine"),
        (1, 0, BRACKET_AFTER + 1, 10, "fine"),
        (1, 1, 2, 19, "fine"),  # n + 1 == n_end
        (1, 1, 2, 10, "nan q"),
        (1, 1, 2, 10, "far"),
        (1, 1, 2, 10, "inf v"),
    ]
    n = len(cases)
    params, c = _design_rows(n)
    lanes = _lanes(n)
    for lane, (_, _, iterations, step, _) in zip(lanes, cases, strict=True):
        lane.q = rng.uniform(-0.5, 0.5, DOFS) * [c, c, 0.3]
        lane.v = rng.uniform(-0.5, 0.5, DOFS) * [0.01, 0.01, 1.0]
        lane.acc = rng.uniform(-1000, 1000, DOFS)
        lane.guess = rng.uniform(-1000, 1000, DOFS)
        lane.previous = rng.uniform(-1000, 1000, (ORDER, DOFS))
        lane.n, lane.n_end, lane.iterations, lane.evals = step, 20, iterations, 100
        lane.maxiter_steps, lane.bracketed, lane.state = 2, 1, RUNNING
    q1 = rng.uniform(-0.5, 0.5, (n, DOFS)) * [c, c, 0.3]
    v1 = rng.uniform(-0.5, 0.5, (n, DOFS)) * [0.01, 0.01, 1.0]
    for i, (*_, kind) in enumerate(cases):
        if kind == "nan q":
            q1[i, 0] = np.nan
        elif kind == "far":
            q1[i, 1] = 1.01 * DIVERGENCE_FACTOR * c
        elif kind == "inf v":
            v1[i, 2] = np.inf
    take, converged = [x[0] for x in cases], [x[1] for x in cases]
    before = wp.array(lanes, dtype=lane_struct(REAL, MODEL.shape, ORDER), device="cpu").numpy()
    after = {accept: _accept(accept, params, lanes, converged, take, q1, v1) for accept in ("branch", "select")}
    assert after["branch"].tobytes() == after["select"].tobytes(), "both acceptances compute the same bits"
    out = after["select"]

    for i, (taken, conv, iterations, step, kind) in enumerate(cases):
        was, now = before[i], out[i]
        if not taken:
            assert now.tobytes() == was.tobytes(), "a step not taken leaves the lane as it is"
            continue
        np.testing.assert_array_equal(now["q"], q1[i])
        np.testing.assert_array_equal(now["v"], v1[i])
        np.testing.assert_array_equal(now["acc"], was["guess"])
        np.testing.assert_array_equal(now["previous"], np.vstack([was["acc"], was["previous"][:-1]]))
        assert now["n"] == step + 1 and now["iterations"] == 0
        assert now["evals"] == 100 + iterations
        assert now["maxiter_steps"] == 2 + (conv == 0)
        assert now["bracketed"] == 1 + (iterations > BRACKET_AFTER)
        want = DIVERGED if kind != "fine" else DONE if step + 1 == 20 else RUNNING
        assert now["state"] == want, (i, kind)
        if want == RUNNING:  # the cycle takes the state, and the predictor starts the next step
            assert now["cycle"]["severity_top"] == np.float32(abs(was["guess"][0]))
            np.testing.assert_allclose(now["guess"], _predicted(now["acc"], now["previous"]), rtol=1e-12)
        else:  # neither: the cycle as it was, the iterate left at the step's acceleration
            assert now["cycle"].tobytes() == was["cycle"].tobytes()
            np.testing.assert_array_equal(now["guess"], now["acc"])


@functools.cache
def _close_kernel():
    close_launch = build_close_launch(REAL, MODEL, ORDER)
    Carry = carry_struct(REAL, MODEL)
    Lane = lane_struct(REAL, MODEL.shape, ORDER)

    @wp.kernel(module="unique", enable_backward=False, **OPTIONS)
    def close_each(
        lanes: wp.array(dtype=Lane),
        k: int,
        closes: wp.array(dtype=wp.int32),
        carry: wp.array(dtype=Carry),
        stats: wp.array2d(dtype=wp.float64),
        flags: wp.array(dtype=wp.int32),
        series: wp.array3d(dtype=wp.float32),
    ):
        i = wp.tid()
        close_launch(lanes[i], i, k, int(closes[i]), carry, stats, flags, series)

    return close_each


def test_close_launch_carries_a_running_design_on_and_flags_a_diverged_one():
    """close_launch adds the lane's counters to its stats and sets the steps reached; a
    DIVERGED lane flags its design and leaves its carry and series alone; any other
    carries its state and cycle on, and writes the cycle into ``series`` at cycle k only
    at the cycle's last slice (``closes``)."""
    rng = np.random.default_rng(5)
    states, closes = [DONE, DONE, DIVERGED], [1, 0, 1]
    n, k = len(states), 2
    lanes = _lanes(n)
    for i, lane in enumerate(lanes):
        lane.q, lane.v, lane.acc = (rng.normal(size=DOFS) for _ in range(3))
        lane.previous = rng.normal(size=(ORDER, DOFS))
        lane.n, lane.evals, lane.maxiter_steps, lane.bracketed, lane.state = 400 + i, 900, 3, 2, states[i]
        lane.cycle.severity_top, lane.cycle.contacts_top, lane.cycle.energy = 5.0 + i, 4, 0.25
    Carry = carry_struct(REAL, MODEL)
    carry = wp.array([Carry() for _ in range(n)], dtype=Carry, device="cpu")
    stats = wp.array(np.ones((n, N_STATS)), dtype=wp.float64, device="cpu")
    flags = wp.zeros(n, dtype=wp.int32, device="cpu")
    series = wp.array(np.full((n, 4, MODEL.n_series), -1.0, dtype=np.float32), device="cpu")
    lane_array = wp.array(lanes, dtype=lane_struct(REAL, MODEL.shape, ORDER), device="cpu")
    inputs = [lane_array, k, wp.array(np.array(closes, dtype=np.int32), device="cpu"), carry, stats, flags, series]
    wp.launch(_close_kernel(), dim=n, inputs=inputs, device="cpu")
    lane, held, s, rows = lane_array.numpy(), carry.numpy(), stats.numpy(), series.numpy()

    np.testing.assert_array_equal(s[:, S_EVALS], 901.0)
    np.testing.assert_array_equal(s[:, S_MAXITER_STEPS], 4.0)
    np.testing.assert_array_equal(s[:, S_BRACKETED], 3.0)
    np.testing.assert_array_equal(s[:, S_STEPS], [400.0, 401.0, 402.0])
    np.testing.assert_array_equal(flags.numpy(), [0, 0, FLAG_DIVERGED])
    for i in (0, 1):  # carried on
        for name in ("q", "v", "acc", "walls", "cycle"):
            assert held[name][i].tobytes() == lane[name][i].tobytes(), name
        np.testing.assert_array_equal(held["history"][i][:ORDER], lane["previous"][i])
    np.testing.assert_array_equal(held["q"][2], 0.0)  # a diverged lane's carry untouched
    np.testing.assert_array_equal(held["history"][2], 0.0)
    names = MODEL.series
    assert rows[0, k, names.index("severity_top")] == 5.0 and rows[0, k, names.index("contacts_top")] == 4.0
    assert rows[0, k, names.index("energy")] == np.float32(0.25)
    untouched = np.ones(4, dtype=bool)
    untouched[k] = False
    assert np.all(rows[0, untouched] == -1.0), "only cycle k is written"
    assert np.all(rows[1:] == -1.0), "nothing written without the cycle's last slice, nor for a diverged design"
