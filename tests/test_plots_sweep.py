"""The sweep maps are specified from [plots] and drawn from a synthetic designs table
(no simulator run)."""

import re

import numpy as np
import pandas as pd
import pytest
from matplotlib.collections import PatchCollection, PathCollection, QuadMesh
from matplotlib.container import ErrorbarContainer
from matplotlib.contour import ContourSet
from matplotlib.image import imread

from pistonnes.errors import ConfigError, QueryError
from pistonnes.io.parquet import write_frame
from pistonnes.model.display import value_se
from pistonnes.plots import sweep as plots_sweep
from pistonnes.plots.map_panels import FAILED, NO_VALUE, UNSETTLED
from pistonnes.plots.sweep import CRITERIA, MapSpec, draw_from_folder, draw_sweep_maps, figure, map_tasks, plot_spec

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
    df["base_status"] = "ok"
    df["base_cycles"] = 10
    for j, m in enumerate(CRITERIA):
        dv = 20.0 * np.sin(k / 40.0 + j) * np.cos(c * 60.0) - (s - 3500.0) / 100.0
        dv[bad] = np.nan
        df[f"dV_{m}"] = dv
        df[f"dV_{m}_se"] = np.where(np.isnan(dv), np.nan, 2.0)
        df[f"dV_{m}_significant"] = pd.Series([None if np.isnan(v) else bool(abs(v) >= 4.0) for v in dv], dtype=object)
        df[f"base_{m}"] = 1000.0 + j + (s - 3000.0) / 5.0  # the baseline changes with speed only
        df[f"base_{m}_std"] = 30.0
    return df


def with_capture(df: pd.DataFrame, starts: int = 4, seed: int = 2) -> pd.DataFrame:
    """``df`` with the capture columns of a sweep with an absorber: ``replicates`` and
    ``capture_probability``, a share of ``starts`` (null where the design diverged)."""
    rng = np.random.default_rng(seed)
    df = df.copy()
    df["replicates"] = starts
    df["capture_probability"] = np.where(
        df["status"] == "diverged", np.nan, rng.integers(0, starts + 1, len(df)) / starts
    )
    return df


def capture_axes(fig):
    """The capture panel of a map figure (none where the dataset has no capture)."""
    return [ax for ax in fig.axes if ax.get_title().startswith("NES capture probability")]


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
        ({"slice": {"k_t": True}}, AXES, "k_t = true"),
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


def tasks_of(df, cfg=None, axes=AXES, **request):
    tasks, reason = map_tasks(df, cfg or config(), axes, UNITS, "/nowhere", **request)
    assert reason == "" and tasks
    return tasks


def task_named(tasks, name):
    (task,) = [t for t in tasks if t.path.name == name]
    return task


def value_meshes(fig, n):
    """The ΔV cell mesh of each of the first n panels."""
    return [next(c for c in ax.collections if isinstance(c, QuadMesh)) for ax in fig.axes[:n]]


def all_text(fig) -> str:
    texts = [t.get_text() for t in fig.findobj(lambda a: hasattr(a, "get_text"))]
    return "\n".join(texts)


@pytest.mark.filterwarnings("error")
def test_one_png_per_map_and_slice_with_rounded_values_in_the_names(tmp_path):
    drawn = draw_sweep_maps(designs(), config(), AXES, UNITS, tmp_path / "plots")
    assert drawn.reason == ""
    assert sorted(p.name for p in drawn.paths) == sorted(
        [f"map_k_t-c_t_at_speed_rpm-{s:g}.png" for s in SPEEDS]
        + ["map_k_t-speed_rpm_at_c_t-0.01.png", "map_c_t-speed_rpm_at_k_t-77.png"]
    )
    for path in drawn.paths:
        assert_png_drawn(path)


def test_a_grid_map_is_one_cell_per_design_with_its_own_value():
    """Each design is a cell centred on its grid point, edges midway between grid
    values, coloured by its own ΔV: nothing is contoured or interpolated."""
    df = designs()
    task = task_named(tasks_of(df), "map_k_t-c_t_at_speed_rpm-3000.png")
    fig = figure(task)
    assert not fig.findobj(ContourSet)
    rows = df[df["speed_rpm"] == 3000.0]
    for metric, mesh in zip(CRITERIA, value_meshes(fig, len(CRITERIA)), strict=True):
        z = mesh.get_array()
        want = rows.pivot(index="c_t", columns="k_t", values=f"dV_{metric}").sort_index().sort_index(axis=1)
        assert z.shape == want.shape == (len(C_T), len(K_T))
        np.testing.assert_array_equal(np.ma.getmaskarray(z), want.isna().to_numpy())
        np.testing.assert_allclose(z.compressed(), want.to_numpy()[want.notna().to_numpy()])
        corners = mesh.get_coordinates()
        np.testing.assert_allclose(corners[0, :, 0], [-6.6667, 26.6667, 60.0, 93.3333, 126.6667], rtol=1e-4)
        np.testing.assert_allclose(corners[:, 0, 1], [-0.005, 0.005, 0.015, 0.025, 0.035, 0.045], atol=1e-12)


def test_failed_and_unsettled_designs_are_masked_each_in_its_own_cell_and_told_apart():
    """One diverged and one unsettled design at 3000 rpm: their cells alone lose their
    value, each is filled by its own category with its own marker, and the legend says
    which is which; every neighbour keeps its colour."""
    df = designs()
    df["status"] = "ok"
    for m in CRITERIA:
        df[f"dV_{m}"] = df[f"dV_{m}"].fillna(1.0)
    at = df[(df.speed_rpm == 3000.0)].index
    failed, unsettled = at[5], at[12]  # k_t index 1, c_t 0 and k_t 2, c_t 2
    df.loc[failed, "status"] = "diverged"
    df.loc[unsettled, "status"] = "unsettled"
    for m in CRITERIA:
        df.loc[[failed, unsettled], f"dV_{m}"] = np.nan
    fig = figure(task_named(tasks_of(df), "map_k_t-c_t_at_speed_rpm-3000.png"))
    ax = fig.axes[0]
    values, fills = [c for c in ax.collections if isinstance(c, QuadMesh)]
    assert np.ma.getmaskarray(values.get_array()).sum() == 2
    assert np.ma.getmaskarray(values.get_array())[0, 1] and np.ma.getmaskarray(values.get_array())[2, 2]
    codes = fills.get_array()
    assert codes.count() == 2 and codes[0, 1] == NO_VALUE.index(FAILED) and codes[2, 2] == NO_VALUE.index(UNSETTLED)
    markers = {line.get_marker(): list(zip(line.get_xdata(), line.get_ydata(), strict=True)) for line in ax.lines}
    assert markers["x"] == [(K_T[1] * 1.0, 0.0)] and markers["^"] == [(K_T[2], 0.02)]
    assert len(markers["."]) == len(K_T) * len(C_T) - 2  # every other grid point is marked
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert any(t.startswith("failed:") for t in legend) and any(t.startswith("unsettled:") for t in legend)
    assert "1 failed" in ax.get_title() and "1 unsettled" in ax.get_title()


def test_markers_on_the_outermost_grid_points_sit_inside_the_frame():
    fig = figure(task_named(tasks_of(designs()), "map_k_t-c_t_at_speed_rpm-3000.png"))
    ax = fig.axes[0]
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    half_x, half_y = (K_T[1] - K_T[0]) / 2, (C_T[1] - C_T[0]) / 2
    assert x0 == pytest.approx(K_T[0] - half_x) and x1 == pytest.approx(K_T[-1] + half_x)
    assert y0 == pytest.approx(C_T[0] - half_y) and y1 == pytest.approx(C_T[-1] + half_y)


def test_one_colour_scale_per_figure_with_ticks_at_its_band_edges():
    df = designs()
    df.loc[df.speed_rpm == 3000.0, "dV_energy"] *= 3.0  # one criterion reaches further
    fig = figure(task_named(tasks_of(df), "map_k_t-c_t_at_speed_rpm-3000.png"))
    meshes = value_meshes(fig, len(CRITERIA))
    assert len({id(m.norm) for m in meshes}) == 1
    edges = meshes[0].norm.boundaries
    np.testing.assert_allclose(edges, -edges[::-1])
    assert len(edges) % 2 == 0 and edges[len(edges) // 2 - 1] < 0 < edges[len(edges) // 2]  # a band around 0
    rows = df[df.speed_rpm == 3000.0]
    reach = max(np.nanmax(np.abs(rows[f"dV_{m}"])) for m in CRITERIA)
    assert edges[-1] >= reach and edges[-2] < reach
    (bar,) = [a for a in fig.axes if a.get_label() == "<colorbar>"]
    np.testing.assert_allclose(bar.get_yticks(), edges)


def test_labels_are_display_names_with_units_and_values_are_rounded():
    task = task_named(tasks_of(designs()), "map_c_t-speed_rpm_at_k_t-77.png")
    fig = figure(task)
    ax = fig.axes[0]
    assert ax.get_xlabel() == "damping c_t [N m s/rad]" and ax.get_ylabel() == "engine speed [rpm]"
    assert ax.get_title().startswith("severity at the skirt top")
    title = fig._suptitle.get_text()
    assert "cubic stiffness k_t = 77 N m/rad³ (nearest to 65)" in title
    text = all_text(fig)
    for raw in ("speed_rpm", "severity_top", "mass_ratio", "N m/rad^3", "76.6667"):
        assert raw not in text, raw


def test_the_last_panel_shows_the_baselines_level_that_the_percentages_are_of():
    """At one speed the baseline is one number: written as value ± se; along speed it
    changes, and the panel draws it against speed."""
    df = designs()
    tasks = tasks_of(df)
    at_one = figure(task_named(tasks, "map_k_t-c_t_at_speed_rpm-3000.png"))
    panel = at_one.axes[len(CRITERIA)]
    assert panel.get_visible() and "2-DOF baseline: severity at the skirt top" in panel.get_title()
    want = value_se(1000.0, 30.0 / np.sqrt(10))
    assert any(want in t.get_text() and "m/s²" in t.get_text() for t in panel.texts), want
    along = figure(task_named(tasks, "map_k_t-speed_rpm_at_c_t-0.01.png")).axes[len(CRITERIA)]
    (bars,) = along.containers
    x, y = bars.lines[0].get_data()
    np.testing.assert_allclose(x, SPEEDS)
    np.testing.assert_allclose(y, [1000.0 + (s - 3000.0) / 5.0 for s in SPEEDS])


def test_a_logarithmic_axis_gets_geometric_cells():
    axes = [AXES[0], {"name": "absorber.mass_ratio", "column": "mass_ratio", "kind": "absorber", "sampled": False}]
    rows = []
    for s in SPEEDS:
        for mu in (1e-3, 1e-2, 0.125):
            rows.append({"speed_rpm": s, "mass_ratio": mu})
    df = pd.DataFrame(rows).assign(status="ok", base_status="ok")
    for m in CRITERIA:
        df[f"dV_{m}"], df[f"dV_{m}_se"], df[f"dV_{m}_significant"] = 5.0, 1.0, True
    (task,) = tasks_of(df, config(maps=[["mass_ratio", "speed_rpm"]]), axes)
    ax = figure(task).axes[0]
    assert ax.get_xscale() == "log"
    edges = next(c for c in ax.collections if isinstance(c, QuadMesh)).get_coordinates()[0, :, 0]
    np.testing.assert_allclose(edges[1:3], [np.sqrt(1e-3 * 1e-2), np.sqrt(1e-2 * 0.125)])
    assert [t.get_text() for t in ax.get_xticklabels()] == ["0.001", "0.01", "0.125"]


def test_a_sweep_of_one_axis_is_a_line_with_error_bars_of_two_se(tmp_path):
    df = designs(speeds=[3500.0], c_t=[0.01])
    drawn = draw_sweep_maps(df, config(), AXES[1:2], UNITS, tmp_path)
    assert [p.name for p in drawn.paths] == ["line_k_t.png"]
    assert_png_drawn(drawn.paths[0])
    (task,) = tasks_of(df, axes=AXES[1:2])
    ax = figure(task).axes[0]
    (bars,) = [c for c in ax.containers if isinstance(c, ErrorbarContainer)]
    ok = df[df["dV_severity_top"].notna()].sort_values("k_t")
    segments = bars.lines[2][0].get_segments()
    np.testing.assert_allclose([s[1, 1] - s[0, 1] for s in segments], 4.0 * ok["dV_severity_top_se"])
    np.testing.assert_allclose([s[0, 0] for s in segments], ok["k_t"])


@pytest.mark.filterwarnings("error")
def test_a_single_value_along_an_axis_is_a_line(tmp_path):
    drawn = draw_sweep_maps(designs(speeds=[3500.0]), config(), AXES, UNITS, tmp_path)
    assert len(drawn.paths) == 3
    for path in drawn.paths:
        assert_png_drawn(path)


@pytest.mark.filterwarnings("error")
def test_a_sampled_axis_is_drawn_as_one_point_per_design(tmp_path):
    df = designs(sampled_k_t=6)
    tasks = tasks_of(df, axes=SAMPLED_AXES)
    assert len(tasks) == 4  # k_t x c_t at each speed, k_t x speed at c_t = 0.01
    task = task_named(tasks, "map_k_t-c_t_at_speed_rpm-3000.png")
    fig = figure(task)
    assert not fig.findobj(ContourSet)
    points = [c for c in fig.axes[0].collections if isinstance(c, PathCollection)]
    drawn = np.concatenate([p.get_offsets() for p in points])
    rows = df[(df.speed_rpm == 3000.0) & df.dV_severity_top.notna()]
    assert sorted(map(tuple, drawn)) == sorted(zip(rows.k_t, rows.c_t, strict=True))
    for path in draw_sweep_maps(df, config(), SAMPLED_AXES, UNITS, tmp_path).paths:
        assert_png_drawn(path)


def test_not_significant_cells_are_hatched_one_by_one():
    df = designs()
    fig = figure(task_named(tasks_of(df), "map_k_t-c_t_at_speed_rpm-3000.png"))
    (hatched,) = [c for c in fig.axes[0].collections if isinstance(c, PatchCollection)]
    rows = df[df.speed_rpm == 3000.0]
    not_sig = rows["dV_severity_top"].notna() & ~rows["dV_severity_top_significant"].astype("boolean").fillna(False)
    assert len(hatched.get_paths()) == int(not_sig.sum()) > 0


def test_a_sweep_that_draws_nothing_says_why(tmp_path):
    three = [dict(a, sampled=True) for a in AXES[1:]] + [
        {"name": "absorber.mass_ratio", "column": "mass_ratio", "kind": "absorber", "sampled": True}
    ]
    df = designs().assign(mass_ratio=0.1)
    drawn = draw_sweep_maps(df, config(), three, UNITS, tmp_path)
    assert drawn.paths == [] and "no maps" in drawn.reason and "c_t, k_t, mass_ratio" in drawn.reason
    no_absorber = designs()[["design_id", "op_id", "speed_rpm", "k_t", "c_t", "status"]]
    drawn = draw_sweep_maps(no_absorber, config(), AXES, UNITS, tmp_path)
    assert drawn.paths == [] and "without the absorber" in drawn.reason
    assert not list(tmp_path.iterdir())


def write_dataset(folder, df, cfg, parts: int = 2, axes=AXES, units=UNITS):
    """``df`` as a finished sweep's designs/ dataset in ``parts`` Parquet files, with the
    config and axes in its metadata (tests/test_best.py too)."""
    for part, rows in enumerate(np.array_split(np.arange(len(df)), parts)):
        write_frame(
            df.iloc[rows],
            folder / "designs" / f"part-{part:06d}-0.parquet",
            metadata={"config": cfg, "axes": axes},
            units=units,
        )


def test_draw_from_folder_reads_the_dataset_its_metadata_and_statuses(tmp_path, monkeypatch):
    df = designs()
    df.loc[df.index[0], "status"] = "unsettled"
    df.loc[df.index[0], [f"dV_{m}" for m in CRITERIA]] = np.nan
    write_dataset(tmp_path, df, config(maps=[["k_t", "c_t"]]))
    seen = []
    real = plots_sweep.figure
    monkeypatch.setattr(plots_sweep, "figure", lambda task: seen.append(task) or real(task))
    drawn = draw_from_folder(tmp_path)
    assert [p.parent for p in drawn.paths] == [tmp_path / "plots"] * 3
    for path in drawn.paths:
        assert_png_drawn(path)
    statuses = set(pd.concat([t.rows["status"] for t in seen]).astype(str))
    assert statuses == {"ok", "diverged", "unsettled"}
    assert {"base_status", "base_severity_top", "base_cycles"} <= set(seen[0].rows.columns)


def test_draw_from_folder_draws_any_pair_and_slice_asked_for(tmp_path):
    write_dataset(tmp_path, designs(), config())
    drawn = draw_from_folder(tmp_path, maps=[("c_t", "k_t")], slices={"speed_rpm": 4100.0}, metrics=["energy"])
    assert [p.name for p in drawn.paths] == ["map_c_t-k_t_at_speed_rpm-4000.png"]
    assert_png_drawn(drawn.paths[0])
    with pytest.raises(QueryError) as e:
        draw_from_folder(tmp_path, maps=[("c_t", "k_t")], slices={"speed_rpm": 5000.0})
    message = str(e.value)
    assert "\n" not in message and "speed_rpm = 5000" in message and "3000 to 4000 rpm" in message
    with pytest.raises(ConfigError, match="'zz' is not a swept axis"):
        draw_from_folder(tmp_path, maps=[("c_t", "zz")])


def test_draw_from_folder_refuses_a_missing_folder_in_one_line(tmp_path):
    with pytest.raises(Exception) as e:
        draw_from_folder(tmp_path / "nothing")
    assert "does not exist" in str(e.value) and "\n" not in str(e.value)


def test_a_large_grid_is_an_image_of_its_cells_with_faded_not_significant_ones():
    """Beyond MAX_HATCHED_CELLS cells (here 60 x 60) a grid is drawn as one image, one
    pixel of data a design, still nothing interpolated: each cell in the colour of its
    own design's ΔV on the figure's scale, a failed design's cell in its category's
    fill, a not-significant design under a white veil instead of a hatch a cell (which
    took minutes on large grids), no marker a cell, and the legend says so."""
    from matplotlib.colors import to_rgba

    from pistonnes.plots.map_panels import CMAP, FADE, FILL, MAX_HATCHED_CELLS, NOT_SIGNIFICANT_FADED, norm

    k_t, c_t = np.linspace(10.0, 110.0, 60), np.linspace(0.0, 0.045, 60)
    assert len(k_t) * len(c_t) > MAX_HATCHED_CELLS
    df = designs(speeds=[3500.0], k_t=k_t, c_t=c_t)
    for m in CRITERIA:
        df[f"dV_{m}_significant"] = pd.array(df[f"dV_{m}"].abs() > 3.0 * df[f"dV_{m}_se"], dtype="boolean")
    fig = figure(task_named(tasks_of(df), "map_k_t-c_t_at_speed_rpm-3500.png"))
    ax = fig.axes[0]
    (image,) = ax.images
    rgba = np.asarray(image.get_array())
    assert rgba.shape == (len(c_t), len(k_t), 4) and image.origin == "lower"
    np.testing.assert_allclose(
        image.get_extent(), [k_t[0] - 50 / 59, k_t[-1] + 50 / 59, -0.045 / 118, 0.045 * 119 / 118]
    )
    (bar,) = [a for a in fig.axes if a.get_label() == "<colorbar>"]
    scale = norm(bar.get_yticks())  # the figure's scale: its band edges are the bar's ticks
    pivot = lambda column: df.pivot(index="c_t", columns="k_t", values=column).sort_index().sort_index(axis=1)  # noqa: E731
    dv = pivot("dV_severity_top").to_numpy(dtype=float)
    significant = pivot("dV_severity_top_significant").fillna(True).to_numpy(dtype=bool)
    failed = pivot("status").to_numpy() != "ok"
    assert failed.sum() == int((df["status"] != "ok").sum()) > 0
    has = np.isfinite(dv)
    want = np.zeros((*dv.shape, 4))
    want[has] = CMAP(scale(dv[has]))
    want[failed] = to_rgba(FILL[FAILED])
    veil = has & ~significant
    assert veil.any() and (has & significant).any()
    want[veil, :3] = want[veil, :3] * (1 - FADE[3]) + np.asarray(FADE[:3]) * FADE[3]
    np.testing.assert_array_equal(has | failed, rgba[..., 3] == 255)  # a design a cell, no cell without one
    np.testing.assert_allclose(rgba / 255.0, want, atol=1.5 / 255)  # colours as bytes: a byte's rounding
    assert not [c for c in ax.collections if isinstance(c, PatchCollection)] and not ax.lines
    assert NOT_SIGNIFICANT_FADED in [t.get_text() for t in fig.legends[0].get_texts()]


def test_whether_the_baseline_varies_along_an_axis_is_decided_as_group_by_group():
    """The baseline panel's choice (text, line or cells) rests on whether the baseline
    takes two values or more (NaN, a failed baseline, one of them) at some value of the
    other axis: the vectorised test agrees with asking each group, on random slices."""
    from pistonnes.plots.map_figure import _varies

    rng = np.random.default_rng(5)
    for trial in range(200):
        n = int(rng.integers(1, 40))
        rows = pd.DataFrame(
            {
                "held": rng.choice([3000.0, 3500.0, 4000.0][: int(rng.integers(1, 4))], n),
                "base": rng.choice([1.0, 2.0, np.nan][: int(rng.integers(1, 4))], n),
            }
        )
        want = any(g.nunique(dropna=False) > 1 for _, g in rows.groupby("held")["base"])
        assert _varies(rows, "base", "held") == want, (trial, rows)
        assert _varies(rows, "base", None) == (rows["base"].nunique(dropna=False) > 1), (trial, rows)


# --- NES capture ----------------------------------------------------------------------


def test_a_capture_panel_maps_each_design_s_capture_probability_in_its_own_cell():
    """With the dataset's capture_probability (the share of 4 starts locked at the
    window's end), each grid figure has a last panel of it over the same cells: each
    design's own value, on a 0-1 scale of one band per share (0, 1/4, ..., 1); nothing
    hatched (a count of starts has no se), a design that failed by itself masked (a
    diverged one has no value, one that left the bore keeps one that is not shown)."""
    df = with_capture(designs())
    at = df[df.speed_rpm == 3000.0].index
    df.loc[at[3], "status"] = "outside_bore"
    df.loc[at[4], "base_status"] = "unsettled"  # the baseline's status does not matter here
    fig = figure(task_named(tasks_of(df), "map_k_t-c_t_at_speed_rpm-3000.png"))
    (ax,) = capture_axes(fig)
    assert "share of 4 starts" in ax.get_title()
    assert ax is fig.axes[len(CRITERIA) + 1], "after the criteria and the baseline's panel"
    values, fills = [c for c in ax.collections if isinstance(c, QuadMesh)]
    rows = df.loc[at]
    shown_p = rows["capture_probability"].where(rows["status"].isin(["ok", "unsettled"]))
    want = rows.assign(p=shown_p).pivot(index="c_t", columns="k_t", values="p").sort_index().sort_index(axis=1)
    z = values.get_array()
    np.testing.assert_array_equal(np.ma.getmaskarray(z), want.isna().to_numpy())
    np.testing.assert_allclose(z.compressed(), want.to_numpy()[want.notna().to_numpy()])
    assert np.ma.getmaskarray(z).sum() == (rows["status"] != "ok").sum() > 0
    assert fills.get_array().count() == np.ma.getmaskarray(z).sum(), "each masked design in the failed fill"
    np.testing.assert_allclose(values.norm.boundaries, (np.arange(6) - 0.5) / 4)
    assert not [c for c in ax.collections if isinstance(c, PatchCollection)], "nothing hatched"
    bars = [a for a in fig.axes if a.get_label() == "<colorbar>"]
    assert len(bars) == 2
    np.testing.assert_allclose(bars[1].get_xticks(), [0.0, 0.25, 0.5, 0.75, 1.0])
    assert "NES capture" in fig.legends[0].get_title().get_text()
    assert ax.get_xlabel() == "cubic stiffness k_t [N m/rad³]"


def test_one_start_maps_locked_or_not_and_no_capture_column_draws_no_capture_panel():
    """[solver] replicates = 1: the capture probability is 0 or 1 from the one run, two
    bands named as such; a dataset without the column (written before it existed, or
    all null) draws the figure as before, without the panel."""
    df = with_capture(designs(), starts=1)
    fig = figure(task_named(tasks_of(df), "map_k_t-c_t_at_speed_rpm-3500.png"))
    (ax,) = capture_axes(fig)
    assert "one start" in ax.get_title()
    bar = [a for a in fig.axes if a.get_label() == "<colorbar>"][1]
    assert [t.get_text() for t in bar.get_xticklabels()] == ["0: not locked", "1: locked"]
    for rows in (designs(), df.assign(capture_probability=np.nan)):
        fig = figure(task_named(tasks_of(rows), "map_k_t-c_t_at_speed_rpm-3500.png"))
        assert not capture_axes(fig) and len(fig.axes) == len(CRITERIA) + 2  # the panels and one colour bar
        assert "NES capture" not in fig.legends[0].get_title().get_text()


def test_a_line_map_draws_the_capture_probability_along_its_axis():
    df = with_capture(designs(speeds=[3500.0], c_t=[0.01], k_t=list(np.linspace(10.0, 110.0, 11))), starts=8)
    (task,) = tasks_of(df, axes=AXES[1:2])
    (ax,) = capture_axes(figure(task))
    ok = df["status"] == "ok"
    (line,) = [line for line in ax.lines if line.get_marker() == "o"]
    np.testing.assert_allclose(line.get_xdata(), df.loc[ok, "k_t"])
    np.testing.assert_allclose(line.get_ydata(), df.loc[ok, "capture_probability"])
    assert ax.get_ylim() == (-0.05, 1.05) and not ax.containers, "no error bars"


def test_a_large_grid_paints_the_capture_cells_in_one_image_on_their_own_scale():
    from matplotlib.colors import to_rgba

    from pistonnes.plots.map_panels import CAPTURE_CMAP, FILL, capture_scale

    k_t, c_t = np.linspace(10.0, 110.0, 30), np.linspace(0.0, 0.045, 30)
    df = with_capture(designs(speeds=[3500.0], k_t=k_t, c_t=c_t), starts=3)
    (ax,) = capture_axes(figure(task_named(tasks_of(df), "map_k_t-c_t_at_speed_rpm-3500.png")))
    (image,) = ax.images
    rgba = np.asarray(image.get_array()) / 255.0
    p = df.pivot(index="c_t", columns="k_t", values="capture_probability").sort_index().sort_index(axis=1).to_numpy()
    scale, _ = capture_scale(3)
    has = np.isfinite(p)
    np.testing.assert_allclose(rgba[has], CAPTURE_CMAP(scale(p[has])), atol=1.5 / 255)
    np.testing.assert_allclose(rgba[~has], np.tile(to_rgba(FILL[FAILED]), ((~has).sum(), 1)), atol=1.5 / 255)


def test_draw_from_folder_maps_the_dataset_s_capture_probability(tmp_path, monkeypatch):
    """The maps read capture_probability and replicates from the dataset with the rest,
    and the capture panel's cells are that column's values."""
    df = with_capture(designs())
    write_dataset(tmp_path, df, config(maps=[["k_t", "c_t"]]))
    seen = []
    real = plots_sweep.figure
    monkeypatch.setattr(plots_sweep, "figure", lambda task: seen.append(real(task)) or seen[-1])
    drawn = draw_from_folder(tmp_path)
    assert len(drawn.paths) == len(SPEEDS)
    for fig, speed in zip(seen, SPEEDS, strict=True):
        (ax,) = capture_axes(fig)
        z = next(c for c in ax.collections if isinstance(c, QuadMesh)).get_array()
        rows = df[df.speed_rpm == speed]
        want = rows.pivot(index="c_t", columns="k_t", values="capture_probability").sort_index().sort_index(axis=1)
        np.testing.assert_allclose(z.compressed(), want.to_numpy()[want.notna().to_numpy()])


def drawn_tick_labels(fig):
    """Per axis of every visible panel (colour bars included) of ``fig`` rendered as
    save_figure renders it (laid out, Agg at the figure's dpi): the tick labels shown
    and their boxes on the canvas [px]."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from pistonnes.plots.map_figure import laid_out

    FigureCanvasAgg(laid_out(fig)).draw()
    renderer = fig.canvas.get_renderer()
    out = []
    for ax in (a for a in fig.axes if a.get_visible()):
        for axis in (ax.xaxis, ax.yaxis):
            labels = [t for t in axis.get_ticklabels() if t.get_visible() and t.get_text()]
            out.append((ax, axis, [(t.get_text(), t.get_window_extent(renderer)) for t in labels]))
    return out


def test_tick_labels_of_an_axis_never_overlap_on_the_drawn_figure():
    """The default sweep's c_t axis (ten values, 0 to 0.045 N m s/rad) across a panel
    of a five-criteria figure: its labels, as Agg draws them, do not run into each
    other (no two boxes of one axis overlap), the first grid value is labelled and
    every label shown is a grid value's rounded text (issue 29 item 7)."""
    c_t = list(np.arange(10) * 0.005)
    df = with_capture(designs(speeds=list(np.arange(3000.0, 4201.0, 200.0)), k_t=[40.0, 100.0], c_t=c_t))
    fig = figure(task_named(tasks_of(df), "map_c_t-speed_rpm_at_k_t-40.png"))
    checked = 0
    for ax, axis, labels in drawn_tick_labels(fig):
        for (a, box_a), (b, box_b) in zip(labels, labels[1:], strict=False):
            assert not box_a.overlaps(box_b), f"{ax.get_title()!r} {axis.axis_name}: {a!r} runs into {b!r}"
        if axis is ax.xaxis and ax.get_xlabel().startswith("damping c_t"):
            texts = [t for t, _ in labels]
            assert texts[0] == "0" and set(texts) <= {"0", *(f"{v:.3f}".rstrip("0") for v in c_t[1:])}, texts
            checked += 1
    assert checked >= 5, "every ΔV and capture panel has the c_t axis"


def test_a_figure_whose_panels_share_one_colour_scale_says_so():
    """The ΔV panels of a map figure are painted on one colour scale (the figure's), and
    the figure says it in words beside that scale: "one colour scale for all 5 ΔV
    panels" on the colour bar of a figure of the five criteria; a figure of one
    criterion has no other panel to share it with and claims nothing (issue 29 item 7)."""
    df = designs()
    tasks = tasks_of(df)
    fig = figure(task_named(tasks, "map_k_t-c_t_at_speed_rpm-3000.png"))
    assert len({id(m.norm) for m in value_meshes(fig, len(CRITERIA))}) == 1  # shared, as the figure says
    (bar,) = [a for a in fig.axes if a.get_label() == "<colorbar>" and a.get_ylabel().startswith("ΔV")]
    assert f"one colour scale for all {len(CRITERIA)} ΔV panels" in bar.get_ylabel()
    assert "one colour scale" in all_text(fig)
    (alone,) = tasks_of(df, config(metrics=["energy"], maps=[["k_t", "c_t"]]), slices=None)[:1]
    assert "one colour scale" not in all_text(figure(alone))
