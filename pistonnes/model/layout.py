"""Column layouts shared by the kernels and the host code (no Warp, no I/O here).

A **model** (:class:`Model`) is the piston in its clearance with a contact law at its
skirt corners (``CONTACTS``: pistonnes.model.contacts) and n absorbers of one type on its
pin (``ABSORBERS``: pistonnes.model.absorbers): the 2-DOF baseline has none, the
one-pendulum model of the seed one, an n-pendulum model n, each with its own parameters.
Everything the kernels and the host code need to know of a model comes from it: the
per-design parameter row, the state's size, the per-cycle series, the statistics and the
recorded history. A new contact law or absorber type is one kernel module
(pistonnes/kernels) and its entry in its registry, which names its columns.

A batch of designs is a [n_designs, len(model.params)] array of per-design parameters,
an operating-point index per design, and the operating points' drive tables. The
kernels return a [n_designs, model.n_stats] array of cycle statistics and a flag per
design.

**Layout rule.** The first absorber sits where the one-pendulum model has always had
it; absorbers 2..n append one block each at the end of every layout (parameter row,
series, stats, history). So the one-pendulum layout is the one the module constants
below describe (PARAMS, SERIES, N_STATS, HISTORY), the counters (S_BORE_MIN .. S_BRACKETED)
sit at the same columns in every model, and the 2-DOF baseline keeps the one-pendulum
layout with its absorber slot unused (zero in the series and the history; its
absorber parameters are not read). A model of two or more absorbers names each
absorber's columns with its number, ``k_t_1``, ``k_t_2``, ``gamma_peak_2`` (Model.column);
models of at most one keep the plain names.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

from pistonnes.model.absorbers import ABSORBERS, DEFAULT_ABSORBER, AbsorberType
from pistonnes.model.contacts import CONTACTS, DEFAULT_CONTACT, ContactLaw
from pistonnes.model.metrics import PISTON, piston_metrics, table, units_of

# The piston's own parameters, SI: with the contact law's they define the 2-DOF baseline.
PISTON_GEOMETRY = (
    "m_pis",  # piston mass [kg]
    "m_pin",  # pin mass [kg]
    "I_pis",  # piston inertia about its CG [kg m^2]
    "a",  # skirt top to pin [m]
    "b",  # skirt top to CG [m]
    "L",  # skirt length [m]
    "C_p",  # pin offset [m]
    "C_g",  # CG offset [m]
    "clearance",  # radial clearance [m]
)
BORE = "bore"  # cylinder bore [m], for the absorbers' bore check
MAX_ABSORBERS = 8  # the kernels unroll their loops over the absorbers

# Per-cycle metrics of the piston (MODEL.md §6), (name, unit) in the order of their series
# columns: pistonnes.model.metrics's table, which says what each one is.
PISTON_METRICS = units_of(piston_metrics())
for _metric in table():
    if _metric.owner != PISTON and _metric.owner not in ABSORBERS:
        raise ValueError(
            f"metric {_metric.name!r}: owner {_metric.owner!r}: expected piston or one of {', '.join(ABSORBERS)}"
        )
# after each cycle's metrics, the series holds the absorber masses' largest distance from
# the cylinder axis [m] (the bore margin of the cycle is bore/2 minus it)
EXCURSION = "excursion"

# stats[i, :] (float64), from the series of design i over its evaluation window
# (kernels/series.py) and the integrator's counters:
MEAN, STD, SE = 0, 1, 2  # stats[i, 3 m + MEAN]: metric m's mean over the window, its
# standard deviation (ddof = 1) and the standard error of the mean (cycles correlated)
_FIRST_METRICS = len(PISTON_METRICS) + len(ABSORBERS["pendulum"].metrics)  # before the counters: 11
S_BORE_MIN = 3 * _FIRST_METRICS  # smallest bore margin over the evaluation window [m]
S_CYCLES = S_BORE_MIN + 1  # evaluation cycles in the window
S_WARMUP = S_CYCLES + 1  # warm-up cycles before the window (the window's first cycle)
S_STATIONARY = S_WARMUP + 1  # 1 when the design was found stationary within its budget, else 0
S_EVALS = S_STATIONARY + 1  # force evaluations (corrector iterations) in all steps
S_MAXITER_STEPS = S_EVALS + 1  # steps that ended at max_iter without converging
S_STEPS = S_MAXITER_STEPS + 1  # steps integrated (warm-up, window and any cycle after it)
S_BRACKETED = S_STEPS + 1  # steps whose corrector stalled and was bracketed (converged or not)
S_LOCKED = S_BRACKETED + 1  # window cycles in which every pendulum's peak angle repeated the cycle before's
S_LOCKED_END = S_LOCKED + 1  # 1 when the window's last LOCK_RUN cycles were all locked, else 0
_COUNTERS_END = S_LOCKED_END + 1  # the extra absorbers' metrics follow, 3 columns each

# flags[i]
FLAG_OK = 0
FLAG_DIVERGED = 1  # a state became non-finite or |e| > DIVERGENCE_FACTOR * clearance
DIVERGENCE_FACTOR = 100.0

# history[i, record, field], written every `stride` steps when recording: the state
# (q, q_dot, q_dd of e_t, e_b and the first absorber), the corner loads, the iterations
_PISTON_COORDINATES = (("e_t", "m"), ("e_b", "m"))
_LOADS = (("W_tT", "N"), ("W_tA", "N"), ("W_bT", "N"), ("W_bA", "N"), ("iterations", "1"))


def _rates(name: str, unit: str) -> tuple[tuple[str, str], ...]:
    """A coordinate, its rate and its acceleration, with units."""
    return (name, unit), (name + "_d", unit + "/s"), (name + "_dd", unit + "/s^2")


@dataclass(frozen=True)
class Model:
    """The piston, its contact law and ``absorbers`` absorbers of one type on its pin.

    absorbers: 0 for the 2-DOF baseline, 1 for the one-pendulum model, up to MAX_ABSORBERS.
    absorber, contact: keys of ABSORBERS and CONTACTS.

    The kernels are built for one model (its loops over the absorbers unrolled); the
    state is q = (e_t, e_b, q_1 .. q_n) [m, m, then the absorbers' coordinates], of
    ``dofs`` components (the baseline keeps an unused one: see the layout rule).
    """

    absorbers: int = 1
    absorber: str = DEFAULT_ABSORBER
    contact: str = DEFAULT_CONTACT

    def __post_init__(self):
        n = self.absorbers
        if isinstance(n, bool) or not isinstance(n, int) or not 0 <= n <= MAX_ABSORBERS:
            raise ValueError(f"model absorbers = {n}: expected an integer from 0 to {MAX_ABSORBERS}")
        if self.absorber not in ABSORBERS:
            raise ValueError(f"model absorber = {self.absorber}: expected one of {', '.join(ABSORBERS)}")
        if self.contact not in CONTACTS:
            raise ValueError(f"model contact = {self.contact}: expected one of {', '.join(CONTACTS)}")

    @property
    def name(self) -> str:
        """'2dof', '3dof', '4dof', ... (degrees of freedom), with the absorber type
        and the contact law where they are not the defaults."""
        defaults = ((self.absorber, DEFAULT_ABSORBER), (self.contact, DEFAULT_CONTACT))
        tags = [t for t, default in defaults if t != default]
        return "_".join([f"{2 + self.absorbers}dof", *tags])

    @property
    def slots(self) -> int:
        """Absorber places in the layouts: the absorbers, or one unused for the baseline."""
        return max(self.absorbers, 1)

    @property
    def dofs(self) -> int:
        """Components of the state vector q (the baseline's third is always zero)."""
        return 2 + self.slots

    @property
    def shape(self) -> Model:
        """The model whose layouts (arrays, structs) this one uses: itself, or for the
        2-DOF baseline the one-absorber model, whose absorber place it leaves unused."""
        return Model(absorbers=self.slots, absorber=self.absorber, contact=self.contact)

    @property
    def baseline(self) -> Model:
        """The 2-DOF baseline of this model: the piston alone, with the same contact law
        (and, for its unused place in the layouts, the same absorber type)."""
        return Model(absorbers=0, absorber=self.absorber, contact=self.contact)

    @property
    def kind(self) -> AbsorberType:
        """The absorbers' type (its registry entry)."""
        return ABSORBERS[self.absorber]

    @property
    def contact_kind(self) -> ContactLaw:
        """The contact law (its registry entry)."""
        return CONTACTS[self.contact]

    def column(self, base: str, j: int) -> str:
        """Name of absorber j's (1 .. slots) column ``base`` (a parameter, metric or
        history field of its type): ``base`` in models of at most one absorber, else
        ``base_j``."""
        if not 1 <= j <= self.slots:
            raise ValueError(f"absorber {j}: expected 1 to {self.slots}")
        return base if self.slots == 1 else f"{base}_{j}"

    # parameter rows

    @cached_property
    def params(self) -> tuple[str, ...]:
        """The per-design parameter row: piston, contact law, absorber 1, bore, absorbers 2..n."""
        block = self.kind.param_names
        first = tuple(self.column(p, 1) for p in block)
        rest = tuple(self.column(p, j) for j in range(2, self.slots + 1) for p in block)
        return (*PISTON_GEOMETRY, *self.contact_kind.param_names, *first, BORE, *rest)

    @cached_property
    def P(self) -> dict[str, int]:
        """Column of each parameter in the row."""
        return {name: i for i, name in enumerate(self.params)}

    def absorber_params(self, j: int) -> dict[str, int]:
        """{parameter of the absorber type: its column} for absorber j (1 .. slots)."""
        return {p: self.P[self.column(p, j)] for p in self.kind.param_names}

    @property
    def piston_params(self) -> tuple[str, ...]:
        """The parameters the 2-DOF baseline reads (with the bore)."""
        return (*PISTON_GEOMETRY, *self.contact_kind.param_names)

    # per-cycle series and statistics

    @cached_property
    def metrics(self) -> tuple[tuple[str, str], ...]:
        """(name, unit) of every per-cycle metric, in the order of the series (the
        excursion left out): the piston's, absorber 1's, then absorbers 2..n's."""
        own = self.kind.metrics
        return (
            *PISTON_METRICS,
            *((self.column(m, 1), u) for m, u in own),
            *((self.column(m, j), u) for j in range(2, self.slots + 1) for m, u in own),
        )

    @cached_property
    def metric_names(self) -> tuple[str, ...]:
        return tuple(m for m, _ in self.metrics)

    @property
    def n_metrics(self) -> int:
        return len(self.metrics)

    @cached_property
    def series(self) -> tuple[str, ...]:
        """Columns of series[i, k, :] (float32): the metrics of the piston and absorber 1,
        the excursion, then the metrics of absorbers 2..n."""
        first = len(PISTON_METRICS) + len(self.kind.metrics)
        return (*self.metric_names[:first], EXCURSION, *self.metric_names[first:])

    @property
    def n_series(self) -> int:
        return len(self.series)

    @property
    def series_bytes(self) -> int:
        """Device memory a design takes per engine cycle of its series [B]."""
        return 4 * self.n_series

    def series_column(self, name: str) -> int:
        return self.series.index(name)

    def stat_column(self, metric: str, which: int) -> int:
        """Column of stats holding ``which`` (MEAN, STD or SE) of a metric of metric_names:
        the piston's and absorber 1's before the counters, absorbers 2..n's after them."""
        m = self.metric_names.index(metric)
        first = len(PISTON_METRICS) + len(self.kind.metrics)
        return 3 * m + which if m < first else _COUNTERS_END + 3 * (m - first) + which

    @property
    def n_stats(self) -> int:
        return _COUNTERS_END + 3 * (self.n_metrics - len(PISTON_METRICS) - len(self.kind.metrics))

    # recorded histories

    @cached_property
    def history(self) -> tuple[tuple[str, str], ...]:
        """(name, unit) of history[i, record, :]: q, q_dot and q_dd of e_t, e_b and
        absorber 1, the corner loads, the corrector's iterations, then absorbers 2..n's
        coordinate, rate and acceleration."""
        own = _rates(*self.kind.coordinate)
        coords = [_rates(*c) for c in _PISTON_COORDINATES] + [tuple((self.column(f, 1), u) for f, u in own)]
        states = tuple(c[level] for level in range(3) for c in coords)
        rest = tuple((self.column(f, j), u) for j in range(2, self.slots + 1) for f, u in own)
        return (*states, *_LOADS, *rest)

    @cached_property
    def H(self) -> dict[str, int]:
        return {name: i for i, (name, _) in enumerate(self.history)}

    @property
    def n_history(self) -> int:
        return len(self.history)

    def history_columns(self, k: int) -> tuple[int, int, int]:
        """History columns of state component k (0 .. dofs - 1): its value, rate and
        acceleration."""
        if k < 3:
            return k, 3 + k, 6 + k
        first = 9 + len(_LOADS) + 3 * (k - 3)
        return first, first + 1, first + 2


BASELINE = Model(absorbers=0)  # the 2-DOF piston
ONE_PENDULUM = Model(absorbers=1)  # the seed's 3-DOF piston with its pendulum


def pendulums(n: int) -> Model:
    """The piston with n pendulums on its pin (0: the 2-DOF baseline)."""
    return Model(absorbers=n)


# The one-pendulum model's layout (the baseline's too), where one pendulum is meant; a Model's
# own properties give any model's.
PARAMS = ONE_PENDULUM.params
P = ONE_PENDULUM.P
METRICS = ONE_PENDULUM.metrics
METRIC_NAMES = ONE_PENDULUM.metric_names
N_METRICS = ONE_PENDULUM.n_metrics
SERIES = ONE_PENDULUM.series
N_SERIES = ONE_PENDULUM.n_series
SERIES_BYTES = ONE_PENDULUM.series_bytes  # device memory a design takes per engine cycle of its series
N_STATS = ONE_PENDULUM.n_stats
HISTORY = ONE_PENDULUM.history
H = ONE_PENDULUM.H


def stat_column(metric: str, which: int) -> int:
    """Column of stats holding ``which`` (MEAN, STD or SE) of a metric of METRIC_NAMES
    (the one-pendulum model's; Model.stat_column for any model)."""
    return ONE_PENDULUM.stat_column(metric, which)
