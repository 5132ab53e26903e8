"""pistonnes robust-study at the CI size: docs/robust_design.md's three studies run and
the report holds their numbers and figures (the reduced size checks the machinery);
section (c) judges each claim's pick on fresh starts, with its stability."""

from __future__ import annotations

import pandas as pd
import pytest

from pistonnes.studies.robust.report import write_study


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    root = tmp_path_factory.mktemp("robust-study")
    path = write_study(root / "out", root / "work", device="cpu", reduced=True, log=lambda *a: None)
    return path, root


def test_the_reduced_study_writes_its_report(study):
    path, tmp_path = study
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


def test_part_c_judges_each_pick_on_fresh_starts_and_states_the_rule(study):
    """Section (c) states its rule; each piston's verdict of a claim is the one all its
    fresh sets give, else undecided (verdicts.combine), and the report's counts are
    those verdicts'; claim 6 picks nothing, so every fresh set gives the sweep's."""
    from pistonnes.studies.reproduction.verdicts import combine
    from pistonnes.studies.robust.report import CLAIMS
    from pistonnes.studies.robust.studies import REDUCED

    path, root = study
    text = path.read_text()
    assert "**The rule of (c).**" in text and "judged on the same design integrated again from fresh starts" in text
    assert "| claim | rule | agrees | partly | disagrees | undecided | no value |" in text
    v = pd.read_csv(root / "work" / "claims" / "verdicts.csv", index_col="scenario")
    assert len(v) == REDUCED.claim_pistons
    for claim in CLAIMS:
        fresh = [f"{claim} fresh {f}" for f in range(1, REDUCED.claim_fresh + 1)]
        for _, row in v.iterrows():
            combined = combine([row[c] for c in fresh], "fresh set")
            assert (row[claim], row[claim + " stability"]) == (combined.verdict, combined.stability)
        counts = v[claim].value_counts()
        table = text[text.index("| claim | rule | agrees |") :].split("\n\n")[0]
        line = next(ln for ln in table.splitlines() if ln.startswith(f"| {claim} |"))
        cells = [c.strip() for c in line.split("|")[3:8]]
        for cell, verdict in zip(cells, ("agrees", "partly", "disagrees", "undecided", "no value"), strict=True):
            assert cell.startswith(f"{counts.get(verdict, 0)} ("), (claim, verdict, line)
    assert (
        v[[f"claim 6 fresh {f}" for f in range(1, REDUCED.claim_fresh + 1)]].to_numpy()
        == v[["claim 6 picked"]].to_numpy()
    ).all()


def test_part_c_judged_on_the_sweeps_own_starts_again_gives_the_picked_verdicts(study):
    """The picks' design_ids integrated again on the sweep's own starts (fresh set 0:
    its rows again) and judged as on fresh ones give the verdicts judged on the sweep:
    the re-evaluated rows are the picks' own."""
    from pistonnes.io.dataset import read_sweep
    from pistonnes.studies.robust.report import _piston, judge_again, pick_claims
    from pistonnes.studies.robust.studies import REDUCED, claim_configs
    from pistonnes.sweep.reevaluate import integrate_again

    _, root = study
    configs = claim_configs(REDUCED)
    tables = {name: read_sweep(root / "work" / "claims" / name) for name in configs}
    for s in range(REDUCED.claim_pistons):
        maps = _piston(tables, s)
        verdicts, ids, picked = pick_claims(maps)
        again = {
            name: integrate_again(cfg, ids[name], fresh=0, device="cpu")[0].set_index("design_id")
            for name, cfg in configs.items()
            if ids[name]
        }
        judged, values = judge_again(maps, verdicts, again)
        assert judged == verdicts
        assert values == pytest.approx(picked)


def test_a_regenerated_report_keeps_the_sections_other_commands_made():
    """robust-study rewrites (a)-(c) and the closing section; section (d), made by
    pistonnes optimize and pistonnes.studies.robust.two_pendulums, is carried over as it
    was, and nothing it makes is carried twice."""
    from pistonnes.studies.robust.report import HOW, carried_sections

    made = ["## (a) A", "## (b) B"]
    old = "\n".join(["# title", "", "## (a) A", "old a", "", "## (d) Two", "kept", "| x |", "", HOW, "old how"])
    assert carried_sections(old, made) == ["## (d) Two", "kept", "| x |", ""]
    assert carried_sections("# title\n## (a) A\nx\n", made) == []


def test_the_spring_alone_order_of_a_pendulum():
    """k_l = m_t L_t^2 (2 pi n f_crank)^2 puts a pendulum's linear natural frequency at
    engine order n: order 2 at 3600 rpm for m_t = 0.0625 x 0.36 kg, L_t = 42.8 mm; the
    frequency goes as the square root of k_l."""
    from math import pi

    from pistonnes.studies.robust.two_pendulums import spring_order

    m_t, L_t = 0.0625 * 0.36, 0.0428
    k_l = m_t * L_t**2 * (2 * pi * 2 * 3600.0 / 60.0) ** 2
    assert spring_order(k_l, 0.0625, L_t, 0.36) == pytest.approx(2.0, rel=1e-12)
    assert spring_order(k_l / 4, 0.0625, L_t, 0.36) == pytest.approx(1.0, rel=1e-12)
    assert spring_order(0.0, 0.0625, L_t, 0.36) == 0.0


def test_section_d_renders_the_pick_against_the_reference_from_an_optimize_folder(tmp_path, capsys):
    """The two-pendulum section is made from a finished optimize folder: its table holds
    the pick's, the reference's and the paired difference's numbers of optimize.json;
    a folder without a reference is refused in one line."""
    import json

    from pistonnes.optimize.run import run_optimize
    from pistonnes.optimize.spec import load_optimize
    from pistonnes.studies.robust import two_pendulums

    from .test_optimize import REFERENCED

    path = tmp_path / "two.toml"
    path.write_text(REFERENCED.replace("cvar0.5", "cvar0.25"))
    cfg, spec = load_optimize(path)
    run_optimize(cfg, spec, tmp_path / "out", device="cpu", log=lambda *a: None, draw_plots=False)
    assert two_pendulums.main([str(tmp_path / "out"), "pistonnes optimize two.toml"]) == 0
    text = capsys.readouterr().out
    ref = json.loads((tmp_path / "out" / "optimize.json").read_text())["reference"]
    x = ref["reductions"]["cvar0.25:dV_severity_top"]
    row = next(line for line in text.splitlines() if line.startswith("| CVaR 25 % |"))
    for key in ("pick", "reference", "difference"):
        assert f"{x[key]:+.1f} ± {x[key + '_se']:.1f} %" in row, key
    assert text.startswith(two_pendulums.HEADING) and "pendulum 2: μ = 0.0625" in text and "k_l = 3.00" in text
    assert "pistonnes optimize two.toml" in text and "**The answer at this size**" in text
    (tmp_path / "none").mkdir()
    assert two_pendulums.main([str(tmp_path / "none")]) == 2
    assert "holds no finished optimisation" in capsys.readouterr().err
