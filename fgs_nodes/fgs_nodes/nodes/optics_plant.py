"""optics_plant: ray-traces the applied FSM state and the disturbance into ground truth.

Parameters: the ``optics_plant`` block, ``cameras`` and each camera's own block
as ``camera.<name>.<key>`` (the same ``fsc_camera`` schema), from which the
engine's model factory (``core.model.plant_model``) builds the plant.

Subscribes Attitude(k) and FsmState(step=k) (u_0 = 0), publishes PlantTruth(k).
lockstep: step k is traced only when both Attitude(k) and FsmState(k) are in
(buffered by step, so cross-topic delivery order does not matter); the steps a
callback made ready (a block's) are traced together: first the cameras' points,
sent at once as a block of PlantTruth without science stars on
``topics.CAMERA_TRUTH`` (what a frame waits for), then the science stars in one
vectorised trace, the full PlantTruth published as one block (``topics.STEP_TOPICS``).
realtime: each Attitude(k) is traced with the latest applied FSM state.

Both inputs are taken raw and read in place, and each PlantTruth is
serialised once from the values (``fgs_nodes.cdr``: no Python message); bytes
too short for their message are dropped and counted (malformed). A non-finite
attitude or FSM state is replaced by the last good one and counted; realtime:
an Attitude whose step repeats or jumps more than MAX_STEP_GAP ahead is dropped
(``InputChecks``).
"""
from __future__ import annotations

import math

from fgs_msgs.msg import Attitude, FsmState, PlantTruth

from .. import cdr
from .. import topics as T
from ..core.model import plant_model
from ..core.timebase import n_steps
from .base import FgsNode
from .inputs import InputChecks
from .messages import view_stamp
from .spin import spin_main
from .stepbuffer import StepBuffer



class OpticsPlant(FgsNode):
    node_type = 'optics_plant'

    def __init__(self, **node_options):
        super().__init__('optics_plant', **node_options)
        self.names = list(self.p['cameras'])
        self.cams = list(self.declare_cameras(self.names).values())
        try:
            self.model = plant_model(self.p, self.cams)
        except ValueError as exc:
            self._fail(str(exc))
        self.rsc_index = [i for i, c in enumerate(self.cams) if c.role == 'roll_sensor']
        self.steps = StepBuffer(2)  # lockstep: step k waits for Attitude(k) (slot 0) and FsmState(k) (slot 1)
        self.steps.put(0, (0.0, 0.0), slot=1)  # u_0 = 0
        self.latest_fsm = (0.0, 0.0)
        self.last_att = (0.0, 0.0, 0.0)
        self.checks = InputChecks(self, n_steps=n_steps(self.p['duration_s'], self.p['dt_s']))
        # lockstep: the cameras' truth goes out first, on its own blocks (topics.CAMERA_TRUTH), then the PlantTruth
        self.cam_pub = self.topic_publisher(PlantTruth, T.CAMERA_TRUTH) if self.lockstep else None
        self.cam_encoder = cdr.PlantTruthEncoder('focal_plane', self.names, 0) if self.lockstep else None
        self.pub = self.topic_publisher(PlantTruth, T.PLANT_TRUTH)
        self.encoder = cdr.PlantTruthEncoder('focal_plane', self.names, len(self.model.science_mm))
        self.sub_att = self.topic_subscription(Attitude, T.ATTITUDE, self.on_attitude, read=cdr.attitude,
                                               checks=self.checks)
        self.sub_fsm = self.topic_subscription(FsmState, T.FSM_STATE, self.on_fsm, read=cdr.fsm_state,
                                               checks=self.checks)

    def describe(self) -> str:
        return (f'{self.p["projection"]} projection, d = {self.p["fsm_to_focal_plane_mm"]:g} mm, cameras '
                f'{", ".join(self.names)}, {len(self.model.science_mm)} science stars')

    def on_attitude(self, msg: cdr.AttitudeView) -> None:
        if self.lockstep:   # traced once the callback is over (after_callback): every step a block made ready
            if not self.steps.put(msg.step, msg, slot=0):
                self.checks.reject(T.ATTITUDE, 'seq_repeat', f'step {msg.step} already traced')
        else:
            if not self.checks.in_sequence(T.ATTITUDE, msg.step):
                return
            self.trace([(msg, self.latest_fsm)])

    def on_fsm(self, msg: cdr.FsmStateView) -> None:
        fsm = self.latest_fsm = self.checks.fsm_angles(msg, self.latest_fsm)
        if self.lockstep:
            if not self.steps.put(msg.step, fsm, slot=1):
                self.checks.reject(T.FSM_STATE, 'seq_repeat', f'step {msg.step} already traced')

    def after_callback(self) -> None:
        """lockstep: trace every step whose Attitude and FsmState are in (a block's steps at once)."""
        ready = [v for _k, v in self.steps.pop_ready()]
        if ready:
            self.trace(ready)

    def trace(self, steps) -> None:
        """Trace consecutive steps ``[(attitude view, (tip_rad, tilt_rad))]`` and publish each PlantTruth."""
        atts = []
        for a, _fsm in steps:
            att = [a.pitch_rad, a.cross_pitch_rad, a.roll_rad]
            if not all(map(math.isfinite, att)):
                self.checks.reject(T.ATTITUDE, 'non_finite', f'step {a.step}: {att} rad', held=True)
                att = list(self.last_att)
            self.last_att = tuple(att)
            atts.append(att)
        # the cameras' points per step in plain floats (what a frame waits for: lockstep sends them at once, on
        # topics.CAMERA_TRUTH), then the science stars in one trace over the steps, the engine's own
        # (core.raytrace.FieldTrace: elementwise, so bit-equal to the engine's over the run, step by step; a trace
        # arranged otherwise agrees only to its rounding, which moves metrics fitted to the science stars by more
        # than their tests allow)
        cams = []
        for (a, (tip, tilt)), att in zip(steps, atts):
            cam = self.model.camera_truth_fast_mm(att, tip, tilt)
            rsc_px, rsc_valid = 0.0, False   # without an RSC: 0 and not valid (a topic carries no NaN)
            if self.rsc_index:
                i = self.rsc_index[0]
                rsc_px, rsc_valid = float(cam[i][0]) / self.cams[i].pixel_mm, True
            cams.append(([float(c[0]) for c in cam], [float(c[1]) for c in cam], rsc_px, rsc_valid))
        if self.cam_pub is not None:
            for (a, (tip, tilt)), (cx, cy, rsc_px, rsc_valid) in zip(steps, cams):
                self.cam_pub.publish(self.cam_encoder.pack(a.sec, a.nanosec, a.step, tip, tilt, cx, cy, (), (),
                                                           rsc_px, rsc_valid))
            self.cam_pub.flush()
        sci = self.model.science_truth_mm(atts, [f[0] for _a, f in steps], [f[1] for _a, f in steps])
        for (a, (tip, tilt)), (cx, cy, rsc_px, rsc_valid), s in zip(steps, cams, sci):
            self.pub.publish(self.encoder.pack(a.sec, a.nanosec, a.step, tip, tilt, cx, cy, s[:, 0].tolist(),
                                               s[:, 1].tolist(), rsc_px, rsc_valid))
            self.checks.step_done(a.step, view_stamp(a))


def main(args=None):
    spin_main(OpticsPlant, args)


if __name__ == '__main__':
    main()
