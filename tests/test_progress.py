"""The progress of a sweep: it counts designs, names its phases, carries an estimate of
the time left from the first report, prints plain lines every few seconds off a
terminal, shows the maps being drawn; the summary's designs/s leaves the drawing out."""

import io
import time

import pytest

import pistonnes
from pistonnes.cli.progress import Progress
from pistonnes.sweep.progress import ProgressClock, SweepProgress, Work

TINY = {
    "solver": {"warmup_cycles": 1, "max_warmup_cycles": 1, "eval_cycles": 2},
    "sweep": {"speed_rpm": [3000.0, 4000.0], "k_t": [20.0, 65.0, 110.0], "c_t": [0.0, 0.02]},
}
COMMON = dict(designs_total=12, chunks_total=3, baselines_total=2, status_counts={})


class FakeClock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def shown(display: Progress, stream: io.StringIO, *reports) -> list[str]:
    for p in reports:
        display(p)
    return stream.getvalue().splitlines()


def test_off_a_terminal_the_display_prints_a_plain_line_per_phase_and_every_few_seconds():
    stream, now = io.StringIO(), FakeClock()
    display = Progress(stream=stream, tty=False, now=now, timer=False)
    first = SweepProgress("baselines", 0, chunks_done=0, baselines_done=0, elapsed_s=1.0, eta_s=40.0, **COMMON)
    lines = shown(display, stream, first)
    assert lines == [
        "pistonnes sweep: baselines: 0/12 designs (0 %), baselines 0/2, 0:00:01 elapsed, ETA ~0:00:40 (estimate)"
    ]
    now.t += 2.0
    display.tick()  # not due yet: 5 s between lines
    assert len(stream.getvalue().splitlines()) == 1
    now.t += 3.0
    display.tick()  # due: the clock has moved on without a report
    assert stream.getvalue().splitlines()[-1] == (
        "pistonnes sweep: baselines: 0/12 designs (0 %), baselines 0/2, 0:00:06 elapsed, ETA ~0:00:35 (estimate)"
    )
    designs = SweepProgress(
        "designs", 4, chunks_done=1, baselines_done=2, elapsed_s=8.0, eta_s=20.0, eta_measured=True,
        rate_designs_s=2.0, **COMMON,
    )  # fmt: skip
    display(designs)  # a new phase: at once
    assert stream.getvalue().splitlines()[-1] == (
        "pistonnes sweep: designs: 4/12 designs (33 %), 2 designs/s, 0:00:08 elapsed, ETA 0:00:20"
    )
    display.stopping()  # off a terminal: said in the next line due, not at once
    assert len(stream.getvalue().splitlines()) == 3
    now.t += 6.0
    display.tick()
    assert (
        stream.getvalue()
        .splitlines()[-1]
        .endswith("stopping: the chunks in flight finish first (a second signal stops at once)")
    )
    display(SweepProgress("maps", 12, chunks_done=3, baselines_done=2, elapsed_s=20.0, eta_s=None, **COMMON))
    assert (
        stream.getvalue()
        .splitlines()[-1]
        .endswith("stopping: the figures being drawn finish first (a second signal stops at once)")
    ), "while the maps are drawn there are no chunks in flight"
    display.close()
    assert len(stream.getvalue().splitlines()) == 5, "close adds nothing off a terminal"


def test_the_plain_lines_thin_out_to_a_tenth_of_the_time_elapsed():
    stream, now = io.StringIO(), FakeClock()
    display = Progress(stream=stream, tty=False, now=now, timer=False)
    display(SweepProgress("designs", 0, chunks_done=0, baselines_done=2, elapsed_s=3600.0, eta_s=None, **COMMON))
    now.t += 300.0
    display.tick()
    assert len(stream.getvalue().splitlines()) == 1, "an hour in: not within 5 minutes"
    now.t += 110.0  # 410 s on: a tenth of the 4010 s elapsed
    display.tick()
    assert len(stream.getvalue().splitlines()) == 2


def test_on_a_terminal_the_bar_and_percent_count_designs_and_the_maps_phase_counts_figures(monkeypatch):
    monkeypatch.setenv("COLUMNS", "120")
    stream, now = io.StringIO(), FakeClock()
    display = Progress(stream=stream, tty=True, now=now, timer=False)
    display(SweepProgress("baselines", 0, chunks_done=0, baselines_done=1, elapsed_s=2.0, eta_s=30.0, **COMMON))
    now.t += 1.0
    display(
        SweepProgress(
            "designs", 9, chunks_done=2, baselines_done=2, elapsed_s=65.0, eta_s=30.4, eta_measured=True, **COMMON
        )
    )
    now.t += 1.0
    display(SweepProgress("maps", 12, chunks_done=3, baselines_done=2, elapsed_s=90.0, eta_s=None, **COMMON))
    now.t += 1.0
    display.figures(2, 5)
    display.close()
    frames = [f.removesuffix("\033[K") for f in stream.getvalue().strip("\n").split("\r") if f]
    assert frames[0].startswith("baselines [" + "-" * 20 + "] 0 %  0/12 designs  baselines 1/2  0:00:02  ETA ~0:00:30")
    assert frames[1].startswith("designs   [" + "#" * 15 + "-" * 5 + "] 75 %  9/12 designs  0:01:05  ETA 0:00:30")
    assert frames[2].startswith("maps      [" + "#" * 20 + "] 100 %  12/12 designs  maps  0:01:30")
    assert frames[3].startswith("maps      [" + "#" * 20 + "] 100 %  12/12 designs  maps 2/5  0:01:31")
    assert "ETA" not in frames[3] and stream.getvalue().endswith("\n")


def test_quiet_shows_nothing():
    stream = io.StringIO()
    display = Progress(stream=stream, enabled=False, timer=False)
    display(SweepProgress("designs", 4, chunks_done=1, baselines_done=2, elapsed_s=8.0, eta_s=20.0, **COMMON))
    display.figures(1, 2)
    display.close()
    assert stream.getvalue() == ""


def test_the_clock_estimates_the_time_left_from_the_start_and_measures_after_a_chunk_per_worker(monkeypatch):
    """Before any chunk the estimate is the nominal work over the nominal rate; once every
    worker has finished a chunk it is this run's measured rate, which moves the
    estimate to what the chunks took."""
    t = [0.0]
    monkeypatch.setattr(time, "perf_counter", lambda: t[0])
    work = Work(per_design=1e9, per_baseline=5e8, designs_total=10e9, baselines_total=1e9)
    clock = ProgressClock(10, 5, 2, work, nominal_steps_s=1e9, workers=2, t0=0.0)
    first = clock("baselines", 0, 0, 0, {})
    assert first.eta_s == pytest.approx(11.0) and not first.eta_measured and first.fraction == 0.0
    clock.start_work(0, False)
    t[0] = 4.0
    clock.chunk_done(1e9)  # the baselines, one chunk: one worker's
    assert not clock("baselines", 0, 0, 2, {}).eta_measured
    clock.start_designs()
    t[0] = 24.0
    clock.chunk_done(2e9, designs=2)  # a second chunk: every worker has finished one
    p = clock("designs", 2, 1, 2, {})
    # 3e9 done in 24 s: 8e9 left take 64 s (the nominal 1e9/s said 8 s)
    assert p.eta_measured and p.eta_s == pytest.approx(64.0)
    assert p.fraction == pytest.approx(0.2) and p.rate_designs_s == pytest.approx(2 / 20.0)
    t[0] = 30.0
    assert clock("maps", 10, 5, 2, {}).eta_s is None


def test_a_resumed_sweep_counts_only_the_work_left(monkeypatch):
    t = [0.0]
    monkeypatch.setattr(time, "perf_counter", lambda: t[0])
    work = Work(per_design=1e9, per_baseline=5e8, designs_total=10e9, baselines_total=1e9)
    clock = ProgressClock(10, 5, 2, work, nominal_steps_s=1e9, workers=1, t0=0.0)
    clock.start_work(6, True)  # 6 of 10 designs and the baselines done before
    p = clock("designs", 6, 3, 2, {})
    assert p.eta_s == pytest.approx(4.0) and p.fraction == pytest.approx(0.6)


def test_a_sweep_reports_an_estimate_from_its_first_report_and_its_rate_leaves_the_maps_out(tmp_path):
    seen = []
    drawn = []

    def draw(folder):
        time.sleep(0.5)  # drawing takes its time: not in the designs' rate
        drawn.append(folder)

    result = pistonnes.run_sweep(
        TINY, tmp_path / "out", device="cpu", chunk_size=4, workers=1, progress=seen.append, draw_plots=draw
    )
    assert seen[0].phase == "baselines" and seen[0].eta_s is not None and not seen[0].eta_measured
    assert [p.phase for p in seen][-2:] == ["maps", "maps"] and drawn
    assert all(p.eta_s is not None for p in seen if p.phase != "maps")
    assert seen[-1].designs_done == 12 and seen[-1].fraction == 1.0
    assert result.designs_run == 12 and result.plots_s >= 0.5
    assert 0 < result.work_s and result.work_s + result.plots_s + result.compile_s <= result.wall_s
    designs = [p for p in seen if p.phase == "designs"]
    assert designs[-1].rate_designs_s is not None
    assert seen[-1].rate_designs_s == designs[-1].rate_designs_s, "the rate stops at the last design chunk"


def test_no_plots_skips_the_maps_phase_and_the_summary_says_how_to_draw_them(tmp_path, capsys):
    from pistonnes.cli.main import main

    cfg = tmp_path / "tiny.toml"
    cfg.write_text(
        "[solver]\nwarmup_cycles = 1\nmax_warmup_cycles = 1\neval_cycles = 2\n"
        "[sweep]\nspeed_rpm = [3000.0, 4000.0]\nk_t = [20.0, 65.0, 110.0]\nc_t = [0.0, 0.02]\n"
    )
    out = tmp_path / "out"
    assert main(["sweep", str(cfg), "--out", str(out), "--device", "cpu", "--workers", "1", "--no-plots"]) == 0
    printed = capsys.readouterr()
    assert not (out / "plots").exists()
    assert f"  plots:   not drawn (--no-plots); draw them with: pistonnes plot {out}" in printed.out
    speed = next(ln for ln in printed.out.splitlines() if ln.startswith("  speed:"))
    assert "12 designs integrated and written in" in speed and "maps 0.0 s" in speed
    phases = [ln.split(":")[1].strip() for ln in printed.err.splitlines() if ln.startswith("pistonnes sweep: ")]
    assert phases[0] == "baselines" and "designs" in phases and "maps" not in phases
    assert main(["sweep", str(cfg), "--out", str(out), "--device", "cpu", "--no-plots"]) == 0
    assert "plots not redrawn (--no-plots)" in capsys.readouterr().out and not (out / "plots").exists()


def test_before_a_rate_is_measured_an_estimate_that_has_run_out_reads_unknown_not_0_00_00(monkeypatch):
    """The nominal estimate of a small sweep rounds to nothing, and any nominal estimate
    runs out while a first chunk outlasts it; with no rate measured the time left is then
    unknown ("ETA --:--"), not 0:00:00 (which jumped to the measured 0:00:20 once the
    first chunk was in). A measured estimate still counts down to 0:00:00."""
    stream, now = io.StringIO(), FakeClock()
    display = Progress(stream=stream, tty=False, now=now, timer=False)
    display(SweepProgress("baselines", 0, chunks_done=0, baselines_done=0, elapsed_s=0.1, eta_s=0.2, **COMMON))
    assert stream.getvalue().splitlines()[-1].endswith(", ETA --:-- (not yet known)")
    display(SweepProgress("designs", 0, chunks_done=0, baselines_done=2, elapsed_s=1.0, eta_s=8.0, **COMMON))
    assert stream.getvalue().splitlines()[-1].endswith(", ETA ~0:00:08 (estimate)")
    now.t += 9.0  # no chunk in yet: the nominal 8 s have run out
    display.tick()
    assert stream.getvalue().splitlines()[-1].endswith(", 0:00:10 elapsed, ETA --:-- (not yet known)")
    display(
        SweepProgress(
            "designs", 12, chunks_done=3, baselines_done=2, elapsed_s=10.0, eta_s=0.2, eta_measured=True, **COMMON
        )
    )
    assert stream.getvalue().splitlines()[-1].endswith(", ETA 0:00:00")
    monkeypatch.setenv("COLUMNS", "120")
    tty = io.StringIO()
    on_terminal = Progress(stream=tty, tty=True, now=now, timer=False)
    on_terminal(SweepProgress("baselines", 0, chunks_done=0, baselines_done=0, elapsed_s=0.1, eta_s=0.2, **COMMON))
    assert "ETA --:--" in tty.getvalue() and "ETA ~0:00:00" not in tty.getvalue()


@pytest.mark.parametrize("columns", [24, 40, 60, 80, 100, 160])
def test_on_a_terminal_the_line_fits_its_width_and_keeps_the_phase_the_percent_and_stopping(monkeypatch, columns):
    """The redrawn line is at most one character short of the terminal's width (a full
    one would wrap); what gives way first is the rate, the long form of "stopping", the
    bar, the clocks and counts: the phase, the percent done and "stopping" stay (an
    80-column terminal used to cut "stopping" off the end)."""
    monkeypatch.setenv("COLUMNS", str(columns))
    stream, now = io.StringIO(), FakeClock()
    display = Progress(stream=stream, tty=True, now=now, timer=False)
    report = SweepProgress(
        "designs", 9, chunks_done=2, baselines_done=2, elapsed_s=65.0, eta_s=30.4, eta_measured=True,
        rate_designs_s=12345.0, **COMMON,
    )  # fmt: skip
    display(report)
    display.stopping()
    frames = [f.removesuffix("\033[K") for f in stream.getvalue().split("\r") if f]
    assert len(frames) == 2 and all(len(f) <= columns - 1 for f in frames), [len(f) for f in frames]
    running, stopping = frames
    assert "75 %" in running and "75 %" in stopping and "stopping" in stopping
    assert columns <= 30 or stopping.startswith("designs"), "the phase goes only on the narrowest terminals"
    if columns >= 80:
        assert "ETA 0:00:30" in running and "9/12 designs" in stopping and "(again: at once)" in stopping
    if columns >= 160:
        assert stopping.endswith("12,345 designs/s  0:01:05  stopping after the chunks in flight (again: at once)")
