"""Reading a bag: the one storage reader, and what is built on it (rosbags only; no rclpy).

Every read goes through :func:`messages` (and :func:`topic_infos`), which open the
storage in :func:`_records` — the one place a truncated bag is detected and
recovered (:mod:`.recover`, issue 10: every complete message of an MCAP cut
short, with a warning on stderr). On top of it:

* :func:`read_metadata`, :func:`custom_data` — the metadata, recovered too when ``metadata.yaml`` is missing;
* :func:`raw_messages`, :func:`read_messages`, :func:`topic_counts`, :func:`bag_scenario`;
* :func:`open_bag` — the whole bag, validated against the metadata's counts,
  with each topic's type, definition and recorded QoS (for replay), and
  :func:`select` / :func:`parse_remaps` for replay's options;
* :func:`decoder` — a typestore for a bag's types (its own definitions added in a
  separate store, the shared one untouched).

MCAP and sqlite3 storage. Errors are :class:`~fgs_nodes.bag.metadata.BagError`.
"""
from __future__ import annotations

import os
import sys
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

from ..core.timebase import NS_PER_S, ns_from_s
from .metadata import BagError, BagMetadata, bag_folder, parse_metadata, parse_scenario
from .recover import needs_recovery, one_warning, recover, warn
from .typestore import with_definitions

Message = tuple[int, str, bytes]   # (log time [ns], topic, raw CDR bytes)


def read_metadata(path) -> BagMetadata:
    """The metadata of the bag at ``path`` (folder or data file): its ``metadata.yaml`` parsed
    (:func:`~fgs_nodes.bag.metadata.parse_metadata`).

    Without ``metadata.yaml`` (an MCAP recording cut short) the metadata is that of the recovered
    messages (:func:`fgs_nodes.bag.recover.recover`, with its warning on stderr).

    Raises
    ------
    BagError
        Not a bag (see :func:`~fgs_nodes.bag.metadata.bag_folder`), or ``metadata.yaml`` is not rosbag2
        metadata.
    """
    folder = bag_folder(path)
    if not (folder / 'metadata.yaml').is_file():     # a cut-short MCAP recording: recovered in memory
        rec = recover(folder)
        warn(rec)
        return BagMetadata(folder, 'mcap', rec.total, dict(rec.custom))
    return parse_metadata(folder)


def custom_data(path) -> dict[str, str]:
    """The bag's custom metadata ``{key: value}`` (scenario YAML, seed, time mode)."""
    return dict(read_metadata(path).custom)


@dataclass(frozen=True)
class TopicInfo:
    """One topic of a bag.

    Attributes
    ----------
    topic, msgtype : str
        Topic name and type (``'pkg/msg/Name'``).
    msgdef, msgdef_format : str
        The bag's own definition text and its format (``'msg'``, ``'idl'``; ``''`` if none).
    count : int
        Messages the bag's index lists for the topic.
    qos : tuple of int, optional
        Recorded offered QoS ``(reliability, durability, depth)`` in rosbag2 codes
        (reliability 1 reliable, 2 best effort; durability 1 transient local, 2 volatile).
    """

    topic: str
    msgtype: str
    msgdef: str
    msgdef_format: str
    count: int
    qos: tuple | None = None


@dataclass
class BagContents:
    """A whole bag in memory, validated (:func:`open_bag`).

    Attributes
    ----------
    path : Path
        The rosbag2 folder.
    storage : str
        ``'mcap'`` or ``'sqlite3'``.
    topics : dict[str, TopicInfo]
    messages : list of (int, str, bytes)
        ``(log time [ns], topic, raw CDR)`` in log-time order (stable).
    custom_data : dict[str, str]
        The metadata's custom data (scenario YAML, seed, time mode).
    damaged : dict
        ``{topic: {reason: n}}``: a damaged bag's messages left out (:data:`DAMAGE_REASONS`); empty when none.
    """

    path: Path
    storage: str
    topics: dict[str, TopicInfo]
    messages: list[Message]
    custom_data: dict[str, str] = field(default_factory=dict)
    damaged: dict = field(default_factory=dict)

    @property
    def start_ns(self) -> int:
        """Log time of the first message [ns] (0 when empty)."""
        return self.messages[0][0] if self.messages else 0

    @property
    def end_ns(self) -> int:
        """Log time of the last message [ns] (0 when empty)."""
        return self.messages[-1][0] if self.messages else 0


def _qos_of(conn) -> tuple | None:
    """(reliability, durability, depth) of the first recorded offered QoS profile, or None."""
    ext = getattr(conn, 'ext', None)
    profs = getattr(ext, 'offered_qos_profiles', None) if ext is not None else None
    if not profs:
        return None
    if isinstance(profs, str):
        import yaml
        try:
            profs = yaml.safe_load(profs)
        except yaml.YAMLError:
            return None
    q = profs[0] if isinstance(profs, (list, tuple)) and profs else None
    if q is None:
        return None

    def get(name, default):
        v = q.get(name, default) if isinstance(q, dict) else getattr(q, name, default)
        v = getattr(v, 'value', v)
        try:
            return int(v)
        except (TypeError, ValueError):
            return {'reliable': 1, 'best_effort': 2, 'transient_local': 1, 'volatile': 2}.get(str(v).lower(), default)
    return (get('reliability', 1), get('durability', 2), get('depth', 10))


def _merge_connections(connections) -> dict[str, TopicInfo]:
    """Connections merged per topic (counts summed); a topic recorded with two types is an error."""
    out: dict[str, TopicInfo] = {}
    for c in connections:
        md = c.msgdef
        text = getattr(md, 'data', md if isinstance(md, str) else '') or ''
        fmt = getattr(getattr(md, 'format', None), 'name', '') if md is not None else ''
        prev = out.get(c.topic)
        if prev is not None and prev.msgtype != c.msgtype:
            raise BagError(f'topic {c.topic} recorded with two types ({prev.msgtype}, {c.msgtype})')
        out[c.topic] = TopicInfo(c.topic, c.msgtype, text, fmt.lower(),
                                 (prev.count if prev else 0) + int(c.msgcount or 0), _qos_of(c))
    return out


def _recovered_infos(rec) -> dict[str, TopicInfo]:
    """``{topic: TopicInfo}`` of a :class:`~fgs_nodes.bag.recover.Recovery` (counts: messages recovered)."""
    from types import SimpleNamespace
    counts = rec.counts
    out: dict[str, TopicInfo] = {}
    for c in rec.channels:
        prev = out.get(c.topic)
        if prev is not None:
            if prev.msgtype != c.msgtype:
                raise BagError(f'{rec.folder}: topic {c.topic} recorded with two types ({prev.msgtype}, {c.msgtype})')
            continue
        qos = None
        text = c.metadata.get('offered_qos_profiles')
        if text:
            try:
                from rosbags.rosbag2.metadata import parse_qos
                qos = _qos_of(SimpleNamespace(ext=SimpleNamespace(offered_qos_profiles=parse_qos(text))))
            except Exception:  # noqa: BLE001 - unparseable QoS text: none recorded
                qos = None
        fmt = {'ros2msg': 'msg', 'ros2idl': 'idl', 'omgidl': 'idl'}.get(c.encoding, '')
        out[c.topic] = TopicInfo(c.topic, c.msgtype, c.msgdef, fmt, counts.get(c.topic, 0), qos)
    for topic, (msgtype, _n, _h) in rec.listed_topics.items():
        out.setdefault(topic, TopicInfo(topic, msgtype, '', '', 0))
    return out


def _records(folder: Path, topics: Iterable[str] | None = None, *, infos: dict | None = None,
             strict: bool = False, damage: dict | None = None) -> Iterator[Message]:
    """Every message of the bag's storage, in storage order — the one reader of storage files.

    Fills ``infos`` (if given) with the topics before the first message.

    Recovery (issue 10): an MCAP bag without ``metadata.yaml``, or whose data file has no
    summary and footer (the recorder killed, a full disk, a file cut short), is read
    sequentially by :func:`fgs_nodes.bag.recover.recover`: every complete message, in memory,
    with a one-line warning on stderr naming the bag and what was recovered; the bag is not
    changed (``fgs repair`` rewrites it). With ``strict`` (replay's :func:`open_bag`, which must
    play complete data) a bag whose ``metadata.yaml`` lists more messages than were recovered
    stays an error. A finished MCAP (footer present) or a sqlite3 bag is read with rosbags; a
    storage error or fewer messages than the metadata lists is a ``BagError`` there, except for a
    finished MCAP, which is then read again past its broken records (:func:`_resynced`): the messages
    lost are counted per topic in ``damage`` (``{topic: {'unreadable': n}}``, if given) and what was
    damaged is said there too.
    """
    from . import recover as R
    reason = R.needs_recovery(folder)
    if reason is not None:
        rec = R.recover(folder, reason=reason)
        if strict and rec.short_of_metadata:
            raise BagError(f'{folder}: bag is truncated: metadata lists {rec.listed} messages, {rec.total} readable '
                           f'({reason}); `fgs repair {folder}` rewrites it with those {rec.total}')
        R.warn(rec)
        merged = _recovered_infos(rec)
        if infos is not None:
            infos.update(merged)
        wanted = None if topics is None else set(topics)
        for m in rec.messages:
            if wanted is None or m[1] in wanted:
                yield m
        return
    from rosbags.rosbag2 import Reader
    wanted = None if topics is None else set(topics)
    try:
        with Reader(folder) as r:
            merged = _merge_connections(r.connections)
            conns = [c for c in r.connections if wanted is None or c.topic in wanted]
            # read whole before yielding: a damaged bag found half-way is read again by resync, from the start
            got = [(int(t), conn.topic, bytes(raw)) for conn, t, raw in r.messages(connections=conns)] if conns else []
            expected = sum(int(c.msgcount or 0) for c in conns)
            if len(got) < expected:
                raise BagError(f'metadata lists {expected} messages, {len(got)} readable')
    except Exception as exc:  # rosbags raises various errors on truncated / corrupt storage files
        why = str(exc) if isinstance(exc, BagError) else f'{type(exc).__name__}: {exc}'
        rec = _resynced(folder, why)
        if rec is None:
            if isinstance(exc, BagError):
                raise BagError(f'{folder}: bag is truncated: {exc}') from None
            raise BagError(f'{folder}: bag is truncated or corrupt ({why})'
                           + ('; `fgs repair` rewrites an MCAP bag from its complete messages'
                              if any(folder.glob('*.mcap')) else '')) from None
        merged = _recovered_infos(rec)
        counts = rec.counts
        for topic, (_ty, listed, _h) in rec.listed_topics.items():
            lost = listed - counts.get(topic, 0)
            if lost > 0 and damage is not None and (wanted is None or topic in wanted):
                damage.setdefault(topic, {})['unreadable'] = lost
        if damage is not None:
            more = f' (+{len(rec.damaged) - 3} more)' if len(rec.damaged) > 3 else ''
            damage.setdefault(_WHERE, []).append('; '.join([why, *rec.damaged[:3]]) + more)
        got = [m for m in rec.messages if wanted is None or m[1] in wanted]
    if infos is not None:
        infos.update(merged)
    yield from got


_WHERE = ''   # the key of a damage dict under which _records says what was damaged (a list of lines)
DAMAGE_REASONS = ('unreadable', 'undecodable')   # a damaged bag's messages skipped: storage, CDR


def _resynced(folder: Path, why: str):
    """A finished MCAP bag that rosbags cannot read whole (bytes damaged in the middle): every sound message,
    read past the broken records (:func:`~fgs_nodes.bag.recover.recover` with ``resync``); None for a bag
    that is not so (sqlite3, a data file missing). ``BagError`` when nothing is readable."""
    from . import recover as R
    try:
        info = R._metadata_doc(folder)
    except BagError:
        return None
    if info is None or str(info.get('storage_identifier', '')) != 'mcap':
        return None
    files = R.data_files(folder, info)
    if not files or not all(f.is_file() for f in files):
        return None
    try:
        return R.recover(folder, reason=f'damaged ({why})', resync=True)
    except BagError as exc:
        raise BagError(f'{folder}: bag is damaged and nothing in it is readable ({why}): {exc}') from None


def damage_counts(damage: dict) -> dict[str, dict[str, int]]:
    """``{topic: {reason: n}}`` of a damage dict (:data:`DAMAGE_REASONS`), without its description."""
    return {t: dict(v) for t, v in sorted(damage.items()) if t != _WHERE and v}


def warn_damage(folder, damage: dict) -> None:
    """One line on stderr: a damaged bag's messages skipped, per topic and reason (once per :func:`~.recover.one_warning` call)."""
    counts = damage_counts(damage)
    if not counts:
        return
    from .recover import _warned
    seen = _warned.get()
    key = f'damage {folder}'
    if seen is not None:
        if key in seen:
            return
        seen.add(key)
    n = sum(sum(v.values()) for v in counts.values())
    per = ', '.join(f'{t} {sum(v.values())}' for t, v in counts.items())
    reasons = {r: sum(v.get(r, 0) for v in counts.values()) for r in DAMAGE_REASONS}
    what = ' and '.join(f'{n_r} {r}' for r, n_r in reasons.items() if n_r)
    where = '; '.join(damage.get(_WHERE, []))
    print(f'fgs: warning: {folder}: damaged bag: {n} messages skipped ({what}: {per})'
          + (f'; {where}' if where else '') + '; the rest is read (bag unchanged)', file=sys.stderr, flush=True)


def checked(ts, infos: dict, stream, damage: dict) -> Iterator[tuple[int, str, bytes, object]]:
    """``(log time, topic, raw, message)`` of each message of ``stream`` that decodes; one that does not (a
    damaged bag's) is counted as ``undecodable`` in ``damage[topic]`` and left out — the one decoding check."""
    for t, topic, raw in stream:
        try:
            m = ts.deserialize_cdr(raw, infos[topic].msgtype)
        except Exception:  # noqa: BLE001 - rosbags' SerdeError, struct / index / unicode errors on damaged bytes
            d = damage.setdefault(topic, {})
            d['undecodable'] = d.get('undecodable', 0) + 1
            continue
        yield t, topic, raw, m


def decoded(path, *, topics: Iterable[str] | None = None, damage: dict | None = None
            ) -> Iterator[tuple[int, str, object]]:
    """``(log time [ns], topic, deserialised message)`` of the bag, in storage order: a damaged bag's
    unreadable and undecodable messages left out, counted per topic in ``damage`` (``{topic: {reason: n}}``,
    :data:`DAMAGE_REASONS`) and said once on stderr (:func:`warn_damage`) when the iteration ends."""
    folder = bag_folder(path)
    damage = {} if damage is None else damage
    infos = topic_infos(folder)
    ts = decoder(infos)
    for t, topic, _raw, m in checked(ts, infos, _records(folder, topics, damage=damage), damage):
        yield t, topic, m
    warn_damage(folder, damage)


#: ``topic_infos`` of finished bags that rosbags read cleanly, by folder and its files' size, mtime and inode
#: (rosbags parses ``metadata.yaml`` and every topic's QoS with a pure-Python YAML reader: a tenth of a second
#: a bag, and a reading of a bag asks for its topics more than once)
_INFOS: dict[tuple, dict[str, TopicInfo]] = {}
_INFOS_MAX = 64


def _files_signature(folder: Path) -> tuple | None:
    """What changes when a bag folder's files do: ``(name, size, mtime_ns, inode)`` of each; None if unreadable."""
    try:
        return tuple(sorted((e.name, st.st_size, st.st_mtime_ns, st.st_ino)
                            for e in os.scandir(folder) if e.is_file() for st in (e.stat(),)))
    except OSError:
        return None


@one_warning
def topic_infos(path) -> dict[str, TopicInfo]:
    """``{topic: TopicInfo}`` of the bag at ``path`` (folder or data file), from its storage index."""
    folder = bag_folder(path)
    sig = _files_signature(folder)
    key = (str(folder.resolve()), sig)
    if sig is not None and key in _INFOS:
        return dict(_INFOS[key])
    clean = sig is not None and needs_recovery(folder) is None
    infos: dict[str, TopicInfo] = {}
    damage: dict = {}
    for _ in _records(folder, (), infos=infos, damage=damage):
        pass
    if clean and not damage and _files_signature(folder) == sig:   # read by rosbags, unchanged meanwhile
        if len(_INFOS) >= _INFOS_MAX:
            _INFOS.pop(next(iter(_INFOS)))
        _INFOS[key] = dict(infos)
    return infos


def messages(path, *, topics: Iterable[str] | None = None, damage: dict | None = None) -> Iterator[Message]:
    """Iterate ``(log time [ns], topic, raw CDR bytes)`` of the bag, in storage order.

    Parameters
    ----------
    path : path-like
        rosbag2 folder, or its ``.mcap`` / ``.db3`` file.
    topics : iterable of str, optional
        Only these topics (all when None).
    damage : dict, optional
        A damaged bag's unreadable messages, counted per topic (see :func:`_records`); use
        :func:`decoded` for messages that also decode.
    """
    yield from _records(bag_folder(path), topics, damage=damage)


@one_warning
def raw_messages(path) -> dict[str, list[tuple[int, bytes]]]:
    """``{topic: [(log time [ns], raw CDR bytes), ...]}`` in bag order (every topic, even empty); those of a
    damaged bag that do not decode left out (:func:`checked`)."""
    folder = bag_folder(path)
    infos: dict[str, TopicInfo] = {}
    damage: dict = {}
    out: dict[str, list] = {}
    stream = list(_records(folder, infos=infos, damage=damage))
    for t, topic, raw, _m in checked(decoder(infos), infos, stream, damage):
        out.setdefault(topic, []).append((t, raw))
    warn_damage(folder, damage)
    return {topic: out.get(topic, []) for topic in infos}


@one_warning
def read_messages(path) -> dict[str, list]:
    """``{topic: [deserialised rosbags message, ...]}`` in bag order (every topic, even empty; a damaged
    bag's unreadable messages left out, :func:`decoded`)."""
    infos = topic_infos(path)
    out: dict[str, list] = {t: [] for t in infos}
    for _t, topic, m in decoded(path):
        out[topic].append(m)
    return out


@one_warning
def topic_counts(path) -> dict[str, int]:
    """``{topic: message count}`` from the bag's storage index."""
    return {t: i.count for t, i in topic_infos(path).items()}


@one_warning
def bag_scenario(path):
    """The resolved :class:`~fgs_nodes.core.scenario.Scenario` of a recorded run.

    From the bag's custom metadata, else its first ``/fgs/scenario`` message.

    Raises
    ------
    BagError
        Neither holds a scenario.
    """
    from .. import topics as T
    meta = read_metadata(path)
    text = meta.scenario_yaml
    if not text:
        for _t, _topic, m in decoded(path, topics=[T.SCENARIO]):
            text = m.data
            break
    if not text:
        raise BagError(f'{meta.folder}: no scenario recorded (none in the custom data, no {T.SCENARIO} message)')
    return parse_scenario(text)


@one_warning
def open_bag(path) -> BagContents:
    """Read and validate a whole bag into memory.

    Parameters
    ----------
    path : path-like
        rosbag2 folder (MCAP or sqlite3), or its data file.

    Returns
    -------
    BagContents
        Messages in log-time order.

    Raises
    ------
    BagError
        Missing folder, a data file missing or corrupt, fewer messages than the metadata lists
        (a truncated bag: replay plays complete data only; ``fgs repair`` first), a topic
        recorded with two types, nothing readable. An MCAP recording cut short without ``metadata.yaml`` (the
        recorder killed) is recovered, with a warning; a finished one damaged in the middle is read past its
        broken records, and every message that does not decode is left out (:func:`checked`), with a warning
        (:func:`warn_damage`) and the counts in :attr:`BagContents.damaged`.
    """
    meta = read_metadata(path)
    infos: dict[str, TopicInfo] = {}
    damage: dict = {}
    stream = list(_records(meta.folder, infos=infos, strict=True, damage=damage))
    # every message must decode (a player would publish a damaged bag's broken bytes, HIL fail on them)
    stream = [(t, topic, raw) for t, topic, raw, _m in checked(decoder(infos), infos, stream, damage)]
    if damage and not stream:
        raise BagError(f'{meta.folder}: bag is damaged and no message in it decodes')
    warn_damage(meta.folder, damage)
    msgs = sorted(stream, key=lambda m: m[0])
    return BagContents(meta.folder, meta.storage, infos, msgs, dict(meta.custom), damage_counts(damage))


def decoder(bag):
    """A rosbags Typestore that decodes every topic of ``bag``.

    Parameters
    ----------
    bag : BagContents or dict[str, TopicInfo]

    Returns
    -------
    Typestore
        The shared one (Jazzy + fgs_msgs) when it knows every type; else a separate
        store with the bag's own definitions of the missing types added.

    Raises
    ------
    BagError
        The bag's definition of a missing type does not parse.
    """
    infos = bag.topics if isinstance(bag, BagContents) else bag
    try:
        return with_definitions((t.msgtype, t.msgdef, t.msgdef_format) for t in infos.values())
    except ValueError as exc:
        where = f'{bag.path}: ' if isinstance(bag, BagContents) else ''
        raise BagError(f'{where}{exc}') from None


def select(bag: BagContents, *, topics=None, exclude=None, start_offset_s: float = 0.0) -> list[Message]:
    """The messages to play: only ``topics`` (all if None), minus ``exclude``, from start + offset.

    Parameters
    ----------
    bag : BagContents
    topics, exclude : list of str, optional
        Topic names (``--topics``, ``--exclude``); each must be in the bag.
    start_offset_s : float
        [s] skip this long from the first message (``--start-offset``), >= 0.

    Raises
    ------
    BagError
        A named topic is not in the bag (the message lists those that are), a negative
        offset, or an offset beyond the bag's length.
    """
    for name, lst in (('--topics', topics), ('--exclude', exclude)):
        for t in lst or ():
            if t not in bag.topics:
                raise BagError(f'{name}: topic {t} is not in {bag.path} (topics: {", ".join(sorted(bag.topics))})')
    if start_offset_s < 0:
        raise BagError(f'--start-offset: expected >= 0, got {start_offset_s}')
    keep = set(topics) if topics else set(bag.topics)
    keep -= set(exclude or ())
    t_from = bag.start_ns + ns_from_s(start_offset_s)
    if bag.messages and start_offset_s > 0 and t_from > bag.end_ns:
        raise BagError(f'--start-offset {start_offset_s} s is beyond the bag\'s length '
                       f'({(bag.end_ns - bag.start_ns) / NS_PER_S:.3f} s)')
    return [m for m in bag.messages if m[1] in keep and m[0] >= t_from]


def parse_remaps(items) -> dict[str, str]:
    """``['/a:=/b', ...]`` -> ``{'/a': '/b'}``.

    Raises
    ------
    BagError
        An item is not ``old:=new`` with both sides non-empty.
    """
    out = {}
    for it in items or ():
        old, sep, new = it.partition(':=')
        if not sep or not old or not new:
            raise BagError(f'--remap {it!r}: expected old:=new')
        out[old] = new
    return out
