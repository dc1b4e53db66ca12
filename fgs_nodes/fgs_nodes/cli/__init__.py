"""``fgs``: the emulator's command line (the top layer: nothing in the package imports it).

One module per subcommand group, each with ``add_*parser(s)(subparsers)``
functions that set ``func`` to a callable taking the parsed args and
returning an exit code. Heavy imports (ROS, matplotlib) stay inside the
commands, so ``fgs --help`` is quick.
"""
from __future__ import annotations

import argparse
import sys

from . import data, estimators, evaluate, replay, run, study, sweep


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="fgs", description="Fine-guidance system emulator for balloon-borne telescopes")
    sub = parser.add_subparsers(dest="command", required=True)
    study.add_study_parser(sub)
    estimators.add_estimators_parser(sub)
    run.add_run_parser(sub)
    evaluate.add_parsers(sub)
    replay.add_parsers(sub)
    data.add_parsers(sub)
    sweep.add_sweep_parser(sub)
    return parser


def _known_errors() -> tuple[type[BaseException], ...]:
    """Errors that are about the input or the machine, not a bug: reported in one line, exit 2."""
    from ..bag import BagError
    from ..core.attitude_series import AttitudeSeriesError
    from ..core.scenario import ScenarioError
    from ..replay.hildriver import HilError
    return (ScenarioError, AttitudeSeriesError, BagError, HilError, OSError)


def main(argv: list[str] | None = None) -> int:
    """Run one ``fgs`` command; bad input or a machine problem (missing file, full disk, ...) is one
    line on stderr naming the command, and exit code 2 — never a traceback."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except _known_errors() as exc:
        print(f"fgs {args.command}: error: {exc}", file=sys.stderr)
        return 2

