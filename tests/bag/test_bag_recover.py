"""fgs_nodes.bag.mcap, .recover, .repair and the flushing writer (issue 10).

* The truncation table: an engine-recorded bag cut at 10 / 50 / 90 % of its bytes, with and
  without metadata.yaml: every reader recovers at least what a sequential MCAP reader (``mcap``'s
  StreamReader) finds, monotonic in the cut, each topic a prefix of the complete bag's messages
  (log time + CDR bytes), with the warning; replay's open_bag refuses a cut bag whose metadata
  lists more, but plays a metadata-less one; ``fgs repair`` writes a bag plain rosbags reads.
* What a SIGKILL leaves of a ``BagWriter(flush_s=1)`` (the file's bytes at any moment): every
  message but at most ~1 s of each topic's, by log time and by wall time; without flush_s the
  bytes of a bag are rosbags' own (1 MiB chunks).
* A full disk (2 MiB tmpfs): the writer stops with the OSError and what it flushed is recoverable.
* Corrupt, empty, foreign and sqlite3 bags: clear errors.
"""
import hashlib
import shutil
import subprocess
from pathlib import Path

import pytest

from bag_samples import cut_bag, plain_bag
from conftest import REPO_ROOT
from fgs_nodes import bag as B
from fgs_nodes import topics as T

pytestmark = pytest.mark.background   # CPU only: make test runs it at idle CPU priority all along

CUTS = (0.1, 0.5, 0.9)
STRING = 'std_msgs/msg/String'


@pytest.fixture(scope='module')
def engine_bag(tmp_path_factory):
    from fgs_nodes.core.scenario import load_scenario
    sc = load_scenario(f'{REPO_ROOT}/scenarios/superbit_single.yaml', duration_s=60.0)
    _result, path = B.record(sc, tmp_path_factory.mktemp('eng') / 'bag')
    return path


def _stream_reader_count(f: Path) -> int:
    """Messages a sequential reader (mcap's StreamReader, chunk by chunk) gets before the cut stops it."""
    from mcap.records import Message
    from mcap.stream_reader import StreamReader
    n = 0
    with open(f, 'rb') as fh:
        try:
            for r in StreamReader(fh).records:
                n += isinstance(r, Message)
        except Exception:  # noqa: BLE001 - EndOfFile and friends at the cut
            pass
    return n


def _digest(msgs):
    h = hashlib.sha256()
    for t, raw in msgs:
        h.update(int(t).to_bytes(8, 'little'))
        h.update(raw)
    return h.hexdigest()


@pytest.mark.parametrize('metadata', [True, False], ids=['with-metadata', 'no-metadata'])
def test_truncation_table(engine_bag, tmp_path, capsys, metadata):
    full = B.raw_messages(engine_bag)
    listed = sum(len(v) for v in full.values())
    recovered = []
    for frac in CUTS:
        bag = cut_bag(engine_bag, tmp_path / f'cut{int(frac * 100)}', frac, metadata=metadata)
        capsys.readouterr()
        got = B.raw_messages(bag)
        err = capsys.readouterr().err
        assert err.count('fgs: warning:') == 1 and str(bag) in err and 'recovered' in err, err
        n = sum(len(v) for v in got.values())
        assert _stream_reader_count(next(bag.glob('*.mcap'))) <= n < listed, frac
        for topic, msgs in got.items():      # each topic: a prefix of the complete bag's messages
            assert _digest(msgs) == _digest(full[topic][:len(msgs)]), (frac, topic)
        assert B.topic_counts(bag) == {t: len(v) for t, v in got.items()}
        assert B.bag_scenario(bag).name == 'superbit_single'
        d = B.read_bag(bag)
        assert d.recovered and (d.truth_step == range(len(d.truth_step))).all()
        if metadata:   # replay plays complete data only
            with pytest.raises(B.BagError, match=f'metadata lists {listed} messages, {n} readable'):
                B.open_bag(bag)
        else:
            assert len(B.open_bag(bag).messages) == n
        recovered.append(n)
    assert recovered == sorted(recovered) and recovered[0] > 0
    print(f'truncation table ({"with" if metadata else "without"} metadata.yaml): cut {CUTS} -> recovered '
          f'{recovered} of {listed}; stream reader '
          f'{[_stream_reader_count(next((tmp_path / f"cut{int(c * 100)}").glob("*.mcap"))) for c in CUTS]}')


def test_repair_writes_a_bag_plain_rosbags_reads(engine_bag, tmp_path, capsys):
    from rosbags.rosbag2 import Reader
    full = B.raw_messages(engine_bag)
    bag = cut_bag(engine_bag, tmp_path / 'cut', 0.5, metadata=False)
    before = B.raw_messages(bag)
    res = B.repair(bag)
    assert res.action == 'repaired' and res.recovery.total == sum(len(v) for v in before.values())
    assert [p.name for p in res.backup] == ['bag.mcap.damaged']
    with Reader(bag) as r:                       # plain rosbags: metadata + indexed MCAP
        assert r.message_count == res.recovery.total == sum(1 for _ in r.messages())
    capsys.readouterr()
    after = B.raw_messages(bag)
    assert 'fgs: warning' not in capsys.readouterr().err
    assert {t: _digest(v) for t, v in after.items() if v} == {t: _digest(v) for t, v in before.items() if v}
    assert B.custom_data(bag)[B.SCENARIO_KEY] == B.custom_data(engine_bag)[B.SCENARIO_KEY]
    assert B.topic_infos(bag)[T.PLANT_TRUTH].msgdef == B.topic_infos(engine_bag)[T.PLANT_TRUTH].msgdef
    assert len(B.open_bag(bag).messages) == res.recovery.total      # replay accepts a repaired bag
    assert B.repair(bag).action == 'nothing to repair'
    assert len(full[T.PLANT_TRUTH]) > len(after[T.PLANT_TRUTH])


def test_repair_of_garbage_metadata_and_the_cli(engine_bag, tmp_path):
    import sys
    bag = tmp_path / 'g'
    shutil.copytree(engine_bag, bag)
    (bag / 'metadata.yaml').write_text('rosbag2_bagfile_information: [\n')
    with pytest.raises(B.BagError, match='metadata.yaml unreadable.*fgs repair'):
        B.read_bag(bag)
    r = subprocess.run([sys.executable, '-m', 'fgs_nodes.cli', 'repair', str(bag)], capture_output=True, text=True,
                       timeout=1700)
    assert r.returncode == 0, r.stderr
    assert 'metadata.yaml unreadable: recovered 31558 complete messages of' not in r.stdout
    assert '31558 complete messages' in r.stdout and '/fgs/plant/truth' in r.stdout and 'wrote' in r.stdout
    assert B.topic_counts(bag) == B.topic_counts(engine_bag)
    assert (bag / 'metadata.yaml.damaged').is_file()


def _flushing_writer(path, **kw):
    return B.BagWriter(path, {'/a': STRING, '/b': STRING}, scenario_yaml='scenario: {seed: 3}\n', seed=3,
                       time_mode='realtime', **kw)


def _as_killed(path: Path, dst: Path) -> Path:
    """The bag as a SIGKILL would leave it now: the file's bytes (flushed to the kernel), no metadata."""
    dst.mkdir()
    f = next(path.glob('*.mcap'))
    (dst / f.name).write_bytes(f.read_bytes())
    return dst


def _killed_counts(bag):
    try:
        return B.topic_counts(bag)
    except B.BagError as exc:       # killed before the first flush
        assert 'no complete message to recover' in str(exc)
        return {'/a': 0, '/b': 0}


def test_a_killed_flushing_writer_loses_at_most_one_second_of_log_time(tmp_path):
    String = B.typestore().types[STRING]
    w = _flushing_writer(tmp_path / 'bag', flush_s=1.0)
    # header on disk from the start (before: a realtime SIGKILL left a 0-byte file)
    assert (tmp_path / 'bag' / 'bag.mcap').stat().st_size > 0
    written = {'/a': 0, '/b': 0}
    worst = 0
    for k in range(1000):                       # 10 s of log time, /a at 100 Hz, /b at 20 Hz
        t = 1_700_000_000 * 10**9 + k * 10_000_000
        w.write_msg('/a', t, String(data=f'a{k}'))
        written['/a'] += 1
        if k % 5 == 0:
            w.write_msg('/b', t, String(data=f'b{k}'))
            written['/b'] += 1
        if k % 37 == 0 and k > 0:
            got = _killed_counts(_as_killed(tmp_path / 'bag', tmp_path / f'kill{k}'))
            lost_a, lost_b = written['/a'] - got['/a'], written['/b'] - got['/b']
            assert 0 <= lost_a <= 100 and 0 <= lost_b <= 20, (k, lost_a, lost_b)
            worst = max(worst, lost_a)
    w.close()
    assert w.flushes >= 9 and B.topic_counts(tmp_path / 'bag') == written
    assert worst > 50       # the bound is reached: chunks do hold up to ~1 s


def test_a_killed_flushing_writer_loses_at_most_one_second_of_wall_time(tmp_path, monkeypatch):
    """Messages all at one log time (no log-time progress): the wall-clock bound flushes, on a write
    and from ``flush_if_due`` (the recorder's steady timer) when no message comes."""
    import fgs_nodes.bag.write as W
    now = [1000.0]
    monkeypatch.setattr(W.time, 'monotonic', lambda: now[0])
    String = B.typestore().types[STRING]
    w = _flushing_writer(tmp_path / 'bag', flush_s=1.0)
    for k in range(50):
        w.write_msg('/a', 5, String(data=str(k)))
        now[0] += 0.1
    got = B.topic_counts(_as_killed(tmp_path / 'bag', tmp_path / 'kill1'))['/a']
    assert 50 - 10 <= got < 50
    assert not w.flush_if_due()
    now[0] += 1.0
    assert w.flush_if_due()
    assert B.topic_counts(_as_killed(tmp_path / 'bag', tmp_path / 'kill2'))['/a'] == 50
    w.close()


def test_without_flush_s_the_bytes_are_rosbags_own(tmp_path):
    """Engine-written bags (no flush_s) are byte-identical to a bare rosbags Writer's."""
    String = B.typestore().types[STRING]
    msgs = [('/a', STRING, 10**9 + k * 10**7, String(data='x' * (k % 50))) for k in range(3000)]
    plain_bag(tmp_path / 'plain' / 'bag', msgs)
    with B.BagWriter(tmp_path / 'ours' / 'bag', {'/a': STRING}) as w:
        for topic, _ty, t, m in msgs:
            w.write_msg(topic, t, m)
    plain, ours = (tmp_path / d / 'bag' / 'bag.mcap' for d in ('plain', 'ours'))
    assert plain.read_bytes() == ours.read_bytes()


@pytest.fixture
def tmpfs(tmp_path):
    d = tmp_path / 'tmpfs'
    d.mkdir()
    r = subprocess.run(['mount', '-t', 'tmpfs', '-o', 'size=2m', 'tmpfs', str(d)], capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f'cannot mount a tmpfs here: {r.stderr.strip()}')
    yield d
    subprocess.run(['umount', '-l', str(d)], capture_output=True)


def test_full_disk_stops_the_writer_and_leaves_a_recoverable_bag(tmpfs):
    String = B.typestore().types[STRING]
    w = _flushing_writer(tmpfs / 'bag', flush_s=1.0)
    n = 0
    with pytest.raises(OSError, match='No space left'):
        for k in range(10**6):
            w.write_msg('/a', 10**9 + k * 10**7, String(data='y' * 400))
            n += 1
    assert w.failed is not None and not w.is_open
    w.close()                               # nothing more is written
    got = B.topic_counts(tmpfs / 'bag')['/a']
    assert n - 100 <= got <= n and got > 1000


@pytest.mark.parametrize('content, match', [
    (b'', 'empty or cut before the MCAP magic'),
    (b'\x89MCAP0\r\n', 'no complete message to recover'),
    (b'PK\x03\x04' + b'\0' * 100, 'not an MCAP file'),
])
def test_unrecoverable_data_files_are_clear_errors(tmp_path, content, match):
    d = tmp_path / 'bag'
    d.mkdir()
    (d / 'bag.mcap').write_bytes(content)
    for read in (B.topic_counts, B.read_bag, B.open_bag, B.repair):
        with pytest.raises(B.BagError, match=match):
            read(d)


def test_foreign_mcap_without_metadata_and_sqlite3(tmp_path):
    String = B.typestore().types[STRING]
    msgs = [('/x', STRING, 10**9 + k, String(data=str(k))) for k in range(40)]
    f = plain_bag(tmp_path / 'foreign', msgs)
    (f / 'metadata.yaml').unlink()                      # complete MCAP, no metadata: read sequentially
    assert B.topic_counts(f) == {'/x': 40} and B.read_metadata(f).custom == {}
    s = plain_bag(tmp_path / 'sql', msgs, storage='sqlite3')
    assert B.repair(s).action == 'sqlite3'
    db = next(s.glob('*.db3'))
    db.write_bytes(db.read_bytes()[:2048])
    with pytest.raises(B.BagError, match='sqlite3 bag is corrupt'):
        B.repair(s)
    with pytest.raises(B.BagError, match='truncated or corrupt'):
        B.topic_counts(s)
