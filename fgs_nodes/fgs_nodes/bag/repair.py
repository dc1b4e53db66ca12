"""``fgs repair``: rewrite a cut-short MCAP bag's recovered messages (:mod:`.recover`) as a complete bag.

The new bag (indexed MCAP + ``metadata.yaml``) is one that plain rosbags reads. ROS-free.
"""
from __future__ import annotations

import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path

from .metadata import BagError, bag_folder
from .recover import _CACHE, Recovery, _metadata_doc, needs_recovery, recover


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
