"""Recovering a cut-short MCAP bag: every complete message, read sequentially (:func:`~.mcap.scan_mcap`).

A recorder killed with SIGKILL, a full disk or a file cut short leaves an MCAP
without its summary and footer and, usually, without ``metadata.yaml``; rosbags
refuses such a file.

* :func:`needs_recovery` — the cheap check (no ``metadata.yaml``, or a data file
  without its footer) every reader makes first;
* :func:`recover` — the bag folder's recovered messages, topics and custom data
  (:class:`Recovery`, cached per file state, in memory: nothing is written);
* :func:`warn` — the one-line warning on stderr naming the bag and what was
  recovered (once per public read, see :func:`one_warning`).

Rewriting the recovered messages as a complete bag is :func:`fgs_nodes.bag.repair.repair`
(``fgs repair``). sqlite3 bags are not recovered (a corrupt one stays a clear error). ROS-free.
"""
from __future__ import annotations

import contextvars
import functools
import sys
from dataclasses import dataclass
from pathlib import Path

from .mcap import has_footer, scan_mcap
from .metadata import SCENARIO_KEY, SEED_KEY, TIME_MODE_KEY, BagError, metadata_info, parse_metadata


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
    damaged : list of str
        Read with ``resync`` (a damaged bag, :func:`~.mcap.scan_mcap`): where broken records were passed over.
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
    damaged: list = None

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
    info = metadata_info(folder)
    parse_metadata(folder, info)    # the one parser's errors
    return info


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


def recover(folder, *, reason: str | None = None, resync: bool = False) -> Recovery:
    """Every complete message of the MCAP bag at ``folder``, read sequentially (cached per file state);
    with ``resync`` (a finished bag damaged in the middle) past each broken record too (:func:`~.mcap.scan_mcap`).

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
    key = _folder_state(folder, files) + (resync,)
    if key in _CACHE:
        return _CACHE[key]
    missing = [f.name for f in files if not f.is_file()]
    if missing:
        raise BagError(f'{folder}: data file(s) missing: {", ".join(missing)}')
    scans = [scan_mcap(f, resync=resync) for f in files]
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
                   reason or needs_recovery(folder) or 'read sequentially', [s.stop for s in scans],
                   [d for s in scans for d in s.damaged])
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
