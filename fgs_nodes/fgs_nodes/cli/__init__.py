"""``fgs``: the emulator's command line (the top layer: nothing in the package imports it).

One module per subcommand group, each with ``add_*parser(s)(subparsers)``
functions that set ``func`` to a callable taking the parsed args and
returning an exit code. Heavy imports (ROS, matplotlib) stay inside the
commands, so ``fgs --help`` is quick.
"""
from __future__ import annotations

import argparse
import sys

import importlib

GROUPS = (   # (module, its add-parsers function, the commands it adds), in ``fgs --help`` order
    ('study', 'add_study_parser', ('study',)),
    ('estimators', 'add_estimators_parser', ('estimators',)),
    ('run', 'add_run_parser', ('run',)),
    ('evaluate', 'add_parsers', ('evaluate', 'repair', 'compare', 'engine-record', 'batch')),
    ('replay', 'add_parsers', ('replay', 'hil', 'attitude-csv')),
    ('data', 'add_parsers', ('import', 'export')),
    ('sweep', 'add_sweep_parser', ('sweep',)),
    ('loop', 'add_parsers', ('loop', 'tune')),
)


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The ``fgs`` parser; with ``command`` (a command name of :data:`GROUPS`), only that command's group is
    imported and added: ``fgs run`` does not import what evaluation, replay or the sweeps need (a
    graph run's launcher starts its nodes that much sooner). Otherwise every group (``fgs --help``)."""
    parser = argparse.ArgumentParser(prog="fgs", description="Fine-guidance system emulator for balloon-borne telescopes")
    sub = parser.add_subparsers(dest="command", required=True)
    groups = [g for g in GROUPS if command in g[2]] or GROUPS
    for module, add, _commands in groups:
        getattr(importlib.import_module(f'{__name__}.{module}'), add)(sub)
    return parser


def _command(argv: list[str]) -> str | None:
    """The command word of ``argv`` (its first argument), when it is one of :data:`GROUPS`."""
    known = {c for g in GROUPS for c in g[2]}
    return argv[0] if argv and argv[0] in known else None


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
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser(_command(argv)).parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except _known_errors() as exc:
        print(f"fgs {args.command}: error: {exc}", file=sys.stderr)
        return 2

