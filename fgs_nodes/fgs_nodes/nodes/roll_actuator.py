"""roll_actuator: the PI roll controller and the roll actuator (``core.roll``) on the estimator's roll.

On Estimate(k) (in step order in lockstep): ``roll_pi_update`` on the estimate's ``roll_rad`` (held while
``roll_valid`` is false or the roll is not finite) and the actuator's advance; publishes RollCommand(k) and the
applied RollState(step=k+1), which the plant applies from step k+1 (``r_0``, the actuator at rest, the plant
takes from ``core.roll.initial_applied_rad``). The same step order as the engine's (``core.engine``, step 6) and
the same seeded noise stream, so a lockstep run equals the engine's bit for bit.

The Estimate is taken raw and only its step and roll are read (``cdr.estimate_roll``); the command and the state
are serialised once from the values (``fgs_nodes.cdr``). A valid roll that is not finite holds the command and is
counted; realtime: an estimate whose step repeats or jumps more than MAX_STEP_GAP ahead is dropped.
Open loop (``loop_closed`` false): the command and the actuator stay at rest, as the engine's.
"""
from __future__ import annotations

import math

from fgs_msgs.msg import RollCommand, RollState

from .. import cdr
from .. import topics as T
from ..core.rng import stream
from ..core.roll import STREAM, RollActuator, RollParams, RollPiState, roll_error_rad, roll_pi_update
from .base import FgsNode
from .estimate_steps import EstimateSteps
from .messages import view_stamp
from .spin import spin_main


class RollActuatorNode(EstimateSteps, FgsNode):
    node_type = 'roll_actuator'

    def __init__(self, **node_options):
        super().__init__('roll_actuator', **node_options)
        self.rp = RollParams.from_params(self.p)
        self.closed = self.p['loop_closed']
        self.dt = self.p['dt_s']
        self.actuator = RollActuator(self.rp, stream(self.p['seed'], STREAM))
        self.pi = RollPiState()
        # lockstep: the blocks go out in this order, the RollState (what the plant waits for) first
        self.state_pub = self.topic_publisher(RollState, T.ROLL_STATE)
        self.cmd_pub = self.topic_publisher(RollCommand, T.ROLL_COMMAND)
        self.cmd_encoder = cdr.FixedEncoder('roll_actuator', 'Q3d?')   # step, command, error, integral, held
        self.state_encoder = cdr.FixedEncoder('roll_actuator', 'Q3d')  # step, applied, position, rate
        self.follow_estimates(cdr.estimate_roll)

    def describe(self) -> str:
        r = self.rp
        return (f'{r.architecture} at {1 / self.dt:g} Hz ({"closed" if self.closed else "open"} loop), '
                f'bandwidth {r.bandwidth_hz:g} Hz, range {r.range_rad:g} rad, PI kp {r.kp_rad_per_rad:g} '
                f'ki {r.ki_rad_per_rad_s:g}')

    def control(self, e: cdr.EstimateRollView) -> None:
        k = e.step
        stamp = view_stamp(e)
        changes = self.take_changes()   # gains set at run time: from this step on
        if changes:
            self.rp = self.actuator.params = RollParams.from_params(self.p)
            self.publish_applied(changes, stamp)
        r_k = self.actuator.state.applied_rad
        usable = bool(e.roll_valid) and math.isfinite(e.roll_rad)
        if e.roll_valid and not usable:
            self.checks.reject(T.ESTIMATE, 'non_finite', f'step {k}: roll {e.roll_rad!r} rad; roll command held',
                               held=True)
        error = roll_error_rad(self.rp, e.roll_rad, r_k) if usable and self.closed else 0.0
        if self.closed:
            self.pi = roll_pi_update(self.rp, self.pi, bool(e.roll_valid), e.roll_rad, r_k, self.dt)
            self.actuator.advance(self.pi.command_rad, self.dt)
        pi, st = self.pi, self.actuator.state
        self.cmd_pub.publish(self.cmd_encoder.pack(e.sec, e.nanosec, k, float(pi.command_rad), float(error),
                                                   float(pi.integral_rad_s), not usable))
        self.state_pub.publish(self.state_encoder.pack(*self.next_step_stamp(stamp, k), k + 1,
                                                       float(st.applied_rad), float(st.position_rad),
                                                       (st.applied_rad - r_k) / self.dt))
        self.checks.step_done(k, stamp)


def main(args=None):
    spin_main(RollActuatorNode, args)


if __name__ == '__main__':
    main()
