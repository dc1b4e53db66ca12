"""nodes.roll_actuator: while the estimate carries no valid roll (``roll_valid`` false, or a valid roll that is not
finite) the roll command and the integrator hold, the RollCommand says ``held``, the applied roll keeps following
the held command, and the non-finite roll is counted; with a valid roll it is ``core.roll``'s loop step for step,
and a gain set at run time (``ros2 param set``) applies from the next step. The node in a child process, its
estimates given straight to its step (no graph)."""
import json
import subprocess
import sys

import dataclasses

import numpy as np
import pytest

from conftest import REPO_ROOT

# roll of each estimate [rad] and its roll_valid: valid, then not valid, then valid but not finite, then valid
ROLLS = [(1e-4, True), (1.2e-4, True), (0.9e-4, True), (5e-3, False), (-5e-3, False), (float('nan'), True),
         (1.1e-4, True)]
KP_SET = 0.5   # [rad/rad] kp_rad_per_rad set at run time before one more estimate, TUNED_ROLL
TUNED_ROLL = 1.3e-4

CHILD = r'''
import json, math, sys
import rclpy
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message
from fgs_msgs.msg import RollCommand, RollState
from fgs_nodes import cdr
from fgs_nodes import topics as T
from fgs_nodes.nodes.roll_actuator import RollActuatorNode
params, rolls, kp, tuned = sys.argv[1], json.loads(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4])
rclpy.init(args=['--ros-args', '--params-file', params])
node = RollActuatorNode()
sent = {'cmd': [], 'state': []}
class Sink:
    def __init__(self, key): self.key = key
    def publish(self, raw): sent[self.key].append(raw)
node.cmd_pub, node.state_pub = Sink('cmd'), Sink('state')
for k, (r, valid) in enumerate(rolls):
    node.control(cdr.EstimateRollView(0, k * 10_000_000, k, float(r), bool(valid)))
node.announce()   # running: a set is a run-time change, applied at the next step
applied = []
node._applied_pub = type('Sink', (), {'publish': lambda self, e: applied.append(e)})()
assert node.set_parameters([Parameter('kp_rad_per_rad', value=kp)])[0].successful
k = len(rolls)
node.control(cdr.EstimateRollView(0, k * 10_000_000, k, tuned, True))
cmds = [deserialize_message(b, RollCommand) for b in sent['cmd']]
states = [deserialize_message(b, RollState) for b in sent['state']]
print(json.dumps({'cmd': [[c.step, c.roll_command_rad, c.roll_error_rad, c.integral_rad_s, c.held] for c in cmds],
                  'state': [[s.step, s.roll_rad] for s in states],
                  'rejected': node.checks.counts.counts,
                  'applied': [[p.name, p.value.double_value] for e in applied for p in e.changed_parameters]}))
node.destroy_node()
rclpy.shutdown()
'''


def test_the_roll_command_holds_without_a_valid_roll(tmp_path, ros_env):
    from fgs_nodes.core.roll import RollActuator, RollParams, RollPiState, roll_pi_update
    from fgs_nodes.core.rng import stream
    from fgs_nodes.core.roll import STREAM
    from fgs_nodes.core.scenario import load_scenario
    from fgs_nodes.graph.specs import NodeSpec, write_params
    sc = load_scenario(f'{REPO_ROOT}/scenarios/gigabit_derotator.yaml', duration_s=1.0)
    pf = write_params(tmp_path, NodeSpec('roll_actuator', 'roll_actuator', sc.ros_parameters('roll_actuator')),
                      time_mode='lockstep')
    r = subprocess.run([sys.executable, '-c', CHILD, str(pf), json.dumps(ROLLS), str(KP_SET), str(TUNED_ROLL)],
                       env=ros_env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stdout + r.stderr
    out = json.loads([line for line in r.stdout.splitlines() if line.startswith('{')][-1])
    cmd, state = np.array(out['cmd'], dtype=float), np.array(out['state'], dtype=float)
    held = [not (v and np.isfinite(x)) for x, v in ROLLS] + [False]
    assert cmd[:, 4].astype(bool).tolist() == held == [False] * 3 + [True] * 3 + [False] * 2
    assert (cmd[3:6, 1] == cmd[2, 1]).all() and (cmd[3:6, 3] == cmd[2, 3]).all()   # command and integrator held
    assert (cmd[3:6, 2] == 0).all() and cmd[2, 1] != 0 and cmd[6, 1] != cmd[2, 1]
    assert out['rejected'] == {'/fgs/estimator/estimate': {'non_finite': 1}}
    # the core's loop, step for step (the node calls it): the same commands and applied angles
    rp = RollParams.from_params(sc.nodes['roll_actuator'])
    act, pi, want_cmd, want_r = RollActuator(rp, stream(sc.seed, STREAM)), RollPiState(), [], []
    assert rp.kp_rad_per_rad != KP_SET and out['applied'] == [['kp_rad_per_rad', KP_SET]]
    for i, (x, v) in enumerate(ROLLS + [(TUNED_ROLL, True)]):
        if i == len(ROLLS):   # the gain set at run time, from this step on
            rp = act.params = dataclasses.replace(rp, kp_rad_per_rad=KP_SET)
        pi = roll_pi_update(rp, pi, v, x, act.state.applied_rad, sc.dt_s)
        want_cmd.append(pi.command_rad)
        want_r.append(act.advance(pi.command_rad, sc.dt_s).applied_rad)
    assert cmd[:, 1].tolist() == want_cmd and state[:, 1].tolist() == want_r
    assert state[:, 0].tolist() == list(range(1, len(ROLLS) + 2))


@pytest.mark.parametrize('node,key,value,expect', [
    ('roll_actuator', 'bandwidth_hz', -1.0, "parameter 'bandwidth_hz'"),
    ('roll_actuator', 'architecture', 'spinner', 'expected one of'),
    ('optics_plant', 'roll_actuator.range_rad', 0.0, "parameter 'roll_actuator.range_rad'"),   # the plant's copy
    ('optics_plant', 'roll_actuator.architecture', 'spinner', "parameter 'roll_actuator.architecture'"),
])
def test_a_bad_roll_parameter_is_refused(tmp_path, ros_env, node, key, value, expect):
    from fgs_nodes.core.scenario import load_scenario
    from fgs_nodes.graph import NodeSpec, executable, write_params
    sc = load_scenario(f'{REPO_ROOT}/scenarios/gigabit_derotator.yaml', duration_s=1.0)
    params = sc.ros_parameters(node)
    block, _, name = key.rpartition('.')
    (params[block] if block else params)[name] = value
    pf = write_params(tmp_path, NodeSpec(node, node, params), time_mode='lockstep')
    r = subprocess.run([str(executable(node)), '--ros-args', '-r', f'__node:={node}', '--params-file', str(pf)],
                       env=ros_env, capture_output=True, text=True, timeout=30)
    assert r.returncode != 0
    assert expect in r.stderr + r.stdout, r.stderr
