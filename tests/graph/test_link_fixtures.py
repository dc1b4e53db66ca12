"""The link fixtures of a graph split across hosts (issue 15): real DDS between two network
namespaces over UDP only (tests/helpers/netns.py), and a bridge between two ROS domains that adds
a one-way delay and drops messages, since this kernel has no ``tc netem``
(tests/helpers/link_bridge.py).

Traffic: tests/helpers/dds_pingpong.py (std_msgs/String ping-pong with CLOCK_MONOTONIC stamps, and
a numbered reliable burst). Every wait has a deadline and polls; every test leases its own
ROS_DOMAIN_ID (``ros_domain``, and ``other_domain`` for the bridge's second domain).

Tolerances, from what was measured on these 2 shared cores (load 1-6): the one-way latency through
the bridge at delay 0 (its floor: one more DDS hop and a Python callback) was 0.3-0.8 ms above the
direct one at p50; with a delay d > 0 the bridge counts d from the writer's source timestamp and
tracks its own wake-up lateness, so the added p50 was d - 0.17 ... d + 0.27 ms (d = 2 and 10 ms).
Asserted: added p50 within d +- 1 ms (d > 0), below 2 ms at d = 0; round trip within 2d +- 2 ms.
Drops are drawn from a seeded generator per route, so which messages a route drops is known exactly
(``link_bridge.expected_drops``); over a reliable path deeper than the burst nothing else is lost,
and the test asserts the exact set as well as "about 1 %". A route both ways relays each message
once (the bridge ignores its own publications coming back).

Senders start only when every subscriber they need is matched (volatile QoS): over the bridge,
"matched" in one domain says nothing about the other (the bridge's endpoints match at once).
"""
import json
import os
import sys

import numpy as np
import pytest

from conftest import HELPERS_DIR, allocate_domain_id, wait_for
from netns import netns_link, unavailable  # noqa: F401  (netns_link is a fixture)
import link_bridge

PINGPONG = os.path.join(HELPERS_DIR, 'dds_pingpong.py')
BRIDGE = os.path.join(HELPERS_DIR, 'link_bridge.py')
PREFIX = '/fgs_link'
# the burst's QoS (dds_pingpong.BURST_QOS): reliable and deeper than the burst, else a reader that falls
# behind loses the oldest samples (KEEP_LAST) and "reliable" is not lossless
BURST_QOS = {'reliability': 'reliable', 'durability': 'volatile', 'history': 'keep_last', 'depth': 5000}
ROUTES = [  # indices 0, 1, 2 (the drop generator of route i is route_rng(seed, i))
    {'topic': f'{PREFIX}/ping', 'type': 'std_msgs/msg/String', 'dir': 'a2b', 'qos': 'reliable'},
    {'topic': f'{PREFIX}/pong', 'type': 'std_msgs/msg/String', 'dir': 'b2a', 'qos': 'reliable'},
    {'topic': f'{PREFIX}/burst', 'type': 'std_msgs/msg/String', 'dir': 'a2b', 'qos': BURST_QOS},
]
BURST_ROUTE = 2


@pytest.fixture
def other_domain():
    lease = allocate_domain_id()
    try:
        yield lease.domain_id
    finally:
        lease.release()


def keyed(proc, key):
    """The JSON of the first ``KEY {json}`` stdout line of ``proc``, or None."""
    for line in proc.stdout_lines():
        if line.startswith(key + ' '):
            return json.loads(line[len(key) + 1:])
    return None


def await_key(proc, key, timeout_s, fail_keys=('MATCH_TIMEOUT', 'TIMEOUT')):
    def ready():
        for bad in fail_keys:
            if keyed(proc, bad) is not None:
                raise AssertionError(f'{proc.name}: {bad}\n{proc.describe()}')
        if proc.popen.poll() is not None and keyed(proc, key) is None:
            raise AssertionError(f'{proc.name} exited before {key}\n{proc.describe()}')
        return keyed(proc, key)
    try:
        return wait_for(ready, timeout_s, f'{proc.name}: {key}')
    except AssertionError as exc:
        raise AssertionError(f'{exc}\n{proc.describe()}') from None


def ping_pong(procs, env_ping, env_pong, n, *, pre_ping=(), pre_pong=(), name='', timeout_s=25.0, gap=0.002):
    """Run pong, then ping (n samples); return (RESULT, ping SHM, pong SHM, ping MATCHED)."""
    pong = procs.start([*pre_pong, sys.executable, PINGPONG, 'pong', '--prefix', PREFIX, '--timeout', timeout_s + 5],
                       env=env_pong, name=f'pong{name}')
    ping = procs.start([*pre_ping, sys.executable, PINGPONG, 'ping', '--prefix', PREFIX, '--n', n, '--gap', gap,
                        '--match-timeout', min(20.0, timeout_s), '--timeout', timeout_s],
                       env=env_ping, name=f'ping{name}')
    result = await_key(ping, 'RESULT', timeout_s + 5)
    shm_pong = await_key(pong, 'SHM', 5.0)
    return result, keyed(ping, 'SHM'), shm_pong, keyed(ping, 'MATCHED')


# ---------------------------------------------------------------- (a) two namespaces, UDP only

def test_a_message_crosses_the_veth_between_two_namespaces_over_udp_only(netns_link, ros_domain, procs):
    link = netns_link
    env = link.env(ros_domain)
    assert env['FASTDDS_BUILTIN_TRANSPORTS'] == 'UDPv4' and env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'
    before = {s: link.counters(s) for s in 'ab'}
    n = 100
    result, shm_ping, shm_pong, matched = ping_pong(procs, env, env, n, pre_ping=link.prefix('a'),
                                                    pre_pong=link.prefix('b'))
    after = {s: link.counters(s) for s in 'ab'}
    assert result['n'] == n and result['rtt_ms']['p50'] > 0
    # every ping went a -> b and every pong b -> a over the veth (plus discovery and acks)
    sent = {s: after[s]['tx_packets'] - before[s]['tx_packets'] for s in 'ab'}
    assert sent['a'] >= n and sent['b'] >= n, sent
    # and none of it over shared memory: neither process has a Fast DDS segment mapped
    assert shm_ping['segments'] == [] and shm_pong['segments'] == [], (shm_ping, shm_pong)
    print(f'cross-netns UDP: discovery {matched["discovery_s"]:.3f} s after the endpoints; one-way p50 '
          f'{result["fwd_ms"]["p50"]:.3f} ms p99 {result["fwd_ms"]["p99"]:.3f} ms; rtt p50 '
          f'{result["rtt_ms"]["p50"]:.3f} ms p99 {result["rtt_ms"]["p99"]:.3f} ms; veth packets {sent}')


def test_the_launchers_localhost_environment_does_not_cross(netns_link, ros_domain, procs):
    """Why netns.UDP_ONLY_ENV: fgs_nodes.graph.ros_env's default (LOCALHOST) keeps DDS on 127.0.0.1."""
    from fgs_nodes.graph import ros_env
    link = netns_link
    env = ros_env(ros_domain, extra={'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'})
    procs.start([*link.prefix('b'), sys.executable, PINGPONG, 'pong', '--prefix', PREFIX, '--timeout', 15],
                env=env, name='pong')
    ping = procs.start([*link.prefix('a'), sys.executable, PINGPONG, 'ping', '--prefix', PREFIX, '--n', 5,
                        '--match-timeout', 5, '--timeout', 15], env=env, name='ping')
    verdict = await_key(ping, 'MATCH_TIMEOUT', 20.0, fail_keys=('MATCHED',))
    assert verdict == {'pub_matched': False, 'sub_matched': False}


# ---------------------------------------------------------------- (b) the bridge: delay and loss

def start_bridge(procs, domain_a, domain_b, *, delay, drop=0.0, seed=0, env=None):
    """The bridge, in the launcher's environment (``ros_env``: LOCALHOST), like its peers."""
    from fgs_nodes.graph import ros_env
    env = env or ros_env(domain_a)
    br = procs.start([sys.executable, BRIDGE, '--domain-a', domain_a, '--domain-b', domain_b,
                      '--routes', json.dumps(ROUTES), '--delay', delay, '--drop', drop, '--seed', seed,
                      '--timeout', 60], env=env, name='link_bridge')
    await_key(br, 'BRIDGE_READY', 15.0, fail_keys=())
    return br


def bridge_done(br):
    import signal
    br.popen.send_signal(signal.SIGINT)
    return await_key(br, 'BRIDGE_DONE', 10.0, fail_keys=())


@pytest.mark.realtime   # wall-clock latencies: run apart from the suite's parallel workers (make test)
@pytest.mark.parametrize('delay', [0.0, 0.002, 0.010])
def test_the_bridge_adds_the_requested_one_way_delay(ros_domain, other_domain, procs, delay):
    from fgs_nodes.graph import ros_env
    env_a, env_b = ros_env(ros_domain), ros_env(other_domain)
    direct, *_ = ping_pong(procs, env_a, env_a, 200, name='_direct')
    br = start_bridge(procs, ros_domain, other_domain, delay=delay)
    n = 300 if delay < 0.005 else 200
    bridged, *_ = ping_pong(procs, env_a, env_b, n, name='_bridged')
    stats = bridge_done(br)
    added = bridged['fwd_ms']['p50'] - direct['fwd_ms']['p50']
    added_rtt = bridged['rtt_ms']['p50'] - direct['rtt_ms']['p50']
    late = [r['late_ms'] for r in stats['routes'][:2]]
    print(f'delay {delay * 1e3:g} ms: one-way p50 direct {direct["fwd_ms"]["p50"]:.3f} ms, bridged '
          f'{bridged["fwd_ms"]["p50"]:.3f} ms (p99 {bridged["fwd_ms"]["p99"]:.3f}), added {added:.3f} ms; '
          f'round trip added {added_rtt:.3f} ms; bridge lateness p50 {[round(x["p50"], 3) for x in late]} ms, '
          f'lead {stats["lead_ms"]:.3f} ms')
    # nothing lost, nothing duplicated on the reliable routes
    ping_route, pong_route = stats['routes'][0], stats['routes'][1]
    assert ping_route['dropped'] == pong_route['dropped'] == 0
    assert ping_route['forwarded'] == ping_route['received'] >= n, ping_route
    if delay == 0.0:
        assert added < 2.0, f'bridge floor {added:.3f} ms'
    else:
        assert abs(added - delay * 1e3) <= 1.0, f'added {added:.3f} ms for a delay of {delay * 1e3:g} ms'
        assert abs(added_rtt - 2 * delay * 1e3) <= 2.0, f'round trip added {added_rtt:.3f} ms'


def test_the_bridge_drops_the_requested_fraction_and_exactly_the_seeded_messages(ros_domain, other_domain, procs):
    from fgs_nodes.graph import ros_env
    n, drop, seed = 2000, 0.01, 15
    expected = np.flatnonzero(link_bridge.expected_drops(seed, BURST_ROUTE, n, drop)).tolist()
    br = start_bridge(procs, ros_domain, other_domain, delay=0.0, drop=drop, seed=seed)
    listener = procs.start([sys.executable, PINGPONG, 'listen', '--prefix', PREFIX, '--expect', n - len(expected),
                            '--total', n, '--idle', 2.0, '--timeout', 25], env=ros_env(other_domain), name='listen')
    await_key(listener, 'MATCHED', 15.0, fail_keys=())  # to the bridge's publisher in domain b
    burst = procs.start([sys.executable, PINGPONG, 'burst', '--prefix', PREFIX, '--n', n, '--gap', 0.001,
                         '--match-timeout', 15, '--timeout', 25], env=ros_env(ros_domain), name='burst')
    await_key(burst, 'BURST_DONE', 25.0, fail_keys=('MATCH_TIMEOUT',))
    got = await_key(listener, 'LISTEN_DONE', 10.0, fail_keys=())
    stats = bridge_done(br)['routes'][BURST_ROUTE]
    print(f'drop {drop}: sent {n}, bridge received {stats["received"]} dropped {stats["dropped"]}, '
          f'listener got {got["received"]} (expected drops {len(expected)}: {expected})')
    assert stats['received'] == n and stats['dropped'] == len(expected)
    assert got['received'] == n - len(expected)
    assert got['missing'] == expected
    assert 0.005 <= len(expected) / n <= 0.016


def test_a_route_both_ways_relays_each_message_once_and_never_loops(ros_domain, other_domain, procs):
    from fgs_nodes.graph import ros_env
    n = 300
    routes = [{'topic': f'{PREFIX}/burst', 'type': 'std_msgs/msg/String', 'dir': 'both', 'qos': BURST_QOS}]
    br = procs.start([sys.executable, BRIDGE, '--domain-a', ros_domain, '--domain-b', other_domain,
                      '--routes', json.dumps(routes), '--delay', 0.002, '--timeout', 60], env=ros_env(ros_domain),
                     name='link_bridge')
    await_key(br, 'BRIDGE_READY', 15.0, fail_keys=())
    listeners = {}
    for side, dom in (('a', ros_domain), ('b', other_domain)):
        listeners[side] = procs.start([sys.executable, PINGPONG, 'listen', '--prefix', PREFIX, '--total', n,
                                       '--idle', 1.5, '--timeout', 25], env=ros_env(dom), name=f'listen_{side}')
    for side in 'ab':  # each listener sees the bridge's publisher on its side
        await_key(listeners[side], 'MATCHED', 15.0, fail_keys=())
    # volatile: the burst starts once both its subscribers (listener a, the bridge) are matched
    burst = procs.start([sys.executable, PINGPONG, 'burst', '--prefix', PREFIX, '--n', n, '--gap', 0.002,
                         '--subs', 2, '--match-timeout', 15, '--timeout', 25], env=ros_env(ros_domain), name='burst')
    await_key(burst, 'BURST_DONE', 25.0, fail_keys=('MATCH_TIMEOUT',))
    got = {side: await_key(p, 'LISTEN_DONE', 10.0, fail_keys=()) for side, p in listeners.items()}
    a2b, b2a = bridge_done(br)['routes']
    print(f'both ways: a2b {a2b}, b2a {b2a}, listeners {got}')
    for side in 'ab':  # each message once on each side: no copy came back into a
        assert got[side]['received'] == n and got[side]['missing'] == [] and got[side]['duplicates'] == 0, got
    assert a2b['received'] == a2b['forwarded'] == n and a2b['echoes'] == 0
    assert b2a['received'] == b2a['forwarded'] == 0 and b2a['echoes'] == n


def test_a_stopped_bridge_first_forwards_what_still_waits_out_its_delay(ros_domain, other_domain, procs):
    from fgs_nodes.graph import ros_env
    n, delay = 20, 3.0
    br = procs.start([sys.executable, BRIDGE, '--domain-a', ros_domain, '--domain-b', other_domain,
                      '--routes', json.dumps(ROUTES), '--delay', delay, '--stats-every', 0.05, '--timeout', 60],
                     env=ros_env(ros_domain), name='link_bridge')
    await_key(br, 'BRIDGE_READY', 15.0, fail_keys=())
    listener = procs.start([sys.executable, PINGPONG, 'listen', '--prefix', PREFIX, '--expect', n, '--total', n,
                            '--idle', 1.0, '--timeout', 25], env=ros_env(other_domain), name='listen')
    await_key(listener, 'MATCHED', 15.0, fail_keys=())
    burst = procs.start([sys.executable, PINGPONG, 'burst', '--prefix', PREFIX, '--n', n, '--gap', 0.001,
                         '--match-timeout', 15, '--timeout', 25], env=ros_env(ros_domain), name='burst')
    await_key(burst, 'BURST_DONE', 25.0, fail_keys=('MATCH_TIMEOUT',))

    def all_queued():   # the latest counts: every message received, none forwarded yet (each waits 3 s)
        lines = [x for x in br.stdout_lines() if x.startswith('BRIDGE_STATS ')]
        r = json.loads(lines[-1].split(' ', 1)[1])['routes'][BURST_ROUTE] if lines else None
        return r if r is not None and r['received'] == n else None
    queued = wait_for(all_queued, 2.0, 'the bridge holding the whole burst')
    assert queued['forwarded'] == 0 and queued['pending'] == n, queued
    done = bridge_done(br)['routes'][BURST_ROUTE]   # SIGINT while every message still waits out its delay
    got = await_key(listener, 'LISTEN_DONE', 10.0, fail_keys=())
    assert done['received'] == done['forwarded'] == n and done['pending'] == 0, done
    assert got['received'] == n and got['missing'] == [], got


# ---------------------------------------------------------------- the namespace fixture itself

UDP_RECV = ('import socket, sys; s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM); s.bind((sys.argv[1], 45999)); '
            's.settimeout(5); print("bound", flush=True); print(s.recv(100).decode())')
UDP_SEND = ('import socket, sys; socket.socket(socket.AF_INET, socket.SOCK_DGRAM)'
            '.sendto(b"hello from a", (sys.argv[1], 45999))')


def test_the_namespace_pair_is_torn_down_whatever_happens(tmp_path):
    import subprocess
    import netns
    reason = unavailable()
    if reason:
        pytest.skip(reason)
    # a body that raises, with a process still running inside
    with pytest.raises(RuntimeError, match='boom'):
        with netns.netns_pair() as pair:
            names = dict(pair.ns)
            sleeper = subprocess.Popen(pair.cmd('a', 'sleep', '60'))
            wait_for(lambda: sleeper.pid in pair.pids('a'), 5.0, 'sleep inside namespace a')
            # plain UDP crosses the link (there is no ping(8) here)
            rx = subprocess.Popen(pair.cmd('b', sys.executable, '-c', UDP_RECV, pair.addr['b']),
                                  stdout=subprocess.PIPE, text=True)
            assert rx.stdout.readline().strip() == 'bound'
            pair.run('a', sys.executable, '-c', UDP_SEND, pair.addr['b'])
            assert rx.communicate(timeout=5)[0].strip() == 'hello from a'
            raise RuntimeError('boom')
    assert sleeper.wait(timeout=5) != 0  # stopped by the teardown
    assert not set(names.values()) & set(netns._namespaces())
    # a setup that fails half-way (an impossible MTU) leaves nothing either
    before = set(netns._namespaces())
    with pytest.raises(RuntimeError, match='mtu'):
        with netns.netns_pair(mtu=10):
            pass
    assert set(netns._namespaces()) == before
    # a creator killed by SIGKILL: the next pair removes its namespaces
    code = ('import sys, os, signal; sys.path.insert(0, %r); import netns\n'
            'with netns.netns_pair() as p:\n'
            '    print(p.ns["a"], p.ns["b"], flush=True); os.kill(os.getpid(), signal.SIGKILL)' % HELPERS_DIR)
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=30).stdout.split()
    assert len(out) == 2 and set(out) <= set(netns._namespaces())
    removed = netns.remove_stale()
    assert set(out) <= set(removed) and not set(out) & set(netns._namespaces())


def test_without_root_the_fixture_skips_with_the_reason(monkeypatch):
    import netns
    monkeypatch.setattr(netns.os, 'geteuid', lambda: 1000)
    assert netns.unavailable() == 'network namespaces need root (ip netns add)'
    with pytest.raises(pytest.skip.Exception, match='need root'):
        next(netns.netns_link_fixture())
    monkeypatch.setattr(netns.os, 'geteuid', lambda: 0)
    monkeypatch.setattr(netns.shutil, 'which', lambda name: None)
    assert 'missing' in netns.unavailable()
