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
    with no valid estimate the integrators and the command hold. Commands are
    clipped to ``±limit_rad``.
    """
    if not valid:
        return state
    ix = state.integral_x_mm_s + x_mm * dt_s
    iy = state.integral_y_mm_s + y_mm * dt_s
    lim = params.limit_rad
    tip = min(max(params.kp_y_rad_per_mm * y_mm + params.ki_y_rad_per_mm_s * iy, -lim), lim)
    tilt = min(max(-params.kp_x_rad_per_mm * x_mm - params.ki_x_rad_per_mm_s * ix, -lim), lim)
    return PiState(ix, iy, tip, tilt)


def fsm_update(params: ControllerParams, state: FsmState, tip_cmd_rad: float, tilt_cmd_rad: float,
               dt_s: float) -> FsmState:
    """First-order actuator ``τ u̇ + u = u_c`` over one step, exact for a command held over the step."""
    a = 1.0 - math.exp(-dt_s / params.tau_s)
    return FsmState(state.tip_rad + a * (tip_cmd_rad - state.tip_rad),
                    state.tilt_rad + a * (tilt_cmd_rad - state.tilt_rad))
