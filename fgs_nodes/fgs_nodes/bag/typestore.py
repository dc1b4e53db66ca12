"""The message types of the bag layer: one rosbags Typestore, and the raw-CDR stamp.

* :func:`typestore` — ROS 2 Jazzy plus every ``fgs_msgs`` type from its ``.msg``
  file; built once per process and shared (treat it as read-only).
* :func:`with_definitions` — a *separate* typestore that also knows types only a
  bag defines (the shared one is never registered into).
* :func:`stamp_ns` — the header stamp of a raw CDR message, without decoding it.
"""
from __future__ import annotations

import os
import struct
from functools import lru_cache
from pathlib import Path
from typing import NamedTuple

from ..core.timebase import NS_PER_S

MSG_NAMES = ('Attitude', 'Centroid', 'Estimate', 'FsmCommand', 'FsmState', 'PlantTruth', 'RollCommand', 'RollState',
             'StepAck', 'StepBlock')


def msg_dir() -> Path:
    """Directory holding fgs_msgs' ``.msg`` files (installed share, else the source tree).

    Raises
    ------
    FileNotFoundError
        Neither ``AMENT_PREFIX_PATH`` nor the source tree has them.
    """
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        d = Path(prefix) / 'share' / 'fgs_msgs' / 'msg'
        if prefix and (d / 'Centroid.msg').is_file():
            return d
    for up in Path(__file__).resolve().parents:
        d = up / 'fgs_msgs' / 'msg'
        if (d / 'Centroid.msg').is_file():
            return d
    raise FileNotFoundError('fgs_msgs/msg/*.msg not found (AMENT_PREFIX_PATH or source tree)')


def _new_typestore(*, fgs_msgs: bool = True, skip=()):
    """A fresh (unshared) ROS 2 Jazzy Typestore, with the fgs_msgs types unless ``fgs_msgs=False``
    (but those named in ``skip``)."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    ts = get_typestore(Stores.ROS2_JAZZY)
    if fgs_msgs:
        d = msg_dir()
        types = {}
        for name in MSG_NAMES:
            if f'fgs_msgs/msg/{name}' not in skip:
                types.update(get_types_from_msg((d / f'{name}.msg').read_text(), f'fgs_msgs/msg/{name}'))
        ts.register(types)
    return ts


@lru_cache(maxsize=1)
def typestore():
    """The shared rosbags Typestore: ROS 2 Jazzy with the fgs_msgs types registered.

    Returns
    -------
    rosbags.typesys.store.Typestore
        The same object on every call; readers, writers and the recorder use it. Never
        ``register`` into it — :func:`with_definitions` gives a separate one.
    """
    return _new_typestore()


def with_definitions(definitions) -> object:
    """A typestore that decodes every type of ``definitions``, not the shared one mutated.

    Parameters
    ----------
    definitions : iterable of (msgtype, text, format)
        A bag's own message definitions: ``'pkg/msg/Name'``, the definition text and its
        format (``'msg'`` / ``'ros2msg'``, or ``'idl'`` / ``'ros2idl'``). Types the shared
        store already has, and entries with no text, are ignored, but for an ``fgs_msgs`` type
        whose fields differ from ours (a bag recorded before a field was added, e.g.
        ``Centroid.mode``): the bag's own definition decodes it.

    Returns
    -------
    Typestore
        :func:`typestore` itself when nothing is missing, else a new typestore (ROS 2
        Jazzy, the fgs_msgs types if their files are found, and the missing types).

    Raises
    ------
    ValueError
        A definition does not parse; the message names the type.
    """
    from rosbags.typesys import get_types_from_idl, get_types_from_msg
    try:
        base = typestore()
    except FileNotFoundError:
        base = None
    known = base.fielddefs if base is not None else _new_typestore(fgs_msgs=False).fielddefs
    missing, older = {}, set()
    for msgtype, text, fmt in definitions:
        if msgtype in missing or not text or (msgtype in known and not msgtype.startswith('fgs_msgs/')):
            continue
        try:
            types = get_types_from_idl(text) if 'idl' in fmt else get_types_from_msg(text, msgtype)
        except Exception as exc:  # noqa: BLE001 - rosbags raises several parser errors
            raise ValueError(f'cannot parse the definition of {msgtype} ({exc})') from None
        if msgtype in known:
            if msgtype not in types or types[msgtype] == known[msgtype]:
                continue
            older.add(msgtype)                 # the bag's version of one of ours: it decodes the bag
            types = {msgtype: types[msgtype]}
        missing.update(types)
    if base is not None and not missing:
        return base
    ts = _new_typestore(fgs_msgs=base is not None, skip=older)
    ts.register(missing)
    return ts


def stamp_ns(raw: bytes) -> int:
    """The first field's Time (``header.stamp``, ``Clock.clock``) of a raw CDR message [ns].

    Parameters
    ----------
    raw : bytes
        CDR bytes (4-byte encapsulation header, then the message); 0 when shorter than 12.
    """
    if len(raw) < 12:
        return 0
    endian = '<' if raw[1] == 1 else '>'
    sec, nsec = struct.unpack_from(endian + 'iI', raw, 4)
    return sec * NS_PER_S + nsec


class StepAckView(NamedTuple):
    """A raw ``fgs_msgs/StepAck`` read in place (:func:`step_ack_fields`)."""
    node_name: str
    step: int
    frames_published: int
    step_offset: int     # [bytes] where ``step`` (uint64) sits in the raw bytes (``frames_published`` follows)


def step_ack_fields(raw: bytes) -> StepAckView:
    """The fields of a raw CDR ``fgs_msgs/StepAck`` a recorder needs, read in place (a lockstep recorder sees
    C of them per step; a full deserialisation cost it a fifth of its CPU).

    Parameters
    ----------
    raw : bytes
        CDR bytes: 4-byte encapsulation header, then ``header`` (stamp, ``frame_id``), ``node_name``, ``step``
        (uint64) and ``frames_published`` (uint32), aligned as CDR aligns them from the end of the header.

    Raises
    ------
    ValueError
        If ``raw`` is too short for its own string lengths.
    """
    if len(raw) < 16:                                 # encapsulation, stamp, frame_id's length
        raise ValueError(f'a StepAck of {len(raw)} bytes: expected at least 16')
    endian = '<' if raw[1] == 1 else '>'
    o = 4 + 8                                         # past the encapsulation and the stamp
    name = ''
    for _string in range(2):                          # header.frame_id, node_name
        o = 4 + ((o - 4 + 3) & ~3)
        if o + 4 > len(raw):
            break
        (n,) = struct.unpack_from(endian + 'I', raw, o)
        name = raw[o + 4:o + 4 + max(n - 1, 0)].decode('utf-8', 'replace')
        o += 4 + n
    o = 4 + ((o - 4 + 7) & ~7)
    if o + 12 > len(raw):
        raise ValueError(f'a StepAck of {len(raw)} bytes: expected at least {o + 12}')
    step, frames = struct.unpack_from(endian + 'QI', raw, o)
    return StepAckView(name, step, frames, o)


def step_ack_restamped(raw: bytes, view: StepAckView, step: int, stamp_ns: int) -> bytes:
    """``raw`` (a StepAck, ``view`` = :func:`step_ack_fields` of it) with ``step`` and ``header.stamp`` replaced:
    the bytes the same node would have published acking ``step`` at ``stamp_ns`` [ns] with the same count."""
    endian = '<' if raw[1] == 1 else '>'
    out = bytearray(raw)
    struct.pack_into(endian + 'iI', out, 4, *divmod(int(stamp_ns), NS_PER_S))
    struct.pack_into(endian + 'Q', out, view.step_offset, int(step))
    return bytes(out)
