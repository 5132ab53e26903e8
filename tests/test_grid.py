"""The [sweep] grid: axis forms, lazy chunks, shared operating points, sampling."""

import numpy as np
import pytest

from pistonnes.config import Config
from pistonnes.errors import ConfigError
from pistonnes.io.config import load_config_text
from pistonnes.sweep.grid import parse_sweep


def grid_of(text: str):
    return parse_sweep(load_config_text(text, "<t>"))


def test_axis_forms_and_product():
    g = grid_of(
        "[sweep]\nk_t = [20.0, 80.0]\nspeed_rpm = {start = 3000.0, stop = 4200.0, step = 200.0}\nc_t = {start = 0.0, stop = 0.02, num = 5}\n[sweep.piston]\nclearance = [15e-6, 20e-6]\n"
    )
    cols = {a.column: a.values for a in g.axes}
    np.testing.assert_allclose(cols["speed_rpm"], np.arange(3000.0, 4200.1, 200.0))  # stop included
    np.testing.assert_allclose(cols["c_t"], np.linspace(0, 0.02, 5))
    assert g.size == 2 * 7 * 5 * 2
    assert {a.name for a in g.axes} == {"absorber.k_t", "speed.speed_rpm", "absorber.c_t", "piston.clearance"}
    # operating points: speed x clearance; drives: speed alone
    assert g.n_ops == 14 and g.n_drives == 7


def test_chunks_are_lazy_and_independent_of_chunking():
    g = grid_of(
        "[sweep]\nspeed_rpm = [3000.0, 3500.0]\nk_t = {start = 10.0, stop = 110.0, num = 11}\nc_t = {start = 0.0, stop = 0.045, num = 10}\n"
    )
    whole = g.chunk(0, g.size)
    parts = [g.chunk(a, min(a + 37, g.size)) for a in range(0, g.size, 37)]
    for name in whole.values:
        np.testing.assert_array_equal(whole.values[name], np.concatenate([p.values[name] for p in parts]))
    np.testing.assert_array_equal(whole.op_id, np.concatenate([p.op_id for p in parts]))
    # every design of an operating point has that point's speed; 2 points
    assert set(whole.op_id) == {0, 1}
    for op in (0, 1):
        assert len(set(whole.values["speed.speed_rpm"][whole.op_id == op])) == 1
    # all combinations, each once
    combos = set(zip(*(whole.values[n] for n in whole.values), strict=True))
    assert len(combos) == g.size


@pytest.mark.parametrize("mode", ["random", "lhs"])
def test_sampling_is_reproducible_whatever_the_chunking(mode):
    text = f"[sweep]\nmode = '{mode}'\nn = 200\nseed = 7\nspeed_rpm = [3000.0, 4000.0]\nk_t = {{start = 10.0, stop = 110.0}}\nc_t = {{start = 0.0, stop = 0.045}}\n"
    g = grid_of(text)
    assert g.size == 400
    whole = g.chunk(0, 400)
    parts = [g.chunk(a, min(a + 64, 400)) for a in range(0, 400, 64)]
    for name in ("absorber.k_t", "absorber.c_t"):
        np.testing.assert_array_equal(whole.values[name], np.concatenate([p.values[name] for p in parts]))
    k = whole.values["absorber.k_t"]
    assert k.min() >= 10.0 and k.max() < 110.0
    other = grid_of(text.replace("seed = 7", "seed = 8")).chunk(0, 400)
    assert not np.array_equal(other.values["absorber.k_t"], k)
    if mode == "lhs":
        # a Latin hypercube per speed: each of the n strata of each axis holds one sample
        for speed in (3000.0, 4000.0):
            sel = whole.values["speed.speed_rpm"] == speed
            for name, lo, hi in (("absorber.k_t", 10.0, 110.0), ("absorber.c_t", 0.0, 0.045)):
                strata = np.floor((whole.values[name][sel] - lo) / (hi - lo) * 200).astype(int)
                assert sorted(strata) == list(range(200))


@pytest.mark.parametrize(
    "text",
    [
        "[sweep]\nspeed_rpm = [3000.0, 3500.0]\nk_t = [10.0, 60.0, 110.0]\n[sweep.piston]\nclearance = [15e-6, 20e-6]\n",
        "[sweep]\nmode = 'random'\nn = 9\nseed = 7\nspeed_rpm = [3000.0, 4000.0]\nk_t = {start = 10.0, stop = 110.0}\n"
        "[sweep.scenarios]\nn = 3\nseed = 5\nm_pis = { distribution = 'uniform', start = 0.19, stop = 0.34 }\n",
    ],
)
def test_any_ids_give_the_designs_and_operating_points_of_the_whole_grid(text):
    """chunk_of and op_chunk_of (a sweep's picks, integrated again) give, for ids in any
    order, what chunk and op_chunk give at those ids: every value a function of the id."""
    g = grid_of(text)
    whole, ops = g.chunk(0, g.size), g.op_chunk(0, g.n_ops)
    ids = np.random.default_rng(1).permutation(g.size)[: g.size // 2]
    some = g.chunk_of(ids)
    for name, values in whole.values.items():
        np.testing.assert_array_equal(some.values[name], values[ids], err_msg=name)
    for field in ("op_id", "drive_id", "scenario"):
        np.testing.assert_array_equal(getattr(some, field), getattr(whole, field)[ids])
    op_ids = np.unique(some.op_id)[::-1]
    at = g.op_chunk_of(op_ids)
    np.testing.assert_array_equal(at.ids, op_ids)
    for name, values in ops.values.items():
        np.testing.assert_array_equal(at.values[name], values[op_ids], err_msg=name)
    np.testing.assert_array_equal(at.drive_id, ops.drive_id[op_ids])


@pytest.mark.parametrize(
    "body, words",
    [
        ("k_t = []", ["k_t", "[]", "at least one"]),
        ("k_t = [10.0, nan]", ["k_t", "nan", "finite"]),
        ("k_zz = [1.0]", ["k_zz", "unknown parameter"]),
        ("trace = [1.0]", ["trace", "section.name"]),
        ("k_t = {start = 10.0, stop = 110.0}", ["k_t", "sampled", "num or step"]),
        (
            "mode = 'random'\nn = 10\nspeed_rpm = {start = 3000.0, stop = 4000.0}",
            ["speed_rpm", "only absorber parameters can be sampled"],
        ),
        ("m_pis = [0.3, -0.1]", ["m_pis", "-0.1", "> 0"]),
        ("a = [0.01, 0.05]", ["0.05", "inside the skirt"]),
        (
            "k_t = {start = 1.0, stop = 2.0, num = 100000}\nc_t = {start = 0.0, stop = 1.0, num = 1000}",
            ["100,000,000", "limit"],
        ),
        ("warmup_cycles = [1.0, 2.0]", ["warmup_cycles", "numeric"]),
        ("dt = [5e-6, 2.5e-6]", ["dt", "solver settings cannot be swept"]),
        ("mode = 'halton'\nk_t = [1.0]", ["halton", "one of"]),
        ("mode = 'sobol'\nn = 10\nk_t = {start = 10.0, stop = 110.0}", ["n = 10", "power of 2"]),
        (
            "k_t = [10.0]\n[sweep.scenarios]\nn = 4\nk_t = {distribution = 'uniform', start = 1.0, stop = 2.0}",
            ["k_t", "design variable"],
        ),
        (
            "[sweep.scenarios]\nn = 4\nm_pis = {distribution = 'lognormal', start = 0.2, stop = 0.3}",
            ["lognormal", "uniform"],
        ),
        ("[sweep.scenarios]\nn = 4\nm_pis = [0.2, 0.3]", ["m_pis", "grid axes"]),
        (
            "[sweep.scenarios]\nn = 4\na = {distribution = 'uniform', start = 0.015, stop = 0.06}",
            ["a = 0.06", "inside the skirt"],
        ),
        (
            "[sweep.scenarios]\nn = 4\nI_pis = {distribution = 'normal', mean = 2e-4, start = 1e-4, stop = 3e-4}",
            ["I_pis", "needs std"],
        ),
    ],
)
def test_bad_sweeps_fail_in_one_line(body, words):
    with pytest.raises(ConfigError) as err:
        grid_of("[sweep]\n" + body + "\n")
    msg = str(err.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg, (w, msg)


def test_limit_can_be_raised_explicitly():
    text = "[sweep]\nk_t = {start = 1.0, stop = 2.0, num = 5000}\nc_t = {start = 0.0, stop = 1.0, num = 5000}\n"
    with pytest.raises(ConfigError, match="limit"):
        grid_of(text)
    assert grid_of(text + "limit = 30000000\n").size == 25_000_000


def test_no_sweep_is_one_design():
    g = parse_sweep(Config())
    assert g.size == 1 and g.n_ops == 1
