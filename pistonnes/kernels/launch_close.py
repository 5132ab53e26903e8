"""The close of one launch of the integrator kernel for one lane (kernels/lane.py), once
its time loop has stopped: the counters into ``stats``, a diverged design flagged, and
otherwise, at the cycle's last slice, the cycle's metrics into the per-cycle ``series``
(kernels/metrics.py) and the state and the cycle so far into the carry for the next
launch. It runs after the loop, once per launch, so that its stores (and their addresses)
stay out of the loop's registers."""

import warp as wp

from pistonnes.kernels.cache import built_once
from pistonnes.kernels.lane import DIVERGED, carry_struct, lane_struct
from pistonnes.kernels.metrics import build as build_metrics
from pistonnes.model.layout import FLAG_DIVERGED, S_BRACKETED, S_EVALS, S_MAXITER_STEPS, S_STEPS, Model

f32 = wp.float32
f64 = wp.float64


@built_once
def build(real, model: Model, order: int):
    """close_launch for ``model`` in floating-point type ``real`` and a predictor of
    ``order``."""
    metrics = build_metrics(real, model)
    Carry = carry_struct(real, model)
    Lane = lane_struct(real, model.shape, order)

    @wp.func
    def close_launch(
        lane: Lane,
        i: int,
        k: int,
        closes: int,
        carry: wp.array(dtype=Carry),
        stats: wp.array2d(dtype=f64),
        flags: wp.array(dtype=wp.int32),
        series: wp.array3d(dtype=f32),
    ):
        """Fold a lane's counters into stats[i] (force evaluations, steps that ran out of
        iterations and bracketed ones added; the step reached set), flag design i
        FLAG_DIVERGED if it diverged, and otherwise write its cycle k into ``series`` when
        this launch ``closes`` the cycle (its last slice), and carry the state and the
        cycle so far on in carry[i]."""
        s = lane
        stats[i, wp.static(S_EVALS)] = stats[i, wp.static(S_EVALS)] + f64(s.evals)
        stats[i, wp.static(S_MAXITER_STEPS)] = stats[i, wp.static(S_MAXITER_STEPS)] + f64(s.maxiter_steps)
        stats[i, wp.static(S_STEPS)] = f64(s.n)
        stats[i, wp.static(S_BRACKETED)] = stats[i, wp.static(S_BRACKETED)] + f64(s.bracketed)
        if s.state == DIVERGED:
            flags[i] = wp.int32(FLAG_DIVERGED)
        else:
            if closes != 0:
                metrics.record_cycle(series, i, k, s.cycle)
            c = Carry()
            c.q = s.q
            c.v = s.v
            c.acc = s.acc
            for j in range(wp.static(order)):
                c.history[j] = s.previous[j]
            c.walls = s.walls
            c.cycle = s.cycle
            carry[i] = c

    return close_launch
