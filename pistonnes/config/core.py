"""The validated parameters of a run: one frozen dataclass per config section.

Every field carries its unit, a one-line meaning and its admissible range in its
metadata, so that the default config file, the validation messages and the Parquet
units all come from one place. Defaults are those of MODEL.md §2; SI units unless the
key's name says otherwise (``speed_rpm``, ``*_deg``, ``*_bar``).

Nothing here reads files: ``pistonnes.io.config`` turns TOML into the plain dict that
:func:`config_from_dict` validates.

**Several absorbers** (docs/config.md): ``[absorber]`` is one pendulum; ``[[absorber]]``
tables (an array of tables) are one pendulum each, numbered 1, 2, ... in file order, each
with the keys and defaults of ``[absorber]``. An array of one table is the same config
as the single table (same resolved config, same hash, same results). Parameters are
named ``section.key`` (``absorber.k_t``) and, in a config of two or more absorbers,
``absorber.J.key`` (``absorber.2.k_t``); their dataset columns are ``key`` and
``key_J`` (``k_t_2``): :func:`column_of`. The ``[sweep]`` and ``[plots]`` sections are parsed
there too, into frozen specs (``pistonnes.config.sweep.SweepSpec``,
``pistonnes.config.plots.PlotsSpec``), so that a bad axis or map fails at load.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
from dataclasses import dataclass, field

from pistonnes.config import sections
from pistonnes.config.plots import PlotsSpec
from pistonnes.config.scenarios import INITIAL_ANGLE
from pistonnes.config.sections import (
    SECTIONS,
    Absorber,
    absorber_label,
    absorbers_phrase,
    build_absorbers,
    build_section,
    coerce,
    hashed_settings,
    parameter_names,
    replaced_piston,
    section_dict,
    split_name,
)
from pistonnes.config.sweep import MAX_AXIS_VALUES, SweepSpec, count_text
from pistonnes.errors import ConfigError, shown
from pistonnes.model.layout import Model

MAX_CYCLES = 100_000  # engine cycles a design may run (warm-up and evaluation): over an hour of engine time


@dataclass(frozen=True, kw_only=True)
class Config:
    """A whole validated run configuration: the parameter sections, the design space
    (``sweep``, a SweepSpec: empty for one design) and the maps (``plots``, a PlotsSpec)."""

    engine: sections.Engine = field(default_factory=sections.Engine)
    pressure: sections.Pressure = field(default_factory=sections.Pressure)
    speed: sections.Speed = field(default_factory=sections.Speed)
    piston: sections.Piston = field(default_factory=SECTIONS["piston"])  # its contact law's section (config.piston)
    absorber: Absorber = field(default_factory=Absorber)  # the first (or only) absorber
    more_absorbers: tuple[Absorber, ...] = ()  # absorbers 2..n: the [[absorber]] tables after the first
    solver: sections.Solver = field(default_factory=sections.Solver)
    sweep: SweepSpec = field(default_factory=SweepSpec)
    plots: PlotsSpec = field(default_factory=PlotsSpec)
    base_dir: str = field(default=".", compare=False)
    source: str = field(default="", compare=False)  # the file it was read from, for error locations

    @property
    def absorbers(self) -> tuple[Absorber, ...]:
        """Every absorber, 1..n: ``absorber`` then ``more_absorbers``."""
        return (self.absorber, *self.more_absorbers)

    @property
    def n_absorbers(self) -> int:
        return 1 + len(self.more_absorbers)

    @property
    def model(self) -> Model:
        """What a design is integrated with: n pendulums (layout.pendulums) with the
        config's contact law (``[piston] contact``), or its 2-DOF baseline where
        ``[absorber] enabled = false``."""
        return self.row_model if self.absorber.enabled else self.row_model.baseline

    @property
    def row_model(self) -> Model:
        """The layout of this config's design rows: n pendulums, enabled or not (the
        baseline reads the piston's part of any of them), with its contact law."""
        return Model(absorbers=self.n_absorbers, contact=self.piston.contact)

    def _absorber(self, j: int | None, name: str) -> Absorber:
        if j is None:
            return self.absorber
        if not 1 <= j <= self.n_absorbers:
            raise ConfigError(
                f"parameter {name}: the config has {absorbers_phrase(self.n_absorbers)}; expected an index from 1 to {self.n_absorbers}",
                key=name,
            )
        return self.absorbers[j - 1]

    def get(self, name: str):
        """Value of a dotted parameter name, ``section.key`` or ``absorber.J.key``
        (``absorber.key`` is the first absorber's)."""
        section, j, key = split_name(name)
        if section == "absorber":
            return getattr(self._absorber(j, name), key)
        return getattr(getattr(self, section), key)

    def replace(self, **dotted) -> Config:
        """A copy with some ``section.key`` (or ``absorber.J.key``) values changed,
        re-validated; ``absorber.key`` is the first absorber's, and ``enabled`` is the
        first's for all."""
        changes: dict[str, dict] = {}
        absorbers = list(self.absorbers)
        for name, value in dotted.items():
            section, j, key = split_name(name)
            if section == "absorber":
                self._absorber(j, name)
                k = (j or 1) - 1
                absorbers[k] = dataclasses.replace(absorbers[k], **{key: value})
            else:
                changes.setdefault(section, {})[key] = value
        enabled = absorbers[0].enabled
        absorbers = [a if a.enabled == enabled else dataclasses.replace(a, enabled=enabled) for a in absorbers]
        sections = {s: dataclasses.replace(getattr(self, s), **kv) for s, kv in changes.items() if s != "piston"}
        if "piston" in changes:  # a change of its contact law changes its keys
            sections["piston"] = replaced_piston(self.piston, changes["piston"])
        new = dataclasses.replace(
            self,
            absorber=absorbers[0],
            more_absorbers=tuple(absorbers[1:]),
            **sections,
        )
        check_config(new)
        return new

    def with_sweep(self, sweep: SweepSpec, plots: PlotsSpec | None = None) -> Config:
        """A copy with another design space (and maps), validated against this config
        (its absorber axes named as this config's number of absorbers asks:
        canonical_name)."""
        sweep = sweep.for_absorbers(self.n_absorbers)
        new = dataclasses.replace(self, sweep=sweep, plots=self.plots if plots is None else plots)
        check_specs(new)
        return new

    def to_dict(self) -> dict:
        """The resolved config as plain data (what TOML would hold): config_from_dict
        reads it back equal."""
        out = {s: section_dict(getattr(self, s)) for s in SECTIONS}
        if self.more_absorbers:  # [[absorber]] tables; one absorber stays a table
            out["absorber"] = [section_dict(a) for a in self.absorbers]
        if not self.sweep.empty:
            out["sweep"] = self.sweep.to_dict()
        if not self.plots.empty:
            out["plots"] = self.plots.to_dict()
        return out

    def hash(self, ignore: tuple[str, ...] = ()) -> str:
        """SHA-256 of the resolved config (canonical JSON), first 16 hex digits, leaving
        out what ``ignore`` names: ``section.key`` names, or whole sections (``plots``),
        and the keys added since hashes were first recorded where they hold their
        default (sections.LATER_KEYS: ``[piston] contact = "hertz"``), so that such a
        config keeps the hash it had before they existed."""
        text = json.dumps(hashed_settings(self.to_dict(), ignore), sort_keys=True, default=list)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def config_from_dict(raw: dict, base_dir: str = ".", source: str = "") -> Config:
    """Validate a plain mapping (as read from TOML) into a :class:`Config`."""
    allowed = list(SECTIONS) + ["sweep", "plots"]
    for key in raw:
        if key not in allowed and not isinstance(raw[key], dict):  # written above every [section]
            sections = parameter_names().get(key)
            where = f"under [{sections[0]}]" if sections and len(sections) == 1 else "under its section"
            raise ConfigError(
                f"{key} = {shown(raw[key])}: a key outside any section; expected it {where}, one of "
                + ", ".join(f"[{s}]" for s in allowed),
                key=key,
            )
        if key not in allowed:
            raise ConfigError(
                f"[{key}]: unknown section; expected one of " + ", ".join(f"[{s}]" for s in allowed), key=key
            )

    sections = {s: build_section(s, raw.get(s, {})) for s in SECTIONS if s != "absorber"}
    first, more = build_absorbers(raw.get("absorber", {}))
    for s in ("sweep", "plots"):
        if s in raw and not isinstance(raw[s], dict):
            raise ConfigError(f"[{s}] = {shown(raw[s])}: expected a table of keys", key=s)
    cfg = Config(**sections, absorber=first, more_absorbers=more, base_dir=base_dir, source=source)
    check_config(cfg)
    sweep = SweepSpec.parse(raw.get("sweep", {})).for_absorbers(cfg.n_absorbers)
    return cfg.with_sweep(sweep, _parse_plots(raw.get("plots", {}), sweep))


def _parse_plots(raw: dict, sweep: SweepSpec) -> PlotsSpec:

    return PlotsSpec.parse(raw, _axes_of(sweep))


def _axes_of(sweep: SweepSpec) -> list[dict]:
    """The sweep's axes as the maps name them (pistonnes.config.plots)."""
    return [dict(name=a.name, column=a.column, sampled=a.sampled) for a in sweep.axes]


def check_specs(cfg: Config) -> None:
    """The [sweep] section against the rest of the config, then [plots] against the
    sweep's axes (the sections themselves are checked by their parsers)."""

    check_sweep(cfg)
    check_plots(cfg)


def check_plots(cfg: Config) -> None:
    """[plots] against the sweep's axes (a config whose sweep was replaced in Python)."""

    PlotsSpec.parse(cfg.plots.to_dict(), _axes_of(cfg.sweep))


def check_section_values(cfg: Config) -> None:
    """Re-run the per-key checks (used after ``replace``, where values skip ``coerce``)."""
    n = cfg.n_absorbers
    labelled = [(s, getattr(cfg, s)) for s in SECTIONS if s != "absorber"]
    labelled += [(absorber_label(j, n), a) for j, a in enumerate(cfg.absorbers, start=1)]
    for label, sec in labelled:
        for f in dataclasses.fields(sec):
            coerce(label, f, getattr(sec, f.name))


def check_config(cfg: Config) -> None:
    """Per-key checks, then the checks that involve several keys."""
    check_section_values(cfg)
    e, p, pr, s = cfg.engine, cfg.piston, cfg.pressure, cfg.speed
    sv = cfg.solver
    if sv.max_warmup_cycles < sv.warmup_cycles:
        raise ConfigError(
            f"[solver] max_warmup_cycles = {sv.max_warmup_cycles}: expected at least warmup_cycles = {sv.warmup_cycles}",
            key="solver.max_warmup_cycles",
        )
    if sv.max_cycles > MAX_CYCLES:
        raise ConfigError(
            f"[solver] eval_cycles = {sv.eval_cycles}: max_warmup_cycles + eval_cycles = {sv.max_cycles:,} engine cycles; "
            f"expected at most {MAX_CYCLES:,} a design",
            key="solver.eval_cycles",
        )
    if p.a > p.L:
        raise ConfigError(
            f"[piston] a = {shown(p.a)}: expected the pin inside the skirt, 0 <= a <= L = {shown(p.L)} (m)",
            key="piston.a",
        )
    if p.b > p.L:
        raise ConfigError(
            f"[piston] b = {shown(p.b)}: expected the CG inside the skirt, 0 <= b <= L = {shown(p.L)} (m)",
            key="piston.b",
        )
    crank = 0.5 * e.stroke
    reach = crank + abs(e.crank_offset - p.C_p)
    if e.conrod <= reach:
        raise ConfigError(
            f"[engine] conrod = {shown(e.conrod)}: expected a rod longer than crank radius + |crank_offset - C_p| = {reach:g} (m)",
            key="engine.conrod",
        )
    if p.clearance >= 0.5 * e.bore:
        raise ConfigError(
            f"[piston] clearance = {shown(p.clearance)}: expected a radial clearance < bore/2 = {0.5 * e.bore:g} (m)",
            key="piston.clearance",
        )
    if abs(p.C_p) >= 0.5 * e.bore:
        raise ConfigError(
            f"[piston] C_p = {shown(p.C_p)}: expected |C_p| < bore/2 = {0.5 * e.bore:g} (m)", key="piston.C_p"
        )
    if pr.model == "wiebe":
        if not pr.ivc_deg < pr.soc_deg < pr.evo_deg <= pr.blowdown_end_deg:
            raise ConfigError(
                f"[pressure] soc_deg = {shown(pr.soc_deg)}: expected ivc_deg < soc_deg < evo_deg <= blowdown_end_deg "
                f"({pr.ivc_deg:g} < {pr.soc_deg:g} < {pr.evo_deg:g} <= {pr.blowdown_end_deg:g} deg)",
                key="pressure.soc_deg",
            )
    if pr.model == "trace" and not pr.trace:
        raise ConfigError(
            "[pressure] trace = '': expected the path of a pressure trace file when model = 'trace'",
            key="pressure.trace",
        )
    if s.model == "trace" and not s.trace:
        raise ConfigError(
            "[speed] trace = '': expected the path of a speed trace file when model = 'trace'", key="speed.trace"
        )
    if s.model == "harmonic":
        n = len(s.orders)
        if n == 0 or len(s.amplitudes) != n or len(s.phases_deg) != n:
            raise ConfigError(
                f"[speed] orders = {shown(s.orders)}: expected one or more orders with as many amplitudes and phases_deg "
                f"(got {len(s.amplitudes)} amplitudes, {len(s.phases_deg)} phases)",
                key="speed.orders",
            )
        if any(o <= 0 for o in s.orders):
            raise ConfigError(f"[speed] orders = {shown(s.orders)}: expected engine orders > 0", key="speed.orders")
        if sum(abs(x) for x in s.amplitudes) >= 1.0:
            raise ConfigError(
                f"[speed] amplitudes = {shown(s.amplitudes)}: expected a ripple that keeps the crank turning, sum of |amplitude| < 1",
                key="speed.amplitudes",
            )


def check_sweep(cfg: Config) -> None:
    """The checks of ``cfg.sweep`` that involve the rest of the config: the absorber
    enabled where its parameters are swept, the design limit, and every design a valid
    config (each axis value alone, then the corners of the box for the checks that
    involve several keys: all are monotone in each parameter, so the corners bound them)."""
    spec = cfg.sweep.for_absorbers(cfg.n_absorbers)
    if any(a.kind == "absorber" for a in spec.axes) and not cfg.absorber.enabled:
        raise ConfigError(
            "[sweep] sweeps absorber parameters but [absorber] enabled = false; expected enabled = true",
            key="absorber.enabled",
        )
    size = spec.size()
    if size > spec.limit:
        raise ConfigError(
            f"[sweep]: {count_text(size)} designs exceed the limit of {spec.limit:,}; expected a smaller grid, or raise it explicitly with [sweep] limit = N",
            key="sweep.limit",
        )
    for a in spec.axes:
        if a.count() > MAX_AXIS_VALUES:
            raise ConfigError(
                f"[sweep] {a.key}: {count_text(a.count())} values on one axis; expected at most {MAX_AXIS_VALUES:,}",
                key=f"sweep.{a.key}",
            )
    for a in spec.axes:
        # every per-key check admits an interval, so the extremes of a range bound it
        values = a.items if a.form == "list" else a.extremes()
        for v in map(float, values):  # plain floats: no numpy repr in a message
            try:
                cfg.replace(**{a.name: v})
            except ConfigError as exc:
                label = a.key if a.name.count(".") == 2 else a.column
                raise ConfigError(
                    f"[sweep] {label}: value {shown(v)} is not admissible: {exc}", key=f"sweep.{a.key}"
                ) from None
    ranges = [(a.name, a.column, a.extremes()) for a in spec.axes]
    if spec.scenarios is not None:
        for u in spec.scenarios.uncertain:
            if u.name == INITIAL_ANGLE:
                continue
            ranges.append((u.name, u.column, (u.start, u.stop)))
            for v in (u.start, u.stop):
                try:
                    cfg.replace(**{u.name: v})
                except ConfigError as exc:
                    raise ConfigError(
                        f"[sweep.scenarios] {u.key}: bound {shown(v)} is not admissible: {exc}",
                        key=f"sweep.scenarios.{u.key}",
                    ) from None
    if 1 < len(ranges) <= 12:
        for corner in itertools.product(*(r[2] for r in ranges)):
            changes = {name: v for (name, _, _), v in zip(ranges, corner, strict=True)}
            try:
                cfg.replace(**changes)
            except ConfigError as exc:
                combo = ", ".join(f"{column} = {v:g}" for (_, column, _), v in zip(ranges, corner, strict=True))
                raise ConfigError(f"[sweep]: the combination {combo} is not admissible: {exc}", key="sweep") from None
