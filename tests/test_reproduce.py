"""`pistonnes reproduce --reduced`: the reproduction report is regenerated from nothing,
with a verdict for every claim of the seed, combined over independent replicate sets
with its stability (undecided where the sets differ), and a figure and a conclusion
with numbers for each open question, stating the commit and size it was made at; its
numbers match the reduced-size reference committed with docs/reproduction.md. (Reduced
size: the machinery, not the physics.)"""

import copy
import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pistonnes.cli.main import main
from pistonnes.studies.reproduction import report as report_module
from pistonnes.studies.reproduction.claims import ALL, severity_rule, speed_rule
from pistonnes.studies.reproduction.report import REGENERATE, differences
from pistonnes.studies.reproduction.studies import SETS_REDUCED, first_start, study_config
from pistonnes.studies.reproduction.verdicts import UNDECIDED, combine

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


STABILITY = re.compile(
    r"^(?:(agrees|partly|disagrees) in (\d+) of (\d+) replicate sets?"
    r"|undecided: ((?:agrees|partly|disagrees) in \d+)(?:; ((?:agrees|partly|disagrees) in \d+))+ \(of (\d+) replicate sets\))$"
)


def test_reduced_reproduction_writes_the_whole_report(reduced):
    out = reduced
    report = (out / "reproduction.md").read_text()
    changes = report.index("## What changed since the previous report, and why")
    assert report.index("CHANGE-MARKER") > changes > report.index("## The seed's claims against ours")
    table = report[report.index("| # | claim |") :]
    rows = [ln for ln in table[: table.index("\n\n")].splitlines() if re.match(r"^\| \d+ \|", ln)]
    assert len(rows) == len(ALL) == 9
    for row in rows:
        assert row.rstrip().endswith(("| **agrees** |", "| partly |", "| **disagrees** |", "| undecided |")), row
        cells = re.split(r"(?<!\\)\|", row)  # cells may hold escaped pipes
        assert len(cells) == 9 and re.search(r"\d", cells[4]), "our number is a number"
        stability, verdict = cells[6].strip(), cells[7].strip().strip("*")
        m = STABILITY.match(stability)
        assert m, stability
        if verdict == UNDECIDED:
            assert stability.startswith("undecided: ") and stability.endswith(f"(of {SETS_REDUCED} replicate sets)")
        else:
            assert m.group(1) == verdict and m.group(2) == m.group(3) == str(SETS_REDUCED), row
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


def test_the_record_holds_every_sets_verdict_and_the_stability_they_make(reduced):
    """reproduction.json: per claim, every replicate set's verdict and numbers, and the
    combined verdict and stability that verdicts.combine gives from them; the sets ran
    with start seeds 1, 2, ... and at least two starts, and are independent (a set of
    the same starts would give the same numbers in every claim)."""
    now = json.loads((reduced / "reproduction.json").read_text())
    assert [s["start_seed"] for s in now["sets"]] == list(range(1, SETS_REDUCED + 1))
    assert all(k >= 2 for s in now["sets"] for k in s["replicates"].values())
    for c in now["claims"]:
        assert len(c["sets"]) == SETS_REDUCED and all(re.search(r"\d", s["ours"]) for s in c["sets"])
        combined = combine([s["verdict"] for s in c["sets"]])
        assert (c["verdict"], c["stability"]) == (combined.verdict, combined.stability)
    assert any(c["sets"][0]["ours"] != c["sets"][1]["ours"] for c in now["claims"]), "the sets are the same run"
    concluded = [q for q in now["questions"] if q["conclusion"] is not None]
    assert len(concluded) == 3  # questions 2-4 conclude; question 1 describes
    for q in concluded:
        assert q["conclusion"] == combine([s["conclusion"] for s in q["sets"]]).verdict


def test_each_sets_single_run_starts_where_its_sweeps_replicate_0_does(reduced):
    """The single run of figs. 15-19 of set j is one trajectory from set j's first start:
    the start replicate 0 of that set's sweeps take (their replicates table), and another
    set's is another start."""
    work = reduced.parent / "work" / "studies"
    for index in range(SETS_REDUCED):
        cfg = study_config("fig15_19", True, index)
        rows = pd.read_parquet(work / f"set-{index + 1}" / "fig12_14" / "replicates")
        first = rows[rows["replicate"] == 0].iloc[0]
        start = first_start(cfg)
        np.testing.assert_allclose(start[:2], [first["start_e_t"], first["start_e_b"]], rtol=1e-12)
        assert abs(start[2]) <= cfg.solver.start_angle and not start[3:].any()
    assert not np.allclose(
        first_start(study_config("fig15_19", True, 0)), first_start(study_config("fig15_19", True, 1))
    )


def test_a_single_run_starts_both_models_where_it_is_asked_to():
    """run_single(initial=...): both models' histories begin at the given start (the
    baseline at its skirt ends, the design at its pendulum's angle too), and without it
    at MODEL.md's centred start."""
    from pistonnes.solver.single import run_single

    cfg = study_config("fig15_19", True, 1)
    start = first_start(cfg)
    run = run_single(cfg, device="cpu", stride=1000, initial=start)
    h = run.histories
    np.testing.assert_allclose(h["2dof"][0, :2], start[:2], rtol=0, atol=1e-18)
    np.testing.assert_allclose(h["3dof"][0, :3], start[:3], rtol=0, atol=1e-18)
    assert not run_single(cfg, device="cpu", stride=1000).histories["3dof"][0, :3].any()


def test_the_comparison_sees_a_changed_number_and_a_changed_verdict(reduced):
    now = json.loads((reduced / "reproduction.json").read_text())
    assert differences(now, copy.deepcopy(now)) == []
    moved = copy.deepcopy(now)
    moved["claims"][0]["sets"][1]["ours"] = re.sub(
        r"\d+\.\d+", lambda m: f"{float(m.group()) + 0.5:.2f}", moved["claims"][0]["sets"][1]["ours"], count=1
    )
    assert len(differences(now, moved)) == 1
    flipped = copy.deepcopy(now)
    flipped["claims"][1]["verdict"] = "disagrees" if now["claims"][1]["verdict"] != "disagrees" else "agrees"
    assert any("verdict" in d for d in differences(now, flipped))
    one_set = copy.deepcopy(now)  # a set's verdict that moves, though the combined one does not
    one_set["claims"][1]["sets"][0]["verdict"] = (
        "partly" if now["claims"][1]["sets"][0]["verdict"] != "partly" else "agrees"
    )
    assert any("set 1: verdict" in d for d in differences(now, one_set))
    unstable = copy.deepcopy(now)
    unstable["claims"][2]["stability"] = "undecided: agrees in 1; partly in 1 (of 2 replicate sets)"
    assert any("stability" in d for d in differences(now, unstable))
    concluded = next(k for k, q in enumerate(now["questions"]) if q["conclusion"] is not None)
    other = copy.deepcopy(now)
    other["questions"][concluded]["conclusion"] = "something else"
    assert any("conclusion" in d for d in differences(now, other))
    fewer = copy.deepcopy(now)
    fewer["sets"] = fewer["sets"][:1]
    assert any("replicate sets" in d for d in differences(now, fewer))
    rounded = copy.deepcopy(now)  # one unit in the last printed digit is rounding, not a change
    rounded["claims"][0]["sets"][0]["ours"] = re.sub(
        r"(\d+)\.(\d\d)", lambda m: f"{float(m.group()) + 0.01:.2f}", rounded["claims"][0]["sets"][0]["ours"], count=1
    )
    assert differences(now, rounded) == []
    old = {k: v for k, v in now.items() if k != "sets"}  # a reference from before the replicate sets
    assert differences(now, old) == ["the reference holds no replicate sets (a record made before them)"]


@pytest.mark.parametrize(
    "per_set, verdict, stability",
    [
        (["disagrees"] * 5, "disagrees", "disagrees in 5 of 5 replicate sets"),
        (["agrees"], "agrees", "agrees in 1 of 1 replicate set"),
        (["agrees", "partly", "agrees"], UNDECIDED, "undecided: agrees in 2; partly in 1 (of 3 replicate sets)"),
        (["disagrees", "partly"], UNDECIDED, "undecided: partly in 1; disagrees in 1 (of 2 replicate sets)"),
        (
            ["disagrees", "agrees", "disagrees", "partly"],
            UNDECIDED,
            "undecided: disagrees in 2; agrees in 1; partly in 1 (of 4 replicate sets)",
        ),
        (
            ["k_t = 40", "k_t = 60", "k_t = 40"],
            UNDECIDED,
            "undecided: k_t = 40 in 2; k_t = 60 in 1 (of 3 replicate sets)",
        ),
    ],
)
def test_a_verdict_that_differs_between_replicate_sets_is_undecided(per_set, verdict, stability):
    combined = combine(per_set)
    assert (combined.verdict, combined.stability, combined.per_set) == (verdict, stability, tuple(per_set))
    assert combined.decided == (verdict != UNDECIDED)


def test_no_replicate_set_is_no_verdict():
    with pytest.raises(ValueError):
        combine([])


def _map(best_dv: float, best_se: float) -> pd.DataFrame:
    """A made-up k_t x c_t map at one speed: every design +1 ± 1 %, but one near
    c_t = 0.01 at best_dv ± best_se, and the designs above 0.02 at -5 ± 0.5 %."""
    rows = []
    for k_t in (10.0, 20.0, 30.0):
        for c_t in (0.0, 0.005, 0.01, 0.015, 0.025, 0.03):
            dv, se = (-5.0, 0.5) if c_t > 0.02 else (1.0, 1.0)
            if (k_t, c_t) == (20.0, 0.01):
                dv, se = best_dv, best_se
            rows.append(
                {"design_id": len(rows), "k_t": k_t, "c_t": c_t, "dV_severity_top": dv, "dV_severity_top_se": se}
            )
    df = pd.DataFrame(rows)
    df["dV_severity_top_significant"] = pd.array(
        np.abs(df["dV_severity_top"]) >= 2 * df["dV_severity_top_se"], dtype="boolean"
    )
    df["status"] = "ok"
    return df


def test_claim_4s_best_design_is_judged_on_its_reevaluation_where_given():
    """The rule picks the best design near c_t = 0.01 on the map; given that design's
    row integrated again, it judges the 10-30 % on that row: a lucky +20 % that comes
    back as +2 no longer counts (the winner's curse), and the means stay the map's."""
    df = _map(20.0, 2.0)
    verdict, best, m01, _, mab, _ = severity_rule(df)
    assert verdict == "agrees" and best["design_id"] == 8 and mab < m01
    again = best.copy()
    again["dV_severity_top"], again["dV_severity_top_significant"] = 2.0, False
    verdict_again, judged, m01_again, _, mab_again, _ = severity_rule(df, again=again)
    assert verdict_again == "partly" and judged["dV_severity_top"] == 2.0
    assert (m01_again, mab_again) == (m01, mab)


def test_claim_5s_best_value_is_judged_on_its_reevaluation_where_given():
    """The rule picks the stiffness (damping) significantly better at the most speeds on
    each sweep; given its rows integrated again, the shares are theirs."""
    speeds = [3000.0 + 200 * j for j in range(7)]

    def sweep(axis, good):
        rows = [
            {
                "design_id": i * 7 + j,
                axis: v,
                "speed_rpm": s,
                "dV_severity_top": 8.0 if v == good else -1.0,
                "dV_severity_top_se": 1.0,
            }
            for i, v in enumerate((10.0, 40.0, 70.0))
            for j, s in enumerate(speeds)
        ]
        df = pd.DataFrame(rows)
        df["dV_severity_top_significant"] = pd.array(np.abs(df["dV_severity_top"]) >= 2.0, dtype="boolean")
        df["status"] = "ok"
        return df

    fig10, fig11 = sweep("k_t", 40.0), sweep("c_t", 70.0)
    verdict, rows = speed_rule(fig10, fig11)
    assert verdict == "agrees" and [best for _, _, best, _ in rows] == [40.0, 70.0]
    again10 = fig10[fig10["k_t"] == 40.0].copy()
    again10.loc[again10.index[:3], "dV_severity_top"] = -2.0  # 4 of 7 speeds better on fresh starts
    again = {"fig10": again10, "fig11": fig11[fig11["c_t"] == 70.0]}
    verdict_again, rows_again = speed_rule(fig10, fig11, again=again)
    assert verdict_again == "partly" and rows_again[0][3]["significant"] == pytest.approx(4 / 7)


def test_reproduce_writes_into_results_by_default(tmp_path, monkeypatch):
    calls = []
    monkeypatch.setattr(
        report_module, "write_report", lambda out, work, **kw: calls.append((out, work, kw["reduced"], kw["sets"]))
    )
    monkeypatch.chdir(tmp_path)
    assert main(["reproduce", "--quiet"]) == 0
    assert main(["reproduce", "--reduced", "--quiet", "--sets", "3"]) == 0
    assert calls == [
        (Path("results/reproduce"), Path("results/reproduce"), False, None),
        (Path("results/reproduce-reduced"), Path("results/reproduce-reduced"), True, 3),
    ]


def test_no_replicate_sets_is_refused_before_any_study(tmp_path, capsys):
    assert (
        main(
            [
                "reproduce",
                "--reduced",
                "--sets",
                "0",
                "--out",
                str(tmp_path / "o"),
                "--work",
                str(tmp_path / "o"),
                "--quiet",
            ]
        )
        == 2
    )
    assert "--sets 0" in capsys.readouterr().err and not (tmp_path / "o" / "studies").exists()
