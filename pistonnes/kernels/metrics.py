"""Impact criteria accumulated step by step inside the kernel (MODEL.md §6).

Per design, a :class:`Cycle` holds the current cycle's running values and a
:class:`Walls` the contact history that spans cycles. At the end of every engine cycle,
warm-up included, the cycle's values are written to the design's row of the per-cycle
``series`` [n, K, model.n_series] (float32: 48 bytes a cycle for one pendulum, 8 more
for each further one), from which kernels/series.py
decides when the design is stationary and computes its statistics; memory is O(designs
x cycles), whatever the number of steps. Sums (energy, slap energy) are float64 while a
cycle runs, whatever the integration precision; a cycle's maxima are rounded once to
float32 (6e-8 relative, far below the cycle-to-cycle scatter) and its counts are int32,
to keep the time loop's registers few.

Which metrics there are, their units, accumulations and series columns: the metrics
table (pistonnes.model.metrics). The Cycle struct holds each metric the kernel
accumulates, one field named as in the table (checked when it is built:
check_cycle_fields); record_cycle writes each at the table's column, and the table's
derived metrics (sums or maxima of others) after them with no code of their own.

Definitions, per cycle and per skirt end (top t, bottom b):
- severity: max |e_dd| [m/s^2];
- contacts: contact onsets, a step where the end is past the clearance on a wall it was
  not on at the previous step;
- impacts: side-to-side translations, onsets on the wall opposite to the one that end
  last touched;
- energy: sum over corners of int W d(delta) = int W delta_dot dt [J], trapezoidal;
- slap_ke: sum of 1/2 m_eq delta_dot^2 at onsets [J], delta_dot at the first step in contact;
- force_peak: largest corner load W [N];
- the absorbers' own (their module's ``record``; absorber_pendulum.py): per pendulum j,
  gamma_peak: max |gamma_j|, rel_angle_peak: max |gamma_j - beta| [rad]; and the bore
  margin B/2 - |e_pin + C_p - L_j sin(gamma_j)| [m], the smallest over all pendulums.
"""

from types import SimpleNamespace

import warp as wp

from pistonnes.kernels import models
from pistonnes.kernels.cache import built_once
from pistonnes.kernels.eom import design_struct
from pistonnes.model.layout import Model
from pistonnes.model.metrics import COUNT, MAX, SUM, piston_metrics

f32 = wp.float32
f64 = wp.float64

# the type a Cycle field holds a metric in while the cycle runs, by its accumulation
FIELD_TYPES = {MAX: f32, COUNT: wp.int32, SUM: f64}


@built_once
def structs(real, shape: Model):
    """Cycle and Walls of the models sharing ``shape`` (layout.Model.shape)."""
    own = models.absorber_type(shape).structs(real, shape.slots)

    @wp.struct
    class Cycle:
        # maxima are kept in float32 (a selection, not a sum: the cycle's maximum rounded
        # once to float32, 6e-8 relative) and counts in int32, so that the cycle's values
        # take 14 registers of the time loop instead of 24; the sums stay float64
        severity_top: f32
        severity_bottom: f32
        impacts_top: int
        impacts_bottom: int
        contacts_top: int
        contacts_bottom: int
        energy: f64
        slap_ke: f64
        force_peak: f32
        absorber: own.Peaks  # the absorbers' metrics and their largest distance from the axis [m]

    @wp.struct
    class Walls:
        side_top: int  # +1 on the thrust wall, -1 on the anti-thrust wall, 0 free
        side_bottom: int
        last_top: int  # the wall last touched, 0 before the first contact
        last_bottom: int
        power: f64  # sum of W delta_dot at the previous step [W]

    check_cycle_fields(Cycle)
    return SimpleNamespace(Cycle=Cycle, Walls=Walls)


def accumulated() -> tuple:
    """The piston's metrics that the kernel accumulates step by step (the derived ones
    left out), in the metrics table's order: the Cycle struct's fields."""
    return tuple(m for m in piston_metrics() if not m.derived)


def check_cycle_fields(Cycle) -> None:
    """Raise RuntimeError, one line, unless the Cycle struct holds exactly the accumulated
    metrics, in the table's order, each in its accumulation's type (FIELD_TYPES), then
    the absorbers' ``absorber``: a metric of the table without its Warp code (or Warp
    code left after its entry went) fails here, when the kernels are built."""
    fields = [(name, var.type) for name, var in Cycle.vars.items() if name != "absorber"]
    wanted = [(m.name, FIELD_TYPES[m.accumulation]) for m in accumulated()]
    if fields != wanted:
        names = ", ".join(f"{n}: {t.__name__}" for n, t in wanted)
        raise RuntimeError(
            f"kernels/metrics.py's Cycle holds {', '.join(n for n, _ in fields)}; the metrics table "
            f"(pistonnes.model.metrics) asks for {names}: add each metric's field, its zero in new_cycle, "
            "its update in accumulate and its line in record_cycle"
        )


@built_once
def derived_writer(model: Model):
    """The Warp function ``record_derived(series, i, k)`` that writes cycle k's derived
    metrics of design i (the metrics table's ``derived_from``: the sum or the maximum of
    other metrics of the cycle; there must be at least one) from the values already in
    the series [n, K, model.n_series] (float32)."""
    derived = tuple(m for m in piston_metrics() if m.derived)
    assert derived, "the metrics table has no derived metric"
    targets = tuple(model.series_column(m.name) for m in derived)
    sources = tuple(tuple(model.series_column(s) for s in m.derived_from) for m in derived)
    takes_max = tuple(m.accumulation == MAX for m in derived)

    @wp.func
    def record_derived(series: wp.array3d(dtype=f32), i: int, k: int):
        for d in range(wp.static(len(derived))):
            value = series[i, k, wp.static(sources[d][0])]
            for j in range(wp.static(len(sources[d]) - 1)):
                x = series[i, k, wp.static(sources[d][j + 1])]
                if wp.static(takes_max[d]):
                    value = wp.max(value, x)
                else:
                    value = value + x
            series[i, k, wp.static(targets[d])] = value

    return record_derived


@built_once
def build(real, model: Model):
    """Metric accumulation for ``model`` with states in floating-point type ``real``."""
    cycle_structs = structs(real, model.shape)
    absorbers = models.absorber_type(model).build(real, model)
    Cycle, Walls = cycle_structs.Cycle, cycle_structs.Walls
    Design = design_struct(real, model.shape)
    state = wp.types.vector(model.dofs, real)
    column = model.P  # the design row's column of each parameter

    @wp.func
    def new_cycle() -> Cycle:
        c = Cycle()
        c.severity_top = f32(0.0)
        c.severity_bottom = f32(0.0)
        c.impacts_top = 0
        c.impacts_bottom = 0
        c.contacts_top = 0
        c.contacts_bottom = 0
        c.energy = f64(0.0)
        c.slap_ke = f64(0.0)
        c.force_peak = f32(0.0)
        c.absorber = absorbers.new_peaks()
        return c

    @wp.func
    def new_walls() -> Walls:
        w = Walls()
        w.side_top = 0
        w.side_bottom = 0
        w.last_top = 0
        w.last_bottom = 0
        w.power = f64(0.0)
        return w

    @wp.func
    def wall_side(e: f64, clearance: f64) -> int:
        side = 0
        if e > clearance:
            side = 1
        elif e < -clearance:
            side = -1
        return side

    @wp.func
    def accumulate(
        c: Cycle,
        w: Walls,
        params: wp.array2d(dtype=real),
        i: int,
        q: state,
        e_t_d: real,
        e_b_d: real,
        e_t_dd: real,
        e_b_dd: real,
        W_t: real,
        W_b: real,
        sines: absorbers.vec,
        clearance: real,
        inv_L: real,
        a: real,
        C_p: real,
        absorber: absorbers.Constants,
        dt: real,
    ):
        """Fold the state at one step into the cycle's values; returns (cycle, walls).
        SI: state q (eccentricities [m], then the absorbers' coordinates), rates [m/s],
        accelerations [m/s^2], loads [N], the absorbers' sines and constants, dt [s]."""
        e_t = q[0]
        e_b = q[1]
        r = c
        s = w
        r.severity_top = wp.max(r.severity_top, f32(wp.abs(e_t_dd)))
        r.severity_bottom = wp.max(r.severity_bottom, f32(wp.abs(e_b_dd)))
        r.force_peak = wp.max(r.force_peak, f32(wp.max(W_t, W_b)))

        side_t = wall_side(f64(e_t), f64(clearance))
        side_b = wall_side(f64(e_b), f64(clearance))
        rate_t = f64(side_t) * f64(e_t_d)  # delta_dot of the loaded corner, 0 when free
        rate_b = f64(side_b) * f64(e_b_d)
        if side_t != 0 and side_t != s.side_top:
            m_eq = f64(params[i, wp.static(column["m_pis"])] + params[i, wp.static(column["m_pin"])])
            r.contacts_top = r.contacts_top + 1
            r.slap_ke = r.slap_ke + f64(0.5) * m_eq * rate_t * rate_t
            if s.last_top != 0 and s.last_top != side_t:
                r.impacts_top = r.impacts_top + 1
            s.last_top = side_t
        if side_b != 0 and side_b != s.side_bottom:
            m_eq = f64(params[i, wp.static(column["m_pis"])] + params[i, wp.static(column["m_pin"])])
            r.contacts_bottom = r.contacts_bottom + 1
            r.slap_ke = r.slap_ke + f64(0.5) * m_eq * rate_b * rate_b
            if s.last_bottom != 0 and s.last_bottom != side_b:
                r.impacts_bottom = r.impacts_bottom + 1
            s.last_bottom = side_b
        s.side_top = side_t
        s.side_bottom = side_b

        power = f64(W_t) * rate_t + f64(W_b) * rate_b
        r.energy = r.energy + f64(0.5) * f64(dt) * (s.power + power)
        s.power = power

        r.absorber = absorbers.record(r.absorber, e_t, e_b, q, sines, inv_L, a, C_p, absorber)
        return r, s

    @wp.func
    def fold_step(
        cycle: Cycle,
        walls: Walls,
        params: wp.array2d(dtype=real),
        i: int,
        q: state,
        v: state,
        acc: state,
        W_t: real,
        W_b: real,
        sines: absorbers.vec,
        d: Design,
        dt: real,
    ):
        """The state of design i at one step (q [m, m, then rad], v [m/s, m/s, then
        rad/s], acc [m/s^2, m/s^2, then rad/s^2], skirt loads W_t, W_b [N], the absorbers'
        sines) folded into the cycle's metrics, with the design's constants d
        (eom.Design) and the step dt [s]: :func:`accumulate` of the state's pieces.
        Returns (cycle, walls)."""
        return accumulate(
            cycle, walls, params, i, q, v[0], v[1], acc[0], acc[1], W_t, W_b, sines,
            d.clearance, d.inv_L, d.a, d.C_p, d.absorber, dt,
        )  # fmt: skip

    # the series column of each metric (pistonnes.model.metrics's table order)
    at = {name: model.series_column(name) for name in model.metric_names}

    @wp.func
    def record_cycle(series: wp.array3d(dtype=f32), i: int, k: int, c: Cycle):
        """Cycle k's values into row i of ``series`` [n, K, model.n_series] (model.series
        order): each accumulated metric at its column, then the absorbers'."""
        series[i, k, wp.static(at["severity_top"])] = c.severity_top
        series[i, k, wp.static(at["severity_bottom"])] = c.severity_bottom
        series[i, k, wp.static(at["impacts_top"])] = f32(c.impacts_top)
        series[i, k, wp.static(at["impacts_bottom"])] = f32(c.impacts_bottom)
        series[i, k, wp.static(at["contacts_top"])] = f32(c.contacts_top)
        series[i, k, wp.static(at["contacts_bottom"])] = f32(c.contacts_bottom)
        series[i, k, wp.static(at["energy"])] = f32(c.energy)
        series[i, k, wp.static(at["slap_ke"])] = f32(c.slap_ke)
        series[i, k, wp.static(at["force_peak"])] = c.force_peak
        absorbers.write(series, i, k, c.absorber)

    record = record_cycle
    if any(m.derived for m in piston_metrics()):  # else the kernel is the one it was without them
        record_derived = derived_writer(model.shape)

        @wp.func
        def record_cycle_and_derived(series: wp.array3d(dtype=f32), i: int, k: int, c: Cycle):
            """record_cycle, then the derived metrics from the values it wrote."""
            record_cycle(series, i, k, c)
            record_derived(series, i, k)

        record = record_cycle_and_derived

    return SimpleNamespace(
        Cycle=Cycle,
        Walls=Walls,
        new_cycle=new_cycle,
        new_walls=new_walls,
        accumulate=accumulate,
        fold_step=fold_step,
        record_cycle=record,
    )
