"""Recovering a cut-short MCAP bag: every complete message, read sequentially (issue 10).

A recorder killed with SIGKILL, a full disk or a file cut short leaves an MCAP
without its summary and footer and, usually, without ``metadata.yaml``; rosbags
refuses such a file. :func:`scan_mcap` reads the records one after the other
from the start and stops at the first incomplete (or corrupt) one. Inside an
uncompressed chunk that was cut, the complete message records before the cut
are recovered too, so a scan recovers at least what a chunk-by-chunk
sequential reader (``mcap``'s ``StreamReader``) finds.

* :func:`needs_recovery` — the cheap check (no ``metadata.yaml``, or a data file
  without its footer) every reader makes first;
* :func:`recover` — the bag folder's recovered messages, topics and custom data
  (:class:`Recovery`, cached per file state, in memory: nothing is written);
* :func:`warn` — the one-line warning on stderr naming the bag and what was
  recovered (once per public read, see :func:`one_warning`);
* :func:`repair` — ``fgs repair``: rewrite the recovered messages as a complete
  bag (indexed MCAP + ``metadata.yaml``) that plain rosbags reads.

sqlite3 bags are not recovered (a corrupt one stays a clear error). ROS-free.
"""
from __future__ import annotations

import contextvars
import functools
import os
import shutil
import struct
import sys
from dataclasses import dataclass, field
from pathlib import Path

from .metadata import SCENARIO_KEY, SEED_KEY, TIME_MODE_KEY, BagError, bag_folder, parse_metadata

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
    """
    path: Path
    size: int
    channels: dict = field(default_factory=dict)
    messages: list = field(default_factory=list)
    rosbag2_metadata: str | None = None
    good_bytes: int = 0
    complete: bool = False
    stop: str = ''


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


class _Scanner:
    def __init__(self, path: Path):
        self.scan = McapScan(path, 0)
        self.schemas: dict[int, tuple[str, str, str]] = {}
        self.cut_op = None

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
            if body + length > end:
                if top:
                    self.cut_op = op
                if op == OP_CHUNK and top:
                    self.chunk(buf, body, end, end_is_cut=True)
                raise _Cut
            self.record(op, buf, body, body + length, top=top)
            pos = body + length
            if top:
                self.scan.good_bytes = pos
                if op == OP_FOOTER:
                    self.scan.complete = True
                    return pos
        return pos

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


def scan_mcap(path) -> McapScan:
    """Read an MCAP file record by record from the start; stop at the first incomplete or corrupt one.

    Raises
    ------
    BagError
        The file cannot be read, is not MCAP, or not of the ``ros2`` profile.
    """
    import mmap
    path = Path(path)
    sc = _Scanner(path)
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


# ---------------------------------------------------------------- a bag folder

@dataclass
class Recovery:
    """The recovered contents of a bag folder (in memory).

    Attributes
    ----------
    folder : Path
    files : list of Path
        The MCAP files read, in order.
    channels : list of Channel
        Every channel seen (their counts in ``counts``).
    messages : list of (int, str, bytes)
        ``(log time [ns], topic, raw CDR)`` in storage order.
    custom : dict[str, str]
        ``metadata.yaml``'s custom data, else the MCAP's own metadata record's, else rebuilt from
        the recorded ``/fgs/scenario`` (scenario YAML, seed, time mode).
    listed : int or None
        Messages ``metadata.yaml`` lists (None without a readable one).
    listed_topics : dict[str, tuple[str, int, str]]
        ``{topic: (type, count, type hash)}`` from ``metadata.yaml`` (empty without one).
    reason : str
        Why the bag needed recovering.
    stops : list of str
        Per file, where its scan stopped ('' for a complete file).
    """
    folder: Path
    files: list
    channels: list
    messages: list
    custom: dict
    listed: int | None
    listed_topics: dict
    reason: str
    stops: list

    @property
    def total(self) -> int:
        return len(self.messages)

    @property
    def counts(self) -> dict[str, int]:
        """``{topic: messages recovered}`` (every channel's topic, even with none)."""
        out = {c.topic: 0 for c in self.channels}
        for topic in self.listed_topics:
            out.setdefault(topic, 0)
        for _t, topic, _raw in self.messages:
            out[topic] += 1
        return out

    @property
    def start_ns(self) -> int:
        return min((m[0] for m in self.messages), default=0)

    @property
    def end_ns(self) -> int:
        return max((m[0] for m in self.messages), default=0)

    @property
    def span_s(self) -> float:
        """[s] log-time span of the recovered messages."""
        return (self.end_ns - self.start_ns) * 1e-9 if self.messages else 0.0

    @property
    def short_of_metadata(self) -> bool:
        """The metadata lists more messages than were recovered."""
        return self.listed is not None and self.listed > self.total

    def describe(self) -> str:
        """One line: what was recovered and why."""
        n_topics = sum(1 for v in self.counts.values() if v)
        s = (f'{self.folder}: {self.reason}: recovered {self.total} complete messages on {n_topics} topics, '
             f'{self.span_s:.3f} s of log time')
        if self.short_of_metadata:
            s += f' (metadata.yaml lists {self.listed})'
        stops = [x for x in self.stops if x]
        if stops:
            s += f'; {stops[-1]}'
        return s

    def table(self) -> list[str]:
        """Per-topic lines: messages recovered (and listed), first and last log time [s]."""
        first: dict[str, int] = {}
        last: dict[str, int] = {}
        for t, topic, _raw in self.messages:
            first.setdefault(topic, t)
            last[topic] = t
        t0 = self.start_ns
        out = []
        for topic, n in self.counts.items():
            listed = self.listed_topics.get(topic, (None, None))[1]
            span = (f'{(first[topic] - t0) * 1e-9:9.3f} .. {(last[topic] - t0) * 1e-9:9.3f} s'
                    if topic in first else '')
            out.append(f'  {topic:<28} {n:>8}' + (f' of {listed:<8}' if listed is not None else '') + f'  {span}')
        return out


def _folder_state(folder: Path, files) -> tuple:
    def st(p):
        try:
            s = p.stat()
            return (str(p), s.st_size, s.st_mtime_ns)
        except OSError:
            return (str(p), None, None)
    return (str(folder.resolve()),) + tuple(st(p) for p in files) + (st(folder / 'metadata.yaml'),)


_CACHE: dict = {}


def _metadata_doc(folder: Path):
    """``rosbag2_bagfile_information`` of ``metadata.yaml`` (None when absent); BagError when unreadable."""
    p = folder / 'metadata.yaml'
    if not p.is_file():
        return None
    parse_metadata(folder)       # the one parser's errors
    import yaml
    return yaml.safe_load(p.read_text())['rosbag2_bagfile_information']


def data_files(folder: Path, info=None) -> list[Path]:
    """The bag's MCAP files: those ``metadata.yaml`` lists, else every ``*.mcap`` in the folder."""
    if info is not None:
        return [folder / Path(str(x)).name for x in (info.get('relative_file_paths') or [])
                if str(x).endswith('.mcap')]
    return sorted(p for p in folder.glob('*.mcap') if p.is_file())


def needs_recovery(folder) -> str | None:
    """Why the bag at ``folder`` must be recovered before reading, or None (read it with rosbags).

    ``'metadata.yaml missing'`` (MCAP files only), or ``'<file> has no summary or footer (cut short)'``
    for an MCAP bag whose data file is not finished. A sqlite3 bag is never recovered.

    Raises
    ------
    BagError
        ``metadata.yaml`` exists but is unreadable.
    """
    folder = Path(folder)
    info = _metadata_doc(folder)
    if info is None:
        return 'metadata.yaml missing' if data_files(folder) else None
    if str(info.get('storage_identifier', '')) != 'mcap':
        return None
    for f in data_files(folder, info):
        if f.is_file() and not has_footer(f):
            return f'{f.name} has no summary or footer (cut short)'
    return None


def _custom_from(rosbag2_metadata: str | None, messages) -> dict[str, str]:
    import yaml
    from .. import topics as T
    if rosbag2_metadata:
        try:
            cd = (yaml.safe_load(rosbag2_metadata) or {}).get('custom_data') or {}
            return {str(k): str(v) for k, v in cd.items()}
        except Exception:  # noqa: BLE001 - fall back to the scenario topic
            pass
    for _t, topic, raw in messages:
        if topic != T.SCENARIO:
            continue
        try:
            from .typestore import typestore
            text = typestore().deserialize_cdr(raw, T.MSG_TYPES[T.SCENARIO]).data
            sc = (yaml.safe_load(text) or {}).get('scenario') or {}
        except Exception:  # noqa: BLE001 - not a scenario document: no custom data
            return {}
        out = {SCENARIO_KEY: text}
        if sc.get('seed') is not None:
            out[SEED_KEY] = str(sc['seed'])
        if sc.get('time_mode'):
            out[TIME_MODE_KEY] = str(sc['time_mode'])
        return out
    return {}


def recover(folder, *, reason: str | None = None) -> Recovery:
    """Every complete message of the MCAP bag at ``folder``, read sequentially (cached per file state).

    Raises
    ------
    BagError
        No MCAP file, unreadable ``metadata.yaml``, a sqlite3 bag, or a data file that is not
        ros2 MCAP.
    """
    folder = Path(folder)
    info = _metadata_doc(folder)
    if info is not None and str(info.get('storage_identifier', '')) != 'mcap':
        raise BagError(f'{folder}: {info.get("storage_identifier")} storage: only MCAP bags can be recovered')
    files = data_files(folder, info)
    if not files:
        raise BagError(f'{folder}: metadata.yaml missing and no .mcap file: nothing to recover')
    key = _folder_state(folder, files)
    if key in _CACHE:
        return _CACHE[key]
    missing = [f.name for f in files if not f.is_file()]
    if missing:
        raise BagError(f'{folder}: data file(s) missing: {", ".join(missing)}')
    scans = [scan_mcap(f) for f in files]
    channels, messages = [], []
    for s in scans:
        channels.extend(s.channels.values())
        cmap = {cid: c.topic for cid, c in s.channels.items()}
        messages.extend((t, cmap[cid], raw) for t, cid, raw in s.messages)
    listed, listed_topics, custom = None, {}, None
    if info is not None:
        listed = int(info.get('message_count') or 0)
        for x in info.get('topics_with_message_count') or []:
            tm = x.get('topic_metadata') or {}
            listed_topics[str(tm.get('name'))] = (str(tm.get('type', '')), int(x.get('message_count') or 0),
                                                  str(tm.get('type_description_hash') or ''))
        custom = {str(k): str(v) for k, v in (info.get('custom_data') or {}).items()}
    if not custom:
        custom = _custom_from(next((s.rosbag2_metadata for s in scans if s.rosbag2_metadata), None), messages)
    rec = Recovery(folder, files, channels, messages, custom, listed, listed_topics,
                   reason or needs_recovery(folder) or 'read sequentially', [s.stop for s in scans])
    if not messages:
        raise BagError(f'{folder}: {rec.reason}: no complete message to recover'
                       + ''.join(f' ({x})' for x in rec.stops if x))
    _CACHE.clear()          # one bag at a time: recovered messages can be large
    _CACHE[key] = rec
    return rec


# ---------------------------------------------------------------- the warning

_warned: contextvars.ContextVar = contextvars.ContextVar('fgs_bag_recovery_warned', default=None)


def warn(rec: Recovery) -> None:
    """``fgs: warning: <bag>: ... recovered ...`` on stderr (once per :func:`one_warning` call)."""
    seen = _warned.get()
    if seen is not None:
        if str(rec.folder) in seen:
            return
        seen.add(str(rec.folder))
    print(f'fgs: warning: {rec.describe()}; read in memory, bag unchanged '
          f'(`fgs repair {rec.folder}` rewrites its index)', file=sys.stderr, flush=True)


def one_warning(fn):
    """Decorate a public reader: nested reads of the same bag inside it warn only once."""
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        if _warned.get() is not None:
            return fn(*args, **kwargs)
        token = _warned.set(set())
        try:
            return fn(*args, **kwargs)
        finally:
            _warned.reset(token)
    return wrapper


# ---------------------------------------------------------------- fgs repair

@dataclass
class RepairResult:
    """What :func:`repair` did: ``action`` is ``'repaired'``, ``'nothing to repair'`` or ``'sqlite3'``;
    ``recovery`` the recovered contents (None when nothing was done); ``backup`` the damaged
    original kept beside the new file (None if not kept)."""
    folder: Path
    action: str
    recovery: Recovery | None = None
    backup: list = field(default_factory=list)
    message: str = ''


def _rihs01(msgtype: str, msgdef: str, encoding: str, listed: str) -> str:
    try:
        from .typestore import with_definitions
        fmt = 'idl' if encoding.endswith('idl') else 'msg'
        return with_definitions([(msgtype, msgdef, fmt)]).hash_rihs01(msgtype)
    except Exception:  # noqa: BLE001 - an unknown definition: keep the listed hash, else a placeholder
        return listed or 'RIHS01_' + '0' * 64


def _check_sqlite(folder: Path) -> RepairResult:
    from rosbags.rosbag2 import Reader
    try:
        with Reader(folder) as r:
            n = sum(1 for _ in r.messages())
            listed = r.message_count
    except Exception as exc:  # noqa: BLE001 - rosbags' errors on a broken sqlite3 file
        raise BagError(f'{folder}: sqlite3 bag is corrupt ({type(exc).__name__}: {exc}); fgs repair recovers '
                       'MCAP bags only') from None
    if n < listed:
        raise BagError(f'{folder}: sqlite3 bag is corrupt: metadata lists {listed} messages, {n} readable; '
                       'fgs repair recovers MCAP bags only')
    return RepairResult(folder, 'sqlite3', message=f'{folder}: sqlite3 bag, {n} messages readable: nothing to repair')


def _healthy(folder: Path) -> bool:
    """Every message the metadata lists reads with plain rosbags."""
    from rosbags.rosbag2 import Reader
    try:
        with Reader(folder) as r:
            return sum(1 for _ in r.messages()) == r.message_count
    except Exception:  # noqa: BLE001 - any rosbags error: not healthy
        return False


def repair(path, *, keep_backup: bool = True) -> RepairResult:
    """``fgs repair``: rewrite a cut-short MCAP bag as a complete one, with a new ``metadata.yaml``.

    Every complete message is recovered (:func:`recover`) and written to a new, indexed MCAP
    with rosbags' writer (same topics, types, definitions, QoS, log times, bytes and custom
    data) in a temporary folder beside the bag; only then is the damaged file moved aside
    (``<name>.damaged``, or removed when not ``keep_backup``) and the new file and
    ``metadata.yaml`` renamed into place. A failure (a full disk) leaves the bag as it was.

    Raises
    ------
    BagError
        Not a bag, nothing recoverable, a corrupt sqlite3 bag, or the rewrite failed.
    """
    from .files import fsync_dir
    folder = bag_folder(path)
    info = None
    try:
        info = _metadata_doc(folder)
    except BagError:
        info = None            # garbage metadata.yaml: rebuilt from the data file
    if info is not None and str(info.get('storage_identifier', '')) == 'sqlite3':
        return _check_sqlite(folder)
    if info is not None and not needs_recovery(folder) and _healthy(folder):
        return RepairResult(folder, 'nothing to repair', message=f'{folder}: complete and indexed: nothing to repair')
    if info is None and (folder / 'metadata.yaml').is_file():
        reason = 'metadata.yaml unreadable'
        garbage = folder / 'metadata.yaml'
        moved = folder / 'metadata.yaml.damaged'
        os.replace(garbage, moved)       # recover() then reads the data files on their own
        try:
            rec = recover(folder, reason=reason)
        except BaseException:
            os.replace(moved, garbage)
            raise
    else:
        rec = recover(folder, reason=needs_recovery(folder) or 'index does not match the data')
        moved = None
    tmp_root = folder / f'.repair-{os.getpid()}'
    new = tmp_root / folder.name
    try:
        _rewrite(rec, new, {t: v[2] for t, v in rec.listed_topics.items()})
        new_file = new / f'{folder.name}.mcap'
        backups = []
        for f in rec.files:
            if f.exists():
                b = f.with_name(f.name + '.damaged')
                os.replace(f, b)
                backups.append(b)
        os.replace(new_file, folder / new_file.name)
        os.replace(new / 'metadata.yaml', folder / 'metadata.yaml')
        fsync_dir(folder)
    except OSError as exc:
        if moved is not None and not (folder / 'metadata.yaml').exists():
            os.replace(moved, folder / 'metadata.yaml')
        raise BagError(f'{folder}: repair failed, bag left as it was ({exc.strerror or exc})') from None
    finally:
        shutil.rmtree(tmp_root, ignore_errors=True)
    if not keep_backup:
        for b in backups + ([moved] if moved is not None else []):
            b.unlink(missing_ok=True)
        backups = []
    elif moved is not None:
        backups.append(moved)
    _CACHE.clear()
    return RepairResult(folder, 'repaired', rec, backups)


def _rewrite(rec: Recovery, new: Path, hashes: dict) -> None:
    """Write ``rec`` as a finished rosbag2 folder ``new`` (rosbags' writer, MCAP, version 9)."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.rosbag2.metadata import parse_qos
    new.parent.mkdir(parents=True, exist_ok=True)
    w = Writer(new, version=9, storage_plugin=StoragePlugin.MCAP)
    for k, v in rec.custom.items():
        w.set_custom_data(k, v)
    w.open()
    try:
        conns = {}
        for c in rec.channels:
            if c.topic in conns:
                continue
            try:
                qos = parse_qos(c.metadata.get('offered_qos_profiles', ''))
            except Exception:  # noqa: BLE001 - unparseable QoS text: none recorded
                qos = []
            conns[c.topic] = w.add_connection(
                c.topic, c.msgtype, msgdef=c.msgdef, rihs01=_rihs01(c.msgtype, c.msgdef, c.encoding,
                                                                     hashes.get(c.topic, '')),
                serialization_format=c.message_encoding or 'cdr', offered_qos_profiles=qos)
        for t, topic, raw in rec.messages:
            w.write(conns[topic], t, raw)
        w.close()
    except BaseException:
        w.abort()
        raise
