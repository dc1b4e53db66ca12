"""A graph split across hosts (issue 15): the "flight computer" runs the estimator and the FSM
controller, the "simulator" the rest (disturbance, plant, cameras, recorder, coordinator).

* Two network namespaces joined by a veth pair (tests/helpers/netns.py), the graph started with
  ``fgs run --split`` (``run_scenario(split=...)``), DDS over UDP only between them
  (``graph.run.SPLIT_ENV``): lockstep is bit-equal to the reference engine across the link, and
  realtime runs with its rates, σ̄_sci and centroid-to-command latency reported.
* This kernel has no ``tc netem``, so delay and loss are added by a bridge between two ROS domains
  (tests/helpers/link_bridge.py, a test fixture): the simulator on domain A, the flight computer on
  domain B (``--split 'estimator,fsm_controller@env ROS_DOMAIN_ID=B'``), the bridge relaying the
  link's topics with a one-way delay and a drop rate. Realtime at 2 ms added one-way delay, and at
  10 ms with 1 % loss on the data topics (0 ms: the two network namespaces above).

Figures are printed (``-s`` shows them) and bounded generously: the centroid-to-command latency
seen by the recorder (simulator side) includes the link twice (centroid out, command back).
"""
import json
import math
import os
import sys

import numpy as np
import pytest

from conftest import HELPERS_DIR, REPO_ROOT, allocate_domain_id, wait_for
from engine_compare import assert_bag_equals_engine
from netns import UDP_ONLY_ENV, netns_link  # noqa: F401  (netns_link is a fixture)
import link_bridge

from fgs_nodes import bag as B
from fgs_nodes import qos as Q
from fgs_nodes import topics as T
from fgs_nodes.core.engine import run
from fgs_nodes.evaluate import bagmetrics
from fgs_nodes.evaluate.timing import realtime_timing
from fgs_nodes.graph import ros_env
from fgs_nodes.graph.run import run_scenario

SCENARIO = f'{REPO_ROOT}/scenarios/superbit_multi.yaml'
FLIGHT = 'estimator,fsm_controller'
SIM = 'recorder,disturbance,optics_plant,fsc1,fsc2,lockstep_clock'
LOCKSTEP_S = 10.0
REALTIME_S = 6.0   # [s] 600 steps across the link: the 97 % and 3 % rate bounds, ~2000 data messages for the 1 % loss

def _split(link):
    return [f"{SIM}@{' '.join(link.prefix('a'))}", f"{FLIGHT}@{' '.join(link.prefix('b'))}"]


def _report(label, s):
    """σ̄_sci and the timing of a realtime run, printed and returned."""
    sc = B.bag_scenario(s.bag_path)
    gm = bagmetrics.evaluate(B.read_bag(s.bag_path), scenario=sc)[0]
    em = run(sc).metrics()
    t = realtime_timing(s.bag_path)
    c2c = t['centroid_to_command']
    print(f"\n{label}: sigma_sci {gm['sigma_sci_arcsec']:.4f} arcsec (engine {em['sigma_sci_arcsec']:.4f}); "
          f"centroid->command p50 {c2c['p50_ms']:.2f} ms p99 {c2c['p99_ms']:.2f} ms (n={c2c['n']}); "
          f"step lag p99 {t['step_lag']['p99_ms']:.2f} ms")
    return gm, em, t


def test_lockstep_split_across_two_hosts_equals_the_engine(tmp_path, ros_domain, netns_link):
    before = netns_link.counters('b')
    s = run_scenario(SCENARIO, out_dir=tmp_path / 'run', time_mode='lockstep', duration_s=LOCKSTEP_S,
                     domain_id=ros_domain, progress=False, timeout_s=180, split=_split(netns_link))
    assert s.ok, f'{s.message}\n{s.data.get("exit_status")}'
    assert_bag_equals_engine(s.bag_path, steps=int(LOCKSTEP_S * 100))
    after = netns_link.counters('b')
    # every estimate and FSM command crossed the veth (1000 of each at >= 100 bytes), and every centroid back
    assert after['tx_bytes'] - before['tx_bytes'] > 200_000 and after['rx_bytes'] - before['rx_bytes'] > 100_000


@pytest.mark.realtime
def test_realtime_split_across_two_hosts(tmp_path, ros_domain, netns_link):
    s = run_scenario(SCENARIO, out_dir=tmp_path / 'run', time_mode='realtime', duration_s=REALTIME_S,
                     domain_id=ros_domain, progress=False, timeout_s=180, split=_split(netns_link))
    assert s.ok, f'{s.message}\n{s.data.get("exit_status")}'
    gm, em, t = _report('two network namespaces, 0 ms added', s)
    # the flight side commands (nearly) every step from the start: once in CI its data started 2.5 s late under
    # load (616 of 800 commands), which the first-to-last rate had shown as a 111 Hz loop; and the loop runs at
    # 100 Hz: commands per second of receive time, from a straight-line fit of receive time against command
    # number over the middle 80 % of the run (a rate from two receive times alone moves by 3 % when the recorder
    # is 0.2 s late to one of them, as it can be with both cores busy) and over the whole run
    ns = np.array([x[0] for x in B.raw_messages(s.bag_path)[T.FSM_COMMAND]], np.int64)
    stamps = (ns - ns[0]) * 1e-9   # [s] from the first command's receive time
    n = len(stamps)
    assert n >= 0.97 * REALTIME_S * 100, f'{n} of {REALTIME_S * 100:.0f} steps commanded across the link'
    lo, hi = int(0.1 * n), int(0.9 * n)
    assert 1.0 / np.polyfit(np.arange(lo, hi), stamps[lo:hi], 1)[0] == pytest.approx(100.0, rel=0.03)
    assert 1.0 / np.polyfit(np.arange(n), stamps, 1)[0] == pytest.approx(100.0, rel=0.03)
    assert t['rates'][T.FSM_COMMAND]['count'] == n
    assert gm['sigma_sci_arcsec'] == pytest.approx(em['sigma_sci_arcsec'], rel=0.25)
    assert t['centroid_to_command']['p50_ms'] < 15.0


def _routes(cameras, drop):
    """The link's topics between the simulator (a) and the flight computer (b), with the realtime QoS.
    The bridge stands in for the flight side's endpoints the coordinator counts on domain A: a second
    /diagnostics publisher (estimator and controller) and the controller's estimate subscription."""
    def route(topic, typ, d, **kw):
        return {'topic': topic, 'type': typ, 'dir': d, 'qos': link_bridge.qos_dict(Q.qos_for(topic, 'realtime')), **kw}
    out = [route(T.centroid_topic(c), T.CENTROID_TYPE, 'a2b', drop=drop) for c in cameras]
    out += [route(T.CLOCK, T.MSG_TYPES[T.CLOCK], 'a2b', drop=0.0),
            route(T.LOCKSTEP_ACK, T.MSG_TYPES[T.LOCKSTEP_ACK], 'a2b', drop=0.0),
            route(T.ESTIMATE, T.MSG_TYPES[T.ESTIMATE], 'b2a', drop=drop, dst_subscribers=1),
            route(T.FSM_COMMAND, T.MSG_TYPES[T.FSM_COMMAND], 'b2a', drop=drop),
            route(T.FSM_STATE, T.MSG_TYPES[T.FSM_STATE], 'b2a', drop=drop),
            route(T.DIAGNOSTICS, T.MSG_TYPES[T.DIAGNOSTICS], 'b2a', drop=0.0, dst_publishers=2)]
    return out


@pytest.fixture
def flight_domain():
    lease = allocate_domain_id()
    try:
        yield lease.domain_id
    finally:
        lease.release()


@pytest.mark.realtime
# 2 ms without loss and 10 ms with 1 % loss (a lossless bridge at 10 ms drops nothing either: test_link_fixtures)
@pytest.mark.parametrize('delay_s,drop', [(0.002, 0.0), (0.010, 0.01)])
def test_realtime_split_over_a_delaying_lossy_link(tmp_path, procs, ros_domain, flight_domain, delay_s, drop):
    routes = _routes(['fsc1', 'fsc2'], drop)
    env = {**ros_env(ros_domain), **UDP_ONLY_ENV}
    bridge = procs.start([sys.executable, os.path.join(HELPERS_DIR, 'link_bridge.py'), '--domain-a', str(ros_domain),
                          '--domain-b', str(flight_domain), '--delay', str(delay_s), '--seed', '5',
                          '--routes', json.dumps(routes)], env=env, name='bridge')
    wait_for(lambda: any(x.startswith('BRIDGE_READY') for x in bridge.stdout_lines()) or bridge.popen.poll() is not None,
             30, 'the bridge to start\n' + procs.describe())
    assert bridge.popen.poll() is None, procs.describe()
    s = run_scenario(SCENARIO, out_dir=tmp_path / 'run', time_mode='realtime', duration_s=REALTIME_S,
                     domain_id=ros_domain, progress=False, timeout_s=180,
                     split=[f'{FLIGHT}@env ROS_DOMAIN_ID={flight_domain}'])
    bridge.popen.send_signal(2)
    wait_for(lambda: bridge.popen.poll() is not None, 20, 'the bridge to stop')
    done = next(json.loads(x.split(' ', 1)[1]) for x in bridge.stdout_lines() if x.startswith('BRIDGE_DONE'))
    assert s.ok, f'{s.message}\n{s.data.get("exit_status")}'
    gm, em, t = _report(f'bridge, {delay_s * 1e3:g} ms one-way, {drop * 100:g} % loss', s)
    dropped = sum(r['dropped'] for r in done['routes'])
    received = sum(r['received'] for r in done['routes'] if r['topic'] not in (T.CLOCK, T.DIAGNOSTICS, T.LOCKSTEP_ACK))
    print(f'  bridge: {received} data messages, {dropped} dropped')
    if drop:
        assert 0.3 * drop * received <= dropped <= 3 * drop * received
    else:
        assert dropped == 0
    c2c = t['centroid_to_command']
    # the link twice (centroid out, command back) plus the loop's own latency (p50 under 15 ms unsplit)
    assert 2 * delay_s * 1e3 - 1.0 <= c2c['p50_ms'] <= 2 * delay_s * 1e3 + 15.0
    assert math.isfinite(gm['sigma_sci_arcsec']) and gm['sigma_sci_arcsec'] < 3 * em['sigma_sci_arcsec']
    assert t['rates'][T.ATTITUDE]['rate_hz'] == pytest.approx(100.0, rel=0.03)
