"""A per-design parameter as the registries describe it (:class:`Parameter`), and the
checks that say which values it admits.

A check takes a value and returns None when it is admissible, else the phrase that
completes "expected ..." in the config's one-line errors (pistonnes.config.sections
writes them: ``[piston] k_H = -1.0: expected a number > 0 (N/m^1.5)``). The config's own
keys and the parameters of a contact law (pistonnes.model.contacts) use the same checks.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

Check = Callable[[Any], "str | None"]


def positive(v):
    return None if v > 0 else "a number > 0"


def nonnegative(v):
    return None if v >= 0 else "a number >= 0"


def between(lo, hi):
    def check(v):
        return None if lo <= v <= hi else f"a number in [{lo:g}, {hi:g}]"

    return check


def integer_from(lo, hi):
    def check(v):
        return None if lo <= v <= hi else f"an integer from {lo} to {hi}"

    return check


def below(hi):
    def check(v):
        return None if v < hi else f"a number < {hi:g}"

    return check


def at_least(lo):
    def check(v):
        return None if v >= lo else f"an integer >= {lo}"

    return check


def one_of(*choices):
    def check(v):
        return None if v in choices else "one of " + ", ".join(repr(c) for c in choices)

    return check


@dataclass(frozen=True)
class Parameter:
    """One per-design parameter of a contact law or an absorber type, a column of the
    design row (layout.Model.params) under its ``name``.

    name: its config key and dataset column; unit: SI, as the config schema and the
    Parquet files write it (``N/m^1.5``; ``-`` for a dimensionless one). A contact
    law's parameters are keys of ``[piston]``, so they also carry what the config
    schema needs: ``default`` (SI), ``doc`` (one line: its meaning) and ``checks``
    (the values it admits, the checks above). An absorber type's are the keys of its
    own config section (``[absorber]``: pistonnes.config.sections.Absorber), which
    holds their defaults and meanings.
    """

    name: str
    unit: str
    default: float | None = None
    doc: str = ""
    checks: tuple[Check, ...] = ()
