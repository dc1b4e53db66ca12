"""fgs_nodes.bag.read: the validated whole bag (both storages, log-time order), truncated / corrupt
bags refused, replay's topic selection and remaps (tables of good and bad options), the recorded
scenario from the metadata or the topic, and read_bag on a bag without any FGS topic."""
import numpy as np
import pytest

from bag_samples import plain_bag, sample
from fgs_nodes import bag as B
from fgs_nodes import topics as T

pytestmark = pytest.mark.background   # CPU only: make test runs it at idle CPU priority all along

A, C = '/test/a', '/test/c'
STRING = 'std_msgs/msg/String'
T0 = 1_700_000_000 * 10**9
DT_NS = 10_000_000   # 10 ms between messages


def _string(i):
    return B.typestore().types[STRING](data=str(i))


@pytest.fixture(params=['mcap', 'sqlite3'])
def two_topics(request, tmp_path):
    """20 messages alternating /test/a, /test/c, written out of log-time order (odd ones first)."""
    order = list(range(1, 20, 2)) + list(range(0, 20, 2))
    msgs = [(A if i % 2 == 0 else C, STRING, T0 + i * DT_NS, _string(i)) for i in order]
    return plain_bag(tmp_path / 'bag', msgs, storage=request.param), request.param


def test_open_bag_validated_and_time_ordered(two_topics):
    path, storage = two_topics
    bag = B.open_bag(path)
    assert bag.storage == storage and bag.path == path and bag.custom_data == {}
    assert [t for t, _, _ in bag.messages] == [T0 + i * DT_NS for i in range(20)]
    assert [tp for _, tp, _ in bag.messages] == [A, C] * 10
    assert (bag.start_ns, bag.end_ns) == (T0, T0 + 19 * DT_NS)
    assert {t: (i.msgtype, i.count) for t, i in bag.topics.items()} == {A: (STRING, 10), C: (STRING, 10)}
    dec = B.decoder(bag)
    assert [dec.deserialize_cdr(r, STRING).data for _, _, r in bag.messages] == [str(i) for i in range(20)]
    # the data file names the same bag
    data_file = next(p for p in path.iterdir() if p.suffix in ('.mcap', '.db3'))
    assert B.open_bag(data_file).path == path


@pytest.mark.parametrize('keep_fraction, all_kept', [(0.5, False), (0.9, True)])
def test_truncated_mcap_is_refused_for_replay_and_recovered_for_reading(tmp_path, keep_fraction, all_kept, capsys):
    """Metadata lists 300, the file was cut: the readers recover the complete prefix with a warning;
    replay (open_bag) refuses it unless every listed message was recovered (a cut in the index only,
    at 90 %) (issue 10; tests/bag/test_bag_recover.py has the rest)."""
    path = plain_bag(tmp_path / 'bag', [(A, STRING, T0 + i * DT_NS, _string(i)) for i in range(300)])
    f = next(path.glob('*.mcap'))
    data = f.read_bytes()
    f.write_bytes(data[:int(len(data) * keep_fraction)])
    got = B.raw_messages(path)[A]
    assert 0 < len(got) <= 300 and (len(got) == 300) == all_kept
    assert [t for t, _ in got] == [T0 + i * DT_NS for i in range(len(got))]
    assert 'fgs: warning:' in capsys.readouterr().err
    if all_kept:
        assert len(B.open_bag(path).messages) == 300
    else:
        with pytest.raises(B.BagError, match=r'truncated: metadata lists 300 messages, \d+ readable.*fgs repair'):
            B.open_bag(path)


def test_corrupt_sqlite3_is_refused(tmp_path):
    path = plain_bag(tmp_path / 'bag', [(A, STRING, T0 + i * DT_NS, _string(i)) for i in range(300)],
                     storage='sqlite3')
    f = next(path.glob('*.db3'))
    f.write_bytes(f.read_bytes()[:2048])
    with pytest.raises(B.BagError, match='truncated or corrupt|truncated'):
        B.open_bag(path)


def test_fewer_messages_than_the_metadata_lists(two_topics, monkeypatch, capsys):
    """rosbags reads fewer than the metadata lists: a sqlite3 bag is refused; a finished MCAP is read again
    past its broken records (here: none, so every message), and what stays missing is counted as unreadable."""
    path, storage = two_topics
    from rosbags.rosbag2 import Reader
    real = Reader.messages

    def short(self, *args, **kwargs):
        yield from list(real(self, *args, **kwargs))[:-1]
    monkeypatch.setattr(Reader, 'messages', short)
    if storage == 'sqlite3':
        for read in (B.open_bag, B.raw_messages, B.read_messages):
            with pytest.raises(B.BagError, match='truncated: metadata lists 20 messages, 19 readable'):
                read(path)
        with pytest.raises(B.BagError, match='metadata lists 10 messages, 9 readable'):   # a topic subset
            list(B.messages(path, topics=[A]))
        return
    assert len(B.open_bag(path).messages) == 20 and sum(map(len, B.raw_messages(path).values())) == 20
    damage = {}
    assert len(list(B.messages(path, topics=[A], damage=damage))) == 10 and not B.damage_counts(damage)
    meta = path / 'metadata.yaml'   # the metadata lists one more of a topic than the file holds
    text = meta.read_text()
    meta.write_text(text.replace('message_count: 20', 'message_count: 21').replace('message_count: 10', 'message_count: 11', 1))
    damaged = B.open_bag(path).damaged
    assert list(damaged.values()) == [{'unreadable': 1}]
    assert f'damaged bag: 1 messages skipped (1 unreadable: {next(iter(damaged))} 1)' in capsys.readouterr().err


# select(topics, exclude, start_offset_s) -> expected (log time index, topic) of the selection
SELECT_OK = [
    ((None, None, 0.0), [(i, A if i % 2 == 0 else C) for i in range(20)]),
    (([A], None, 0.0), [(i, A) for i in range(0, 20, 2)]),
    ((None, [A], 0.0), [(i, C) for i in range(1, 20, 2)]),
    (([A, C], [C], 0.0), [(i, A) for i in range(0, 20, 2)]),
    ((None, None, 0.095), [(i, A if i % 2 == 0 else C) for i in range(10, 20)]),
    (([C], None, 0.19), [(19, C)]),
]


@pytest.mark.parametrize('args, expected', SELECT_OK)
def test_select(two_topics, args, expected):
    bag = B.open_bag(two_topics[0])
    sel = B.select(bag, **dict(zip(('topics', 'exclude', 'start_offset_s'), args)))
    assert [((t - T0) // DT_NS, tp) for t, tp, _ in sel] == expected


SELECT_BAD = [
    (dict(topics=['/nope']), r"--topics: topic /nope is not in .*\(topics: /test/a, /test/c\)"),
    (dict(exclude=['/nope']), r'--exclude: topic /nope is not in'),
    (dict(start_offset_s=-1.0), r'--start-offset: expected >= 0'),
    (dict(start_offset_s=5.0), r"--start-offset 5.0 s is beyond the bag's length \(0.190 s\)"),
]


@pytest.mark.parametrize('kwargs, match', SELECT_BAD)
def test_select_errors(two_topics, kwargs, match):
    with pytest.raises(B.BagError, match=match):
        B.select(B.open_bag(two_topics[0]), **kwargs)


@pytest.mark.parametrize('items, expected', [
    ([], {}), (None, {}), (['/a:=/b'], {'/a': '/b'}), (['/a:=/b', '/c:=/d:=e'], {'/a': '/b', '/c': '/d:=e'})])
def test_parse_remaps(items, expected):
    assert B.parse_remaps(items) == expected


@pytest.mark.parametrize('item', ['/a', '/a:=', ':=/b', '/a=/b', ''])
def test_parse_remaps_errors(item):
    with pytest.raises(B.BagError, match='expected old:=new'):
        B.parse_remaps([item])


def test_missing_and_not_a_bag(tmp_path):
    with pytest.raises(B.BagError, match='no such bag'):
        B.open_bag(tmp_path / 'nope')
    (tmp_path / 'empty').mkdir()
    with pytest.raises(B.BagError, match='metadata.yaml missing'):
        B.read_bag(tmp_path / 'empty')


def test_a_topic_with_two_types_is_refused(tmp_path):
    ts = B.typestore()
    clock = 'rosgraph_msgs/msg/Clock'
    from rosbags.rosbag2 import StoragePlugin, Writer
    with Writer(tmp_path / 'bag', version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c1 = w.add_connection(A, STRING, typestore=ts)
        c2 = w.add_connection(A, clock, typestore=ts)
        w.write(c1, T0, ts.serialize_cdr(_string(0), STRING))
        w.write(c2, T0 + 1, ts.serialize_cdr(sample(ts, clock), clock))
    with pytest.raises(B.BagError, match=r'topic /test/a recorded with two types \(std_msgs/msg/String, '
                                         r'rosgraph_msgs/msg/Clock\)'):
        B.open_bag(tmp_path / 'bag')


def test_bag_scenario_from_metadata_or_topic(tmp_path):
    from fgs_nodes.core.scenario import load_scenario
    from conftest import REPO_ROOT
    sc = load_scenario(f'{REPO_ROOT}/scenarios/superbit_single.yaml')
    other = load_scenario(f'{REPO_ROOT}/scenarios/superbit_multi.yaml')
    String = B.typestore().types[STRING]
    with B.BagWriter(tmp_path / 'meta', {T.SCENARIO: STRING}, scenario_yaml=sc.to_yaml()) as w:
        w.write_msg(T.SCENARIO, 0, String(data=other.to_yaml()))
    assert B.bag_scenario(tmp_path / 'meta').name == sc.name        # the metadata wins
    plain_bag(tmp_path / 'topic', [(T.SCENARIO, STRING, 0, String(data=other.to_yaml()))])
    assert B.bag_scenario(tmp_path / 'topic').name == other.name
    plain_bag(tmp_path / 'none', [(A, STRING, 0, _string(0))])
    with pytest.raises(B.BagError, match='no scenario recorded'):
        B.bag_scenario(tmp_path / 'none')


def test_read_bag_without_fgs_topics_is_empty_with_shapes(two_topics):
    d = B.read_bag(two_topics[0])
    assert d.topics == {A: 10, C: 10} and not d.has_scenario and d.cameras == {}
    shapes = {'attitude_rad': (0, 3), 'camera_truth_mm': (0, 0, 2), 'science_truth_mm': (0, 0, 2),
              'truth_fsm_rad': (0, 2), 'estimate_mm': (0, 2), 'weights': (0, 0), 'ages_s': (0, 0),
              'command_rad': (0, 2), 'integral_mm_s': (0, 2), 'fsm_rad': (0, 2), 'truth_step': (0,)}
    assert {k: getattr(d, k).shape for k in shapes} == shapes
    assert d.truth_step.dtype == np.int64 and d.estimate_valid.dtype == bool and d.estimate_mode is None


def test_topic_infos_are_read_once_and_again_when_the_bag_changes(tmp_path, monkeypatch):
    """topic_infos keeps what rosbags read of a finished bag (its YAML parse is slow): a second call opens no
    storage; a bag written anew in the same folder, or cut short after the first read, is read again."""
    import shutil
    from rosbags.rosbag2 import Reader
    from fgs_nodes.bag import read as R
    opened = []
    real_init = Reader.__init__

    def counting(self, *a, **k):
        opened.append(1)
        real_init(self, *a, **k)

    monkeypatch.setattr(Reader, '__init__', counting)
    path = plain_bag(tmp_path / 'bag', [(A, STRING, T0 + i * DT_NS, _string(i)) for i in range(30)])
    first = B.topic_infos(path)
    assert {t: i.count for t, i in first.items()} == {A: 30} and len(opened) == 1
    assert B.topic_infos(path) == first and B.topic_counts(path) == {A: 30} and len(opened) == 1
    shutil.rmtree(path)   # the same folder, another bag
    plain_bag(path, [(C, STRING, T0 + i * DT_NS, _string(i)) for i in range(12)])
    assert {t: i.count for t, i in B.topic_infos(path).items()} == {C: 12} and len(opened) == 2
    f = next(path.glob('*.mcap'))
    f.write_bytes(f.read_bytes()[:len(f.read_bytes()) // 2])   # cut short: recovered (warned), never kept
    assert R.needs_recovery(path) is not None
    B.topic_infos(path)
    B.topic_infos(path)
    assert len(R._INFOS) <= R._INFOS_MAX and not any(k[0] == str(path.resolve()) and k[1] == R._files_signature(path)
                                                     for k in R._INFOS)
