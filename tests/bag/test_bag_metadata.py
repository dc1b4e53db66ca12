"""fgs_nodes.bag.metadata: the one metadata.yaml parser (a table of documents -> storage, count,
custom data and the scenario / seed / time-mode keys), where a path names a bag, and the errors."""
import pytest
import yaml

from fgs_nodes import bag as B

pytestmark = pytest.mark.background   # CPU only: make test runs it at idle CPU priority all along


def _bag_dir(tmp_path, info, name='bag'):
    d = tmp_path / name
    d.mkdir()
    (d / 'metadata.yaml').write_text(yaml.safe_dump({'rosbag2_bagfile_information': info}))
    return d


# metadata document -> (storage, message_count, custom, scenario_yaml, seed, time_mode)
DOCS = [
    ({'storage_identifier': 'mcap', 'message_count': 12,
      'custom_data': {'fgs.scenario_yaml': 'scenario: {}\n', 'fgs.seed': '42', 'fgs.time_mode': 'lockstep'}},
     ('mcap', 12, {'fgs.scenario_yaml': 'scenario: {}\n', 'fgs.seed': '42', 'fgs.time_mode': 'lockstep'},
      'scenario: {}\n', 42, 'lockstep')),
    ({'storage_identifier': 'sqlite3', 'message_count': 0}, ('sqlite3', 0, {}, None, None, None)),
    ({'storage_identifier': 'mcap', 'custom_data': None}, ('mcap', 0, {}, None, None, None)),
    ({'storage_identifier': 'mcap', 'custom_data': {'fgs.seed': 7, 'other': 'x'}},   # unquoted YAML int
     ('mcap', 0, {'fgs.seed': '7', 'other': 'x'}, None, 7, None)),
    ({'storage_identifier': 'mcap', 'custom_data': {'fgs.time_mode': 'realtime', 'fgs.scenario_yaml': ''}},
     ('mcap', 0, {'fgs.time_mode': 'realtime', 'fgs.scenario_yaml': ''}, None, None, 'realtime')),
]


@pytest.mark.parametrize('info, expected', DOCS)
def test_metadata_fields(tmp_path, info, expected):
    m = B.read_metadata(_bag_dir(tmp_path, info))
    assert (m.storage, m.message_count, m.custom, m.scenario_yaml, m.seed, m.time_mode) == expected
    assert B.custom_data(m.folder) == expected[2]


@pytest.mark.parametrize('text, why', [
    ('rosbag2_bagfile_information: [\n', 'ParserError'),
    ('something_else: {}\n', 'KeyError'),
    ('', 'TypeError'),
])
def test_unreadable_metadata(tmp_path, text, why):
    (tmp_path / 'bag').mkdir()
    (tmp_path / 'bag' / 'metadata.yaml').write_text(text)
    with pytest.raises(B.BagError, match=f'metadata.yaml unreadable .*{why}'):
        B.read_metadata(tmp_path / 'bag')


def test_what_names_a_bag(tmp_path):
    d = _bag_dir(tmp_path, {'storage_identifier': 'mcap'})
    (d / 'bag_0.mcap').write_bytes(b'')
    (d / 'notes.txt').write_text('x')
    (tmp_path / 'plain').mkdir()
    (tmp_path / 'loose.mcap').write_bytes(b'')
    assert B.bag_folder(d) == d
    assert B.bag_folder(d / 'bag_0.mcap') == d
    for path, match in ((tmp_path / 'nope', 'no such bag'), (tmp_path / 'plain', 'metadata.yaml missing'),
                        (d / 'notes.txt', 'not a rosbag2 bag folder'),
                        (tmp_path / 'loose.mcap', 'not a rosbag2 bag folder')):
        with pytest.raises(B.BagError, match=match):
            B.bag_folder(path)


def test_a_written_bag_parses(tmp_path):
    with B.BagWriter(tmp_path / 'bag', {'/clock': 'rosgraph_msgs/msg/Clock'}, scenario_yaml='s: 1\n', seed=0,
                     time_mode='realtime'):
        pass
    m = B.read_metadata(tmp_path / 'bag')
    assert (m.storage, m.scenario_yaml, m.seed, m.time_mode) == ('mcap', 's: 1\n', 0, 'realtime')
    assert set(m.custom) == {B.SCENARIO_KEY, B.SEED_KEY, B.TIME_MODE_KEY}
