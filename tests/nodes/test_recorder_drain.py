"""nodes.recorder: on SIGINT the recorder first writes what already reached it (its readers' queues), then
closes the bag. The launcher stops the recorder last, once every publisher has exited, so a message published
before the stop is in the bag even when the recorder was behind (a loaded machine)."""
import json
import os
import signal
import sys

from conftest import REPO_ROOT, wait_for

N_MESSAGES = 40   # FsmCommands published while the recorder is stopped (SIGSTOP): all wait in its reader queue

PUBLISHER = r'''
import json, sys, time
import rclpy
from rclpy.duration import Duration
from fgs_msgs.msg import FsmCommand
from fgs_nodes import qos as Q
from fgs_nodes import topics as T
n, flag = int(sys.argv[1]), sys.argv[2]
def wait_file(path):   # the test's go-ahead
    import os
    t_end = time.monotonic() + 60.0
    while not os.path.exists(path) and time.monotonic() < t_end:
        time.sleep(0.01)
rclpy.init()
node = rclpy.create_node('drain_publisher')
pub = node.create_publisher(FsmCommand, T.FSM_COMMAND, Q.qos_for(T.FSM_COMMAND, 'realtime'))
deadline = time.monotonic() + 60.0
while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
    time.sleep(0.02)
print('MATCHED', flush=True)
wait_file(flag + '.publish')   # the test has stopped the recorder (SIGSTOP)
for k in range(n):
    m = FsmCommand()
    m.header.stamp.sec, m.header.stamp.nanosec = k // 100, (k % 100) * 10_000_000
    m.step = k
    pub.publish(m)
print('PUBLISHED', flush=True)
wait_file(flag + '.end')   # the recorder has exited
node.destroy_node()
rclpy.shutdown()
'''


def test_sigint_writes_what_waits_in_the_readers_before_closing_the_bag(tmp_path, procs, ros_env):
    from fgs_nodes import topics as T
    from fgs_nodes.bag import topic_counts
    from fgs_nodes.core.scenario import load_scenario
    sc = tmp_path / 'scenario.yaml'
    sc.write_text(load_scenario(f'{REPO_ROOT}/scenarios/superbit_single.yaml', duration_s=1.0,
                                time_mode='realtime').to_yaml())
    bag = tmp_path / 'bag'
    rec = procs.start([sys.executable, '-m', 'fgs_nodes.nodes.recorder', '--ros-args', '-p', f'scenario_file:={sc}',
                       '-p', f'bag_path:={bag}'], env=ros_env, name='recorder')
    flag = tmp_path / 'go'
    pub = procs.start([sys.executable, '-c', PUBLISHER, str(N_MESSAGES), str(flag)], env=ros_env, name='publisher')
    wait_for(lambda: 'MATCHED' in pub.stdout_lines(), 60, 'the publisher to match the recorder\n' + procs.describe())
    wait_for(lambda: 'subscribes' in rec.stderr(), 30, 'the recorder to announce itself\n' + procs.describe())
    os.kill(rec.popen.pid, signal.SIGSTOP)
    try:
        (tmp_path / 'go.publish').touch()
        wait_for(lambda: 'PUBLISHED' in pub.stdout_lines(), 30, 'the publisher to publish\n' + procs.describe())
        os.kill(rec.popen.pid, signal.SIGINT)   # acted on once continued, before it spins again
    finally:
        os.kill(rec.popen.pid, signal.SIGCONT)
    assert rec.popen.wait(timeout=30) == 0, rec.describe()
    (tmp_path / 'go.end').touch()
    done = [json.loads(line.split(' ', 1)[1]) for line in rec.stdout_lines() if line.startswith('RECORDER_DONE ')]
    assert done and done[-1]['why'] == 'interrupted', rec.describe()
    assert done[-1]['counts'][T.FSM_COMMAND] == N_MESSAGES, rec.describe()
    assert topic_counts(bag)[T.FSM_COMMAND] == N_MESSAGES
