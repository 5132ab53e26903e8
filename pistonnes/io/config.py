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

from ..config import Config, config_from_dict
from ..errors import ConfigError

DEFAULT_SWEEP = "default_sweep.toml"


def _line_of(text: str, dotted: str | None) -> int | None:
    """Line number (1-based) where ``section.key`` (or a section, or a key written above
    every section) is written, if found."""
    if not dotted:
        return None
    section, _, key = dotted.partition(".")
    current = None
    header = re.compile(r"^\s*\[\s*([A-Za-z0-9_.]+)\s*\]")
    for number, line in enumerate(text.splitlines(), start=1):
        m = header.match(line)
        if m:
            current = m.group(1)
            if not key and current == section:
                return number
            continue
        if key and current == section and re.match(rf"^\s*{re.escape(key)}\s*=", line):
            return number
        if not key and current is None and re.match(rf"^\s*{re.escape(section)}\s*=", line):
            return number
    return None


def parse_toml(text: str, where: str) -> dict:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        msg = str(exc).splitlines()[0]
        line = getattr(exc, "lineno", None)  # Python 3.14+; older ones say it in the text
        found = re.search(r"at line (\d+)", msg)
        if line is None and found:
            line = int(found.group(1))
        prefix = f"{where}:{line}" if line else where
        raise ConfigError(f"{prefix}: malformed TOML: {msg}") from None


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
