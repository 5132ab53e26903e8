"""The config file: defaults, types, ranges, and one-line errors that name the problem."""

import dataclasses
import subprocess
import sys
from pathlib import Path

import pytest

from pistonnes.config import SECTIONS, Config, config_from_dict, resolve_name
from pistonnes.errors import ConfigError
from pistonnes.io.config import load_config, load_config_text
from pistonnes.io.default_file import render_default_toml

ROOT = Path(__file__).resolve().parents[1]


def test_default_config_file_lists_every_key_with_the_model_defaults():
    """configs/default.toml is generated from the schema: every key, its unit and
    meaning, at MODEL.md's defaults, and it loads back to the built-in defaults."""
    text = (ROOT / "configs" / "default.toml").read_text()
    assert text == render_default_toml(), "regenerate with: python -m pistonnes.io.default_file > configs/default.toml"
    cfg = load_config(ROOT / "configs" / "default.toml")
    assert cfg == Config()
    for section, cls in SECTIONS.items():
        for f in dataclasses.fields(cls):
            assert f"\n{f.name} = " in text, (section, f.name)


def test_every_key_is_optional():
    assert load_config_text("", "<empty>") == Config()


@pytest.mark.parametrize(
    "text, words",
    [
        ("[piston]\nm_pis = -0.3\n", ["<t>:2", "m_pis", "-0.3", "> 0", "kg"]),
        ("[piston]\nmass = 1.0\n", ["<t>:2", "unknown key", "mass"]),
        ("[solver]\ndt = 0.0\n", ["<t>:2", "dt", "0.0", "> 0"]),
        ("[solver]\nwarmup_cycles = 2.5\n", ["warmup_cycles", "2.5", "integer"]),
        ('[piston]\nk_H = "stiff"\n', ["k_H", "'stiff'", "number"]),
        ("[enginee]\nbore = 0.09\n", ["<t>:1", "enginee", "unknown section"]),
        ("[piston]\nb = 0.05\n", ["b", "0.05", "inside the skirt"]),
        ("[piston]\na = -0.001\n", ["a", "-0.001", ">= 0"]),
        ("[absorber]\nc_t = nan\n", ["c_t", "nan", "finite"]),
        ("[engine]\nconrod = 0.02\n", ["conrod", "0.02", "longer than crank radius"]),
        ('[solver]\nprecision = "float16"\n', ["precision", "float16", "'float64'"]),
        ("[pressure\nmodel = 1\n", ["<t>:1", "malformed TOML"]),
    ],
)
def test_bad_values_give_one_line_naming_key_value_and_expectation(text, words):
    with pytest.raises(ConfigError) as err:
        load_config_text(text, "<t>")
    msg = str(err.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg, (w, msg)


@pytest.mark.parametrize("path", sorted((ROOT / "configs").rglob("*.toml")), ids=lambda p: p.stem)
def test_every_shipped_config_round_trips_through_its_dict_and_keeps_its_hash(path):
    """Config.to_dict, [sweep] and [plots] included, is what the manifest and every
    file's metadata store: it reads back to the same config, with the same hash. A
    pistonnes optimize config (an [optimize] section) is read as that command reads it."""
    if "\n[optimize]" in "\n" + path.read_text():
        from pistonnes.optimize.spec import load_optimize

        cfg, spec = load_optimize(path)
        assert spec.variables and config_from_dict(spec.scenario_config(cfg).to_dict()) == spec.scenario_config(cfg)
    else:
        cfg = load_config(path)
    again = config_from_dict(cfg.to_dict())
    assert again == cfg and again.hash() == cfg.hash()
    assert again.sweep.size() == cfg.sweep.size() and again.plots == cfg.plots


def test_a_bad_sweep_or_plots_section_fails_when_the_config_loads():
    """[sweep] and [plots] are parsed into frozen specs at load: a bad axis or map stops
    the config there, with its file and line, before anything runs."""
    with pytest.raises(ConfigError) as err:
        load_config_text("[sweep]\nk_t = [20.0, 40.0]\nc_t = [0.0, 0.01]\n[plots]\nmaps = [['k_t', 'zz']]\n", "<t>")
    assert str(err.value) == "<t>:5: [plots] maps = [['k_t', 'zz']]: 'zz' is not a swept axis; expected two of k_t, c_t"
    with pytest.raises(ConfigError, match=r"^\[sweep\] k_t = \[\]: expected at least one value$"):
        config_from_dict({"sweep": {"k_t": []}})
    with pytest.raises(ConfigError, match=r"\[sweep\] m_pis: value -0\.1 is not admissible"):
        config_from_dict({"sweep": {"m_pis": [0.3, -0.1]}})
    cfg = load_config(ROOT / "configs" / "smoke.toml")
    assert [a.column for a in cfg.sweep.axes] == ["speed_rpm", "k_t", "c_t", "mass_ratio"]
    assert cfg.plots.maps == (("k_t", "c_t"), ("k_t", "speed_rpm"))
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.sweep.mode = "lhs"


def test_parameter_names_resolve_to_their_section():
    assert resolve_name("k_t") == "absorber.k_t"
    assert resolve_name("speed_rpm") == "speed.speed_rpm"
    assert resolve_name("pressure.trace") == "pressure.trace"
    with pytest.raises(ConfigError, match="write it as section.name"):
        resolve_name("trace")
    with pytest.raises(ConfigError, match="unknown parameter"):
        resolve_name("k_z")


def run_cli(*args, cwd):
    return subprocess.run(
        [sys.executable, "-m", "pistonnes", *args], cwd=cwd, capture_output=True, text=True, timeout=300
    )


@pytest.mark.parametrize(
    "body, words",
    [
        ("[absorber]\nk_tt = 3\n", ["unknown key", "k_tt"]),
        ("[piston]\nm_pin = -0.06\n", ["m_pin", "-0.06", ">= 0"]),
        ("[solver]\ndt = 0\n", ["dt", "0", "> 0"]),
        ('[pressure]\nmodel = "trace"\ntrace = "missing.csv"\n', ["missing.csv", "not found"]),
    ],
)
def test_cli_rejects_bad_config_in_one_line_without_traceback(tmp_path, body, words):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(body)
    out = tmp_path / "out"
    proc = run_cli("run", str(cfg), "--out", str(out), "--device", "cpu", cwd=tmp_path)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    errors = [ln for ln in lines if ln.startswith("pistonnes: error:")]
    assert len(errors) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    for w in words:
        assert w in errors[0]
    assert not out.exists(), "nothing written"
