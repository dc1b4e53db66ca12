"""Acting once per estimate step: the input side the FSM controller and the roll actuator share.

A node with this mixin (an :class:`~.base.FgsNode` with ``dt``, ``lockstep`` and a ``control(view)``) takes the
estimator's Estimate raw (``read``: a ``fgs_nodes.cdr`` reader) and calls ``control`` once per step: in lockstep in
step order (:class:`~.stepbuffer.StepBuffer`: a repeated step is rejected as ``seq_repeat``), in realtime the newest
estimate, one that is out of sequence dropped (:meth:`InputChecks.in_sequence`).
"""
from __future__ import annotations

from fgs_msgs.msg import Estimate

from .. import topics as T
from ..core.timebase import n_steps, ns_from_s, sec_nanosec, stamp_s
from .inputs import InputChecks
from .stepbuffer import StepBuffer


class EstimateSteps:
    """Mixin: :meth:`follow_estimates` subscribes; ``control(view)`` runs once per estimate step."""

    def follow_estimates(self, read) -> None:
        """The estimate buffer, the input checks (``self.checks``) and the Estimate subscription (``self.sub``),
        made after the node's own publishers (in lockstep the blocks go out in publisher order)."""
        self.estimates = StepBuffer()  # Estimate by step; .next: the next step to control
        self.checks = InputChecks(self, n_steps=n_steps(self.p['duration_s'], self.dt))
        self.sub = self.topic_subscription(Estimate, T.ESTIMATE, self.on_estimate, read=read, checks=self.checks)

    def on_estimate(self, msg) -> None:
        if not self.lockstep:  # realtime: the newest estimate, skipping any that arrive late
            if not self.checks.in_sequence(T.ESTIMATE, msg.step):
                return
            self.estimates.take(msg.step)
            self.control(msg)
            return
        if not self.estimates.put(msg.step, msg):
            self.checks.reject(T.ESTIMATE, 'seq_repeat', f'step {msg.step} already controlled')
            return
        for _k, (e,) in self.estimates.pop_ready():
            self.control(e)

    def next_step_stamp(self, stamp, k: int) -> tuple[int, int]:
        """``(sec, nanosec)`` of step ``k + 1``, what the node's state for the next step is stamped with: the
        estimate's stamp plus one step in realtime, ``(k + 1) dt`` in lockstep."""
        t_next = stamp_s(stamp) + self.dt if not self.lockstep else (k + 1) * self.dt
        return sec_nanosec(ns_from_s(t_next))
