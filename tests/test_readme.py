"""The README is for users: short, without a lab notebook's history (sessions, commit
hashes, the shared machine's load averages), one figure, and every relative link in it
leading to a file of the repository. Its commands are checked by tests/test_layout.py
(the two commands, .ci/run's word for word) and its Python by tests/test_api.py."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
MAX_LINES = 220

# [text](target) and ![alt](target), an optional "title" after the target
LINK = re.compile(r"(!?)\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
# a commit hash as git abbreviates it: 7 to 40 hexadecimal digits, at least one a digit
# and one a letter (so neither a plain number nor a word such as "defaced")
HASH = re.compile(r"(?<![0-9A-Za-z_])(?=[0-9a-f]*[0-9])(?=[0-9a-f]*[a-f])[0-9a-f]{7,40}(?![0-9A-Za-z_])", re.I)


def links(text: str) -> list[tuple[bool, str]]:
    """(is an image, target) of every Markdown link and image, HTML img sources too."""
    found = [(bang == "!", target) for bang, target in LINK.findall(text)]
    found += [(True, src) for src in re.findall(r"<img[^>]*\ssrc=\"([^\"]+)\"", text)]
    return found


def is_relative(target: str) -> bool:
    return not re.match(r"^[a-z][a-z0-9+.-]*:", target, re.I) and not target.startswith(("#", "//"))


def tracked_files() -> set[str] | None:
    """The paths git tracks (staged ones included), or None outside a git checkout."""
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        return None
    out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True, timeout=60)
    return set(out.stdout.decode().split("\0")) - {""}


def test_readme_is_at_most_220_lines():
    n = len(README.read_text().splitlines())
    assert n <= MAX_LINES, f"README.md has {n} lines, over {MAX_LINES}: move the detail into docs/"


def test_readme_has_no_session_history_hashes_or_load_averages():
    text = README.read_text()
    lines = text.splitlines()
    sessions = [line for line in lines if "session" in line.lower()]
    assert not sessions, f"session wording in README.md: {sessions}"
    loads = [line for line in lines if "load average" in line.lower()]
    assert not loads, f"load averages in README.md (they belong in benchmarks/RESULTS.md): {loads}"
    hashes = HASH.findall(text)
    assert not hashes, f"commit-hash-like strings in README.md: {hashes}"


def test_the_history_checks_catch_what_they_are_meant_to():
    """The patterns themselves: a hash is caught, numbers and words are not."""
    assert HASH.findall("the kernel of 55b44b3 and fcaad27, main at 934a9c5e1f")
    assert not HASH.findall("1,048,576 designs, 1048576 rows, decade, defaced, x86-64-v3, pst_abc")


def test_every_relative_link_in_the_readme_is_a_file_of_the_repository():
    text = README.read_text()
    found = links(text)
    relative = [(image, target) for image, target in found if is_relative(target)]
    assert len(relative) >= 10, "README.md links to docs/ (found too few relative links)"
    tracked = tracked_files()
    for _, target in relative:
        path = target.split("#", 1)[0]
        assert path, f"README.md link {target!r} has no path"
        resolved = (ROOT / path).resolve()
        assert resolved.is_relative_to(ROOT), f"README.md link {target!r} leaves the repository"
        assert resolved.is_file(), f"README.md link {target!r}: no such file"
        if tracked is not None:
            assert resolved.relative_to(ROOT).as_posix() in tracked, f"README.md link {target!r} is not tracked by git"
    images = [target for image, target in relative if image]
    assert len(images) == 1, f"README.md shows one figure, not {images}"
    assert any(target.startswith("docs/") for _, target in relative)
