"""Bag writing and reading, defined once (rosbag2 folder, MCAP storage, via ``rosbags``).

* :func:`typestore` — a rosbags Typestore (ROS 2 Jazzy) with every ``fgs_msgs``
  type registered from its ``.msg`` file; readers and the recorder share it.
* :class:`BagWriter` — writes raw CDR bytes as received (no re-serialisation),
  stores the resolved scenario and seed as custom metadata, finalises
  ``metadata.yaml`` on :meth:`BagWriter.close`.
* :func:`read_messages`, :func:`raw_messages`, :func:`topic_counts` — reading.
* :func:`bag_metrics` — the evaluation's metrics of a bag, through
  ``core.engine.compute_metrics`` on them (same table as the reference engine).
"""
from __future__ import annotations

import os
import struct
from functools import lru_cache
from pathlib import Path


from .. import topics as T

MSG_NAMES = ('Attitude', 'Centroid', 'Estimate', 'FsmCommand', 'FsmState', 'PlantTruth', 'StepAck')
SCENARIO_KEY = 'fgs.scenario_yaml'
SEED_KEY = 'fgs.seed'
TIME_MODE_KEY = 'fgs.time_mode'


def msg_dir() -> Path:
    """Directory holding fgs_msgs' ``.msg`` files (installed share, else the source tree)."""
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        d = Path(prefix) / 'share' / 'fgs_msgs' / 'msg'
        if prefix and (d / 'Centroid.msg').is_file():
            return d
    here = Path(__file__).resolve()
    for up in here.parents:
        d = up / 'fgs_msgs' / 'msg'
        if (d / 'Centroid.msg').is_file():
            return d
    raise FileNotFoundError('fgs_msgs/msg/*.msg not found (AMENT_PREFIX_PATH or source tree)')


@lru_cache(maxsize=1)
def typestore():
    """rosbags Typestore for ROS 2 Jazzy with the fgs_msgs types registered."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    ts = get_typestore(Stores.ROS2_JAZZY)
    d = msg_dir()
    types = {}
    for name in MSG_NAMES:
        types.update(get_types_from_msg((d / f'{name}.msg').read_text(), f'fgs_msgs/msg/{name}'))
    ts.register(types)
    return ts


def stamp_ns(raw: bytes) -> int:
    """Header stamp (or Clock.clock) of a CDR message whose first field is a Time: bytes 4..12."""
    if len(raw) < 12:
        return 0
    endian = '<' if raw[1] == 1 else '>'
    sec, nsec = struct.unpack_from(endian + 'iI', raw, 4)
    return sec * 1_000_000_000 + nsec


class BagWriter:
    """A rosbag2 bag folder with MCAP storage, written from raw CDR bytes."""

    def __init__(self, path, topics: dict[str, str], *, scenario_yaml: str = '', seed: int | None = None,
                 time_mode: str = ''):
        from rosbags.rosbag2 import StoragePlugin, Writer
        self.path = Path(path)
        self._w = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        if scenario_yaml:
            self._w.set_custom_data(SCENARIO_KEY, scenario_yaml)
        if seed is not None:
            self._w.set_custom_data(SEED_KEY, str(seed))
        if time_mode:
            self._w.set_custom_data(TIME_MODE_KEY, time_mode)
        self._w.open()
        ts = typestore()
        self._conns = {t: self._w.add_connection(t, ty, typestore=ts) for t, ty in topics.items()}
        self.counts = {t: 0 for t in topics}
        self._open = True

    def write(self, topic: str, timestamp_ns: int, raw: bytes) -> None:
        self._w.write(self._conns[topic], int(timestamp_ns), raw)
        self.counts[topic] += 1

    def close(self) -> None:
        if self._open:
            self._open = False
            self._w.close()


def _reader(path):
    from rosbags.rosbag2 import Reader
    return Reader(Path(path))


def raw_messages(path) -> dict[str, list[tuple[int, bytes]]]:
    """``{topic: [(log_time_ns, raw CDR bytes), ...]}`` in bag order."""
    out: dict[str, list] = {}
    with _reader(path) as r:
        for c in r.connections:
            out.setdefault(c.topic, [])
        for conn, t, raw in r.messages():
            out[conn.topic].append((t, bytes(raw)))
    return out


def read_messages(path) -> dict[str, list]:
    """``{topic: [deserialised message, ...]}`` in bag order."""
    ts = typestore()
    out: dict[str, list] = {}
    with _reader(path) as r:
        for c in r.connections:
            out.setdefault(c.topic, [])
        for conn, _t, raw in r.messages():
            out[conn.topic].append(ts.deserialize_cdr(raw, conn.msgtype))
    return out


def topic_counts(path) -> dict[str, int]:
    with _reader(path) as r:
        return {c.topic: c.msgcount for c in r.connections}


def custom_data(path) -> dict[str, str]:
    """The bag's custom metadata (scenario YAML, seed, time mode)."""
    import yaml
    meta = yaml.safe_load((Path(path) / 'metadata.yaml').read_text())
    return dict(meta['rosbag2_bagfile_information'].get('custom_data') or {})


def bag_scenario(path):
    """The resolved Scenario stored in the bag."""
    import yaml
    from ..core.scenario import from_document
    cd = custom_data(path)
    text = cd.get(SCENARIO_KEY)
    if not text:
        msgs = read_messages(path).get(T.SCENARIO) or []
        text = msgs[0].data
    return from_document(yaml.safe_load(text))


def bag_metrics(path, scenario=None) -> dict:
    """``core.engine.compute_metrics`` on a recorded bag (the reference engine's table keys, plus the
    evaluation's extras): :func:`fgs_nodes.evaluate.bagmetrics.evaluate` on :func:`~fgs_nodes.evaluate.bagio.read_bag`."""
    from ..evaluate import bagio, bagmetrics
    return bagmetrics.evaluate(bagio.read_bag(path), scenario=scenario)[0]
