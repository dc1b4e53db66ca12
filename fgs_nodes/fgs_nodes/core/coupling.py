"""k_fit of an emulated exposure in closed form: what the flight analysis (spec §9) must return on a scenario.

:mod:`.calibration` gives the static closed form, ``k_fit = (g / f_RSC) · (p_RSC / (α p_FSC)) · L_p`` with the
lever arm ``L_p = R_p − Λ J_p Σ w_i R_i / Σ w_i J_i``. Here ``Λ``, the share of the static correction the loop
applies over the exposure, comes from the loop itself: the FSC x channel as a linear discrete system at the
plant step Δt,

* ``x_i(k) = g R_i δθ(k) + g J_i φ(k)`` (roll, FSM tilt φ; ``R_i``, ``J_i`` from the ray trace of the scenario's
  projection),
* the estimate ``e(k) = Σ_i Σ_a h_i(a) x_i(k − a)``: each input's zero-order hold as its expected age
  distribution, ``h_i(a) = P(age = a steps)``, from the camera's frame intervals ``1/f``, ``f ~ N(f̄, σ_f²)``
  redrawn below ``min_rate_hz`` (renewal theory: the age density is ``P(interval > τ) / E[interval]``),
  times the multi-star age weight ``w̃_i exp(−a Δt/τ_d)``, normalised (single-star: the active camera alone),
* the PI and the first-order FSM of ``core.control``: ``φ(k+1) = φ(k) + (1 − e^{−Δt/τ})(−κp e − κi Σ e Δt − φ(k))``,

driven by the scenario's roll from rest (the start-up transient included). So ``Λ = 1`` for a loop that
holds its star exactly, ``Re T(ω)`` for one steady sinusoid (``T`` the loop's complementary sensitivity), and
between the two over a finite exposure. The fit itself adds the regression dilution of the RSC's noise,
``var(r) / (var(r) + c σ_RSC²)``, ``c = 2/3`` where the RSC is the interpolated series (the passive camera
has fewer frames, ``core.flight_analysis.align``) and 1 where it sets the times.

Roll-only disturbances and FSCs on the focal-plane y axis (the RSC scenarios'); single- and multi-star
estimators and the open loop (``loop_closed: false``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .calibration import k_fit_closed_form, lever_arm_mm
from .control import ControllerParams
from .model import camera_params, controller_params, disturbance_modes, scenario_plant_model
from .scenario import Scenario

_TAIL = 1e-12          # hold taps are cut where the age's tail probability falls below this
_SUB = 64              # quadrature points per step for the age distribution


def _normal_cdf(x: float) -> float:
    return 0.5 * (1.0 + math.erf(x / math.sqrt(2.0)))


def hold_ages(rate_hz: float, rate_sigma_hz: float, min_rate_hz: float, dt_s: float) -> tuple[NDArray, float]:
    """Expected zero-order hold of a camera: ``P(age = a steps)``, a = 0, 1, ..., and the mean frame interval [s].

    Frame intervals are ``1/f``, ``f ~ N(rate_hz, rate_sigma_hz²)`` redrawn below ``min_rate_hz`` (a truncated
    normal); a frame is read out at the first plant step at or after its time, so the age in steps at a step is
    ``floor(τ / Δt)`` of the continuous age ``τ``, whose density is ``S(τ) / E[interval]``, ``S(τ)`` the
    probability that an interval exceeds ``τ``.
    """
    lo = _normal_cdf((min_rate_hz - rate_hz) / rate_sigma_hz) if rate_sigma_hz > 0 else 0.0

    def survival(tau: NDArray) -> NDArray:
        with np.errstate(divide="ignore"):
            f = np.where(tau > 0, 1.0 / np.maximum(tau, 1e-300), np.inf)
        if rate_sigma_hz == 0:
            return (tau < 1.0 / rate_hz).astype(float)
        cdf = np.array([_normal_cdf((v - rate_hz) / rate_sigma_hz) if np.isfinite(v) else 1.0 for v in f])
        return np.clip((cdf - lo) / (1.0 - lo), 0.0, 1.0)

    n = int(math.ceil(1.0 / (min_rate_hz * dt_s))) + 1
    tau = (np.arange(n * _SUB) + 0.5) * (dt_s / _SUB)       # midpoint rule over each step's sub-intervals
    mass = survival(tau).reshape(n, _SUB).sum(axis=1) * (dt_s / _SUB)
    mean_interval_s = float(mass.sum())
    p = mass / mean_interval_s
    keep = max(1, int(np.searchsorted(np.cumsum(p), 1.0 - _TAIL)) + 1)
    return p[:keep], mean_interval_s


@dataclass(frozen=True)
class KFitPrediction:
    """The closed form's k_fit of one passive camera over one exposure.

    Attributes
    ----------
    k_fit : float
        What the flight analysis returns: the loop's k_fit times the regression dilution [-].
    k_fit_static : float
        Static closed form (Λ = 1; FSM off: the same as ``k_fit`` but for the dilution) [-].
    k_fit_fsm_off : float
        ``(g / f_RSC) R_p`` (pixel factor included): the passive camera's own roll motion [-].
    lever_arm_mm, lever_arm_static_mm : float
        ``L_p`` with the loop's Λ, and with Λ = 1 [mm].
    lock : float
        Λ [-] (NaN where the static correction is zero: FSM off, or a symmetric multi-star).
    dilution : float
        ``var(r) / (var(r) + c σ_RSC²)`` [-].
    gain, f_rsc_mm, alpha : float
        The scenario's empirical gain [-], RSC focal length [mm] and the analysis's α [-].
    """

    k_fit: float
    k_fit_static: float
    k_fit_fsm_off: float
    lever_arm_mm: float
    lever_arm_static_mm: float
    lock: float
    dilution: float
    gain: float
    f_rsc_mm: float
    alpha: float


def _loop(roll_mm: NDArray, fsm_mm_per_rad: NDArray, taps: dict[int, NDArray], cp: ControllerParams,
          dt_s: float) -> NDArray:
    """x of every FSC [mm], (K, C), for roll-induced x ``roll_mm`` (K, C) and tilt sensitivities (C,) [mm/rad]."""
    steps, n_cam = roll_mm.shape
    x = np.empty_like(roll_mm)
    b = 1.0 - math.exp(-dt_s / cp.tau_s)
    phi = integral = 0.0
    rev = {i: h[::-1].copy() for i, h in taps.items()}
    for k in range(steps):
        x[k] = roll_mm[k] + fsm_mm_per_rad * phi
        e = 0.0
        for i, h in rev.items():
            m = min(len(h), k + 1)
            e += float(np.dot(h[len(h) - m:], x[k - m + 1:k + 1, i]))
        integral += e * dt_s
        phi += b * (-cp.kp_x_rad_per_mm * e - cp.ki_x_rad_per_mm_s * integral - phi)
    return x


def predict_k_fit(scenario: Scenario) -> dict[str, KFitPrediction]:
    """The closed form's k_fit of every camera the flight analysis fits (the passive FSCs; every FSC when none
    is passive), ``{name: KFitPrediction}`` (module notes).

    Raises
    ------
    ValueError
        A scenario this model does not cover: no roll sensor, an estimator other than single or multi.
    """
    plant = scenario_plant_model(scenario)
    if not plant.roll_sensors:
        raise ValueError(f"{scenario.name}: no camera with role roll_sensor (the flight analysis needs the RSC)")
    cams = {c.name: c for c in camera_params(scenario)}
    est = scenario.nodes["estimator"]
    closed = scenario.settings["loop_closed"]
    if closed and est["mode"] not in ("single", "multi"):
        raise ValueError(f"{scenario.name}: estimator mode {est['mode']!r}: the closed form covers single and multi")
    optics = plant.camera_optics
    g = optics.params.empirical_gain
    if not g > 0:
        raise ValueError(f"{scenario.name}: optics_plant.empirical_gain {g}: the cameras see no roll (expected > 0)")
    names = [plant.camera_names[i] for i in plant.traced]
    roll_r = optics.points_mm[:, 1].copy()     # dx/dδθz of the ray trace: the point's y (spec §2: FSCs on y)
    if optics.params.projection == "exact":
        jac = optics.jacobian_mm_per_rad()[:, 0, 1] / g                    # dx/dtilt at each FSC [mm/rad]
    else:
        jac = np.full(len(names), optics.boresight_jacobian_mm_per_rad[0, 1] / g)
    dt = scenario.dt_s
    t = np.arange(scenario.n_steps) * dt
    theta = disturbance_modes(scenario.nodes["disturbance"]).attitude_rad(t)[:, 2]

    holds = {n: hold_ages(cams[n].rate_hz, cams[n].rate_sigma_hz, cams[n].min_rate_hz, dt) for n in cams}
    weights: list[float] | None = None
    taps: dict[int, NDArray] = {}
    if closed:
        if est["mode"] == "single":
            weights = [1.0 if n == est["active_camera"] else 0.0 for n in names]
            taps = {names.index(est["active_camera"]): holds[est["active_camera"]][0]}
        else:
            raw = {}
            for n, w in zip(est["inputs"], est["weights"]):
                h = holds[n][0]
                raw[names.index(n)] = w * h * np.exp(-np.arange(len(h)) * dt / est["decay_s"])
            total = sum(float(v.sum()) for v in raw.values())
            taps = {i: v / total for i, v in raw.items()}
            weights = [float(taps[i].sum()) if i in taps else 0.0 for i in range(len(names))]
        x = _loop(g * roll_r[None, :] * theta[:, None], g * jac, taps, controller_params(scenario), dt)
    else:
        x = g * roll_r[None, :] * theta[:, None]

    rsc = plant.camera_names[plant.roll_sensors[0]]
    f_rsc = float(plant.rsc_mm_per_rad[0])     # RSC image motion per radian of roll: its focal length [mm]
    r = theta * f_rsc / cams[rsc].pixel_mm
    r = r - r.mean()
    var_r = float(np.mean(r * r))
    passive = [n for n in names if cams[n].role == "passive"] or names
    out = {}
    for n in passive:
        i = names.index(n)
        alpha = cams[rsc].pixel_um / cams[n].pixel_um
        xt = x[:, i] / cams[n].pixel_mm / alpha
        k_loop = float(np.dot(xt - xt.mean(), r) / np.dot(r, r))
        c = 2.0 / 3.0 if holds[n][1] > holds[rsc][1] else 1.0
        dil = var_r / (var_r + c * cams[rsc].noise_px ** 2)
        pix = dict(alpha=alpha, rsc_pixel_um=cams[rsc].pixel_um, fsc_pixel_um=cams[n].pixel_um)
        l_static = lever_arm_mm(i, roll_r, jac, weights)
        l_loop = k_loop / k_fit_closed_form(g, 1.0, f_rsc, **pix)
        denom = l_static - roll_r[i]
        lock = (l_loop - roll_r[i]) / denom if abs(denom) > 1e-9 * abs(roll_r[i]) else float("nan")
        out[n] = KFitPrediction(k_loop * dil, k_fit_closed_form(g, l_static, f_rsc, **pix),
                                k_fit_closed_form(g, float(roll_r[i]), f_rsc, **pix), l_loop, l_static, lock, dil,
                                g, f_rsc, alpha)
    return out
