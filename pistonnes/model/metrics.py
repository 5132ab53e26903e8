"""The per-cycle metrics, in one table: every other list of them is derived from it.

Each :class:`Metric` of ``TABLE`` says what one criterion of an engine cycle is (its
name, SI unit and meaning, MODEL.md §6), how the kernel folds a cycle's steps into it
(``accumulation``), and what the layers above do with it: whether the improvement over
the 2-DOF baseline is computed for it (``improved``: a criterion of the maps, of
``pistonnes best`` and of the robust objectives' ``dV_``), whether lower is better,
whether the stationarity check watches it, and the words, symbol and unit a person reads.

Derived from the table, and nowhere else written down:

- the series and statistics columns (``pistonnes.model.layout``: ``PISTON_METRICS``,
  each absorber type's ``Kind.metrics``, and so every model's series and stats);
- the columns the kernel writes for each cycle (``pistonnes.kernels.metrics``: the
  ``Cycle`` struct holds the metrics a kernel accumulates, one field each, named as here;
  tests/test_metric_registry.py checks that it records exactly these, in this order);
- the stationarity check's watched metrics and the counts (``pistonnes.kernels.series``);
- the improvements (``pistonnes.analysis.estimates.IMPROVED``), the maps' criteria
  (``pistonnes.config.plots.CRITERIA``), ``pistonnes best``'s criteria, the robust
  objectives' metrics (``pistonnes.analysis.objectives.METRICS``), the Parquet units
  (``pistonnes.io.parquet.UNITS``) and the display names (``pistonnes.model.display``).

**Order.** A metric's *series slot* is its place in the table among its owner's metrics:
the piston's metrics take the first columns of every model's series and statistics in
the table's order, then each absorber's metrics (layout.Model.series_column). A
*derived* metric (``derived_from``) is the sum or the maximum of other metrics of the
same owner over the same cycle: the kernel writes it after them, from their values, with
no Warp code of its own (kernels/metrics.py, ``record_derived``).

**Adding a metric.** One entry here. A metric the kernel accumulates step by step also
needs its field and its update in kernels/metrics.py (the ``Cycle`` struct, ``new_cycle``,
``accumulate`` and ``record_cycle``, whose column comes from the table); a derived one
needs nothing else. :func:`register` appends one for a test or a plug-in, before the
layout is read (pistonnes.model.layout reads the table when it is imported).

Numbers only: no Warp, no pandas. May import nothing of pistonnes.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass

MAX, SUM, COUNT = "max", "sum", "count"  # how a cycle's steps fold into a metric
ACCUMULATIONS = (MAX, SUM, COUNT)
PISTON = "piston"  # the owner of the piston's metrics; an absorber type's are owned by its name


@dataclass(frozen=True)
class Metric:
    """One per-cycle metric.

    name: its dataset column (and the kernel's ``Cycle`` field); numbered per absorber in
        models of several (``gamma_peak_2``: layout.Model.column).
    unit: its SI unit in the datasets ("1/cycle" for a count per cycle).
    meaning: one line, MODEL.md §6's definition.
    accumulation: how the steps of a cycle fold into it: MAX (largest value, kept in
        float32), SUM (float64 while the cycle runs) or COUNT (events, int32); for a
        derived metric, SUM or MAX of ``derived_from``.
    words, symbol, shown_unit, scale: how a person reads it (model.display): shown value
        = dataset value x scale, in ``shown_unit``.
    owner: PISTON, or the absorber type (a key of layout.ABSORBERS) whose every absorber
        has one.
    improved: the improvement dV [%] over the 2-DOF baseline is computed for it (seed
        eq. 10): a criterion of the maps, of ``pistonnes best`` and of dV_ objectives.
    lower_is_better: a smaller value is a better design (every impact criterion); False
        for a diagnostic without a better direction (a pendulum's peak angle).
    watched: the stationarity check compares its window and check-window means.
    spread_watched: the check also rejects a window whose cycle-to-cycle spread has
        collapsed (a pendulum locking into a periodic orbit); implies ``watched``.
    derived_from: the metrics (of the same owner, earlier in the table) that it is the
        SUM or MAX of, cycle by cycle; empty for a metric the kernel accumulates.
    """

    name: str
    unit: str
    meaning: str
    accumulation: str
    words: str
    symbol: str = ""
    shown_unit: str = ""
    scale: float = 1.0
    owner: str = PISTON
    improved: bool = False
    lower_is_better: bool = True
    watched: bool = False
    spread_watched: bool = False
    derived_from: tuple[str, ...] = ()

    @property
    def derived(self) -> bool:
        return bool(self.derived_from)


DEGREES = 180.0 / math.pi

TABLE: tuple[Metric, ...] = (
    Metric(
        "severity_top", "m/s^2", "max |e_t_dd| over the cycle", MAX,
        words="severity at the skirt top", symbol="S_t", shown_unit="m/s²", improved=True, watched=True,
    ),
    Metric(
        "severity_bottom", "m/s^2", "max |e_b_dd| over the cycle", MAX,
        words="severity at the skirt bottom", symbol="S_b", shown_unit="m/s²", improved=True, watched=True,
    ),
    Metric(
        "impacts_top", "1/cycle", "side-to-side translations of the skirt top (onsets opposite the last wall)", COUNT,
        words="impacts at the skirt top", symbol="I_t", shown_unit="1/cycle", improved=True,
    ),
    Metric(
        "impacts_bottom", "1/cycle", "side-to-side translations of the skirt bottom", COUNT,
        words="impacts at the skirt bottom", symbol="I_b", shown_unit="1/cycle", improved=True,
    ),
    Metric(
        "contacts_top", "1/cycle", "contact onsets at the skirt top, either wall", COUNT,
        words="contact onsets at the skirt top", shown_unit="1/cycle",
    ),
    Metric(
        "contacts_bottom", "1/cycle", "contact onsets at the skirt bottom, either wall", COUNT,
        words="contact onsets at the skirt bottom", shown_unit="1/cycle",
    ),
    Metric(
        "energy", "J/cycle", "sum over corners of the integral of W d(delta), trapezoidal", SUM,
        words="energy transferred to the liner", symbol="E", shown_unit="mJ/cycle", scale=1e3, improved=True,
        watched=True,
    ),
    Metric(
        "slap_ke", "J/cycle", "sum of 1/2 m_eq delta_dot^2 at contact onsets", SUM,
        words="slap kinetic energy", shown_unit="mJ/cycle", scale=1e3,
    ),
    Metric(
        "force_peak", "N", "largest corner load", MAX,
        words="peak contact force", shown_unit="N",
    ),
    Metric(
        "gamma_peak", "rad", "max |gamma| of the pendulum", MAX,
        words="peak pendulum angle", shown_unit="deg", scale=DEGREES, owner="pendulum", lower_is_better=False,
        watched=True, spread_watched=True,
    ),
    Metric(
        "rel_angle_peak", "rad", "max |gamma - beta| of the pendulum", MAX,
        words="peak relative angle", shown_unit="deg", scale=DEGREES, owner="pendulum", lower_is_better=False,
        watched=True, spread_watched=True,
    ),
)  # fmt: skip

_read = False  # set once the table has been read: register() then refuses


def table() -> tuple[Metric, ...]:
    """Every metric, in the table's order (the registered ones last)."""
    global _read
    _read = True
    return TABLE


def owned_by(owner: str) -> tuple[Metric, ...]:
    """The metrics of ``owner`` (PISTON or an absorber type), in the table's order: the
    order of their series slots."""
    return tuple(m for m in table() if m.owner == owner)


def piston_metrics() -> tuple[Metric, ...]:
    return owned_by(PISTON)


def units_of(metrics: tuple[Metric, ...]) -> tuple[tuple[str, str], ...]:
    """(name, unit) of each metric: the layout's form (pistonnes.model.layout)."""
    return tuple((m.name, m.unit) for m in metrics)


def metric(name: str) -> Metric:
    """The table's entry of a metric's plain name (``gamma_peak``, not ``gamma_peak_2``)."""
    for m in table():
        if m.name == name:
            return m
    raise KeyError(f"metric {name!r}: expected one of {', '.join(m.name for m in table())}")


def criteria() -> tuple[str, ...]:
    """The metrics whose improvement over the 2-DOF baseline is computed (``dV_<name>``),
    in the table's order: what the maps draw and ``pistonnes best`` ranks by."""
    return tuple(m.name for m in table() if m.improved)


def is_count(m: Metric) -> bool:
    """Whether a metric counts events (a count, or the sum of counts): its standard error
    takes a floor where it never changed (kernels/series.py)."""
    if m.derived:
        return m.accumulation == SUM and all(is_count(metric(s)) for s in m.derived_from)
    return m.accumulation == COUNT


def check(metrics: tuple[Metric, ...]) -> None:
    """Raise ValueError, one line, where the table contradicts itself."""
    seen: dict[str, Metric] = {}
    for m in metrics:
        where = f"metric {m.name!r}"
        if not m.name.isidentifier() or m.name in seen:
            raise ValueError(f"{where}: expected a new identifier")
        if m.accumulation not in ACCUMULATIONS:
            raise ValueError(f"{where}: accumulation {m.accumulation!r}: expected one of {', '.join(ACCUMULATIONS)}")
        if not m.unit or not m.words:
            raise ValueError(f"{where}: expected a unit and words")
        if m.improved and not m.lower_is_better:
            raise ValueError(f"{where}: an improvement 100 (V_2dof - V)/V_2dof needs lower_is_better")
        if m.spread_watched and not m.watched:
            raise ValueError(f"{where}: spread_watched needs watched")
        if m.derived:
            if m.accumulation not in (SUM, MAX):
                raise ValueError(f"{where}: a derived metric is the sum or the maximum of others")
            if m.owner != PISTON:
                raise ValueError(f"{where}: derived metrics are the piston's")
            for source in m.derived_from:
                if source not in seen or seen[source].owner != m.owner or seen[source].derived:
                    raise ValueError(
                        f"{where}: derived from {source!r}: expected an accumulated metric of {m.owner} before it"
                    )
        seen[m.name] = m


def register(m: Metric) -> None:
    """Append a metric to the table (a test's toy metric, a plug-in's), before anything
    has read it: the layout, the kernels and the lists above derive theirs once, on
    import. Raises RuntimeError after that, ValueError where the entry is inconsistent.

    It holds in this process only: a spawned worker (the drawing pool's, the processes
    executor's, a Ray actor) imports pistonnes afresh, without it. A metric meant to stay
    is an entry of TABLE."""
    global TABLE
    if _read or "pistonnes.model.layout" in sys.modules:
        raise RuntimeError(
            f"metric {m.name!r}: register it before pistonnes.model.layout is imported (the table has been read)"
        )
    check((*TABLE, m))
    TABLE = (*TABLE, m)


check(TABLE)
