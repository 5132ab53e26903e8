"""Render the reference config file (configs/default.toml) from the schema itself, so
that its keys, units, meanings and defaults cannot drift from the code.

    python -m pistonnes.io.default_file > configs/default.toml
"""

from __future__ import annotations

import dataclasses
import json

from pistonnes.config import SECTIONS

HEADER = """\
# pistonnes: every configuration key with its unit, meaning and default (MODEL.md §2).
# Every key is optional: an empty file, or a missing key, takes the value shown here.
# SI units unless the key's name says otherwise (speed_rpm in rpm, *_deg in degrees of
# crank angle, *_bar in bar). Generated from pistonnes/config.py by
#     python -m pistonnes.io.default_file > configs/default.toml
"""

SECTION_NOTES = {
    "engine": "Crank train: MODEL.md §2-3.",
    "pressure": "Cylinder pressure: 'wiebe' (single-zone closed cycle) or 'trace' (measured).",
    "speed": "Mean engine speed and the crank-speed model.",
    "piston": "The piston in its clearance and its contact law at the four skirt corners (contact):\n'hertz' takes k_H and zeta_H; another law takes its own keys instead (docs/model.md).",
    "absorber": "Pendulum absorber on the piston pin, cubic torsional spring (3-DOF).\nSeveral pendulums: [[absorber]] tables instead, one per pendulum, each with these keys (docs/config.md).",
    "solver": "Newmark average acceleration, fixed-point corrector; cycle statistics.",
}


def toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        text = repr(value)
        if "e" in text or "E" in text:
            mantissa, exponent = text.split("e")
            mantissa = mantissa if "." in mantissa else mantissa + ".0"
            return f"{mantissa}e{int(exponent)}"
        return text
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    raise TypeError(type(value))


def render_default_toml() -> str:
    lines = [HEADER]
    for section, cls in SECTIONS.items():
        lines.append(f"[{section}]")
        lines.extend(f"# {note}" for note in SECTION_NOTES[section].split("\n"))
        for f in dataclasses.fields(cls):
            unit = f.metadata["unit"]
            unit_text = "" if unit in ("-", "") else f" [{unit}]"
            lines.append(f"# {f.metadata['doc']}{unit_text}")
            lines.append(f"{f.name} = {toml_value(f.default)}")
        lines.append("")
    return "\n".join(lines)


if __name__ == "__main__":
    print(render_default_toml(), end="")
