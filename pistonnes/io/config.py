"""Read a config (a TOML file, TOML text or a dict) into a validated
:class:`pistonnes.config.Config`, its ``[sweep]`` and ``[plots]`` sections included.

Errors come out as one :class:`ConfigError` line that starts with ``FILE:LINE:`` where
the offending key can be found in the file.
"""

from __future__ import annotations

import os
import re
import tomllib
from importlib import resources
from pathlib import Path

from pistonnes.config import Config, config_from_dict
from pistonnes.errors import ConfigError
from pistonnes.io.nesting import check_dict_depth, check_text_depth

DEFAULT_SWEEP = "default_sweep.toml"


_HEADER = re.compile(r"^\s*(\[\[?)\s*([A-Za-z0-9_.]+)\s*\]\]?")


def _line_of(text: str, dotted: str | None) -> int | None:
    """Line number (1-based) where ``section.key`` (or a section, or a key written above
    every section) is written, if found. The section may be a nested table
    (``optimize.variables``, ``sweep.absorber.2``); ``absorber.J`` is the J-th
    ``[[absorber]]`` table (``absorber`` alone: the ``[absorber]`` table or the first
    ``[[absorber]]``); a key may be quoted."""
    if not dotted:
        return None
    parts = dotted.split(".")
    if parts[0] == "absorber" and parts[1:2] and parts[1].isdigit():
        return _find(text, "absorber", ".".join(parts[2:]), int(parts[1]))
    for i in range(1, len(parts) + 1):  # the longest section first is no better: tables nest
        found = _find(text, ".".join(parts[:i]), ".".join(parts[i:]), 1)
        if found:
            return found
    return None


def _find(text: str, section: str, key: str, table: int) -> int | None:
    """The line of ``key`` in table ``section`` (its ``table``-th [[section]] where it
    is an array of tables), or of the section's header where ``key`` is empty."""
    current = None
    seen = 0  # [[section]] tables met so far
    for number, line in enumerate(text.splitlines(), start=1):
        m = _HEADER.match(line)
        if m:
            current = m.group(2)
            if m.group(1) == "[[" and current == section:
                seen += 1
                current = section if seen == table else None
            if not key and current == section:
                return number
            continue
        if key and current == section and re.match(rf"^\s*[\"']?{re.escape(key)}[\"']?\s*=", line):
            return number
        if not key and current is None and re.match(rf"^\s*{re.escape(section)}\s*=", line):
            return number
    return None


_ONE_TABLE = re.compile(r"^\s*\[\s*absorber\s*\]")
_DOTTED_TOP = re.compile(r"^\s*absorber\s*\.\s*\w+\s*=")  # absorber.k_t = ... before any table
_ARRAY_TABLE = re.compile(r"^\s*\[\[\s*absorber\s*\]\]")


def _mixed_absorbers(text: str, where: str) -> ConfigError | None:
    """The error for a file with both an [absorber] table and [[absorber]] tables (which
    TOML refuses, in words that do not say so), or None."""
    lines = text.splitlines()
    first_header = next((i for i, line in enumerate(lines, 1) if _HEADER.match(line)), len(lines) + 1)
    one = next(
        (
            i
            for i, line in enumerate(lines, 1)
            if _ONE_TABLE.match(line) or (i < first_header and _DOTTED_TOP.match(line))
        ),
        None,
    )
    array = next((i for i, line in enumerate(lines, 1) if _ARRAY_TABLE.match(line)), None)
    if one is None or array is None:
        return None
    return ConfigError(
        f"{where}:{max(one, array)}: [absorber] (line {one}) and [[absorber]] (line {array}) in one config: "
        "expected either one [absorber] table (one pendulum) or [[absorber]] tables (one per pendulum), not both",
        key="absorber",
    )


def parse_toml(text: str, where: str) -> dict:
    """The TOML text as a dict; ConfigError (FILE:LINE:) if it is malformed or nested
    deeper than nesting.MAX_DEPTH (checked before tomllib, which recurses, reads it)."""
    check_text_depth(text, where)
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        mixed = _mixed_absorbers(text, where)
        if mixed is not None:
            raise mixed from None
        msg = str(exc).splitlines()[0]
        line = getattr(exc, "lineno", None)  # Python 3.14+; older ones say it in the text
        found = re.search(r"at line (\d+)", msg)
        if line is None and found:
            line = int(found.group(1))
        prefix = f"{where}:{line}" if line else where
        raise ConfigError(f"{prefix}: malformed TOML: {msg}") from None
    try:
        check_dict_depth(raw)
    except ConfigError as exc:
        raise located(exc, text, where) from None
    return raw


def load_config_text(text: str, where: str = "<config>", base_dir: str | Path = ".", source: str = "") -> Config:
    raw = parse_toml(text, where)
    try:
        return config_from_dict(raw, base_dir=str(base_dir), source=source)
    except ConfigError as exc:
        raise located(exc, text, where) from None


def located(exc: ConfigError, text: str, where: str) -> ConfigError:
    """The same error, prefixed with FILE:LINE where its key is written (or FILE)."""
    line = _line_of(text, exc.key)
    prefix = f"{where}:{line}" if line else where
    return ConfigError(f"{prefix}: {exc}", key=exc.key)


def locate_later_error(cfg: Config, exc: ConfigError) -> ConfigError:
    """Locate an error found after loading (a trace that cannot serve a swept speed, a
    sweep of a config changed in Python) in the config's source file, when it has one."""
    if not cfg.source or exc.key is None:
        return exc
    try:
        text = Path(cfg.source).read_text()
    except OSError:
        return exc
    return located(exc, text, cfg.source)


def looks_like_toml(text: str) -> bool:
    """A string is TOML text, not a path, when it holds a newline or '=' or opens a table."""
    return "\n" in text or "=" in text or text.lstrip().startswith("[")


def load_config(source: str | os.PathLike | dict | Config | None = None) -> Config:
    """A validated Config from a TOML file's path, TOML text (a string with a newline,
    '=' or a table header), a dict of sections (as TOML would read), or a Config (returned
    as it is); ``None`` loads the embedded default sweep (configs/paper.toml). Relative
    trace paths are read from the file's folder, else from the current one."""
    if source is None:
        text = resources.files("pistonnes.data").joinpath(DEFAULT_SWEEP).read_text()
        return load_config_text(text, where=f"<embedded {DEFAULT_SWEEP}>", base_dir=Path.cwd())
    if isinstance(source, Config):
        return source
    if isinstance(source, dict):
        return config_from_dict(source, base_dir=str(Path.cwd()))
    if isinstance(source, str) and looks_like_toml(source):
        return load_config_text(source, where="<config text>", base_dir=Path.cwd())
    if not isinstance(source, (str, os.PathLike)):
        raise ConfigError(
            f"config = {type(source).__name__}: expected a TOML file's path, TOML text, a dict of sections or a Config"
        )
    return load_config_file(source)


def load_config_file(path: str | os.PathLike) -> Config:
    """Load a TOML config file."""
    p = Path(path)
    if not p.exists():
        raise ConfigError(f"config file {str(p)!r} does not exist: expected the path of a TOML file")
    if p.is_dir():
        raise ConfigError(f"config file {str(p)!r} is a folder: expected the path of a TOML file")
    try:
        text = p.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"config file {str(p)!r} cannot be read: {exc.__class__.__name__}: {exc}") from None
    return load_config_text(text, where=str(p), base_dir=p.resolve().parent, source=str(p))
