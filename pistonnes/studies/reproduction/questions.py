"""The questions the seed left open, answered with numbers and their uncertainty.

Each function returns a :class:`Answer`: the tables its figure is drawn from and a
paragraph whose numbers come from those tables, and where the answer comes to a
conclusion (question 2's "better than", question 4's pick), that conclusion and the rule that
draws it, which pistonnes.studies.reproduction.verdicts combines over replicate sets. Improvements
in % (positive = better) with standard errors over the replicates and their evaluation
cycles.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from pistonnes.analysis.estimates import improvement_columns, t_factor
from pistonnes.studies.reproduction.claims import significant
from pistonnes.studies.reproduction.studies import StudyResults

METRIC = "severity_top"


@dataclass
class Answer:
    title: str
    text: str
    tables: dict[str, pd.DataFrame] = field(default_factory=dict)
    conclusion: str | None = None  # what the text concludes, in a few words; None: no conclusion to judge
    rule: str = ""  # how the conclusion is drawn from the numbers


def _replicates(r: StudyResults, study: str) -> int:
    return int(r.configs[study].solver.replicates)


def _ok(df: pd.DataFrame) -> pd.DataFrame:
    return df[df["status"] == "ok"]


def noise(r: StudyResults) -> Answer:
    """Q1: how much of a single-cycle map is cycle-to-cycle noise."""
    one = r.designs["noise_one_cycle"].set_index(["k_t", "c_t"])
    many = r.designs["fig12_14"].set_index(["k_t", "c_t"])
    both = (
        one[["dV_" + METRIC]]
        .merge(
            many[["dV_" + METRIC, "dV_" + METRIC + "_se", "dV_" + METRIC + "_significant"]],
            left_index=True,
            right_index=True,
            suffixes=("_one", "_many"),
        )
        .dropna()
    )
    d1, dm, se = both["dV_" + METRIC + "_one"], both["dV_" + METRIC + "_many"], both["dV_" + METRIC + "_se"]
    sig = significant(both["dV_" + METRIC + "_significant"])
    cycles = int(r.configs["fig12_14"].solver.eval_cycles)
    k = _replicates(r, "fig12_14")
    rms = float(np.sqrt(np.mean((d1 - dm) ** 2)))
    # the spread one cycle would show if only noise: the per-cycle scatter of the
    # improvement (the mean's se holds cycles x starts cycles)
    one_cycle_se = float(np.median(se) * np.sqrt(cycles * k))
    many_text = f"{cycles}-cycle mean" + (f" over {k} starts" if k > 1 else "")
    root = f"√{cycles}" if k == 1 else f"√({cycles} × {k})"
    flips = float(np.mean(np.sign(d1[sig]) != np.sign(dm[sig]))) if sig.any() else float("nan")
    frac_sig = float(sig.mean())
    corr = float(np.corrcoef(d1, dm)[0, 1]) if len(both) > 2 else float("nan")
    text = (
        f"At 3500 rpm over the seed's k_t × c_t grid ({len(both)} designs), the single-cycle map (one start, one cycle) differs from the {many_text} "
        f"by {rms:.1f} % rms, against a per-cycle scatter of the improvement of {one_cycle_se:.1f} % (the median standard error "
        f"{np.median(se):.1f} % times {root}): a single cycle's map is mostly that scatter. The two maps correlate at r = {corr:.2f}. "
        f"Only {100 * frac_sig:.0f} % of the {cycles}-cycle cells are significant (|ΔV| ≥ {t_factor(k - 1):.2f} se), and among those the single cycle gets "
        f"the sign wrong in {100 * flips:.0f} % of cells. Contours drawn from one cycle, as the seed's were, cannot be read "
        f"at the scale of its reported gains."
    )
    return Answer(
        "How much of a single-cycle map is noise?",
        text,
        {"one": r.designs["noise_one_cycle"], "many": r.designs["fig12_14"]},
    )


def cubic_vs_linear(r: StudyResults) -> Answer:
    """Q2: a cubic spring against a linear one of the same moment at the same angle."""
    cubic = _ok(r.designs["cubic"])
    linear = _ok(r.designs["linear"])
    r_peak = cubic.groupby("k_t")["rel_angle_peak"].mean()
    k_t = r_peak.index.to_numpy(float)
    k_l_matched = k_t * r_peak.to_numpy(float) ** 2  # as studies.linear_config chose them
    partner = k_t[np.abs(linear["k_l"].to_numpy(float)[:, None] - k_l_matched[None, :]).argmin(axis=1)]
    linear = linear.assign(k_t_matched=partner)
    merged = cubic.merge(
        linear, left_on=["k_t", "speed_rpm"], right_on=["k_t_matched", "speed_rpm"], suffixes=("_cubic", "_linear")
    )
    diff = merged["dV_" + METRIC + "_cubic"] - merged["dV_" + METRIC + "_linear"]
    se = np.hypot(merged["dV_" + METRIC + "_se_cubic"], merged["dV_" + METRIC + "_se_linear"])
    mean, mean_se = float(diff.mean()), float(np.sqrt(np.sum(se**2)) / max(len(se), 1))
    wins = float(np.mean(diff > 2 * se)) if len(se) else float("nan")
    losses = float(np.mean(diff < -2 * se)) if len(se) else float("nan")
    spread_c = float(merged.groupby("k_t")["dV_" + METRIC + "_cubic"].std().mean())
    spread_l = float(merged.groupby("k_t")["dV_" + METRIC + "_linear"].std().mean())
    verdict = (
        "better than" if mean > 2 * mean_se else ("worse than" if mean < -2 * mean_se else "not distinguishable from")
    )
    text = (
        f"Each cubic design (k_t at c_t = {r.configs['cubic'].absorber.c_t:g}) is paired with a linear spring of the same mass and damping, "
        f"k_l = k_t r², r the cubic design's relative angle at peak moment averaged over speed, so both springs give the same moment at that angle. "
        f"Over {len(merged)} pairs (designs × speeds), the cubic spring's severity improvement at the skirt top exceeds the linear one's by "
        f"{mean:+.1f} ± {mean_se:.1f} % on average: the cubic spring is {verdict} the linear one. It is significantly better in "
        f"{100 * wins:.0f} % of pairs and significantly worse in {100 * losses:.0f} %. Across speed the improvement varies by "
        f"{spread_c:.1f} % (cubic) and {spread_l:.1f} % (linear), standard deviation over speed averaged over designs."
    )
    return Answer(
        "Is a cubic spring better than a linear one?",
        text,
        {"pairs": merged},
        verdict,
        "better than where the mean paired difference exceeds 2 standard errors, worse than below -2, else not distinguishable from",
    )


REMEDIES = (
    ("remedy_crank_offset", "crank_offset", "crank offset", 1e3, "mm"),
    ("remedy_pin_offset", "C_p", "pin offset", 1e3, "mm"),
    ("remedy_clearance", "clearance", "clearance", 1e6, "µm"),
)


def _complete(grid: pd.DataFrame) -> pd.DataFrame:
    """The (k_t, c_t) designs that are ok at every speed of the grid."""
    n = grid["speed_rpm"].nunique()
    return grid.groupby(["k_t", "c_t"]).filter(lambda g: len(g) == n)


def _against_default(df: pd.DataFrame, axis: str, default: float) -> pd.DataFrame:
    """Improvement of each 2-DOF row over the default piston's row at the same speed."""
    base = df[np.isclose(df[axis], default)].set_index("speed_rpm")
    aligned = base.loc[df["speed_rpm"]].reset_index()
    imp = improvement_columns(df.reset_index(drop=True), aligned)
    return pd.concat([df.reset_index(drop=True)[["speed_rpm", axis]], imp], axis=1)


def remedies(r: StudyResults) -> Answer:
    """Q3: the absorber against crank offset, pin offset and a smaller clearance."""
    rows, curves = [], {}
    defaults = {
        "crank_offset": r.configs["remedy_crank_offset"].engine.crank_offset,
        "C_p": r.configs["remedy_pin_offset"].piston.C_p,
        "clearance": r.configs["remedy_clearance"].piston.clearance,
    }
    for study, axis, label, scale, unit in REMEDIES:
        imp = _against_default(r.designs[study], axis, defaults[axis])
        others = imp[~np.isclose(imp[axis], defaults[axis])]
        per = others.groupby(axis)["dV_" + METRIC].agg(["mean", "min", "std"])
        best = per["mean"].idxmax()
        curve = others[np.isclose(others[axis], best)].sort_values("speed_rpm")
        curves[f"{label} {best * scale:g} {unit}"] = curve
        rows.append((f"{label} {best * scale:g} {unit}", per.loc[best]))
    # the absorber: the design of Q4's grid with the best mean over speed, among those
    # valid (ok) at every speed, as the remedies are
    grid = _complete(_ok(r.designs["robust"]))
    per_design = grid.groupby(["k_t", "c_t"])["dV_" + METRIC].agg(["mean", "min", "std"])
    kt, ct = per_design["mean"].idxmax()
    curve = grid[(grid["k_t"] == kt) & (grid["c_t"] == ct)].sort_values("speed_rpm")
    curves[f"absorber k_t {kt:g}, c_t {ct:g}"] = curve
    rows.append((f"absorber k_t {kt:g}, c_t {ct:g}", per_design.loc[(kt, ct)]))
    parts = [
        f"{name}: mean {s['mean']:+.1f} %, worst speed {s['min']:+.1f} %, spread over speed {s['std']:.1f} %"
        for name, s in rows
    ]
    absorber = rows[-1][1]
    best_remedy = max(rows[:-1], key=lambda x: x[1]["mean"])
    steadier = absorber["std"] < min(s["std"] for _, s in rows[:-1])
    se = pd.concat([c["dV_" + METRIC + "_se"] for c in curves.values()]).median()
    text = (
        "Severity improvement at the skirt top over the default 2-DOF piston across 3000-4200 rpm, for the best setting of each "
        "remedy (best mean over speed) and the absorber design with the best mean over the seed's grid among those valid at every "
        "speed: " + "; ".join(parts) + ". "
        f"The best remedy here is the {best_remedy[0]}. The absorber's improvement {'varies less' if steadier else 'does not vary less'} "
        "with speed than every remedy's, so on these numbers the seed's claim that the absorber is more robust with speed "
        f"{'holds' if steadier else 'does not hold'}. Each point has a standard error of about {se:.1f} % (the median); where the spreads "
        "above differ by about as much, rankings between close entries are not firm."
    )
    return Answer(
        "The absorber against the conventional remedies",
        text,
        {name: c for name, c in curves.items()},
        "holds" if steadier else "does not hold",
        "the claim that the absorber is more robust with speed holds if its spread over speed is below every remedy's",
    )


def robust_design(r: StudyResults) -> Answer:
    """Q4: the design whose worst speed is best, against the best design at each speed."""
    grid = _ok(r.designs["robust"])
    speeds = sorted(grid["speed_rpm"].unique())
    complete = _complete(grid)
    worst = complete.groupby(["k_t", "c_t"])["dV_" + METRIC].min()
    kt, ct = worst.idxmax()
    robust = complete[(complete["k_t"] == kt) & (complete["c_t"] == ct)].set_index("speed_rpm").sort_index()
    best = grid.loc[grid.groupby("speed_rpm")["dV_" + METRIC].idxmax()].set_index("speed_rpm").sort_index()
    gap = best["dV_" + METRIC] - robust["dV_" + METRIC]
    gap_se = np.hypot(best["dV_" + METRIC + "_se"], robust["dV_" + METRIC + "_se"])
    at_worst = robust["dV_" + METRIC].idxmin()
    text = (
        f"Over the seed's grid (k_t 10-110, c_t 0-0.045, {len(speeds)} speeds), the design that maximises the worst-speed severity "
        f"improvement at the skirt top is k_t = {kt:g} N m/rad³, c_t = {ct:g} N m s/rad: its worst speed ({at_worst:g} rpm) still gives "
        f"{robust.loc[at_worst, 'dV_' + METRIC]:+.1f} ± {robust.loc[at_worst, 'dV_' + METRIC + '_se']:.1f} %, and its mean over speed is "
        f"{robust['dV_' + METRIC].mean():+.1f} %. The best single-speed designs reach {best['dV_' + METRIC].min():+.1f} to "
        f"{best['dV_' + METRIC].max():+.1f} %; the robust design gives up {gap.mean():.1f} % on average against them "
        f"(from {gap.min():.1f} to {gap.max():.1f} %, each ± about {gap_se.mean():.1f} %). Both selections take a maximum over noisy "
        "estimates, which favours lucky designs: the best single-speed values are biased upward by up to a few standard errors, "
        "the robust design's worst case less so (it is a minimum first)."
    )
    return Answer(
        "Which design works at every speed?",
        text,
        {"robust": robust.reset_index(), "best": best.reset_index()},
        f"k_t = {kt:g}, c_t = {ct:g}",
        "the design of the grid, valid at every speed, whose worst-speed improvement is largest",
    )


def answers(r: StudyResults) -> list[Answer]:
    return [noise(r), cubic_vs_linear(r), remedies(r), robust_design(r)]
