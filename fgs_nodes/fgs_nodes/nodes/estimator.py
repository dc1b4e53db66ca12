"""estimator: single- or multi-star fine-guidance estimate, one Estimate(k) per control step.

Step k is estimated once every input camera has acked step k and every
centroid it announced (frames_published) has arrived; those centroids are held
(zero-order hold, frame_seq order) before the estimate — the reference
engine's order, whatever order the topics deliver in.
realtime: a step is estimated when every input camera acked it (or some camera
is already RT_SKIP_STEPS ahead, so a lost ack cannot stall the loop), holding
whatever centroids have arrived.
"""
from __future__ import annotations

from rosgraph_msgs.msg import Clock

from fgs_msgs.msg import Centroid, Estimate, StepAck

from .. import qos as Q
from .. import topics as T
from ..core import estimator as est
from ..core.timebase import stamp_s
from .base import FgsNode, spin_main, to_time
from .stepbuffer import StepBuffer

RT_SKIP_STEPS = 5


class Estimator(FgsNode):
    node_type = 'estimator'

    def __init__(self):
        super().__init__('estimator')
        self.ep = est.EstimatorParams.from_params(self.p)
        self.zoh = est.initial_state(self.ep)
        self.dt = self.p['dt_s']
        self.inputs = list(self.ep.inputs)
        self.mode_code = est.MODE_CODES[self.ep.mode]
        self.slot = {c: i for i, c in enumerate(self.inputs)}
        self.acks = StepBuffer(len(self.inputs))  # step -> (frames_published, stamp) per input; .next: next step
        self.last_ack = {c: -1 for c in self.inputs}
        self.centroids = {c: StepBuffer() for c in self.inputs}  # by frame_seq; .next: frames held so far
        q = self.time_mode
        self.pub = self.create_publisher(Estimate, T.ESTIMATE, Q.qos_for(T.ESTIMATE, q))
        self.subs = [self.create_subscription(Centroid, T.centroid_topic(c), self._centroid_cb(c),
                                              Q.qos_for(T.centroid_topic(c), q)) for c in self.inputs]
        self.epoch = 0.0
        self.clock_sub = self.create_subscription(Clock, T.CLOCK, self.on_clock, Q.qos_for(T.CLOCK, q))
        self.ack_sub = self.create_subscription(StepAck, T.LOCKSTEP_ACK, self.on_ack, Q.qos_for(T.LOCKSTEP_ACK, q))

    def _centroid_cb(self, camera: str):
        def cb(msg: Centroid) -> None:
            self.centroids[camera].put(msg.frame_seq, msg)
            self._advance()
        return cb

    def on_ack(self, msg: StepAck) -> None:
        c = msg.node_name
        if c not in self.slot or not self.acks.put(msg.step, (msg.frames_published, msg.header.stamp),
                                                   slot=self.slot[c]):
            return
        self.last_ack[c] = max(self.last_ack[c], msg.step)
        self._advance()

    def _ready(self, k: int) -> bool:
        if self.lockstep:
            if not self.acks.complete(k):
                return False
            for c in self.inputs:
                buf = self.centroids[c]
                announced = self.acks.get(k, slot=self.slot[c])[0]
                if not all(buf.has(seq) for seq in range(buf.next, announced)):
                    return False
            return True
        return self.acks.complete(k) or max(self.last_ack.values()) >= k + RT_SKIP_STEPS

    def _advance(self) -> None:
        while self._ready(self.acks.next):
            k = self.acks.next
            t = k * self.dt
            stamp = None
            for c, a in zip(self.inputs, self.acks.take_row(k)):  # releases step k (and, realtime, below)
                if a is not None:
                    stamp = a[1]
                upto = a[0] if (self.lockstep and a is not None) else None
                buf = self.centroids[c]
                for seq in buf.indices():
                    if upto is not None and seq >= upto:
                        break
                    m = buf.take(seq)
                    # lockstep: a centroid read out in step k is stamped t_k exactly
                    t_c = t if self.lockstep else stamp_s(m.header.stamp) - self.epoch
                    self.zoh = est.hold(self.ep, self.zoh, c, m.x_mm, m.y_mm, t_c, bool(m.valid))
            e = est.estimate(self.ep, self.zoh, t)
            out = Estimate()
            out.header.stamp = stamp if stamp is not None else to_time(t)
            out.header.frame_id = 'focal_plane'
            out.step = k
            out.mode = self.mode_code
            out.valid = bool(e.valid)
            out.x_mm = float(e.x_mm)
            out.y_mm = float(e.y_mm)
            out.camera_names = self.inputs
            out.weights = [float(w) for w in e.weights]
            out.ages_s = [float(a) for a in e.ages_s]
            self.pub.publish(out)

    def on_clock(self, msg: Clock) -> None:
        if not self.lockstep:
            self.epoch = stamp_s(msg.clock)  # realtime: the start message, t0 of step 0


def main(args=None):
    spin_main(Estimator, args)


if __name__ == '__main__':
    main()
