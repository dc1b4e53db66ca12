"""fsc_camera: one focal-plane star camera (FSC1, FSC2, RSC: instances named by node name).

Samples the plant's truth at its own asynchronous frame times (core.camera
schedule, jittered rate), publishes a Centroid for each readout once the
camera's latency has passed (core.camera.published), and acks every
step on /fgs/lockstep/ack with the number of frames published so far, so the
estimator knows whether a centroid is still to come for that step. lockstep:
one StepAck(k) acks every step since the camera's previous ack (they published
the same number of frames: a count that changes is acked before it changes),
so a run of steps processed at once costs one message (``flush_ack``); the
estimator and the recorder fill the steps in (the bag holds one ack per step).

lockstep: a step whose time is outside the exposure needs no truth, so it is
acked as soon as /clock allows (up to RUN_AHEAD_STEPS ahead); a step inside
the exposure waits for PlantTruth(k), read from the plant's blocks of the cameras'
truth (``topics.CAMERA_TRUTH``: sent before the plant traces the science stars).
realtime: every PlantTruth(k) that arrives is processed as step k.
PlantTruth is taken raw and read in place up to the cameras' arrays
(``fgs_nodes.cdr.plant_truth``: no Python message, no science-star arrays);
bytes too short for a PlantTruth are dropped and counted (malformed).

A truth that is not finite at this camera is replaced by the last good one and
counted; realtime: a PlantTruth whose step repeats or jumps more than
topics.MAX_STEP_GAP ahead is dropped (``InputChecks``).
"""
from __future__ import annotations

import math

from rosgraph_msgs.msg import Clock

from fgs_msgs.msg import Centroid, PlantTruth, StepAck

from .. import cdr
from .. import topics as T
from ..core import camera as cam
from ..core.rng import stream
from ..core.timebase import n_steps, stamp_s, step_of_stamp
from .base import FgsNode
from .inputs import InputChecks
from .messages import to_time, view_stamp
from .spin import spin_main
from .stepbuffer import StepBuffer


class FscCamera(FgsNode):
    node_type = 'fsc_camera'

    def __init__(self, **node_options):
        super().__init__('fsc_camera', **node_options)
        self.name = self.get_name()
        self.cp = cam.CameraParams.from_params(self.name, self.p)
        self.state = cam.initial_state(self.cp)
        self.rng = stream(self.p['seed'], f'camera/{self.name}')
        self.guide_rng = stream(self.p['seed'], cam.guide_stream(self.name)) if self.cp.guiding.guiding_modes else None
        self.pending = []   # read out, not yet published (the camera's latency): (centroid, stamp)
        self.ack_due = None  # (step, stamp, frames published by it): processed, not yet acked (flush_ack)
        self.dt = self.p['dt_s']
        self.K = n_steps(self.p['duration_s'], self.dt)
        self.role_code = cam.ROLE_CODES[self.cp.role]
        self.index = None
        self.clock_step = -1
        self.truth = StepBuffer()  # PlantTruth by step; .next is the next step to process
        self.frames = 0
        self.epoch = 0.0
        self.last_truth = (0.0, 0.0)
        self.checks = InputChecks(self, n_steps=self.K)
        q = self.time_mode
        self.pub = self.topic_publisher(Centroid, T.centroid_topic(self.name))
        self.ack_pub = self.topic_publisher(StepAck, T.LOCKSTEP_ACK)
        self.ack_encoder = cdr.StepAckEncoder(self.name)   # serialised once, from the values
        self.centroid_encoder = cdr.CentroidEncoder(self.name)
        # lockstep: the plant's blocks of the cameras' truth (topics.CAMERA_TRUTH, sent before the science stars)
        self.truth_topic = T.CAMERA_TRUTH if self.lockstep else T.PLANT_TRUTH
        self.sub = self.topic_subscription(PlantTruth, self.truth_topic, self.on_truth, read=cdr.plant_truth,
                                           checks=self.checks)
        self.clock_sub = self.topic_subscription(Clock, T.CLOCK, self.on_clock)

    def describe(self) -> str:
        c = self.cp
        return (f'camera {c.camera_id} ({c.role}), {c.rate_hz:g} +- {c.rate_sigma_hz:g} Hz, '
                f'{cam.describe_noise(c)}, {c.detector_width_px} x {c.detector_height_px} px of {c.pixel_um:g} um'
                + (f', latency {c.latency_s * 1e3:.3g} ms' if c.latency_s else '')
                + (', guiding modes' if c.guiding.guiding_modes else ''))

    def on_clock(self, msg: Clock) -> None:
        if self.lockstep:
            self.clock_step = step_of_stamp(msg.clock, self.dt)
            self._advance()
        elif not self.epoch:  # realtime: the first /clock (t0) is the start; later ticks are the wall clock
            self.epoch = stamp_s(msg.clock)

    def on_truth(self, msg: cdr.PlantTruthView) -> None:
        if self.index is None:
            names = list(msg.camera_names)
            if self.name not in names:
                self.checks.reject(self.truth_topic, 'wrong_camera', f'step {msg.step}: no {self.name} in {names}')
                return
            self.index = names.index(self.name)
        if self.lockstep:  # a truth for a step already acked outside the exposure was not needed: put ignores it
            self.truth.put(msg.step, msg)
            self._advance()
        else:  # realtime: every truth that arrives is processed as its step
            if not self.checks.in_sequence(self.truth_topic, msg.step):
                return
            self.truth.take(msg.step)
            self.step(msg.step, msg)
            self.flush_ack()

    def _advance(self) -> None:
        limit = min(self.K - 1, self.clock_step + T.RUN_AHEAD_STEPS)
        while self.truth.next <= limit:
            k = self.truth.next
            # a step outside the exposure needs no truth: acked as soon as /clock allows
            exposing = cam.is_exposing(self.cp, self.state, k * self.dt)
            if exposing and not self.truth.has(k):
                break
            msg = self.truth.take(k)
            self.step(k, msg if exposing else None)
        self.flush_ack()   # every step this call processed, acked (one message when their counts agree)

    def step(self, k: int, truth: cdr.PlantTruthView | None) -> None:
        t = k * self.dt
        stamp = view_stamp(truth) if truth is not None else to_time(self.epoch + t)
        changes = self.take_changes()   # noise set at run time: from this step's readout on
        if changes:
            self.cp = cam.CameraParams.from_params(self.name, self.p)
            self.publish_applied(changes, stamp)
        if truth is not None:
            try:
                xy = (truth.camera_x_mm[self.index], truth.camera_y_mm[self.index])
            except IndexError:  # a truth without this camera's entry
                xy = (math.nan, math.nan)
            if not all(map(math.isfinite, xy)):
                self.checks.reject(self.truth_topic, 'non_finite', f'step {k}: {xy} mm at {self.name}', held=True)
                xy = self.last_truth
            self.last_truth = xy
            self.state = cam.integrate(self.cp, self.state, t, *xy)
            if cam.readout_due(self.state, t):
                c, self.state = cam.read_out(self.cp, self.state, t, self.rng, self.guide_rng)
                if c is not None:  # None: star lost, no frame
                    self.pending.append((c, stamp))
        frames_before = self.frames
        while self.pending and cam.published(self.pending[0][0], t):   # readout and processing over by t_k
            self.publish_centroid(*self.pending.pop(0))
        if self.frames != frames_before:
            self.flush_ack()      # the steps before k announce the count before k's frames
        self.ack_due = (k, stamp, self.frames)
        self.checks.step_done(k, stamp)

    def flush_ack(self) -> None:
        """Ack the last processed step (if not yet acked). lockstep: that one StepAck covers every step since the
        previous ack, which all published the same number of frames (a count that changes is acked first), so
        the estimator and the recorder fill them in; a run of steps acked at once outside the exposure costs one
        message. realtime: called after every step (an ack per step)."""
        if self.ack_due is None:
            return
        k, stamp, frames = self.ack_due
        self.ack_due = None
        self.ack_pub.publish(self.ack_encoder.pack(stamp.sec, stamp.nanosec, k, frames))

    def publish_centroid(self, c, stamp) -> None:
        start = c.exposure_start_s if c.exposure_start_s == c.exposure_start_s else c.stamp_s
        t0 = to_time(self.epoch + start)
        self.pub.publish(self.centroid_encoder.pack(   # serialised once, from the values (fgs_nodes.cdr)
            stamp.sec, stamp.nanosec, self.cp.camera_id, self.role_code, c.frame_seq, bool(c.valid), float(c.x_px),
            float(c.y_px), float(c.x_mm), float(c.y_mm), t0.sec, t0.nanosec, float(c.exposure_s),
            cam.MODE_CODES[c.mode], float(c.snr), float(c.flux_e)))
        self.frames += 1


def main(args=None):
    spin_main(FscCamera, args)


if __name__ == '__main__':
    main()
