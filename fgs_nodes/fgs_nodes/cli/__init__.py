"""``fgs``: the emulator's command line (the top layer: nothing in the package imports it).

One module per subcommand group, each with ``add_*parser(s)(subparsers)``
functions that set ``func`` to a callable taking the parsed args and
returning an exit code. Heavy imports (ROS, matplotlib) stay inside the
commands, so ``fgs --help`` is quick.
"""
from __future__ import annotations

import argparse

from . import evaluate, replay, run, study


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="fgs", description="Fine-guidance system emulator for balloon-borne telescopes")
    sub = parser.add_subparsers(dest="command", required=True)
    study.add_study_parser(sub)
    run.add_run_parser(sub)
    evaluate.add_parsers(sub)
    replay.add_parsers(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return int(args.func(args) or 0)

