"""The words of ``pistonnes sweep``: its summary, and the line an interrupted sweep ends
with (what was kept, and the exact command that continues it). Imports nothing heavy: a
signal may have cut an import of numpy short when these lines are needed."""

from __future__ import annotations

import json
import shlex
from pathlib import Path


def stopped_text(out: Path, args) -> str:
    """What an interrupted sweep left in ``out`` and how to go on, from its manifest."""
    if out is None:
        return "the sweep had not begun; nothing written"
    try:  # the JSON alone: a signal may have cut an import of numpy short (io.dataset's MANIFEST)
        manifest = json.loads((out / "manifest.json").read_text())
    except (OSError, ValueError):
        manifest = None
    if manifest is None:
        return f"the sweep had not begun; nothing kept in {out}"
    if manifest.get("complete"):
        return f"the dataset in {out} is complete; draw its maps with: {shlex.join(['pistonnes', 'plot', str(out)])}"
    done, total = len(manifest.get("chunks", {})), manifest.get("n_chunks", "?")
    return f"{done} of {total} chunks kept in {out}; continue with: {continue_command(out, args)}"


def continue_command(out: Path, args) -> str:
    """The command that resumes this sweep: the same config path and every option given
    (the sweep parser's, whatever they are), --out and --resume."""
    words = ["pistonnes", "sweep"] + ([args.config] if args.config else []) + ["--out", str(out)]
    for action in args.parser._actions:  # argparse keeps a parser's options there
        if not action.option_strings or action.dest in ("help", "out", "resume"):
            continue
        value = getattr(args, action.dest, None)
        if value is None or value == action.default:
            continue
        flag = max(action.option_strings, key=len)
        if action.nargs == 0:
            words.append(flag)
        else:
            for v in value if isinstance(value, list) else [value]:
                words += [flag, str(v)]
    return shlex.join([*words, "--resume"])


def _maps_line(out: Path, drawn, skipped: bool) -> str:
    if skipped:
        return f"  plots:   not drawn (--no-plots); draw them with: {shlex.join(['pistonnes', 'plot', str(out)])}"
    if drawn is not None and not drawn.paths:
        return f"  plots:   none ({drawn.reason})"
    return f"  plots:   {out}/plots/"


def faults_text(faults: dict | None) -> str | None:
    """An executor's faults in words ('1 chunk rerun, 1 actor lost (actor 1 (pid 7 on
    node ab12)), 1 node lost (ab12)'), or None where there were none."""
    if not faults or not any(faults.get(k) for k in ("reruns", "actors_lost", "nodes_lost")):
        return None
    reruns, actors, nodes = (int(faults.get(k, 0)) for k in ("reruns", "actors_lost", "nodes_lost"))
    parts = [f"{reruns} chunk{'s' * (reruns != 1)} rerun after a worker failure"]
    which = ", ".join(faults.get("lost_actors") or [])
    parts.append(f"{actors} actor{'s' * (actors != 1)} lost" + (f" ({which})" if which else ""))
    which = ", ".join(faults.get("lost_nodes") or [])
    parts.append(f"{nodes} node{'s' * (nodes != 1)} lost" + (f" ({which})" if which else ""))
    return ", ".join(parts)


def sweep_summary(r, drawn=None, no_plots: bool = False) -> str:
    counts = ", ".join(f"{v:,} {k}" for k, v in sorted(r.status_counts.items(), key=lambda kv: -kv[1]))
    if r.already_complete:
        if no_plots:
            maps = "plots not redrawn (--no-plots)"
        else:
            maps = f"plots redrawn in {r.out}/plots/" if drawn is None or drawn.paths else f"no plots ({drawn.reason})"
        return f"pistonnes sweep: {r.out}/ already holds this config's complete results ({r.n_designs:,} designs: {counts}); {maps}"
    rate = r.designs_run / r.work_s if r.work_s > 0 else float("nan")
    other = r.wall_s - r.work_s - r.plots_s - r.compile_s
    faults = faults_text(getattr(r, "faults", None))
    lines = [
        f"pistonnes sweep: {r.n_designs:,} design{'s' * (r.n_designs != 1)} at {r.n_ops:,} operating point{'s' * (r.n_ops != 1)} on {r.device} in {r.wall_s:.1f} s",
        f"  speed:   {rate:,.0f} designs/s: {r.designs_run:,} designs integrated and written in {r.work_s:.1f} s (baselines included; kernels {r.integrate_s:.1f} s summed over workers); besides: start-up {max(other, 0.0):.1f} s, kernel compile/load {r.compile_s:.1f} s, maps {r.plots_s:.1f} s",
        f"  status:  {counts}" + (f"; {r.chunks_skipped} chunk(s) already done, resumed" if r.chunks_skipped else ""),
        *([f"  faults:  {faults}; the dataset is as without them"] if faults else []),
        *([f"  kernel tuning: {r.tuning['spec']}"] if r.tuning.get("spec") else []),
        f"  dataset: {r.out}/designs/ (one row per design), {r.out}/baselines.parquet (one row per operating point)",
        _maps_line(r.out, drawn, no_plots),
    ]
    return "\n".join(lines)
