"""How the kernel is built (kernels.Tuning) changes its speed, not what it computes; and
the corrector's way out of a stalled step."""

import numpy as np
import pytest

from pistonnes.kernels import Tuning
from pistonnes.kernels.integrator import DESIGN_LAYOUTS
from pistonnes.layout import S_BRACKETED, S_MAXITER_STEPS, P
from pistonnes.sweep.runner import Batch, integrate

from .helpers import engine_drive, params_array, params_dict, solver


def random_absorbers(n: int, seed: int) -> np.ndarray:
    """Absorber designs around the defaults (k_t 20-110 N m/rad^3, c_t 0.005-0.03 N m s/rad,
    mass ratio 0.08-0.15, L_t 0.045-0.055 m)."""
    rng = np.random.default_rng(seed)
    params = np.repeat(params_array(params_dict()), n, axis=0)
    params[:, P["k_t"]] = rng.uniform(20.0, 110.0, n)
    params[:, P["c_t"]] = rng.uniform(0.005, 0.03, n)
    params[:, P["mass_ratio"]] = rng.uniform(0.08, 0.15, n)
    params[:, P["L_t"]] = rng.uniform(0.045, 0.055, n)
    return params


def test_every_design_constant_layout_computes_the_same_designs():
    """Reading the design constants from structs, columns or warp-wide tiles, or keeping
    them in registers, is a matter of memory traffic: the statistics of every design are
    bit-identical (float32 on the CPU, whose build does not contract a*b + c, so that no
    layout can change the rounding). 37 designs: the last tile of 32 is partly filled."""
    params = random_absorbers(37, seed=3)
    s = solver(precision="float32", warmup_cycles=0, eval_cycles=1)
    batch = Batch(params, np.zeros(len(params), dtype=np.int64), (engine_drive(n_cycles=1),))
    stats = {layout: integrate(batch, s, True, "cpu", tuning=Tuning(designs=layout)).stats for layout in DESIGN_LAYOUTS}
    assert np.all(np.isfinite(stats["registers"][:, :4]))
    for layout in DESIGN_LAYOUTS:
        np.testing.assert_array_equal(stats[layout], stats["registers"], err_msg=layout)


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("designs=rows", "kernel tuning 'designs=rows': expected designs one of struct, columns, tiles, registers"),
        ("block_dim=big", "kernel tuning 'block_dim=big': expected an integer or none"),
        ("warps=4", "kernel tuning 'warps=4': expected key=value with key one of"),
    ],
)
def test_a_bad_tuning_spec_is_a_one_line_error_naming_the_item(spec, message):
    with pytest.raises(ValueError) as err:
        Tuning.from_spec(spec)
    assert str(err.value).startswith(message) and "\n" not in str(err.value)


def test_a_stalled_float32_step_ends_by_bisection_not_at_max_iter():
    """At a contact onset the float32 map can jump across the fixed point, so that no
    iterate passes the change test; bisection then narrows a bracket below the tolerance,
    which locates the fixed point as closely as the test asks. Over one engine cycle of 256
    random designs, 15 steps were bracketed and none ran to max_iter (without the bracket
    test, 5 of these designs had a step at max_iter)."""
    params = random_absorbers(256, seed=0)
    s = solver(precision="float32", warmup_cycles=0, eval_cycles=1)
    batch = Batch(params, np.zeros(len(params), dtype=np.int64), (engine_drive(n_cycles=1),))
    res = integrate(batch, s, True, "cpu")
    assert res.stats[:, S_BRACKETED].sum() > 0, "the sample has stalled steps"
    assert res.stats[:, S_MAXITER_STEPS].sum() == 0
