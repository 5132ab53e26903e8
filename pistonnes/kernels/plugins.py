"""What the kernel module of a contact law or of an absorber type offers the kernels: the
protocols (:class:`ContactLawKernel`, :class:`AbsorberKernel`) and the typed bundles of
Warp structs and functions their builders return. The registry entries that name these
modules are pistonnes.model.contacts.ContactLaw and pistonnes.model.absorbers.AbsorberType;
kernels/models.py imports the module a model's entry names and checks it against its
protocol. Everything is built per floating-point type ``real`` (wp.float64 or
wp.float32), SI throughout; a builder is wrapped in cache.built_once, so that one set of
arguments gives one set of Warp objects (two copies of a struct are two types to Warp).

**A contact law** (kernels/contact_hertz.py is one) is a module with

    build(real, columns: tuple[int, ...]) -> ContactFunctions

where ``columns`` are the columns in the design row of the law's parameters, in the
order of its entry's ``params``, then those of its entry's ``reads``. eom.py evaluates
``load`` once per skirt end (top, bottom) at each force evaluation; metrics.py
accumulates the returned load W into the energy (sum of W delta_dot dt) and the peak load.

**An absorber type** (kernels/absorber_pendulum.py is one) is a module with

    structs(real, slots: int) -> AbsorberStructs
    build(real, model: layout.Model) -> AbsorberFunctions

``structs`` holds the types shared by every model with ``slots`` absorber places (the
2-DOF baseline's unused one included); ``build`` the functions of ``model``'s n =
model.absorbers absorbers, its loops unrolled (n may be 0: the functions then add
nothing). Their signatures are the pendulum's, documented there.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

from pistonnes.model.layout import Model

WarpStruct = Any  # a class made by @wp.struct
WarpFunction = Any  # a function made by @wp.func
WarpType = Any  # a Warp value type: wp.types.vector(n, real), ...


@dataclass(frozen=True)
class ContactFunctions:
    """A contact law's per-design constants and load, as Warp objects.

    Constants: the struct of one design's constants (eom's Design holds one);
    constants(params: wp.array2d(dtype=real), i: int, m_eq: real) -> Constants: design
    i's, from its row of ``params`` (the columns ``build`` was given), m_eq = m_pis +
    m_pin [kg]; load(e: real, e_d: real, clearance: real, c: Constants) -> (W, F,
    delta_d): at a skirt end of lateral position e [m] and velocity e_d [m/s] in a
    radial clearance [m], the load W >= 0 [N] on the wall it presses, the lateral force
    F [N] on the piston (opposite to the wall's side), and the penetration rate
    delta_d [m/s] (d/dt (|e| - clearance) on that wall; 0 where there is no load).
    """

    Constants: WarpStruct
    constants: WarpFunction
    load: WarpFunction


@runtime_checkable
class ContactLawKernel(Protocol):
    """The kernel module of a contact law (module docstring)."""

    def build(self, real: WarpType, columns: tuple[int, ...]) -> ContactFunctions: ...


@dataclass(frozen=True)
class AbsorberStructs:
    """The absorbers' Warp types for ``slots`` places: vec, vec32 (one real or float32
    component a place), Constants (per-design constants, a component a place), Rows
    (what ``forces`` leaves for ``eliminate``: the sines ``s`` of the coordinates, for
    the bore check, among them) and Peaks (a cycle's metrics of the absorbers and their
    largest distance from the cylinder axis)."""

    vec: WarpType
    vec32: WarpType
    Constants: WarpStruct
    Rows: WarpStruct
    Peaks: WarpStruct


@dataclass(frozen=True)
class AbsorberFunctions(AbsorberStructs):
    """The absorbers' structs (those of ``structs(real, model.slots)``) and the Warp
    functions of ``model``'s absorbers (kernels/absorber_pendulum.py documents each):
    masses, total_mass and constants (a design's constants), forces and eliminate (their
    terms in the equations of motion, and their own rows eliminated), new_peaks, record
    and write (their metrics over a cycle, written to the series)."""

    masses: WarpFunction
    total_mass: WarpFunction
    constants: WarpFunction
    forces: WarpFunction
    eliminate: WarpFunction
    new_peaks: WarpFunction
    record: WarpFunction
    write: WarpFunction


@runtime_checkable
class AbsorberKernel(Protocol):
    """The kernel module of an absorber type (module docstring)."""

    def structs(self, real: WarpType, slots: int) -> AbsorberStructs: ...

    def build(self, real: WarpType, model: Model) -> AbsorberFunctions: ...
