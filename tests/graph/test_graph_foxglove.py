"""fgs run --foxglove: a WebSocket client of the Foxglove protocol (its own advertise / subscribe messages) on a running
graph's bridge, and the layout docs/foxglove-layout.json checked against what the bridge advertises.

One realtime graph run (superbit_multi, RUN_S of wall clock) is shared by the module: the client subscribes to two
channels, the FSC2 centroids and the estimate, and receives them at the topics' rates, the bytes the bag holds."""
import json
import re
import socket
from pathlib import Path

import numpy as np
import pytest

from conftest import REPO_ROOT, allocate_domain_id
from foxglove_client import FoxgloveClient

from fgs_nodes import bag as B
from fgs_nodes import cdr
from fgs_nodes import topics as T
from fgs_nodes.bag.typestore import typestore
from fgs_nodes.graph import parse_foxglove
from fgs_nodes.graph.run import run_scenario

RUN_S = 6.0   # [s] wall clock: 600 estimates, ~110 FSC2 frames
SUBSCRIBED = (T.centroid_topic('fsc2'), T.ESTIMATE)
LAYOUT = Path(REPO_ROOT) / 'docs' / 'foxglove-layout.json'

pytestmark = [pytest.mark.realtime, pytest.mark.timeout(180)]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


@pytest.fixture(scope='module')
def live(tmp_path_factory):
    """The realtime run with the bridge, and the client that watched it (subscribed to :data:`SUBSCRIBED`)."""
    port = _free_port()
    client = FoxgloveClient(port, SUBSCRIBED, connect_timeout_s=90.0)
    client.start()
    lease = allocate_domain_id()
    try:
        s = run_scenario(f'{REPO_ROOT}/scenarios/superbit_multi.yaml', out_dir=tmp_path_factory.mktemp('fox') / 'run',
                         time_mode='realtime', duration_s=RUN_S, domain_id=lease.domain_id, progress=False,
                         foxglove=('127.0.0.1', port))
    finally:
        lease.release()
        client.close()
    assert s.ok, s.message
    assert client.error is None, client.error
    return s, client


def test_bridge_serves_the_topics_in_their_ros2_schemas_at_their_rates(live):
    s, client = live
    sc = B.bag_scenario(s.bag_path)
    assert client.server_info['op'] == 'serverInfo' and 'time' in client.server_info['capabilities']
    ts = typestore()
    assert set(client.channels) == set(T.viewed_topics(sc.cameras))
    # the first advertise holds every channel (they exist before the server listens: none is subscribed to before
    # the server knows it)
    assert sorted(client.advertises[0]) == sorted(T.viewed_topics(sc.cameras)), client.advertises
    for topic, ty in T.viewed_topics(sc.cameras).items():
        ch = client.channels[topic]
        assert (ch['encoding'], ch['schemaEncoding'], ch['schemaName']) == ('cdr', 'ros2msg', ty), topic
        assert ch['schema'] == ts.generate_msgdef(ty, ros_version=2)[0], topic   # the bag's own schema text
    raw = B.raw_messages(s.bag_path)
    rates = {T.ESTIMATE: 1.0 / sc.dt_s, T.centroid_topic('fsc2'): sc.nodes['fsc2']['rate_hz']}
    for topic in SUBSCRIBED:
        # best effort at niceness 5 (nodes.foxglove_bridge): a loaded machine may cost the viewer some messages
        got = client.messages[topic]
        assert len(got) >= 0.5 * len(raw[topic]), (topic, len(got), len(raw[topic]), {t: len(v) for t, v in client.messages.items()})
        log_s = np.array([t * 1e-9 for t, _, _ in got])
        assert list(log_s) == [B.stamp_ns(p) * 1e-9 for _, _, p in got]   # log time = the header stamp
        assert 1.0 / np.median(np.diff(log_s)) == pytest.approx(rates[topic], rel=0.15), topic
        recv_s = np.array([r for _, r, _ in got])   # live: they come as the run makes them, not at its end
        assert recv_s[-1] - recv_s[0] >= 0.7 * RUN_S and len(got) / (recv_s[-1] - recv_s[0]) >= 0.5 * rates[topic]
        bag_bytes = {bytes(b) for _, b in raw[topic]}
        assert all(p in bag_bytes for _, _, p in got), topic   # the very messages the bag holds
    assert not set(client.messages) - set(SUBSCRIBED)            # only what was subscribed to
    # the coordinator started time once the bridge was connected: the live view has the run from its start
    assert cdr.step_of(client.messages[T.ESTIMATE][0][2]) < 50
    times = np.asarray(client.times, float) * 1e-9
    assert len(times) > 10 and np.all(np.diff(times) >= 0)
    assert client.closed_by_server   # the bridge stops with the run


def _layout_topics(layout: dict) -> list[str]:
    paths = [p['value'] for c in layout['configById'].values() for p in c.get('paths', [])]
    paths += [c['topicToRender'] for c in layout['configById'].values() if 'topicToRender' in c]
    return paths


def test_layout_names_only_channels_and_fields_the_bridge_advertises(live):
    _, client = live
    layout = json.loads(LAYOUT.read_text())
    scripts = {}
    for node in layout['userNodes'].values():
        src = node['sourceCode']
        out = re.search(r'export const output = "([^"]+)"', src).group(1)
        ins = json.loads(re.search(r'export const inputs = (\[[^\]]*\])', src).group(1))
        assert out.startswith('/studio_script/') and ins and all(i in client.channels for i in ins), (out, ins)
        scripts[out] = src
    paths = _layout_topics(layout)
    assert len(paths) >= 10
    for path in paths:
        topic, _, field = path.partition('.')
        if topic in scripts:   # a user script's output: the field is one it returns
            assert re.search(rf'\b{re.escape(field)}:', scripts[topic]), path
            continue
        assert topic in client.channels, path
        if field:   # the first field of the path is one of the message's own (the schema's first block)
            own = client.channels[topic]['schema'].split('=' * 80)[0]
            names = {line.split()[1] for line in own.splitlines() if len(line.split()) >= 2 and '=' not in line}
            assert re.match(r'\w+', field).group(0) in names, path
    # every camera of the layout is a camera of the run, and every kind of signal is on screen
    assert {T.centroid_topic('fsc1'), T.centroid_topic('fsc2'), T.ESTIMATE, T.FSM_COMMAND, T.DIAGNOSTICS} <= \
        {p.partition('.')[0] for p in paths}


def test_parse_foxglove():
    assert parse_foxglove('8765') == ('127.0.0.1', 8765)
    assert parse_foxglove('0') == ('127.0.0.1', 0)
    assert parse_foxglove('0.0.0.0:9000') == ('0.0.0.0', 9000)
    assert parse_foxglove('[::1]:9000') == ('::1', 9000)
    for bad in ('', 'x', '70000', ':', 'host:', '-1'):
        with pytest.raises(ValueError, match=r'expected \[HOST:\]PORT'):
            parse_foxglove(bad)
