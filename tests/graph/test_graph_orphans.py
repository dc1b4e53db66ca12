"""No orphans, no mixing (issue 10): a killed launcher takes its nodes with it and keeps its domain
until the last of them is gone; a run refuses a domain another fgs run holds or that already
carries FGS traffic, naming the other run. (SIGTERM reported as SIGTERM: test_graph_processes.py.)"""
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from conftest import REPO_ROOT, pids_with, wait_for

from fgs_nodes import topics as T
from fgs_nodes.graph import (DomainBusy, GraphEvents, NodeProcess, await_domain_clear, claim_domain,
                             conflict_message, domain_holder, lease_domain, supervise)
from fgs_nodes.graph.domain import DOMAIN_MAX, DOMAIN_MIN

SINGLE = f'{REPO_ROOT}/scenarios/superbit_single.yaml'
MULTI = f'{REPO_ROOT}/scenarios/superbit_multi.yaml'


def _alive(pid):
    """Running (not a zombie awaiting its reaper)."""
    try:
        return Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[0] != 'Z'
    except OSError:
        return False


def _fgs_run(procs, env, scenario, run_dir, *extra, name='fgs_run'):
    return procs.start([sys.executable, '-m', 'fgs_nodes.cli', 'run', scenario, '--out', run_dir,
                        '--domain-id', env['ROS_DOMAIN_ID'], '--quiet', *extra], env=env, name=name)


def _wait_progress(procs, p, run_dir):
    log = run_dir / 'logs' / 'lockstep_clock.log'
    wait_for(lambda: (log.is_file() and 'PROGRESS' in log.read_text()) or p.popen.poll() is not None, 90,
             'the run to make progress')
    assert p.popen.poll() is None, 'fgs run ended early\n' + procs.describe()


# ---------------------------------------------------------------- the mechanisms, with sh scripts for nodes

@pytest.fixture
def lock_dir(tmp_path, monkeypatch):
    """A private lock folder: these tests claim and lease ids without touching the real ones."""
    d = tmp_path / 'locks'
    d.mkdir()
    monkeypatch.setenv('FGS_DOMAIN_LOCK_DIR', str(d))
    return d


def _node(tmp_path, name, body, **kw):
    return NodeProcess(name, ['/bin/sh', '-c', body], env=dict(os.environ), log_path=tmp_path / f'{name}.log', **kw)


def _said(tmp_path, name, word):
    f = tmp_path / f'{name}.log'
    return f.is_file() and word in f.read_text().split()


def test_claim_refuses_names_the_holder_and_shares(lock_dir):
    a = claim_domain(7, info={'command': 'fgs run', 'scenario': 'superbit_multi', 'run_dir': 'runs/a'})
    assert domain_holder(7)['scenario'] == 'superbit_multi' and domain_holder(8) is None
    with pytest.raises(DomainBusy) as e:
        claim_domain(7, info={'scenario': 'other'})
    assert str(e.value).startswith(f'domain 7 is in use by fgs run superbit_multi (pid {os.getpid()}, run folder '
                                   'runs/a): choose another --domain-id')
    assert e.value.holder['run_dir'] == 'runs/a'
    shared = claim_domain(7, shared=True)   # claimed exclusively: a sharer holds nothing, the traffic check decides
    assert shared.inherit_fds == ()
    a.release()
    assert domain_holder(7) is None
    s1, s2 = (claim_domain(7, shared=True, info={'scenario': s}) for s in ('s1', 's2'))
    assert s1.inherit_fds and s2.inherit_fds      # sharers claim beside each other ...
    with pytest.raises(DomainBusy):               # ... and keep exclusive runs out
        claim_domain(7)
    s1.release()
    s2.release()
    claim_domain(7).release()


def test_lease_domain_skips_claimed_ids(lock_dir):
    """A test's lease (or an automatic one) never lands on an id whose graph (or its orphans) is still there."""
    claims = [claim_domain(d) for d in range(DOMAIN_MIN, DOMAIN_MAX + 1) if d != 42]
    try:
        for _ in range(3):
            lease = lease_domain()
            assert lease.domain_id == 42
            lease.release()
        lease = lease_domain(claim={'scenario': 'x'})
        assert lease.domain_id == 42 and domain_holder(42)['scenario'] == 'x'
        with pytest.raises(RuntimeError, match='are leased'):
            lease_domain()
        lease.release()
    finally:
        for c in claims:
            c.release()


def test_node_outlives_the_thread_that_spawned_it(tmp_path, started):
    """PR_SET_PDEATHSIG fires when the forking *thread* exits: nodes are forked by the launcher's spawner
    thread, so a node spawned from a short-lived thread keeps running after that thread ends."""
    body = "trap 'echo TERM; exit 1' TERM; echo ready; sleep 0.5; echo alive; exec sleep 30"
    t = threading.Thread(target=lambda: started.append(_node(tmp_path, 'n', body)))
    t.start()
    t.join()
    wait_for(lambda: _said(tmp_path, 'n', 'alive') or started[0].poll() is not None, 10, 'the node to say alive')
    assert started[0].poll() is None and not _said(tmp_path, 'n', 'TERM'), (tmp_path / 'n.log').read_text()


LAUNCHER = """
import os, sys, time
from pathlib import Path
from fgs_nodes import graph as P
out = Path(sys.argv[1])
lease = P.claim_domain(7, info={'command': 'fgs run', 'scenario': 'toy', 'run_dir': str(out)})
bodies = {'polite': 'echo ready; exec sleep 60', 'deaf': "trap '' TERM INT; echo ready; while :; do sleep 0.1; done"}
nodes = [P.NodeProcess(n, ['/bin/sh', '-c', b], env=dict(os.environ), log_path=out / f'{n}.log',
                       inherit_fds=lease.inherit_fds) for n, b in bodies.items()]
print(' '.join(str(n.pid) for n in nodes), flush=True)
time.sleep(60)
"""


def test_killed_launcher_its_nodes_die_and_their_inherited_claim_holds_the_domain(tmp_path, lock_dir):
    """SIGKILL a launcher: a node that honours SIGTERM (its parent-death signal) exits at once; one that
    ignores it keeps the domain claimed (the inherited lock fd) until it is gone, and the refusal says so."""
    launcher = subprocess.Popen([sys.executable, '-c', LAUNCHER, str(tmp_path)], stdout=subprocess.PIPE, text=True)
    polite = deaf = -1
    try:
        polite, deaf = map(int, launcher.stdout.readline().split())
        wait_for(lambda: _said(tmp_path, 'polite', 'ready') and _said(tmp_path, 'deaf', 'ready'), 10, 'the nodes')
        launcher.kill()
        launcher.wait()
        wait_for(lambda: not _alive(polite), 5, 'the polite node to die with its launcher')
        assert _alive(deaf)
        with pytest.raises(DomainBusy, match=r'in use by fgs run toy \(pid \d+, run folder .*, its launcher has '
                                             r'exited; its nodes are still stopping\)'):
            claim_domain(7)
        assert lease_domain().domain_id != 7 or pytest.fail('leased a domain its orphans still hold')
    finally:
        launcher.kill()
        launcher.wait()
        for pid in (polite, deaf):
            if pid > 0 and _alive(pid):
                os.kill(pid, signal.SIGKILL)
    wait_for(lambda: not _alive(deaf), 5, 'the deaf node to be killed')
    # free once the last holder is gone (the deaf node's last `sleep 0.1` child holds the fd too)
    wait_for(lambda: _try_claim(7), 5, 'the domain to be free').release()


CONFLICT = 'GRAPH_CONFLICT {"scenario": "superbit_multi", "reason": "other publishers on /clock", "nodes": []}'


@pytest.mark.parametrize('clock_body,expect', [
    ("echo 'DOMAIN_CLEAR {\"probe_s\": 0.1}'; exec sleep 30", None),
    (f"echo '{CONFLICT}'; exit 4", 'conflict'),
    ('exit 2', 'failed'),
])
def test_await_domain_clear(tmp_path, started, clock_body, expect):
    events = GraphEvents()
    started.append(_node(tmp_path, 'lockstep_clock', clock_body, on_line=events.on_line))
    # the message names the domain's holder if it has one: an id outside the leased range (1..101), which no
    # test and no fgs run without --domain-id claims, so the message is the coordinator's alone
    out = await_domain_clear(started[0], events, timeout_s=10.0, domain_id=230)
    assert (out.status if out else None) == expect
    if expect == 'conflict':
        assert out.message == ('domain 230 already carries run superbit_multi (other publishers on /clock): '
                               'choose another --domain-id')


def test_supervise_reports_a_conflict_and_conflict_message_names_the_holder(tmp_path, started):
    events = GraphEvents()
    for name, body in {'recorder': 'exec sleep 30', 'estimator': 'exec sleep 30',
                       'lockstep_clock': f"sleep 0.2; echo '{CONFLICT}'; exit 4"}.items():
        started.append(_node(tmp_path, name, body, on_line=events.on_line))
    out = supervise(started, events, time_mode='lockstep', timeout_s=20.0, poll_s=0.02)
    assert (out.status, out.failed, out.ok) == ('conflict', ('lockstep_clock',), False)
    assert out.message == 'domain None already carries run superbit_multi (other publishers on /clock): ' \
                          'choose another --domain-id'
    holder = {'pid': 12, 'run_dir': 'runs/x', 'scenario': 'superbit_single'}
    assert conflict_message(17, {'reason': 'other publishers on /clock'}, holder) == (
        'domain 17 already carries run superbit_single (pid 12, run folder runs/x; other publishers on /clock): '
        'choose another --domain-id')
    assert conflict_message(17, {}, {}) == 'domain 17 already carries another FGS graph: choose another --domain-id'


# ---------------------------------------------------------------- fgs run

def test_sigkill_of_fgs_run_leaves_no_orphans_and_holds_the_domain_until_they_are_gone(tmp_path, procs, ros_env):
    """SIGKILL (no handler runs) to `fgs run`: every node exits on its own (parent-death signal), and
    the domain stays claimed (the nodes hold the inherited lock fd) until the last one is gone."""
    run_dir = tmp_path / 'run'
    did = int(ros_env['ROS_DOMAIN_ID'])
    p = _fgs_run(procs, ros_env, SINGLE, run_dir, '--duration-s', '120')
    _wait_progress(procs, p, run_dir)
    nodes = pids_with(str(run_dir / 'params'))
    assert len(nodes) == 8, procs.describe()
    holder = domain_holder(did)
    assert holder is not None and holder['pid'] == p.popen.pid and holder['run_dir'] == str(run_dir)
    with pytest.raises(DomainBusy, match=f'domain {did} is in use by fgs run superbit_single'):
        claim_domain(did, info={'scenario': 'probe'})
    t0 = time.monotonic()
    p.popen.kill()
    wait_for(lambda: p.popen.poll() is not None, 10, 'fgs run to die')
    wait_for(lambda: not any(_alive(pid) for pid in nodes), 15, 'every node of the killed run to exit')
    gone_s = time.monotonic() - t0
    print(f'orphans gone {gone_s:.2f} s after SIGKILL of the launcher')
    # the domain is free again once they are all gone: it can be claimed (and then leased) at once
    lease = wait_for(lambda: _try_claim(did), 5, 'the domain to be free')
    lease.release()
    assert domain_holder(did) is None
    # the recorder was stopped by SIGTERM: the bag is finalised, not torn
    assert (run_dir / 'bag' / 'metadata.yaml').is_file()


def _try_claim(did):
    try:
        return claim_domain(did, info={'scenario': 'probe'})
    except DomainBusy:
        return None


def test_second_run_on_a_claimed_domain_is_refused_at_once(tmp_path, procs, ros_env):
    """`fgs run --domain-id N` while another fgs run holds N: refused at once, naming it, nothing started."""
    first = _fgs_run(procs, ros_env, SINGLE, tmp_path / 'first', '--duration-s', '60', '--max-speed', '4')
    _wait_progress(procs, first, tmp_path / 'first')
    t0 = time.monotonic()
    second = _fgs_run(procs, ros_env, MULTI, tmp_path / 'second', '--duration-s', '1', name='second')
    wait_for(lambda: second.popen.poll() is not None, 30, 'the second run to be refused')
    assert second.popen.returncode == 3, procs.describe()
    err = second.stderr()
    did = ros_env['ROS_DOMAIN_ID']
    assert (f'domain {did} is in use by fgs run superbit_single (pid {first.popen.pid}, '
            f'run folder {tmp_path / "first"})') in err, err
    assert '--share-domain' in err and 'choose another --domain-id' in err
    assert not (tmp_path / 'second').exists()                 # refused before anything was created
    print(f'refused in {time.monotonic() - t0:.2f} s')
    assert first.popen.poll() is None


def test_shared_domain_is_refused_by_the_traffic_check_and_the_first_bag_stays_clean(tmp_path, procs, ros_env,
                                                                                     capsys):
    """`--share-domain` skips the claim; the coordinator (started alone, before the other nodes) sees the
    first run's traffic and refuses naming it; the first run's bag holds only its own graph's messages, each
    step once, bit for bit the reference engine's (the first run is then stopped by SIGINT, not waited for)."""
    import numpy as np
    from fgs_nodes import bag as B
    from fgs_nodes.core.engine import run as engine_run
    first_dir = tmp_path / 'first'
    # the first run: 60 s at 2x real time (--max-speed), 30 wall seconds, its first PROGRESS line at 3 s: it must
    # still run when the second is refused (the second's start-up, its 3 s probe and the reading of the first's
    # /fgs/scenario: 12.5 s once in CI), then it is interrupted; it never runs to its end
    first = _fgs_run(procs, ros_env, SINGLE, first_dir, '--duration-s', '60', '--max-speed', '2')
    _wait_progress(procs, first, first_dir)
    second = _fgs_run(procs, ros_env, MULTI, tmp_path / 'second', '--duration-s', '1', '--share-domain',
                      name='second')
    wait_for(lambda: second.popen.poll() is not None, 60, 'the second run to be refused\n' + procs.describe())
    assert first.popen.poll() is None, 'the first run ended before the second was refused\n' + procs.describe()
    assert second.popen.returncode == 3, procs.describe()
    err = second.stderr()
    did = ros_env['ROS_DOMAIN_ID']
    assert f'domain {did} already carries run superbit_single' in err, err
    assert f'pid {first.popen.pid}' in err and str(first_dir) in err, err
    assert 'choose another --domain-id' in err
    summary = json.loads((tmp_path / 'second' / 'summary.json').read_text())
    assert summary['exit_code'] == 3 and summary['failed_nodes'] == ['lockstep_clock']
    assert summary['conflict']['scenario'] == 'superbit_single'
    assert set(summary['exit_status']) == {'lockstep_clock'}   # no other node of the second run was started
    assert not (tmp_path / 'second' / 'bag').exists()          # no recording
    first.popen.send_signal(signal.SIGINT)
    wait_for(lambda: first.popen.poll() is not None, 60, 'the first run to stop on SIGINT\n' + procs.describe())
    assert first.popen.returncode == 130, procs.describe()
    assert json.loads((first_dir / 'summary.json').read_text())['recorder']['why'] == 'interrupted'
    # the bag is finalised and readable as it is (no recovery), and holds only the first graph's messages
    assert (first_dir / 'bag' / 'metadata.yaml').is_file()
    capsys.readouterr()
    counts = B.topic_counts(first_dir / 'bag')
    msgs = B.read_messages(first_dir / 'bag')
    assert 'fgs: warning' not in capsys.readouterr().err
    assert set(counts) <= set(T.all_topics(['fsc1', 'fsc2']))
    assert counts[T.SCENARIO] == 1 and 'superbit_single' in msgs[T.SCENARIO][0].data
    K = counts[T.PLANT_TRUTH]
    assert K > 100, counts
    for topic in (T.PLANT_TRUTH, T.ATTITUDE, T.ESTIMATE, T.FSM_COMMAND):   # each step once, in order: one graph
        steps = [m.step for m in msgs[topic]]        # (the disturbance runs blocks ahead: up to where each stopped)
        assert steps == list(range(len(steps))) and len(steps) > 100, topic
    sc = B.bag_scenario(first_dir / 'bag')
    assert sc.name == 'superbit_single' and sc.duration_s == 60.0
    clock_steps = [int(round((m.clock.sec + m.clock.nanosec * 1e-9) / sc.dt_s)) for m in msgs[T.CLOCK]]
    assert clock_steps == T.clock_ticks(sc.n_steps)[:len(clock_steps)] and clock_steps
    acks = {}
    for a in msgs[T.LOCKSTEP_ACK]:
        acks.setdefault(a.node_name, []).append(a.step)
    assert set(acks) == {'fsc1', 'fsc2'}
    for cam, steps in acks.items():
        assert steps == list(range(len(steps))) and len(steps) > 100, cam
    # a solo run's (the lockstep tolerance, engine_compare): the engine's run of the bag's own scenario, up to the interruption
    ref = engine_run(sc)
    d = B.read_bag(first_dir / 'bag')
    n = min(len(d.truth_step), len(d.command_step), len(d.estimate_step))
    assert n > 100
    assert np.abs(d.truth_fsm_rad[:n] - ref.fsm_rad[:n]).max() <= 1e-12
    assert np.abs(d.command_rad[:n] - ref.command_rad[:n]).max() <= 1e-12
    assert np.abs(d.estimate_mm[:n] - ref.estimate_mm[:n]).max() * 1e-3 <= 1e-12
