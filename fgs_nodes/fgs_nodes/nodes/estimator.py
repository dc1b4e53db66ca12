"""estimator: single-star, multi-star, rigid-body or Kalman fine-guidance estimate, one Estimate(k) per control step.

Step k is estimated once every input camera has acked step k (lockstep: a
camera's StepAck(k) acks every step since its previous one, with the same
frame count) and every centroid it announced (frames_published) has arrived; those centroids are held
(zero-order hold, frame_seq order) before the estimate — the reference
engine's order, whatever order the topics deliver in.
realtime: a step is estimated when every input camera acked it (or some camera
is already RT_SKIP_STEPS ahead, so a lost ack cannot stall the loop), holding
whatever centroids have arrived.

Every received centroid passes ``core.gate.check_centroid`` first (camera id,
finite, on the detector, not stamped in the future, frame_seq and stamp in
order); one that fails is dropped, counted and reported (``InputChecks``): its
camera's held centroid ages, and after ``max_age_s`` the input is not used.
Parameters: the ``estimator`` block and each input camera's block as
``camera.<name>.<key>`` (ids, detectors, rates).

mode kalman (``core.kalman``): the ``optics_plant`` block as ``optics.<key>``
(the filter's Jacobians) and, gyro-aided, the ``gyro`` block as ``gyro.<key>``;
it also subscribes /fgs/fsm/state (the applied FSM angles u_k, u_0 = 0) and,
gyro-aided, /fgs/gyro/rate (sensor_msgs/Imu, sample j from its stamp). lockstep:
step k also waits for FsmState(k) and every gyro sample taken by t_k, and feeds
the filter as the engine does: the samples in order, u_k, then the step's frames.
A gyro sample that is not finite is replaced by the last good one (counted);
realtime: whatever has arrived is used (missing samples held).

Each Estimate is serialised once, from the values (``fgs_nodes.cdr``); the
centroids are taken raw and read in place (``fgs_nodes.cdr.centroid``), the
cameras' StepAcks (about one per camera per frame) too
(``bag.step_ack_fields``, the recorder's reader; bytes too short for a
StepAck are dropped and counted, malformed).
"""
from __future__ import annotations

import math
import time

import numpy as np
from builtin_interfaces.msg import Time
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu

from fgs_msgs.msg import Centroid, Estimate, FsmState, StepAck

from .. import bag as B
from .. import cdr
from .. import topics as T
from ..core import estimator as est
from ..core import gate
from ..core import gyro as G
from ..core.kalman import Frame, filter_from_blocks
from ..core.params import OWN
from ..core.timebase import n_steps, stamp_from_ns, stamp_ns, stamp_s, step_of_stamp
from .base import FgsNode
from .inputs import InputChecks
from .messages import to_time
from .spin import spin_main
from .stepbuffer import StepBuffer

RT_SKIP_STEPS = 5
REJECTED = object()        # lockstep: a frame that failed a value check still fills its frame_seq slot


class Estimator(FgsNode):
    node_type = 'estimator'

    def __init__(self, **node_options):
        super().__init__('estimator', **node_options)
        # the inputs' blocks first: rigid needs their focal-plane positions
        self.cams = self.declare_cameras(list(self.p['inputs']))
        self.ep = est.EstimatorParams.from_params(self.p, self.cams)
        self.zoh = est.initial_state(self.ep)
        self.dt = self.p['dt_s']
        self.inputs = list(self.ep.inputs)
        self.mode_code = est.MODE_CODES[self.ep.mode]
        self.slot = {c: i for i, c in enumerate(self.inputs)}
        self.acks = StepBuffer(len(self.inputs))  # step -> (frames_published, stamp) per input; .next: next step
        self.last_ack = {c: -1 for c in self.inputs}
        self.centroids = {c: StepBuffer() for c in self.inputs}  # by frame_seq; .next: frames held so far
        self.gates = {c: gate.GateParams.for_camera(self.cams[c], future_tolerance_s=self.p['future_tolerance_s'],
                                                    max_frame_gap=self.p['max_frame_gap']) for c in self.inputs}
        self.gate_state = {c: gate.GateState() for c in self.inputs}
        self.K = n_steps(self.p['duration_s'], self.dt)
        self.checks = InputChecks(self, n_steps=self.K)
        self.kalman = self.ep.mode == 'kalman'
        self.kf, self.gp = None, None
        self.epoch_ns = 0
        if self.kalman:
            self._init_kalman()
        q = self.time_mode
        self.pub = self.topic_publisher(Estimate, T.ESTIMATE)
        self.encoder = cdr.EstimateEncoder('focal_plane', self.inputs)
        self.subs = [self.topic_subscription(Centroid, T.centroid_topic(c), self._centroid_cb(c), read=cdr.centroid,
                                             checks=self.checks) for c in self.inputs]
        self.epoch = 0.0
        self.clock_sub = self.topic_subscription(Clock, T.CLOCK, self.on_clock)
        self.ack_sub = self.topic_subscription(StepAck, T.LOCKSTEP_ACK, self.on_ack, checks=self.checks,
                                               read=lambda raw: (B.step_ack_fields(raw), B.stamp_ns(raw)))

    def _init_kalman(self) -> None:
        """mode kalman: the filter (from the same blocks as the engine's), the FSM-state buffer and the gyro."""
        optics = self.declare_specs(OWN['optics_plant'], prefix='optics.')
        gyro = self.declare_specs(OWN['gyro'], prefix='gyro.') if self.p['gyro_aided'] else None
        try:
            self.kf = filter_from_blocks(self.p, self.cams, optics, gyro, self.dt)
        except ValueError as exc:
            self._fail(str(exc))
        self.gp = self.kf.model.gyro
        self.fsm = StepBuffer()          # lockstep: u_k by step (u_0 = 0: no FsmState(0) is published)
        self.fsm.put(0, (0.0, 0.0))
        self.latest_fsm = (0.0, 0.0)
        self.fsm_sub = self.topic_subscription(FsmState, T.FSM_STATE, self.on_fsm)
        if self.gp is not None:
            self.J = G.run_samples(self.gp, n_steps(self.p['duration_s'], self.dt), self.dt)
            self.gyro = StepBuffer(start=1)   # samples by j; .next: the next one to feed the filter
            self.gyro_held = np.zeros(3)       # the last good sample (a rejected or, realtime, missing one's stand-in)
            self.gyro_sub = self.topic_subscription(Imu, T.GYRO, self.on_gyro)

    def describe(self) -> str:
        e = self.ep
        how = f'active {e.active_camera}' if e.mode == 'single' else f'weights {list(e.weights)}, decay {e.decay_s:g} s'
        if e.mode in ('rigid', 'kalman'):
            how += f', error at ({e.correction_x_mm:g}, {e.correction_y_mm:g}) mm'
        if e.mode == 'kalman':
            how = (f'gyro {self.gp.rate_hz:g} Hz' if self.gp is not None else 'no gyro') + how[how.index(','):]
        kind = {'rigid': 'rigid-body', 'kalman': 'Kalman filter'}.get(e.mode, f'{e.mode}-star')
        return f'{kind} over {", ".join(e.inputs)} ({how}, inputs stale after {e.max_age_s:g} s)'

    def on_fsm(self, msg: FsmState) -> None:
        u = self.latest_fsm = self.checks.fsm_angles(msg, self.latest_fsm)
        if self.lockstep:
            if not self.fsm.put(msg.step, u):
                self.checks.reject(T.FSM_STATE, 'seq_repeat', f'step {msg.step} already estimated')
                return
            self._advance()

    def on_gyro(self, msg: Imu) -> None:
        ns = stamp_ns(msg.header.stamp) - self.epoch_ns
        j = G.sample_index(self.gp, ns)
        w = (msg.angular_velocity.x, msg.angular_velocity.y, msg.angular_velocity.z)
        detail = f'sample {j}, stamp {ns * 1e-9:.6f} s, rate {w} rad/s'
        if not 1 <= j <= self.J or G.sample_ns(self.gp, j) != ns:
            self.checks.reject(T.GYRO, 'malformed', detail + ': not a sample time of this gyro')
            return
        if j < self.gyro.next or self.gyro.has(j):
            self.checks.reject(T.GYRO, 'seq_repeat', detail)
            return
        if not all(map(math.isfinite, w)):
            self.checks.reject(T.GYRO, 'non_finite', detail, held=True)
            if self.lockstep:   # its slot is filled (the last good rate stands in), so the step can complete
                self.gyro.put(j, REJECTED)
                self._advance()
            return
        self.gyro.put(j, np.array(w, dtype=float))
        self._advance()

    def _kalman_inputs(self, k: int, t: float) -> None:
        """Feed the filter step k's gyro samples (in order) and FSM state, as the engine does."""
        if self.gp is not None:
            upto = G.samples_through(self.gp, t)
            if not self.lockstep:
                upto = min(upto, max(self.gyro.indices(), default=self.gyro.next - 1))
            for j in range(self.gyro.next, upto + 1):
                v = self.gyro.take(j)   # releases j (and any below)
                if v is None or v is REJECTED:
                    v = self.gyro_held
                self.gyro_held = v
                self.kf.add_gyro(j, v)
        if self.lockstep:
            u = self.fsm.take(k)
        else:
            u = self.latest_fsm
        self.kf.set_fsm(k, *u)

    def _latency_steps(self, m: cdr.CentroidView, t: float) -> int:
        """Realtime: steps from a centroid's stamp (its readout) to the step ``t`` [s] it is estimated in."""
        return max(0, int(round((t - (stamp_s(m) - self.epoch)) / self.dt)))

    def _centroid_cb(self, camera: str):
        topic = T.centroid_topic(camera)

        def cb(msg: cdr.CentroidView) -> None:
            if self.lockstep:  # sim time: /clock is at most one tick past the next step to estimate, and the
                # cameras run at most RUN_AHEAD_STEPS past /clock: no genuine frame is stamped later
                now = (self.acks.next + T.CLOCK_EVERY_STEPS + T.RUN_AHEAD_STEPS) * self.dt
                earliest = -self.p['future_tolerance_s']
            else:
                now = time.time()
                earliest = self.epoch - self.p['future_tolerance_s'] if self.epoch else -math.inf
            st = self.gate_state[camera]
            reason, new = gate.check_centroid(
                self.gates[camera], st, camera_id=msg.camera_id, frame_seq=msg.frame_seq, valid=bool(msg.valid),
                x_px=msg.x_px, y_px=msg.y_px, x_mm=msg.x_mm, y_mm=msg.y_mm, stamp_s=stamp_s(msg),
                now_s=now, earliest_s=earliest)
            if reason is not None:
                self.checks.reject(topic, reason, f'frame_seq {msg.frame_seq}, camera_id {msg.camera_id}, '
                                                  f'x {msg.x_mm!r} mm, y {msg.y_mm!r} mm, stamp '
                                                  f'{stamp_s(msg):.3f} s')
                if self.lockstep and reason in ('non_finite', 'off_detector') and msg.frame_seq == st.last_seq + 1:
                    # the camera's own next frame is bad: its slot is filled, so the step can complete
                    self.gate_state[camera] = st._replace(last_seq=msg.frame_seq)
                    self.centroids[camera].put(msg.frame_seq, REJECTED)
                    self._advance()
                return
            self.gate_state[camera] = new
            self.centroids[camera].put(msg.frame_seq, msg)
            self._advance()
        return cb

    def on_ack(self, ack: tuple[B.StepAckView, int]) -> None:
        msg, ack_stamp_ns = ack
        c = msg.node_name
        if c not in self.slot:
            return
        if self.lockstep:   # StepAck(k) acks every step since the camera's last ack, with the same frame count
            if msg.step >= self.K:   # not a step of the run (another tool on the topic): dropped and counted, so it
                self.checks.reject(T.LOCKSTEP_ACK, 'seq_jump',   # neither fills steps nor hides the real acks
                                   f'{c}: step {msg.step}, the run has steps 0 to {self.K - 1}')
                return
            slot, n = self.slot[c], msg.frames_published
            for j in range(self.last_ack[c] + 1, msg.step):
                self.acks.put(j, (n, None), slot=slot)   # stamp None: the step's own time (as the camera stamps it)
        stamp = stamp_from_ns(ack_stamp_ns, Time)
        if not self.acks.put(msg.step, (msg.frames_published, stamp), slot=self.slot[c]):
            return
        self.last_ack[c] = max(self.last_ack[c], msg.step)
        self._advance()

    def _ready(self, k: int) -> bool:
        if self.lockstep:
            if not self.acks.complete(k):
                return False
            for c in self.inputs:
                buf = self.centroids[c]
                announced = self.acks.get(k, slot=self.slot[c])[0]
                if not all(buf.has(seq) for seq in range(buf.next, announced)):
                    return False
            if self.kalman:   # u_k, and every gyro sample taken by t_k
                if not self.fsm.has(k):
                    return False
                if self.gp is not None and not all(self.gyro.has(j) for j in
                                                   range(self.gyro.next, G.samples_through(self.gp, k * self.dt) + 1)):
                    return False
            return True
        return self.acks.complete(k) or max(self.last_ack.values()) >= k + RT_SKIP_STEPS

    def _advance(self) -> None:
        while self._ready(self.acks.next):
            k = self.acks.next
            t = k * self.dt
            stamp = None
            frames = []
            if self.kalman:
                self._kalman_inputs(k, t)
            for c, a in zip(self.inputs, self.acks.take_row(k)):  # releases step k (and, realtime, below)
                if a is not None and a[1] is not None:
                    stamp = a[1]
                upto = a[0] if (self.lockstep and a is not None) else None
                buf = self.centroids[c]
                for seq in buf.indices():
                    if upto is not None and seq >= upto:
                        break
                    m = buf.take(seq)
                    if m is REJECTED:
                        continue
                    # lockstep: a centroid is stamped at its readout step's time (its latency earlier than t_k)
                    k_r = step_of_stamp(m, self.dt) if self.lockstep else k
                    t_c = k_r * self.dt if self.lockstep else stamp_s(m) - self.epoch
                    self.zoh = est.hold(self.ep, self.zoh, c, m.x_mm, m.y_mm, t_c, bool(m.valid))
                    if self.kalman and m.valid and math.isfinite(t_c):
                        frames.append(Frame(self.slot[c], m.frame_seq, m.x_mm, m.y_mm, m.exposure_s,
                                            k - k_r if self.lockstep else self._latency_steps(m, t)))
            stamp = stamp if stamp is not None else to_time(t)
            changes = self.take_changes()   # weights, decay, max age set at run time: from this step on
            if changes:
                self.ep = est.EstimatorParams.from_params(self.p, self.cams)
                self.publish_applied(changes, stamp)
            if self.kalman:
                self.kf.add_frames(k, frames)
                e = est.estimate(self.ep, est.KalmanState(self.zoh, self.kf), t)
            else:
                e = est.estimate(self.ep, self.zoh, t)
            self.pub.publish(self.encoder.pack(
                stamp.sec, stamp.nanosec, k, self.mode_code, bool(e.valid), float(e.x_mm), float(e.y_mm),
                [float(w) for w in e.weights], [float(a) for a in e.ages_s], float(e.roll_rad), bool(e.roll_valid)))
            self.checks.step_done(k, stamp)

    def on_clock(self, msg: Clock) -> None:
        if not self.lockstep and not self.epoch:
            self.epoch = stamp_s(msg.clock)  # realtime: the first message (t0 of step 0); later ticks are the wall clock
            self.epoch_ns = stamp_ns(msg.clock)


def main(args=None):
    spin_main(Estimator, args)


if __name__ == '__main__':
    main()
