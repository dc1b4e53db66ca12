"""Sample messages for the bag-layer tests, built with rosbags only (no rclpy).

``sample(ts, msgtype, seed)`` fills every field of a rosbags message from the
typestore's field table (so a field added to a .msg file is covered); values
differ per seed. ``plain_bag`` writes a bag with a bare rosbags Writer (a
"foreign" bag: no custom metadata).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

DTYPES = {'float64': np.float64, 'float32': np.float32, 'int8': np.int8, 'uint8': np.uint8,
          'int16': np.int16, 'uint16': np.uint16, 'int32': np.int32, 'uint32': np.uint32,
          'int64': np.int64, 'uint64': np.uint64, 'byte': np.uint8, 'char': np.uint8, 'bool': np.bool_}


def _scalar(name: str, k: int):
    if name in ('float64', 'float32'):
        return (-1.0) ** k * (0.125 + 1.5e-3 * (k + 1))
    if name == 'bool':
        return k % 2 == 0
    if name == 'string':
        return f'fgs_{k}_\u00b5rad'
    if name == 'byte':  # rosbags packs a byte as a signed char (DiagnosticStatus.level)
        return (7 * k + 2) % 128
    if name.startswith('uint') or name == 'char':
        return (7 * k + 2) % 200
    if name.startswith('int'):
        return -(k % 100) - 1
    raise TypeError(name)


def _value(ts, desc, k: int):
    kind, spec = desc
    kind = getattr(kind, 'name', kind)
    if kind == 'BASE':
        return _scalar(spec[0], k)
    if kind == 'NAME':
        return sample(ts, spec, k)
    sub, n = spec
    n = n or 3
    sub_kind = getattr(sub[0], 'name', sub[0])
    if sub_kind == 'BASE' and sub[1][0] in DTYPES:
        return np.array([_scalar(sub[1][0], k + j) for j in range(n)], dtype=DTYPES[sub[1][0]])
    return [_value(ts, sub, k + j) for j in range(n)]


def sample(ts, msgtype: str, seed: int = 0):
    """A rosbags message of ``msgtype`` with every field set (Time fields: 1.7e9 s + seed)."""
    if msgtype == 'builtin_interfaces/msg/Time':
        return ts.types[msgtype](sec=1_700_000_000 + seed, nanosec=123_456_789 + seed)
    _consts, fields = ts.fielddefs[msgtype]
    return ts.types[msgtype](**{name: _value(ts, desc, seed * 31 + i) for i, (name, desc) in enumerate(fields)})


def plain_bag(path, messages, *, storage: str = 'mcap', typestore=None) -> Path:
    """A bag written by a bare rosbags Writer: ``messages`` = [(topic, msgtype, log time ns, message)]."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from fgs_nodes.bag import typestore as shared
    ts = typestore or shared()
    plugin = StoragePlugin.SQLITE3 if storage == 'sqlite3' else StoragePlugin.MCAP
    with Writer(Path(path), version=9, storage_plugin=plugin) as w:
        conns = {}
        for topic, msgtype, t, msg in messages:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=ts)
            w.write(conns[topic], t, ts.serialize_cdr(msg, msgtype))
    return Path(path)


def cut_bag(src, dst, fraction, *, metadata):
    """A copy of bag folder ``src`` at ``dst`` with its .mcap cut to ``fraction`` of its bytes (and, unless
    ``metadata``, without metadata.yaml): what a killed recorder or a full disk leaves."""
    import shutil
    from pathlib import Path
    shutil.copytree(src, dst)
    f = next(Path(dst).glob('*.mcap'))
    data = f.read_bytes()
    f.write_bytes(data[:int(len(data) * fraction)])
    if not metadata:
        (Path(dst) / 'metadata.yaml').unlink()
    return Path(dst)
