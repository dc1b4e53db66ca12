"""Metrics of a run (spec §8): science image motion, per-FSC residuals, FSM statistics.

:func:`compute_metrics` is the one metrics table, for the engine in-process and for
recorded bags; :class:`RunInfo` is what it needs to know of the run besides the arrays.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

if TYPE_CHECKING:
    from .scenario import Scenario


def motion_rms(disp_mm: ArrayLike) -> NDArray[np.float64]:
    """Per-point, per-axis rms of image motion about its mean (standard deviation).

    Parameters
    ----------
    disp_mm : array_like, shape (T, N, 2)

    Returns
    -------
    ndarray, shape (N, 2) [same unit as the input]
    """
    return np.std(np.asarray(disp_mm, float), axis=0)


def sigma_sci(disp_mm: ArrayLike, plate_scale_arcsec_per_mm: float) -> float:
    """``σ̄_sci = (1/S) Σ_s sqrt(σ_x,s² + σ_y,s²)`` [arcsec] of science-star motion (T, S, 2) [mm]."""
    s = motion_rms(disp_mm) * plate_scale_arcsec_per_mm
    return float(np.mean(np.hypot(s[:, 0], s[:, 1])))


def fsm_stats(angles_rad: ArrayLike) -> dict[str, dict[str, float]]:
    """Tip and tilt statistics of an (T, 2) series [rad]: rms about zero, std, min, max, range, in µrad."""
    a = np.asarray(angles_rad, float) * 1e6
    out = {}
    for i, name in enumerate(("tip", "tilt")):
        v = a[:, i]
        out[name] = {"rms_urad": float(np.sqrt(np.mean(v * v))), "std_urad": float(np.std(v)),
                     "min_urad": float(v.min()), "max_urad": float(v.max()), "range_urad": float(np.ptp(v))}
    return out


def rotation_centre_mm(points_mm: ArrayLike, disp_mm: ArrayLike) -> NDArray[np.float64]:
    """Centre of the small rotation that best explains the field motion.

    Fits ``d_s(t) ≈ T(t) + ω(t) × p_s`` per time step by least squares over the
    field points and returns the centre ``c`` with ``T = −ω × c`` from the
    stacked fit (weighted by ω²), shape (2,) [mm]. NaN when there is no rotation.
    """
    p = np.asarray(points_mm, float)
    d = np.asarray(disp_mm, float)
    pm = p - p.mean(0)
    dm = d - d.mean(1, keepdims=True)
    # ω from the rotational part: dm ≈ ω (−pm_y, pm_x)
    perp = np.column_stack([-pm[:, 1], pm[:, 0]])
    omega = np.einsum("tnk,nk->t", dm, perp) / np.sum(perp * perp)
    trans = d.mean(1) - omega[:, None] * np.column_stack([-p[:, 1].mean(), p[:, 0].mean()])
    w = np.sum(omega * omega)
    if w == 0:
        return np.full(2, np.nan)
    # T = ω (c_y, −c_x)  →  c_y = Σ ω T_x / Σ ω², c_x = −Σ ω T_y / Σ ω²
    return np.array([-np.sum(omega * trans[:, 1]) / w, np.sum(omega * trans[:, 0]) / w])


@dataclass(frozen=True)
class RunInfo:
    """What :func:`compute_metrics` reads of a run besides its arrays.

    Built by :meth:`from_scenario`, or from the messages of a bag that carries no
    scenario (``fgs_nodes.evaluate.bagmetrics``), with ``'unknown'`` labels.

    Attributes
    ----------
    name, geometry, estimator_mode, projection : str
        Labels copied into the metrics table.
    seed : int or None
    duration_s : float
        [s] run length.
    settle_s : float
        [s] the metrics ignore samples before this time.
    cameras : tuple of str
        Camera names, in the order of the ``camera_truth_mm`` columns.
    roles : Mapping[str, str]
        Camera name -> role (``core.camera.ROLES``); a camera absent here is an FSC.
    pixel_um : Mapping[str, float]
        Camera name -> pixel pitch [µm] (read for the roll star camera).
    rsc_arcsec_per_px : float
        [arcsec/px] roll seen by the roll star camera per pixel (NaN when unknown).
    """

    name: str
    geometry: str
    estimator_mode: str
    projection: str
    seed: int | None
    duration_s: float
    settle_s: float
    cameras: tuple[str, ...]
    roles: Mapping[str, str] = field(default_factory=dict)
    pixel_um: Mapping[str, float] = field(default_factory=dict)
    rsc_arcsec_per_px: float = float("nan")

    @classmethod
    def from_scenario(cls, sc: "Scenario") -> "RunInfo":
        """The run information of a resolved scenario."""
        return cls(name=sc.name, geometry=sc.settings["geometry"], estimator_mode=sc.nodes["estimator"]["mode"],
                   projection=sc.nodes["optics_plant"]["projection"], seed=sc.seed, duration_s=sc.duration_s,
                   settle_s=sc.settings["settle_s"], cameras=tuple(sc.cameras),
                   roles={n: sc.nodes[n]["role"] for n in sc.cameras},
                   pixel_um={n: sc.nodes[n]["pixel_um"] for n in sc.cameras},
                   rsc_arcsec_per_px=sc.nodes["optics_plant"].get("rsc_arcsec_per_px", float("nan")))


def compute_metrics(run: RunInfo, t_s: ArrayLike, camera_truth_mm: ArrayLike, science_truth_mm: ArrayLike,
                    science_mm: ArrayLike, command_rad: ArrayLike, plate_scale_arcsec_per_mm: float,
                    frame_stamps: Mapping[str, NDArray[np.float64]]) -> dict:
    """The spec's metrics table from recorded arrays (the engine's and the bag evaluation's).

    Parameters
    ----------
    run : RunInfo
    t_s : array_like, shape (K,)
        [s] time of each step.
    camera_truth_mm : array_like, shape (K, C, 2)
        [mm] true camera displacements, columns in ``run.cameras`` order.
    science_truth_mm : array_like, shape (K, S, 2)
        [mm] true science-star displacements.
    science_mm : array_like, shape (S, 2)
        [mm] nominal science-star positions (NaN when unknown).
    command_rad : array_like, shape (K, 2)
        [rad] FSM command (tip, tilt).
    plate_scale_arcsec_per_mm : float
        [arcsec/mm]
    frame_stamps : Mapping[str, ndarray of shape (F,)]
        [s] readout times per camera.

    Returns
    -------
    dict
        JSON-ready: labels, ``sigma_sci_arcsec``, ``science_rms_arcsec`` (S, 2), ``fsc_rms``,
        ``rsc_rms``, ``fsm_command`` [µrad], ``rotation_centre_mm`` (2,), ``camera_rates``;
        statistics over ``t_s >= settle_s``. Every number is finite: what is undefined (the
        rotation centre of a field that does not rotate, frame intervals of a camera with
        fewer than two frames) is None.
    """
    keep = np.asarray(t_s) >= run.settle_s - 1e-12
    k = plate_scale_arcsec_per_mm
    fsc, rsc = {}, {}
    cam_rms_mm = motion_rms(np.asarray(camera_truth_mm)[keep])
    for i, name in enumerate(run.cameras):
        if run.roles.get(name) == "roll_sensor":
            # the RSC sees roll as translation on its own detector: px, and sky arcsec of roll
            px = float(cam_rms_mm[i, 0] / (run.pixel_um[name] * 1e-3))
            rsc[name] = {"x_px": px, "roll_arcsec": px * run.rsc_arcsec_per_px}
            continue
        r = cam_rms_mm[i] * k
        fsc[name] = {"x_arcsec": float(r[0]), "y_arcsec": float(r[1]), "total_arcsec": float(np.hypot(*r))}
    sci = np.asarray(science_truth_mm)[keep]
    rates = {}
    for name, stamps in frame_stamps.items():
        iv = np.diff(stamps)
        rates[name] = {"frames": int(len(stamps)),  # the interval statistics need two frames: None below that
                       "mean_rate_hz": float(1.0 / iv.mean()) if len(iv) else None,
                       "interval_mean_s": float(iv.mean()) if len(iv) else None,
                       "interval_std_s": float(iv.std()) if len(iv) else None}
    centre = rotation_centre_mm(science_mm, sci)
    return {
        "scenario": run.name,
        "geometry": run.geometry,
        "estimator": run.estimator_mode,
        "projection": run.projection,
        "seed": run.seed,
        "duration_s": run.duration_s,
        "sigma_sci_arcsec": sigma_sci(sci, k),
        "science_rms_arcsec": (motion_rms(sci) * k).tolist(),
        "fsc_rms": fsc,
        "rsc_rms": rsc,
        "fsm_command": fsm_stats(np.asarray(command_rad)[keep]),
        "rotation_centre_mm": centre.tolist() if np.all(np.isfinite(centre)) else None,  # None: no rotation
        "camera_rates": rates,
    }
