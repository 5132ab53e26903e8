"""The executor's flags, one set for ``pistonnes sweep`` and ``pistonnes serve``:
``--executor`` (a name of the executor registry, pistonnes.sweep.executors), ``--address``
and ``--keep-actors`` (Ray's), and the executor options they give."""

from __future__ import annotations


def add_executor_flags(parser, warm_for: str, ended_with: str) -> None:
    """Add --executor, --address and --keep-actors to ``parser``; ``warm_for`` and
    ``ended_with`` say in --keep-actors' help what the actors stay warm for ('for the
    next sweep') and what ends them by default ('the sweep')."""
    from pistonnes.sweep.executors import DEFAULT_EXECUTOR, executor_names

    parser.add_argument(
        "--executor",
        default=DEFAULT_EXECUTOR,
        choices=executor_names(),
        help="where chunks run: local (threads: one per core or per GPU, the default), processes (worker processes) or ray (Ray actors on a cluster: pip install -e '.[ray]')",
    )
    parser.add_argument(
        "--address",
        help="--executor ray: HOST:PORT of the Ray cluster's head (default: RAY_ADDRESS, else a local Ray instance)",
    )
    parser.add_argument(
        "--keep-actors",
        type=float,
        metavar="SECONDS",
        help=f"--executor ray: leave the actors running, warm, {warm_for} until idle this long (default: 0, ended with {ended_with})",
    )


def executor_options(args) -> dict:
    """The executor's own options from ``--address`` and ``--keep-actors`` (Ray's)."""
    options: dict = {}
    if getattr(args, "address", None):
        options["address"] = args.address
    if getattr(args, "keep_actors", None) is not None:
        options["keep_s"] = args.keep_actors
    return options
