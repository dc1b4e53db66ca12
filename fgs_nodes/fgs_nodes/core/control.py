"""PI controller per focal-plane axis and first-order FSM actuator (spec §6)."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from .params import check_fields, resolve


@dataclass(frozen=True)
class ControllerParams:
    """Frozen PI gains (already multiplied by ``gain_scale``) and FSM parameters
    (``fsm_controller`` in :data:`fgs_nodes.core.params.SCHEMA`; checked against it)."""

    kp_x_rad_per_mm: float
    kp_y_rad_per_mm: float
    ki_x_rad_per_mm_s: float
    ki_y_rad_per_mm_s: float
    tau_s: float
    limit_rad: float

    def __post_init__(self) -> None:
        check_fields(self, "fsm_controller")

    @classmethod
    def from_params(cls, p: dict) -> "ControllerParams":
        """From an ``fsm_controller`` block (missing keys take the schema's defaults)."""
        v = resolve("fsm_controller", p, keys=("kp_x_rad_per_mm", "kp_y_rad_per_mm", "ki_x_rad_per_mm_s",
                                                "ki_y_rad_per_mm_s", "gain_scale", "tau_s", "limit_rad"))
        g = v["gain_scale"]
        return cls(g * v["kp_x_rad_per_mm"], g * v["kp_y_rad_per_mm"], g * v["ki_x_rad_per_mm_s"],
                   g * v["ki_y_rad_per_mm_s"], v["tau_s"], v["limit_rad"])


class PiState(NamedTuple):
    """Integrators ``Σ ĉ Δt`` [mm s] and the last command [rad]."""

    integral_x_mm_s: float = 0.0
    integral_y_mm_s: float = 0.0
    tip_rad: float = 0.0
    tilt_rad: float = 0.0


class FsmState(NamedTuple):
    """Applied FSM angles [rad]."""

    tip_rad: float = 0.0
    tilt_rad: float = 0.0


def pi_update(params: ControllerParams, state: PiState, valid: bool, x_mm: float, y_mm: float,
              dt_s: float) -> PiState:
    """One PI step.

    ``θ_k = κp,y ĉ_y + κi,y Σ_{j≤k} ĉ_y Δt`` and ``φ_k = −κp,x ĉ_x − κi,x Σ_{j≤k} ĉ_x Δt``;
    with no valid estimate, or a non-finite one, the integrators and the command hold.
    Commands are clipped to ``±limit_rad``; while an axis is clipped, its integrator does
    not accumulate error that drives it further into the limit (anti-wind-up by clamping),
    so the loop recovers as soon as the error turns. Away from the limit the arithmetic
    is exactly the unclamped PI's.
    """
    if not valid or not (math.isfinite(x_mm) and math.isfinite(y_mm)):
        return state
    ix = state.integral_x_mm_s + x_mm * dt_s
    iy = state.integral_y_mm_s + y_mm * dt_s
    lim = params.limit_rad
    tip = params.kp_y_rad_per_mm * y_mm + params.ki_y_rad_per_mm_s * iy
    tilt = -params.kp_x_rad_per_mm * x_mm - params.ki_x_rad_per_mm_s * ix
    if abs(tip) > lim and (tip > 0) == (y_mm > 0) and y_mm != 0.0:  # integrating would push further out
        iy = state.integral_y_mm_s
        tip = params.kp_y_rad_per_mm * y_mm + params.ki_y_rad_per_mm_s * iy
    if abs(tilt) > lim and (tilt > 0) == (x_mm < 0) and x_mm != 0.0:
        ix = state.integral_x_mm_s
        tilt = -params.kp_x_rad_per_mm * x_mm - params.ki_x_rad_per_mm_s * ix
    return PiState(ix, iy, min(max(tip, -lim), lim), min(max(tilt, -lim), lim))


def fsm_update(params: ControllerParams, state: FsmState, tip_cmd_rad: float, tilt_cmd_rad: float,
               dt_s: float) -> FsmState:
    """First-order actuator ``τ u̇ + u = u_c`` over one step, exact for a command held over the step."""
    a = 1.0 - math.exp(-dt_s / params.tau_s)
    return FsmState(state.tip_rad + a * (tip_cmd_rad - state.tip_rad),
                    state.tilt_rad + a * (tilt_cmd_rad - state.tilt_rad))
