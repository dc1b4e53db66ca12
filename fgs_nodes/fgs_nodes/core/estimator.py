"""Fine-guidance estimators (spec §5) behind one small interface.

An estimator keeps the last centroid of each input (zero-order hold) in an
explicit :class:`ZohState` and maps it to a centroid estimate at time ``t``.
Add one by writing a function ``(params, state, t_s) -> EstimateOut`` and
registering it in :data:`ESTIMATORS`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, NamedTuple

from .params import ESTIMATOR_MODES as MODES
from .params import check_fields, resolve, schema_fields

MODE_CODES = {name: code for code, name in enumerate(MODES)}  # = fgs_msgs/Estimate MODE_* (tested)


@dataclass(frozen=True)
class EstimatorParams:
    """Frozen estimator parameters.

    Attributes
    ----------
    mode : {"single", "multi"}
    inputs : tuple of str
        Camera names, in weight order.
    active_camera : str
        Single-star: the driving camera.
    weights : tuple of float
        Multi-star base weights ``w~_i`` [-].
    decay_s : float
        Multi-star age decay constant ``tau_d`` [s].
    max_age_s : float
        An input whose latest frame is older than this [s] is not used (its star is taken as lost).
    """

    mode: str
    inputs: tuple[str, ...]
    active_camera: str
    weights: tuple[float, ...]
    decay_s: float
    max_age_s: float

    def __post_init__(self) -> None:
        check_fields(self, "estimator")

    @classmethod
    def from_params(cls, p: dict) -> "EstimatorParams":
        """From an ``estimator`` block (missing keys take the schema's defaults)."""
        v = resolve("estimator", p, keys=schema_fields(cls, "estimator"))
        return cls(v["mode"], tuple(v["inputs"]), v["active_camera"], tuple(v["weights"]), v["decay_s"],
                   v["max_age_s"])


class Held(NamedTuple):
    """The last centroid of one input."""

    x_mm: float
    y_mm: float
    stamp_s: float
    valid: bool


ZohState = tuple  # tuple[Held | None, ...], one per input


class EstimateOut(NamedTuple):
    """Estimator output (mirrors ``fgs_msgs/Estimate``); weights normalised, ages in s."""

    valid: bool
    x_mm: float
    y_mm: float
    weights: tuple[float, ...]
    ages_s: tuple[float, ...]


def initial_state(params: EstimatorParams) -> ZohState:
    return (None,) * len(params.inputs)


def hold(params: EstimatorParams, state: ZohState, camera: str, x_mm: float, y_mm: float,
         stamp_s: float, valid: bool) -> ZohState:
    """Zero-order hold: replace ``camera``'s held centroid (cameras not in ``inputs`` are ignored, and so is a
    centroid or stamp that is not finite: the last good one stays held and ages)."""
    if camera not in params.inputs or not (math.isfinite(x_mm) and math.isfinite(y_mm) and math.isfinite(stamp_s)):
        return state
    i = params.inputs.index(camera)
    return state[:i] + (Held(x_mm, y_mm, stamp_s, valid),) + state[i + 1:]


def _ages(state: ZohState, t_s: float) -> tuple[float, ...]:
    return tuple(math.nan if h is None else t_s - h.stamp_s for h in state)


def estimate_single(params: EstimatorParams, state: ZohState, t_s: float) -> EstimateOut:
    """``ĉ_k = c~_active,k``: the active camera's last centroid, if valid and at most ``max_age_s`` old;
    otherwise no estimate (``valid`` false: the controller holds its command)."""
    i = params.inputs.index(params.active_camera)
    h = state[i]
    w = tuple(1.0 if j == i else 0.0 for j in range(len(state)))
    if h is None or not h.valid or t_s - h.stamp_s > params.max_age_s:
        return EstimateOut(False, 0.0, 0.0, w, _ages(state, t_s))
    return EstimateOut(True, h.x_mm, h.y_mm, w, _ages(state, t_s))


def estimate_multi(params: EstimatorParams, state: ZohState, t_s: float) -> EstimateOut:
    """``ĉ = Σ w_i c~_i / Σ w_i`` with ``w_i = w~_i exp(−τ_i/τ_d)`` over valid inputs at most ``max_age_s``
    old (a lost star's input gets weight 0: the others carry the estimate; none left: no estimate)."""
    ages, raw = [], []
    total = x = y = 0.0
    for h, wt in zip(state, params.weights):
        if h is None:
            ages.append(math.nan)
            raw.append(0.0)
            continue
        age = t_s - h.stamp_s
        ages.append(age)
        # a frame stamped after t_s (realtime delivery) counts as age 0, never more than its base weight
        w = wt * math.exp(-max(age, 0.0) / params.decay_s) if h.valid and age <= params.max_age_s else 0.0
        raw.append(w)
        if w > 0.0:
            total += w
            x += w * h.x_mm
            y += w * h.y_mm
    if total <= 0.0:
        return EstimateOut(False, 0.0, 0.0, tuple(0.0 for _ in raw), tuple(ages))
    return EstimateOut(True, x / total, y / total, tuple(w / total for w in raw), tuple(ages))


ESTIMATORS: dict[str, Callable[[EstimatorParams, ZohState, float], EstimateOut]] = {
    "single": estimate_single,
    "multi": estimate_multi,
}


def estimate(params: EstimatorParams, state: ZohState, t_s: float) -> EstimateOut:
    """Dispatch on ``params.mode``."""
    return ESTIMATORS[params.mode](params, state, t_s)
