"""How deep a TOML config nests, measured before anything recurses into it.

``tomllib`` parses arrays and inline tables recursively, and so do the config's
validation and its error messages: a config nested a few hundred levels deep would be a
RecursionError. :func:`check_text_depth` scans the raw text's brackets (outside strings
and comments) before it is parsed; :func:`check_dict_depth` walks a parsed dict without
recursion (dotted keys and table headers nest without brackets). Both raise one
:class:`ConfigError` line naming where and the limit.
"""

from __future__ import annotations

from pistonnes.errors import ConfigError

MAX_DEPTH = 32  # tables and arrays nested in one another; a real config nests 4 or 5
_OPEN, _CLOSE = "[{", "]}"


def _skip_string(text: str, i: int) -> int:
    """The index just past the string that opens at ``text[i]`` (a quote)."""
    quote = text[i]
    triple = text.startswith(quote * 3, i)
    end = quote * 3 if triple else quote
    j = i + len(end)
    while j < len(text):
        if text.startswith(end, j):
            return j + len(end)
        if quote == '"' and text[j] == "\\":
            j += 2
            continue
        if text[j] == "\n" and not triple:
            return j  # an unclosed string: tomllib says so
        j += 1
    return j


def _too_deep(text: str, limit: int) -> int | None:
    """The index of the first bracket that opens level ``limit + 1``, or None."""
    depth, i = 0, 0
    while i < len(text):
        c = text[i]
        if c in "\"'":
            i = _skip_string(text, i)
            continue
        if c == "#":
            end = text.find("\n", i)
            i = len(text) if end < 0 else end
            continue
        if c in _OPEN:
            depth += 1
            if depth > limit:
                return i
        elif c in _CLOSE:
            depth = max(depth - 1, 0)
        i += 1
    return None


def check_text_depth(text: str, where: str, limit: int = MAX_DEPTH) -> None:
    """ConfigError if the text's arrays and inline tables nest deeper than ``limit``."""
    at = _too_deep(text, limit)
    if at is None:
        return
    line = text.count("\n", 0, at) + 1
    start = text.rfind("\n", 0, at) + 1
    shown = text[start : start + 24].strip()
    raise ConfigError(
        f"{where}:{line}: {shown}...: arrays and inline tables nested more than {limit} deep; "
        f"expected at most {limit} levels"
    )


def check_dict_depth(raw: dict, limit: int = MAX_DEPTH) -> None:
    """ConfigError if the parsed config's tables and arrays nest deeper than ``limit``
    (walked with a stack of its own, never by recursion); its ``key`` is the dotted path
    there, for the loader to add the file and line."""
    stack = [(raw, (), 1)]
    while stack:
        value, path, depth = stack.pop()
        if depth > limit:
            shown = ".".join(path[:4]) + ("..." if len(path) > 4 else "")
            raise ConfigError(
                f"{shown}: tables and arrays nested more than {limit} deep; expected at most {limit} levels",
                key=".".join(path),
            )
        items = value.items() if isinstance(value, dict) else enumerate(value) if isinstance(value, list) else ()
        stack.extend((v, (*path, str(k)), depth + 1) for k, v in items if isinstance(v, (dict, list)))
