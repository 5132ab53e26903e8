"""`pistonnes reproduce --reduced`: the reproduction report is regenerated from nothing,
with a verdict for every claim of the seed and a figure and a conclusion with numbers
for each open question, stating the commit and size it was made at; its numbers match
the reduced-size reference committed with docs/reproduction.md. (Reduced size: the
machinery, not the physics.)"""

import copy
import json
import re
from pathlib import Path

import pytest

from pistonnes.cli import main
from pistonnes.reproduce import report as report_module
from pistonnes.reproduce.claims import ALL
from pistonnes.reproduce.report import REGENERATE, differences

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = ROOT / "docs" / "reproduction-reduced.json"


@pytest.fixture(scope="module")
def reduced(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    docs, work = out / "docs", out / "work"
    docs.mkdir()
    (docs / "reproduction_changes.md").write_text("Claim 4 moved, because of CHANGE-MARKER.\n")
    assert main(["reproduce", "--reduced", "--out", str(docs), "--work", str(work), "--device", "cpu", "--quiet"]) == 0
    return docs


def test_reduced_reproduction_writes_the_whole_report(reduced):
    out = reduced
    report = (out / "reproduction.md").read_text()
    changes = report.index("## What changed since the previous report, and why")
    assert report.index("CHANGE-MARKER") > changes > report.index("## The seed's claims against ours")
    rows = [ln for ln in report.splitlines() if re.match(r"^\| \d+ \|", ln)]
    assert len(rows) == len(ALL) == 9
    for row in rows:
        assert row.rstrip().endswith(("| **agrees** |", "| partly |", "| **disagrees** |")), row
        cells = re.split(r"(?<!\\)\|", row)  # cells may hold escaped pipes
        assert len(cells) == 8 and re.search(r"\d", cells[4]), "our number is a number"
    sections = re.findall(r"^### \d\. .+$", report, re.M)
    assert len(sections) == 4
    for image in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", report):
        assert (out / image).exists(), image
    for q in ("q1_noise", "q2_cubic_linear", "q3_remedies", "q4_robust"):
        assert (out / "reproduction" / f"{q}.png").exists()
    assert "Reduced size" in report
    assert re.search(r"at commit ([0-9a-f]{12}( \+ changes)?|unknown), reduced size", report)


def test_the_code_still_gives_the_committed_reports_numbers(reduced):
    """The committed docs/reproduction-reduced.json was made with docs/reproduction.md
    (scripts/regenerate_docs.sh): when the code no longer gives its numbers at reduced
    size, the committed report is out of date."""
    now = json.loads((reduced / "reproduction.json").read_text())
    reference = json.loads(REFERENCE.read_text())
    assert reference["size"] == now["size"] == "reduced"
    found = differences(now, reference)
    assert found == [], f"the committed report is out of date; run {REGENERATE}:\n" + "\n".join(found)


def test_the_comparison_sees_a_changed_number_and_a_changed_verdict(reduced):
    now = json.loads((reduced / "reproduction.json").read_text())
    assert differences(now, copy.deepcopy(now)) == []
    moved = copy.deepcopy(now)
    moved["claims"][0]["ours"] = re.sub(
        r"\d+\.\d+", lambda m: f"{float(m.group()) + 0.5:.2f}", moved["claims"][0]["ours"], count=1
    )
    assert len(differences(now, moved)) == 1
    flipped = copy.deepcopy(now)
    flipped["claims"][1]["verdict"] = "disagrees" if now["claims"][1]["verdict"] != "disagrees" else "agrees"
    assert any("verdict" in d for d in differences(now, flipped))
    rounded = copy.deepcopy(now)  # one unit in the last printed digit is rounding, not a change
    rounded["claims"][0]["ours"] = re.sub(
        r"(\d+)\.(\d\d)", lambda m: f"{float(m.group()) + 0.01:.2f}", rounded["claims"][0]["ours"], count=1
    )
    assert differences(now, rounded) == []


def test_reproduce_writes_into_results_by_default(tmp_path, monkeypatch):
    calls = []
    monkeypatch.setattr(report_module, "write_report", lambda out, work, **kw: calls.append((out, work, kw["reduced"])))
    monkeypatch.chdir(tmp_path)
    assert main(["reproduce", "--quiet"]) == 0
    assert main(["reproduce", "--reduced", "--quiet"]) == 0
    assert calls == [
        (Path("results/reproduce"), Path("results/reproduce"), False),
        (Path("results/reproduce-reduced"), Path("results/reproduce-reduced"), True),
    ]
