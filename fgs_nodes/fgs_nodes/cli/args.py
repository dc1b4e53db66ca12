"""Argument types of the ``fgs`` command line, defined once: every number is checked before anything starts.

Each is an ``argparse`` ``type=``: a bad value (``nan``, ``inf``, out of range, not a number) ends the
command at once with ``error: argument --x: ...`` and exit 2, naming the option and what was expected.
"""
from __future__ import annotations

import argparse
import math


def _number(text: str, cast, what: str):
    try:
        v = cast(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
    if isinstance(v, float) and not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return v


def finite_float(text: str) -> float:
    """Any finite number."""
    return _number(text, float, "a number")


def positive_float(text: str) -> float:
    """A finite number > 0 (durations, rates, scales, timeouts)."""
    v = _number(text, float, "a number")
    if not v > 0:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}")
    return v


def nonneg_float(text: str) -> float:
    """A finite number >= 0 (offsets, tolerances, amplitudes)."""
    v = _number(text, float, "a number")
    if v < 0:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {text!r}")
    return v


def nonneg_int(text: str) -> int:
    """An integer >= 0 (seeds)."""
    v = _number(text, int, "an integer")
    if v < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}")
    return v


def positive_int(text: str) -> int:
    """An integer > 0 (counts)."""
    v = _number(text, int, "an integer")
    if v <= 0:
        raise argparse.ArgumentTypeError(f"expected an integer > 0, got {text!r}")
    return v


def domain_id(text: str) -> int:
    """A ROS_DOMAIN_ID, 0..232 (the range DDS port arithmetic allows)."""
    v = _number(text, int, "an integer")
    if not 0 <= v <= 232:
        raise argparse.ArgumentTypeError(f"expected a ROS domain id in 0..232, got {text!r}")
    return v


def ros_namespace(text: str) -> str:
    """A ROS namespace (``bench1``, ``/lab/bench1``), normalised to ``/bench1``; argparse's error otherwise."""
    from ..topics import normalize_namespace
    try:
        return normalize_namespace(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def seed_list(text: str) -> tuple[int, ...]:
    """Seeds: one integer >= 0, ``a:b`` (a to b inclusive) or a list ``a,b,c`` (``fgs sweep``'s syntax)."""
    from ..sweep import SweepError, seeds_of
    try:
        seeds = seeds_of(text)
    except SweepError:
        seeds = ()
    if not seeds or any(s < 0 for s in seeds):
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, a:b (a <= b) or a list a,b,c, got {text!r}")
    return seeds


def override(text: str) -> tuple:
    """``--set PATH=VALUE``: a parameter override by path (``estimator.decay_s=0.5``, ``duration_s=30``), as
    ``Scenario.with_overrides`` takes it (:func:`fgs_nodes.core.value_text.parse_override`); the path and the
    value's type and range are checked when the scenario loads."""
    from ..core.scenario import ScenarioError
    from ..core.value_text import parse_override
    try:
        return parse_override(text)
    except ScenarioError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


SET_HELP = ("override a parameter by path, block.key=VALUE (estimator.decay_s=0.5, fsc1.noise_px=0.2) or a "
            "scenario key (seed=3); repeatable")


def one_line_errors(parser: argparse.ArgumentParser, command: str) -> None:
    """Make ``parser``'s errors one line on stderr (not argparse's usage block), naming the option, exit 2."""
    def error(message: str):
        parser.exit(2, f"fgs {command}: {message} (see fgs {command} --help)\n")
    parser.error = error
