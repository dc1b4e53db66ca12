"""A publisher and a subscriber in two separate processes exchange every
fgs_msgs message type over Fast DDS; the received values equal the sent ones."""
import json
import os
import sys

import pytest

from conftest import HELPERS_DIR, wait_for
import msg_samples

NAMES = msg_samples.msg_names()
HELPER = os.path.join(HELPERS_DIR, 'pubsub_node.py')


@pytest.fixture(scope='module')
def exchange(tmp_path_factory):
    """Run one pub process and one sub process for all types; return
    {name: received bytes} (types that did not arrive are missing)."""
    from conftest import ProcessGroup, allocate_domain_id
    from fgs_nodes.graph import ros_env

    lease = allocate_domain_id()
    group = ProcessGroup(tmp_path_factory.mktemp('pubsub'))
    try:
        env = ros_env(lease.domain_id)
        assert env.get('RMW_IMPLEMENTATION') == 'rmw_fastrtps_cpp'
        sub = group.start([sys.executable, HELPER, 'sub', *NAMES], env=env, name='sub')
        pub = group.start([sys.executable, HELPER, 'pub', *NAMES], env=env, name='pub')

        def received():
            out = {}
            for line in sub.stdout_lines():
                if line.startswith('{'):
                    d = json.loads(line)
                    out[d['name']] = bytes.fromhex(d['hex'])
            return out

        try:
            wait_for(lambda: len(received()) == len(NAMES) or sub.popen.poll() is not None,
                     timeout_s=30.0, what='the subscriber process to receive every type')
        except AssertionError:
            pass  # the per-type tests report what is missing
        result = received()
        diag = group.describe()
        assert pub.popen.poll() is None, 'publisher died:\n' + diag
        yield result, diag
    finally:
        group.kill_all()
        lease.release()


@pytest.mark.parametrize('name', NAMES)
def test_type_crosses_processes(name, exchange):
    from rclpy.serialization import deserialize_message

    received, diag = exchange
    assert name in received, f'{name} never reached the subscriber process\n{diag}'
    msg = deserialize_message(received[name], msg_samples.msg_class(name))
    assert msg == msg_samples.sample(name)
