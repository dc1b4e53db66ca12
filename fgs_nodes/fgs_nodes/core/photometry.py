"""Photometric guide-camera model (issue 16): signal, SNR, centroid noise, saturation and ROI frame rate.

A camera block with ``noise_model: photometric`` gets its centroid noise from the guide star, the
telescope and the detector instead of the fixed ``noise_px`` (:func:`frame_budget`, used by
:mod:`fgs_nodes.core.camera`). Every function here is pure and takes SI-ish scalars with their unit
in the name; a non-finite or out-of-range input raises ``ValueError``.

Signal
------
Collecting area of an aperture of diameter ``D`` with a central obstruction of linear ratio ``ε``
(obstruction diameter / ``D``)::

    A = π D² (1 − ε²) / 4                                                   [m²]

The star's photon flux at the aperture in the camera's band, from its magnitude ``m`` (catalogue
band), a colour term ``c`` (camera-band minus catalogue-band magnitude for its spectral class) and
the band's zero point ``F_0`` (photon flux of a 0 mag star in the band), Pogson's relation::

    F = F_0 · 10^(−0.4 (m + c))                                             [photons/(s m²)]

or a photon rate given directly. Electrons per frame, with optics throughput ``τ``, quantum
efficiency ``η`` and exposure ``t``::

    N = F A τ η t                                                           [e-]
    S = F_0 10^(−0.4 μ) A τ η p² t                  (sky per pixel)         [e-/px]
    D_e = i_d t                                      (dark per pixel)        [e-/px]

``μ`` the sky surface brightness [mag/arcsec²] in the same band, ``p`` the pixel scale
[arcsec/px], ``i_d`` the dark current [e-/(s px)].

PSF
---
A Gaussian of standard deviation ``s`` (``psf_model: gaussian``, ``psf_sigma_arcsec``), or the
Airy pattern of the aperture at wavelength ``λ`` (``psf_model: airy``) by its best-fitting
Gaussian, ``s = 0.42 λ / D`` (Zhang, Zerubia & Olivo-Marin 2007, Appl. Opt. 46, 1819: σ = 0.21 λ/NA
for the paraxial wide-field PSF, with NA = D/(2f); the central obstruction, which narrows the core
slightly and puts more light in the rings, is not modelled in the width). In pixels
``s_px = s / p``; FWHM = 2 √(2 ln 2) s.

SNR per frame (the CCD equation)
--------------------------------
Howell, *Handbook of CCD Astronomy* (2nd ed., 2006), §4.4, eq. 4.4::

    SNR = N_ap / √(N_ap + n_pix (S + D_e + R²))

``R`` the read noise [e- rms per pixel], over a circular aperture of radius ``r = k · FWHM``
(``snr_aperture_radius_fwhm``; k ≈ 1 is near the optimum for a faint star, Howell 1989, PASP 101,
616), ``n_pix = π r²`` pixels, holding the Gaussian's enclosed fraction
``N_ap = N (1 − exp(−r²/(2 s²))) = N (1 − 2^(−4 k²))``. The digitisation term and the error of the
background estimate (Howell's ``1 + n_pix/n_B`` factor) are left out: the background is taken as
known.

Centroid noise per axis
-----------------------
The Cramér-Rao bound for the position of a point source on a pixel array with Poisson photon noise
and a background (Mendez, Silva & Lobos 2013, PASP 125, 580) follows from the Fisher information
``I(x_0) = Σ_i (∂μ_i/∂x_0)² / (μ_i + b²)``, ``μ_i`` the star's expected electrons in pixel ``i``
and ``b² = S + D_e + R²`` the per-pixel noise variance of everything else (Gaussian read noise
added in quadrature, as in the CCD equation). Its two limits for a Gaussian PSF much wider than a
pixel are the photon-noise bound ``s²/N`` (negligible background) and ``8π s⁴ b² / N²``
(background-dominated: ``∫ (∂g/∂x)² dA = 1/(8π s⁴)`` for the unit Gaussian ``g``; Mendez et al.
2013 find the same ``B/F²`` scaling in one dimension). The closed form used here adds the two
(Thompson, Larson & Webb 2002, Biophys. J. 82, 2775, eq. 17), with the pixel-smoothed width
``s_a² = s_px² + 1/12`` (a uniform pixel of 1 px convolved in) in both terms as Mortensen et al.
2010 (Nat. Methods 7, 377) write it, without their least-squares factor: this is the bound an
efficient (maximum-likelihood PSF-fit) centroider reaches, not a centre-of-mass one::

    σ_c² = s_a² / N + 8π s_a⁴ b² / N²                                       [px²]

:func:`centroid_crb_px` evaluates the exact pixelated bound (the Fisher sum above, separable for a
Gaussian, star centred on a pixel); tests hold the closed form to it: equal within 0.1 % in the
photon-noise limit (``s_px`` ≥ 0.6 px) and in the background limit (``s_px`` ≥ 3 px), and in
between, for ``s_px`` from 0.7 to 2 px, from 0.01 % above it to 11 % below it (the sum of the two
variances is slightly optimistic where they are comparable); at 0.5 px (undersampled) at most 20 %
below it down to an SNR of about 4. Where the star falls on the pixel matters below about 1 px
(6 % at 0.7 px between a pixel's centre and its corner, 14 % at 0.6 px); the closed form ignores it.

Saturation
----------
The brightest pixel, the star centred on it (the worst case)::

    f_peak = erf(1 / (2 √2 s_px))²,      peak = N f_peak + S + D_e          [e-]

and the frame is saturated when ``peak > full_well``. For ``airy`` the Gaussian's peak is used; it
is above the Airy pattern's (0.90 against (π/4)(1 − ε²) ≤ 0.785 of the unit-power peak in (D/λ)²
units), so the flag errs on the side of saturating.

Readout and frame rate
----------------------
A region of interest of ``W × H`` pixels read at ``r_px`` pixels per second with a fixed overhead
``t_o``, exposure and readout in sequence (no overlap)::

    t_read = W H / r_px + t_o,     f_max = 1 / (t + t_read)                 [s], [Hz]
"""
from __future__ import annotations

import math
from typing import Any, Mapping, NamedTuple

import numpy as np

ARCSEC_PER_RAD = 180.0 * 3600.0 / math.pi
AIRY_SIGMA_PER_LAMBDA_OVER_D = 0.42
"""[-] best-fit Gaussian sigma of the Airy pattern in units of λ/D (Zhang et al. 2007: 0.21 λ/NA)."""
FWHM_PER_SIGMA = 2.0 * math.sqrt(2.0 * math.log(2.0))
NOISE_MODELS = ("fixed", "photometric")
PSF_MODELS = ("gaussian", "airy")


def _check(name: str, value: float, *, low: float | None = 0.0, high: float | None = None,
           low_open: bool = False) -> float:
    """``value`` as a float, or ``ValueError`` naming ``name`` (not finite, or outside [low, high])."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ValueError(f"{name}: expected a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name}: expected a finite number, got {v!r}")
    if low is not None and (v <= low if low_open else v < low):
        raise ValueError(f"{name}: expected {'>' if low_open else '>='} {low:g}, got {v!r}")
    if high is not None and v > high:
        raise ValueError(f"{name}: expected <= {high:g}, got {v!r}")
    return v


def collecting_area_m2(aperture_diameter_m: float, central_obstruction: float = 0.0) -> float:
    """``A = π D² (1 − ε²) / 4`` [m²]; ``ε`` the obstruction's diameter over the aperture's."""
    d = _check("aperture_diameter_m", aperture_diameter_m, low_open=True)
    e = _check("central_obstruction", central_obstruction, high=1.0)
    if e >= 1.0:
        raise ValueError(f"central_obstruction: expected < 1, got {e!r}")
    return math.pi * d * d * (1.0 - e * e) / 4.0


def photon_flux_per_s_m2(mag: float, zero_point_photons_per_s_m2: float, color_mag: float = 0.0) -> float:
    """Pogson: ``F = F_0 · 10^(−0.4 (m + c))`` [photons/(s m²)] in the camera's band."""
    m = _check("guide_star_mag", mag, low=None)
    c = _check("guide_star_color_mag", color_mag, low=None)
    f0 = _check("band_zero_point_photons_per_s_m2", zero_point_photons_per_s_m2, low_open=True)
    return f0 * 10.0 ** (-0.4 * (m + c))


def electrons(photon_flux_per_s_m2_: float, area_m2: float, throughput: float, quantum_efficiency: float,
              exposure_s: float) -> float:
    """``N = F A τ η t`` [e-]: photo-electrons collected from a photon flux over one exposure."""
    f = _check("photon flux", photon_flux_per_s_m2_)
    a = _check("area_m2", area_m2)
    tau = _check("throughput", throughput, high=1.0)
    qe = _check("quantum_efficiency", quantum_efficiency, high=1.0)
    t = _check("exposure_s", exposure_s)
    return f * a * tau * qe * t


def sky_electrons_per_px(sky_mag_per_arcsec2: float, zero_point_photons_per_s_m2: float, area_m2: float,
                         throughput: float, quantum_efficiency: float, pixel_scale_arcsec_per_px: float,
                         exposure_s: float) -> float:
    """``S = F_0 10^(−0.4 μ) A τ η p² t`` [e-/px]: the sky background in one pixel over one exposure."""
    mu = _check("sky_mag_per_arcsec2", sky_mag_per_arcsec2, low=None)
    p = _check("pixel_scale_arcsec_per_px", pixel_scale_arcsec_per_px, low_open=True)
    return electrons(photon_flux_per_s_m2(mu, zero_point_photons_per_s_m2), area_m2, throughput,
                     quantum_efficiency, exposure_s) * p * p


def airy_sigma_arcsec(wavelength_nm: float, aperture_diameter_m: float) -> float:
    """Best-fit Gaussian sigma of the Airy pattern, ``0.42 λ / D`` [arcsec] (Zhang et al. 2007)."""
    lam = _check("wavelength_nm", wavelength_nm, low_open=True)
    d = _check("aperture_diameter_m", aperture_diameter_m, low_open=True)
    return AIRY_SIGMA_PER_LAMBDA_OVER_D * lam * 1e-9 / d * ARCSEC_PER_RAD


def snr_ccd(star_e: float, n_pix: float, sky_e_per_px: float, dark_e_per_px: float, read_noise_e: float) -> float:
    """The CCD equation (Howell 2006, eq. 4.4): ``N / √(N + n_pix (S + D + R²))`` [-]."""
    n = _check("star_e", star_e)
    npix = _check("n_pix", n_pix)
    s = _check("sky_e_per_px", sky_e_per_px)
    d = _check("dark_e_per_px", dark_e_per_px)
    r = _check("read_noise_e", read_noise_e)
    var = n + npix * (s + d + r * r)
    return n / math.sqrt(var) if var > 0.0 else 0.0


def centroid_sigma_px(star_e: float, psf_sigma_px: float, background_var_e2_per_px: float) -> float:
    """Centroid noise per axis, ``σ_c = √(s_a²/N + 8π s_a⁴ b²/N²)``, ``s_a² = s² + 1/12`` [px].

    Parameters
    ----------
    star_e : float
        [e-] the star's electrons in the frame, ``N`` (> 0).
    psf_sigma_px : float
        [px] PSF Gaussian sigma ``s`` (> 0).
    background_var_e2_per_px : float
        [e-²/px] per-pixel variance of what is not the star, ``b² = S + D + R²``.
    """
    n = _check("star_e", star_e, low_open=True)
    s = _check("psf_sigma_px", psf_sigma_px, low_open=True)
    b2 = _check("background_var_e2_per_px", background_var_e2_per_px)
    sa2 = s * s + 1.0 / 12.0
    nn = n * n
    if nn == 0.0:   # N < 1e-162 e-: N² underflows; the same sum factored (an infinite sigma for a star that is not there)
        return math.sqrt(sa2 / n * (1.0 + 8.0 * math.pi * sa2 * b2 / n))
    return math.sqrt(sa2 / n + 8.0 * math.pi * sa2 * sa2 * b2 / nn)


def centroid_crb_px(star_e: float, psf_sigma_px: float, background_var_e2_per_px: float, *,
                    offset_px: float = 0.0, half_width_px: int | None = None) -> float:
    """The exact Cramér-Rao bound per axis for a pixelated Gaussian PSF [px] (a check of :func:`centroid_sigma_px`).

    ``1/√I``, ``I = Σ_ij (∂μ_ij/∂x_0)² / (μ_ij + b²)``, ``μ_ij = N P_i P_j`` with ``P_i`` the Gaussian's
    integral over pixel ``i`` (edges ``i ± 1/2``), the star at ``offset_px`` from the centre of pixel 0;
    pixels where both the star and ``b²`` are zero carry no information and are skipped.
    ``half_width_px``: pixels summed on each side (default ``ceil(8 s) + 2``).
    """
    n = _check("star_e", star_e, low_open=True)
    s = _check("psf_sigma_px", psf_sigma_px, low_open=True)
    b2 = _check("background_var_e2_per_px", background_var_e2_per_px)
    x0 = _check("offset_px", offset_px, low=None)
    h = int(math.ceil(8.0 * s)) + 2 if half_width_px is None else int(half_width_px)
    edges = np.arange(-h, h + 2, dtype=float) - 0.5 - x0
    cdf = np.array([0.5 * (1.0 + math.erf(e / (math.sqrt(2.0) * s))) for e in edges])
    pdf = np.exp(-edges ** 2 / (2.0 * s * s)) / (math.sqrt(2.0 * math.pi) * s)
    p = np.diff(cdf)               # P_i
    dp = -np.diff(pdf)             # ∂P_i/∂x_0 (the edges move by −x_0)
    mu = n * np.outer(p, p)
    dmu = n * np.outer(dp, p)
    var = mu + b2
    keep = var > 0.0
    info = float(np.sum(dmu[keep] ** 2 / var[keep]))
    return 1.0 / math.sqrt(info)


def peak_pixel_fraction(psf_sigma_px: float) -> float:
    """Fraction of a Gaussian's flux in the pixel it is centred on, ``erf(1/(2√2 s))²`` [-]."""
    s = _check("psf_sigma_px", psf_sigma_px, low_open=True)
    return math.erf(1.0 / (2.0 * math.sqrt(2.0) * s)) ** 2


def readout_time_s(roi_width_px: int, roi_height_px: int, pixel_rate_px_per_s: float,
                   readout_overhead_s: float = 0.0) -> float:
    """``t_read = W H / r_px + t_o`` [s]: reading a ``W × H`` region of interest."""
    w = _check("roi_width_px", roi_width_px, low=1.0)
    h = _check("roi_height_px", roi_height_px, low=1.0)
    r = _check("pixel_rate_px_per_s", pixel_rate_px_per_s, low_open=True)
    o = _check("readout_overhead_s", readout_overhead_s)
    return w * h / r + o


def max_frame_rate_hz(exposure_s: float, readout_s: float) -> float:
    """``f_max = 1 / (t + t_read)`` [Hz]: exposure and readout in sequence."""
    t = _check("exposure_s", exposure_s) + _check("readout_s", readout_s)
    if not t > 0.0:
        raise ValueError("exposure_s + readout_s: expected > 0, got 0")
    return 1.0 / t


class FrameBudget(NamedTuple):
    """One frame of a photometric camera (:func:`frame_budget`).

    Attributes
    ----------
    star_e : float
        [e-] the star's electrons, ``N``.
    sky_e_per_px, dark_e_per_px : float
        [e-/px] sky and dark electrons per pixel.
    read_noise_e : float
        [e-] read noise rms per pixel.
    psf_sigma_px : float
        [px] PSF Gaussian sigma.
    snr : float
        [-] the CCD equation over the SNR aperture.
    centroid_sigma_px : float
        [px] centroid noise per axis (the closed-form Cramér-Rao bound).
    peak_e : float
        [e-] the brightest pixel (star centred on it, sky and dark included).
    saturated : bool
        ``peak_e > full_well_e``.
    readout_s : float
        [s] ROI readout time.
    max_frame_rate_hz : float
        [Hz] the frame rate the exposure and the ROI readout allow.
    """

    star_e: float
    sky_e_per_px: float
    dark_e_per_px: float
    read_noise_e: float
    psf_sigma_px: float
    snr: float
    centroid_sigma_px: float
    peak_e: float
    saturated: bool
    readout_s: float
    max_frame_rate_hz: float


PHOTOMETRIC_KEYS = ("guide_star_mag", "guide_star_color_mag", "star_photon_rate_per_s_m2",
                    "band_zero_point_photons_per_s_m2", "aperture_diameter_m", "central_obstruction", "throughput",
                    "quantum_efficiency", "pixel_scale_arcsec_per_px", "psf_model", "psf_sigma_arcsec",
                    "wavelength_nm", "read_noise_e", "dark_current_e_per_s", "sky_mag_per_arcsec2", "full_well_e",
                    "roi_width_px", "roi_height_px", "pixel_rate_px_per_s", "readout_overhead_s",
                    "snr_aperture_radius_fwhm")
"""The ``fsc_camera`` keys of the photometric model (beside ``exposure_s``, ``rate_hz`` and the detector size)."""

REQUIRED_POSITIVE = ("band_zero_point_photons_per_s_m2", "aperture_diameter_m", "pixel_scale_arcsec_per_px",
                     "full_well_e", "pixel_rate_px_per_s", "exposure_s")
"""Keys whose schema default (0, or instantaneous for ``exposure_s``) means "not set": photometric needs them > 0."""


def psf_sigma_arcsec_of(p: Mapping[str, Any]) -> float:
    """The PSF's Gaussian sigma [arcsec] of a camera block: ``psf_sigma_arcsec`` or the Airy fit."""
    if p["psf_model"] == "airy":
        return airy_sigma_arcsec(p["wavelength_nm"], p["aperture_diameter_m"])
    return _check("psf_sigma_arcsec", p["psf_sigma_arcsec"], low_open=True)


def psf_and_aperture_px(p: Mapping[str, Any]) -> tuple[float, float]:
    """The PSF's Gaussian sigma and the SNR aperture's radius on the detector [px] of a camera block."""
    s_px = psf_sigma_arcsec_of(p) / p["pixel_scale_arcsec_per_px"]
    k = _check("snr_aperture_radius_fwhm", p["snr_aperture_radius_fwhm"], low_open=True)
    return s_px, k * FWHM_PER_SIGMA * s_px


def frame_budget(p: Mapping[str, Any], *, flux_scale: float = 1.0) -> FrameBudget:
    """The photometric budget of one frame of a camera block (``fsc_camera`` keys, see :data:`PHOTOMETRIC_KEYS`).

    The exposure is the block's nominal ``exposure_s``; the star's flux is ``star_photon_rate_per_s_m2``
    when it is > 0, else from ``guide_star_mag`` and ``guide_star_color_mag``, times ``flux_scale`` [-]
    (a ``flux_events`` factor: clouds, a transient; the sky is not scaled).

    Raises
    ------
    ValueError
        Naming the key whose value the model cannot use (see :func:`problems` for the messages the
        scenario loader gives).
    """
    bad = problems(p, rate=False)
    if bad:
        key, message = bad[0]
        raise ValueError(f"{key}: {message}")
    t = float(p["exposure_s"])
    area = collecting_area_m2(p["aperture_diameter_m"], p["central_obstruction"])
    zp = p["band_zero_point_photons_per_s_m2"]
    flux = (float(p["star_photon_rate_per_s_m2"]) if p["star_photon_rate_per_s_m2"] > 0.0 else
            photon_flux_per_s_m2(p["guide_star_mag"], zp, p["guide_star_color_mag"]))
    if not (math.isfinite(flux_scale) and flux_scale > 0.0):
        raise ValueError(f"flux_scale: expected a finite number > 0, got {flux_scale!r}")
    flux *= flux_scale
    tau, qe, scale = p["throughput"], p["quantum_efficiency"], p["pixel_scale_arcsec_per_px"]
    n = electrons(flux, area, tau, qe, t)
    sky = sky_electrons_per_px(p["sky_mag_per_arcsec2"], zp, area, tau, qe, scale, t)
    dark = _check("dark_current_e_per_s", p["dark_current_e_per_s"]) * t
    rn = _check("read_noise_e", p["read_noise_e"])
    s_px, r_px = psf_and_aperture_px(p)
    n_ap = n * (1.0 - math.exp(-r_px * r_px / (2.0 * s_px * s_px)))
    snr = snr_ccd(n_ap, math.pi * r_px * r_px, sky, dark, rn)
    b2 = sky + dark + rn * rn
    sigma = centroid_sigma_px(n, s_px, b2)
    peak = n * peak_pixel_fraction(s_px) + sky + dark
    t_read = readout_time_s(p["roi_width_px"], p["roi_height_px"], p["pixel_rate_px_per_s"], p["readout_overhead_s"])
    return FrameBudget(star_e=n, sky_e_per_px=sky, dark_e_per_px=dark, read_noise_e=rn, psf_sigma_px=s_px, snr=snr,
                       centroid_sigma_px=sigma, peak_e=peak, saturated=bool(peak > p["full_well_e"]),
                       readout_s=t_read, max_frame_rate_hz=max_frame_rate_hz(t, t_read))


def problems(p: Mapping[str, Any], *, rate: bool = True) -> list[tuple[str, str]]:
    """What a photometric camera block cannot run with: ``(key, message)`` pairs (empty when it can).

    A key left at its "not set" default (:data:`REQUIRED_POSITIVE`), a Gaussian PSF without a width,
    a region of interest larger than the detector and, with ``rate``, a mean frame rate ``rate_hz``
    above what the exposure and the ROI readout allow (:func:`max_frame_rate_hz`; the per-frame rate
    draws are not bounded: a frame drawn faster still counts its full ``exposure_s``).
    """
    out = []
    for key in REQUIRED_POSITIVE:
        if not p[key] > 0:
            what = "an exposure (0 is an instantaneous sample, which collects no light)" if key == "exposure_s" else \
                "a value > 0"
            out.append((key, f"noise_model photometric needs {what}, got {p[key]!r}"))
    if p["psf_model"] == "gaussian" and not p["psf_sigma_arcsec"] > 0:
        out.append(("psf_sigma_arcsec", f"psf_model gaussian needs a sigma > 0, got {p['psf_sigma_arcsec']!r} "
                                        "(or psf_model airy, from wavelength_nm and the aperture)"))
    for key, det in (("roi_width_px", "detector_width_px"), ("roi_height_px", "detector_height_px")):
        if p[key] > p[det]:
            out.append((key, f"a region of interest of {p[key]} px is larger than the detector's {det} = {p[det]}"))
    if out:
        return out
    # the SNR aperture on the detector: a pixel scale so fine (or a PSF so wide) that it spans more than the
    # detector is not a camera (and at the extreme its area overflows to inf, the budget to NaN)
    _s_px, r_px = psf_and_aperture_px(p)
    size = max(p["detector_width_px"], p["detector_height_px"])
    if not 2.0 * r_px <= size:
        out.append(("pixel_scale_arcsec_per_px",
                    f"the SNR aperture's diameter of {2.0 * r_px:.6g} px (snr_aperture_radius_fwhm x the PSF's FWHM "
                    f"of {FWHM_PER_SIGMA * psf_sigma_arcsec_of(p):.6g} arcsec / {p['pixel_scale_arcsec_per_px']!r} "
                    f"arcsec/px) is larger than the {size} px detector: expected a coarser pixel scale"))
        return out
    if rate:
        t_read = readout_time_s(p["roi_width_px"], p["roi_height_px"], p["pixel_rate_px_per_s"],
                                p["readout_overhead_s"])
        f_max = max_frame_rate_hz(p["exposure_s"], t_read)
        if p["rate_hz"] > f_max * (1 + 1e-12):
            out.append(("rate_hz", f"{p['rate_hz']:g} Hz is above the {f_max:.6g} Hz that exposure_s = "
                                   f"{p['exposure_s']:g} s plus the ROI readout of {t_read:.6g} s "
                                   f"({p['roi_width_px']} x {p['roi_height_px']} px at {p['pixel_rate_px_per_s']:g} "
                                   f"px/s + {p['readout_overhead_s']:g} s) allow"))
    return out
