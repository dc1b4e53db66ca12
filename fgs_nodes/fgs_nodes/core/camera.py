"""Focal-plane star cameras: asynchronous frame schedule, exposure, readout.

A camera splits exposure from readout: :func:`integrate` accumulates the true
displacement while the shutter is open, :func:`read_out` turns the accumulated
signal into a noisy centroid and schedules the next frame. Both are step
functions on an explicit :class:`CameraState`.

The centroid noise per axis is the block's ``noise_px`` (``noise_model: fixed``, the study's), or,
with ``noise_model: photometric``, the Cramér-Rao centroid noise of the frame's photometric budget
(:func:`fgs_nodes.core.photometry.frame_budget`: guide star, aperture, throughput, exposure, PSF,
read noise, dark current, sky), and a saturated frame (brightest pixel above ``full_well_e``) is
flagged invalid. Either way the draws are the same (:func:`read_out`), so a photometric camera gives
the frames of a fixed one with ``noise_px`` equal to its computed noise.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from . import guiding, photometry
from .params import ROLES, check_fields, resolve, schema_fields

ROLE_CODES = {name: code for code, name in enumerate(ROLES)}  # = fgs_msgs/Centroid ROLE_* (tested)
TIME_EPS_S = 1e-9  # [s] tolerance when comparing a step time with a frame time


@dataclass(frozen=True)
class CameraParams:
    """Frozen parameters of one camera (``fsc_camera`` in :data:`fgs_nodes.core.params.SCHEMA`: units,
    defaults and ranges there; every field is checked against it on construction)."""

    name: str
    camera_id: int
    role: str
    position_x_mm: float
    position_y_mm: float
    pixel_um: float
    rate_hz: float
    rate_sigma_hz: float
    noise_px: float
    min_rate_hz: float
    exposure_s: float
    start_offset_s: float
    dropout_probability: float
    detector_width_px: int
    detector_height_px: int
    star_lost_intervals_s: tuple[float, ...]
    star_lost_mode: str
    noise_model: str
    guide_star_mag: float
    guide_star_color_mag: float
    star_photon_rate_per_s_m2: float
    band_zero_point_photons_per_s_m2: float
    aperture_diameter_m: float
    central_obstruction: float
    throughput: float
    quantum_efficiency: float
    pixel_scale_arcsec_per_px: float
    psf_model: str
    psf_sigma_arcsec: float
    wavelength_nm: float
    read_noise_e: float
    dark_current_e_per_s: float
    sky_mag_per_arcsec2: float
    full_well_e: float
    roi_width_px: int
    roi_height_px: int
    pixel_rate_px_per_s: float
    readout_overhead_s: float
    snr_aperture_radius_fwhm: float
    processing_latency_s: float
    flux_events: tuple[float, ...]
    guiding: guiding.GuidingParams    # the guider's keys (guiding_modes, acquire_frames, ...)

    def __post_init__(self) -> None:
        object.__setattr__(self, "star_lost_intervals_s", tuple(self.star_lost_intervals_s))
        object.__setattr__(self, "flux_events", tuple(self.flux_events))
        check_fields(self, "fsc_camera")
        budget = None
        block = {f: getattr(self, f) for f in schema_fields(type(self), "fsc_camera")}
        if self.noise_model == "photometric":
            bad = photometry.problems(block)
            if bad:
                raise ValueError(f"fsc_camera.{bad[0][0]}: {bad[0][1]}")
            budget = photometry.frame_budget(block)
        elif self.guiding.guiding_modes or self.flux_events:
            raise ValueError(f"fsc_camera.{'guiding_modes' if self.guiding.guiding_modes else 'flux_events'}: "
                             f"needs noise_model: photometric, got {self.noise_model}")
        # not fields: derived, so eq and repr stay the fields'
        object.__setattr__(self, "_photometry", budget)
        object.__setattr__(self, "_block", block)
        object.__setattr__(self, "_budgets", {1.0: budget})

    @property
    def pixel_mm(self) -> float:
        return self.pixel_um * 1e-3

    @property
    def budget(self) -> photometry.FrameBudget | None:
        """The frame's photometric budget (``noise_model: photometric``; None with ``fixed``)."""
        return self._photometry

    def budget_at(self, flux_scale: float) -> photometry.FrameBudget | None:
        """The photometric budget with the star's flux times ``flux_scale`` (a ``flux_events`` factor;
        computed once per factor); None with the fixed noise model."""
        b = self._budgets.get(flux_scale)
        if b is None and self._photometry is not None:
            b = self._budgets[flux_scale] = photometry.frame_budget(self._block, flux_scale=flux_scale)
        return b

    @property
    def latency_s(self) -> float:
        """[s] end of exposure to publication: the ROI readout time (photometric) plus ``processing_latency_s``."""
        return (self._photometry.readout_s if self._photometry is not None else 0.0) + self.processing_latency_s

    @property
    def centroid_noise_px(self) -> float:
        """[px] centroid noise sigma per axis: ``noise_px``, or the photometric budget's ``centroid_sigma_px``."""
        return self.noise_px if self._photometry is None else self._photometry.centroid_sigma_px

    @property
    def saturated(self) -> bool:
        """True when the photometric budget's brightest pixel is above ``full_well_e`` (never with ``fixed``)."""
        return self._photometry is not None and self._photometry.saturated

    @classmethod
    def from_params(cls, name: str, p: dict) -> "CameraParams":
        """From a camera block (``fsc_camera`` keys; missing ones take the schema's defaults)."""
        return cls(name=name, **resolve("fsc_camera", p, keys=schema_fields(cls, "fsc_camera")),
                   guiding=guiding.GuidingParams.from_params(p))


class CameraState(NamedTuple):
    """Explicit camera state.

    Attributes
    ----------
    next_readout_s : float
        Time of the next readout [s].
    frame_seq : int
        Frames read out so far.
    sum_x_mm, sum_y_mm : float
        Accumulated true displacement over the current exposure [mm].
    n_samples : int
        Samples accumulated in the current exposure.
    exposure_start_s : float
        First sample time of the current exposure [s] (NaN before any).
    guide : GuideState
        The guider's state (:mod:`fgs_nodes.core.guiding`; carried from frame to frame).
    """

    next_readout_s: float
    frame_seq: int = 0
    sum_x_mm: float = 0.0
    sum_y_mm: float = 0.0
    n_samples: int = 0
    exposure_start_s: float = float("nan")
    guide: guiding.GuideState = guiding.GuideState(mode="track")


class Centroid(NamedTuple):
    """One readout (mirrors ``fgs_msgs/Centroid``; ``available_s`` is when it is published)."""

    camera_id: int
    role: str
    frame_seq: int
    valid: bool
    x_px: float
    y_px: float
    x_mm: float
    y_mm: float
    stamp_s: float
    exposure_start_s: float
    exposure_s: float
    mode: str = "track"          # guiding.MODES
    snr: float = 0.0             # [-] 0 = not computed (fixed noise model)
    flux_e: float = 0.0          # [e-] 0 = not computed
    available_s: float = 0.0     # [s] stamp + latency_s: published at the first step at or after it


MODE_CODES = guiding.MODE_CODES


def guide_stream(name: str) -> str:
    """The name of camera ``name``'s guider stream (``core.rng.stream``): measured SNR and flux draws."""
    return f"camera/{name}/guiding"


def flux_factor(params: CameraParams, t_s: float) -> float:
    """[-] The star's flux factor at ``t_s`` [s]: the ``flux_events`` factor whose ``[t_start, t_end)`` holds
    ``t_s``, else 1."""
    ev = params.flux_events
    for i in range(0, len(ev) - 2, 3):
        if ev[i] - TIME_EPS_S <= t_s < ev[i + 1] - TIME_EPS_S:
            return ev[i + 2]
    return 1.0


def delay_steps(params: CameraParams, dt_s: float) -> int:
    """Steps of ``dt_s`` [s] from a frame's readout step to the step it is published at (:func:`published`:
    the first step at or after stamp + :attr:`CameraParams.latency_s`)."""
    return math.ceil(max(params.latency_s - TIME_EPS_S, 0.0) / dt_s)


def published(c: Centroid, t_s: float) -> bool:
    """True when the step at ``t_s`` [s] is at or after the centroid's publication time ``available_s``."""
    return t_s >= c.available_s - TIME_EPS_S


def describe_noise(params: CameraParams) -> str:
    """One line on the camera's centroid noise, for logs: fixed, or the photometric budget's figures."""
    b = params.budget
    if b is None:
        return f"{params.noise_px:g} px noise"
    return (f"photometric noise {b.centroid_sigma_px:.4g} px ({b.star_e:.4g} e-, SNR {b.snr:.4g}, peak "
            f"{b.peak_e:.4g} of {params.full_well_e:g} e-{', SATURATED' if b.saturated else ''}; "
            f"max {b.max_frame_rate_hz:.4g} Hz)")


def initial_state(params: CameraParams) -> CameraState:
    """The camera before its first frame: first readout at ``start_offset_s``; the guider in ACQUIRE when
    its modes run."""
    return CameraState(next_readout_s=params.start_offset_s, guide=guiding.initial_state(params.guiding))


def is_exposing(params: CameraParams, state: CameraState, t_s: float) -> bool:
    """True when a sample at ``t_s`` belongs to the current exposure (window ending at the readout)."""
    return t_s >= state.next_readout_s - params.exposure_s - TIME_EPS_S


def readout_due(state: CameraState, t_s: float) -> bool:
    """True when the step at ``t_s`` is the first at or after the scheduled readout."""
    return t_s >= state.next_readout_s - TIME_EPS_S


def integrate(params: CameraParams, state: CameraState, t_s: float, x_mm: float, y_mm: float) -> CameraState:
    """Accumulate one sample of the true displacement if the shutter is open at ``t_s``."""
    if not is_exposing(params, state, t_s):
        return state
    start = t_s if state.n_samples == 0 else state.exposure_start_s
    return CameraState(state.next_readout_s, state.frame_seq, state.sum_x_mm + x_mm, state.sum_y_mm + y_mm,
                       state.n_samples + 1, start, state.guide)


def star_lost(params: CameraParams, t_s: float) -> bool:
    """True when ``t_s`` [s] lies in one of the camera's ``star_lost_intervals_s`` (``[start, end)``)."""
    iv = params.star_lost_intervals_s
    return any(iv[i] - TIME_EPS_S <= t_s < iv[i + 1] - TIME_EPS_S for i in range(0, len(iv) - 1, 2))


def on_detector(params: CameraParams, x_px: float, y_px: float) -> bool:
    """True when a centroid at ``(x_px, y_px)`` [px] from the camera centre lies on the detector."""
    return abs(x_px) <= 0.5 * params.detector_width_px and abs(y_px) <= 0.5 * params.detector_height_px


def draw_interval_s(params: CameraParams, rng: np.random.Generator) -> float:
    """Time to the next frame, ``1/f`` with ``f ~ N(rate_hz, rate_sigma_hz²)`` redrawn below ``min_rate_hz``."""
    while True:
        f = params.rate_hz + params.rate_sigma_hz * rng.standard_normal()
        if f >= params.min_rate_hz:
            return 1.0 / f


def frame_draws(params: CameraParams, rng: np.random.Generator) -> tuple[np.ndarray, bool, float]:
    """One frame's draws from the camera's stream ``rng``, in :func:`read_out`'s order: the x and y standard normals
    (2,) (times the centroid noise: the frame's noise [px]), whether the frame drops out (a uniform draw below
    ``dropout_probability``, drawn only when it is above 0), the interval to the next frame [s]
    (:func:`draw_interval_s`)."""
    z = rng.standard_normal(2)
    dropped = params.dropout_probability > 0.0 and rng.random() < params.dropout_probability
    return z, dropped, draw_interval_s(params, rng)


def read_out(params: CameraParams, state: CameraState, t_s: float, rng: np.random.Generator,
             guide_rng: np.random.Generator | None = None) -> tuple[Centroid | None, CameraState]:
    """Read the exposure out as a centroid and schedule the next frame.

    The centroid is the mean of the true displacement over the exposure's samples (the motion blur of a
    star moving during the exposure: :func:`integrate` adds the plant's truth at every step the shutter
    is open), plus noise. It is stamped ``t_s`` (the end of the exposure) and published at
    ``available_s = t_s + latency_s`` (:attr:`CameraParams.latency_s`: the ROI readout and the
    processing), i.e. at the first step at or after it (:func:`published`).

    Draw order from ``rng`` (fixed, so every process reproduces it; :func:`frame_draws`): x noise,
    y noise (standard normals times the centroid noise: ``noise_px``, or the photometric budget's at the
    frame's flux factor, :func:`flux_factor`), the dropout draw when ``dropout_probability > 0``, the next
    interval. With ``guiding_modes``, one more standard normal from ``guide_rng`` (the camera's
    ``camera/<name>/guiding`` stream, so ``rng``'s draws are those of a camera without modes) gives the
    measured SNR ``snr + n`` and flux ``N (1 + n / snr)`` the guider (:mod:`fgs_nodes.core.guiding`) acts
    on; without the modes a photometric frame reports its budget's SNR and flux, a fixed one 0.
    The frame has no star (``valid`` false) after a dropout draw, inside a
    ``star_lost_intervals_s`` interval, when the measured centroid is off the
    detector, or when it is saturated (photometric model: brightest pixel above
    ``full_well_e``); inside an interval with ``star_lost_mode: no_frames`` there is no
    frame at all (``None``; ``frame_seq`` does not advance, nor does the guider), the draws are made
    all the same, so the noise after the star returns is the run's without loss. With the modes, only
    a frame the guider tracks is valid.

    Parameters
    ----------
    params : CameraParams
    state : CameraState
        Must hold at least one integrated sample.
    t_s : float
        Readout time [s].
    rng : numpy.random.Generator
        The camera's own stream.
    guide_rng : numpy.random.Generator, optional
        The guider's stream; required when ``params.guiding.guiding_modes``.
    """
    if state.n_samples == 0:
        raise ValueError(f"{params.name}: read_out at t={t_s} s with nothing integrated")
    pix = params.pixel_mm
    scale = flux_factor(params, t_s) if params.flux_events else 1.0
    budget = params.budget_at(scale)
    sigma_px = params.noise_px if budget is None else budget.centroid_sigma_px
    z, dropped, interval_s = frame_draws(params, rng)
    nx, ny = z * sigma_px
    x_px = state.sum_x_mm / state.n_samples / pix + nx
    y_px = state.sum_y_mm / state.n_samples / pix + ny
    valid = not dropped
    lost = bool(params.star_lost_intervals_s) and star_lost(params, t_s)
    if params.guiding.guiding_modes:
        if guide_rng is None:
            raise ValueError(f"{params.name}: guiding_modes needs the guider's random stream")
        n = float(guide_rng.standard_normal())
        snr, flux_e = (n, budget.star_e * n / budget.snr) if lost else \
            (budget.snr + n, budget.star_e * (1.0 + n / budget.snr))
    else:
        snr, flux_e = (0.0, 0.0) if budget is None else (budget.snr, budget.star_e)
    if lost and params.star_lost_mode == "no_frames":
        return None, CameraState(next_readout_s=state.next_readout_s + interval_s, frame_seq=state.frame_seq,
                                 guide=state.guide)
    saturated = budget is not None and budget.saturated
    valid = valid and not lost and not saturated and on_detector(params, x_px, y_px)
    mode, valid, guide = guiding.update(params.guiding, state.guide, usable=valid, snr=snr, flux_e=flux_e,
                                        x_px=x_px, y_px=y_px)
    exposure_s = max(t_s - state.exposure_start_s, 0.0)
    c = Centroid(params.camera_id, params.role, state.frame_seq, valid, x_px, y_px, x_px * pix, y_px * pix,
                 t_s, state.exposure_start_s, exposure_s, mode, snr, flux_e, t_s + params.latency_s)
    nxt = CameraState(next_readout_s=state.next_readout_s + interval_s, frame_seq=state.frame_seq + 1, guide=guide)
    return c, nxt
