"""gyro: the gondola's rate gyro, publishing sensor_msgs/Imu body rates on /fgs/gyro/rate.

Parameters: the ``gyro`` block and the ``disturbance`` block as ``disturbance.<key>`` (the gyro
samples the same attitude the plant is driven by, ``core.model.disturbance_modes``). The whole run's
samples are drawn at start-up with ``core.gyro.gyro_series`` from the scenario's ``gyro`` stream, the
reference engine's very series.

Message: ``header.stamp`` the sample time ``t_j = j / rate_hz`` (``core.gyro.sample_ns``; the
estimator recovers ``j`` from it), ``header.frame_id`` "gondola" (body axes: +x pitch, +y
cross-pitch, +z roll), ``angular_velocity`` the measured mean body rate over ``(t_{j-1}, t_j]``
[rad/s], ``angular_velocity_covariance`` its white noise, ``diag(σ²)`` [rad²/s²] (the bias is not in
it); no orientation and no acceleration: ``orientation_covariance[0]`` and
``linear_acceleration_covariance[0]`` are -1 (REP-145).

lockstep: like the disturbance it depends on nothing but time, so on each /clock tick it publishes
every sample taken by step ``clock + RUN_AHEAD_STEPS`` (and by the run's last step). Its schedule is
fixed by ``rate_hz``, so it needs no StepAck: the estimator and the recorder know how many samples
each step has (``core.gyro.samples_through``).
realtime: a thread publishes each sample at its wall-clock time ``t0 + t_j``.
"""
from __future__ import annotations

import time

import rclpy
from builtin_interfaces.msg import Time
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu

from .. import topics as T
from ..core import gyro as G
from ..core.model import disturbance_modes
from ..core.params import OWN
from ..core.rng import stream
from ..core.timebase import n_steps, stamp_from_ns, step_of_stamp
from .base import FgsNode
from .spin import spin_main

DISTURBANCE_PREFIX = 'disturbance.'


class Gyro(FgsNode):
    node_type = 'gyro'

    def __init__(self, **node_options):
        super().__init__('gyro', **node_options)
        p = self.p
        self.dt = p['dt_s']
        self.K = n_steps(p['duration_s'], self.dt)
        self.gp = G.GyroParams.from_params(p)
        dist = self.declare_specs(OWN['disturbance'], prefix=DISTURBANCE_PREFIX)
        dist.update({k: p[k] for k in ('seed', 'dt_s', 'duration_s')})
        try:
            source = disturbance_modes(dist)
        except (OSError, ValueError) as exc:
            self._fail(f'disturbance.*: {exc}')
        self.J = G.run_samples(self.gp, self.K, self.dt)
        s = G.gyro_series(self.gp, source, self.J, stream(p['seed'], G.STREAM))
        self.t_ns = s.t_ns.tolist()
        self.rates = s.rate_rad_s.tolist()
        var = self.gp.sample_sigma_rad_per_s ** 2
        self.cov = [var, 0.0, 0.0, 0.0, var, 0.0, 0.0, 0.0, var]
        self.absent = [-1.0] + [0.0] * 8
        self.next = 1   # the next sample to publish
        self.epoch_ns = 0
        self.pub = self.topic_publisher(Imu, T.GYRO)
        self.sub = self.topic_subscription(Clock, T.CLOCK, self.on_clock)

    def describe(self) -> str:
        g = self.gp
        return (f'rate gyro, {g.rate_hz:g} Hz, {g.sample_sigma_rad_per_s:.3g} rad/s white noise per sample, bias '
                f'{g.bias_sigma_rad_per_s:.3g} rad/s + walk {g.bias_walk_rad_per_s_per_sqrt_s:.3g} rad/s/sqrt(s), '
                f'{self.J} samples')

    def publish_sample(self, j: int) -> None:
        m = Imu()
        m.header.stamp = stamp_from_ns(self.epoch_ns + self.t_ns[j - 1], Time)
        m.header.frame_id = 'gondola'
        m.orientation_covariance = self.absent
        wx, wy, wz = self.rates[j - 1]
        m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z = wx, wy, wz
        m.angular_velocity_covariance = self.cov
        m.linear_acceleration_covariance = self.absent
        self.pub.publish(m)

    def on_clock(self, msg: Clock) -> None:
        if self.lockstep:
            c = step_of_stamp(msg.clock, self.dt)
            last = G.samples_through(self.gp, min(self.K - 1, c + T.RUN_AHEAD_STEPS) * self.dt)
            while self.next <= min(last, self.J):
                self.publish_sample(self.next)
                self.next += 1
        elif self._thread is None:
            self.epoch_ns = int(msg.clock.sec) * 1_000_000_000 + int(msg.clock.nanosec)
            self.start_loop(self._realtime_loop)

    def _realtime_loop(self) -> None:
        """Each sample at its wall-clock time t0 + t_j; a late wake-up publishes every overdue one at once."""
        while self.next <= self.J and not self.loop_stopped():
            delay = (self.epoch_ns + self.t_ns[self.next - 1]) * 1e-9 - time.time()
            if delay > 0:
                time.sleep(min(delay, 0.1))
                continue
            try:
                self.publish_sample(self.next)
            except Exception:
                if self.context.ok():
                    raise
                return  # SIGINT shut the context down under this publish: the run is over
            self.next += 1


def main(args=None):
    spin_main(Gyro, args)


if __name__ == '__main__':
    main()
