"""Robust objectives over scenarios (pistonnes.analysis.objectives): values, the infeasible rule, and
standard errors calibrated against independent repeats (z-scores)."""

from __future__ import annotations

import numpy as np
import pytest

from pistonnes.analysis.objectives import Objective, reduce_scenarios
from pistonnes.errors import ConfigError


def _obj(text):
    return Objective.parse(text)


def test_reductions_of_a_hand_made_design():
    """Two designs, 2 listed x 2 sampled scenarios: mean, worst (the lowest improvement,
    the highest raw metric), cvar (the mean of the worst ceil(level S)), p_significant."""
    v = np.array([[[1.0, 4.0], [-2.0, 7.0]], [[3.0, 3.0], [3.0, 3.0]]])
    se = np.full_like(v, 1.0)
    ok = np.ones_like(v, dtype=bool)
    assert reduce_scenarios(_obj("mean:dV_energy"), v, se, ok).value.tolist() == [2.5, 3.0]
    assert reduce_scenarios(_obj("worst:dV_energy"), v, se, ok).value.tolist() == [-2.0, 3.0]
    assert reduce_scenarios(_obj("worst:energy"), v, se, ok).value.tolist() == [7.0, 3.0]
    assert reduce_scenarios(_obj("cvar0.5:dV_energy"), v, se, ok).value.tolist() == [-0.5, 3.0]
    assert reduce_scenarios(_obj("cvar0.25:energy"), v, se, ok).value.tolist() == [7.0, 3.0]
    # significant: dV > 0 and dV >= 2 se
    assert reduce_scenarios(_obj("p_significant:dV_energy"), v, se, ok).value.tolist() == [0.5, 1.0]


def test_a_design_that_fails_in_one_scenario_is_infeasible_and_a_bad_baseline_drops_the_scenario():
    v = np.array([[[1.0, 4.0], [-2.0, 7.0]]])
    se = np.ones_like(v)
    ok = np.ones_like(v, dtype=bool)
    ok[0, 1, 1] = False  # the design is not ok at one scenario
    for text in ("mean:dV_energy", "worst:dV_energy", "cvar0.5:dV_energy"):
        r = reduce_scenarios(_obj(text), v, se, ok)
        assert not r.feasible[0] and np.isnan(r.value[0]) and r.failed_share[0] == 0.25
    # p_significant stays defined: the failed scenario is not an improvement
    assert reduce_scenarios(_obj("p_significant:dV_energy"), v, se, ok).value[0] == 0.25
    # that scenario's baseline failed instead: it is left out, the design is feasible
    valid = np.array([[True, True], [True, False]])
    r = reduce_scenarios(_obj("worst:dV_energy"), v, se, ok, valid)
    assert r.feasible[0] and r.value[0] == -2.0


def test_the_share_significantly_better_has_an_error_where_a_scenario_failed():
    """A failed scenario is not better, and the others still scatter: the share's
    bootstrap error is not zero (it was, when the failed value spoilt the shrinkage)."""
    v = np.array([[[5.0, 1.5, 2.0, 8.0], [0.5, 3.0, 2.5, 7.0]]])
    se = np.ones_like(v)
    ok = np.ones_like(v, dtype=bool)
    ok[0, 0, 0] = False
    r = reduce_scenarios(_obj("p_significant:dV_energy"), v, se, ok, random=True)
    assert r.value[0] == 5 / 8 and r.feasible[0]  # 2, 8, 3, 2.5 and 7 are >= 2 se; 5 failed
    assert r.se[0] > 0.05 and r.se_noise[0] > 0.05


def test_mean_standard_error_propagates_the_per_scenario_errors():
    v = np.zeros((1, 3, 1))
    se = np.array([[[1.0], [2.0], [2.0]]])
    r = reduce_scenarios(_obj("mean:dV_energy"), v, se, np.ones_like(v, dtype=bool))
    assert r.se_noise[0] == pytest.approx(3.0 / 3)
    assert r.se[0] == r.se_noise[0]  # no random samples: nothing to add


def _noise_z(text: str, rng: np.random.Generator) -> np.ndarray:
    """z = (a - b) / sqrt(se_a^2 + se_b^2) of two independent noisy evaluations of 300
    designs on the same 4 x 3 scenarios, their bootstraps seeded from ``rng``."""
    D, L, N = 300, 4, 3
    truth = rng.normal(2.0, 3.0, size=(D, L, N))
    se = rng.uniform(1.0, 3.0, size=(D, L, N))
    ok = np.ones((D, L, N), dtype=bool)
    runs = [
        reduce_scenarios(_obj(text), truth + se * rng.standard_normal(truth.shape), se, ok, seed=int(s))
        for s in rng.integers(1 << 30, size=2)
    ]
    z = (runs[0].value - runs[1].value) / np.hypot(runs[0].se_noise, runs[1].se_noise)
    return z[np.isfinite(z)]


@pytest.mark.statistical
@pytest.mark.parametrize("text", ["mean:dV_energy", "worst:dV_energy", "cvar0.3:dV_energy", "p_significant:dV_energy"])
def test_noise_standard_errors_are_calibrated(text, start_seed):
    """Two independent noisy evaluations of the same designs on the same scenarios differ
    by z = (a - b) / sqrt(se_a^2 + se_b^2) with rms within 0.85-1.15 (300 designs); for
    the worst case and the share significantly better from 0.8: their bootstraps, of a
    minimum and of a count over scenarios of similar values, are conservative (by about
    3.5 % here; up to about 15 % elsewhere: pistonnes.analysis.objectives).

    Over 400 other seeds the rms was 0.999 +- 0.039 (mean), 0.965 +- 0.040 (worst),
    1.006 +- 0.042 (cvar0.3) and 0.966 +- 0.041 (p_significant), normal to the eye (an
    rms of 300 terms): every bound lies 3.4 or more of those deviations away, a false
    alarm of 4e-4 at most. (p_significant's lower bound was 0.85, 2.8 deviations: 2e-3.)"""
    z = _noise_z(text, np.random.default_rng([5, start_seed]))
    assert len(z) > 250
    low = 0.8 if text.startswith(("worst", "p_significant")) else 0.85
    assert low < np.sqrt(np.mean(z**2)) < 1.15, np.sqrt(np.mean(z**2))


def _sampling_z(text: str, rng: np.random.Generator):
    """z on the total se of the objective over one random set of 12 pistons against
    another independent set (and new cycles), 300 designs; and the first set's result."""
    D, L, N = 300, 2, 12
    design_effect = rng.normal(0, 2, size=(D, 1, 1))

    def draw():
        # each design meets its own independent set of pistons: z over designs is then
        # a sample of independent repeats
        piston = rng.normal(0, 4, size=(D, L, N))
        se = np.full((D, L, N), 1.5)
        v = (
            design_effect
            + piston
            + rng.normal(0, 1, size=(D, L, N)) * (1 + design_effect**2 / 8)
            + se * rng.standard_normal((D, L, N))
        )
        return reduce_scenarios(_obj(text), v, se, np.ones((D, L, N), bool), random=True, seed=int(rng.integers(1e9)))

    a, b = draw(), draw()
    return (a.value - b.value) / np.hypot(a.se, b.se), a


@pytest.mark.statistical
@pytest.mark.parametrize("text", ["mean:dV_energy", "cvar0.5:dV_energy"])
def test_sampling_standard_errors_cover_a_new_set_of_random_scenarios(text, start_seed):
    """Random scenarios: the objective over one random set of pistons against another
    independent set (and new cycles), z on the total se (noise and sampling): rms within
    0.8-1.25 (the bootstrap of a tail mean over 12 samples is rougher than the noise's).
    Over 200 other seeds the rms was 1.043 +- 0.042 (mean) and 1.047 +- 0.042 (cvar0.5):
    the bounds lie 4.8 or more deviations away, a false alarm below 1e-5."""
    z, a = _sampling_z(text, np.random.default_rng([11, start_seed]))
    assert 0.8 < np.sqrt(np.mean(z**2)) < 1.25, np.sqrt(np.mean(z**2))
    assert np.all(a.se >= a.se_noise - 1e-12)


@pytest.mark.parametrize(
    "text, words",
    [
        ("worst", ["reduction:metric"]),
        ("best:dV_energy", ["'best'", "mean, worst"]),
        ("cvar1.5:dV_energy", ["cvar level 1.5", "(0, 1]"]),
        ("mean:dV_velocity", ["dV_velocity", "expected one of"]),
        ("p_significant:energy", ["p_significant", "dV_"]),
    ],
)
def test_bad_objectives_are_one_line_errors(text, words):
    with pytest.raises(ConfigError) as err:
        Objective.parse(text)
    msg = str(err.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg, (w, msg)


def _paired(text: str, rng: np.random.Generator):
    """240 pairs of designs on one random set of 12 pistons that both feel: z of their
    difference over that set against another independent set (total se), z over the same
    set with new cycles (se_noise), each pair's se over the se of its two designs'
    objectives combined as if independent, and the first evaluation's results."""
    from pistonnes.analysis.objectives import reduce_difference

    pairs, L, N = 240, 2, 12
    obj = _obj(text)
    effects = rng.normal(0, 2, size=(pairs, 2, 1, 1))
    se = np.full((2, L, N), 1.0)
    ok = np.ones((2, L, N), bool)

    def truth():
        piston = rng.normal(0, 5, size=(pairs, 1, L, N))  # shared by the two designs
        return effects + piston + rng.normal(0, 1, size=(pairs, 2, L, N))

    def evaluate(t):
        noisy = t + se * rng.standard_normal(t.shape)
        seeds = rng.integers(1 << 30, size=pairs)
        return [
            reduce_difference(obj, noisy[i], se, ok, random=True, draws=200, seed=int(seeds[i])) for i in range(pairs)
        ]

    first_set = truth()
    a, b, same = evaluate(first_set), evaluate(truth()), evaluate(first_set)
    z = np.array([(x.value - y.value) / np.hypot(x.se, y.se) for x, y in zip(a, b, strict=True)])
    z_noise = np.array([(x.value - y.value) / np.hypot(x.se_noise, y.se_noise) for x, y in zip(a, same, strict=True)])
    seeds = rng.integers(1 << 30, size=pairs)
    alone = [reduce_scenarios(obj, first_set[i] + se * rng.standard_normal((2, L, N)), se, ok, random=True,
                              seed=int(seeds[i])) for i in range(pairs)]  # fmt: skip
    ratio = np.array([x.se for x in a]) / np.array([np.hypot(*r.se) for r in alone])
    return z, z_noise, ratio, a


@pytest.mark.statistical
@pytest.mark.parametrize("text", ["mean:dV_energy", "cvar0.5:dV_energy", "cvar0.25:dV_energy"])
def test_the_paired_difference_of_two_designs_has_calibrated_errors(text, start_seed):
    """Two designs on one random set of pistons that both feel (a piston effect common
    to both, larger than the designs' own scatter): the difference of their objectives
    over one set against another independent set (and new cycles) gives z on the
    difference's total se with rms within 0.8-1.25, and over the same set with new cycles
    z on se_noise within 0.8-1.25; pairing matters here: the difference's se is below
    half of what the two designs' own errors would give, combined as if independent.

    240 pairs (120 left the rms of z within 0.8-1.25 but for 3e-3). Over 100 other seeds
    the rms of z was 1.043 +- 0.047, 1.008 +- 0.046 and 1.008 +- 0.049 (mean, cvar0.5,
    cvar0.25), of z_noise 1.004 +- 0.048, 1.006 +- 0.051 and 1.000 +- 0.050, and the
    median se ratio 0.27, 0.34 and 0.39 (+- 0.007-0.014): every bound 4 or more
    deviations away, a false alarm below 1e-4."""
    z, z_noise, ratio, a = _paired(text, np.random.default_rng([23, start_seed]))
    assert 0.8 < np.sqrt(np.mean(z**2)) < 1.25, np.sqrt(np.mean(z**2))
    assert 0.8 < np.sqrt(np.mean(z_noise**2)) < 1.25, np.sqrt(np.mean(z_noise**2))
    assert np.median(ratio) < 0.5
    assert all(x.se >= x.se_noise - 1e-12 for x in a)


def test_a_difference_with_an_infeasible_design_has_no_value():
    from pistonnes.analysis.objectives import reduce_difference

    v = np.array([[[1.0, 4.0]], [[3.0, 3.0]]])
    ok = np.ones_like(v, dtype=bool)
    d = reduce_difference(_obj("mean:dV_energy"), v, np.ones_like(v), ok)
    assert (
        d.feasible
        and d.value == pytest.approx(2.5 - 3.0)
        and d.se == pytest.approx(np.hypot(np.sqrt(2) / 2, np.sqrt(2) / 2))
    )
    ok[1, 0, 1] = False
    d = reduce_difference(_obj("mean:dV_energy"), v, np.ones_like(v), ok)
    assert not d.feasible and np.isnan(d.value) and np.isnan(d.se)
