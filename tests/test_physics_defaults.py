"""The default engine behaves as the seed describes its dry piston model (MODEL.md §2,
seed section 'The equations of piston secondary motion').

The 2-DOF baseline runs from a start drawn from the statistical tests' seed (3 warm-up
and 10 evaluation cycles at 3500 rpm). Each bound sits far outside what any start gives:
over 4000 other starts, the share of the expansion stroke on the thrust side was
0.972-0.974 and of the compression stroke on the other 0.928-0.987 (bound 0.8), the
widest eccentricity 2.06-2.15 clearances (bounds 1 and 3), and the impacts a cycle 5.9-7.5
at the top (6.0 in 63 % of starts, each 0.2 more about a third as often: 8 is beyond
any realisation) and 5.9-6.4 at the bottom (bounds 4 and 8)."""

import numpy as np
import pytest

from pistonnes.analysis.estimates import metric_columns
from pistonnes.model.layout import BASELINE

from .helpers import column, drawn_starts, engine_drive, params_dict, run

pytestmark = pytest.mark.statistical


@pytest.fixture(scope="module")
def baseline(start_seed):
    drive = engine_drive()
    p = params_dict()
    res = run(
        p, drive, BASELINE, initial=drawn_starts([p["clearance"]], start_seed, model=BASELINE), stride=1, warmup=3
    )
    deg = (np.rad2deg(drive.theta) + 360.0) % 720.0 - 360.0
    cycle = np.searchsorted(drive.cycle_start, np.arange(len(deg)), side="right") - 1
    return p, res, deg, cycle >= 3


def test_piston_on_thrust_side_through_expansion(baseline):
    """The large side force of combustion holds the skirt on the thrust wall (e > 0)
    through most of the expansion stroke, and the compression stroke's on the other."""
    p, res, deg, evaluated = baseline
    h = res.history[0]
    e_pin = (1 - p["a"] / p["L"]) * column(h, "e_t") + p["a"] / p["L"] * column(h, "e_b")
    expansion = evaluated & (deg > 0) & (deg < 180)
    compression = evaluated & (deg > -180) & (deg < 0)
    assert np.mean(e_pin[expansion] > 0) > 0.8
    assert np.mean(e_pin[compression] < 0) > 0.8


def test_eccentricities_stay_within_a_few_clearances(baseline):
    """Hertzian contacts of 70 GN/m^1.5 hold the skirt within a few clearances of the
    axis: penetration of some microns under kilonewtons."""
    p, res, deg, evaluated = baseline
    h = res.history[0]
    worst = max(np.abs(column(h, "e_t")[evaluated]).max(), np.abs(column(h, "e_b")[evaluated]).max())
    assert p["clearance"] < worst < 3 * p["clearance"]


def test_about_six_side_to_side_translations_per_cycle(baseline):
    """The seed counts six side-to-side translations of the piston per cycle."""
    _, res, _, _ = baseline
    m = metric_columns(res.stats, res.flags, BASELINE).iloc[0]
    assert 4 <= m["impacts_top"] <= 8
    assert 4 <= m["impacts_bottom"] <= 8
