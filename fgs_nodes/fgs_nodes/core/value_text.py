"""``PATH=VALUE`` as a command line writes it (``fgs run --set``, ``fgs engine-record --set``, ``fgs sweep --set``):
the one value grammar; the path and the value's type and range are the scenario's to check
(:func:`fgs_nodes.core.scenario.set_value`)."""
from __future__ import annotations

import math
from typing import Any

import yaml

from .scenario import ScenarioError, split_path


def _finite(value: Any, text: str) -> Any:
    if isinstance(value, list):
        return [_finite(v, text) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        raise ScenarioError(f"{text!r}: expected a finite number")
    return value


def parse_value(text: str) -> Any:
    """A value as a command line writes it (``fgs run --set``, ``fgs sweep --set``): an integer, a number
    (``0.5``, ``1e-3``), ``true``/``false``, a YAML list (``[1, 2]``) or a string.

    Raises
    ------
    ScenarioError
        NaN or inf (``nan``, ``inf``, ``.inf``, in a list too), or text YAML cannot read, naming the text.
    """
    text = text.strip()
    for cast in (int, float):
        try:
            number = cast(text)
        except ValueError:
            continue
        return _finite(number, text)
    try:
        return _finite(yaml.safe_load(text), text)
    except yaml.YAMLError as exc:
        raise ScenarioError(f"{text!r}: not a value ({getattr(exc, 'problem', None) or exc})") from None


def parse_override(text: str) -> tuple[str, Any]:
    """``"block.key=VALUE"`` (or ``"key=VALUE"``, a ``scenario:`` setting) -> ``(path, value)``
    (:func:`~fgs_nodes.core.scenario.split_path`, :func:`parse_value`); the value's type and range are
    :func:`~fgs_nodes.core.scenario.set_value`'s to check.

    Raises
    ------
    ScenarioError
        Not ``PATH=VALUE``, a malformed path, or a value :func:`parse_value` refuses.
    """
    path, sep, value = text.partition("=")
    if not sep:
        raise ScenarioError(f"{text!r}: expected PATH=VALUE (e.g. estimator.decay_s=0.5)")
    split_path(path.strip())
    return path.strip(), parse_value(value)
