"""The node graph's per-step messages in raw CDR: read in place, and written once from the values (ROS-free:
:mod:`struct` only).

A node's subscription with ``raw=True`` gets the serialised message; rclpy's typed subscription would instead
build the whole Python message (every field, every array, the header's ``Time``) before the callback runs. Each
lockstep step the cameras take a PlantTruth, the plant an Attitude and an FsmState and the controller an Estimate;
these readers take only the fields those nodes use (:class:`PlantTruthView` stops before the science-star arrays,
:class:`EstimateView` before the input arrays). The encoders (:class:`FixedEncoder`, :class:`EstimateEncoder`,
:class:`PlantTruthEncoder`, :class:`StepAckEncoder`) lay a node's constant parts (frame_id, names, padding) out
once and pack the values of each step, so ``Publisher.publish`` sends bytes and rclpy builds no message.

Layout: XCDR1 as rmw_fastrtps writes it, a 4-byte encapsulation header (byte 1: 1 = little endian, 0 = big), then
the fields in ``.msg`` order, each aligned to its own size (at most 8) from the end of that header; a string is a
uint32 length counting its terminating NUL, then the bytes; a sequence a uint32 count, then the elements. Every
message here starts with ``std_msgs/Header`` (stamp: int32 sec, uint32 nanosec; ``frame_id``).

``tests/test_cdr.py`` holds every reader to rclpy's own serialisation (and rosbags' big-endian one) of random
messages, odd string lengths included.
"""
from __future__ import annotations

import struct
from typing import NamedTuple


class CdrError(ValueError):
    """Raw bytes too short for the message they claim to be."""


_U32 = {'<': struct.Struct('<I'), '>': struct.Struct('>I')}
_STAMP = {'<': struct.Struct('<iI'), '>': struct.Struct('>iI')}
_STEP_2D = {'<': struct.Struct('<Q2d'), '>': struct.Struct('>Q2d')}           # step, two float64
_STEP_3D = {'<': struct.Struct('<Q3d'), '>': struct.Struct('>Q3d')}           # step, three float64
_F64_BOOL = {'<': struct.Struct('<d?'), '>': struct.Struct('>d?')}              # float64, bool
_STEP_MODE_VALID_2D = {'<': struct.Struct('<QBB6x2d'), '>': struct.Struct('>QBB6x2d')}


def _endian(raw: bytes) -> str:
    if len(raw) < 16:   # encapsulation, stamp, the frame_id's length
        raise CdrError(f'{len(raw)} bytes: not a message with a std_msgs/Header (at least 16 expected)')
    return '<' if raw[1] == 1 else '>'


def _align(o: int, n: int) -> int:
    """``o`` moved up to a multiple of ``n`` counted from the end of the encapsulation header."""
    return 4 + ((o - 4 + n - 1) & -n)


def _u32(raw: bytes, o: int, e: str) -> tuple[int, int]:
    """A uint32 (a string's length, a sequence's count) at ``o`` aligned: ``(value, offset after it)``."""
    o = _align(o, 4)
    if o + 4 > len(raw):
        raise CdrError(f'a length at offset {o} runs past the {len(raw)} bytes of the message')
    return _U32[e].unpack_from(raw, o)[0], o + 4


def _string(raw: bytes, o: int, e: str) -> tuple[str, int]:
    n, o = _u32(raw, o, e)
    end = o + n
    if end > len(raw):
        raise CdrError(f'a string of {n} bytes at offset {o} runs past the {len(raw)} bytes of the message')
    return raw[o:end - 1].decode('utf-8', 'replace') if n else '', end


def _after_header(raw: bytes) -> tuple[str, int, int, int]:
    """``(endian, sec, nanosec, offset after header.frame_id)``."""
    e = _endian(raw)
    sec, nanosec = _STAMP[e].unpack_from(raw, 4)
    _frame_id, o = _string(raw, 12, e)
    return e, sec, nanosec, o


def _fixed(st: dict, raw: bytes, o: int, e: str, what: str) -> tuple:
    o = _align(o, 8)
    s = st[e]
    if o + s.size > len(raw):
        raise CdrError(f'a {what} of {len(raw)} bytes: expected at least {o + s.size}')
    return s.unpack_from(raw, o), o + s.size


class AttitudeView(NamedTuple):
    """The fields of a raw ``fgs_msgs/Attitude`` (all of them but ``header.frame_id``)."""
    sec: int
    nanosec: int
    step: int
    pitch_rad: float
    cross_pitch_rad: float
    roll_rad: float


class FsmStateView(NamedTuple):
    """The fields of a raw ``fgs_msgs/FsmState`` (all of them but ``header.frame_id``)."""
    sec: int
    nanosec: int
    step: int
    tip_rad: float
    tilt_rad: float


class EstimateView(NamedTuple):
    """The fields of a raw ``fgs_msgs/Estimate`` the controller uses (the input arrays and roll are not read)."""
    sec: int
    nanosec: int
    step: int
    mode: int
    valid: bool
    x_mm: float
    y_mm: float


class EstimateRollView(NamedTuple):
    """The fields of a raw ``fgs_msgs/Estimate`` the roll actuator uses: its step and roll (the rest is not kept)."""
    sec: int
    nanosec: int
    step: int
    roll_rad: float
    roll_valid: bool


class RollStateView(NamedTuple):
    """The fields of a raw ``fgs_msgs/RollState`` (all of them but ``header.frame_id``)."""
    sec: int
    nanosec: int
    step: int
    roll_rad: float
    position_rad: float
    rate_rad_per_s: float


class PlantTruthView(NamedTuple):
    """The fields of a raw ``fgs_msgs/PlantTruth`` a camera uses (the science stars and roll sensor are not read)."""
    sec: int
    nanosec: int
    step: int
    fsm_tip_rad: float
    fsm_tilt_rad: float
    camera_names: tuple[str, ...]
    camera_x_mm: tuple[float, ...]
    camera_y_mm: tuple[float, ...]


def attitude(raw: bytes) -> AttitudeView:
    """A raw ``fgs_msgs/Attitude`` (raises :class:`CdrError` when too short)."""
    e, sec, ns, o = _after_header(raw)
    v, _ = _fixed(_STEP_3D, raw, o, e, 'Attitude')
    return AttitudeView(sec, ns, *v)


def fsm_state(raw: bytes) -> FsmStateView:
    """A raw ``fgs_msgs/FsmState`` (raises :class:`CdrError` when too short)."""
    e, sec, ns, o = _after_header(raw)
    v, _ = _fixed(_STEP_2D, raw, o, e, 'FsmState')
    return FsmStateView(sec, ns, *v)


def estimate(raw: bytes) -> EstimateView:
    """A raw ``fgs_msgs/Estimate``, up to ``y_mm`` (raises :class:`CdrError` when too short)."""
    e, sec, ns, o = _after_header(raw)
    (step, mode, valid, x, y), _ = _fixed(_STEP_MODE_VALID_2D, raw, o, e, 'Estimate')
    return EstimateView(sec, ns, step, mode, bool(valid), x, y)


def estimate_roll(raw: bytes) -> EstimateRollView:
    """A raw ``fgs_msgs/Estimate``'s step and roll (past its input arrays; raises :class:`CdrError` when too
    short)."""
    e, sec, ns, o = _after_header(raw)
    (step, _mode, _valid, _x, _y), o = _fixed(_STEP_MODE_VALID_2D, raw, o, e, 'Estimate')
    n, o = _u32(raw, o, e)
    for _ in range(n):
        _name, o = _string(raw, o, e)
    _w, o = _f64_sequence(raw, o, e)
    _a, o = _f64_sequence(raw, o, e)
    (roll, roll_valid), _ = _fixed(_F64_BOOL, raw, o, e, 'Estimate')
    return EstimateRollView(sec, ns, step, roll, bool(roll_valid))


def roll_state(raw: bytes) -> RollStateView:
    """A raw ``fgs_msgs/RollState`` (raises :class:`CdrError` when too short)."""
    e, sec, ns, o = _after_header(raw)
    v, _ = _fixed(_STEP_3D, raw, o, e, 'RollState')
    return RollStateView(sec, ns, *v)


def _f64_sequence(raw: bytes, o: int, e: str) -> tuple[tuple[float, ...], int]:
    n, o = _u32(raw, o, e)
    if not n:
        return (), o
    o = _align(o, 8)
    if o + 8 * n > len(raw):
        raise CdrError(f'a float64 sequence of {n} at offset {o} runs past the {len(raw)} bytes of the message')
    return struct.unpack_from(f'{e}{n}d', raw, o), o + 8 * n


def plant_truth(raw: bytes) -> PlantTruthView:
    """A raw ``fgs_msgs/PlantTruth``, up to ``camera_y_mm`` (raises :class:`CdrError` when too short)."""
    e, sec, ns, o = _after_header(raw)
    (step, tip, tilt), o = _fixed(_STEP_2D, raw, o, e, 'PlantTruth')
    n, o = _u32(raw, o, e)
    names = []
    for _ in range(n):
        name, o = _string(raw, o, e)
        names.append(name)
    x, o = _f64_sequence(raw, o, e)
    y, o = _f64_sequence(raw, o, e)
    return PlantTruthView(sec, ns, step, tip, tilt, tuple(names), x, y)


class CentroidView(NamedTuple):
    """The fields of a raw ``fgs_msgs/Centroid`` (all of them but ``header.frame_id``); ``sec``/``nanosec`` are the
    header stamp (the readout), ``exposure_start_sec``/``_nanosec`` the exposure start."""
    sec: int
    nanosec: int
    camera_id: int
    role: int
    frame_seq: int
    valid: bool
    x_px: float
    y_px: float
    x_mm: float
    y_mm: float
    exposure_start_sec: int
    exposure_start_nanosec: int
    exposure_s: float
    mode: int
    snr: float
    flux_e: float


# Centroid after its header: (field code, alignment), in .msg order
_CENTROID_FIELDS = (('B', 1), ('B', 1), ('I', 4), ('?', 1), ('4d', 8), ('iI', 4), ('d', 8), ('B', 1), ('2d', 8))


def _centroid_code(o: int) -> str:
    """The struct code (no byte order) of the Centroid fields laid out from offset ``o`` (padding included)."""
    code = ''
    for c, n in _CENTROID_FIELDS:
        pad = (-(o - 4)) % n
        code += f'{pad}x{c}' if pad else c
        o += pad + struct.calcsize('<' + c)
    return code


_CENTROID_ST: dict = {}   # (endian, (o - 4) % 8) -> Struct of the fields after the header


def centroid(raw: bytes) -> CentroidView:
    """A raw ``fgs_msgs/Centroid`` (raises :class:`CdrError` when too short)."""
    e, sec, ns, o = _after_header(raw)
    key = (e, (o - 4) % 8)
    st = _CENTROID_ST.get(key)
    if st is None:
        st = _CENTROID_ST[key] = struct.Struct(e + _centroid_code(o))
    if o + st.size > len(raw):
        raise CdrError(f'a Centroid of {len(raw)} bytes: expected at least {o + st.size}')
    return CentroidView(sec, ns, *st.unpack_from(raw, o))


# -- writing: each message serialised once, from plain values (no Python message, no rclpy conversion) ---------------

_ENCAP_LE = b'\x00\x01\x00\x00'      # XCDR1, little endian, no options
_STAMP_LE = _STAMP['<']


class _Piece:
    """Offset bookkeeping while a layout is laid out once: padding bytes and constant strings as bytes."""

    def __init__(self, frame_id: str):
        self.o = 12                                    # past the encapsulation and the stamp
        self.head = self.string(frame_id)              # header.frame_id

    def pad(self, n: int) -> bytes:
        p = (-(self.o - 4)) % n
        self.o += p
        return b'\0' * p

    def string(self, s: str) -> bytes:
        b = s.encode('utf-8') + b'\0'
        out = self.pad(4) + struct.pack('<I', len(b)) + b
        self.o += 4 + len(b)
        return out

    def string_sequence(self, names) -> bytes:
        out = self.pad(4) + struct.pack('<I', len(names))
        self.o += 4
        return out + b''.join(self.string(s) for s in names)

    def fixed(self, code: str, align: int = 8) -> tuple[bytes, struct.Struct]:
        """Padding to ``align`` and the Struct of the fields ``code`` that follow (packed without gaps)."""
        p = self.pad(align)
        st = struct.Struct('<' + code)
        self.o += st.size
        return p, st

    def f64_sequence(self, n: int) -> tuple[bytes, struct.Struct]:
        """Padding, then the Struct of the count and the ``n`` float64 (with the padding between them)."""
        p = self.pad(4)
        inner = (-self.o) % 8 if n else 0   # the elements start 8-aligned from offset 4: after the count, at o + 4
        st = struct.Struct(f'<I{inner}x{n}d' if n else '<I')
        self.o += st.size
        return p, st


class FixedEncoder:
    """A message that is ``std_msgs/Header`` then fixed-size fields: Attitude ``('Q3d')``, FsmState ``('Q2d')``,
    FsmCommand ``('Q4d')``, RollCommand ``('Q3d?')``, RollState ``('Q3d')``; ``frame_id`` is the node's, the same
    every message.

    ``pack(sec, nanosec, *fields)`` gives the CDR bytes to publish (``Publisher.publish`` takes bytes as they are).
    """

    def __init__(self, frame_id: str, code: str):
        p = _Piece(frame_id)
        pad, self._tail = p.fixed(code)
        self._head = p.head + pad

    def pack(self, sec: int, nanosec: int, *fields) -> bytes:
        return _ENCAP_LE + _STAMP_LE.pack(sec, nanosec) + self._head + self._tail.pack(*fields)


class EstimateEncoder:
    """``fgs_msgs/Estimate`` for fixed ``frame_id`` and input names (the estimator's, every step)."""

    def __init__(self, frame_id: str, camera_names):
        p = _Piece(frame_id)
        pad, self._fixed = p.fixed('QBB6x2d')
        self._head = p.head + pad
        n = len(camera_names)
        self._names = p.string_sequence(camera_names)
        self._wpad, self._w = p.f64_sequence(n)
        self._apad, self._a = p.f64_sequence(n)
        self._rpad, self._roll = p.fixed('dB')
        self._n = n

    def pack(self, sec: int, nanosec: int, step: int, mode: int, valid: bool, x_mm: float, y_mm: float, weights,
             ages_s, roll_rad: float, roll_valid: bool) -> bytes:
        n = self._n
        if len(weights) != n or len(ages_s) != n:
            raise ValueError(f'{len(weights)} weights and {len(ages_s)} ages for {n} inputs')
        return b''.join((_ENCAP_LE, _STAMP_LE.pack(sec, nanosec), self._head,
                         self._fixed.pack(step, mode, valid, x_mm, y_mm), self._names,
                         self._wpad, self._w.pack(n, *weights), self._apad, self._a.pack(n, *ages_s),
                         self._rpad, self._roll.pack(roll_rad, roll_valid)))


class PlantTruthEncoder:
    """``fgs_msgs/PlantTruth`` for a fixed ``frame_id``, camera names and number of science stars (the plant's)."""

    def __init__(self, frame_id: str, camera_names, n_science: int):
        p = _Piece(frame_id)
        pad, self._fixed = p.fixed('Q2d')
        self._head = p.head + pad
        c = len(camera_names)
        self._names = p.string_sequence(camera_names)
        self._seq = [p.f64_sequence(k) for k in (c, c, n_science, n_science)]
        self._rpad, self._roll = p.fixed('dB')
        self._c, self._s = c, n_science

    def pack(self, sec: int, nanosec: int, step: int, fsm_tip_rad: float, fsm_tilt_rad: float, camera_x_mm,
             camera_y_mm, science_x_mm, science_y_mm, roll_sensor_x_px: float, roll_sensor_valid: bool) -> bytes:
        parts = [_ENCAP_LE, _STAMP_LE.pack(sec, nanosec), self._head,
                 self._fixed.pack(step, fsm_tip_rad, fsm_tilt_rad), self._names]
        for (pad, st), values, n in zip(self._seq, (camera_x_mm, camera_y_mm, science_x_mm, science_y_mm),
                                        (self._c, self._c, self._s, self._s)):
            if len(values) != n:
                raise ValueError(f'{len(values)} values for a sequence of {n}')
            parts.append(pad)
            parts.append(st.pack(n, *values))
        parts.append(self._rpad)
        parts.append(self._roll.pack(roll_sensor_x_px, roll_sensor_valid))
        return b''.join(parts)


class CentroidEncoder:
    """``fgs_msgs/Centroid`` of one camera (``frame_id`` fixed, the camera's name)."""

    def __init__(self, frame_id: str):
        p = _Piece(frame_id)
        self._head = p.head
        self._fields = struct.Struct('<' + _centroid_code(p.o))

    def pack(self, sec: int, nanosec: int, camera_id: int, role: int, frame_seq: int, valid: bool, x_px: float,
             y_px: float, x_mm: float, y_mm: float, exposure_start_sec: int, exposure_start_nanosec: int,
             exposure_s: float, mode: int, snr: float, flux_e: float) -> bytes:
        return _ENCAP_LE + _STAMP_LE.pack(sec, nanosec) + self._head + self._fields.pack(
            camera_id, role, frame_seq, valid, x_px, y_px, x_mm, y_mm, exposure_start_sec, exposure_start_nanosec,
            exposure_s, mode, snr, flux_e)


class StepAckEncoder:
    """``fgs_msgs/StepAck`` of one node (``node_name`` fixed; ``header.frame_id`` empty, as the cameras send it)."""

    def __init__(self, node_name: str, frame_id: str = ''):
        p = _Piece(frame_id)
        name = p.string(node_name)
        pad, self._tail = p.fixed('QI')
        self._head = p.head + name + pad

    def pack(self, sec: int, nanosec: int, step: int, frames_published: int) -> bytes:
        return _ENCAP_LE + _STAMP_LE.pack(sec, nanosec) + self._head + self._tail.pack(step, frames_published)


# -- lockstep blocks: runs of per-step messages in one fgs_msgs/StepBlock (topics.STEP_TOPICS, topics.block_topic) --

class StepBlockView(NamedTuple):
    """A raw ``fgs_msgs/StepBlock``: its header stamp, the carried messages' topic and first step, and each
    carried message's CDR bytes (a complete message, as it would have been published on ``topic`` alone)."""
    sec: int
    nanosec: int
    topic: str
    first_step: int
    messages: tuple[bytes, ...]


_U64 = {'<': struct.Struct('<Q'), '>': struct.Struct('>Q')}


def step_block(raw: bytes) -> StepBlockView:
    """A raw ``fgs_msgs/StepBlock``, split into its carried messages (raises :class:`CdrError` when the bytes are
    too short or the sizes do not add up to the data)."""
    e, sec, ns, o = _after_header(raw)
    topic, o = _string(raw, o, e)
    (first,), o = _fixed(_U64, raw, o, e, 'StepBlock')
    n, o = _u32(raw, o, e)
    if o + 4 * n > len(raw):
        raise CdrError(f'{n} sizes at offset {o} run past the {len(raw)} bytes of the message')
    sizes = struct.unpack_from(f'{e}{n}I', raw, o)
    m, o = _u32(raw, o + 4 * n, e)
    if o + m > len(raw) or sum(sizes) != m:
        raise CdrError(f'a StepBlock of {len(raw)} bytes: sizes add up to {sum(sizes)}, data holds {m} '
                       f'from offset {o}')
    out = []
    for size in sizes:
        out.append(bytes(raw[o:o + size]))
        o += size
    return StepBlockView(sec, ns, topic, first, tuple(out))


def step_of(raw: bytes) -> int:
    """The ``step`` of a raw per-step message (``topics.STEP_TOPICS``: each has ``uint64 step`` right after its
    header); raises :class:`CdrError` when too short."""
    e, _sec, _ns, o = _after_header(raw)
    (step,), _ = _fixed(_U64, raw, o, e, 'per-step message')
    return step


class StepBlockEncoder:
    """``fgs_msgs/StepBlock`` of one topic (``topic`` and an empty ``frame_id`` laid out once)."""

    def __init__(self, topic: str):
        p = _Piece('')
        name = p.string(topic)
        pad = p.pad(8)
        self._head = p.head + name + pad

    def pack(self, messages) -> bytes:
        """The block carrying ``messages`` (CDR bytes of per-step messages, in step order, at least one):
        stamped and numbered with the first one's stamp and step."""
        first = messages[0]
        sec, ns = _STAMP[_endian(first)].unpack_from(first, 4)
        sizes = [len(m) for m in messages]
        data = b''.join(messages)
        return b''.join((_ENCAP_LE, _STAMP_LE.pack(sec, ns), self._head,
                         struct.pack(f'<QI{len(sizes)}II', step_of(first), len(sizes), *sizes, len(data)), data))
