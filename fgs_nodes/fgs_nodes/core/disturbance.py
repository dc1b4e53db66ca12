"""Attitude disturbance: sums of sinusoidal modes per axis (spec §7), with fixed
or random phases, and PSD-shaped random disturbances synthesised as many modes."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

ARCSEC_TO_RAD = np.pi / (180.0 * 3600.0)
AXES = ("pitch", "cross_pitch", "roll")


class AttitudeSource(Protocol):
    """What drives the plant: synthetic :class:`Modes` or a recorded ``attitude_series.AttitudeSeries``."""

    def attitude_rad(self, t_s: ArrayLike) -> NDArray[np.float64]:
        """Disturbance rotation vector at times ``t_s``.

        Parameters
        ----------
        t_s : float or array_like, shape (T,)

        Returns
        -------
        ndarray, shape (3,) or (T, 3)
            [pitch, cross-pitch, roll] [rad].
        """


@dataclass(frozen=True)
class Modes:
    """Sinusoidal modes of all three axes, ``δθ_q(t) = Σ a sin(2π f t + φ)``.

    Attributes
    ----------
    axis : ndarray of int, shape (M,)
        0 = pitch (body x), 1 = cross-pitch (body y), 2 = roll (body z).
    amplitude_rad, frequency_hz, phase_rad : ndarray, shape (M,)
    """

    axis: NDArray[np.int64]
    amplitude_rad: NDArray[np.float64]
    frequency_hz: NDArray[np.float64]
    phase_rad: NDArray[np.float64]
    _mix: NDArray[np.float64] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        mix = np.zeros((len(self.axis), 3))
        mix[np.arange(len(self.axis)), self.axis] = self.amplitude_rad
        object.__setattr__(self, "_mix", mix)

    def attitude_rad(self, t_s: ArrayLike) -> NDArray[np.float64]:
        """:meth:`AttitudeSource.attitude_rad`: the sum of the modes."""
        t = np.asarray(t_s, dtype=float)
        arg = 2.0 * np.pi * np.multiply.outer(t, self.frequency_hz) + self.phase_rad
        return np.sin(arg) @ self._mix


@dataclass(frozen=True)
class AxisSpec:
    """One axis's disturbance as the scenario gives it.

    Attributes
    ----------
    amplitudes_arcsec, frequencies_hz, phases_rad : tuple of float
        Deterministic modes [arcsec], [Hz], [rad].
    psd_frequencies_hz, psd_arcsec2_per_hz : tuple of float
        Optional one-sided PSD as (frequency, value) pairs, log-log interpolated
        between points and zero outside them.
    """

    amplitudes_arcsec: tuple[float, ...] = ()
    frequencies_hz: tuple[float, ...] = ()
    phases_rad: tuple[float, ...] = ()
    psd_frequencies_hz: tuple[float, ...] = ()
    psd_arcsec2_per_hz: tuple[float, ...] = ()


def build_modes(axes: dict[str, AxisSpec], *, random_phases: bool, rng: np.random.Generator,
                duration_s: float, psd_resolution_hz: float | None = None) -> Modes:
    """Turn per-axis specs into one :class:`Modes` table.

    Parameters
    ----------
    axes : dict
        ``{"pitch": AxisSpec, "cross_pitch": ..., "roll": ...}`` (missing = none).
    random_phases : bool
        Draw the deterministic modes' phases uniformly from [0, 2π) instead of
        using ``phases_rad``.
    rng : numpy.random.Generator
        The disturbance stream; draws happen axis by axis in ``AXES`` order:
        first the mode phases (if random), then the PSD phases.
    duration_s : float
        Run length; sets the default PSD frequency resolution ``1/duration_s``.
    psd_resolution_hz : float, optional
        Frequency spacing of the synthesised PSD modes [Hz].

    Notes
    -----
    A PSD ``S(f)`` [arcsec²/Hz] becomes modes at ``f_j = j Δf`` inside the given
    band with amplitude ``sqrt(2 S(f_j) Δf)`` and uniform random phase, so the
    synthesised signal's variance equals the PSD's integral.
    """
    ax_l, amp_l, f_l, ph_l = [], [], [], []
    for i, name in enumerate(AXES):
        spec = axes.get(name, AxisSpec())
        n = len(spec.amplitudes_arcsec)
        if len(spec.frequencies_hz) != n or (not random_phases and len(spec.phases_rad) != n):
            raise ValueError(f"{name}: amplitudes, frequencies and phases must have equal lengths")
        phases = rng.uniform(0.0, 2.0 * np.pi, n) if random_phases else np.asarray(spec.phases_rad, float)
        ax_l.append(np.full(n, i))
        amp_l.append(np.asarray(spec.amplitudes_arcsec, float) * ARCSEC_TO_RAD)
        f_l.append(np.asarray(spec.frequencies_hz, float))
        ph_l.append(phases)
        if spec.psd_frequencies_hz:
            pf = np.asarray(spec.psd_frequencies_hz, float)
            pv = np.asarray(spec.psd_arcsec2_per_hz, float)
            if pf.shape != pv.shape or len(pf) < 2 or np.any(np.diff(pf) <= 0) or np.any(pf <= 0) or np.any(pv < 0):
                raise ValueError(f"{name}: PSD needs >= 2 increasing positive frequencies and non-negative values of equal length")
            df = psd_resolution_hz or 1.0 / duration_s
            fj = np.arange(np.ceil(pf[0] / df), np.floor(pf[-1] / df) + 1) * df
            with np.errstate(divide="ignore"):
                s = np.exp(np.interp(np.log(fj), np.log(pf), np.log(np.maximum(pv, 1e-300))))
            ax_l.append(np.full(len(fj), i))
            amp_l.append(np.sqrt(2.0 * s * df) * ARCSEC_TO_RAD)
            f_l.append(fj)
            ph_l.append(rng.uniform(0.0, 2.0 * np.pi, len(fj)))
    return Modes(np.concatenate(ax_l).astype(np.int64), np.concatenate(amp_l),
                 np.concatenate(f_l), np.concatenate(ph_l))
