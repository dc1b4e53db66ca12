"""Scanning an MCAP file byte by byte: every complete record from the start, up to the first cut or corrupt one.

A recorder killed with SIGKILL, a full disk or a file cut short leaves an MCAP
without its summary and footer; rosbags refuses such a file. :func:`scan_mcap`
reads the records one after the other from the start and stops at the first
incomplete (or corrupt) one. Inside an uncompressed chunk that was cut, the
complete message records before the cut are recovered too, so a scan recovers at
least what a chunk-by-chunk sequential reader (``mcap``'s ``StreamReader``) finds.
With ``resync`` (a finished file whose bytes were damaged in the middle) it does not stop: past a broken
record it looks for the next one that is sound (:func:`_sound_message`, :func:`_sound_chunk`) and goes on
from there, dropping the message just before the damage too (its tail may be overwritten: MCAP as rosbags
writes it has no checksums). :func:`has_footer` tells a finished file. ROS-free.
"""
from __future__ import annotations

import os
import struct
from dataclasses import dataclass, field
from pathlib import Path

from .metadata import BagError

MAGIC = b'\x89MCAP0\r\n'
FOOTER_LEN = 37            # footer record (1 + 8 + 20) and the closing magic (8)
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
OP_METADATA, OP_DATA_END = 0x0C, 0x0F
_U16, _U32, _U64 = struct.Struct('<H'), struct.Struct('<I'), struct.Struct('<Q')
_MSG = struct.Struct('<HIQQ')       # channel id, sequence, log time, publish time
_CHUNK = struct.Struct('<QQQI')     # start, end, uncompressed size, crc


class _Cut(Exception):
    """A record runs past the end of the available bytes."""


@dataclass
class Channel:
    """One MCAP channel: ``id``, ``topic``, ``msgtype`` (its schema's name), ``msgdef`` and its
    ``encoding`` (``'ros2msg'`` / ``'ros2idl'``), ``message_encoding`` and ``metadata``."""
    id: int
    topic: str
    msgtype: str
    msgdef: str
    encoding: str
    message_encoding: str
    metadata: dict


@dataclass
class McapScan:
    """What :func:`scan_mcap` read from one file.

    Attributes
    ----------
    path : Path
    size : int
        [bytes] the file's size.
    channels : dict[int, Channel]
    messages : list of (int, int, bytes)
        ``(log time [ns], channel id, raw CDR)`` in storage order.
    rosbag2_metadata : str or None
        The ``rosbag2`` metadata record (serialized ``metadata.yaml``), written only at the end.
    good_bytes : int
        [bytes] offset up to which every record was complete.
    complete : bool
        The footer was reached.
    stop : str
        Why the scan stopped before the footer ('' when complete).
    damaged : list of str
        With ``resync``: where a broken record was passed over, one line each (empty: none).
    """
    path: Path
    size: int
    channels: dict = field(default_factory=dict)
    messages: list = field(default_factory=list)
    rosbag2_metadata: str | None = None
    good_bytes: int = 0
    complete: bool = False
    stop: str = ''
    damaged: list = field(default_factory=list)


def _string(buf, pos: int, end: int) -> tuple[str, int]:
    if pos + 4 > end:
        raise _Cut
    n, = _U32.unpack_from(buf, pos)
    pos += 4
    if pos + n > end:
        raise _Cut
    return bytes(buf[pos:pos + n]).decode('utf-8', errors='replace'), pos + n


def _map(buf, pos: int, end: int) -> tuple[dict, int]:
    if pos + 4 > end:
        raise _Cut
    n, = _U32.unpack_from(buf, pos)
    pos += 4
    stop = pos + n
    if stop > end:
        raise _Cut
    out = {}
    while pos < stop:
        k, pos = _string(buf, pos, stop)
        v, pos = _string(buf, pos, stop)
        out[k] = v
    return out, stop


_TOP_OPS = frozenset(range(0x01, 0x10))   # the MCAP opcodes of the specification
RESYNC_MAX_BYTES = 64 * 2 ** 20            # [bytes] how far past a broken record a resync looks


def _sound_message(buf, pos: int, end: int, channels, t_range) -> int:
    """The end of a message record at ``buf[pos]`` that is sound (opcode, a length inside ``end``, a known
    channel, a log time inside the chunk's ``t_range``), or 0."""
    if pos + 9 + _MSG.size > end or buf[pos] != OP_MESSAGE:
        return 0
    length, = _U64.unpack_from(buf, pos + 1)
    stop = pos + 9 + length
    if length < _MSG.size or stop > end:
        return 0
    cid, _seq, log_time, _pub = _MSG.unpack_from(buf, pos + 9)
    if cid not in channels or not (t_range[0] <= log_time <= t_range[1]):
        return 0
    return stop


def _sound_chunk(buf, pos: int, end: int) -> bool:
    """A chunk record at ``buf[pos]`` whose lengths agree: record length = 40 + compression name +
    compressed size, inside ``end``, and its start time not after its end time."""
    if pos + 9 + _CHUNK.size + 4 > end or buf[pos] != OP_CHUNK:
        return False
    length, = _U64.unpack_from(buf, pos + 1)
    t0, t1, _size, _crc = _CHUNK.unpack_from(buf, pos + 9)
    n_comp, = _U32.unpack_from(buf, pos + 9 + _CHUNK.size)
    q = pos + 9 + _CHUNK.size + 4 + n_comp
    if t0 > t1 or n_comp > 16 or q + 8 > end or pos + 9 + length > end:
        return False
    n, = _U64.unpack_from(buf, q)
    return length == _CHUNK.size + 4 + n_comp + 8 + n


class _Scanner:
    def __init__(self, path: Path, resync: bool = False):
        self.scan = McapScan(path, 0)
        self.schemas: dict[int, tuple[str, str, str]] = {}
        self.cut_op = None
        self.resync = resync

    def record(self, op: int, buf, pos: int, end: int, *, top: bool) -> None:
        """Handle one complete record whose content is ``buf[pos:end]``."""
        s = self.scan
        if op == OP_MESSAGE:
            if end - pos < _MSG.size:
                raise BagError(f'invalid message record at offset {pos}')
            cid, _seq, log_time, _pub = _MSG.unpack_from(buf, pos)
            if cid in s.channels:
                s.messages.append((log_time, cid, bytes(buf[pos + _MSG.size:end])))
        elif op == OP_SCHEMA:
            sid, = _U16.unpack_from(buf, pos)
            name, p = _string(buf, pos + 2, end)
            enc, p = _string(buf, p, end)
            if p + 4 > end:
                raise _Cut
            n, = _U32.unpack_from(buf, p)
            data = bytes(buf[p + 4:p + 4 + n]).decode('utf-8', errors='replace')
            self.schemas[sid] = (name, enc, data)
        elif op == OP_CHANNEL:
            cid, sid = struct.unpack_from('<HH', buf, pos)
            topic, p = _string(buf, pos + 4, end)
            menc, p = _string(buf, p, end)
            meta, p = _map(buf, p, end)
            name, enc, data = self.schemas.get(sid, ('', '', ''))
            s.channels.setdefault(cid, Channel(cid, topic, name, data, enc, menc, meta))
        elif op == OP_CHUNK and top:
            self.chunk(buf, pos, end, end_is_cut=False)
        elif op == OP_METADATA and top:
            name, p = _string(buf, pos, end)
            meta, _ = _map(buf, p, end)
            if name == 'rosbag2' and 'serialized_metadata' in meta:
                s.rosbag2_metadata = meta['serialized_metadata']

    def records(self, buf, pos: int, end: int, *, top: bool) -> int:
        """Every complete record in ``buf[pos:end]``; returns the offset after the last complete one."""
        while pos < end:
            if pos + 9 > end:
                raise _Cut
            op = buf[pos]
            length, = _U64.unpack_from(buf, pos + 1)
            body = pos + 9
            if top and self.resync and (op not in _TOP_OPS or body + length > end or (
                    op == OP_CHUNK and not _sound_chunk(buf, pos, end))):
                pos = self.resync_top(buf, pos, end)
                continue
            if body + length > end:
                if top:
                    self.cut_op = op
                if op == OP_CHUNK and top:
                    self.chunk(buf, body, end, end_is_cut=True)
                raise _Cut
            if top and self.resync and op == OP_CHUNK:
                self.chunk_resync(buf, body, body + length)
            else:
                self.record(op, buf, body, body + length, top=top)
            pos = body + length
            if top:
                self.scan.good_bytes = pos
                if op == OP_FOOTER:
                    self.scan.complete = True
                    return pos
        return pos

    def resync_top(self, buf, pos: int, end: int) -> int:
        """``resync``: a broken record at ``pos`` (top level): the offset of the next sound chunk
        (:func:`_sound_chunk`), or ``end`` when there is none within :data:`RESYNC_MAX_BYTES`."""
        limit = min(end, pos + RESYNC_MAX_BYTES)
        hay, q = bytes(buf[pos:limit]), 1
        while True:
            q = hay.find(bytes([OP_CHUNK]), q)
            if q < 0:
                self.scan.damaged.append(f'bytes {pos}..{end}: broken, no sound chunk after them')
                return end
            if _sound_chunk(buf, pos + q, end):
                self.scan.damaged.append(f'bytes {pos}..{pos + q}: broken records passed over')
                return pos + q
            q += 1

    def chunk_resync(self, buf, pos: int, end: int) -> None:
        """``resync``: a chunk record's content, its messages read one by one; past a broken one the next
        sound message (:func:`_sound_message`, followed by another sound one or the chunk's end) is looked for,
        and the message just before the damage is dropped too. A compressed chunk is read whole or not at all."""
        t0, t1, size, crc = _CHUNK.unpack_from(buf, pos)
        comp, p = _string(buf, pos + _CHUNK.size, end)
        n, = _U64.unpack_from(buf, p)
        p += 8
        if comp or crc:
            try:
                self.chunk(buf, pos, end, end_is_cut=False)
            except BagError as exc:
                self.scan.damaged.append(f'chunk at byte {pos - 9}: {exc}')
            return
        msgs, channels, q, stop = self.scan.messages, self.scan.channels, p, p + n
        last_end = -1   # where the last message kept ends
        while q < stop:
            nxt = _sound_message(buf, q, stop, channels, (t0, t1))
            if nxt:
                self.record(OP_MESSAGE, buf, q + 9, nxt, top=False)
                q = last_end = nxt
                continue
            if buf[q] in (OP_SCHEMA, OP_CHANNEL) and q + 9 <= stop:
                length, = _U64.unpack_from(buf, q + 1)
                if q + 9 + length <= stop:
                    try:
                        self.record(buf[q], buf, q + 9, q + 9 + length, top=False)
                        q += 9 + length
                        continue
                    except (BagError, _Cut, struct.error, IndexError, ValueError):
                        pass
            if last_end == q:
                msgs.pop()   # the message just before the damage: its tail may be damaged too
            hay, r = bytes(buf[q:stop]), 1
            while True:
                r = hay.find(bytes([OP_MESSAGE]), r)
                if r < 0:
                    r = stop
                    break
                e = _sound_message(buf, q + r, stop, channels, (t0, t1))
                if e and (e == stop or _sound_message(buf, e, stop, channels, (t0, t1))):
                    r += q
                    break
                r += 1
            self.scan.damaged.append(f'chunk at byte {pos - 9}: bytes {q}..{r} broken, passed over')
            q = r


    def chunk(self, buf, pos: int, end: int, *, end_is_cut: bool) -> None:
        """A chunk record's content; with ``end_is_cut`` the chunk was cut at ``end`` (uncompressed
        chunks only: the complete records before the cut are kept)."""
        if pos + _CHUNK.size > end:
            raise _Cut
        _start, _stop, size, crc = _CHUNK.unpack_from(buf, pos)
        comp, p = _string(buf, pos + _CHUNK.size, end)
        if p + 8 > end:
            raise _Cut
        n, = _U64.unpack_from(buf, p)
        p += 8
        if end_is_cut or p + n > end:
            if comp:
                raise _Cut     # a cut compressed chunk: nothing in it can be decoded
            try:
                self.records(buf, p, min(end, p + n), top=False)
            except _Cut:
                pass
            return
        if comp or crc:
            from rosbags.rosbag2.storage_mcap import decompress
            try:
                data = decompress(bytes(buf[p:p + n]), comp, size, crc)
            except Exception as exc:  # noqa: BLE001 - unknown compression, checksum or size mismatch
                raise BagError(f'chunk at offset {pos - 9} unreadable ({exc})') from None
            inner = memoryview(data)
            try:
                self.records(inner, 0, len(inner), top=False)
            except _Cut:
                raise BagError(f'chunk at offset {pos - 9} holds an incomplete record') from None
        else:
            try:
                self.records(buf, p, p + n, top=False)
            except _Cut:
                raise BagError(f'chunk at offset {pos - 9} holds an incomplete record') from None


def scan_mcap(path, *, resync: bool = False) -> McapScan:
    """Read an MCAP file record by record from the start; stop at the first incomplete or corrupt one
    (with ``resync``: pass over a broken record to the next sound one, listed in ``damaged``).

    Raises
    ------
    BagError
        The file cannot be read, is not MCAP, or not of the ``ros2`` profile.
    """
    import mmap
    path = Path(path)
    sc = _Scanner(path, resync)
    try:
        with open(path, 'rb') as f:
            size = os.fstat(f.fileno()).st_size
            sc.scan.size = size
            if size < len(MAGIC):
                raise BagError(f'{path}: empty or cut before the MCAP magic ({size} bytes): no message recorded')
            with mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as mm:
                buf = memoryview(mm)
                try:
                    if bytes(buf[:len(MAGIC)]) != MAGIC:
                        raise BagError(f'{path}: not an MCAP file (bad magic)')
                    _scan_body(sc, buf, size)
                finally:
                    buf.release()
    except OSError as exc:
        raise BagError(f'{path}: cannot read ({exc.strerror or exc})') from None
    return sc.scan


def _scan_body(sc: _Scanner, buf, size: int) -> None:
    s = sc.scan
    pos = len(MAGIC)
    s.good_bytes = pos
    if size >= pos + 9 and buf[pos] == OP_HEADER:
        length, = _U64.unpack_from(buf, pos + 1)
        if pos + 9 + length <= size:
            try:
                profile, _ = _string(buf, pos + 9, pos + 9 + length)
            except _Cut:
                profile = ''
            if profile != 'ros2':
                raise BagError(f'{s.path}: MCAP profile {profile!r}, not a ros2 bag')
    try:
        sc.records(buf, pos, size, top=True)
        if not s.complete:
            s.stop = f'no footer after byte {s.good_bytes}'
    except _Cut:
        what = ('a chunk' if sc.cut_op == OP_CHUNK
                else 'a record' if sc.cut_op is not None else 'a record header')
        s.stop = f'file cut at byte {size} inside {what} starting at byte {s.good_bytes}'
    except BagError as exc:
        s.stop = f'corrupt at byte {s.good_bytes}: {exc}'
    except (struct.error, IndexError, ValueError) as exc:
        s.stop = f'corrupt at byte {s.good_bytes} ({type(exc).__name__}: {exc})'


def has_footer(path) -> bool:
    """True when the MCAP file ends with a footer record and the closing magic (a finished file)."""
    try:
        with open(path, 'rb') as f:
            f.seek(0, 2)
            if f.tell() < len(MAGIC) * 2 + FOOTER_LEN - 8:
                return False
            f.seek(-FOOTER_LEN, 2)
            tail = f.read(FOOTER_LEN)
    except OSError:
        return False
    return tail[-8:] == MAGIC and tail[0] == OP_FOOTER and tail[1:9] == _U64.pack(20)
