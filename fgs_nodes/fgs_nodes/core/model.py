"""Build the frozen models of a scenario once; the engine and the nodes share this."""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Sequence

import numpy as np
from numpy.typing import NDArray

from .camera import CameraParams
from .control import ControllerParams
from .disturbance import ARCSEC_TO_RAD, AXES, AttitudeSource, AxisSpec, build_modes
from .estimator import EstimatorParams
from .gyro import STREAM as GYRO_STREAM
from .gyro import GyroParams, GyroSeries, gyro_series, run_samples
from .optics import OpticsParams, OpticsPlant, science_layout_mm
from .rng import stream
from .roll import RollParams, image_roll_per_boresight_roll
from .scenario import Scenario


def disturbance_modes(p: dict) -> AttitudeSource:
    """The disturbance's mode table, phases drawn from the ``disturbance`` stream of the seed.

    With ``attitude_csv`` set, the recorded series instead (same ``attitude_rad(t_s)``
    interface), checked to cover the run.
    """
    if p.get("attitude_csv"):
        from .attitude_series import load_attitude_csv
        series = load_attitude_csv(p["attitude_csv"], interpolation=p.get("attitude_interpolation", "linear"),
                                   time_offset_s=p.get("attitude_time_offset_s", 0.0))
        series.check_covers(0.0, max(0.0, (round(p["duration_s"] / p["dt_s"]) - 1) * p["dt_s"]))
        return series
    axes = {ax: AxisSpec(tuple(p[f"{ax}_amplitudes_arcsec"]), tuple(p[f"{ax}_frequencies_hz"]),
                         tuple(p[f"{ax}_phases_rad"]), tuple(p[f"{ax}_psd_frequencies_hz"]),
                         tuple(p[f"{ax}_psd_arcsec2_per_hz"])) for ax in AXES}
    return build_modes(axes, random_phases=p["random_phases"], rng=stream(p["seed"], "disturbance"),
                       duration_s=max(p["duration_s"], p["dt_s"]), psd_resolution_hz=p["psd_resolution_hz"] or None)


def scenario_gyro_series(scenario: Scenario) -> GyroSeries | None:
    """The gyro series of a scenario with a ``gyro`` block (None without one): its parameters, the
    scenario's disturbance and the ``gyro`` stream of its seed, over the run's steps."""
    block = scenario.nodes.get("gyro")
    if block is None:
        return None
    gp = GyroParams.from_params(block)
    return gyro_series(gp, disturbance_modes(scenario.nodes["disturbance"]),
                       run_samples(gp, scenario.n_steps, scenario.dt_s), stream(scenario.seed, GYRO_STREAM))


@dataclass(frozen=True)
class PlantModel:
    """What the optics plant computes each step, for the cameras and the science stars.

    Attributes
    ----------
    camera_names : tuple of str
        All cameras, in scenario order.
    traced : tuple of int
        Indices (into ``camera_names``) of the focal-plane cameras, traced through the FSM.
    roll_sensors : tuple of int
        Indices of roll star cameras (roll seen as translation, not through the FSM).
    optics : OpticsPlant
        Traces the focal-plane cameras' centres followed by the science stars.
    camera_optics : OpticsPlant
        Traces the focal-plane cameras' centres only (the per-step hot path).
    science_mm : ndarray, shape (S, 2)
    rsc_mm_per_rad : ndarray, shape (n_roll_sensors,)
        Roll-sensor image displacement per radian of roll [mm/rad].
    plate_scale_arcsec_per_mm : float
    """

    camera_names: tuple[str, ...]
    traced: tuple[int, ...]
    roll_sensors: tuple[int, ...]
    optics: OpticsPlant
    camera_optics: OpticsPlant
    science_mm: NDArray[np.float64]
    rsc_mm_per_rad: NDArray[np.float64]
    plate_scale_arcsec_per_mm: float

    def camera_truth_mm(self, attitude_rad, tip_rad, tilt_rad) -> NDArray[np.float64]:
        """True displacement at every camera, shape (C, 2) or (T, C, 2) [mm]: :meth:`camera_truth_fast_mm`'s
        arithmetic over the steps (:class:`fgs_nodes.core.raytrace.CameraStepTrace`), so equal to it to the bit."""
        att = np.asarray(attitude_rad, float)
        one = att.ndim == 1
        att = att.reshape(-1, 3)
        tip = np.broadcast_to(np.asarray(tip_rad, float), att.shape[:1])
        tilt = np.broadcast_to(np.asarray(tilt_rad, float), att.shape[:1])
        cols = [None] * len(self.camera_names)
        for i0 in range(0, len(att), TRACE_BLOCK):
            sl = slice(i0, i0 + TRACE_BLOCK)
            if self.traced:
                r, p = self._camera_trace.rays(att[sl, None])                       # (3, Ct, T, 1) each
                xy = self._camera_trace.step(r, p, tip[sl, None], tilt[sl, None])
                for j, i in enumerate(self.traced):
                    cols[i] = cols[i] or []
                    cols[i].append(xy[:, 0, j])
            for i, k in zip(self.roll_sensors, self.rsc_mm_per_rad):
                cols[i] = cols[i] or []
                cols[i].append(np.stack([att[sl, 2] * float(k), np.zeros(len(att[sl]))], axis=-1))
        out = np.stack([np.concatenate(c) if c else np.zeros((len(att), 2)) for c in cols], axis=1) \
            if cols else np.zeros((len(att), 0, 2))
        return out[0] if one else out

    @cached_property
    def _camera_trace(self):
        from .raytrace import CameraStepTrace
        return CameraStepTrace([self])

    @cached_property
    def _field_trace(self):
        from .raytrace import FieldTrace
        return FieldTrace([self.optics], first=len(self.traced))

    def camera_truth_fast_mm(self, attitude_rad, tip_rad: float, tilt_rad: float) -> list[tuple[float, float]]:
        """:meth:`camera_truth_mm` for one step in plain floats (the engine's hot path)."""
        traced = self.camera_optics.displacement_fast_mm(attitude_rad, tip_rad, tilt_rad) if self.traced else []
        out = [(0.0, 0.0)] * len(self.camera_names)
        for i, xy in zip(self.traced, traced):
            out[i] = xy
        for i, k in zip(self.roll_sensors, self.rsc_mm_per_rad):
            out[i] = (float(attitude_rad[2]) * float(k), 0.0)
        return out

    def science_truth_mm(self, attitude_rad, tip_rad, tilt_rad) -> NDArray[np.float64]:
        """True displacement of every science star, shape (S, 2) or (T, S, 2) [mm]
        (:class:`fgs_nodes.core.raytrace.FieldTrace`, in blocks of steps)."""
        att = np.asarray(attitude_rad, float)
        one = att.ndim == 1
        att = att.reshape(-1, 3)
        tip = np.broadcast_to(np.asarray(tip_rad, float), att.shape[:1])
        tilt = np.broadcast_to(np.asarray(tilt_rad, float), att.shape[:1])
        # C order, whatever layout the trace works in: a reduction's rounding follows the memory layout (the
        # roll metrics' mean over the stars of the engine's and of a bag's science truth must be the same bits)
        out = np.ascontiguousarray(np.concatenate([self._field_trace.displacement_mm(att[i:i + TRACE_BLOCK, None], tip[i:i + TRACE_BLOCK, None],
                                                                tilt[i:i + TRACE_BLOCK, None])[:, 0]
                              for i in range(0, len(att), TRACE_BLOCK)])) if len(att) else \
            np.zeros((0, len(self.science_mm), 2))
        return out[0] if one else out


TRACE_BLOCK = 512   # [steps] traced at a time (temporaries stay small)


def plant_model(optics_plant: dict, cameras: Sequence[CameraParams]) -> PlantModel:
    """Build the plant from the ``optics_plant`` parameters and the cameras' parameters.

    Parameters
    ----------
    optics_plant : dict
        The ``optics_plant`` node's parameters (see ``SCHEMA["optics_plant"]``).
    cameras : sequence of CameraParams
        Every camera, in scenario order (positions, roles and pixel pitch are used).
    """
    p = optics_plant
    traced = tuple(i for i, c in enumerate(cameras) if c.role != "roll_sensor")
    rolls = tuple(i for i, c in enumerate(cameras) if c.role == "roll_sensor")
    if rolls and not p["rsc_arcsec_per_px"] > 0:
        raise ValueError("optics_plant.rsc_arcsec_per_px must be > 0 when a camera has role roll_sensor")
    cam_pts = np.array([[cameras[i].position_x_mm, cameras[i].position_y_mm] for i in traced],
                       dtype=float).reshape(-1, 2)
    sci = science_layout_mm(p["science_layout"], p["science_extent_x_mm"], p["science_extent_y_mm"],
                            p["science_x_mm"], p["science_y_mm"])
    op = OpticsParams.from_params(p)
    rsc = np.array([cameras[i].pixel_mm / (p["rsc_arcsec_per_px"] * ARCSEC_TO_RAD) for i in rolls])
    return PlantModel(tuple(c.name for c in cameras), traced, rolls, OpticsPlant(op, np.vstack([cam_pts, sci])),
                      OpticsPlant(op, cam_pts), sci, rsc, p["plate_scale_arcsec_per_um"] * 1e3)


def scenario_plant_model(scenario: Scenario) -> PlantModel:
    """:func:`plant_model` for a whole scenario."""
    return plant_model(scenario.nodes["optics_plant"], camera_params(scenario))


def camera_params(scenario: Scenario) -> tuple[CameraParams, ...]:
    return tuple(CameraParams.from_params(c, scenario.nodes[c]) for c in scenario.cameras)


def estimator_params(scenario: Scenario) -> EstimatorParams:
    """The estimator's parameters, with its inputs' focal-plane positions from their camera blocks."""
    inputs = scenario.nodes["estimator"]["inputs"]
    return EstimatorParams.from_params(scenario.nodes["estimator"], {c: scenario.nodes[c] for c in inputs})


def kalman_filter(scenario: Scenario):
    """A new :class:`fgs_nodes.core.kalman.KalmanFilter` for a ``mode: kalman`` scenario (None for the other modes)."""
    est = scenario.nodes["estimator"]
    if est["mode"] != "kalman":
        return None
    from .kalman import filter_from_blocks
    cams = {c.name: c for c in camera_params(scenario)}
    return filter_from_blocks(est, cams, scenario.nodes["optics_plant"], scenario.nodes.get("gyro"), scenario.dt_s)


def controller_params(scenario: Scenario) -> ControllerParams:
    return ControllerParams.from_params(scenario.nodes["fsm_controller"])


def roll_actuator_params(scenario: Scenario) -> RollParams | None:
    """The ``roll_actuator`` block's parameters (None without one: no roll loop)."""
    block = scenario.nodes.get("roll_actuator")
    return None if block is None else RollParams.from_params(block)


def roll_boresight_per_image(optics_plant: dict) -> float:
    """``1 / g`` [rad/rad]: the boresight roll the plant applies per radian of the roll actuator's image roll,
    ``g`` the image roll per boresight roll at the science stars (:func:`fgs_nodes.core.roll.image_roll_per_boresight_roll`)."""
    p = optics_plant
    sci = science_layout_mm(p["science_layout"], p["science_extent_x_mm"], p["science_extent_y_mm"],
                            p["science_x_mm"], p["science_y_mm"])
    return 1.0 / image_roll_per_boresight_roll(OpticsParams.from_params(p), sci)
