"""A lane's start (kernels/lane.py): where a launch of the integrator kernel takes a
design up, from the carry that the previous launch left, or at its first cycle's first
slice from the initial state (MODEL.md §5: centred, along the axis, at rest, unless the
host passes another)."""

import warp as wp

from pistonnes.kernels.cache import built_once
from pistonnes.kernels.corrector import build as build_corrector
from pistonnes.kernels.eom import build as build_eom
from pistonnes.kernels.history_record import build as build_write_history
from pistonnes.kernels.lane import DONE, RUNNING, carry_struct, lane_struct
from pistonnes.kernels.metrics import build as build_metrics
from pistonnes.model.layout import Model

f64 = wp.float64


@built_once
def build(real, model: Model, record: bool, order: int):
    """start_lane for ``model`` in floating-point type ``real``, with a predictor of
    ``order``; ``record``: whether it writes the initial state as the history's row 0."""
    eom = build_eom(real, model)
    metrics = build_metrics(real, model)
    corrector = build_corrector(real, order, model.dofs)
    write_history = build_write_history(real, model)
    Carry = carry_struct(real, model)
    Lane = lane_struct(real, model.shape, order)
    Vec = eom.state  # q, q_dot or q_dd: (e_t, e_b, then the absorbers')
    vec3 = eom.vec3
    dofs = model.dofs

    @wp.func
    def start_lane(
        i: int,
        d: eom.Design,
        op: int,
        params: wp.array2d(dtype=real),
        initial: wp.array2d(dtype=real),
        drive: wp.array2d(dtype=vec3),
        cycle_start: wp.array2d(dtype=wp.int32),
        k: int,
        part: int,
        parts: int,
        dt: real,
        carry: wp.array(dtype=Carry),
        history: wp.array3d(dtype=f64),
        poly: eom.SinCosPoly,
    ) -> Lane:
        """Lane of design i (constants d, drive row op) at the first step of slice ``part``
        of ``parts`` of its own cycle k (steps cycle_start[op, k] to cycle_start[op, k +
        1]): its state (q [m, m, then rad], v [m/s, m/s, then rad/s], acc [m/s^2, m/s^2,
        then rad/s^2]) and previous accelerations from carry[i], or at the first slice of
        k = 0 from initial[i] (q then v), with acc, and every previous acceleration, the
        accelerations there; the cycle's metrics from the carry, new at a slice 0, with
        this first state folded in (dt [s]); the corrector's first iterate predicted;
        RUNNING, or DONE for a slice without steps."""
        s = Lane()
        first = int(cycle_start[op, k])
        length = int(cycle_start[op, k + 1]) - first
        s.n = first + (part * length) // parts
        s.n_end = first + ((part + 1) * length) // parts
        c = Carry()
        if k == 0 and part == 0:
            # MODEL.md §5 starts centred, along the axis, at rest (initial = 0 from the host)
            q0 = Vec()
            v0 = Vec()
            for j in range(wp.static(dofs)):
                q0[j] = initial[i, j]
                v0[j] = initial[i, wp.static(dofs) + j]
            c.q = q0
            c.v = v0
            acc_0, W_t, W_b, sin_g = eom.accelerations(c.q, c.v, drive[op, s.n], d, poly)
            c.acc = acc_0
            for j in range(wp.static(order)):
                c.history[j] = acc_0
            c.walls = metrics.new_walls()
            c.cycle = metrics.new_cycle()
            if wp.static(record):
                write_history(history, i, 0, c.q, c.v, c.acc, W_t, W_b, 0)
        else:
            c = carry[i]
            # the loads at the launch's first step, for its metrics (the same evaluation
            # as the previous launch's accepted one)
            unused, W_t, W_b, sin_g = eom.accelerations(c.q, c.v, drive[op, s.n], d, poly)
            if part == 0:
                c.cycle = metrics.new_cycle()
        s.q = c.q
        s.v = c.v
        s.acc = c.acc
        for j in range(wp.static(order)):
            s.previous[j] = c.history[j]
        # the launch's first state is the previous launch's last, which no launch has
        # folded into a cycle yet
        cycle, walls = metrics.fold_step(c.cycle, c.walls, params, i, s.q, s.v, s.acc, W_t, W_b, sin_g, d, dt)
        s.cycle = cycle
        s.walls = walls
        s.guess = corrector.extrapolate(s.acc, s.previous)
        s.iterations = 0
        s.evals = 0
        s.maxiter_steps = 0
        s.bracketed = 0
        s.state = RUNNING
        if s.n >= s.n_end:
            s.state = DONE
        return s

    return start_lane
