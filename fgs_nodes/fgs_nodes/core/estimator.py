"""Fine-guidance estimators (spec §5, and the rigid-body and Kalman ones of issue 12) behind one small interface.

An estimator keeps the last centroid of each input (zero-order hold) in an
explicit :class:`ZohState` and maps it to a centroid estimate at time ``t``.
Add one by writing a function ``(params, state, t_s) -> EstimateOut`` and
registering it in :data:`ESTIMATORS`. The Kalman filter (``kalman``,
:mod:`fgs_nodes.core.kalman`) also needs every frame, the gyro's samples and
the FSM's angles: its state is a :class:`KalmanState`, the hold plus the
filter, which the engine and the estimator node feed step by step.

Conventions (those of the cameras and the controller, spec §4 and §6): an input's
centroid ``c~_i = (x_mm, y_mm)`` is the measured displacement [mm] of its guide
star from its nominal position, in focal-plane axes, at the camera's centre
``p_i`` on the focal plane; the estimate is the image displacement [mm] that the
PI controller drives to zero with the FSM, which moves the image (nearly) as a
whole. Driving the displacement at a point to zero makes that point the centre
of the residual image rotation: single-star pins the active camera, multi-star
the weighted mean of the input positions, rigid the chosen correction point.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, NamedTuple, Sequence

from .params import ESTIMATOR_MODES as MODES
from .params import check_fields, resolve, schema_fields

MODE_CODES = {name: code for code, name in enumerate(MODES)}  # = fgs_msgs/Estimate MODE_* (tested)


@dataclass(frozen=True)
class EstimatorParams:
    """Frozen estimator parameters.

    Attributes
    ----------
    mode : {"single", "multi", "rigid", "kalman"}
    inputs : tuple of str
        Camera names, in weight order.
    active_camera : str
        Single-star: the driving camera.
    weights : tuple of float
        Multi-star (and rigid) base weights ``w~_i`` [-].
    decay_s : float
        Multi-star (and rigid) age decay constant ``tau_d`` [s].
    max_age_s : float
        An input whose latest frame is older than this [s] is not used (its star is taken as lost).
    correction_x_mm, correction_y_mm : float
        Rigid: the focal-plane point [mm] whose image error is output (default the boresight, the
        science field's centre for the grid layouts).
    positions_mm : tuple of (float, float)
        Rigid: each input camera's centre ``(position_x_mm, position_y_mm)`` on the focal plane [mm],
        in ``inputs`` order (from the cameras' blocks; may be empty for single and multi, which do not use them).
    """

    mode: str
    inputs: tuple[str, ...]
    active_camera: str
    weights: tuple[float, ...]
    decay_s: float
    max_age_s: float
    correction_x_mm: float
    correction_y_mm: float
    positions_mm: tuple[tuple[float, float], ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "positions_mm", tuple((float(x), float(y)) for x, y in self.positions_mm))
        check_fields(self, "estimator")
        if self.positions_mm and len(self.positions_mm) != len(self.inputs):
            raise ValueError(f"estimator.positions_mm: expected {len(self.inputs)} positions, one per input, "
                             f"got {len(self.positions_mm)}")
        if self.mode in ("rigid", "kalman") and not self.positions_mm:
            raise ValueError(f"estimator: mode {self.mode} needs the input cameras' positions (positions_mm)")

    @classmethod
    def from_params(cls, p: dict, cameras: dict | None = None) -> "EstimatorParams":
        """From an ``estimator`` block (missing keys take the schema's defaults).

        Parameters
        ----------
        p : dict
            The ``estimator`` block.
        cameras : dict, optional
            ``{name: camera block or CameraParams}`` holding at least every input; their
            ``position_x_mm``/``position_y_mm`` [mm] become :attr:`positions_mm` (needed by ``rigid``).
        """
        v = resolve("estimator", p, keys=schema_fields(cls, "estimator"))
        pos = ()
        if cameras is not None:
            def get(name: str, key: str) -> float:
                c = cameras[name]
                return c[key] if isinstance(c, dict) else getattr(c, key)
            pos = tuple((get(n, "position_x_mm"), get(n, "position_y_mm")) for n in v["inputs"])
        return cls(v["mode"], tuple(v["inputs"]), v["active_camera"], tuple(v["weights"]), v["decay_s"],
                   v["max_age_s"], v["correction_x_mm"], v["correction_y_mm"], pos)


class Held(NamedTuple):
    """The last centroid of one input."""

    x_mm: float
    y_mm: float
    stamp_s: float
    valid: bool


ZohState = tuple  # tuple[Held | None, ...], one per input


class EstimateOut(NamedTuple):
    """Estimator output (mirrors ``fgs_msgs/Estimate``); weights normalised, ages in s.

    ``roll_rad`` [rad] is the image rotation on the focal plane (positive from +x towards +y) that
    ``rigid`` fits (``kalman``: the filter's image-roll state); ``roll_valid`` says whether it is an estimate. Single and multi estimate no roll:
    they report ``0.0`` and ``False`` (a topic carries no NaN), as does rigid when the roll is not
    observable (fewer than two usable inputs at distinct positions).
    """

    valid: bool
    x_mm: float
    y_mm: float
    weights: tuple[float, ...]
    ages_s: tuple[float, ...]
    roll_rad: float = 0.0
    roll_valid: bool = False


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


def _age(h: Held | None, t_s: float) -> float:
    """[s] age of a held centroid at ``t_s``; an input with no frame yet has had none since the run's
    start, ``t = 0``: age ``t_s`` (finite: a topic carries no NaN; its weight is 0 either way)."""
    return t_s if h is None else t_s - h.stamp_s


def _ages(state: ZohState, t_s: float) -> tuple[float, ...]:
    return tuple(_age(h, t_s) for h in state)


def estimate_single(params: EstimatorParams, state: ZohState, t_s: float) -> EstimateOut:
    """``ĉ_k = c~_active,k``: the active camera's last centroid, if valid and at most ``max_age_s`` old;
    otherwise no estimate (``valid`` false: the controller holds its command)."""
    i = params.inputs.index(params.active_camera)
    h = state[i]
    w = tuple(1.0 if j == i else 0.0 for j in range(len(state)))
    if h is None or not h.valid or t_s - h.stamp_s > params.max_age_s:
        return EstimateOut(False, 0.0, 0.0, w, _ages(state, t_s))
    return EstimateOut(True, h.x_mm, h.y_mm, w, _ages(state, t_s))


def age_weights(params: EstimatorParams, state: ZohState, t_s: float) -> tuple[list[float], list[float]]:
    """The multi-star weights of every input at ``t_s``, before normalisation (multi and rigid share them).

    ``w_i = w~_i exp(−τ_i/τ_d)`` for a valid input whose latest frame is at most ``max_age_s`` old,
    else 0; a frame stamped after ``t_s`` (realtime delivery) counts as age 0, never more than its
    base weight.

    Returns
    -------
    ages_s : list of float, length I
        [s] age ``τ_i = t_s − stamp`` of each input's latest centroid (none yet: ``t_s``, see :func:`_age`).
    weights : list of float, length I
        [-] unnormalised weights ``w_i``.
    """
    ages, raw = [], []
    for h, wt in zip(state, params.weights):
        if h is None:
            ages.append(_age(h, t_s))
            raw.append(0.0)
            continue
        age = t_s - h.stamp_s
        ages.append(age)
        raw.append(wt * math.exp(-max(age, 0.0) / params.decay_s) if h.valid and age <= params.max_age_s else 0.0)
    return ages, raw


def estimate_multi(params: EstimatorParams, state: ZohState, t_s: float) -> EstimateOut:
    """``ĉ = Σ w_i c~_i / Σ w_i`` with ``w_i = w~_i exp(−τ_i/τ_d)`` over valid inputs at most ``max_age_s``
    old (:func:`age_weights`; a lost star's input gets weight 0: the others carry the estimate; none
    left: no estimate)."""
    ages, raw = age_weights(params, state, t_s)
    total = x = y = 0.0
    for h, w in zip(state, raw):
        if w > 0.0:
            total += w
            x += w * h.x_mm
            y += w * h.y_mm
    if total <= 0.0:
        return EstimateOut(False, 0.0, 0.0, tuple(0.0 for _ in raw), tuple(ages))
    return EstimateOut(True, x / total, y / total, tuple(w / total for w in raw), tuple(ages))


MIN_SPREAD_MM = 1e-6
"""[mm] rigid: below this weighted rms spread of the usable inputs' positions (1 nm) the roll is not
observable and the fit is translation only."""


class RigidFit(NamedTuple):
    """A weighted least-squares rigid image motion ``d(p) = T + ω J p`` (see :func:`rigid_fit`)."""

    tx_mm: float             # [mm] translation T, focal-plane +x (the displacement at the boresight)
    ty_mm: float             # [mm] translation T, focal-plane +y
    roll_rad: float          # [rad] rotation ω about the boresight, +x towards +y; 0 when not roll_valid
    roll_valid: bool         # False: fewer than two distinct positions carry weight, translation only
    mean_x_mm: float         # [mm] weighted mean position p̄ of the inputs, x
    mean_y_mm: float         # [mm] p̄, y
    error_mean_x_mm: float   # [mm] weighted mean displacement d̄ (the multi-star estimate), x
    error_mean_y_mm: float   # [mm] d̄, y

    def at(self, x_mm: float, y_mm: float) -> tuple[float, float]:
        """The fitted image displacement at the focal-plane point ``(x_mm, y_mm)`` [mm]: ``d̄ + ω J (c − p̄)``."""
        return (self.error_mean_x_mm - self.roll_rad * (y_mm - self.mean_y_mm),
                self.error_mean_y_mm + self.roll_rad * (x_mm - self.mean_x_mm))


def rigid_fit(positions_mm, displacements_mm, weights) -> RigidFit:
    r"""Weighted least-squares fit of a small rigid image motion to point displacements.

    Model: a point ``p = (p_x, p_y)`` of the focal plane moves by ``d(p) = T + ω J p`` with
    ``J p = (−p_y, p_x)`` (a rotation by the small angle ω about the boresight, positive from +x
    towards +y, plus a translation T). Given displacements ``d_i`` measured at ``p_i`` with weights
    ``w_i ≥ 0``, minimise

    .. math:: E(T, ω) = \sum_i w_i \, \lVert d_i − T − ω J p_i 
Vert^2 .

    Normal equations. With ``W = Σ w_i``, ``p̄ = Σ w_i p_i / W``, ``d̄ = Σ w_i d_i / W`` and the
    centred ``q_i = p_i − p̄``, ``e_i = d_i − d̄``:

    * ``∂E/∂T = 0``: ``Σ w_i (d_i − T − ω J p_i) = 0``, so ``T = d̄ − ω J p̄``; the residual is
      then ``r_i = e_i − ω J q_i``.
    * ``∂E/∂ω = 0``: ``Σ w_i (J p_i)·r_i = 0``. As ``Σ w_i r_i = 0``, ``J p_i`` may be replaced by
      ``J q_i``, and ``|J q_i|² = |q_i|²``, so

      .. math:: ω = rac{\sum_i w_i \, (J q_i)·e_i}{\sum_i w_i \lVert q_i 
Vert^2}
                  = rac{\sum_i w_i (q_{x,i} e_{y,i} − q_{y,i} e_{x,i})}{\sum_i w_i (q_{x,i}^2 + q_{y,i}^2)} .

    The displacement at any point ``c`` is ``d(c) = T + ω J c = d̄ + ω J (c − p̄)`` (:meth:`RigidFit.at`):
    at ``c = p̄`` it is the weighted mean ``d̄`` whatever ω, i.e. the multi-star estimate. With two
    points ω is the difference of their displacements across their baseline over its length, for
    any positive weights. The denominator is ``W`` times the weighted variance of the positions:
    when that is below ``MIN_SPREAD_MM²`` (one point, or points at one position) ω is not
    observable; then ``ω = 0`` (``roll_valid`` false) and ``T = d̄``: translation only.

    Parameters
    ----------
    positions_mm : sequence of (float, float), length N
        [mm] focal-plane positions ``p_i`` (camera centres).
    displacements_mm : sequence of (float, float), length N
        [mm] measured displacements ``d_i`` at them (centroids), focal-plane axes.
    weights : sequence of float, length N
        [-] ``w_i ≥ 0``; a zero weight leaves the point out. Their sum must be positive.

    Returns
    -------
    RigidFit

    Raises
    ------
    ValueError
        The weights sum to zero or less (nothing to fit), or the lengths differ.
    """
    if not len(positions_mm) == len(displacements_mm) == len(weights):
        raise ValueError(f"rigid_fit: {len(positions_mm)} positions, {len(displacements_mm)} displacements, "
                         f"{len(weights)} weights (expected one of each per point)")
    total = px = py = dx = dy = 0.0
    for (x, y), (u, v), w in zip(positions_mm, displacements_mm, weights):
        if w > 0.0:
            total += w
            px += w * x
            py += w * y
            dx += w * u
            dy += w * v
    if not total > 0.0:
        raise ValueError("rigid_fit: the weights sum to zero (no point to fit)")
    px, py, dx, dy = px / total, py / total, dx / total, dy / total
    num = den = 0.0
    for (x, y), (u, v), w in zip(positions_mm, displacements_mm, weights):
        if w > 0.0:
            qx, qy = x - px, y - py
            num += w * (qx * (v - dy) - qy * (u - dx))
            den += w * (qx * qx + qy * qy)
    if den <= total * MIN_SPREAD_MM ** 2:
        return RigidFit(dx, dy, 0.0, False, px, py, dx, dy)
    omega = num / den
    return RigidFit(dx + omega * py, dy - omega * px, omega, True, px, py, dx, dy)


def estimate_rigid(params: EstimatorParams, state: ZohState, t_s: float) -> EstimateOut:
    """Rigid-body estimate: the image error at the correction point from a fit of translation and roll.

    The latest held centroid of every usable input (valid, at most ``max_age_s`` old) is fitted by
    :func:`rigid_fit` at the inputs' focal-plane positions (``params.positions_mm``), with the
    multi-star weights ``w_i = w~_i exp(−τ_i/τ_d)`` (:func:`age_weights`, the same weights,
    ``decay_s`` and ``max_age_s``); the output is the fitted displacement at the correction point
    ``c = (correction_x_mm, correction_y_mm)``, ``ĉ = d̄ + ω J (c − p̄)`` [mm], which the controller
    drives to zero, so the residual image rotation is about ``c`` (the science field's centre by
    default) whatever the camera layout. ``roll_rad`` is the fitted ω [rad]: the image rotation on the
    focal plane, which with this plant is about ``−empirical_gain × δθ_z`` (the boresight roll, scaled
    by the empirical gain and mirrored by the fold; measured slope −58.4 for 58.39).

    Degrades like this: with two or more usable inputs at distinct positions, the full fit; with
    one usable input (or all usable inputs at one position) the roll is not observable: ``ĉ`` is
    the weighted mean of the usable centroids, i.e. the translation measured by that camera (the
    multi-star estimate, which pins that camera), ``roll_rad`` 0 and ``roll_valid`` false; with
    none, no estimate (``valid`` false: the controller holds). Weights and ages are reported as
    multi-star's. Where the correction point is the weighted mean of the input positions, rigid
    equals multi exactly.
    """
    ages, raw = age_weights(params, state, t_s)
    total = sum(w for w in raw if w > 0.0)
    if total <= 0.0:
        return EstimateOut(False, 0.0, 0.0, tuple(0.0 for _ in raw), tuple(ages))
    disp = [(0.0, 0.0) if h is None else (h.x_mm, h.y_mm) for h in state]
    fit = rigid_fit(params.positions_mm, disp, raw)
    x, y = fit.at(params.correction_x_mm, params.correction_y_mm)
    return EstimateOut(True, x, y, tuple(w / total for w in raw), tuple(ages), fit.roll_rad, fit.roll_valid)


class KalmanState(NamedTuple):
    """The ``kalman`` estimator's state: the zero-order hold (ages and usable inputs, as the others') and the
    filter (:class:`fgs_nodes.core.kalman.KalmanFilter`, fed every frame, gyro sample and FSM state)."""

    zoh: ZohState
    filter: object   # core.kalman.KalmanFilter (mutable; the same object across steps)


def estimate_kalman(params: EstimatorParams, state: KalmanState, t_s: float) -> EstimateOut:
    """Kalman estimate: the filter's image error at the correction point at ``t_s``, FSM included
    (:meth:`~fgs_nodes.core.kalman.KalmanFilter.output`), and its image roll.

    Usable inputs are those of multi-star (latest frame valid and at most ``max_age_s`` old); with none, or
    before the filter has applied a frame, there is no estimate (``valid`` false: the controller holds).
    ``weights`` are the usable inputs' measurement information ``1 / r_i`` normalised (the filter's own
    weighting of a frame, before the prior); ``ages_s`` as multi-star's. ``roll_valid``: two or more usable
    inputs at distinct positions (the roll is then observed, not only carried by the gyro).
    """
    zoh, kf = state
    ages = _ages(zoh, t_s)
    usable = [h is not None and h.valid and t_s - h.stamp_s <= params.max_age_s for h in zoh]
    info = [1.0 / r if u else 0.0 for u, r in zip(usable, kf.model.r_mm2)]
    total = sum(info)
    if total <= 0.0 or kf.n_updates == 0:
        return EstimateOut(False, 0.0, 0.0, tuple(0.0 for _ in zoh), ages)
    x, y, roll = kf.output(t_s)
    return EstimateOut(True, x, y, tuple(w / total for w in info), ages, roll,
                       roll_observable([p for p, u in zip(params.positions_mm, usable) if u]))


def roll_observable(positions_mm: Sequence[tuple[float, float]]) -> bool:
    """Whether inputs at ``positions_mm`` [mm] (one or more) observe the image roll: their rms spread about their
    mean is above :data:`MIN_SPREAD_MM` (two or more at distinct positions)."""
    pts = positions_mm
    mx, my = sum(p[0] for p in pts) / len(pts), sum(p[1] for p in pts) / len(pts)
    spread2 = sum((p[0] - mx) ** 2 + (p[1] - my) ** 2 for p in pts) / len(pts)
    return spread2 > MIN_SPREAD_MM ** 2


ESTIMATORS: dict[str, Callable[[EstimatorParams, ZohState, float], EstimateOut]] = {
    "single": estimate_single,
    "multi": estimate_multi,
    "rigid": estimate_rigid,
    "kalman": estimate_kalman,   # its state is a KalmanState
}


def estimate(params: EstimatorParams, state: ZohState, t_s: float) -> EstimateOut:
    """Dispatch on ``params.mode`` (``kalman``: ``state`` is a :class:`KalmanState`)."""
    return ESTIMATORS[params.mode](params, state, t_s)
