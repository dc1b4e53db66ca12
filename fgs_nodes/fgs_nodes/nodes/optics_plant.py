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

With a roll actuator (the scenario's ``roll_actuator`` block, as ``roll_actuator.<key>``): step k also waits
for RollState(step=k) (r_0 from ``core.roll.initial_applied_rad``), and its applied image roll r_k is taken
off the disturbance's roll as a boresight roll of ``r_k / g`` (``core.model.roll_boresight_per_image``) where
it acts, as ``core.engine`` does: on the science stars' trace alone (``derotator``) or on every trace
(``roll_stage``: the guide stars and the roll star camera see it too). realtime: the latest RollState.

Both inputs are taken raw and read in place, and each PlantTruth is
serialised once from the values (``fgs_nodes.cdr``: no Python message); bytes
too short for their message are dropped and counted (malformed). A non-finite
attitude or FSM state is replaced by the last good one and counted; realtime:
an Attitude whose step repeats or jumps more than MAX_STEP_GAP ahead is dropped
(``InputChecks``).
"""
from __future__ import annotations

import math

from fgs_msgs.msg import Attitude, FsmState, PlantTruth, RollState

from .. import cdr
from .. import topics as T
from ..core.model import plant_model, roll_boresight_per_image
from ..core.roll import RollParams, corrected_attitude, initial_applied_rad
from ..core.timebase import n_steps
from .base import FgsNode
from .inputs import InputChecks
from .messages import view_stamp
from .spin import spin_main
from .stepbuffer import StepBuffer



ROLL_PREFIX = 'roll_actuator.'   # the plant's copy of the roll_actuator block (Scenario.ros_parameters)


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
        roll = self.declare_block_copy('roll_actuator', ROLL_PREFIX)
        self.roll = None if roll is None else RollParams.from_params(roll)
        # lockstep: step k waits for Attitude(k) (slot 0), FsmState(k) (slot 1) and with a roll actuator RollState(k)
        self.steps = StepBuffer(2 if self.roll is None else 3)
        self.steps.put(0, (0.0, 0.0), slot=1)  # u_0 = 0
        self.latest_roll = 0.0
        if self.roll is not None:
            self.roll_per_image = roll_boresight_per_image(self.p)   # [rad/rad] boresight roll per image roll
            self.latest_roll = initial_applied_rad(self.roll, self.p['seed'])   # r_0
            self.steps.put(0, self.latest_roll, slot=2)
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
        self.sub_roll = None if self.roll is None else self.topic_subscription(
            RollState, T.ROLL_STATE, self.on_roll, read=cdr.roll_state, checks=self.checks)

    def describe(self) -> str:
        return (f'{self.p["projection"]} projection, d = {self.p["fsm_to_focal_plane_mm"]:g} mm, cameras '
                f'{", ".join(self.names)}, {len(self.model.science_mm)} science stars'
                + ('' if self.roll is None else f', roll actuator ({self.roll.architecture})'))

    def on_attitude(self, msg: cdr.AttitudeView) -> None:
        if self.lockstep:   # traced once the callback is over (after_callback): every step a block made ready
            if not self.steps.put(msg.step, msg, slot=0):
                self.checks.reject(T.ATTITUDE, 'seq_repeat', f'step {msg.step} already traced')
        else:
            if not self.checks.in_sequence(T.ATTITUDE, msg.step):
                return
            self.trace([(msg, self.latest_fsm, self.latest_roll)])

    def on_fsm(self, msg: cdr.FsmStateView) -> None:
        fsm = self.latest_fsm = self.checks.fsm_angles(msg, self.latest_fsm)
        if self.lockstep:
            if not self.steps.put(msg.step, fsm, slot=1):
                self.checks.reject(T.FSM_STATE, 'seq_repeat', f'step {msg.step} already traced')

    def on_roll(self, msg: cdr.RollStateView) -> None:
        r = msg.roll_rad
        if not math.isfinite(r):
            self.checks.reject(T.ROLL_STATE, 'non_finite', f'step {msg.step}: roll {r!r} rad', held=True)
            r = self.latest_roll
        self.latest_roll = r
        if self.lockstep:
            if not self.steps.put(msg.step, r, slot=2):
                self.checks.reject(T.ROLL_STATE, 'seq_repeat', f'step {msg.step} already traced')

    def after_callback(self) -> None:
        """lockstep: trace every step whose Attitude and FsmState (and RollState) are in (a block's steps at once)."""
        ready = [(v[0], v[1], v[2] if len(v) > 2 else 0.0) for _k, v in self.steps.pop_ready()]
        if ready:
            self.trace(ready)

    def trace(self, steps) -> None:
        """Trace consecutive steps ``[(attitude view, (tip_rad, tilt_rad), applied roll [rad])]`` and publish each
        PlantTruth (the roll is 0 without a roll actuator)."""
        atts, sci_atts = [], []
        for a, _fsm, r in steps:
            att = [a.pitch_rad, a.cross_pitch_rad, a.roll_rad]
            if not all(map(math.isfinite, att)):
                self.checks.reject(T.ATTITUDE, 'non_finite', f'step {a.step}: {att} rad', held=True)
                att = list(self.last_att)
            self.last_att = tuple(att)
            if self.roll is not None:   # the actuator's roll where it acts (core.engine's step 2)
                sci = corrected_attitude(att, r * self.roll_per_image)
                sci_atts.append(sci)
                if self.roll.moves_guide_stars:
                    att = sci
            atts.append(att)
        if self.roll is None:
            sci_atts = atts
        # the cameras' points per step in plain floats (what a frame waits for: lockstep sends them at once, on
        # topics.CAMERA_TRUTH), then the science stars in one trace over the steps, the engine's own
        # (core.raytrace.FieldTrace: elementwise, so bit-equal to the engine's over the run, step by step; a trace
        # arranged otherwise agrees only to its rounding, which moves metrics fitted to the science stars by more
        # than their tests allow)
        cams = []
        for (a, (tip, tilt), _r), att in zip(steps, atts):
            cam = self.model.camera_truth_fast_mm(att, tip, tilt)
            rsc_px, rsc_valid = 0.0, False   # without an RSC: 0 and not valid (a topic carries no NaN)
            if self.rsc_index:
                i = self.rsc_index[0]
                rsc_px, rsc_valid = float(cam[i][0]) / self.cams[i].pixel_mm, True
            cams.append(([float(c[0]) for c in cam], [float(c[1]) for c in cam], rsc_px, rsc_valid))
        if self.cam_pub is not None:
            for (a, (tip, tilt), _r), (cx, cy, rsc_px, rsc_valid) in zip(steps, cams):
                self.cam_pub.publish(self.cam_encoder.pack(a.sec, a.nanosec, a.step, tip, tilt, cx, cy, (), (),
                                                           rsc_px, rsc_valid))
            self.cam_pub.flush()
        sci = self.model.science_truth_mm(sci_atts, [f[0] for _a, f, _r in steps], [f[1] for _a, f, _r in steps])
        for (a, (tip, tilt), _r), (cx, cy, rsc_px, rsc_valid), s in zip(steps, cams, sci):
            self.pub.publish(self.encoder.pack(a.sec, a.nanosec, a.step, tip, tilt, cx, cy, s[:, 0].tolist(),
                                               s[:, 1].tolist(), rsc_px, rsc_valid))
            self.checks.step_done(a.step, view_stamp(a))


def main(args=None):
    spin_main(OpticsPlant, args)


if __name__ == '__main__':
    main()
