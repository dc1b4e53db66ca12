"""The study's flight-data analysis (spec §9), applied to recorded runs.

Pure numpy (no ROS): Pearson ρ between passive-FSC x and RSC x, the coupling
k_fit, the selection flags, and per-axis power spectral densities.

Choices of ours (the study is silent): centroid series are taken relative to
their mean over the exposure before ρ and k_fit (absolute centroid offsets are
arbitrary); two cameras read out at different times are compared at the
slower camera's frame times, the faster one linearly interpolated there
(:func:`align`); PSDs are Welch estimates with a Hann window and 50 % overlap.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, Mapping

import numpy as np
from numpy.typing import ArrayLike, NDArray

RANGE_LIMIT_PX = 10.0          # spec §9: max_i Δx_FSCi < 10 px
HIGH_ROLL_RSC_RANGE_PX = 2.5   # spec §9: Δx_RSC > 2.5 px
HIGH_ROLL_RHO = 0.6            # spec §9: |ρ| > 0.6


def pearson(x: ArrayLike, y: ArrayLike) -> float:
    """Pearson correlation coefficient of two equal-length series; NaN if either is constant."""
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    if x.shape != y.shape or x.size < 2:
        raise ValueError(f"pearson: need two equal-length series of >= 2 samples, got {x.shape} and {y.shape}")
    xm, ym = x - x.mean(), y - y.mean()
    den = np.sqrt(np.sum(xm * xm) * np.sum(ym * ym))
    return float(np.sum(xm * ym) / den) if den > 0 else float("nan")


def pixel_ratio(rsc_pixel_um: float, fsc_pixel_um: float) -> float:
    """α = RSC pixel / FSC pixel (spec §9: 1 for FSC1, ≈0.76 for FSC2 with the 3.45 µm RSC)."""
    return float(rsc_pixel_um) / float(fsc_pixel_um)


@dataclass(frozen=True)
class KFit:
    """Least-squares coupling ``x_fsc/α ≈ k x_rsc``.

    Attributes
    ----------
    k : float
        k_fit = argmin_k ‖x_fsc/α − k x_rsc‖² [-].
    stderr : float
        Standard error of k from the residual scatter (white residuals assumed) [-].
    residual_rms_px : float
        rms of x_fsc/α − k x_rsc [px].
    """

    k: float
    stderr: float
    residual_rms_px: float


def k_fit(x_fsc_px: ArrayLike, x_rsc_px: ArrayLike, alpha: float = 1.0, *, demean: bool = True) -> KFit:
    """k_fit = argmin_k ‖x̃_fsc − k x_rsc‖², x̃_fsc = x_fsc/α (spec §9).

    Parameters
    ----------
    x_fsc_px, x_rsc_px : array_like, shape (N,)
        Passive-FSC and RSC x centroids at common times [px].
    alpha : float
        RSC pixel / FSC pixel (:func:`pixel_ratio`).
    demean : bool
        Remove each series' mean first (default; our choice, see the module notes).
    """
    f = np.asarray(x_fsc_px, float) / alpha
    r = np.asarray(x_rsc_px, float)
    if f.shape != r.shape or f.size < 2:
        raise ValueError(f"k_fit: need two equal-length series of >= 2 samples, got {f.shape} and {r.shape}")
    if demean:
        f, r = f - f.mean(), r - r.mean()
    rr = float(np.sum(r * r))
    if rr == 0:
        return KFit(float("nan"), float("nan"), float(np.sqrt(np.mean(f * f))))
    k = float(np.sum(f * r) / rr)
    res = f - k * r
    dof = max(1, f.size - (2 if demean else 1))
    s2 = float(np.sum(res * res) / dof)
    return KFit(k, float(np.sqrt(s2 / rr)), float(np.sqrt(np.mean(res * res))))


def centroid_range_px(x_px: ArrayLike) -> float:
    """Δx: peak-to-peak range of a centroid series over the exposure [px]."""
    x = np.asarray(x_px, float)
    return float(np.ptp(x)) if x.size else float("nan")


def align(t_a: ArrayLike, x_a: ArrayLike, t_b: ArrayLike, x_b: ArrayLike) -> tuple[NDArray, NDArray, NDArray]:
    """Two asynchronously sampled series on common times.

    The series with fewer samples sets the times (within the overlap of the two
    spans); the other is linearly interpolated there. Returns ``(t, a, b)``.
    """
    t_a, x_a, t_b, x_b = (np.asarray(v, float) for v in (t_a, x_a, t_b, x_b))
    lo, hi = max(t_a.min(), t_b.min()), min(t_a.max(), t_b.max())
    if len(t_a) <= len(t_b):
        m = (t_a >= lo) & (t_a <= hi)
        return t_a[m], x_a[m], np.interp(t_a[m], t_b, x_b)
    m = (t_b >= lo) & (t_b <= hi)
    return t_b[m], np.interp(t_b[m], t_a, x_a), x_b[m]


@dataclass(frozen=True)
class Selection:
    """The study's selection flags for one exposure (spec §9)."""

    max_fsc_range_px: float
    rsc_range_px: float
    rho: float
    range_ok: bool          # max_i Δx_FSCi < 10 px
    high_roll: bool         # Δx_RSC > 2.5 px and |ρ| > 0.6

    def as_dict(self) -> dict:
        return asdict(self)


def selection_flags(fsc_x_px: dict[str, ArrayLike] | list[ArrayLike], rsc_x_px: ArrayLike, rho: float, *,
                    range_limit_px: float = RANGE_LIMIT_PX, rsc_range_px: float = HIGH_ROLL_RSC_RANGE_PX,
                    rho_min: float = HIGH_ROLL_RHO) -> Selection:
    """Selection flags: centroid range (all FSCs) < 10 px; high roll Δx_RSC > 2.5 px and |ρ| > 0.6."""
    series = fsc_x_px.values() if isinstance(fsc_x_px, dict) else fsc_x_px
    mr = max(centroid_range_px(x) for x in series)
    dr = centroid_range_px(rsc_x_px)
    return Selection(mr, dr, float(rho), bool(mr < range_limit_px),
                     bool(dr > rsc_range_px and np.isfinite(rho) and abs(rho) > rho_min))


def psd(x: ArrayLike, fs_hz: float, *, nperseg: int | None = None) -> tuple[NDArray, NDArray]:
    """One-sided power spectral density (Welch, Hann window, 50 % overlap).

    Parameters
    ----------
    x : array_like, shape (N,) or (N, A)
        Uniformly sampled series; columns are axes (each gets its own PSD).
    fs_hz : float
        Sample rate [Hz].
    nperseg : int, optional
        Segment length (default: N // 4, at least 16, at most N).

    Returns
    -------
    f_hz : ndarray (M,)
    pxx : ndarray (M,) or (M, A) [unit² / Hz]; ``sum(pxx) * df`` ≈ variance.
    """
    a = np.asarray(x, float)
    one = a.ndim == 1
    a = a[:, None] if one else a
    n = a.shape[0]
    if n < 2:
        raise ValueError("psd: need at least 2 samples")
    L = int(nperseg) if nperseg else max(16, n // 4)
    L = min(L, n)
    step = max(1, L // 2)
    w = np.hanning(L + 2)[1:-1] if L > 2 else np.ones(L)
    scale = 1.0 / (fs_hz * np.sum(w * w))
    acc = np.zeros((L // 2 + 1, a.shape[1]))
    nseg = 0
    for s in range(0, n - L + 1, step):
        seg = a[s:s + L] - a[s:s + L].mean(0)
        spec = np.fft.rfft(seg * w[:, None], axis=0)
        acc += np.abs(spec) ** 2
        nseg += 1
    p = acc * scale / nseg
    if L % 2 == 0:
        p[1:-1] *= 2.0
    else:
        p[1:] *= 2.0
    f = np.fft.rfftfreq(L, 1.0 / fs_hz)
    return f, (p[:, 0] if one else p)


def peak_frequency_hz(f_hz: ArrayLike, pxx: ArrayLike) -> float:
    """Frequency of the largest PSD value above 0 Hz."""
    f = np.asarray(f_hz, float)
    p = np.asarray(pxx, float)
    m = f > 0
    return float(f[m][np.argmax(p[m])]) if m.any() else float("nan")


def analyse_exposure(passive_t_s: ArrayLike, passive_x_px: ArrayLike, rsc_t_s: ArrayLike, rsc_x_px: ArrayLike,
                     alpha: float, fsc_x_px: dict[str, ArrayLike]) -> dict:
    """ρ, k_fit and the selection flags of one exposure (passive FSC vs RSC x).

    ``fsc_x_px`` holds every FSC's x centroids (for the centroid-range flag).
    """
    t, xf, xr = align(passive_t_s, passive_x_px, rsc_t_s, rsc_x_px)
    rho = pearson(xf, xr)
    kf = k_fit(xf, xr, alpha)
    sel = selection_flags(fsc_x_px, rsc_x_px, rho)
    return {"samples": int(len(t)), "rho": rho, "k_fit": kf.k, "k_fit_stderr": kf.stderr,
            "k_fit_residual_rms_px": kf.residual_rms_px, "alpha": float(alpha),
            "rsc_rms_px": float(np.std(np.asarray(rsc_x_px, float))), **sel.as_dict()}


def analyse_cameras(cameras: Mapping[str, Any], pixel_um: Mapping[str, float]) -> dict | None:
    """The flight-data analysis of one exposure's frames: every passive FSC (every FSC when none is passive)
    against the roll star camera; None without one.

    Parameters
    ----------
    cameras : mapping of str to camera record
        ``{name: record}`` with ``role``, ``stamp_s``, ``valid`` and ``x_px`` (an engine run's
        ``core.engine.CameraRecord`` or a bag's).
    pixel_um : mapping of str to float
        Each camera's pixel pitch [µm] (for α, :func:`pixel_ratio`).

    Returns
    -------
    dict or None
        ``rsc``, ``rsc_rms_px``, ``passive`` and ``by_fsc`` (``{name: analyse_exposure(...)}``).
    """
    rsc = [n for n, c in cameras.items() if c.role == "roll_sensor"]
    if not rsc:
        return None
    r = cameras[rsc[0]]
    fscs = {n: c for n, c in cameras.items() if c.role != "roll_sensor"}
    passive = [n for n, c in fscs.items() if c.role == "passive"]
    out = {"rsc": rsc[0], "rsc_rms_px": float(np.std(r.x_px[r.valid])), "passive": passive, "by_fsc": {}}
    fsc_x = {n: c.x_px[c.valid] for n, c in fscs.items()}
    for n in (passive or list(fscs)):
        c = fscs[n]
        alpha = pixel_ratio(pixel_um[rsc[0]], pixel_um[n])
        out["by_fsc"][n] = analyse_exposure(c.stamp_s[c.valid], c.x_px[c.valid], r.stamp_s[r.valid],
                                            r.x_px[r.valid], alpha, fsc_x)
    return out
