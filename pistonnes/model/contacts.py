"""The contact laws at the skirt corners: what a law is (:class:`ContactLaw`) and the
registry of the laws there are (``CONTACTS``), which ``[piston] contact`` picks from.

A contact law is one kernel module (its Warp functions: the protocol
pistonnes.kernels.plugins.ContactLawKernel says what it offers) and one entry here,
which names the module and describes the law's parameters. From the entry come the
law's keys of ``[piston]`` (their units, defaults, meanings and checks: the config
schema, the default config file, the one-line errors and the Parquet units), its
columns of the design row (layout.Model.params: after the piston's geometry) and the
module that the kernels are built with. docs/model.md, "Contact laws: the slot", says how
to add one.

A law's name is its identity: the kernels built for a model (layout.Model, whose
``contact`` is the name) are built once per name and process, and a sweep's workers in
other processes (the ``processes`` and ``ray`` executors) find the law by its name in
their own registry, so a law outside this module must be registered in each of them
(register_contact_law at the import of the module that defines it).
"""

from __future__ import annotations

from dataclasses import dataclass

from pistonnes.model.parameters import Parameter, nonnegative, positive

DEFAULT_CONTACT = "hertz"


@dataclass(frozen=True)
class ContactLaw:
    """A contact law at the skirt corners.

    name: the value of ``[piston] contact`` that picks it; doc: one line, what it is
    (its MODEL.md or docs/model.md section); params: its per-design parameters, keys of
    ``[piston]`` with their units, defaults, meanings and checks, in the order of their
    columns in the design row; kernel: the dotted name of the module of its Warp
    functions (pistonnes.kernels.plugins.ContactLawKernel); reads: other parameters of
    the design row that its functions read besides its own (``L``, ``bore``: their
    columns follow its own in the columns its builder is given).
    """

    name: str
    doc: str
    params: tuple[Parameter, ...]
    kernel: str
    reads: tuple[str, ...] = ()

    def __post_init__(self):
        if not self.name.isidentifier():
            raise ValueError(f"contact law name {self.name!r}: expected an identifier, the value of [piston] contact")
        for p in self.params:
            if p.default is None or not p.doc:
                raise ValueError(
                    f"contact law {self.name!r} parameter {p.name!r}: expected a default and a meaning, "
                    "as a key of [piston] has"
                )

    @property
    def param_names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.params)


HERTZ = ContactLaw(
    name="hertz",
    doc="dry Hertzian contact, W = max(0, k_H delta^1.5 + c_H(delta) delta_dot) (MODEL.md §4)",
    params=(
        Parameter("k_H", "N/m^1.5", 7.0e10, "Hertz stiffness coefficient", (positive,)),
        Parameter("zeta_H", "-", 0.01, "contact damping ratio", (nonnegative,)),
    ),
    kernel="pistonnes.kernels.contact_hertz",
)

CONTACTS: dict[str, ContactLaw] = {HERTZ.name: HERTZ}


def register_contact_law(law: ContactLaw) -> ContactLaw:
    """Add ``law`` to the registry (``[piston] contact = law.name`` picks it); a name
    already taken is refused. Returns the law."""
    if law.name in CONTACTS:
        raise ValueError(f"contact law {law.name!r} is registered already; expected a new name")
    CONTACTS[law.name] = law
    return law


def unregister_contact_law(name: str) -> None:
    """Remove a registered law (a test's own; the package's stay)."""
    if name == DEFAULT_CONTACT:
        raise ValueError(f"contact law {name!r} is the default; expected another law's name")
    CONTACTS.pop(name, None)


def contact_law(name: str) -> ContactLaw:
    """The registered law ``name``, or a ValueError naming the registered ones."""
    law = CONTACTS.get(name)
    if law is None:
        raise ValueError(f"contact law {name!r}: expected one of {registered_names()}")
    return law


def registered_names() -> str:
    """The registered laws' names, for messages: ``'hertz', 'oil_film'``."""
    return ", ".join(repr(name) for name in CONTACTS)
