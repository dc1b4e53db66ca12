"""A stray publisher for tests/graph/test_graph_bad_input.py: bad messages into a running realtime graph.

    stray_publisher.py CAMERA CAMERA_ID PIXEL_UM N

Waits for the run's /fgs/scenario (published once the graph is connected: a publisher created
before would be taken for another graph), follows CAMERA's real frames to learn its frame_seq,
then sends N messages of each kind below at 10 Hz, kinds interleaved, and prints one JSON line
``{"sent": {reason: n}}`` (the reason each must be rejected with) before exiting:

* on /fgs/<CAMERA>/centroid: NaN x, +inf y (non_finite), 1e6 mm (off_detector), stamp 100 s
  ahead (future_stamp), stamp 100 s before the run (stamp_backwards, frame_seq in range), frame_seq
  1e9 + 10 i (seq_jump), camera_id + 5 (wrong_camera);
* on /fgs/estimator/estimate: step 1e9 + 10 i (seq_jump at the controller).

Every centroid is flagged valid; every value but the bad one is a plausible one.
"""
import json
import math
import sys
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import String

from fgs_msgs.msg import Centroid, Estimate
from fgs_nodes import qos as Q
from fgs_nodes import topics as T
from fgs_nodes.core.timebase import stamp_from_s
from builtin_interfaces.msg import Time


def main():
    camera, camera_id, pixel_um, n = sys.argv[1], int(sys.argv[2]), float(sys.argv[3]), int(sys.argv[4])
    pix_mm = pixel_um * 1e-3
    rclpy.init()
    node = rclpy.create_node('stray_publisher')
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    topic = T.centroid_topic(camera)
    seen = {'scenario': False, 'seq': None, 'start': None}
    node.create_subscription(String, T.SCENARIO, lambda m: seen.update(scenario=True), Q.config_qos())

    def on_frame(m):
        if m.frame_seq >= 10 ** 8:  # our own seq_jump frames come back to us too
            return
        seen['seq'] = m.frame_seq if seen['seq'] is None else max(seen['seq'], m.frame_seq)
    node.create_subscription(Centroid, topic, on_frame, Q.qos_for(topic, 'realtime'))
    deadline = time.monotonic() + 90.0
    while not (seen['scenario'] and seen['seq'] is not None and seen['seq'] >= 5) and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.05)
    if seen['seq'] is None:
        print(json.dumps({'error': 'no frames seen'}), flush=True)
        return 1
    pub = node.create_publisher(Centroid, topic, Q.qos_for(topic, 'realtime'))
    est_pub = node.create_publisher(Estimate, T.ESTIMATE, Q.qos_for(T.ESTIMATE, 'realtime'))
    t_end = time.monotonic() + 3.0   # the publishers are matched by then (discovery on localhost)
    while time.monotonic() < t_end:
        ex.spin_once(timeout_sec=0.05)

    def centroid(*, x_mm=0.001, y_mm=-0.001, stamp=None, seq=None, cid=camera_id):
        m = Centroid()
        now = time.time() if stamp is None else stamp
        m.header.stamp = stamp_from_s(now, Time)
        m.header.frame_id = camera
        m.camera_id = cid
        m.role = 2
        m.frame_seq = (seen['seq'] + 50) if seq is None else seq
        m.valid = True
        m.x_mm, m.y_mm = x_mm, y_mm
        m.x_px, m.y_px = x_mm / pix_mm, y_mm / pix_mm
        m.exposure_start = m.header.stamp
        return m

    kinds = [
        ('non_finite', lambda i: centroid(x_mm=math.nan)),
        ('non_finite', lambda i: centroid(y_mm=math.inf)),
        ('off_detector', lambda i: centroid(x_mm=1e6)),
        ('future_stamp', lambda i: centroid(stamp=time.time() + 100.0)),
        ('stamp_backwards', lambda i: centroid(stamp=time.time() - 100.0)),
        ('seq_jump', lambda i: centroid(seq=10 ** 9 + 10 * i)),
        ('wrong_camera', lambda i: centroid(cid=camera_id + 5)),
    ]
    sent = {}
    for i in range(n):
        for reason, make in kinds:
            pub.publish(make(i))
            sent[reason] = sent.get(reason, 0) + 1
            t_next = time.monotonic() + 0.1
            while time.monotonic() < t_next:
                ex.spin_once(timeout_sec=0.02)
        e = Estimate()
        e.header.stamp = stamp_from_s(time.time(), Time)
        e.step = 10 ** 9 + 10 * i
        e.valid = True
        e.x_mm, e.y_mm = 1.0, 1.0
        est_pub.publish(e)
    sent_est = {'seq_jump': n}
    t_end = time.monotonic() + 0.5
    while time.monotonic() < t_end:
        ex.spin_once(timeout_sec=0.05)
    print(json.dumps({'sent': sent, 'sent_estimate': sent_est}), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
