"""The robust-design subcommands of ``pistonnes`` (added by cli/main.py through ``register``):

- ``pistonnes optimize CONFIG --out DIR``: CMA-ES or NSGA-II over scenarios (pistonnes.optimize);
- ``pistonnes analyze sobol DIR --metric NAME``: Sobol indices of a ``mode = "sobol"`` sweep
  (pistonnes.studies.sensitivity);
- ``pistonnes robust-study``: docs/robust_design.md (pistonnes.studies.robust).

Errors are the library's typed ones; cli.main prints them as one line, exit status 2.
"""

from __future__ import annotations

from pathlib import Path


def cmd_optimize(args) -> int:
    from pistonnes.cli.options import check_output_dir, tuning_from_environment
    from pistonnes.optimize.run import run_optimize
    from pistonnes.optimize.spec import load_optimize

    cfg, spec = load_optimize(args.config)
    out = check_output_dir(Path(args.out) if args.out else Path("results") / f"optimize-{Path(args.config).stem}")
    result = run_optimize(
        cfg,
        spec,
        out,
        device=args.device,
        tuning=tuning_from_environment(),
        workers=args.workers,
        log=(lambda *a: None) if args.quiet else print,
    )
    if not args.quiet:
        print(result.summary)
    return 0


def cmd_analyze_sobol(args) -> int:
    from pistonnes.studies.sensitivity import sobol_from_folder, sobol_text

    result = sobol_from_folder(Path(args.dir), args.metric, resamples=args.resamples, seed=args.seed)
    if not args.quiet:
        print(sobol_text(result))
    return 0


def cmd_robust_study(args) -> int:
    from pistonnes.cli.options import check_output_dir
    from pistonnes.studies.robust.report import write_study

    default = Path("results") / ("robust-study-reduced" if args.reduced else "robust-study")
    out = check_output_dir(Path(args.out) if args.out else default)
    work = check_output_dir(Path(args.work) if args.work else out / "work")
    write_study(out, work, device=args.device, reduced=args.reduced, log=(lambda *a: None) if args.quiet else print)
    return 0


def register(sub) -> None:
    """Add ``optimize``, ``analyze`` and ``robust-study`` to cli/main.py's subparsers."""
    p = sub.add_parser(
        "optimize", help="robust absorber design: CMA-ES or NSGA-II over scenarios, the best re-evaluated"
    )
    p.add_argument("config", help="TOML config with an [optimize] section")
    p.add_argument("--out", help="results folder (default: results/optimize-<config name>)")
    p.add_argument("--device", help="auto | cpu | cuda | cuda:N (default: the config's)")
    p.add_argument("--workers", type=int, help="CPU workers (default: one per core)")
    p.add_argument("--quiet", action="store_true", help="print nothing on success")
    p.set_defaults(func=cmd_optimize)

    p = sub.add_parser("analyze", help="analyses of a finished sweep")
    analyses = p.add_subparsers(dest="analysis", required=True, parser_class=type(p))
    a = analyses.add_parser("sobol", help="first-order and total Sobol indices of a mode = 'sobol' sweep")
    a.add_argument("dir", help="results folder of a mode = 'sobol' sweep")
    a.add_argument("--metric", default="dV_severity_top", help="column to analyse (default: dV_severity_top)")
    a.add_argument("--resamples", type=int, default=1000, help="bootstrap resamples of the confidence intervals")
    a.add_argument("--seed", type=int, default=0, help="bootstrap seed")
    a.add_argument("--quiet", action="store_true")
    a.set_defaults(func=cmd_analyze_sobol)

    p = sub.add_parser("robust-study", help="the robust-design study; write robust_design.md and its figures")
    p.add_argument("--out", help="folder of the report (default: results/robust-study[-reduced])")
    p.add_argument("--work", help="folder of the studies' results (default: OUT/work)")
    p.add_argument("--device", help="auto | cpu | cuda | cuda:N")
    p.add_argument("--reduced", action="store_true", help="the CI size (a minute or two on 2 CPU cores)")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=cmd_robust_study)
