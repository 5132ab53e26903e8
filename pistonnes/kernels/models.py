"""Which kernel module implements a model's contact law and its absorber type: the
modules that the entries of layout.CONTACTS and layout.ABSORBERS name. A new contact
law or absorber type is a module of this package (with the functions that
contact_hertz.py or absorber_pendulum.py offer) and its entry there; the choice is made
when a kernel is built, so it costs nothing at run time."""

from __future__ import annotations

import importlib
from types import ModuleType

from pistonnes.model.layout import Model


def contact_law(model: Model) -> ModuleType:
    """The module of the model's contact law (layout.CONTACTS[model.contact].kernel)."""
    return importlib.import_module(f"{__package__}.{model.contact_kind.kernel}")


def absorber_type(model: Model) -> ModuleType:
    """The module of the model's absorber type (layout.ABSORBERS[model.absorber].kernel)."""
    return importlib.import_module(f"{__package__}.{model.kind.kernel}")


def contact_columns(model: Model) -> tuple[int, ...]:
    """The columns of the contact law's parameters in the model's design row."""
    return tuple(model.P[name] for name in model.contact_kind.param_names)
