"""A sweep's plan: the base scenario, axes, links, seeds and modes expanded into points, each a validated scenario."""
from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable

from ..core.params import ESTIMATOR_MODES
from ..core.scenario import (Scenario, ScenarioError, apply_overrides, from_document, get_value, load_scenario,
                             set_value)
from ..study import with_estimator_mode  # a point's mode, as fgs estimators sets it
from .spec import Axis, Link, SweepError


@dataclass(frozen=True)
class Point:
    """One run of a sweep: the swept values, the seed, the estimator mode and the full scenario."""

    params: dict
    seed: int
    mode: str
    scenario_yaml: str
    key: str = field(default="")

    @property
    def label(self) -> str:
        return ", ".join(f"{k}={v}" for k, v in self.params.items()) + f", seed {self.seed}, {self.mode}"


def _get_path(doc: dict, path: str):
    """:func:`~fgs_nodes.core.scenario.get_value`, its error a SweepError."""
    try:
        return get_value(doc, path)
    except ScenarioError as exc:
        raise SweepError(str(exc)) from None


def plan(base: str | Path | Scenario, axes: Iterable[Axis] = (), links: Iterable[Link] = (), *,
         seeds: Iterable[int] | None = None, modes: Iterable[str] = ("single", "multi"),
         duration_s: float | None = None, zip_axes: bool = False) -> list[Point]:
    """Every point of a sweep, each a validated scenario.

    Parameters
    ----------
    base : path or Scenario
    axes : iterable of Axis
        Swept parameters; their Cartesian product, or zipped with ``zip_axes`` (equal lengths).
    links : iterable of Link
        Parameters set from another at every point.
    seeds : iterable of int, optional
        Scenario seeds (default: the base's).
    modes : iterable of str
        Estimator modes run at every point.
    duration_s : float, optional
        Override the run length [s].

    Raises
    ------
    SweepError
        Naming the axis, link or point that is not valid (a point's scenario error included), before
        anything runs.
    """
    import itertools
    sc = base if isinstance(base, Scenario) else load_scenario(base)
    axes, links, modes = tuple(axes), tuple(links), tuple(modes)
    for m in modes:
        if m not in ESTIMATOR_MODES:
            raise SweepError(f"--modes: {m!r} is not one of {list(ESTIMATOR_MODES)}")
    base_doc = sc.to_document()
    for p in [a.path for a in axes] + [x.source for x in links] + [x.target for x in links]:
        _get_path(base_doc, p)
    if zip_axes and len({len(a.values) for a in axes}) > 1:
        raise SweepError("--zip: every --set needs the same number of values "
                         f"({', '.join(f'{a.path}: {len(a.values)}' for a in axes)})")
    combos = (list(zip(*(a.values for a in axes))) if zip_axes else list(itertools.product(*(a.values for a in axes)))) \
        if axes else [()]
    seeds = tuple(seeds) if seeds is not None else (sc.seed,)
    out = []
    for combo in combos:
        params = {a.path: v for a, v in zip(axes, combo)}
        for seed in seeds:
            for mode in modes:
                doc = sc.to_document()
                try:   # the paths and checks of Scenario.with_overrides (core.scenario.set_value)
                    apply_overrides(doc, params)
                    for link in links:
                        set_value(doc, link.target, link.factor * get_value(doc, link.source))
                    with_estimator_mode(doc, mode)
                    apply_overrides(doc, {"seed": int(seed), "name": f"{sc.name}_sweep",
                                          **({} if duration_s is None else {"duration_s": float(duration_s)})})
                    point_sc = from_document(doc, source=sc.source)
                except ScenarioError as exc:
                    label = ", ".join(f"{k}={v}" for k, v in params.items())
                    raise SweepError(f"point {label or '(base)'}, seed {seed}, {mode}: {exc}") from None
                text = point_sc.to_yaml()
                out.append(Point(params, int(seed), mode, text, point_key(text)))
    return out


def point_key(scenario_yaml: str) -> str:
    """A point's id: the first 16 hex digits of the SHA-256 of its resolved scenario text."""
    return hashlib.sha256(scenario_yaml.encode()).hexdigest()[:16]
