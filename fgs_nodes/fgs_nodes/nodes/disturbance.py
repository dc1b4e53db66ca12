"""disturbance: publishes the attitude disturbance Attitude(k) at the plant rate.

lockstep: Attitude(k) for every k up to /clock step + RUN_AHEAD_STEPS (it
depends on nothing else, so it may run a little ahead of the loop).
realtime: a thread steps from absolute wall-clock deadlines t0 + k dt (t0 from
the coordinator's start message on /clock) and catches up when late.
Each Attitude is serialised once, from the values (``fgs_nodes.cdr``).
"""
from __future__ import annotations

import time

import numpy as np
import rclpy
from rosgraph_msgs.msg import Clock

from fgs_msgs.msg import Attitude

from .. import cdr
from .. import topics as T
from ..core.model import disturbance_modes
from ..core.timebase import n_steps, ns_from_s, sec_nanosec, stamp_s, step_of_stamp
from .base import FgsNode
from .spin import spin_main


class Disturbance(FgsNode):
    node_type = 'disturbance'

    def __init__(self, **node_options):
        super().__init__('disturbance', **node_options)
        p = self.p
        self.dt = p['dt_s']
        self.K = n_steps(p['duration_s'], self.dt)
        modes = disturbance_modes(p)
        # the same batch evaluation as the reference engine
        self.att = (modes.attitude_rad(np.arange(self.K) * self.dt) if self.K else np.zeros((0, 3))).tolist()
        self.next = 0
        self.epoch = None
        self.pub = self.topic_publisher(Attitude, T.ATTITUDE)
        self.encoder = cdr.FixedEncoder('gondola', 'Q3d')   # step, pitch, cross-pitch, roll
        self.sub = self.topic_subscription(Clock, T.CLOCK, self.on_clock)

    def publish_step(self, k: int, stamp_s: float) -> None:
        self.pub.publish(self.encoder.pack(*sec_nanosec(ns_from_s(stamp_s)), k, *self.att[k]))

    def describe(self) -> str:
        src = f'attitude from {self.p["attitude_csv"]}' if self.p['attitude_csv'] else 'synthetic modes'
        return f'{src}, {self.K} steps of {self.dt:g} s'

    def on_clock(self, msg: Clock) -> None:
        if self.lockstep:
            c = step_of_stamp(msg.clock, self.dt)
            last = min(self.K - 1, c + T.RUN_AHEAD_STEPS)
            while self.next <= last:
                self.publish_step(self.next, self.next * self.dt)
                self.next += 1
        elif self._thread is None:
            self.epoch = stamp_s(msg.clock)
            self.start_loop(self._realtime_loop)

    def _realtime_loop(self) -> None:
        """Absolute deadlines t0 + k dt; a late wake-up publishes every overdue step at once."""
        k = 0
        while k < self.K and not self.loop_stopped():
            deadline = self.epoch + k * self.dt
            delay = deadline - time.time()
            if delay > 0:
                time.sleep(delay)
            now = time.time()
            while k < self.K and self.epoch + k * self.dt <= now + 1e-6 and not self.stop_event.is_set():
                try:
                    self.publish_step(k, self.epoch + k * self.dt)
                except Exception:
                    if self.context.ok():
                        raise
                    return  # SIGINT shut the context down under this publish: the run is over
                k += 1


def main(args=None):
    spin_main(Disturbance, args)


if __name__ == '__main__':
    main()
