"""Bad input: every case gives one line that names the problem (key, value, what was
expected, file and line where there is one), exit status 2, no traceback, and nothing
written into the results folder. The same table is docs/bad_inputs.md:

    python -m tests.test_bad_inputs > docs/bad_inputs.md
"""

from __future__ import annotations

import contextlib
import io
import os
import sys
from pathlib import Path

import numpy as np
import pytest

from pistonnes.cli.main import main

ROOT = Path(__file__).resolve().parents[1]


def trace_csv(
    speeds=(3000.0, 4000.0), unit_scale=1.0, column="p", value=None, step=5.0, start=-360.0, stop=355.0
) -> str:
    """A pressure trace in long format (bar unless unit_scale says otherwise)."""
    from pistonnes.config import Config
    from pistonnes.drive.angle_grid import theta_grid_deg
    from pistonnes.drive.pressure import wiebe_pressure

    cfg = Config()
    p = wiebe_pressure(cfg.engine, cfg.pressure, 0.0) / 1e5
    theta = np.arange(start, stop + 1e-9, step)
    lines = [f"speed_rpm,theta_deg,{column}"]
    for s in speeds:
        for t in theta:
            v = value if value is not None else np.interp(t, theta_grid_deg(), p) * unit_scale
            lines.append(f"{s},{t},{v}")
    return "\n".join(lines) + "\n"


def speed_csv(scale=1.0) -> str:
    theta = np.arange(-360.0, 360.0, 5.0)
    lines = ["speed_rpm,theta_deg,omega"]
    for s in (3000.0, 4000.0):
        lines += [f"{s},{t},{s * scale * (1 + 0.05 * np.cos(np.deg2rad(t)))}" for t in theta]
    return "\n".join(lines) + "\n"


TWO_ABSORBERS = "[[absorber]]\nmass_ratio = 0.0625\n[[absorber]]\nmass_ratio = 0.0625\n"
OPTIMIZE_HEAD = '[optimize]\nobjectives = ["mean:dV_severity_top"]\n[optimize.variables]\n'
PRESSURE_TRACE = '[pressure]\nmodel = "trace"\ntrace = "p.csv"\n'
SPEED_TRACE = '[speed]\nmodel = "trace"\ntrace = "w.csv"\n'
DEEP_ARRAYS = "[sweep]\nk_t = " + "[" * 400 + "20.0" + "]" * 400 + "\n"  # tomllib alone: a RecursionError

# (case, files, command line after "pistonnes", words the message must hold)
CASES = [
    ("malformed TOML", {"bad.toml": "[piston\nm_pis = 0.3\n"}, ["run", "bad.toml"], ["bad.toml:1", "malformed TOML"]),
    ("unknown key", {"bad.toml": "[piston]\nmass = 0.3\n"}, ["run", "bad.toml"], ["bad.toml:2", "mass", "unknown key"]),
    (
        "arrays nested 400 deep",
        {"bad.toml": DEEP_ARRAYS},
        ["sweep", "bad.toml"],
        ["bad.toml:2", "k_t = [[[[", "nested more than 32 deep", "expected at most 32 levels"],
    ),
    (
        "inline tables nested 400 deep",
        {"bad.toml": "[piston]\nm_pis = " + "{a = " * 400 + "1" + "}" * 400 + "\n"},
        ["run", "bad.toml"],
        ["bad.toml:2", "m_pis = {a = {a =", "nested more than 32 deep", "expected at most 32 levels"],
    ),
    (
        "dotted keys nested 400 deep",
        {"bad.toml": "[sweep]\n" + "a." * 400 + "k_t = [20.0]\n"},
        ["sweep", "bad.toml"],
        ["bad.toml: sweep.a.a.a...", "nested more than 32 deep", "expected at most 32 levels"],
    ),
    (
        "submit of a config nested 400 deep",
        {"bad.toml": DEEP_ARRAYS},
        ["submit", "bad.toml"],
        ["bad.toml:2", "k_t = [[[[", "nested more than 32 deep", "expected at most 32 levels"],
    ),
    (
        "unknown section",
        {"bad.toml": "[pistons]\nm_pis = 0.3\n"},
        ["run", "bad.toml"],
        ["bad.toml:1", "pistons", "unknown section"],
    ),
    (
        "unknown contact law",
        {"bad.toml": '[piston]\ncontact = "linear"\n'},
        ["run", "bad.toml"],
        ["bad.toml:2", "[piston] contact = 'linear'", "expected a registered contact law, one of 'hertz'"],
    ),
    (
        "string for a number",
        {"bad.toml": '[piston]\nk_H = "stiff"\n'},
        ["run", "bad.toml"],
        ["k_H", "'stiff'", "expected a number"],
    ),
    (
        "float for an integer",
        {"bad.toml": "[solver]\neval_cycles = 2.5\n"},
        ["run", "bad.toml"],
        ["eval_cycles", "2.5", "integer"],
    ),
    (
        "boolean for a number",
        {"bad.toml": "[piston]\nm_pis = true\n"},
        ["run", "bad.toml"],
        ["m_pis = true", "number"],
    ),
    ("NaN value", {"bad.toml": "[absorber]\nc_t = nan\n"}, ["run", "bad.toml"], ["c_t", "nan", "finite"]),
    ("infinite value", {"bad.toml": "[absorber]\nk_t = inf\n"}, ["run", "bad.toml"], ["k_t", "inf", "finite"]),
    (
        "zero mass",
        {"bad.toml": "[piston]\nm_pis = 0.0\n"},
        ["run", "bad.toml"],
        ["bad.toml:2", "m_pis", "0.0", "> 0", "kg"],
    ),
    ("negative mass", {"bad.toml": "[piston]\nm_pin = -0.06\n"}, ["run", "bad.toml"], ["m_pin", "-0.06", ">= 0", "kg"]),
    ("negative length", {"bad.toml": "[piston]\nL = -0.04\n"}, ["run", "bad.toml"], ["L", "-0.04", "> 0", "(m)"]),
    ("zero clearance", {"bad.toml": "[piston]\nclearance = 0.0\n"}, ["run", "bad.toml"], ["clearance", "0.0", "> 0"]),
    ("zero step", {"bad.toml": "[solver]\ndt = 0.0\n"}, ["run", "bad.toml"], ["dt", "0.0", "> 0", "(s)"]),
    ("step too coarse", {"bad.toml": "[solver]\ndt = 0.01\n"}, ["run", "bad.toml"], ["dt", "0.01", "< 0.001"]),
    (
        "integer beyond 32 bits",
        {"bad.toml": "[solver]\nhistory_stride = 1000000000000000000000000000000\n"},
        ["run", "bad.toml"],
        ["bad.toml:2", "history_stride = 1000000000000000000000000000000", "to 2,147,483,647 (32 bits)"],
    ),
    (
        "more engine cycles than a design may run",
        {"bad.toml": "[solver]\neval_cycles = 200000\n"},
        ["run", "bad.toml"],
        ["bad.toml:2", "eval_cycles = 200000", "200,150 engine cycles", "at most 100,000"],
    ),
    (
        "zero evaluation cycles",
        {"bad.toml": "[solver]\neval_cycles = 0\n"},
        ["run", "bad.toml"],
        ["eval_cycles", "0", ">= 1"],
    ),
    (
        "negative warm-up cycles",
        {"bad.toml": "[solver]\nwarmup_cycles = -1\n"},
        ["run", "bad.toml"],
        ["warmup_cycles", "-1", ">= 0"],
    ),
    (
        "CG outside the skirt",
        {"bad.toml": "[piston]\nb = 0.05\n"},
        ["run", "bad.toml"],
        ["bad.toml:2", "b", "0.05", "inside the skirt"],
    ),
    (
        "pin outside the skirt",
        {"bad.toml": "[piston]\na = 0.045\n"},
        ["run", "bad.toml"],
        ["a", "0.045", "inside the skirt"],
    ),
    ("pin above the skirt", {"bad.toml": "[piston]\na = -0.001\n"}, ["run", "bad.toml"], ["a", "-0.001", ">= 0"]),
    (
        "rod shorter than the crank",
        {"bad.toml": "[engine]\nconrod = 0.02\n"},
        ["run", "bad.toml"],
        ["conrod", "0.02", "longer than crank radius"],
    ),
    ("tolerance of 1 or more", {"bad.toml": "[solver]\ntol = 1.5\n"}, ["run", "bad.toml"], ["tol", "1.5", "< 1"]),
    (
        "unknown precision",
        {"bad.toml": '[solver]\nprecision = "float16"\n'},
        ["run", "bad.toml"],
        ["precision", "float16", "'float64'"],
    ),
    (
        "unknown device in the config",
        {"bad.toml": '[solver]\ndevice = "gpu"\n'},
        ["run", "bad.toml"],
        ["device", "gpu", "'cuda:N'"],
    ),
    (
        "harmonic speed without orders",
        {"bad.toml": '[speed]\nmodel = "harmonic"\n'},
        ["run", "bad.toml"],
        ["orders", "amplitudes"],
    ),
    (
        "sweep axis empty",
        {"bad.toml": "[sweep]\nk_t = []\n"},
        ["sweep", "bad.toml"],
        ["bad.toml:2", "k_t", "at least one value"],
    ),
    (
        "sweep axis with NaN",
        {"bad.toml": "[sweep]\nc_t = [0.01, nan]\n"},
        ["sweep", "bad.toml"],
        ["c_t", "nan", "finite"],
    ),
    (
        "sweep axis of an unknown parameter",
        {"bad.toml": "[sweep]\nk_zz = [1.0]\n"},
        ["sweep", "bad.toml"],
        ["bad.toml:2", "k_zz", "unknown parameter"],
    ),
    (
        "sweep axis of an ambiguous name",
        {"bad.toml": "[sweep]\ntrace = [1.0]\n"},
        ["sweep", "bad.toml"],
        ["trace", "section.name"],
    ),
    (
        "sweep axis of a solver setting",
        {"bad.toml": "[sweep]\ndt = [5e-6, 2.5e-6]\n"},
        ["sweep", "bad.toml"],
        ["dt", "cannot be swept"],
    ),
    (
        "sampled axis that changes the baseline",
        {"bad.toml": "[sweep]\nmode = 'random'\nn = 10\nspeed_rpm = {start = 3000.0, stop = 4000.0}\n"},
        ["sweep", "bad.toml"],
        ["speed_rpm", "only absorber parameters can be sampled"],
    ),
    (
        "grid over the design limit",
        {
            "bad.toml": "[sweep]\nk_t = {start = 1.0, stop = 2.0, num = 5000}\nc_t = {start = 0.0, stop = 1.0, num = 5000}\n"
        },
        ["sweep", "bad.toml"],
        ["25,000,000", "limit of 20,000,000", "raise it explicitly"],
    ),
    (
        "key above every section",
        {"bad.toml": "k_t = 5.0\n[absorber]\nc_t = 0.01\n"},
        ["run", "bad.toml"],
        ["bad.toml:1", "k_t = 5.0", "outside any section", "under [absorber]"],
    ),
    (
        "axis num written as a huge float",
        {"bad.toml": "[sweep]\nk_t = {start = 1.0, stop = 2.0, num = 1e17}\n"},
        ["sweep", "bad.toml"],
        ["1e+17 designs exceed the limit of 20,000,000", "raise it explicitly"],
    ),
    (
        "axis num a huge integer",
        {"bad.toml": "[sweep]\nk_t = {start = 1.0, stop = 2.0, num = 100000000000000000}\n"},
        ["sweep", "bad.toml"],
        ["1e+17 designs exceed the limit of 20,000,000"],
    ),
    (
        "axis step too small",
        {"bad.toml": "[sweep]\nk_t = {start = 1.0, stop = 2.0, step = 1e-17}\n"},
        ["sweep", "bad.toml"],
        ["1e+17 designs exceed the limit of 20,000,000"],
    ),
    (
        "sample count huge",
        {"bad.toml": "[sweep]\nmode = 'lhs'\nn = 1e17\nk_t = {start = 1.0, stop = 2.0}\n"},
        ["sweep", "bad.toml"],
        ["1e+17 designs exceed the limit of 20,000,000"],
    ),
    (
        "one axis too long under a raised limit",
        {"bad.toml": "[sweep]\nlimit = 1e9\nk_t = {start = 1.0, stop = 2.0, num = 30000000}\n"},
        ["sweep", "bad.toml"],
        ["bad.toml:3", "k_t: 30,000,000 values on one axis", "at most 10,000,000"],
    ),
    (
        "design limit beyond 64-bit ids",
        {"bad.toml": "[sweep]\nlimit = 1e19\nk_t = [1.0]\n"},
        ["sweep", "bad.toml"],
        ["bad.toml:2", "limit = 1e+19", "from 1 to 9,007,199,254,740,992"],
    ),
    (
        "sampling without a sample count",
        {"bad.toml": "[sweep]\nmode = 'lhs'\nk_t = {start = 1.0, stop = 2.0}\n"},
        ["sweep", "bad.toml"],
        ["bad.toml:2", "mode = 'lhs' without n", "samples per grid point"],
    ),
    (
        "axis step of zero",
        {"bad.toml": "[sweep]\nk_t = {start = 1.0, stop = 2.0, step = 0.0}\n"},
        ["sweep", "bad.toml"],
        ["k_t = {start = 1.0, stop = 2.0, step = 0.0}", "step > 0"],
    ),
    (
        "axis value outside the key's range",
        {"bad.toml": "[sweep]\nc_t = {start = -0.05, stop = 0.01, num = 4}\n"},
        ["sweep", "bad.toml"],
        ["c_t: value -0.05 is not admissible", ">= 0"],
    ),
    (
        "invalid combination on a grid",
        {"bad.toml": "[sweep]\na = [0.01, 0.03]\nL = [0.025, 0.04]\n"},
        ["sweep", "bad.toml"],
        ["combination", "a = 0.03", "L = 0.025", "inside the skirt"],
    ),
    (
        "map of an axis that is not swept",
        {"bad.toml": "[sweep]\nk_t = [20.0, 40.0]\nc_t = [0.0, 0.01]\n[plots]\nmaps = [['k_t', 'zz']]\n"},
        ["sweep", "bad.toml"],
        ["maps", "'zz' is not a swept axis"],
    ),
    (
        "[absorber] and [[absorber]] in one config",
        {"bad.toml": "[absorber]\nk_t = 65.0\n[[absorber]]\nk_t = 30.0\n"},
        ["sweep", "bad.toml"],
        ["bad.toml:3", "[absorber] (line 1)", "[[absorber]] (line 3)", "not both"],
    ),
    (
        "[[absorber]] entries that are not tables",
        {"bad.toml": "absorber = [1.0, 2.0]\n"},
        ["sweep", "bad.toml"],
        ["[[absorber]] 1 = 1.0", "expected a table of keys"],
    ),
    (
        "more absorbers than the kernels unroll",
        {"bad.toml": "[[absorber]]\n" * 9},
        ["sweep", "bad.toml"],
        ["[[absorber]]: 9 tables", "1 to 8 absorbers"],
    ),
    (
        "bad value in the second absorber",
        {"bad.toml": "[[absorber]]\nk_t = 65.0\n[[absorber]]\nc_t = -0.01\n"},
        ["sweep", "bad.toml"],
        ["bad.toml:4", "[absorber.2] c_t = -0.01", "expected a number >= 0"],
    ),
    (
        "absorbers switched on and off apart",
        {"bad.toml": "[[absorber]]\nenabled = false\n[[absorber]]\nenabled = true\n"},
        ["sweep", "bad.toml"],
        ["bad.toml:4", "[absorber.2] enabled = true", "enabled in the first table only"],
    ),
    (
        "sweep axis naming an absorber that is not there",
        {"bad.toml": TWO_ABSORBERS + "[sweep]\nabsorber.3.k_t = [20.0, 40.0]\n"},
        ["sweep", "bad.toml"],
        ["bad.toml:6", "absorber.3.k_t = [20.0, 40.0]", "has 2 absorbers", "absorber.1.k_t or absorber.2.k_t"],
    ),
    (
        "sweep axis naming absorber 0",
        {"bad.toml": TWO_ABSORBERS + "[sweep]\nabsorber.0.k_t = [20.0, 40.0]\n"},
        ["sweep", "bad.toml"],
        ["bad.toml:6", "absorber.0.k_t", "index '0'", "numbered 1, 2", "absorber.1.k_t"],
    ),
    (
        "sweep axis with an absorber index that is not a number",
        {"bad.toml": TWO_ABSORBERS + "[sweep]\nabsorber.second.k_t = [20.0, 40.0]\n"},
        ["sweep", "bad.toml"],
        ["bad.toml:6", "absorber.second.k_t", "index 'second'", "numbered 1, 2", "absorber.1.k_t"],
    ),
    (
        "sweep axis naming a key an absorber does not have",
        {"bad.toml": TWO_ABSORBERS + "[sweep]\nabsorber.2.stiffness = [20.0, 40.0]\n"},
        ["sweep", "bad.toml"],
        ["bad.toml:6", "absorber.2.stiffness", "no key 'stiffness'", "k_t"],
    ),
    (
        "unnumbered absorber axis with two absorbers",
        {"bad.toml": TWO_ABSORBERS + "[sweep]\nk_t = [20.0, 40.0]\n"},
        ["sweep", "bad.toml"],
        ["bad.toml:6", "k_t = [20.0, 40.0]", "does not say which", "absorber.1.k_t or absorber.2.k_t"],
    ),
    (
        "second absorber swept with one absorber",
        {"bad.toml": "[sweep]\nabsorber.2.k_t = [20.0, 40.0]\n"},
        ["sweep", "bad.toml"],
        ["bad.toml:2", "absorber 2 does not exist", "has 1 absorber"],
    ),
    (
        "design variable naming an absorber that is not there",
        {"bad.toml": TWO_ABSORBERS + OPTIMIZE_HEAD + "absorber.3.c_t = { start = 0.0, stop = 0.04 }\n"},
        ["optimize", "bad.toml"],
        ["bad.toml:8", "[optimize.variables] absorber.3.c_t", "has 2 absorbers", "absorber.1.c_t or absorber.2.c_t"],
    ),
    ("pressure trace missing", {"bad.toml": PRESSURE_TRACE}, ["run", "bad.toml"], ["p.csv", "file not found"]),
    (
        "pressure trace empty",
        {"bad.toml": PRESSURE_TRACE, "p.csv": "speed_rpm,theta_deg,p\n"},
        ["run", "bad.toml"],
        ["p.csv", "no rows"],
    ),
    (
        "pressure trace not numeric",
        {"bad.toml": PRESSURE_TRACE, "p.csv": trace_csv().replace("\n3000.0,-355.0,", "\n3000.0,-355.0,high", 1)},
        ["run", "bad.toml"],
        ["column p row", "expected a finite number"],
    ),
    (
        "pressure trace not monotonic",
        {"bad.toml": PRESSURE_TRACE, "p.csv": trace_csv().replace("3000.0,-355.0,", "3000.0,-365.0,", 1)},
        ["run", "bad.toml"],
        ["not increasing", "-360", "-365"],
    ),
    (
        "pressure trace short of 720 deg",
        {"bad.toml": PRESSURE_TRACE, "p.csv": trace_csv(stop=300.0)},
        ["run", "bad.toml"],
        ["covers 660 deg", "720 deg"],
    ),
    (
        "pressure trace in a wrong declared unit",
        {"bad.toml": PRESSURE_TRACE, "p.csv": trace_csv(unit_scale=1e5)},
        ["run", "bad.toml"],
        ["trace_unit = 'bar'", "500 bar"],
    ),
    (
        "pressure trace at one speed, another asked",
        {"bad.toml": PRESSURE_TRACE, "p.csv": trace_csv(speeds=(3000.0,))},
        ["run", "bad.toml"],
        ["3500", "single mean speed", "3000"],
    ),
    (
        "swept speed outside the traces",
        {"bad.toml": PRESSURE_TRACE + "[sweep]\nspeed_rpm = [3000.0, 4500.0]\n", "p.csv": trace_csv()},
        ["sweep", "bad.toml"],
        ["4500", "outside the measured speeds 3000-4000"],
    ),
    (
        "pressure trace without its value column",
        {"bad.toml": PRESSURE_TRACE, "p.csv": trace_csv(column="pressure")},
        ["run", "bad.toml"],
        ["missing column(s) p"],
    ),
    ("speed trace missing", {"bad.toml": SPEED_TRACE}, ["run", "bad.toml"], ["w.csv", "file not found"]),
    (
        "speed trace in a wrong declared unit",
        {"bad.toml": SPEED_TRACE, "w.csv": speed_csv(scale=2 * np.pi / 60)},
        ["run", "bad.toml"],
        ["trace_unit = 'rpm'", "within 30 %"],
    ),
    ("config file missing", {}, ["run", "nowhere.toml"], ["nowhere.toml", "does not exist"]),
    ("config path is a folder", {"cfgdir/x": ""}, ["run", "cfgdir"], ["cfgdir", "is a folder"]),
    ("output path is a file", {"afile": "x"}, ["run", "--out", "afile"], ["afile", "is a file"]),
    ("output path not writable", {}, ["run", "--out", "/proc/pistonnes-denied/out"], ["/proc", "not writable"]),
    ("CUDA asked for, none present", {}, ["run", "--device", "cuda"], ["'cuda'", "no CUDA device"]),
    ("chunk size of zero", {}, ["sweep", "--chunk-size", "0"], ["--chunk-size 0", ">= 1"]),
    ("unknown device on the command line", {}, ["sweep", "--device", "tpu"], ["--device 'tpu'", "'cuda:N'"]),
    ("plot of a folder without a dataset", {"empty/x": ""}, ["plot", "empty"], ["empty", "no sweep dataset"]),
    ("plot of a missing folder", {}, ["plot", "nowhere"], ["'nowhere' does not exist"]),
    (
        "plot of an unfinished sweep",
        {"run/manifest.json": '{"complete": false, "chunks": {}, "n_chunks": 3}'},
        ["plot", "run"],
        ["'run' holds an unfinished sweep (0 of 3 chunks)", "expected a finished one"],
    ),
    ("plot with --x and no --y", {"run": "dataset"}, ["plot", "run", "--x", "k_t"], ["--x without --y"]),
    (
        "plot of an axis not swept",
        {"run": "dataset"},
        ["plot", "run", "--x", "k_t", "--y", "L_t"],
        ["--y L_t: not a swept axis", "speed_rpm, k_t, c_t"],
    ),
    (
        "plot slice without a value",
        {"run": "dataset"},
        ["plot", "run", "--slice", "c_t"],
        ["--slice c_t", "AXIS=VALUE"],
    ),
    (
        "plot slice outside the swept values",
        {"run": "dataset"},
        ["plot", "run", "--slice", "c_t=5"],
        ["slice c_t = 5", "outside the swept values"],
    ),
    ("best of a folder without a dataset", {"empty/x": ""}, ["best", "empty"], ["empty", "no sweep dataset"]),
    ("best, listing no design", {"empty/x": ""}, ["best", "empty", "--n", "0"], ["--n 0", ">= 1"]),
    (
        "best, listing more designs than a 64-bit integer holds",
        {"empty/x": ""},
        ["best", "empty", "--n", "99999999999999999999999"],
        ["--n 99999999999999999999999", "expected an integer from 1 to 10,000"],
    ),
    (
        "unknown executor",
        {},
        ["sweep", "--executor", "cluster"],
        ["--executor", "cluster", "local", "processes"],
    ),
    (
        "Ray cluster address where nothing answers",
        {},
        ["sweep", "--executor", "ray", "--address", "127.0.0.1:9"],
        ["executor 'ray' address = '127.0.0.1:9'", "no Ray cluster answers there", "HOST:PORT"],
    ),
    (
        "cluster address for an executor without one",
        {},
        ["sweep", "--address", "127.0.0.1:9"],
        ["executor 'local' option 'address'", "expected none"],
    ),
    (
        "bad kernel tuning in the environment",
        {},
        ["sweep"],
        ["PISTONNES_TUNING = 'accept=maybe'", "expected accept one of branch, select"],
    ),
    (
        "tuning knob that changes results",
        {},
        ["run"],
        ["PISTONNES_TUNING = 'predictor=2'", "[solver] setting", "changes results"],
    ),
    (
        "serve with an unknown executor",
        {},
        ["serve", "--root", "out", "--executor", "cluster"],
        ["--executor", "cluster", "local", "processes"],
    ),
    (
        "serve with a Ray cluster address where nothing answers",
        {},
        ["serve", "--root", "out", "--executor", "ray", "--address", "127.0.0.1:9"],
        ["executor 'ray' address = '127.0.0.1:9'", "no Ray cluster answers there", "HOST:PORT"],
    ),
    ("serve on a port out of range", {}, ["serve", "--root", "out", "--port", "70000"], ["--port 70000", "1 to 65535"]),
    (
        "serve with no designs allowed",
        {},
        ["serve", "--root", "out", "--max-designs", "0"],
        ["--max-designs 0", ">= 1"],
    ),
    (
        "serve with a trace folder that is not there",
        {},
        ["serve", "--root", "out", "--traces", "nowhere"],
        ["--traces 'nowhere'", "not a folder"],
    ),
    (
        "token with a name that cannot be one",
        {},
        ["token", "add", "a b", "--root", "out"],
        ["token name 'a b'", "letters, digits"],
    ),
    (
        "token revoked where no server ran",
        {},
        ["token", "revoke", "alice", "--root", "out"],
        ["--root 'out'", "no service.db", "pistonnes serve"],
    ),
    ("submit of a bad config", {"bad.toml": "[piston]\nmass = 0.3\n"}, ["submit", "bad.toml"], ["bad.toml:2", "mass"]),
    (
        "submit of a config over 1 MiB",
        {"big.toml": "# " + "x" * (1 << 20) + "\n"},
        ["submit", "big.toml"],
        ["the config is 1,048,579 bytes; expected at most 1,048,576 (a TOML config)"],
    ),
    (
        "submit without a token",
        {"ok.toml": "[sweep]\nk_t = [20.0]\n"},
        ["submit", "ok.toml", "--server", "http://127.0.0.1:9"],
        ["PISTONNES_TOKEN is not set", "pistonnes token add"],
    ),
    (
        "submit to a server that is not there",
        {"ok.toml": "[sweep]\nk_t = [20.0]\n"},
        ["submit", "ok.toml", "--server", "http://127.0.0.1:9"],
        ["--server 'http://127.0.0.1:9'", "cannot connect", "expected a running pistonnes serve"],
    ),
    ("fetch into a file", {"afile": "x"}, ["fetch", "0123abcd", "--out", "afile"], ["--out 'afile' is a file"]),
]
IDS = [c[0] for c in CASES]
# the environment of a case, where it sets one
ENVIRONMENTS = {
    "bad kernel tuning in the environment": {"PISTONNES_TUNING": "accept=maybe"},
    "tuning knob that changes results": {"PISTONNES_TUNING": "predictor=2"},
    "submit without a token": {"PISTONNES_TOKEN": ""},
    "submit to a server that is not there": {"PISTONNES_TOKEN": "pst_x"},
}


def run_case(tmp: Path, files: dict, argv: list[str], env: dict | None = None) -> tuple[int, str, str]:
    for name, text in files.items():
        (tmp / name).parent.mkdir(parents=True, exist_ok=True)
        if text == "dataset":  # a finished sweep's dataset (synthetic, tests/test_plots_sweep.py)
            from tests.test_plots_sweep import config, designs, write_dataset

            write_dataset(tmp / name, designs(), config())
        else:
            (tmp / name).write_text(text)
    if "--out" not in argv and argv[0] in ("run", "sweep"):
        argv = argv + ["--out", "out"]
    if "--device" not in argv and argv[0] in ("run", "sweep"):
        argv = argv + ["--device", "cpu"]
    err, out = io.StringIO(), io.StringIO()
    cwd = os.getcwd()
    saved = {k: os.environ.get(k) for k in (env or {})}
    os.chdir(tmp)
    os.environ.update(env or {})
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
            try:
                rc = main(argv)
            except SystemExit as exc:  # argparse
                rc = exc.code
    finally:
        os.chdir(cwd)
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    return rc, err.getvalue(), out.getvalue()


def cuda_present() -> bool:
    from pistonnes.solver.devices import cuda_count

    return cuda_count() > 0


@pytest.mark.parametrize("case, files, argv, words", CASES, ids=IDS)
def test_bad_input_is_one_line_exit_2_and_nothing_written(tmp_path, case, files, argv, words):
    if case == "CUDA asked for, none present" and cuda_present():
        pytest.skip("this machine has a CUDA device")
    rc, err, out = run_case(tmp_path, files, argv, ENVIRONMENTS.get(case))
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2, (case, err)
    assert len(lines) == 1 and lines[0].startswith("pistonnes: error: "), err
    assert "Traceback" not in err
    assert not any(python in lines[0] for python in ("np.float64", "None", "True", "False", "{'")), lines[0]
    for w in words:
        assert w in lines[0], (w, lines[0])
    assert not (tmp_path / "out").exists(), "nothing written into the results folder"
    assert not any(p.name == "plots" for p in tmp_path.rglob("*")), "no figure drawn"


def render_table() -> str:
    import tempfile

    rows = [
        "# Bad input and what pistonnes says",
        "",
        "Every row is a test in CI (`tests/test_bad_inputs.py`): one line on stderr, exit status 2,",
        "no traceback, nothing written into the results folder. Regenerate with",
        "`python -m tests.test_bad_inputs > docs/bad_inputs.md`.",
        "",
        "| input | command | message |",
        "|---|---|---|",
    ]
    for case, files, argv, _ in CASES:
        env = ENVIRONMENTS.get(case)
        with tempfile.TemporaryDirectory() as d:
            rc, err, _ = run_case(Path(d), files, argv, env)
            for folder in {os.path.realpath(d), d}:  # absolute paths of the case's files, shown relative
                err = err.replace(folder + os.sep, "")
        msg = err.strip().replace("|", "\\|")
        shown = "".join(f"{k}={v} " for k, v in (env or {}).items()) + "pistonnes " + " ".join(argv)
        rows.append(f"| {case} | `{shown}` | `{msg}` |")
    return "\n".join(rows) + "\n"


def test_docs_table_holds_the_current_messages():
    if cuda_present():
        pytest.skip("the table is written on a machine without CUDA")
    assert (ROOT / "docs" / "bad_inputs.md").read_text() == render_table(), (
        "regenerate: python -m tests.test_bad_inputs > docs/bad_inputs.md"
    )


if __name__ == "__main__":
    sys.stdout.write(render_table())
