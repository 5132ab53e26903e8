"""Which kernel module implements a model's contact law and its absorber type: the
modules that the model's registry entries name (pistonnes.model.contacts.CONTACTS,
pistonnes.model.absorbers.ABSORBERS), checked against their protocols
(kernels/plugins.py). A new contact law or absorber type is a module with the functions
its protocol asks for and its entry in its registry; the choice is made when a kernel is
built, so it costs nothing at run time."""

from __future__ import annotations

import importlib

from pistonnes.kernels.plugins import AbsorberKernel, ContactFunctions, ContactLawKernel
from pistonnes.model.layout import Model


def _kernel_module(entry, protocol, what: str, needs: str):
    """The kernel module a registry entry names (its ``kernel``), checked against
    ``protocol``: a TypeError naming ``what`` (e.g. "contact law 'hertz'") and the
    functions it ``needs`` where it falls short."""
    module = importlib.import_module(entry.kernel)
    if not isinstance(module, protocol):
        raise TypeError(
            f"{what}: module {entry.kernel} lacks {needs}; expected a module of kernels/plugins.py's {protocol.__name__}"
        )
    return module


def contact_law(model: Model) -> ContactLawKernel:
    """The kernel module of the model's contact law (its entry's ``kernel``)."""
    law = model.contact_kind
    return _kernel_module(law, ContactLawKernel, f"contact law {law.name!r}", "build(real, columns)")


def contact_functions(real, model: Model) -> ContactFunctions:
    """The Warp functions of the model's contact law in floating-point type ``real``."""
    functions = contact_law(model).build(real, contact_columns(model))
    if not isinstance(functions, ContactFunctions):
        raise TypeError(
            f"contact law {model.contact!r}: build returned {type(functions).__name__}; "
            "expected a kernels.plugins.ContactFunctions"
        )
    return functions


def absorber_type(model: Model) -> AbsorberKernel:
    """The kernel module of the model's absorber type (its entry's ``kernel``)."""
    kind = model.kind
    return _kernel_module(
        kind, AbsorberKernel, f"absorber type {kind.name!r}", "structs(real, slots) or build(real, model)"
    )


def contact_columns(model: Model) -> tuple[int, ...]:
    """The columns in the model's design row of the contact law's parameters, then of
    the other parameters it reads (its entry's ``reads``)."""
    law = model.contact_kind
    return tuple(model.P[name] for name in (*law.param_names, *law.reads))
