"""The seed's claims, each measured on our studies with its uncertainty and a verdict.

Every claim returns a :class:`Claim`: the seed's words, our number and its standard
error, the rule that decides the verdict (written before looking at the number), the
verdict, and a note. Improvements are in % (positive = better), over the evaluation
cycles; standard errors propagate std/sqrt(cycles) (analysis/estimates.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from pistonnes.analysis.spectra import amplitude_spectrum
from pistonnes.plots.run import evaluation_windows
from pistonnes.studies.reproduction.studies import StudyResults

CYCLE = 720.0


@dataclass
class Claim:
    claim: str
    seed: str
    ours: str
    rule: str
    verdict: str  # "agrees", "partly", "disagrees" (over replicate sets also "undecided": verdicts.py)
    note: str = ""


def _ok(df: pd.DataFrame) -> pd.DataFrame:
    return df[df["status"] == "ok"]


def significant(flags: pd.Series) -> pd.Series:
    """The significance flags as plain booleans: unknown (no standard error, e.g. one
    evaluation cycle) counts as not significant."""
    return pd.Series(flags.to_numpy(dtype=bool, na_value=False), index=flags.index)


def _mean_se(values: pd.Series, ses: pd.Series) -> tuple[float, float]:
    """Mean of several improvements and its standard error (independent runs)."""
    values, ses = values.to_numpy(float), ses.to_numpy(float)
    return float(values.mean()), float(np.sqrt(np.sum(ses**2)) / len(values))


def _window(r: StudyResults, model: str) -> tuple[float, float]:
    """The single run's evaluation window of ``model`` as crank angles [deg]: from the end
    of its own warm-up (until stationary, ``warmup_used``) over its evaluation cycles."""
    first, n = evaluation_windows(r.single.metrics)[model]
    return -360.0 + CYCLE * first, -360.0 + CYCLE * (first + n)


def _evaluation(r: StudyResults, model: str) -> pd.DataFrame:
    """The single run's history rows of ``model`` in its evaluation window."""
    lo, hi = _window(r, model)
    h = r.history[r.history["model"] == model]
    return h[(h["theta_deg"] >= lo) & (h["theta_deg"] < hi)]


def six_translations(r: StudyResults) -> Claim:
    m = r.single.metrics.set_index("model").loc["2dof"]
    top, bottom = m["impacts_top"], m["impacts_bottom"]
    se_t, se_b = m["impacts_top_se"], m["impacts_bottom_se"]
    ok = 5.0 <= top <= 7.0 and 5.0 <= bottom <= 7.0
    return Claim(
        "Six side-to-side translations of the piston per cycle (2-DOF)",
        "six side-to-side piston translations in both models",
        f"top {top:.2f} ± {se_t:.2f}, bottom {bottom:.2f} ± {se_b:.2f} per cycle",
        "agrees if both ends make 5 to 7 per cycle",
        "agrees" if ok else "disagrees",
    )


def thrust_side(r: StudyResults) -> Claim:
    cfg = r.configs["fig15_19"]
    h = _evaluation(r, "2dof")
    p = cfg.piston
    deg = (h["theta_deg"].to_numpy() + 360.0) % CYCLE - 360.0
    e_pin = (1 - p.a / p.L) * h["e_t"].to_numpy() + p.a / p.L * h["e_b"].to_numpy()
    expansion = (deg > 0) & (deg < 180)
    fraction = float(np.mean(e_pin[expansion] > 0))
    worst = float(max(np.abs(h["e_t"]).max(), np.abs(h["e_b"]).max()) / p.clearance)
    ok = fraction > 0.8 and worst < 2.5
    return Claim(
        "On the thrust side through the combustion stroke; eccentricities near the ±18 µm clearance",
        "the piston stays at the thrust side during combustion; eccentricities in the proximity of the clearance (±18 µm)",
        f"pin on the thrust side for {100 * fraction:.0f} % of the expansion stroke; largest |e| = {worst:.2f} clearances ({worst * p.clearance * 1e6:.0f} µm)",
        "agrees if > 80 % of the expansion stroke on the thrust side and |e| < 2.5 clearances",
        "agrees" if ok else "disagrees",
        "Past the clearance is Hertzian penetration: kilonewtons of combustion side force press the skirt about one clearance into the wall.",
    )


def _spectrum(r: StudyResults, model: str, h: pd.DataFrame, values: np.ndarray):
    return amplitude_spectrum(h["theta_deg"].to_numpy(), values, *_window(r, model))


def _order_amplitude(orders, amplitude, k: float) -> float:
    return float(amplitude[np.argmin(np.abs(orders - k))])


def spectra(r: StudyResults) -> Claim:
    cfg = r.configs["fig15_19"]
    p = cfg.piston
    h = r.history[r.history["model"] == "2dof"]
    e_pin = (1 - p.a / p.L) * h["e_t"].to_numpy() + p.a / p.L * h["e_b"].to_numpy()
    o, a_tr = _spectrum(r, "2dof", h, e_pin)
    _, a_rot = _spectrum(r, "2dof", h, h["beta"].to_numpy())
    half_orders = np.arange(0.5, 8.01, 0.5)
    tr = {k: _order_amplitude(o, a_tr, k) for k in half_orders}
    rot = {k: _order_amplitude(o, a_rot, k) for k in half_orders}
    top_tr = sorted(tr, key=tr.get, reverse=True)[:2]
    top_rot = sorted(rot, key=rot.get, reverse=True)[:2]
    # a rotation moves the skirt ends by beta L/2: compare like with like, in metres
    ratio = rot[1.0] * p.L / 2 / tr[1.0]
    dominated = set(top_tr) == {1.0, 2.0} and set(top_rot) == {1.0, 2.0}
    partly = {1.0} <= set(top_tr) and {1.0} <= set(top_rot)
    verdict = "agrees" if dominated and ratio >= 5 else ("partly" if partly else "disagrees")
    return Claim(
        "Translation and rotation spectra dominated by engine orders 1 and 2; rotation an order of magnitude above translation",
        "translation and rotation dominant at the first and second engine orders; rotation's amplitude one order of magnitude greater than translation's at order 1",
        f"largest orders: translation {top_tr[0]:g}, {top_tr[1]:g}; rotation {top_rot[0]:g}, {top_rot[1]:g}; at order 1, rotation moves the skirt ends by {ratio:.2f}× the translation",
        "agrees if orders 1 and 2 lead both spectra and rotation (as β L/2) is ≥ 5× translation at order 1; partly if order 1 leads both",
        verdict,
        "The seed compares a rotation with a translation without a length scale; here both are skirt-end displacements (β L/2 against e_pin).",
    )


def _fig12(r: StudyResults) -> pd.DataFrame:
    return _ok(r.designs["fig12_14"])


def _averaged(r: StudyResults) -> str:
    """What a map's values average, in words: "20 cycles from each of 2 starts"."""
    s = r.configs["fig12_14"].solver
    starts = f" from each of {s.replicates} starts" if s.replicates > 1 else ""
    return f"{s.eval_cycles} cycles{starts}"


def severity_rule(df: pd.DataFrame, again: pd.Series | None = None):
    """Claim 4's rule on a k_t x c_t map at one speed (its ok designs): (verdict, the best
    design near c_t = 0.01, mean and se at 0.01, mean and se above 0.02).

    ``again``: the best design's row integrated again from starts its choice did not see
    (pistonnes.sweep.reevaluate): the best is still chosen on ``df``, but whether it
    improves by 10-30 % is judged on ``again``, free of the upward bias of a maximum over
    noisy designs (the returned best is then ``again``). The means at and above 0.02 are
    over fixed designs, and stay ``df``'s."""
    near = df[(df["c_t"] >= 0.005 - 1e-12) & (df["c_t"] <= 0.015 + 1e-12)]
    best = near.loc[near["dV_severity_top"].idxmax()]
    if again is not None:
        best = again
    at01 = df[np.isclose(df["c_t"], 0.01)]
    above = df[df["c_t"] > 0.02 + 1e-12]
    m01, s01 = _mean_se(at01["dV_severity_top"], at01["dV_severity_top_se"])
    mab, sab = _mean_se(above["dV_severity_top"], above["dV_severity_top_se"])
    significant_best = bool(significant(pd.Series([best["dV_severity_top_significant"]])).iloc[0])
    up_to_20 = 10.0 <= best["dV_severity_top"] <= 30.0 and significant_best
    worse = mab < m01 - 2 * np.hypot(s01, sab)
    verdict = "agrees" if up_to_20 and worse else ("partly" if up_to_20 or worse else "disagrees")
    return verdict, best, m01, s01, mab, sab


def severity_near_001(r: StudyResults) -> Claim:
    verdict, best, m01, s01, mab, sab = severity_rule(_fig12(r))
    one = _ok(r.designs["noise_one_cycle"])
    one01 = one[np.isclose(one["c_t"], 0.01)]["dV_severity_top"]
    note = (
        f"From a single cycle, as the seed computed its maps, the same designs at c_t = 0.01 range from {one01.min():+.0f} to {one01.max():+.0f} %, "
        f"and {100 * np.mean(np.abs(one['dV_severity_top']) >= 20):.0f} % of the one-cycle map lies beyond ±20 % (question 1: one cycle scatters by about "
        f"as much as the seed's reported gains). Over {_averaged(r)} our gains near c_t = 0.01 are a few per cent."
    )
    return Claim(
        "Severity at the skirt top improved by up to about 20 % near c_t ≈ 0.01, worsening above 0.02 (3500 rpm)",
        "accelerations noticeably improve (up to 20 %) as damping approaches 0.01 N m s/rad; the trend reverses above 0.02",
        f"best near c_t = 0.01: {best['dV_severity_top']:+.1f} ± {best['dV_severity_top_se']:.1f} % (k_t = {best['k_t']:g}, c_t = {best['c_t']:g}); "
        f"mean over k_t at c_t = 0.01: {m01:+.1f} ± {s01:.1f} %, at c_t > 0.02: {mab:+.1f} ± {sab:.1f} %",
        "agrees if the best design near 0.01 improves significantly by 10-30 % and the mean above 0.02 is lower than at 0.01 by more than 2 standard errors; partly if one of the two",
        verdict,
        note,
    )


def _speed_shares(df: pd.DataFrame, axis: str) -> pd.DataFrame:
    """Per value of ``axis``, over its ok rows (one per speed): the share of speeds where
    severity improves, where it improves significantly, and the least and largest ΔV."""
    return (
        _ok(df)
        .groupby(axis)
        .apply(
            lambda g: pd.Series(
                {
                    "improved": float((g["dV_severity_top"] > 0).mean()),
                    "significant": float(
                        ((g["dV_severity_top"] > 0) & significant(g["dV_severity_top_significant"])).mean()
                    ),
                    "min": g["dV_severity_top"].min(),
                    "max": g["dV_severity_top"].max(),
                }
            ),
            include_groups=False,
        )
    )


def speed_rule(fig10: pd.DataFrame, fig11: pd.DataFrame, again: dict[str, pd.DataFrame] | None = None):
    """Claim 5's rule on the k_t x speed and c_t x speed sweeps: (verdict, per sweep its
    name, axis, best value and that value's shares and range over speed).

    ``again``: per sweep ("fig10", "fig11"), the best value's rows at every speed
    integrated again from starts its choice did not see: the best is still chosen on the
    sweep, its shares are ``again``'s (as severity_rule's ``again``)."""
    rows = []
    for name, axis, frame in (("fig10", "k_t", fig10), ("fig11", "c_t", fig11)):
        per = _speed_shares(frame, axis)
        best = per["significant"].idxmax()
        judged = per if again is None else _speed_shares(again[name], axis)
        rows.append((name, axis, best, judged.loc[best]))
    robust = all(s["significant"] >= 6 / 7 - 1e-9 for *_, s in rows)
    some = any(s["improved"] >= 6 / 7 - 1e-9 for *_, s in rows)
    return ("agrees" if robust else ("partly" if some else "disagrees")), rows


def robust_over_speed(r: StudyResults) -> Claim:
    verdict, rows = speed_rule(r.designs["fig10"], r.designs["fig11"])
    text = "; ".join(
        f"{name} (best {axis} = {best:g}): significantly better at {100 * s['significant']:.0f} % of speeds, ΔV from {s['min']:+.1f} to {s['max']:+.1f} %"
        for name, axis, best, s in rows
    )
    note = "Improvements of a few per cent with standard errors of 2-3 % change sign from speed to speed; question 3 compares the spread with speed against the conventional remedies'."
    return Claim(
        "Improvement robust over 3000-4200 rpm (figs. 10, 11)",
        "the absorber performance shows robustness with engine speed in both scenarios",
        text,
        "agrees if, in both sweeps, some design improves severity significantly at ≥ 6 of the 7 speeds; partly if some design improves (significantly or not) at ≥ 6 of 7",
        verdict,
        note,
    )


def impacts_rule(df: pd.DataFrame):
    """Claim 6's rule on a k_t x c_t map at one speed (its ok designs): (verdict, mean and
    se of the top's and the bottom's impact improvement over the band c_t 0.01-0.02)."""
    band = df[(df["c_t"] >= 0.01 - 1e-12) & (df["c_t"] <= 0.02 + 1e-12)]
    mt, st = _mean_se(band["dV_impacts_top"], band["dV_impacts_top_se"])
    mb, sb = _mean_se(band["dV_impacts_bottom"], band["dV_impacts_bottom_se"])
    signs = mt > 2 * st and mb < -2 * sb
    sizes = 12.5 <= mt <= 50 and -50 <= mb <= -12.5
    return ("agrees" if signs and sizes else ("partly" if signs else "disagrees")), mt, st, mb, sb


def impacts_tradeoff(r: StudyResults) -> Claim:
    verdict, mt, st, mb, sb = impacts_rule(_fig12(r))
    one = _ok(r.designs["noise_one_cycle"])
    one_band = one[(one["c_t"] >= 0.01 - 1e-12) & (one["c_t"] <= 0.02 + 1e-12)]
    base = r.single.metrics.set_index("model").loc["2dof"]
    lo_t, hi_t = one_band["dV_impacts_top"].min(), one_band["dV_impacts_top"].max()
    lo_b, hi_b = one_band["dV_impacts_bottom"].min(), one_band["dV_impacts_bottom"].max()
    reach = hi_t >= 25 and lo_b <= -25
    note = (
        f"About six impacts a cycle at each end: one impact more or less is ±{100 / base['impacts_top']:.0f} %, so the seed's ±25 % is about ±1.5 impacts a cycle. "
        f"From a single cycle the same band gives {lo_t:+.0f} to {hi_t:+.0f} % at the top and {lo_b:+.0f} to {hi_b:+.0f} % at the bottom: "
        + (
            f"a single cycle can show the seed's pattern here, {_averaged(r)} do not."
            if reach
            else "our model does not show the seed's pattern even in a single cycle; the contact pattern at the skirt ends is where our parameters and the seed's differ."
        )
    )
    return Claim(
        "Impacts at the top down about 25 % and at the bottom up about 25 % for c_t 0.01-0.02 (3500 rpm)",
        "number of impacts reduces up to 25 % at the top; at the bottom a 25 % exacerbation",
        f"mean over the band: top {mt:+.1f} ± {st:.1f} %, bottom {mb:+.1f} ± {sb:.1f} % (+ = fewer impacts)",
        "agrees if the top improves and the bottom worsens, each by more than 2 standard errors, by 12.5-50 %; partly if only the signs match",
        verdict,
        note,
    )


def energy_unchanged(r: StudyResults) -> Claim:
    df = _fig12(r)
    med = float(np.median(np.abs(df["dV_energy"])))
    frac_sig = float(significant(df["dV_energy_significant"]).mean())
    lo, hi = df["dV_energy"].min(), df["dV_energy"].max()
    by_c = df.groupby("c_t")["dV_energy"].mean()
    note = f"The energy criterion moves with the absorber's damping: its mean over k_t goes from {by_c.iloc[0]:+.1f} % at c_t = {by_c.index[0]:g} to {by_c.iloc[-1]:+.1f} % at c_t = {by_c.index[-1]:g} (+ = less energy into the liner)."
    return Claim(
        "Energy transfer largely unchanged",
        "the energy transfer variations are not large in most part of the figure",
        f"median |ΔV energy| over the k_t × c_t map: {med:.1f} %, range {lo:+.1f} to {hi:+.1f} %, {100 * frac_sig:.0f} % of designs significant",
        "agrees if the median |ΔV| is below 10 %",
        "agrees" if med < 10 else "disagrees",
        note,
    )


def stiffness_vs_damping(r: StudyResults) -> Claim:
    cfg = r.configs["fig15_19"]
    h = _evaluation(r, "3dof")
    a = cfg.absorber
    rel = h["gamma"] - h["beta"]
    rel_d = h["gamma_d"] - (h["e_t_d"] - h["e_b_d"]) / cfg.piston.L
    stiff = np.abs(a.k_t * rel**3 + a.k_l * rel).max()
    damp = np.abs(a.c_t * rel_d).max()
    ratio = float(stiff / damp)
    r_max = float(np.abs(rel).max())
    note = (
        f"The ratio grows as k_t r² / (c_t ω) with the relative amplitude r (ours up to {r_max:.2f} rad) and falls with the relative angular speed ω: "
        f"the seed's 12× would follow from a swing about {np.sqrt(12 / ratio):.2f}× ours at the same angular speed, or from a slower relative motion; without its parameters we cannot tell which."
    )
    return Claim(
        "Absorber stiffness moment up to about 12× its damping moment (fig. 15)",
        "the stiffness moment takes values up to 12 times higher than the damping moment",
        f"peak stiffness moment {stiff:.2f} N m, peak damping moment {damp:.2f} N m: {ratio:.1f}×",
        "agrees within a factor 2 (6-24×)",
        "agrees" if 6 <= ratio <= 24 else "disagrees",
        note,
    )


def pendulum(r: StudyResults) -> Claim:
    h = r.history[r.history["model"] == "3dof"]
    o, a = _spectrum(r, "3dof", h, h["gamma"].to_numpy())
    band = (o > 0.25) & (o <= 8)
    dominant = float(o[band][np.argmax(a[band])])
    m = r.single.metrics.set_index("model").loc["3dof"]
    inside = m["bore_margin"] > 0
    ok = abs(dominant - 0.5) < 0.26 and inside
    return Claim(
        "One pendulum oscillation per engine cycle; the pendulum stays inside the bore",
        "the pendulum completes one oscillation every engine cycle; it does not impinge against the liner",
        f"dominant order of γ: {dominant:g} (one period per 720° is order 0.5); smallest bore margin {m['bore_margin'] * 1e3:.1f} mm; |γ| up to {np.degrees(m['gamma_peak']):.0f}° (cycle mean of the peak)",
        "agrees if γ is dominated by order 0.5 and the bore margin stays positive",
        "agrees" if ok else "disagrees",
    )


ALL = (
    six_translations,
    thrust_side,
    spectra,
    severity_near_001,
    robust_over_speed,
    impacts_tradeoff,
    energy_unchanged,
    stiffness_vs_damping,
    pendulum,
)


def claims(r: StudyResults) -> list[Claim]:
    return [f(r) for f in ALL]
