"""A stray publisher for tests/graph/test_graph_bad_input.py: StepAcks that are not the run's, into a running
lockstep graph.

    stray_acks.py N_STEPS

Waits for the run's /fgs/scenario (published once the graph is connected; a publisher on the ack topic before
that is taken for another graph and the run refused), then for its StepAck publisher on /fgs/lockstep/ack to be
matched by two readers (the estimator and the recorder), then sends, once each:

* fsc1, step 2**63 and fsc2, step N_STEPS + 5 (steps past the run: the estimator must drop and count them,
  and neither may fill steps, hide the cameras' real acks or end the recording early);
* ``intruder``, step 3 (a node that is no camera of the run: ignored by the estimator).

and prints one JSON line ``{"sent": [[node_name, step], ...]}`` before exiting.
"""
import json
import sys
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import String

from fgs_msgs.msg import StepAck
from fgs_nodes import qos as Q
from fgs_nodes import topics as T


def main():
    k = int(sys.argv[1])
    rclpy.init()
    node = rclpy.create_node('stray_acks')
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    seen = {'scenario': False}
    node.create_subscription(String, T.SCENARIO, lambda m: seen.update(scenario=True), Q.config_qos())
    deadline = time.monotonic() + 90.0
    while not seen['scenario'] and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.02)
    if not seen['scenario']:
        print(json.dumps({'error': 'no /fgs/scenario seen'}), flush=True)
        return 1
    # only now: a publisher on the ack topic before the run starts is taken for another graph (and refused)
    pub = node.create_publisher(StepAck, T.LOCKSTEP_ACK, Q.qos_for(T.LOCKSTEP_ACK, 'lockstep'))
    while pub.get_subscription_count() < 2 and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.02)
    sent = [('fsc1', 2 ** 63), ('fsc2', k + 5), ('intruder', 3)]
    for name, step in sent:
        m = StepAck()
        m.node_name, m.step, m.frames_published = name, step, 7
        pub.publish(m)
    from rclpy.duration import Duration
    acked = pub.wait_for_all_acked(Duration(seconds=10.0))   # reliable: every reader has them before the node goes
    print(json.dumps({'sent': sent, 'acked': acked}), flush=True)
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
