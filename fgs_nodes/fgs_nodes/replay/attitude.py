"""Attitude replay from a bag topic: export recorded Attitude messages as an attitude CSV
(core.attitude_series format), which ``disturbance.attitude_csv`` then plays."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import topics as T
from ..bag import decoder, open_bag
from ..core.timebase import stamp_s
from . import ReplayError


def bag_attitude_series(path, *, topic: str = T.ATTITUDE):
    """The attitude series of a bag's fgs_msgs/Attitude topic (header stamps).

    Parameters
    ----------
    path : path-like
        rosbag2 folder.
    topic : str
        The Attitude topic (default ``/fgs/disturbance/attitude``).

    Returns
    -------
    t_s : ndarray, shape (N,)
        [s] time relative to the first sample, increasing.
    attitude_rad : ndarray, shape (N, 3)
        [rad] pitch, cross-pitch, roll.

    Raises
    ------
    BagError
        The bag is unusable, the topic is absent or not an Attitude, or has < 2 samples.
    """
    bag = open_bag(path)
    if topic not in bag.topics:
        raise ReplayError(f'topic {topic} is not in {bag.path} (topics: {", ".join(sorted(bag.topics))})')
    ts = decoder(bag)
    ty = bag.topics[topic].msgtype
    rows = []
    for _t, tp, raw in bag.messages:
        if tp != topic:
            continue
        m = ts.deserialize_cdr(raw, ty)
        try:
            rows.append((stamp_s(m.header.stamp), m.pitch_rad, m.cross_pitch_rad, m.roll_rad))
        except AttributeError:
            raise ReplayError(f'topic {topic}: type {ty} has no header/pitch_rad/cross_pitch_rad/roll_rad') from None
    if len(rows) < 2:
        raise ReplayError(f'topic {topic}: need at least 2 attitude samples, found {len(rows)}')
    a = np.array(sorted(rows), float)
    return a[:, 0] - a[0, 0], a[:, 1:]


def bag_attitude_csv(path, out, *, topic: str = T.ATTITUDE, unit: str = 'arcsec'):
    """Write :func:`bag_attitude_series` of ``path`` as an attitude CSV ``out`` in ``unit``.

    Returns
    -------
    (Path, int)
        The CSV written and its number of samples.
    """
    from ..core.attitude_series import AttitudeSeriesError, write_attitude_csv
    t, att = bag_attitude_series(path, topic=topic)
    try:
        p = write_attitude_csv(Path(out), t, att, unit=unit)
    except AttitudeSeriesError as exc:
        raise ReplayError(str(exc)) from None
    return p, len(t)
