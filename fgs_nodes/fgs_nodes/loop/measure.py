"""The sensitivity measured on a run: a broadband disturbance, Welch cross-spectra, coherence.

The scenario's disturbance is replaced by a seeded broadband one (:func:`broadband_scenario`): a flat
PSD on pitch and on cross-pitch over a band, which the disturbance synthesises as a multisine with one
line every ``1/duration_s`` and phases from the seed's ``disturbance`` stream (the same in the engine
and on the node graph), the roll modes off. From the run's attitude the plant gives the open-loop
displacement ``d`` at every estimator input (the trace with the FSM at zero); the closed-loop one ``e``
is the run's camera truth. Both are combined with the estimator's mean weights (the model's kernels)
into the displacement at the estimator's point, and ``S(f) = P_de(f) / P_dd(f)`` (Welch, Hann
windows, half overlap), with the magnitude-squared coherence ``|P_de|² / (P_dd P_ee)`` saying where
the run is linear and noise-free enough to trust it.
"""
from __future__ import annotations

import numpy as np

from ..core.model import scenario_plant_model
from ..core.scenario import Scenario
from .model import AXES, LoopModel

RMS_ARCSEC = 1.0          # [arcsec] default rms of each driven attitude axis
BAND_HZ = (0.05, 4.0)     # [Hz] default band of the flat PSD: below FSC1's frame Nyquist (8 Hz / 2)
NPERSEG = 1024            # Welch segment [steps] (10.24 s at 100 Hz: 0.098 Hz resolution)
COHERENCE_MIN = 0.9       # bins compared with the model
AGREE_DB = 2.0            # [dB] the agreement asked for across those bins


def broadband_scenario(scenario: Scenario, *, rms_arcsec: float = RMS_ARCSEC,
                       band_hz: tuple[float, float] = BAND_HZ, duration_s: float | None = None) -> Scenario:
    """``scenario`` with its disturbance replaced by a flat-PSD multisine on pitch and cross-pitch.

    Parameters
    ----------
    scenario : Scenario
    rms_arcsec : float
        Rms of each of the two axes [arcsec] (PSD ``rms² / (f_hi − f_lo)``).
    band_hz : (float, float)
        The PSD's band [Hz].
    duration_s : float, optional
        Run length [s] (default the scenario's); the lines are ``1/duration_s`` apart.
    """
    lo, hi = band_hz
    level = rms_arcsec ** 2 / (hi - lo)
    v = {"disturbance.psd_resolution_hz": 0.0}
    for ax in ("pitch", "cross_pitch", "roll"):
        v.update({f"disturbance.{ax}_amplitudes_arcsec": [], f"disturbance.{ax}_frequencies_hz": [],
                  f"disturbance.{ax}_phases_rad": []})
        driven = ax != "roll"
        v[f"disturbance.{ax}_psd_frequencies_hz"] = [lo, hi] if driven else []
        v[f"disturbance.{ax}_psd_arcsec2_per_hz"] = [level, level] if driven else []
    return scenario.with_overrides(v, **({"duration_s": duration_s} if duration_s else {}))


def estimate_s(model: LoopModel, attitude_rad: np.ndarray, camera_truth_mm: np.ndarray, camera_names,
               *, nperseg: int = NPERSEG, coherence_min: float = COHERENCE_MIN,
               band_hz: tuple[float, float] = BAND_HZ) -> dict:
    """The sensitivity measured from a run, per axis, beside the model's.

    Parameters
    ----------
    model : LoopModel
        The model of the run's scenario (its kernels give the estimator's mean weights).
    attitude_rad : ndarray, shape (K, 3)
    camera_truth_mm : ndarray, shape (K, C, 2)
        The run's true camera displacements, columns in ``camera_names`` order.
    camera_names : sequence of str
    nperseg : int
        Welch segment length [steps].
    coherence_min : float
        Bins with a coherence above this (and inside ``band_hz``) are compared.
    band_hz : (float, float)
        The driven band [Hz].

    Returns
    -------
    dict
        ``{axis: {"f_hz", "S", "coherence", "S_pred", "good", "diff_db", "max_abs_diff_db",
        "n_good", "f_good_hz" (lowest, highest), "coherence_min"}}``; ``S_pred`` is
        :meth:`LoopModel.response`'s ``S_point``.
    """
    from scipy import signal
    sc = model.scenario
    plant = scenario_plant_model(sc)
    att = np.asarray(attitude_rad, float)
    K = len(att)
    open_loop = plant.camera_truth_mm(att, np.zeros(K), np.zeros(K))
    names = list(camera_names)
    cols = [names.index(k.name) for k in model.kernels]
    w = np.array([k.weight for k in model.kernels])
    w = w / w.sum()
    fs = 1.0 / model.dt_s
    nper = min(nperseg, K)
    out = {}
    for ai, ax in enumerate(AXES):
        d = open_loop[:, cols, ai] @ w
        e = np.asarray(camera_truth_mm, float)[:, cols, ai] @ w
        f, pdd = signal.welch(d, fs=fs, nperseg=nper)
        _, pde = signal.csd(d, e, fs=fs, nperseg=nper)
        _, coh = signal.coherence(d, e, fs=fs, nperseg=nper)
        f, pdd, pde, coh = f[1:], pdd[1:], pde[1:], coh[1:]
        S = pde / pdd
        pred = model.response(ax, f)["S_point"]
        good = (coh > coherence_min) & (f >= band_hz[0]) & (f <= band_hz[1])
        diff = 20 * np.log10(np.abs(S)) - 20 * np.log10(np.abs(pred))
        out[ax] = {"f_hz": f, "S": S, "coherence": coh, "S_pred": pred, "good": good, "diff_db": diff,
                   "max_abs_diff_db": float(np.max(np.abs(diff[good]))) if good.any() else None,
                   "n_good": int(good.sum()), "n_band": int(((f >= band_hz[0]) & (f <= band_hz[1])).sum()),
                   "f_good_hz": [float(f[good].min()), float(f[good].max())] if good.any() else None,
                   "coherence_min": coherence_min}
    return out


def summary(measured: dict) -> dict:
    """The JSON-ready part of :func:`estimate_s` (``loop.json``'s ``measured``): per axis the compared
    bins' count and band, the largest |measured − predicted| [dB], and the bins (frequency, difference,
    coherence) where it exceeds :data:`AGREE_DB`."""
    out = {}
    for ax, m in measured.items():
        g = m["good"]
        bad = g & (np.abs(m["diff_db"]) > AGREE_DB)
        out[ax] = {"n_compared": m["n_good"], "n_in_band": m["n_band"], "band_compared_hz": m["f_good_hz"],
                   "max_abs_diff_db": m["max_abs_diff_db"],
                   "rms_diff_db": float(np.sqrt(np.mean(m["diff_db"][g] ** 2))) if g.any() else None,
                   "agree_within_db": AGREE_DB,
                   "agree": bool(m["max_abs_diff_db"] is not None and m["max_abs_diff_db"] <= AGREE_DB),
                   "outside": [[float(f), float(d), float(c)] for f, d, c in
                               zip(m["f_hz"][bad], m["diff_db"][bad], m["coherence"][bad])]}
    return out
