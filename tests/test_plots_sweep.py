"""The sweep maps are specified from [plots] and drawn from a synthetic designs table
(no simulator run)."""

import re

import numpy as np
import pandas as pd
import pytest
from matplotlib.axes import Axes
from matplotlib.image import imread

from pistonnes.errors import ConfigError
from pistonnes.io.parquet import write_frame
from pistonnes.io.plots_sweep import CRITERIA, MapSpec, draw_from_folder, draw_sweep_maps, plot_spec

SPEEDS = [3000.0, 3500.0, 4000.0]
K_T = list(np.linspace(10.0, 110.0, 4))
C_T = list(np.linspace(0.0, 0.04, 5))
UNITS = {"speed_rpm": "rpm", "k_t": "N m/rad^3", "c_t": "N m s/rad", "L_t": "m"}
BASE = {"speed": {"speed_rpm": 3500.0}, "absorber": {"k_t": 65.0, "c_t": 0.01, "mass_ratio": 0.125, "L_t": 0.05}}
AXES = [
    {"name": "speed.speed_rpm", "column": "speed_rpm", "kind": "drive", "sampled": False},
    {"name": "absorber.k_t", "column": "k_t", "kind": "absorber", "sampled": False},
    {"name": "absorber.c_t", "column": "c_t", "kind": "absorber", "sampled": False},
]
SAMPLED_AXES = [AXES[0], dict(AXES[1], sampled=True), AXES[2]]
SAFE_NAME = re.compile(r"^[A-Za-z0-9._-]+\.png$")


def config(**plots) -> dict:
    return BASE | ({"plots": plots} if plots else {})


def designs(speeds=SPEEDS, k_t=K_T, c_t=C_T, sampled_k_t: int = 0) -> pd.DataFrame:
    """speed x k_t x c_t designs (or ``sampled_k_t`` random k_t per speed and c_t) with a
    smooth dV field [%], se 2 %, a few not ok and the small ones not significant."""
    rng = np.random.default_rng(1)
    if sampled_k_t:
        s, c, _ = np.meshgrid(speeds, c_t, np.arange(sampled_k_t), indexing="ij")
        s, c = s.ravel(), c.ravel()
        k = rng.uniform(10.0, 110.0, s.size)
    else:
        s, k, c = (a.ravel() for a in np.meshgrid(speeds, k_t, c_t, indexing="ij"))
    df = pd.DataFrame(
        {"design_id": np.arange(s.size), "op_id": np.searchsorted(speeds, s), "speed_rpm": s, "k_t": k, "c_t": c}
    )
    df["status"] = "ok"
    bad = rng.choice(s.size, 4, replace=False)
    df.loc[bad, "status"] = "diverged"
    for j, m in enumerate(CRITERIA):
        dv = 20.0 * np.sin(k / 40.0 + j) * np.cos(c * 60.0) - (s - 3500.0) / 100.0
        dv[bad] = np.nan
        df[f"dV_{m}"] = dv
        df[f"dV_{m}_se"] = np.where(np.isnan(dv), np.nan, 2.0)
        df[f"dV_{m}_significant"] = pd.Series([None if np.isnan(v) else bool(abs(v) >= 4.0) for v in dv], dtype=object)
    return df


def assert_png_drawn(path):
    assert SAFE_NAME.match(path.name) and "=" not in path.name, path.name
    assert path.exists() and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert imread(path).var() > 0, f"{path.name} is blank"


# --- plot_spec ----------------------------------------------------------------------


def test_default_maps_are_the_three_pairs_and_k_t_c_t_is_drawn_per_speed():
    specs = plot_spec(config(), AXES)
    assert specs == [
        MapSpec("k_t", "c_t", CRITERIA, {}, per="speed_rpm"),
        MapSpec("k_t", "speed_rpm", CRITERIA, {"c_t": 0.01}),
        MapSpec("c_t", "speed_rpm", CRITERIA, {"k_t": 65.0}),
    ]


def test_explicit_maps_slice_and_metrics():
    specs = plot_spec(
        config(
            maps=[["c_t", "k_t"], ["speed_rpm", "k_t"]],
            slice={"speed_rpm": 3600, "c_t": 0.02},
            metrics=["energy", "severity_top"],
        ),
        AXES,
    )
    assert specs == [
        MapSpec("c_t", "k_t", ("energy", "severity_top"), {"speed_rpm": 3600.0}),
        MapSpec("speed_rpm", "k_t", ("energy", "severity_top"), {"c_t": 0.02}),
    ]


def test_without_preferred_pairs_the_first_two_axes_and_with_one_axis_no_map():
    axes = [
        {"name": "absorber.L_t", "column": "L_t", "sampled": False},
        {"name": "absorber.mass_ratio", "column": "mass_ratio", "sampled": False},
        AXES[1],
    ]
    assert [(s.x, s.y, s.held) for s in plot_spec(config(), axes)] == [("L_t", "mass_ratio", {"k_t": 65.0})]
    assert plot_spec(config(), AXES[1:2]) == []


def test_a_sampled_axis_is_never_held():
    assert [(s.x, s.y, s.per) for s in plot_spec(config(), SAMPLED_AXES)] == [
        ("k_t", "c_t", "speed_rpm"),
        ("k_t", "speed_rpm", None),
    ]


def test_the_error_message_names_key_value_and_expectation():
    with pytest.raises(ConfigError) as e:
        plot_spec(config(maps=[["k_t", "zz"]]), AXES)
    assert (
        str(e.value) == "[plots] maps = [['k_t', 'zz']]: 'zz' is not a swept axis; expected two of speed_rpm, k_t, c_t"
    )
    assert e.value.key == "plots.maps"


@pytest.mark.parametrize(
    "plots, axes, bad",
    [
        ({"maps": [["k_t", "zz"]]}, AXES, "'zz'"),
        ({"maps": [["k_t", "k_t"]]}, AXES, "'k_t' twice"),
        ({"maps": [["k_t"]]}, AXES, "['k_t']"),
        ({"maps": "k_t"}, AXES, "'k_t'"),
        ({"maps": [["c_t", "speed_rpm"]]}, SAMPLED_AXES, "sampled"),
        ({"slice": {"zz": 1.0}}, AXES, "'zz'"),
        ({"slice": {"k_t": "fast"}}, AXES, "'fast'"),
        ({"slice": {"k_t": True}}, AXES, "True"),
        ({"slice": {"k_t": 40.0}}, SAMPLED_AXES, "sampled"),
        ({"slice": 3500}, AXES, "3500"),
        ({"metrics": ["loudness"]}, AXES, "'loudness'"),
        ({"metrics": []}, AXES, "[]"),
        ({"colour": "red"}, AXES, "colour = 'red'"),
    ],
)
def test_bad_plots_sections_raise_one_line(plots, axes, bad):
    with pytest.raises(ConfigError) as e:
        plot_spec(config(**plots), axes)
    message = str(e.value)
    assert message.startswith("[plots] ") and "\n" not in message and bad in message and "expected" in message


# --- drawing ------------------------------------------------------------------------


@pytest.mark.filterwarnings("error")
def test_one_png_per_map_and_slice(tmp_path):
    paths = draw_sweep_maps(designs(), config(), AXES, UNITS, tmp_path / "plots")
    assert sorted(p.name for p in paths) == sorted(
        [f"map_k_t-c_t_at_speed_rpm-{s:g}.png" for s in SPEEDS]
        + ["map_k_t-speed_rpm_at_c_t-0.01.png", "map_c_t-speed_rpm_at_k_t-76.6667.png"]
    )
    for path in paths:
        assert_png_drawn(path)


@pytest.mark.filterwarnings("error")
def test_a_slice_without_any_ok_design_and_fewer_metrics(tmp_path):
    df = designs()
    at_4000 = df["speed_rpm"] == 4000.0
    df.loc[at_4000, [c for c in df if c.startswith("dV_")]] = None
    df.loc[at_4000, "status"] = "diverged"
    paths = draw_sweep_maps(df, config(maps=[["k_t", "c_t"]], metrics=["energy", "impacts_top"]), AXES, UNITS, tmp_path)
    assert len(paths) == 3
    for path in paths:
        assert_png_drawn(path)


@pytest.mark.filterwarnings("error")
def test_a_single_value_along_an_axis_is_a_line(tmp_path):
    paths = draw_sweep_maps(designs(speeds=[3500.0]), config(), AXES, UNITS, tmp_path)
    assert len(paths) == 3
    for path in paths:
        assert_png_drawn(path)


@pytest.mark.filterwarnings("error")
def test_a_sampled_axis_is_triangulated(tmp_path, monkeypatch):
    calls = []
    original = Axes.tricontourf
    monkeypatch.setattr(Axes, "tricontourf", lambda self, *a, **k: calls.append(1) or original(self, *a, **k))
    paths = draw_sweep_maps(
        designs(sampled_k_t=6), config(), SAMPLED_AXES, UNITS, tmp_path, workers=1
    )  # in this process, where the patch is
    assert len(paths) == 4  # k_t x c_t at each speed, k_t x speed at c_t = 0.01
    assert len(calls) == 4 * len(CRITERIA)
    for path in paths:
        assert_png_drawn(path)


def test_draw_from_folder_reads_the_dataset_and_its_metadata(tmp_path):
    df = designs()
    for part, rows in enumerate(np.array_split(np.arange(len(df)), 2)):
        write_frame(
            df.iloc[rows],
            tmp_path / "designs" / f"part-{part:06d}-0.parquet",
            metadata={"config": config(maps=[["k_t", "c_t"]]), "axes": AXES},
            units=UNITS,
        )
    paths = draw_from_folder(tmp_path)
    assert [p.parent for p in paths] == [tmp_path / "plots"] * 3
    for path in paths:
        assert_png_drawn(path)


def test_figures_drawn_by_worker_processes_are_those_drawn_in_process(tmp_path):
    """The command line draws a sweep's figures in one process per core: the same files,
    byte for byte, as drawing them one after another here."""
    df = designs()
    write_frame(
        df,
        tmp_path / "designs" / "part-000000-0.parquet",
        metadata={"config": config(maps=[["k_t", "c_t"]]), "axes": AXES},
        units=UNITS,
    )
    here = [p.read_bytes() for p in draw_from_folder(tmp_path, workers=1)]
    pooled = draw_from_folder(tmp_path, workers=0)
    assert len(pooled) == len(here) == 3
    assert [p.read_bytes() for p in pooled] == here
