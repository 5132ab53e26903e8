"""The ``[piston]`` section: the piston's geometry, its contact law (``contact``, a name
of the registry pistonnes.model.contacts.CONTACTS) and that law's parameters.

The keys of the section depend on its law: ``contact = "hertz"`` (the default) takes
``k_H`` and ``zeta_H``, another law the parameters its registry entry declares, with
their units, defaults, meanings and checks. So each law has its own frozen dataclass,
:class:`Piston` (the geometry and ``contact``) with the law's parameters after them,
made once per law by :func:`piston_section`; ``Config.piston`` is an instance of its
law's. Which keys a section of a law takes: ``law_keys``; the section of a whole table:
pistonnes.config.sections.build_section.
"""

from __future__ import annotations

import dataclasses
import threading
from dataclasses import dataclass

from pistonnes.config.fields import field_of, param
from pistonnes.model.contacts import CONTACTS, DEFAULT_CONTACT, ContactLaw, contact_law, registered_names
from pistonnes.model.parameters import nonnegative, positive


def registered_contact(v):
    """The check of ``[piston] contact``: a law of the registry."""
    return None if v in CONTACTS else "a registered contact law, one of " + registered_names()


@dataclass(frozen=True, kw_only=True)
class Piston:
    """The 2-DOF piston in its clearance (MODEL.md §2, §4) and its contact law at the
    skirt corners; the law's parameters are the fields of its subclass (piston_section)."""

    m_pis: float = param(0.30, "kg", "piston mass", positive)
    m_pin: float = param(0.06, "kg", "piston-pin mass", nonnegative)
    I_pis: float = param(2.2e-4, "kg m^2", "piston inertia about its CG, transverse", positive)
    a: float = param(0.022, "m", "skirt top to pin centre, along the axis", nonnegative)
    b: float = param(0.014, "m", "skirt top to piston CG, along the axis", nonnegative)
    L: float = param(0.040, "m", "skirt length", positive)
    C_p: float = param(0.0, "m", "pin offset from the piston axis, + toward the thrust side")
    C_g: float = param(0.0, "m", "CG offset from the piston axis, + toward the thrust side")
    clearance: float = param(18e-6, "m", "radial clearance c", positive)
    contact: str = param(
        DEFAULT_CONTACT,
        "-",
        "contact law at the skirt corners: 'hertz' (MODEL.md §4) or another registered law, whose keys follow (docs/model.md, 'Contact laws: the slot')",
        registered_contact,
    )

    def __post_init__(self):
        if type(self) is not piston_section(self.contact):
            raise TypeError(
                f"a [piston] section of {type(self).__name__} cannot hold contact = {self.contact!r}; "
                "expected piston_section(contact)(...) or Config.replace(**{'piston.contact': ...})"
            )

    def __reduce__(self):
        # a law's class is made at run time: rebuilt from the law's name where unpickled
        return _unpickle, (self.contact, {f.name: getattr(self, f.name) for f in dataclasses.fields(self)})


# the geometry and contact: the keys of every law's section
BASE_KEYS = tuple(f.name for f in dataclasses.fields(Piston))
_SECTIONS: dict[ContactLaw, type[Piston]] = {}
_LOCK = threading.Lock()


def piston_section(contact: str) -> type[Piston]:
    """The dataclass of the ``[piston]`` section of contact law ``contact`` (a registered
    name: else a ValueError naming the registered laws), made once per law."""
    law = contact_law(contact)
    with _LOCK:
        cls = _SECTIONS.get(law)
        if cls is None:
            clash = [name for name in law.param_names if name in BASE_KEYS]
            if clash:
                raise ValueError(
                    f"contact law {law.name!r} parameter {clash[0]!r}: a key of [piston] already; expected another name"
                )
            fields = [(p.name, float, field_of(p)) for p in law.params]
            cls = dataclasses.make_dataclass("Piston", fields, bases=(Piston,), frozen=True, kw_only=True)
            cls.__module__ = __name__
            cls.__doc__ = f"[piston] with contact = {law.name!r}: {law.doc}."
            _SECTIONS[law] = cls
        return cls


def law_keys(contact: str) -> tuple[str, ...]:
    """The keys of the ``[piston]`` section of contact law ``contact``."""
    return tuple(f.name for f in dataclasses.fields(piston_section(contact)))


def law_of_key(key: str) -> str | None:
    """The first registered contact law with a parameter ``key``, for messages; None if none."""
    return next((law.name for law in CONTACTS.values() if key in law.param_names), None)


def law_fields() -> list[dataclasses.Field]:
    """The fields of every registered law's parameters (for the parameter index)."""
    return [f for law in CONTACTS.values() for f in dataclasses.fields(piston_section(law.name))[len(BASE_KEYS) :]]


def _unpickle(contact: str, values: dict) -> Piston:
    return piston_section(contact)(**values)
