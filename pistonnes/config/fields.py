"""How a config key is declared: a dataclass field carrying its default, unit (SI unless
the key's name says otherwise), one-line meaning and checks (pistonnes.model.parameters),
from which the default config file, the validation messages and the Parquet units come.
``field_of`` declares the key of a registry parameter (a contact law's, a key of
``[piston]``)."""

from __future__ import annotations

from dataclasses import field

from pistonnes.model.parameters import Check, Parameter


def param(default, unit: str, doc: str, *checks: Check, kind: type | None = None):
    """A config field: default, unit (SI unless the key says otherwise), meaning, checks."""
    kind = kind or type(default)
    if isinstance(default, (list, tuple)):
        return field(default=tuple(default), metadata=dict(unit=unit, doc=doc, checks=checks, kind=tuple))
    return field(default=default, metadata=dict(unit=unit, doc=doc, checks=checks, kind=kind))


def field_of(p: Parameter):
    """The config field of a registry parameter: a number, its default, unit, meaning and checks."""
    return param(float(p.default), p.unit, p.doc, *p.checks, kind=float)
