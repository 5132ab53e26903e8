"""Several absorbers in the config and the data (issue 21 item 3): ``[[absorber]]`` tables,
sweep axes and design variables that name an absorber (``absorber.2.k_t``), numbered
Parquet columns (``k_t_2``, ``gamma_peak_2``), and the whole path from the config file
to the dataset: a two-absorber sweep from the command line, the single table against the
array of one, and a second absorber of vanishing mass against the one-absorber sweep."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

import pistonnes
from pistonnes.cli.main import main
from pistonnes.config import column_of, config_from_dict
from pistonnes.errors import ConfigError, ConfigMismatch
from pistonnes.optimize.evaluate import ScenarioEvaluator
from pistonnes.optimize.spec import parse_optimize
from pistonnes.solver.starts import initial_for, initial_states
from pistonnes.sweep.scan import sweep_hash

# a fixed warm-up and few cycles: these tests check the path, not the physics' settling
FEW = "[solver]\nwarmup_cycles = 1\nmax_warmup_cycles = 1\neval_cycles = 2\n"
TWO = """
[[absorber]]
mass_ratio = 0.0625
k_t = 65.0
c_t = 0.01
[[absorber]]
mass_ratio = 0.05
L_t = 0.045
k_t = 30.0
k_l = 2.0
c_t = 0.02
"""


def test_an_array_of_one_absorber_table_is_the_single_table_config():
    """``[[absorber]]`` once is ``[absorber]``: the same validated config, resolved
    config and hash, so a sweep of either is the same sweep."""
    body = "mass_ratio = 0.1\nk_t = 40.0\nc_t = 0.02\n"
    one = pistonnes.load_config("[absorber]\n" + body)
    array = pistonnes.load_config("[[absorber]]\n" + body)
    assert one == array and one.n_absorbers == 1 and one.model.name == "3dof"
    assert one.to_dict() == array.to_dict() and isinstance(one.to_dict()["absorber"], dict)
    assert one.hash() == array.hash()


def test_absorber_tables_are_pendulums_numbered_in_file_order():
    """Each [[absorber]] table is one pendulum with [absorber]'s keys and defaults,
    numbered in file order; the resolved config holds them as a list of tables and
    reads back equal; its hash tells the model apart from the one-pendulum config and
    the order of the tables apart."""
    cfg = pistonnes.load_config(TWO)
    assert cfg.n_absorbers == 2 and cfg.model.name == "4dof" and cfg.model.absorbers == 2
    first, second = cfg.absorbers
    assert (first.k_t, first.L_t, first.k_l) == (65.0, 0.05, 0.0)  # L_t, k_l: the defaults
    assert (second.mass_ratio, second.L_t, second.k_t, second.k_l, second.c_t) == (0.05, 0.045, 30.0, 2.0, 0.02)
    assert cfg.get("absorber.2.k_t") == 30.0 and cfg.get("absorber.1.k_t") == cfg.get("absorber.k_t") == 65.0
    d = cfg.to_dict()
    assert [t["k_t"] for t in d["absorber"]] == [65.0, 30.0]
    assert config_from_dict(d) == cfg and config_from_dict(d).hash() == cfg.hash()
    one = pistonnes.load_config("[absorber]\nmass_ratio = 0.0625\nk_t = 65.0\nc_t = 0.01\n")
    swapped = config_from_dict({**d, "absorber": d["absorber"][::-1]})
    assert len({cfg.hash(), one.hash(), swapped.hash()}) == 3
    changed = cfg.replace(**{"absorber.2.k_t": 31.0})
    assert changed.absorbers[1].k_t == 31.0 and changed.absorber == cfg.absorber and changed.hash() != cfg.hash()
    with pytest.raises(ConfigError, match=r"\[absorber.2\] c_t = -1.0: expected a number >= 0"):
        cfg.replace(**{"absorber.2.c_t": -1.0})
    with pytest.raises(ConfigError, match="the config has 2 absorbers; expected an index from 1 to 2"):
        cfg.get("absorber.3.k_t")


@pytest.mark.parametrize(
    "sweep",
    [
        "[sweep]\nabsorber.2.k_t = [20.0, 40.0]\n",  # dotted: TOML nests it
        '[sweep]\n"absorber.2.k_t" = [20.0, 40.0]\n',  # quoted: one key
        "[sweep.absorber.2]\nk_t = [20.0, 40.0]\n",  # a nested table
    ],
    ids=["dotted", "quoted", "table"],
)
def test_an_axis_names_its_absorber_by_index_in_every_toml_form(sweep):
    """``absorber.J.key`` written dotted, quoted or as a [sweep.absorber.J] table is one
    axis of absorber J's parameter, column ``key_J``; with one absorber the plain name,
    ``absorber.key`` and ``absorber.1.key`` are the same axis, column ``key``."""
    cfg = pistonnes.load_config(TWO + sweep)
    (axis,) = cfg.sweep.axes
    assert (axis.name, axis.column) == ("absorber.2.k_t", "k_t_2")
    for text in ("k_t", "absorber.k_t", "absorber.1.k_t", '"absorber.1.k_t"'):
        (one,) = pistonnes.load_config(f"[sweep]\n{text} = [20.0, 40.0]\n").sweep.axes
        assert (one.name, one.column) == ("absorber.k_t", "k_t"), text
    assert column_of("absorber.3.c_t") == "c_t_3" and column_of("speed.speed_rpm") == "speed_rpm"


def test_the_same_absorber_parameter_twice_is_refused():
    """``absorber.1.k_t`` and ``k_t`` name the same axis of a one-absorber config: one
    axis per parameter."""
    with pytest.raises(ConfigError, match="absorber.k_t is swept twice"):
        pistonnes.load_config('[sweep]\nk_t = [20.0]\n"absorber.1.k_t" = [30.0]\n')


def test_design_variables_name_absorbers_by_index():
    """[optimize.variables] takes ``absorber.J.key`` in the forms a sweep axis does; each
    variable's column is ``key_J``; an unnumbered one with two absorbers is refused."""
    cfg = pistonnes.load_config(TWO)
    raw = {
        "objectives": ["mean:dV_severity_top"],
        "variables": {
            "absorber": {"1": {"k_t": {"start": 10.0, "stop": 110.0}}, "2": {"c_t": {"start": 0.0, "stop": 0.04}}},
            "absorber.2.k_l": {"start": 0.0, "stop": 5.0},
        },
    }
    spec = parse_optimize(raw, cfg)
    assert [(v.name, v.column) for v in spec.variables] == [
        ("absorber.1.k_t", "k_t_1"),
        ("absorber.2.c_t", "c_t_2"),
        ("absorber.2.k_l", "k_l_2"),
    ]
    with pytest.raises(ConfigError, match="so k_t does not say which; expected absorber.1.k_t or absorber.2.k_t"):
        parse_optimize({**raw, "variables": {"k_t": {"start": 10.0, "stop": 110.0}}}, cfg)


def test_every_pendulum_starts_as_the_first():
    """A scenario's initial angle and a replicate's offset, written for the one-pendulum
    state (e_t, e_b, gamma and their rates), start every pendulum of n at that angle
    and rate, the piston where it was."""
    base = initial_states(3, np.array([0.1, 0.2, 0.3]), replicate=2)
    assert initial_for(pistonnes.load_config("[absorber]\n").model, base) is base
    wide = initial_for(pistonnes.load_config(TWO).model, base)
    assert wide.shape == (3, 8)
    np.testing.assert_array_equal(wide[:, [0, 1, 4, 5]], base[:, [0, 1, 3, 4]])
    np.testing.assert_array_equal(wide[:, 2], base[:, 2])
    np.testing.assert_array_equal(wide[:, 3], base[:, 2])
    np.testing.assert_array_equal(wide[:, [6, 7]], base[:, [5, 5]])
    assert initial_for(pistonnes.load_config(TWO).model, None) is None


TWO_SWEEP = (
    FEW
    + TWO
    + """
[sweep]
speed_rpm = [3000.0, 4000.0]
absorber.2.k_t = [20.0, 40.0]
absorber.1.c_t = [0.01, 0.03]
"""
)


def test_a_two_absorber_sweep_runs_end_to_end_from_the_command_line(tmp_path, capsys):
    """``pistonnes sweep`` of a two-absorber config writes one row per design whose swept
    columns (``k_t_2``, ``c_t_1``) are the config's grid, each pendulum's metrics under
    its number with their units, the model and the resolved config (both tables) in the
    metadata; maps and ``best`` work on it; and the folder refuses to be resumed with the
    one-absorber config (the manifest tells the two models apart)."""
    path = tmp_path / "two.toml"
    path.write_text(TWO_SWEEP)
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--device", "cpu"]) == 0
    df = pistonnes.read_sweep(out)
    grid = pd.MultiIndex.from_product([[3000.0, 4000.0], [20.0, 40.0], [0.01, 0.03]])
    assert list(zip(df["speed_rpm"], df["k_t_2"], df["c_t_1"], strict=True)) == list(grid)
    assert (df["status"] == "ok").all() and df["dV_severity_top"].notna().all()
    for name in ("gamma_peak", "rel_angle_peak"):
        assert df[f"{name}_1"].gt(0).all() and df[f"{name}_2"].gt(0).all() and name not in df
        assert df.attrs["units"][f"{name}_2"] == "rad"
    assert df.attrs["units"]["k_t_2"] == "N m/rad^3" and df.attrs["units"]["c_t_1"] == "N m s/rad"
    assert not df["gamma_peak_1"].equals(df["gamma_peak_2"])
    meta = df.attrs["metadata"]
    assert meta["model"] == "4dof" and meta["absorbers"] == 2
    tables = df.attrs["config"]["absorber"]
    assert [t["mass_ratio"] for t in tables] == [0.0625, 0.05] and tables[1]["k_l"] == 2.0
    assert [a["name"] for a in meta["axes"]][1:] == ["absorber.2.k_t", "absorber.1.c_t"]
    assert sweep_hash(pistonnes.load_config(df.attrs["config"])) == meta["config_hash"]
    assert list((out / "plots").glob("*.png"))
    capsys.readouterr()
    assert main(["best", str(out)]) == 0
    assert "k_t,2 = " in capsys.readouterr().out
    one = pistonnes.load_config(TWO_SWEEP.split("[[absorber]]")[0] + "[sweep]\nspeed_rpm = [3000.0, 4000.0]\n")
    with pytest.raises(
        ConfigMismatch, match="with number of absorbers = 2, .*; this config has number of absorbers = 1"
    ):
        pistonnes.run_sweep(one, out, device="cpu", resume=True)


def test_the_single_table_and_the_array_of_one_give_bit_identical_datasets(tmp_path):
    """A sweep of ``[absorber]`` and of ``[[absorber]]`` with the same keys: the same
    config hash and the same dataset, value for value."""
    body = "k_t = 40.0\nc_t = 0.02\n"
    sweep = "[sweep]\nspeed_rpm = [3000.0, 4200.0]\nk_t = [20.0, 80.0]\n"
    frames = []
    for head in ("[absorber]\n", "[[absorber]]\n"):
        out = tmp_path / head.count("[").__str__()
        pistonnes.run_sweep(pistonnes.load_config(FEW + head + body + sweep), out, device="cpu")
        frames.append(pistonnes.read_sweep(out))
    a, b = frames
    assert a.attrs["metadata"]["config_hash"] == b.attrs["metadata"]["config_hash"]
    pd.testing.assert_frame_equal(a, b, check_exact=True)
    assert a["severity_top"].notna().all()


SECOND_PAIRS = [(m, m) for m in ("severity_top", "severity_bottom", "impacts_top", "impacts_bottom", "energy")]
SECOND_PAIRS += [("slap_ke", "slap_ke"), ("force_peak", "force_peak")]
SECOND_PAIRS += [("gamma_peak", "gamma_peak_1"), ("rel_angle_peak", "rel_angle_peak_1")]


def _vanishing_second_sweeps(folder, seed: int):
    """The one-pendulum sweep (k_t 65, c_t 0.01 at six speeds; the default replicates, a
    fixed warm-up of 3 cycles and 8 evaluation cycles, starts drawn from ``seed``) and the
    same beside a second [[absorber]] of mass ratio 1e-6: both datasets and z [speeds, 9]
    of SECOND_PAIRS."""
    solver = f"[solver]\nwarmup_cycles = 3\nmax_warmup_cycles = 3\neval_cycles = 8\nstart_seed = {seed}\n"
    sweep = "[sweep]\nspeed_rpm = [3000.0, 3200.0, 3500.0, 3800.0, 4000.0, 4200.0]\n"
    first = "mass_ratio = 0.125\nk_t = 65.0\nk_l = 0.0\nc_t = 0.01\n"
    s = 1e-6 / 0.125
    second = f"mass_ratio = 1e-6\nk_t = {65.0 * s!r}\nk_l = 0.0\nc_t = {0.01 * s!r}\n"
    pistonnes.run_sweep(pistonnes.load_config(solver + "[absorber]\n" + first + sweep), folder / "1", device="cpu")
    text = solver + "[[absorber]]\n" + first + "[[absorber]]\n" + second + sweep
    pistonnes.run_sweep(pistonnes.load_config(text), folder / "2", device="cpu")
    a, b = pistonnes.read_sweep(folder / "1"), pistonnes.read_sweep(folder / "2")
    z = np.column_stack([(b[m2] - a[m1]) / np.sqrt(a[m1 + "_se"] ** 2 + b[m2 + "_se"] ** 2) for m1, m2 in SECOND_PAIRS])
    return a, b, z


@pytest.mark.statistical
def test_a_vanishing_second_absorber_leaves_the_sweep_within_its_standard_errors(tmp_path, start_seed):
    """The physical limit through the whole config path: beside the one-pendulum design
    (k_t 65, c_t 0.01) at six speeds, a second [[absorber]] of mass ratio 1e-6, similar
    to the first (its k_t, k_l and c_t scaled by 1e-6 / 0.125: as slow as the first),
    adds a mass a millionth of the piston's, so that the two sweeps (each design from the
    default replicates' starts, drawn from the statistical tests' seed) are two samples
    of one statistic: z = (mean_2 - mean_1) / sqrt(se_1^2 + se_2^2) over 9 metrics and six
    speeds has an rms below 1.5 and no |z| above 6.8. The baselines are the same runs. The
    second pendulum, whose equation divided by its mass is the first's, started with
    it and moved by the same piston, follows it: its peak angles are the first's (to the
    float32 of the per-cycle series), which holds only if each table's mass, stiffness
    and damping reach its own pendulum.

    Each z is a Welch t of two sets of eight starts with the same spread, 14 degrees of
    freedom (the shared starts can only narrow it). Over 40 other seeds the z's had rms
    0.83 (0.17-1.03 by metric: the pendulum's peak angles, locked, barely differ); the rms
    of six speeds resampled from them (one per speed) never exceeded 1.4 in 1e6 draws.
    |t_14| > 6.8 has probability 8.6e-6, 4.6e-4 for the 54. A design with a failed start
    (a step at max_iter, about one trajectory in 5000 of 30 cycles; here about 0.5 % of
    the sweeps) is flagged in its sweep; at most one of the six speeds may be left out
    for it (two: about 1e-5)."""
    a, b, z = _vanishing_second_sweeps(tmp_path, start_seed)
    assert b.attrs["metadata"]["model"] == "4dof" and "gamma_peak_2" in b
    np.testing.assert_array_equal(a["base_severity_top"], b["base_severity_top"])
    ok = (a["status"] == "ok").to_numpy() & (b["status"] == "ok").to_numpy()
    assert ok.sum() >= 5, (a["status"].tolist(), b["status"].tolist())
    z = z[ok]
    assert np.all(np.isfinite(z))
    assert np.sqrt(np.mean(z**2)) < 1.5 and np.abs(z).max() < 6.8, np.round(z, 2)
    assert not np.array_equal(a["severity_top"], b["severity_top"]), "two samples, not one trajectory twice"
    for name in ("gamma_peak", "rel_angle_peak"):
        np.testing.assert_allclose(b[f"{name}_2"][ok], b[f"{name}_1"][ok], rtol=1e-6, atol=0)


def test_a_design_variable_of_the_second_absorber_reaches_its_pendulum(tmp_path):
    """The optimiser's evaluator, given ``absorber.2.k_t``, integrates absorber 2 with
    it: its rows equal, value for value, those of a sweep of the config with that k_t in
    the second [[absorber]] table, another value gives other numbers, and fresh cycles
    (replicate 1: every pendulum started with the piston off centre) run too."""
    speeds = "[sweep]\nspeed_rpm = [3000.0, 4200.0]\n"
    swept = TWO.replace("k_t = 30.0", "k_t = 45.0")
    pistonnes.run_sweep(pistonnes.load_config(FEW + swept + speeds), tmp_path / "s", device="cpu")
    sweep = pistonnes.read_sweep(tmp_path / "s")
    ev = ScenarioEvaluator(pistonnes.load_config(FEW + TWO + speeds), ["absorber.2.k_t"], device="cpu")
    try:
        rows = ev.evaluate({"absorber.2.k_t": np.array([45.0, 90.0])})
        fresh = ev.evaluate({"absorber.2.k_t": np.array([45.0])}, replicate=1)
    finally:
        ev.close()
    assert list(rows["k_t_2"]) == [45.0, 45.0, 90.0, 90.0] and "gamma_peak_2" in rows
    same = rows[rows["design"] == 0].reset_index(drop=True)
    for c in ("severity_top", "gamma_peak_1", "gamma_peak_2", "dV_severity_top", "base_severity_top"):
        np.testing.assert_array_equal(same[c].to_numpy(), sweep[c].to_numpy(), err_msg=c)
    other = rows[rows["design"] == 1]
    assert not np.array_equal(other["gamma_peak_2"].to_numpy(), same["gamma_peak_2"].to_numpy())
    assert (fresh["status"] == "ok").all()
    assert not np.array_equal(fresh["severity_top"].to_numpy(), same["severity_top"].to_numpy())


def test_numbered_columns_carry_their_units_in_the_files(tmp_path):
    """Every numbered metric column of a two-absorber dataset has its unit in its Arrow
    field metadata, as the one-pendulum columns have."""
    pistonnes.run_sweep(pistonnes.load_config(FEW + TWO), tmp_path / "o", device="cpu")
    (part,) = (tmp_path / "o" / "designs").glob("*.parquet")
    schema = pq.read_schema(part)
    for name in ("gamma_peak_1", "gamma_peak_2_std", "rel_angle_peak_2_se"):
        assert schema.field(name).metadata[b"unit"] == b"rad", name
    assert json.loads(schema.metadata[b"pistonnes.units"])["gamma_peak_1"] == "rad"
