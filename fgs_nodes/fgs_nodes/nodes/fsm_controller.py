"""fsm_controller: PI controller per focal-plane axis and the first-order FSM actuator.

On Estimate(k) (in step order in lockstep): pi_update + fsm_update, publishes
FsmCommand(k) and the applied FsmState(step=k+1), which the plant uses for
step k+1 (and the lockstep coordinator takes as "step k complete").

The Estimate is taken raw and read in place up to ``y_mm``, and the command
and state are serialised once from the values (``fgs_nodes.cdr``: no Python
message); bytes too short for an Estimate are dropped and counted (malformed).
A valid estimate that is not finite holds the command (``core.control``) and
is counted; realtime: an estimate whose step repeats or jumps more than
MAX_STEP_GAP ahead is dropped (a stray publisher cannot make the loop skip
every later estimate).
"""
from __future__ import annotations

import math


from fgs_msgs.msg import FsmCommand
from fgs_msgs.msg import FsmState as FsmStateMsg

from .. import cdr
from .. import topics as T
from ..core.control import ControllerParams, FsmState, PiState, fsm_update, pi_update
from .base import FgsNode
from .estimate_steps import EstimateSteps
from .messages import view_stamp
from .spin import spin_main


class FsmController(EstimateSteps, FgsNode):
    node_type = 'fsm_controller'

    def __init__(self, **node_options):
        super().__init__('fsm_controller', **node_options)
        self.cp = ControllerParams.from_params(self.p)
        self.closed = self.p['loop_closed']
        self.dt = self.p['dt_s']
        self.pi = PiState()
        self.fsm = FsmState()
        q = self.time_mode
        # lockstep: the blocks go out in this order, the FsmState (what the plant waits for) first
        self.state_pub = self.topic_publisher(FsmStateMsg, T.FSM_STATE)
        self.cmd_pub = self.topic_publisher(FsmCommand, T.FSM_COMMAND)
        self.cmd_encoder = cdr.FixedEncoder('fsm', 'Q4d')     # step, tip, tilt, integral x, integral y
        self.state_encoder = cdr.FixedEncoder('fsm', 'Q2d')   # step, tip, tilt
        self.follow_estimates(cdr.estimate)

    def describe(self) -> str:
        c = self.cp
        return (f'PI at {1 / self.dt:g} Hz ({"closed" if self.closed else "open"} loop), FSM tau {c.tau_s:g} s, '
                f'limit {c.limit_rad:g} rad')

    def control(self, e: cdr.EstimateView) -> None:
        k = e.step
        stamp = view_stamp(e)
        changes = self.take_changes()   # gains set at run time: from this step on
        if changes:
            self.cp = ControllerParams.from_params(self.p)
            self.publish_applied(changes, stamp)
        if e.valid and not (math.isfinite(e.x_mm) and math.isfinite(e.y_mm)):
            self.checks.reject(T.ESTIMATE, 'non_finite', f'step {k}: x {e.x_mm!r} mm, y {e.y_mm!r} mm; command held',
                               held=True)
        if self.closed:
            self.pi = pi_update(self.cp, self.pi, bool(e.valid), e.x_mm, e.y_mm, self.dt)
            self.fsm = fsm_update(self.cp, self.fsm, self.pi.tip_rad, self.pi.tilt_rad, self.dt)
        pi = self.pi
        self.cmd_pub.publish(self.cmd_encoder.pack(e.sec, e.nanosec, k, float(pi.tip_rad), float(pi.tilt_rad),
                                                   float(pi.integral_x_mm_s), float(pi.integral_y_mm_s)))
        self.state_pub.publish(self.state_encoder.pack(*self.next_step_stamp(stamp, k), k + 1,
                                                       float(self.fsm.tip_rad), float(self.fsm.tilt_rad)))
        self.checks.step_done(k, stamp)


def main(args=None):
    spin_main(FsmController, args)


if __name__ == '__main__':
    main()
