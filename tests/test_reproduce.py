"""`pistonnes reproduce --reduced`: the reproduction report is regenerated from nothing,
with a verdict for every claim of the seed and a figure and a conclusion with numbers
for each open question. (Reduced size: the machinery, not the physics.)"""

import re

from pistonnes.cli import main
from pistonnes.reproduce.claims import ALL


def test_reduced_reproduction_writes_the_whole_report(tmp_path):
    out, work = tmp_path / "docs", tmp_path / "work"
    assert main(["reproduce", "--reduced", "--out", str(out), "--work", str(work), "--device", "cpu", "--quiet"]) == 0
    report = (out / "reproduction.md").read_text()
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
