"""Bad data on topics, live (issue 10): a stray publisher sends NaN, inf, off-detector, future- and
past-stamped, sequence-jumping and wrong-id centroids, and estimates with a jumping step, into a running
realtime graph. Every estimate and FSM command stays finite, the loop keeps running, and the counts the
nodes report (their last /diagnostics in the bag, ``summary.json``, the evaluation report) are exactly
what was sent, by reason. In lockstep, StepAcks that are not the run's (steps past it, a node that is no
camera) are dropped and counted by the estimator, recorded as they came, and change nothing else: the bag
still holds one ack per step per camera and equals the engine's run."""
import json
import sys

import numpy as np
import pytest

from conftest import HELPERS_DIR, REPO_ROOT, ProcessGroup, wait_for
from engine_compare import assert_bag_equals_engine, assert_one_ack_per_step

from fgs_nodes import bag as B
from fgs_nodes import topics as T
from fgs_nodes.evaluate import bagmetrics, report

SCENARIO = f'{REPO_ROOT}/scenarios/superbit_multi.yaml'
N_EACH = 4   # messages of each kind


@pytest.fixture(scope='module')
def injected(tmp_path_factory):
    from fgs_nodes.graph import lease_domain, ros_env
    tmp = tmp_path_factory.mktemp('bad_input')
    lease = lease_domain()
    group = ProcessGroup(tmp)
    try:
        env = ros_env(lease.domain_id)
        run_dir = tmp / 'run'
        p = group.start([sys.executable, '-m', 'fgs_nodes.cli', 'run', SCENARIO, '--out', run_dir, '--duration-s',
                         '16', '--time-mode', 'realtime', '--domain-id', str(lease.domain_id), '--share-domain',
                         '--quiet'], env=env, name='fgs_run')
        stray = group.start([sys.executable, f'{HELPERS_DIR}/stray_publisher.py', 'fsc2', '2', '4.54', str(N_EACH)],
                            env=env, name='stray')
        wait_for(lambda: stray.popen.poll() is not None, 90, 'the stray publisher to finish\n' + group.describe())
        wait_for(lambda: p.popen.poll() is not None, 90, 'fgs run to end\n' + group.describe())
        assert p.popen.returncode == 0, group.describe()
        out = [json.loads(line) for line in stray.stdout_lines() if line.startswith('{')]
        assert out and 'sent' in out[-1], group.describe()
        summary = json.loads((run_dir / 'summary.json').read_text())
        return {'sent': out[-1], 'summary': summary, 'bag': run_dir / 'bag', 'tmp': tmp}
    finally:
        group.kill_all()
        lease.release()


def test_every_bad_centroid_is_rejected_and_counted_by_reason(injected):
    sent = injected['sent']
    assert sum(sent['sent'].values()) == 7 * N_EACH
    rej = injected['summary']['input_rejections']
    assert rej['estimator'] == {T.centroid_topic('fsc2'): sent['sent']}
    assert rej['fsm_controller'] == {T.ESTIMATE: sent['sent_estimate']}
    assert injected['summary']['rejected_messages'] == 8 * N_EACH
    # the other nodes received nothing bad
    assert all(rej[n] == {} for n in ('optics_plant', 'fsc1', 'fsc2'))
    # the counts in the bag are the summary's: the nodes' last /diagnostics
    assert B.read_rejections(injected['bag']) == rej


def test_the_loop_ran_on_with_finite_commands(injected):
    a = B.read_bag(injected['bag'])
    K = 1600
    assert len(a.command_step) >= K - 5, 'the controller went on controlling after the stray estimates'
    assert np.isfinite(a.command_rad).all() and np.isfinite(a.integral_mm_s).all()
    assert np.isfinite(a.estimate_mm).all() and np.isfinite(a.fsm_rad).all()
    assert a.estimate_valid.mean() > 0.99
    assert np.abs(a.command_rad).max() < 1e-4, 'a command near the FSM limit: a bad centroid got through'
    # the recorded camera frames include the stray ones (the bag holds what was on the wire) ...
    seq = a.cameras['fsc2'].frame_seq
    assert (seq >= 10 ** 9).sum() == N_EACH
    # ... and the real ones all reached the estimator: it kept using fsc2 after the stray frames
    w = a.weights[:, a.estimate_inputs.index('fsc2')]
    assert (w[-200:] > 0.2).all()


def test_evaluation_excludes_the_recorded_bad_frames_and_reports_the_counts(injected, tmp_path):
    data = B.read_bag(injected['bag'])
    m, _ = bagmetrics.evaluate(data)
    excluded = m['recorded_messages_excluded']
    fsc2 = T.centroid_topic('fsc2')
    assert excluded == {fsc2: injected['sent']['sent'], T.ESTIMATE: {'malformed': N_EACH}}, excluded
    assert m['input_rejections']['total'] == 8 * N_EACH
    assert m['input_rejections']['by_reason']['non_finite'] == 2 * N_EACH

    def finite(v):
        if isinstance(v, dict):
            return all(finite(x) for x in v.values())
        if isinstance(v, (list, tuple)):
            return all(finite(x) for x in v)
        return not isinstance(v, float) or np.isfinite(v)
    assert finite(m), 'a non-finite number in the evaluation'
    text = report.markdown_report(m, {}, tmp_path)
    assert f'Input checks: {8 * N_EACH} received messages rejected' in text
    assert f'| estimator | {T.centroid_topic("fsc2")} | future_stamp | {N_EACH} |' in text


LOCKSTEP_S = 30.0   # [s] simulated, at MAX_SPEED: 10 wall seconds of run, so the stray acks (sent once the helper,
MAX_SPEED = 3.0     # started with the run, sees /fgs/scenario and has its publisher matched) land while it is on


def test_stray_step_acks_in_lockstep_are_dropped_counted_and_change_nothing(tmp_path):
    from fgs_nodes.graph import lease_domain, ros_env
    K = round(LOCKSTEP_S / 0.01)
    lease = lease_domain()
    group = ProcessGroup(tmp_path)
    try:
        env = ros_env(lease.domain_id)
        run_dir = tmp_path / 'run'
        p = group.start([sys.executable, '-m', 'fgs_nodes.cli', 'run', SCENARIO, '--out', run_dir, '--duration-s',
                         str(LOCKSTEP_S), '--time-mode', 'lockstep', '--max-speed', str(MAX_SPEED),
                         '--domain-id', str(lease.domain_id), '--share-domain', '--quiet'], env=env, name='fgs_run')
        stray = group.start([sys.executable, f'{HELPERS_DIR}/stray_acks.py', str(K)], env=env, name='stray_acks')
        wait_for(lambda: stray.popen.poll() is not None, 120, 'the stray acks to be sent\n' + group.describe())
        wait_for(lambda: p.popen.poll() is not None, 120, 'fgs run to end\n' + group.describe())
        assert p.popen.returncode == 0, group.describe()
        out = [json.loads(line) for line in stray.stdout_lines() if line.startswith('{')]
        assert out and out[-1].get('acked') is True, group.describe()
    finally:
        group.kill_all()
        lease.release()
    sent = [tuple(x) for x in out[-1]['sent']]
    summary = json.loads((run_dir / 'summary.json').read_text())
    # --max-speed: the last /clock tick waited for its wall time (and the bag below is the engine's all the same)
    assert summary['run_wall_s'] >= LOCKSTEP_S / MAX_SPEED, summary['run_wall_s']
    rej = summary['input_rejections']
    assert rej['estimator'] == {T.LOCKSTEP_ACK: {'seq_jump': 2}}, 'the two steps past the run, before its end'
    assert all(rej[n] == {} for n in ('optics_plant', 'fsc1', 'fsc2', 'fsm_controller'))
    assert_one_ack_per_step(run_dir / 'bag', strays=sent)
    assert_bag_equals_engine(run_dir / 'bag', steps=K)
