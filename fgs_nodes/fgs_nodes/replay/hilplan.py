"""``fgs hil``'s plan: the inputs validated and the recorded run turned into what to publish at each step (no ROS).

For each step k: every replaced camera's recorded centroids read out in step k (the recorded CDR
bytes, untouched) and its StepAck(k) with ``frames_published`` (the recorded ack; else counted from
the centroid stamps, which are t_k in lockstep); and the recorded FsmCommand to compare with.
"""
from __future__ import annotations

import numpy as np

from .. import bag as B
from ..core import timebase as TB
from . import ReplayError


def _steps_of(values: dict) -> int:
    n = 0
    while n in values:
        n += 1
    return n


def plan(bag_path, replace, estimator=None):
    """Validate the inputs and build the per-step replay plan (no ROS).

    Returns
    -------
    dict with ``bag``, ``scenario`` (estimator mode overridden), ``K`` (steps),
    ``steps``: list over k of [(topic, raw), ...] to publish at step k (centroids then acks),
    ``recorded_cmd`` (K, 2) [tip, tilt] rad.
    """
    from .. import topics as T
    from ..core.scenario import ScenarioError, from_document
    bag = B.open_bag(bag_path)
    try:
        sc = B.bag_scenario(bag.path)
    except Exception as exc:
        raise ReplayError(f'{bag.path}: no scenario recorded in the bag ({exc}); fgs hil needs a run of this emulator')
    mode = bag.custom_data.get(B.TIME_MODE_KEY, 'lockstep')
    if mode != 'lockstep':
        raise ReplayError(f'{bag.path}: recorded in {mode} mode; fgs hil replays lockstep runs')
    if not replace:
        raise ReplayError('--replace: name at least one camera')
    for c in replace:
        if c not in sc.cameras:
            raise ReplayError(f'--replace: {c!r} is not a camera of the recorded scenario (cameras: {sc.cameras})')
        if T.centroid_topic(c) not in bag.topics:
            raise ReplayError(f'--replace {c}: topic {T.centroid_topic(c)} is not in {bag.path}')
    if T.FSM_COMMAND not in bag.topics:
        raise ReplayError(f'{bag.path}: topic {T.FSM_COMMAND} (the recorded commands) is not in the bag')
    doc = sc.to_document()
    if estimator:
        doc['estimator']['ros__parameters']['mode'] = estimator
    try:
        sc = from_document(doc)
    except ScenarioError as exc:
        raise ReplayError(f'--estimator {estimator}: {exc}') from None
    inputs = list(sc.nodes['estimator']['inputs'])
    live = [c for c in inputs if c not in replace]
    if live:
        raise ReplayError(f'estimator inputs {live} are not replaced: fgs hil runs no live cameras '
                          f'(add them to --replace)')
    ts = B.decoder(bag)
    dt = sc.dt_s
    cmd = {}
    cent = {c: [] for c in replace}           # (frame_seq, stamp_step, raw)
    acks = {c: {} for c in replace}           # step -> raw
    for _t, topic, raw in bag.messages:
        if topic == T.FSM_COMMAND:
            m = ts.deserialize_cdr(raw, bag.topics[topic].msgtype)
            cmd[int(m.step)] = (m.tip_rad, m.tilt_rad)
        elif topic == T.LOCKSTEP_ACK:
            m = ts.deserialize_cdr(raw, bag.topics[topic].msgtype)
            if m.node_name in acks:
                acks[m.node_name][int(m.step)] = (raw, int(m.frames_published))
        else:
            for c in replace:
                if topic == T.centroid_topic(c):
                    m = ts.deserialize_cdr(raw, bag.topics[topic].msgtype)
                    cent[c].append((int(m.frame_seq), TB.step_of_stamp(m.header.stamp, dt), raw))
    K = min(_steps_of(cmd), TB.n_steps(sc.duration_s, dt))
    if K == 0:
        raise ReplayError(f'{bag.path}: no recorded commands')
    steps = [[] for _ in range(K)]
    out_ts = B.typestore()   # acks are built with rosbags: CDR bytes equal to rclpy's
    StepAck, Header, Time = (out_ts.types[t] for t in (T.MSG_TYPES[T.LOCKSTEP_ACK], 'std_msgs/msg/Header',
                                                       'builtin_interfaces/msg/Time'))
    for c in replace:
        frames = sorted(cent[c])
        if [f[0] for f in frames] != list(range(len(frames))):
            raise ReplayError(f'{bag.path}: {T.centroid_topic(c)}: frame_seq not contiguous from 0 (a cut recording)')
        use_acks = _steps_of(acks[c]) >= K
        announced = 0
        for k in range(K):
            if use_acks:
                raw_ack, fp = acks[c][k]
            else:
                fp = announced
                while fp < len(frames) and frames[fp][1] <= k:
                    fp += 1
                a = StepAck(header=Header(stamp=TB.stamp_from_s(k * dt, Time), frame_id=''), node_name=c, step=k,
                            frames_published=fp)
                raw_ack = bytes(out_ts.serialize_cdr(a, T.MSG_TYPES[T.LOCKSTEP_ACK]))
            if fp > len(frames):
                raise ReplayError(f'{c}: step {k} announces {fp} frames, the bag holds {len(frames)}')
            steps[k].extend((T.centroid_topic(c), frames[j][2]) for j in range(announced, fp))
            steps[k].append((T.LOCKSTEP_ACK, raw_ack))
            announced = fp
    recorded = np.array([cmd[k] for k in range(K)], float)
    return {'bag': bag, 'scenario': sc, 'K': K, 'steps': steps, 'recorded_cmd': recorded, 'replace': list(replace)}
