"""The absorber types on the piston pin: what a type is (:class:`AbsorberType`) and the
registry of the types there are (``ABSORBERS``; layout.Model.absorber names one).

An absorber type is one kernel module (its Warp functions: the protocol
pistonnes.kernels.plugins.AbsorberKernel says what it offers) and one entry here, which
names the module and describes one absorber's columns: its parameters in the design row,
its metrics in the per-cycle series and its coordinate in the state. A model of n
absorbers of the type repeats these columns n times (layout.Model, its layout rule).
"""

from __future__ import annotations

from dataclasses import dataclass

from pistonnes.model.metrics import owned_by, units_of
from pistonnes.model.parameters import Parameter

DEFAULT_ABSORBER = "pendulum"


@dataclass(frozen=True)
class AbsorberType:
    """An absorber type: one absorber's columns and the module of its Warp functions.

    name: its key in ABSORBERS (layout.Model.absorber); params: one absorber's
    parameters (name and SI unit; their defaults and meanings are its config section's),
    in the order of their columns in the design row; metrics: (name, unit) of what it
    records per cycle, in the order of the series; coordinate: (name, unit) of its one
    degree of freedom; kernel: the dotted name of the module of its Warp functions
    (pistonnes.kernels.plugins.AbsorberKernel).
    """

    name: str
    params: tuple[Parameter, ...]
    metrics: tuple[tuple[str, str], ...]
    coordinate: tuple[str, str]
    kernel: str

    @property
    def param_names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.params)


PENDULUM = AbsorberType(
    # MODEL.md §4: a point mass on a link from the pin, a cubic and linear torsional
    # spring and a damper between link and piston
    name="pendulum",
    params=(
        Parameter("mass_ratio", "-"),  # m_t / (m_pis + m_pin)
        Parameter("L_t", "m"),  # pendulum length
        Parameter("k_t", "N m/rad^3"),  # cubic torsional stiffness
        Parameter("k_l", "N m/rad"),  # linear torsional stiffness
        Parameter("c_t", "N m s/rad"),  # torsional damping
    ),
    metrics=units_of(owned_by("pendulum")),  # max |gamma|, max |gamma - beta| (pistonnes.model.metrics)
    coordinate=("gamma", "rad"),
    kernel="pistonnes.kernels.absorber_pendulum",
)

ABSORBERS: dict[str, AbsorberType] = {PENDULUM.name: PENDULUM}
