"""A config's nesting depth is checked before tomllib (which recurses) reads it: arrays
and inline tables by the raw text's brackets (not those in strings or comments), tables
from dotted keys and headers on the parsed dict, without recursion."""

from __future__ import annotations

import pytest

from pistonnes.errors import ConfigError
from pistonnes.io.config import parse_toml
from pistonnes.io.nesting import MAX_DEPTH, check_dict_depth, check_text_depth


def nested(depth: int) -> str:
    return "x = " + "[" * depth + "1" + "]" * depth + "\n"


def test_the_limit_is_inclusive():
    assert parse_toml(nested(MAX_DEPTH - 1), "c.toml")  # the top table is a level too
    with pytest.raises(ConfigError, match=rf"^c.toml:1: x = \[+\.\.\.: .* more than {MAX_DEPTH} deep"):
        parse_toml(nested(MAX_DEPTH + 1), "c.toml")


def test_brackets_in_strings_and_comments_do_not_count():
    deep = "[" * 100
    text = f'a = "{deep}\\"{deep}"\nb = \'{deep}\'\nc = \'\'\'\n{deep}\n\'\'\'\nd = """{deep}""" # {deep}\n'
    check_text_depth(text, "c.toml")
    assert parse_toml(text, "c.toml")["b"] == deep


def test_a_deep_dict_is_refused_without_recursion():
    deep: dict = {}
    for _ in range(100_000):  # far beyond the interpreter's recursion limit
        deep = {"a": deep}
    with pytest.raises(ConfigError, match=f"^sweep.a.a.a...: tables and arrays nested more than {MAX_DEPTH} deep"):
        check_dict_depth({"sweep": deep})
