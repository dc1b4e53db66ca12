"""Reference engine: the whole closed loop in one process, no ROS.

It steps the loop at Δt in the order the node graph uses, with the same named
random streams, so the graph can be checked against it message by message:

1. disturbance: attitude δθ(t_k)
2. optics plant: true displacements with the applied FSM state u_k
3. each camera (scenario order): integrate, and read out if due; a frame is
   published (held by the estimator) at the first step at or after its
   stamp + the camera's latency (at once when the latency is 0)
4. estimator: zero-order hold of every readout, then the estimate at t_k
   (``kalman``: first the gyro samples taken by t_k and the FSM state u_k, then
   the step's frames, :mod:`fgs_nodes.core.kalman`)
5. controller: PI command u_c,k; the FSM advances to u_{k+1}
6. with a ``roll_actuator`` block (:mod:`fgs_nodes.core.roll`): the roll controller's command from the
   estimate's roll; the actuator advances to r_{k+1}. The plant (2.) applies r_k: on the science stars'
   trace alone (derotator) or on every trace (roll stage)

A scenario with a ``gyro`` block also samples the gyro (:mod:`fgs_nodes.core.gyro`)
over the whole run, whatever the estimator (its samples are recorded).
"""
from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from numpy.typing import NDArray

from . import camera as cam
from . import estimator as est
from .control import FsmState, PiState, fsm_update, pi_update
from .gyro import GyroParams, samples_through
from .kalman import Frame
from .metrics import RunInfo, compute_metrics
from .model import (camera_params, controller_params, disturbance_modes, estimator_params, kalman_filter,
                    roll_actuator_params, roll_boresight_per_image, scenario_gyro_series, scenario_plant_model)
from .rng import stream
from .roll import STREAM as ROLL_STREAM
from .roll import RollActuator, RollPiState, corrected_attitude, roll_metrics, roll_pi_update
from .scenario import Scenario


@dataclass
class CameraRecord:
    """Every readout of one camera, arrays of length F: from an engine run, or read from a bag.

    Attributes
    ----------
    name : str
    camera_id : int
        ``fgs_msgs/Centroid.camera_id`` (1 FSC1, 2 FSC2, 3 RSC).
    role : str
        One of :data:`fgs_nodes.core.camera.ROLES`.
    stamp_s : ndarray, shape (F,)
        [s] readout time (end of exposure).
    frame_seq : ndarray of int64, shape (F,)
    valid : ndarray of bool, shape (F,)
    x_px, y_px : ndarray, shape (F,)
        [px] measured centroid, camera pixel frame.
    x_mm, y_mm : ndarray, shape (F,)
        [mm] the same on the focal plane.
    exposure_s : ndarray, shape (F,)
        [s] exposure length of each frame.
    step : ndarray of int64, shape (F,), or None
        Plant step each frame was published at (the readout's step plus the camera's latency; engine runs,
        None when read from a bag).
    camera_ids : ndarray of int64, shape (F,), or None
        ``camera_id`` of each frame as recorded (read from a bag, where a stray publisher may
        have sent another id; None for engine runs: every frame is ``camera_id``).
    mode, snr, flux_e : ndarray, shape (F,), or None
        The guider's mode code (:data:`fgs_nodes.core.guiding.MODES`), measured SNR [-] and flux [e-].
    """

    name: str
    camera_id: int
    role: str
    stamp_s: NDArray[np.float64]                # (F,) [s]
    frame_seq: NDArray[np.int64]                # (F,) [-]
    valid: NDArray[np.bool_]                    # (F,)
    x_px: NDArray[np.float64]                   # (F,) [px]
    y_px: NDArray[np.float64]                   # (F,) [px]
    x_mm: NDArray[np.float64]                   # (F,) [mm]
    y_mm: NDArray[np.float64]                   # (F,) [mm]
    exposure_s: NDArray[np.float64]             # (F,) [s]
    step: NDArray[np.int64] | None = None       # (F,) [-], engine runs only
    camera_ids: NDArray[np.int64] | None = None  # (F,) [-], bags only
    mode: NDArray[np.int64] | None = None       # (F,) [-] guiding.MODES code (0 TRACK); None: not recorded
    snr: NDArray[np.float64] | None = None      # (F,) [-] measured SNR (0: fixed noise model)
    flux_e: NDArray[np.float64] | None = None   # (F,) [e-] measured star flux (0: fixed noise model)


@dataclass
class Result:
    """Everything a run produced, per step (length K) and per camera frame.

    Arrays: ``t_s`` (K,), ``attitude_rad`` (K, 3), ``fsm_rad`` applied (K, 2),
    ``command_rad`` (K, 2), ``integral_mm_s`` (K, 2), ``estimate_mm`` (K, 2),
    ``estimate_valid`` (K,), ``weights`` (K, I), ``ages_s`` (K, I),
    ``camera_truth_mm`` (K, C, 2), ``science_truth_mm`` (K, S, 2), ``roll_rad`` (K,) [rad]
    the estimator's image-roll estimate and ``roll_valid`` (K,) whether it is one
    (``core.estimator.EstimateOut``: only ``rigid`` and ``kalman`` estimate roll); with a gyro
    block, ``gyro_t_s`` (J,) [s] the sample times (``core.gyro.sample_ns``) and ``gyro_rate_rad_s``
    (J, 3) [rad/s] the measured body rates (empty without one); with a roll_actuator block,
    ``roll_command_rad`` (K,) [rad] the roll controller's command, ``roll_integral_rad_s`` (K,) [rad s] its
    integrator, ``roll_actuator_rad`` (K,) [rad] the actuator's applied image roll r_k and
    ``roll_position_rad`` (K,) [rad] its continuous state (before quantisation and noise; empty without one).
    """

    scenario: Scenario
    t_s: NDArray[np.float64]
    attitude_rad: NDArray[np.float64]
    fsm_rad: NDArray[np.float64]
    command_rad: NDArray[np.float64]
    integral_mm_s: NDArray[np.float64]
    estimate_mm: NDArray[np.float64]
    estimate_valid: NDArray[np.bool_]
    weights: NDArray[np.float64]
    ages_s: NDArray[np.float64]
    cameras: dict[str, CameraRecord]
    camera_truth_mm: NDArray[np.float64]
    science_truth_mm: NDArray[np.float64]
    science_mm: NDArray[np.float64]
    plate_scale_arcsec_per_mm: float
    wall_s: float = 0.0
    extra: dict = field(default_factory=dict)
    roll_rad: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))   # (K,) [rad]
    roll_valid: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, bool))  # (K,)
    gyro_t_s: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))         # (J,) [s]
    gyro_rate_rad_s: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))  # (J, 3) [rad/s]
    roll_command_rad: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))   # (K,) [rad]
    roll_actuator_rad: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))  # (K,) [rad] applied
    roll_integral_rad_s: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))  # (K,) [rad s]
    roll_position_rad: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))    # (K,) [rad]

    def metrics(self) -> dict:
        """The spec's metrics as a JSON-ready dict (arcsec unless the key says otherwise); with a roll actuator
        also ``roll_actuator`` (:func:`fgs_nodes.core.roll.roll_metrics`)."""
        m = compute_metrics(RunInfo.from_scenario(self.scenario), self.t_s, self.camera_truth_mm,
                            self.science_truth_mm, self.science_mm, self.command_rad,
                            self.plate_scale_arcsec_per_mm, {n: c.stamp_s for n, c in self.cameras.items()})
        if len(self.roll_actuator_rad):
            m["roll_actuator"] = roll_metrics(self.t_s, self.roll_actuator_rad, self.roll_rad, self.roll_valid,
                                              self.science_truth_mm, self.plate_scale_arcsec_per_mm, self.scenario,
                                              self.attitude_rad[:, 2],
                                              roll_boresight_per_image(self.scenario.nodes["optics_plant"]))
        return m


def run(scenario: Scenario, *, progress: Callable[[float], None] | None = None) -> Result:
    """Run ``scenario`` in-process.

    Parameters
    ----------
    scenario : Scenario
    progress : callable, optional
        Called with the fraction done (0..1) about every 10 % of the run.

    Returns
    -------
    Result
    """
    wall0 = time.perf_counter()
    dt = scenario.dt_s
    K = scenario.n_steps
    closed = scenario.settings["loop_closed"]
    modes = disturbance_modes(scenario.nodes["disturbance"])
    plant = scenario_plant_model(scenario)
    cams = camera_params(scenario)
    rngs = [stream(scenario.seed, f"camera/{c.name}") for c in cams]
    guide_rngs = [stream(scenario.seed, cam.guide_stream(c.name)) if c.guiding.guiding_modes else None for c in cams]
    pending: list[list[tuple[int, cam.Centroid]]] = [[] for _ in cams]   # read out, not yet published: (step, c)
    latent = any(c.latency_s > 0.0 for c in cams)
    cstate = [cam.initial_state(c) for c in cams]
    ep = estimator_params(scenario)
    zoh = est.initial_state(ep)
    cp = controller_params(scenario)
    pi, fsm = PiState(), FsmState()
    n_in = len(ep.inputs)
    gyro = scenario_gyro_series(scenario)
    kf = kalman_filter(scenario)
    slot = {name: i for i, name in enumerate(ep.inputs)}
    kalman_gyro = kf is not None and kf.model.gyro is not None
    gp = GyroParams.from_params(scenario.nodes["gyro"]) if kalman_gyro else None
    j_next = 1
    rp = roll_actuator_params(scenario)
    if rp is not None:
        actuator = RollActuator(rp, stream(scenario.seed, ROLL_STREAM))
        rpi = RollPiState()
        roll_per_image = roll_boresight_per_image(scenario.nodes["optics_plant"])
        roll_stage = rp.moves_guide_stars
    roll_act_l, roll_cmd_l, roll_int_l, roll_pos_l = [], [], [], []

    t_all = np.arange(K) * dt
    att_all = modes.attitude_rad(t_all) if K else np.zeros((0, 3))
    att_list = att_all.tolist()
    fsm_l, cmd_l, int_l, est_l = [], [], [], []
    frames: list[list[tuple]] = [[] for _ in cams]
    exposure_all_zero = all(c.exposure_s == 0.0 for c in cams)
    lead = max(c.exposure_s for c in cams)
    next_event = min(s.next_readout_s for s in cstate) - lead
    next_report = 0.1

    for k in range(K):
        t = k * dt
        att = att_list[k]
        if rp is not None:   # 2. the actuator's applied roll r_k (the guide stars see it on the roll stage only)
            r_k = actuator.state.applied_rad
            roll_act_l.append(r_k)
            roll_pos_l.append(actuator.state.position_rad)
            if roll_stage:
                att = corrected_attitude(att, r_k * roll_per_image)
        step_frames = []
        if kf is not None:  # 4. (kalman) the gyro samples taken by t_k, then the applied FSM state u_k
            if kalman_gyro:
                for j in range(j_next, samples_through(gp, t) + 1):
                    kf.add_gyro(j, gyro.rate_rad_s[j - 1])
                    j_next = j + 1
            kf.set_fsm(k, fsm.tip_rad, fsm.tilt_rad)
        # 3. cameras: trace only when some camera has its shutter open at this step.
        if t >= next_event - cam.TIME_EPS_S:
            if exposure_all_zero:
                due = [i for i in range(len(cams)) if cam.readout_due(cstate[i], t)]
            else:
                due = [i for i in range(len(cams)) if cam.is_exposing(cams[i], cstate[i], t)]
            truth = plant.camera_truth_fast_mm(att, fsm.tip_rad, fsm.tilt_rad)
            for i in due:
                c = cams[i]
                cstate[i] = cam.integrate(c, cstate[i], t, truth[i][0], truth[i][1])
                if cam.readout_due(cstate[i], t):
                    m, cstate[i] = cam.read_out(c, cstate[i], t, rngs[i], guide_rngs[i])
                    if m is not None:  # None: star lost, no frame
                        pending[i].append((k, m))
            next_event = min(s.next_readout_s - c.exposure_s for s, c in zip(cstate, cams))
        # 3b. the frames whose readout and processing are over by t_k are published (at once without latency)
        if latent or any(pending):
            for i, c in enumerate(cams):
                while pending[i] and cam.published(pending[i][0][1], t):
                    k_r, m = pending[i].pop(0)
                    frames[i].append((m.stamp_s, k, m.frame_seq, m.valid, m.x_px, m.y_px, m.x_mm, m.y_mm,
                                      cam.MODE_CODES[m.mode], m.snr, m.flux_e))
                    zoh = est.hold(ep, zoh, c.name, m.x_mm, m.y_mm, m.stamp_s, m.valid)
                    if kf is not None and m.valid and c.name in slot:
                        step_frames.append(Frame(slot[c.name], m.frame_seq, m.x_mm, m.y_mm, m.exposure_s, k - k_r))
        # 4. estimator
        if kf is not None:
            kf.add_frames(k, step_frames)
            e = est.estimate(ep, est.KalmanState(zoh, kf), t)
        else:
            e = est.estimate(ep, zoh, t)
        est_l.append(e)
        # 5. controller and FSM
        fsm_l.append((fsm.tip_rad, fsm.tilt_rad))
        if closed:
            pi = pi_update(cp, pi, e.valid, e.x_mm, e.y_mm, dt)
            fsm = fsm_update(cp, fsm, pi.tip_rad, pi.tilt_rad, dt)
        cmd_l.append((pi.tip_rad, pi.tilt_rad))
        int_l.append((pi.integral_x_mm_s, pi.integral_y_mm_s))
        if rp is not None:   # 6. roll controller and actuator
            if closed:
                rpi = roll_pi_update(rp, rpi, e.roll_valid, e.roll_rad, r_k, dt)
                actuator.advance(rpi.command_rad, dt)
            roll_cmd_l.append(rpi.command_rad)
            roll_int_l.append(rpi.integral_rad_s)
        if progress is not None and (k + 1) >= next_report * K:
            progress((k + 1) / K)
            next_report += 0.1

    fsm_rad = np.array(fsm_l, dtype=float).reshape(K, 2)
    command = np.array(cmd_l, dtype=float).reshape(K, 2)
    integ = np.array(int_l, dtype=float).reshape(K, 2)
    est_xy = np.array([(e.x_mm, e.y_mm) for e in est_l], dtype=float).reshape(K, 2)
    est_valid = np.array([e.valid for e in est_l], dtype=bool)
    roll = np.array([e.roll_rad for e in est_l], dtype=float).reshape(K)
    roll_valid = np.array([e.roll_valid for e in est_l], dtype=bool).reshape(K)
    weights = np.array([e.weights for e in est_l], dtype=float).reshape(K, n_in)
    ages = np.array([e.ages_s for e in est_l], dtype=float).reshape(K, n_in)
    att_cam = att_sci = att_all
    if rp is not None:
        att_sci = att_all.copy()
        att_sci[:, 2] = att_all[:, 2] - np.array(roll_act_l, dtype=float) * roll_per_image
        att_cam = att_sci if roll_stage else att_all
    camera_truth = plant.camera_truth_mm(att_cam, fsm_rad[:, 0], fsm_rad[:, 1])
    science_truth = plant.science_truth_mm(att_sci, fsm_rad[:, 0], fsm_rad[:, 1])
    records = {}
    for c, fr in zip(cams, frames):
        a = np.array(fr, dtype=float).reshape(-1, 11)
        records[c.name] = CameraRecord(c.name, c.camera_id, c.role, stamp_s=a[:, 0],
                                       frame_seq=a[:, 2].astype(np.int64), valid=a[:, 3].astype(bool),
                                       x_px=a[:, 4], y_px=a[:, 5], x_mm=a[:, 6], y_mm=a[:, 7],
                                       exposure_s=np.full(len(a), float(c.exposure_s)), step=a[:, 1].astype(np.int64),
                                       mode=a[:, 8].astype(np.int64), snr=a[:, 9], flux_e=a[:, 10])
    return Result(scenario, t_all, att_all, fsm_rad, command, integ, est_xy, est_valid, weights, ages,
                  records, camera_truth, science_truth, plant.science_mm, plant.plate_scale_arcsec_per_mm,
                  wall_s=time.perf_counter() - wall0, roll_rad=roll, roll_valid=roll_valid,
                  gyro_t_s=(gyro.t_ns * 1e-9) if gyro is not None else np.zeros(0),
                  gyro_rate_rad_s=gyro.rate_rad_s if gyro is not None else np.zeros((0, 3)),
                  roll_command_rad=np.array(roll_cmd_l, dtype=float),
                  roll_actuator_rad=np.array(roll_act_l, dtype=float),
                  roll_integral_rad_s=np.array(roll_int_l, dtype=float),
                  roll_position_rad=np.array(roll_pos_l, dtype=float))


def sigma_sci_without_roll_loop_arcsec(scenario: Scenario) -> float | None:
    """σ̄_sci [arcsec] of the reference engine's run of ``scenario`` with its ``roll_actuator`` block removed (same
    seed, duration and everything else): the counterfactual of a run with a roll loop, which can only be simulated.
    None for a scenario without a roll actuator."""
    if "roll_actuator" not in scenario.nodes:
        return None
    return run(scenario.without("roll_actuator")).metrics()["sigma_sci_arcsec"]


def print_progress(label: str) -> Callable[[float], None]:
    """A progress callback that prints ``label: NN %`` to stderr."""
    def report(frac: float) -> None:
        print(f"  {label}: {frac * 100:3.0f} %", file=sys.stderr, flush=True)
    return report
