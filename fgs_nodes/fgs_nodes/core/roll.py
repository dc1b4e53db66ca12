"""Roll actuator and its PI roll controller: the ``roll_actuator`` block (off without one).

A two-axis FSM translates the image; it cannot remove the field's rotation about its centre. The roll
actuator does, in one of two places (``architecture``):

* ``derotator`` — a science-camera derotator: it rotates the science field only; the guide stars
  (and so the estimator's roll) do not see it.
* ``roll_stage`` — feedback to the gondola's roll stage: the whole boresight turns, so the guide
  stars, the roll star camera and the science field all see it.

Units. The actuator's angle ``r`` [rad] is an image roll on the focal plane, the unit of
``Estimate.roll_rad`` (positive from +x towards +y, empirical gain included). The plant applies it as a
boresight roll of ``r / g`` subtracted from the disturbance's roll ``δθ_z``, where ``g`` is the plant's
image roll per boresight roll (:func:`image_roll_per_boresight_roll`: the ray trace's, about
``−empirical_gain``): on the science stars' trace alone (derotator) or on every trace (roll stage). The
science field's image roll is then ``ω − r``, ``ω`` the disturbance's.

Controller. The roll error ``e_k`` is the science field's residual image roll as the loop knows it:
``e_k = ω̂_k`` for the roll stage (the estimate already sees the stage) and ``e_k = ω̂_k − r_k`` for the
derotator (the estimate minus the derotator's own applied angle, its encoder). PI:
``r_c,k = kp e_k + ki Σ_{j≤k} e_j Δt``, clipped to ``±range_rad`` with the FSM controller's anti-wind-up
(:func:`fgs_nodes.core.control.pi_update`). While the roll estimate is not valid (``roll_valid``
false, or a non-finite value) the integrator and the command hold.

Actuator. First order with ``bandwidth_hz`` (``τ = 1 / (2π bandwidth_hz)``, exact for a command held over
the step), its step change limited to ``±rate_limit_rad_per_s Δt`` (0: no limit), its angle to
``±range_rad``. The applied angle is that state quantised to ``resolution_rad`` (0: not quantised)
plus white noise of ``noise_rad`` from the seed's ``roll_actuator`` stream, one draw per step (none when
``noise_rad`` is 0). Step order, as the FSM's: the plant uses the applied ``r_k``; after the estimate at
``t_k`` the controller commands ``r_c,k`` and the actuator advances to ``r_{k+1}``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .disturbance import ARCSEC_TO_RAD
from .params import check_fields, resolve

ARCHITECTURES = ("derotator", "roll_stage")
STREAM = "roll_actuator"   # the named random stream of the actuator's noise (core.rng.stream)


@dataclass(frozen=True)
class RollParams:
    """The ``roll_actuator`` block (checked against :data:`fgs_nodes.core.params.SCHEMA`)."""

    architecture: str
    bandwidth_hz: float
    range_rad: float
    rate_limit_rad_per_s: float
    resolution_rad: float
    noise_rad: float
    kp_rad_per_rad: float
    ki_rad_per_rad_s: float

    def __post_init__(self) -> None:
        check_fields(self, "roll_actuator")

    @classmethod
    def from_params(cls, p: dict) -> "RollParams":
        """From a ``roll_actuator`` block (missing keys take the schema's defaults)."""
        v = resolve("roll_actuator", p, keys=("architecture", "bandwidth_hz", "range_rad", "rate_limit_rad_per_s",
                                              "resolution_rad", "noise_rad", "kp_rad_per_rad", "ki_rad_per_rad_s"))
        return cls(**v)

    @property
    def moves_guide_stars(self) -> bool:
        """True when the guide stars see the actuator (roll stage), False when only the science field does."""
        return self.architecture == "roll_stage"


class RollPiState(NamedTuple):
    """The roll controller's integrator ``Σ e Δt`` [rad s] and its last command [rad]."""

    integral_rad_s: float = 0.0
    command_rad: float = 0.0


class RollActuatorState(NamedTuple):
    """The actuator's continuous state and the angle it applies this step [rad] (image roll)."""

    position_rad: float = 0.0
    applied_rad: float = 0.0


def roll_error_rad(params: RollParams, roll_estimate_rad: float, applied_rad: float) -> float:
    """The science field's residual image roll as the loop sees it [rad] (the module docstring)."""
    return roll_estimate_rad if params.moves_guide_stars else roll_estimate_rad - applied_rad


def roll_pi_update(params: RollParams, state: RollPiState, roll_valid: bool, roll_estimate_rad: float,
                   applied_rad: float, dt_s: float) -> RollPiState:
    """One PI step of the roll controller; holds (returns ``state``) without a valid, finite roll estimate."""
    if not roll_valid or not math.isfinite(roll_estimate_rad):
        return state
    e = roll_error_rad(params, roll_estimate_rad, applied_rad)
    integ = state.integral_rad_s + e * dt_s
    lim = params.range_rad
    cmd = params.kp_rad_per_rad * e + params.ki_rad_per_rad_s * integ
    if abs(cmd) > lim and (cmd > 0) == (e > 0) and e != 0.0:   # integrating would push further out
        integ = state.integral_rad_s
        cmd = params.kp_rad_per_rad * e + params.ki_rad_per_rad_s * integ
    return RollPiState(integ, min(max(cmd, -lim), lim))


def applied_rad(params: RollParams, position_rad: float, noise: float) -> float:
    """The applied angle of a position [rad]: quantised to ``resolution_rad``, plus ``noise_rad × noise``."""
    r = position_rad
    if params.resolution_rad > 0.0:
        r = round(r / params.resolution_rad) * params.resolution_rad
    if params.noise_rad > 0.0:
        r = r + params.noise_rad * noise
    return r


class RollActuator:
    """The actuator of one run: its state and its noise stream (the engine and the node share it).

    Parameters
    ----------
    params : RollParams
    rng : numpy.random.Generator
        The seed's :data:`STREAM`; drawn once per step while ``noise_rad`` > 0.
    """

    def __init__(self, params: RollParams, rng: np.random.Generator):
        self.params = params
        self.rng = rng
        self.state = RollActuatorState(0.0, applied_rad(params, 0.0, self._draw()))

    def _draw(self) -> float:
        return float(self.rng.standard_normal()) if self.params.noise_rad > 0.0 else 0.0

    def advance(self, command_rad: float, dt_s: float) -> RollActuatorState:
        """Advance one step under ``command_rad`` held over it; returns (and keeps) the state at ``t_{k+1}``."""
        p = self.params
        x = self.state.position_rad
        dx = (1.0 - math.exp(-2.0 * math.pi * p.bandwidth_hz * dt_s)) * (command_rad - x)
        if p.rate_limit_rad_per_s > 0.0:
            lim = p.rate_limit_rad_per_s * dt_s
            dx = min(max(dx, -lim), lim)
        x = min(max(x + dx, -p.range_rad), p.range_rad)
        self.state = RollActuatorState(x, applied_rad(p, x, self._draw()))
        return self.state


def initial_applied_rad(params: RollParams, seed: int) -> float:
    """``r_0`` [rad]: the applied angle at step 0, the actuator at rest plus the first draw of the seed's
    :data:`STREAM` (what the engine's :class:`RollActuator` starts from; the node graph's plant applies it before
    any ``RollState`` can exist)."""
    from .rng import stream
    return RollActuator(params, stream(seed, STREAM)).state.applied_rad


def image_roll_per_boresight_roll(optics_params, points_mm) -> float:
    """``g`` [rad/rad]: the image roll of the equal-weight rigid fit at ``points_mm`` per boresight roll
    (:func:`fgs_nodes.core.kalman.image_jacobians`, empirical gain included; about ``−empirical_gain``)."""
    from .kalman import image_jacobians
    g = float(image_jacobians(optics_params, points_mm)[0][2, 2])
    if not (math.isfinite(g) and g != 0.0):
        raise ValueError("roll_actuator: the plant shows no image roll per boresight roll (empirical_gain 0?): "
                         "the actuator's image roll has no boresight equivalent")
    return g


def corrected_attitude(attitude_rad, correction_rad: float):
    """``attitude_rad`` (pitch, cross-pitch, roll) [rad] with ``correction_rad`` of boresight roll taken off."""
    return [attitude_rad[0], attitude_rad[1], attitude_rad[2] - correction_rad]


def roll_metrics(t_s, applied_rad, roll_estimate_rad, roll_valid, science_truth_mm, plate_scale_arcsec_per_mm: float,
                 scenario, disturbance_roll_rad, boresight_per_image: float) -> dict:
    """The roll loop's figures over the evaluated steps (``t_s >= settle_s``, as the metrics'), JSON-ready.

    ``travel_rad`` the largest ``|r|`` [rad] and ``rate_max_rad_per_s`` the largest ``|Δr| / Δt`` of the applied
    angle; ``estimate_rms_rad`` the rms of the valid roll estimates (the residual for the roll stage, the
    disturbance's image roll for the derotator); ``sigma_sci_translation_only_arcsec`` σ̄_sci of the science
    stars' mean motion (what is left with no field rotation at all).

    The roll residual, the science field's true roll after the actuator: the boresight roll the science stars'
    trace takes, ``δθ_z − r / g`` (the disturbance's roll ``disturbance_roll_rad`` less the actuator's angle
    times ``boresight_per_image`` = ``1 / g``; for the derotator on the science trace alone, for the roll stage
    the boresight roll that remains), and as image roll ``ω − r``. ``residual_rms_rad`` [rad] (image roll, the
    unit of the angles above) and ``residual_boresight_rms_arcsec`` [arcsec] (gondola roll, the unit of the
    disturbance's ``roll_amplitudes_arcsec``) are their rms about the mean, as the metrics' (spec §8), over the
    evaluated steps whose disturbance roll is known (finite; None when none is, and ``estimate_rms_rad`` None when
    no evaluated step has a valid roll estimate).
    """
    from .metrics import sigma_sci
    dt = scenario.dt_s
    keep = np.asarray(t_s) >= scenario.settings["settle_s"] - 1e-12
    r = np.asarray(applied_rad, float)[keep]
    est = np.asarray(roll_estimate_rad, float)[keep & np.asarray(roll_valid, bool)]
    sci = np.asarray(science_truth_mm, float)[keep]
    resid = np.asarray(disturbance_roll_rad, float)[keep] - r * boresight_per_image   # [rad] boresight roll
    resid = resid[np.isfinite(resid)]
    return {"architecture": scenario.nodes["roll_actuator"]["architecture"],
            "travel_rad": float(np.max(np.abs(r))), "rate_max_rad_per_s": float(np.max(np.abs(np.diff(r))) / dt),
            "estimate_rms_rad": float(np.sqrt(np.mean(est ** 2))) if len(est) else None,
            "sigma_sci_translation_only_arcsec": sigma_sci(sci.mean(axis=1, keepdims=True), plate_scale_arcsec_per_mm),
            "residual_rms_rad": float(np.std(resid / boresight_per_image)) if len(resid) else None,
            "residual_boresight_rms_arcsec": float(np.std(resid) / ARCSEC_TO_RAD) if len(resid) else None}
