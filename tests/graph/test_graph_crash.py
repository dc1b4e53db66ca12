"""Crashes and bad disks on the node graph (issue 10).

* SIGKILL of the recorder mid-run, lockstep and realtime: the run ends non-zero naming it; the
  bag (no metadata.yaml, no MCAP footer) is recovered by every reader with the warning, and
  holds every per-step message the recorder had acknowledged up to about 1 s (FLUSH_S) before
  the kill; ``fgs repair`` then writes a bag plain rosbags reads and ``fgs evaluate`` says partial.
  What the recorder had received comes from its own progress acks on /fgs/lockstep/ack, which a
  test observer (own rclpy context on the run's domain) listens to, with every per-step topic.
* A full disk (a 2 MiB tmpfs as --out): a clear error naming the recorder and the disk, no
  traceback, and a readable bag of what was recorded.
* A read-only --out: a clear one-line error, exit 2. A non-empty --out: refused, --force uses
  it, an existing bag is never overwritten.

(SIGKILL of another node: tests/graph/test_graph_nodes.py.)
"""
import json
import os
import signal
import subprocess
import sys
import threading
import time

import pytest

from conftest import REPO_ROOT, pids_with, wait_for

from fgs_nodes import bag as B
from fgs_nodes import topics as T

SCENARIO = f'{REPO_ROOT}/scenarios/superbit_single.yaml'
STEP_TOPICS = (T.ATTITUDE, T.PLANT_TRUTH, T.ESTIMATE, T.FSM_COMMAND)
DT_S = 0.01
FLUSH_S = 1.0
ACK_SLACK = T.RECORDER_ACK_EVERY       # the recorder acks every 10 steps


class Observer:
    """Counts the per-step messages of a run (receive wall time) and the recorder's progress acks."""

    def __init__(self, domain_id, mode, topics=STEP_TOPICS):
        import rclpy
        from rclpy.context import Context
        from rclpy.experimental import EventsExecutor
        from rclpy.serialization import deserialize_message
        from fgs_msgs.msg import StepAck
        from fgs_nodes import qos as Q
        from fgs_nodes.msgtypes import message_class
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=int(domain_id))
        self.node = rclpy.create_node('crash_observer', context=self.ctx)
        self.lock = threading.Lock()
        self.seen = {t: [] for t in topics}
        self.acks = []                      # (wall time, step the recorder had recorded)

        def counter(topic):
            def cb(_raw):
                with self.lock:
                    self.seen[topic].append(time.time())
            return cb

        def on_ack(raw):
            a = deserialize_message(raw, StepAck)
            if a.node_name == 'recorder':
                with self.lock:
                    self.acks.append((time.time(), int(a.step)))
        from fgs_nodes.blocks import step_topic_subscription   # lockstep: each message its blocks carry
        self.subs = [step_topic_subscription(self.node, message_class(T.MSG_TYPES[t]), t, counter(t), mode)
                     for t in topics]
        self.subs.append(self.node.create_subscription(StepAck, T.RECORDER_PROGRESS, on_ack,
                                                       Q.qos_for(T.RECORDER_PROGRESS, mode), raw=True))
        import faulthandler
        enable, faulthandler.enable = faulthandler.enable, lambda *a, **k: None   # pytest's stderr has no fileno
        try:
            self.ex = EventsExecutor(context=self.ctx)     # cheap enough to keep up with lockstep
        finally:
            faulthandler.enable = enable
        self.ex.add_node(self.node)
        self.running = True
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self):
        while self.running and self.ctx.ok():
            try:
                self.ex.spin_once(timeout_sec=0.05)
            except Exception:  # noqa: BLE001 - shutting down
                return

    def count(self, topic, before=None):
        with self.lock:
            return sum(1 for t in self.seen[topic] if before is None or t <= before)

    def acked(self, before):
        with self.lock:
            return max((s for t, s in self.acks if t <= before), default=0)

    def close(self):
        self.running = False
        self.thread.join(timeout=5)
        self.ex.shutdown()
        self.node.destroy_node()
        self.ctx.try_shutdown()


def _fgs(*args, env=None, timeout=120):
    return subprocess.run([sys.executable, '-m', 'fgs_nodes.cli', *map(str, args)], env=env, cwd=REPO_ROOT,
                          capture_output=True, text=True, timeout=timeout)


@pytest.mark.parametrize('mode', ['lockstep', 'realtime'])
def test_sigkill_of_the_recorder_loses_at_most_about_a_second(tmp_path, procs, ros_env, ros_domain, mode,
                                                              capsys):
    run_dir = tmp_path / 'run'
    bag = run_dir / 'bag'
    obs = Observer(ros_domain, mode, topics=(T.FSM_STATE,) if mode == 'lockstep' else STEP_TOPICS)
    try:
        p = procs.start([sys.executable, '-m', 'fgs_nodes.cli', 'run', SCENARIO, '--out', run_dir, '--duration-s', '120',
                         '--time-mode', mode, '--domain-id', ros_domain], env=ros_env, name='fgs_run')
        # a few seconds of simulated time recorded (the recorder acks what it has)
        wait_for(lambda: obs.acked(time.time()) >= 600, 90, 'the recorder to record 6 s\n' + procs.describe())
        pids = wait_for(lambda: pids_with(str(run_dir / 'params' / 'recorder.yaml')), 10, 'the recorder process')
        t_kill = time.time()
        for pid in pids:
            os.kill(pid, signal.SIGKILL)
        acked = obs.acked(t_kill)
        published = {t: obs.count(t, before=t_kill) for t in obs.seen}
        time.sleep(0.5)
        late = {t: obs.count(t) for t in obs.seen}
        wait_for(lambda: p.popen.poll() is not None, 60, 'fgs run to end\n' + procs.describe())
    finally:
        obs.close()
    assert p.popen.returncode != 0
    assert 'recorder' in p.stderr(), p.describe()
    summary = json.loads((run_dir / 'summary.json').read_text())
    assert summary['failed_nodes'] == ['recorder']
    assert summary['exit_status']['recorder']['returncode'] == -signal.SIGKILL
    assert not (bag / 'metadata.yaml').exists()          # killed: nothing was finalised
    capsys.readouterr()

    # every reader recovers it, each with the warning naming the bag
    readers = {'topic_counts': B.topic_counts, 'raw_messages': B.raw_messages, 'read_messages': B.read_messages,
               'read_bag': B.read_bag, 'open_bag': B.open_bag, 'bag_scenario': B.bag_scenario,
               'read_metadata': B.read_metadata}
    for name, read in readers.items():
        read(bag)
        err = capsys.readouterr().err
        assert err.count('fgs: warning:') == 1 and str(bag) in err and 'recovered' in err, (name, err)
    counts = B.topic_counts(bag)
    data = B.read_bag(bag)
    assert B.bag_scenario(bag).name == 'superbit_single'
    assert B.read_metadata(bag).time_mode == mode
    print(f'{mode}: recorder acked {acked} steps before the kill; published by the kill {published} '
          f'(0.5 s later {late}); recovered {counts}', file=sys.__stderr__)
    # at most ~1 s (FLUSH_S) of each per-step topic lost: of what the recorder had (its last ack before
    # the kill), and of what the graph had published by then (steps completed: FsmState in lockstep;
    # each topic as the observer received it in realtime), with 0.5 s more for delivery
    one_s = FLUSH_S / DT_S
    for t in STEP_TOPICS:
        assert counts[t] >= acked - one_s - ACK_SLACK, (t, counts[t], acked)
        done = published[T.FSM_STATE] if mode == 'lockstep' else published[t]
        assert counts[t] >= done - 1.5 * one_s, (t, counts[t], done)
    if mode == 'lockstep':                       # reliable: steps 0..n-1, none missing
        assert (data.truth_step == range(len(data.truth_step))).all()
        assert (data.command_step == range(len(data.command_step))).all()

    # fgs repair: metadata.yaml + an indexed MCAP that plain rosbags reads
    capsys.readouterr()
    r = _fgs('repair', bag)
    assert r.returncode == 0, r.stderr
    assert 'recovered' in r.stdout and (bag / 'metadata.yaml').is_file()
    from rosbags.rosbag2 import Reader
    with Reader(bag) as rd:
        assert rd.message_count == sum(counts.values()) == sum(1 for _ in rd.messages())
        assert {c.topic: c.msgcount for c in rd.connections if c.msgcount} == {t: n for t, n in counts.items() if n}
    assert B.topic_counts(bag) == counts
    assert 'fgs: warning' not in capsys.readouterr().err     # repaired: read like any complete bag
    ev = _fgs('evaluate', bag, '--out', tmp_path / 'ev', '--no-figures')   # a cut bag's figures: test_evaluate_partial
    assert ev.returncode == 0 and 'Traceback' not in ev.stderr, ev.stderr
    m = json.loads((tmp_path / 'ev' / 'metrics.json').read_text())
    assert m['partial']['planned_s'] == 120.0 and 0 < m['partial']['recorded_s'] < 120.0
    assert 'Partial run' in (tmp_path / 'ev' / 'report.md').read_text()


@pytest.fixture
def mount(tmp_path):
    """``mount(name, *options)``: a small tmpfs at tmp_path/name (root only), unmounted on teardown."""
    mounted = []

    def do(name, *options):
        d = tmp_path / name
        d.mkdir()
        r = subprocess.run(['mount', '-t', 'tmpfs', '-o', ','.join(options), 'tmpfs', str(d)], capture_output=True,
                           text=True)
        if r.returncode != 0:
            pytest.skip(f'cannot mount a tmpfs here: {r.stderr.strip()}')
        mounted.append(d)
        return d
    yield do
    for d in reversed(mounted):
        subprocess.run(['umount', '-l', str(d)], capture_output=True)


def test_full_disk_is_a_clear_error_and_leaves_a_readable_bag(tmp_path, procs, ros_env, ros_domain, mount):
    full = mount('full', 'size=2m')
    run_dir = full / 'run'
    p = procs.start([sys.executable, '-m', 'fgs_nodes.cli', 'run', SCENARIO, '--out', run_dir, '--duration-s', '60',
                     '--domain-id', ros_domain, '--quiet'], env=ros_env, name='fgs_run')
    wait_for(lambda: p.popen.poll() is not None, 150, 'fgs run to end\n' + procs.describe())
    err = p.stderr()
    assert p.popen.returncode not in (0, None), p.describe()
    assert 'recorder' in err and 'No space left on device' in err, p.describe()
    assert 'Traceback' not in err, p.describe()
    counts = B.topic_counts(run_dir / 'bag')          # recovered (warning), what was flushed before the disk filled
    assert 500 <= counts[T.FSM_COMMAND] < 6000, counts
    d = B.read_bag(run_dir / 'bag')
    assert (d.truth_step == range(len(d.truth_step))).all()


def test_read_only_out_is_a_clear_error(tmp_path, ros_env, mount):
    ro = mount('ro', 'ro', 'size=1m')
    r = _fgs('run', SCENARIO, '--out', ro / 'run', '--duration-s', '1', env=ros_env)
    assert r.returncode == 2, r.stderr
    assert 'Read-only file system' in r.stderr and 'Traceback' not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1, r.stderr


def test_non_empty_out_refused_unless_force_and_a_bag_is_never_overwritten(tmp_path, ros_env):
    out = tmp_path / 'out'
    out.mkdir()
    (out / 'notes.txt').write_text('keep me')
    r = _fgs('run', SCENARIO, '--out', out, '--duration-s', '1', env=ros_env)
    assert r.returncode == 2 and 'not empty' in r.stderr and '--force' in r.stderr, r.stderr
    assert sorted(x.name for x in out.iterdir()) == ['notes.txt']          # nothing written
    r = _fgs('run', SCENARIO, '--out', out, '--duration-s', '1', '--force', '--quiet', env=ros_env)
    assert r.returncode == 0, r.stderr
    assert (out / 'notes.txt').read_text() == 'keep me' and (out / 'bag' / 'metadata.yaml').is_file()
    before = (out / 'bag' / 'metadata.yaml').read_bytes()
    r = _fgs('run', SCENARIO, '--out', out, '--duration-s', '1', '--force', env=ros_env)
    assert r.returncode == 2 and 'never overwrites' in r.stderr, r.stderr
    assert (out / 'bag' / 'metadata.yaml').read_bytes() == before
