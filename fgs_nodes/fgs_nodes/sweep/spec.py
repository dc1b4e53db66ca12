"""A sweep's specification from the command line: axes (``--set``), links (``--link``), seeds (``--seeds``).

SPEC: ``a:b:step`` (a to b inclusive), ``v1,v2,...`` (a list), ``[v1, v2]`` (a
YAML list), or one value. ``block`` is a node block (``optics_plant``,
``fsc1``, ...) or ``scenario``.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass

import yaml

from ..core.scenario import ScenarioError
from ..core.value_text import parse_value


class SweepError(ValueError):
    """A sweep specification or one of its points is not valid (named)."""


@dataclass(frozen=True)
class Axis:
    """One swept parameter: ``path`` = ``block.key``, its values in order."""

    path: str
    values: tuple


@dataclass(frozen=True)
class Link:
    """``target = factor * source`` at every point (``fsc2.position_y_mm = -1 * fsc1.position_y_mm``)."""

    target: str
    source: str
    factor: float = 1.0


def _finite(v, text: str):
    """``v`` (a value or nested lists of them) with every number finite, else a SweepError."""
    if isinstance(v, list):
        return [_finite(x, text) for x in v]
    if isinstance(v, float) and not math.isfinite(v):
        raise SweepError(f"{text!r}: expected finite numbers")
    return v


def _scalar(text: str):
    """One value of a SPEC: :func:`~fgs_nodes.core.value_text.parse_value` (``fgs run --set``'s), its error a
    SweepError."""
    try:
        return parse_value(text)
    except ScenarioError as exc:
        raise SweepError(str(exc)) from None


def parse_values(text: str) -> tuple:
    """The values of a SPEC: ``a:b:step`` (inclusive), ``v1,v2``, ``[v1, v2]`` or one value."""
    text = text.strip()
    m = re.fullmatch(r"([^:]+):([^:]+):([^:]+)", text)
    if m:
        try:
            a, b, step = (float(x) for x in m.groups())
        except ValueError:
            raise SweepError(f"{text!r}: a range is a:b:step of numbers") from None
        if not all(math.isfinite(x) for x in (a, b, step)) or step <= 0 or b < a:
            raise SweepError(f"{text!r}: a range needs finite a <= b and step > 0")
        n = int(math.floor((b - a) / step + 1e-9)) + 1
        return tuple(a + i * step for i in range(n))
    if text.startswith("["):
        v = yaml.safe_load(text)
        if not isinstance(v, list) or not v:
            raise SweepError(f"{text!r}: expected a non-empty YAML list")
        return tuple(_finite(v, text))
    return tuple(_scalar(x) for x in text.split(",")) if "," in text else (_scalar(text),)


def parse_set(text: str) -> Axis:
    """``block.key=SPEC`` (or ``key=SPEC``, a ``scenario:`` setting) -> :class:`Axis`; the path is
    :meth:`~fgs_nodes.core.scenario.Scenario.with_overrides`'s, resolved and checked by :func:`~.plan.plan`."""
    path, sep, spec = text.partition("=")
    if not sep or not path.strip():
        raise SweepError(f"--set {text!r}: expected block.key=SPEC (e.g. optics_plant.science_extent_x_mm=24:72:8)")
    return Axis(path.strip(), parse_values(spec))


def parse_link(text: str) -> Link:
    """``target=source``, ``target=-source`` or ``target=FACTOR*source`` -> :class:`Link`."""
    target, sep, expr = text.partition("=")
    m = re.fullmatch(r"\s*(-?)\s*(?:([0-9.eE+-]+)\s*\*\s*)?([A-Za-z_][\w]*\.[\w.]+)\s*", expr)
    if not sep or "." not in target or not m:
        raise SweepError(f"--link {text!r}: expected target=[-][FACTOR*]source, e.g. "
                         "fsc2.position_y_mm=-fsc1.position_y_mm")
    factor = float(m.group(2)) if m.group(2) else 1.0
    if not math.isfinite(factor):
        raise SweepError(f"--link {text!r}: the factor must be finite")
    return Link(target.strip(), m.group(3), -factor if m.group(1) else factor)


def seeds_of(text: str) -> tuple[int, ...]:
    """``1:5`` (inclusive) or ``1,2,7`` -> seeds."""
    m = re.fullmatch(r"(\d+):(\d+)", text.strip())
    if m:
        a, b = int(m.group(1)), int(m.group(2))
        if b < a:
            raise SweepError(f"--seeds {text!r}: expected a <= b")
        return tuple(range(a, b + 1))
    try:
        return tuple(int(x) for x in text.split(","))
    except ValueError:
        raise SweepError(f"--seeds {text!r}: expected a:b or a list of integers") from None
