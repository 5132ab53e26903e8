"""pistonnes robust-study at the CI size: docs/robust_design.md's three studies run and
the report holds their numbers and figures (the reduced size checks the machinery)."""

from __future__ import annotations

from pistonnes.robust_study.report import write_study


def test_the_reduced_study_writes_its_report(tmp_path):
    path = write_study(tmp_path / "out", tmp_path / "work", device="cpu", reduced=True, log=lambda *a: None)
    text = path.read_text()
    for heading in (
        "## (a) Which parameters matter",
        "## (b) The robust design",
        "## (c) Does any piston inside Table 1",
    ):
        assert heading in text
    assert "> **Reduced size**" in text and "at commit" in text
    # the pendulum's length has no say in the 2-DOF baseline: its indices there are 0 exactly
    row = next(line for line in text.splitlines() if line.startswith("| L_t |"))
    assert row.split("|")[3].strip() == "+0.00 ± 0.00" and row.split("|")[4].strip() == "+0.00 ± 0.00"
    assert "| claim 4 |" in text and "| claim 6 |" in text
    figures = sorted(p.name for p in (tmp_path / "out" / "robust_design").iterdir())
    assert figures == [
        "a_sobol-base_severity_top.png",
        "a_sobol-dV_severity_top.png",
        "b_convergence.png",
        "b_distribution.png",
        "c_claims.png",
    ]
    for name in figures:
        assert f"(robust_design/{name})" in text
