"""The default error bars against long, independent estimates (docs/convergence.md,
"Replicates"; benchmarks/replicates_calibration.py at its reduced size)."""

import numpy as np
import pytest

from benchmarks.replicates_calibration import calibration, rms, summary

pytestmark = pytest.mark.statistical


@pytest.fixture(scope="module")
def study(start_seed):
    return calibration(reduced=True, start_seed=start_seed)


def test_the_default_error_bars_hold_against_8_long_independent_starts(study):
    """168 designs (c_t 0-0.045 with 0 and 0.0015, k_t 10-110, 3000 and 4200 rpm, L_t 0.04
    and 0.06 m, mu 0.1 and 0.15), each with the default solver (8 starts, the decay-time
    warm-up), against 8 other starts of 40 cycles after 200 warm-up cycles:
    z = (A - B) / sqrt(se_A^2 + se_B^2) over the designs A finds ok.

    Bounds for a false-alarm probability below 1e-3 at this size, from the full study's
    z's (336 designs, docs/convergence.md) resampled design by design: over all ok
    comparisons (about 400) rms z within 0.8-1.25 (the full study: 1.05; the resampled
    rms of 140 designs stays within 0.90-1.21 but for 1e-3) and |z| > 3 in at most 2 %
    (0.6 % in the full study: 9 of 400 or more by chance with 8e-4); per c_t (16-24 ok
    designs) within 0.55-1.7 (the resampled rms of 16 designs stays within 0.59-1.64 but
    for 1.4e-4, 1e-3 over the seven values); and at most 10 % of the designs with
    c_t >= 0.0025 flagged unsettled (3 of 240 in the full study)."""
    ok = study[study["status"] == "ok"]
    assert len(study.drop_duplicates(["c_t", "k_t", "speed_rpm", "L_t", "mass_ratio"])) >= 150
    assert 0.8 <= rms(ok["z"]) <= 1.25, rms(ok["z"])
    assert np.mean(np.abs(ok["z"]) > 3) <= 0.02
    table = summary(study)
    for row in table.itertuples():
        assert 0.55 <= row.rms_all <= 1.7, (row.c_t, row.rms_all)
    damped = study[(study["c_t"] >= 0.0025)].drop_duplicates(["c_t", "k_t", "speed_rpm", "L_t", "mass_ratio"])
    assert (damped["status"] == "unsettled").mean() <= 0.1


def test_one_trajectory_s_error_bar_fails_the_same_check(study):
    """The check can fail: the same designs' within-window standard errors alone (what one
    trajectory reports, here averaged over the replicates: sqrt(mean se_r^2 / k)) leave
    the lightly damped designs far from calibrated, rms z above 1.5 over all (2.28 in the
    full study, 4.2 at c_t = 0.0015)."""
    ok = study[study["status"] == "ok"]
    z = (ok["a"] - ok["b"]) / np.hypot(ok["within_a"], ok["within_b"])
    assert rms(z) > 1.5, rms(z)
