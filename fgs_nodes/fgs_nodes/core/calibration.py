"""The flight analysis's coupling k_fit in closed form (static part), and the empirical gain it calibrates.

Roll δθ about the boresight moves a focal-plane point at ``y`` along x by ``g·R·δθ`` (``R = y`` from the ray
trace, ``g`` the empirical gain); the FSM's tilt moves it by ``g·J·φ`` (``J`` [mm/rad] the point's sensitivity,
the same everywhere with the uniform projection, ±12 % across SuperBIT's baseline with the exact one). The
roll star camera sees ``f_RSC·δθ`` with no gain. So the flight analysis (spec §9) fits, for a passive FSC ``p``::

    k_fit = (g / f_RSC) · (p_RSC / (α · p_FSC)) · L_p,      L_p = R_p − Λ · J_p · Σ w_i R_i / Σ w_i J_i

``α`` the analysis's pixel ratio (it cancels the pixel factor when it is the true RSC/FSC pixel ratio, as in
``core.flight_analysis.pixel_ratio``), ``w_i`` the estimator's weights over its inputs, and ``Λ`` how much of
the static correction the loop applies over the exposure (1: a full lock; ``core.coupling`` computes it from
the loop). The lever arm ``L_p`` by loop state, two FSCs at ±l/2:

* FSM off: ``L_p = R_p = l/2``.
* locked on one star ``a`` (single-star, Λ = 1): ``L_p = (l/2)(1 + J_p/J_a)``; ``l`` with the uniform
  projection, the rigid geometry of the spec's ``k_geo = l / f_RSC ≈ 0.135``.
* multi-star, equal weights: ``Σ w_i R_i = 0``, so ``L_p = l/2`` for either projection.

This module is that static closed form and the calibration it gives: ``g = |k_fit|_flight · f_RSC / L`` for
the loop state and geometry of the flight (a scenario's ``calibration:`` block, ``params.CALIBRATION_SETTINGS``).
"""
from __future__ import annotations

import math
from typing import Mapping, Sequence

ARCSEC_TO_RAD = math.pi / (180.0 * 3600.0)


def rsc_focal_length_mm(pixel_um: float, arcsec_per_px: float) -> float:
    """f_RSC [mm] = RSC pixel / RSC plate scale (spec §2: 3.45 µm at 2.37″/px, ≈300 mm)."""
    return pixel_um * 1e-3 / (arcsec_per_px * ARCSEC_TO_RAD)


def lever_arm_mm(passive: int, roll_mm_per_rad: Sequence[float], fsm_mm_per_rad: Sequence[float],
                 weights: Sequence[float] | None, lock: float = 1.0) -> float:
    """``L_p = R_p − Λ J_p Σ w_i R_i / Σ w_i J_i`` [mm] (module notes).

    Parameters
    ----------
    passive : int
        Index of the passive camera ``p``.
    roll_mm_per_rad : sequence of float
        ``R_i``: each FSC's x motion per radian of roll, without the gain [mm/rad] (= its y position).
    fsm_mm_per_rad : sequence of float
        ``J_i``: each FSC's x motion per radian of FSM tilt, without the gain [mm/rad].
    weights : sequence of float or None
        The estimator's weight of each FSC (single-star: 1 for the active camera, 0 elsewhere); None: FSM off.
    lock : float
        Λ, the share of the static correction the loop applies (1: locked).
    """
    r_p = float(roll_mm_per_rad[passive])
    if weights is None:
        return r_p
    sw_r = math.fsum(w * r for w, r in zip(weights, roll_mm_per_rad))
    sw_j = math.fsum(w * j for w, j in zip(weights, fsm_mm_per_rad))
    return r_p - lock * float(fsm_mm_per_rad[passive]) * sw_r / sw_j


def k_fit_closed_form(gain: float, lever_arm_mm_: float, f_rsc_mm: float, *, alpha: float = 1.0,
                      rsc_pixel_um: float = 1.0, fsc_pixel_um: float = 1.0) -> float:
    """``k_fit = (g / f_RSC) · (p_RSC / (α p_FSC)) · L`` [-] (module notes; the pixel factor is 1 when α is the
    true pixel ratio)."""
    return gain * lever_arm_mm_ / f_rsc_mm * (rsc_pixel_um / (alpha * fsc_pixel_um))


def flight_lever_arm_mm(loop: str, separation_mm: float) -> float:
    """The rigid-geometry lever arm [mm] of a passive FSC in the flight's loop state: ``single`` (locked on the
    other FSC's star) ``l``; ``fsm_off`` and ``multi`` (equal weights) ``l/2``."""
    if loop == "single":
        return separation_mm
    if loop in ("fsm_off", "multi"):
        return separation_mm / 2.0
    raise ValueError(f"flight_loop: expected single, fsm_off or multi, got {loop!r}")


def k_geo(block: Mapping) -> float:
    """k_fit per unit gain [-] of the flight configuration of a ``calibration:`` block: ``L / f_RSC``."""
    f = rsc_focal_length_mm(block["flight_rsc_pixel_um"], block["flight_rsc_arcsec_per_px"])
    return flight_lever_arm_mm(block["flight_loop"], block["flight_fsc_separation_mm"]) / f


def flight_gain(block: Mapping) -> float:
    """The empirical gain [-] that gives the flight's |k_fit| in its configuration: ``|k_fit| / k_geo``."""
    return abs(float(block["flight_k_fit"])) / k_geo(block)
