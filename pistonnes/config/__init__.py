"""A run's configuration, validated once into frozen objects that flow down the layers.

- ``sections``: one frozen dataclass per parameter section (engine, pressure, speed,
  piston, absorber, solver), each field with its unit, meaning and checks; parameter
  names and dataset columns. ``fields``: how a key is declared; ``piston``: the
  ``[piston]`` section, whose keys are its contact law's (``[piston] contact``).
- ``scenarios``, ``sweep``, ``plots``: the ``[sweep]`` section (its axes and the uncertain
  piston's scenarios) and the ``[plots]`` section, parsed into frozen specs.
- ``core``: :class:`Config`, the whole validated config, and :func:`config_from_dict`.

Nothing here reads files (``pistonnes.io.config`` turns TOML into the plain dict that
config_from_dict validates) or runs anything. May import: pistonnes.errors and
pistonnes.model only (docs/architecture.md).
"""

from pistonnes.config.core import Config, check_plots, check_specs, config_from_dict
from pistonnes.config.piston import piston_section
from pistonnes.config.sections import (
    SECTIONS,
    Absorber,
    Engine,
    Piston,
    Pressure,
    Solver,
    Speed,
    canonical_name,
    column_of,
    device_name,
    field_spec,
    resolve_name,
    value_in_dict,
    with_later_keys,
    without,
)

__all__ = [
    "SECTIONS",
    "Absorber",
    "Config",
    "Engine",
    "Piston",
    "Pressure",
    "Solver",
    "Speed",
    "canonical_name",
    "check_plots",
    "check_specs",
    "column_of",
    "config_from_dict",
    "device_name",
    "field_spec",
    "piston_section",
    "resolve_name",
    "value_in_dict",
    "with_later_keys",
    "without",
]
