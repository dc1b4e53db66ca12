"""The guider's modes of one camera: ACQUIRE, TRACK, LOST (issue 16), a step function on explicit state.

Flight guiders do not only track. JWST's FGS steps ID -> ACQ -> TRK; PHD2's guider counts missed frames
per star, checks the star's flux and re-acquires after a loss. This is that cycle, per camera, on the
frame's *measured* SNR and flux (:func:`fgs_nodes.core.camera.read_out` draws them; photometric cameras
only) and its centroid::

    ACQUIRE --N frames co-added, SNR_N >= acquire_snr_min--> TRACK
    ACQUIRE --SNR_N below, or an unusable frame--> ACQUIRE (starts over)
    ACQUIRE --a flux off the acquisition's mean by > flux_change_max--> ACQUIRE (from this frame)
    TRACK   --a good frame--> TRACK (misses = 0)
    TRACK   --a miss--> TRACK, the frame invalid (misses + 1)
    TRACK   --the K-th miss in a row--> LOST
    LOST    --the next frame--> ACQUIRE

* **Co-added SNR.** N frames of equal noise co-add to ``SNR_N = (sum of SNR_i) / sqrt(N)``: the signals
  add, the independent noises add in quadrature (``sigma_N = sqrt(N) sigma``). The frame that completes
  a successful acquisition is the first TRACK frame; the acquisition's mean measured flux becomes the
  reference the flux check holds later frames against.
* **A miss** (a TRACK frame the loop does not use): a frame without a usable star (a dropout, a
  ``star_lost_intervals_s`` interval, saturated, off the detector), a measured SNR below
  ``track_snr_min``, a measured flux off the reference by more than ``flux_change_max`` (a fraction),
  or, with ``jump_gate_px > 0``, a centroid farther than the gate from the last tracked one.
* Only TRACK frames that are not misses are valid, so the estimator holds the last good centroid and,
  once no input has one young enough, reports no estimate: the controller holds its command while no
  camera tracks (``core.control.pi_update``).

Without ``guiding_modes`` every frame is TRACK and its validity is the camera's own (:func:`update`
returns it unchanged), so a run is the one before this module.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from .params import check_fields, resolve, schema_fields

MODES = ("track", "acquire", "lost")
"""Guiding modes by code (= ``fgs_msgs/Centroid`` ``MODE_*``; TRACK is 0, the value of a camera without modes)."""
MODE_CODES = {name: code for code, name in enumerate(MODES)}


@dataclass(frozen=True)
class GuidingParams:
    """The guider's switch and thresholds: the ``fsc_camera`` keys of the same names (units, defaults and
    ranges in :data:`fgs_nodes.core.params.SCHEMA`; checked against it on construction). A camera's
    :attr:`fgs_nodes.core.camera.CameraParams.guiding`."""

    guiding_modes: bool
    acquire_frames: int
    acquire_snr_min: float
    track_snr_min: float
    flux_change_max: float
    jump_gate_px: float
    lost_after_frames: int

    def __post_init__(self) -> None:
        check_fields(self, "fsc_camera")

    @classmethod
    def from_params(cls, p: dict) -> "GuidingParams":
        """From a camera block (missing keys take the schema's defaults)."""
        return cls(**resolve("fsc_camera", p, keys=schema_fields(cls, "fsc_camera")))


class GuideState(NamedTuple):
    """Explicit guider state.

    Attributes
    ----------
    mode : str
        One of :data:`MODES`: the mode the last frame left the guider in.
    acq_frames : int
        Frames co-added so far in the current acquisition.
    acq_snr_sum : float
        [-] Sum of their measured SNRs.
    acq_flux_sum_e : float
        [e-] Sum of their measured fluxes.
    flux_ref_e : float
        [e-] The last acquisition's mean measured flux (0 before any).
    misses : int
        Misses in a row in TRACK.
    last_x_px, last_y_px : float
        [px] The last tracked centroid (for the jump gate; meaningful when ``has_last``).
    has_last : bool
    """

    mode: str = "acquire"
    acq_frames: int = 0
    acq_snr_sum: float = 0.0
    acq_flux_sum_e: float = 0.0
    flux_ref_e: float = 0.0
    misses: int = 0
    last_x_px: float = 0.0
    last_y_px: float = 0.0
    has_last: bool = False


def initial_state(params: GuidingParams) -> GuideState:
    """ACQUIRE with nothing co-added when the modes run; TRACK (for good) when they do not."""
    return GuideState(mode="acquire" if params.guiding_modes else "track")


def update(params: GuidingParams, state: GuideState, *, usable: bool, snr: float, flux_e: float, x_px: float,
           y_px: float) -> tuple[str, bool, GuideState]:
    """One frame through the guider.

    Parameters
    ----------
    params : GuidingParams
    state : GuideState
    usable : bool
        The frame has a star the camera could centroid (the camera's own validity: no dropout, not in a
        star-lost interval, not saturated, on the detector).
    snr : float
        [-] The frame's measured SNR.
    flux_e : float
        [e-] The frame's measured star flux.
    x_px, y_px : float
        [px] The measured centroid.

    Returns
    -------
    mode : str
        The frame's mode (:data:`MODES`).
    valid : bool
        Whether the loop may use the frame: a TRACK frame that is not a miss.
    state : GuideState
    """
    if not params.guiding_modes:
        return "track", usable, state
    if state.mode in ("acquire", "lost"):
        if not usable:    # nothing to co-add: the acquisition starts over
            return "acquire", False, GuideState(mode="acquire", flux_ref_e=state.flux_ref_e)
        keep = state.mode == "acquire" and state.acq_frames > 0
        if keep:    # the flux changed within the acquisition (or there is none): start over from this frame
            mean = state.acq_flux_sum_e / state.acq_frames
            keep = mean > 0.0 and abs(flux_e / mean - 1.0) <= params.flux_change_max
        n = (state.acq_frames if keep else 0) + 1
        snr_sum = (state.acq_snr_sum if keep else 0.0) + snr
        flux_sum = (state.acq_flux_sum_e if keep else 0.0) + flux_e
        if n < params.acquire_frames:
            return "acquire", False, GuideState("acquire", n, snr_sum, flux_sum, state.flux_ref_e)
        if snr_sum / math.sqrt(n) >= params.acquire_snr_min:   # found: this frame is the first tracked one
            return "track", True, GuideState("track", flux_ref_e=flux_sum / n, last_x_px=x_px, last_y_px=y_px,
                                             has_last=True)
        return "acquire", False, GuideState(mode="acquire", flux_ref_e=state.flux_ref_e)
    miss = (not usable or snr < params.track_snr_min
            or (state.flux_ref_e > 0.0 and abs(flux_e / state.flux_ref_e - 1.0) > params.flux_change_max)
            or (params.jump_gate_px > 0.0 and state.has_last
                and math.hypot(x_px - state.last_x_px, y_px - state.last_y_px) > params.jump_gate_px))
    if not miss:
        return "track", True, state._replace(misses=0, last_x_px=x_px, last_y_px=y_px, has_last=True)
    misses = state.misses + 1
    if misses >= params.lost_after_frames:
        return "lost", False, GuideState(mode="lost", flux_ref_e=state.flux_ref_e)
    return "track", False, state._replace(misses=misses)
