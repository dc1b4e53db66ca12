"""nodes.recorder: a StepAck too short to read is recorded as it came and covers no steps; it does not raise in
the recorder's callback (which would end the recording)."""
import json
import subprocess
import sys

from conftest import REPO_ROOT

CHILD = r'''
import json, sys
import rclpy
from fgs_nodes import topics as T
from fgs_nodes.nodes.recorder import Recorder
scenario, bag = sys.argv[1], sys.argv[2]
rclpy.init(args=['--ros-args', '-p', f'scenario_file:={scenario}', '-p', f'bag_path:={bag}'])
node = Recorder()
cb = node._cb(T.LOCKSTEP_ACK)
for raw in (b'', b'\x00\x01\x00\x00' + bytes(6), b'\x00\x01\x00\x00' + bytes(11)):   # 0, 10 and 15 bytes
    cb(raw)
print(json.dumps({'acks': node.writer.counts[T.LOCKSTEP_ACK], 'filled': node.acked_steps, 'open': node.writer.is_open}))
node.finish('interrupted')
node.destroy_node()
rclpy.shutdown()
'''


def test_a_malformed_ack_is_recorded_as_it_came_and_fills_no_steps(tmp_path, ros_env):
    from fgs_nodes.core.scenario import load_scenario
    sc = tmp_path / 'scenario.yaml'
    sc.write_text(load_scenario(f'{REPO_ROOT}/scenarios/superbit_multi.yaml', duration_s=1.0).to_yaml())
    r = subprocess.run([sys.executable, '-c', CHILD, str(sc), str(tmp_path / 'bag')], env=ros_env,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stdout + r.stderr
    out = json.loads([line for line in r.stdout.splitlines() if line.startswith('{')][-1])
    assert out == {'acks': 3, 'filled': {}, 'open': True}, out
    assert r.stderr.count('a malformed ack') == 3, r.stderr
