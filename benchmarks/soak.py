"""Soak benchmark of the realtime node graph: one long run, dropped messages, rate drift, memory per node.

Runs one scenario (SuperBIT multi-star by default) on the node graph in realtime
mode for --duration-s (30 min by default), every node its own process, started
exactly like ``fgs run SCENARIO --time-mode realtime --duration-s N --out DIR
--quiet`` (that command is the subprocess, so the node processes are sampled
from outside, as its children). Nothing is asserted: it measures and reports.

While it runs (every --sample-s, from the first sample right after the
coordinator printed GRAPH_CONNECTED to a last one about 1 s before the run's
end; one progress line per minute on stderr):

* memory per node process: RSS (psutil ``memory_info().rss``) at start (first
  sample after the graph connected), at end (last sample), its peak, the growth
  end - start [MB] and that growth per hour of run [MB/h]; ``fit/h`` is the
  least-squares slope of RSS over the samples after the first 10 % of the
  sampled time (a warm-up-free leak rate, [MB/h]); the thread count at start and
  end; mean CPU [% of one core] = CPU time (user + system) used between the first
  and the last sample / the wall time between them. ``launcher`` is the
  ``fgs run`` process itself (it pumps every node's output into the logs).

After the run, from the bag (the project's bag layer, ``fgs_nodes.bag``; in
realtime the recorder logs every message at its receive wall time):

* dropped messages by sequence number. Per-step topics (attitude, plant truth,
  estimate, FSM command: ``step`` 0..K-1; FSM state: ``step`` 1..K, the step the
  applied angles are for): ``missing`` = steps of the expected range the bag does
  not hold, of which ``tail`` at the end (the run stopped before them) and
  ``head`` at the start; ``gaps`` = runs of consecutive missing steps,
  ``largest`` = the longest; ``dup`` = messages whose step was already recorded;
  ``ooo`` = messages logged after one with a higher step (out of order).
  Centroid topics: the same on ``frame_seq`` (0 for a camera's first frame, +1
  per readout), the expected range 0..frames published (the last
  ``frames_published`` the camera sent on /fgs/lockstep/ack), so ``tail`` is the
  frames published but not recorded at the end. ``ack <camera>`` rows: the steps
  each camera acknowledged; in realtime a camera acks a step only when it
  received its PlantTruth, so these are the truths lost on the way plant ->
  camera (the recorder's own subscription is the ``plant truth`` row).
* rate drift per topic: the rate [Hz] = (n - 1) / (last - first log time) of the
  messages logged in the first and in the last 10 % of the run (t0 .. t0 + D/10
  and t0 + 9D/10 .. t0 + D, t0 the realtime start the coordinator sent on /clock,
  D the duration), and over the whole run; the drift first -> last [%]; the last
  window against the nominal rate [%]. Nominal: 1/dt_s for the per-step topics
  (100 Hz), cameras their scenario ``rate_hz``; ``mean`` is the rate the camera
  draws on average, 1 / E[1/f] with f ~ N(rate_hz, rate_sigma_hz^2) redrawn below
  min_rate_hz (it is below rate_hz: 7.4 Hz for 8 +- 2 Hz); acks: one per camera and
  step. Camera rates over short windows carry the jitter's own spread (about 2 %
  over 90 frames).
* lag per step: log time of message(k) minus its deadline t0 + k dt (the FSM
  state's step k+1 against the deadline of step k, the estimate it came from),
  over the first and the last 10 % of the steps: median and p99 [ms]; ``trend``
  = slope of the ten per-decile medians over the run [ms/h]. The attitude row is
  the plant step lag (the disturbance's wake-up lag plus delivery to the
  recorder): a clock drift or a loop falling behind shows as an end lag above
  the start lag and a non-zero trend.
* the run's own ``summary.json`` (exit code, steps, wall time, connect time,
  recorder flushes, how each node was stopped).

Run:  . ros2_ws/env.sh && python benchmarks/soak.py [--duration-s 1800] [--scenario scenarios/superbit_multi.yaml]
                                                    [--out DIR] [--json out.json] [--sample-s 10]

--out keeps the run folder (bag, logs, params, summary.json, and soak.json with
every figure); without it the run goes to a temporary folder, removed at the
end. Exit code: 0 when the run completed (fgs run exited 0 and the bag was
read), else that of fgs run (1 failed, 2 input error, 3 domain conflict, 130
interrupted), or 1.
"""
from __future__ import annotations

import argparse
import ctypes
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import psutil

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / 'fgs_nodes'))

from fgs_nodes import bag as B  # noqa: E402
from fgs_nodes import topics as T  # noqa: E402
from fgs_nodes.core.scenario import load_scenario  # noqa: E402

SCENARIO = REPO / 'scenarios' / 'superbit_multi.yaml'
FGS = REPO / 'bin' / 'fgs'
MB = 1024.0 * 1024.0
WINDOW = 0.1            # first / last 10 % of the run
PROGRESS_EVERY_S = 60.0
POLL_S = 0.2
START_DELAY_S = 0.5     # the coordinator's realtime start: GRAPH_CONNECTED + 0.5 s (lockstep_clock.REALTIME_START_DELAY_S)
LAUNCHER = 'launcher'
# per-step topics and the first step each carries (FsmState(step=k+1) is published for Estimate(k))
PER_STEP = {T.ATTITUDE: 0, T.PLANT_TRUTH: 0, T.ESTIMATE: 0, T.FSM_COMMAND: 0, T.FSM_STATE: 1}
LABELS = {T.ATTITUDE: 'attitude', T.PLANT_TRUTH: 'plant truth', T.ESTIMATE: 'estimate',
          T.FSM_COMMAND: 'FSM command', T.FSM_STATE: 'FSM state', T.LOCKSTEP_ACK: 'acks', T.CLOCK: '/clock',
          T.SCENARIO: '/fgs/scenario'}


def label(topic: str) -> str:
    if topic in LABELS:
        return LABELS[topic]
    if topic.startswith(T.NS + '/') and topic.endswith('/centroid'):
        return topic[len(T.NS) + 1:-len('/centroid')] + ' centroid'
    return topic


def num(x):
    """A JSON-safe number: None for NaN / inf / None, plain float / int otherwise."""
    if x is None:
        return None
    if isinstance(x, (int, np.integer)):
        return int(x)
    x = float(x)
    return x if math.isfinite(x) else None


def hms(s: float) -> str:
    s = max(0, int(round(s)))
    return f'{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}'


def log(msg: str) -> None:
    print(f'[soak] {msg}', file=sys.stderr, flush=True)


# ---------------------------------------------------------------- the run

try:
    _prctl = ctypes.CDLL(None, use_errno=True).prctl
except (OSError, AttributeError):  # pragma: no cover - not Linux
    _prctl = None


def _die_with_parent() -> None:
    """preexec_fn: SIGTERM to the child when this process dies (PR_SET_PDEATHSIG)."""
    if _prctl is not None:
        _prctl(1, int(signal.SIGTERM), 0, 0, 0)


class Launcher:
    """``fgs run SCENARIO --time-mode realtime --duration-s N --out DIR --quiet`` as a subprocess; its own
    output (the result table, a FAILED line) is collected by two threads."""

    def __init__(self, scenario: Path, run_dir: Path, duration_s: float):
        self.cmd = [str(FGS), 'run', str(scenario), '--out', str(run_dir), '--time-mode', 'realtime',
                    '--duration-s', f'{duration_s:g}', '--quiet']
        # bin/fgs sources ros2_ws/env.sh and execs python: the process keeps its pid. Its own session, so a
        # Ctrl-C reaches it once, forwarded by us (a second SIGINT could cut its orderly stop short); and
        # SIGTERM (an orderly stop in fgs run) when this process dies.
        self.popen = subprocess.Popen(self.cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                      cwd=str(REPO), start_new_session=True, preexec_fn=_die_with_parent)
        self.out, self.err = [], []
        self.threads = [threading.Thread(target=self._pump, args=(s, o), daemon=True)
                        for s, o in ((self.popen.stdout, self.out), (self.popen.stderr, self.err))]
        for t in self.threads:
            t.start()

    @staticmethod
    def _pump(stream, sink):
        for line in stream:
            sink.append(line.rstrip('\n'))

    def wait(self, timeout=None) -> int:
        rc = self.popen.wait(timeout=timeout)
        for t in self.threads:
            t.join(timeout=5.0)
        return rc


class ClockLog:
    """Tails ``<run>/logs/lockstep_clock.log`` for the coordinator's status lines (``TAG {json}``)."""

    TAGS = ('GRAPH_CONNECTED', 'PROGRESS', 'CLOCK_DONE', 'GRAPH_CONFLICT', 'GRAPH_TIMEOUT')

    def __init__(self, path: Path):
        self.path = path
        self.pos = 0
        self.partial = ''
        self.events = {}   # tag -> (monotonic time seen, payload)

    def poll(self) -> None:
        try:
            with open(self.path, encoding='utf-8', errors='replace') as f:
                f.seek(self.pos)
                chunk = f.read()
                self.pos = f.tell()
        except OSError:
            return
        text = self.partial + chunk
        lines = text.split('\n')
        self.partial = lines.pop()
        now = time.monotonic()
        for line in lines:
            tag, _, rest = line.partition(' ')
            if tag in self.TAGS:
                try:
                    payload = json.loads(rest) if rest.strip().startswith('{') else rest
                except ValueError:
                    payload = rest
                self.events[tag] = (now, payload)

    def seen(self, tag: str):
        return self.events.get(tag)


def node_name(proc: psutil.Process) -> str:
    """The ROS node name of a node process (``__node:=<name>``), else its executable's name."""
    try:
        cmd = proc.cmdline()
    except psutil.Error:
        return f'pid{proc.pid}'
    for a in cmd:
        if a.startswith('__node:='):
            return a.split(':=', 1)[1]
    exe = [a for a in cmd[1:] if not a.startswith('-')][:1] or cmd[:1]
    return Path(exe[0]).name if exe else f'pid{proc.pid}'


class Sampler:
    """RSS, CPU time and threads of the launcher and of every node process (its children)."""

    def __init__(self, launcher_pid: int):
        self.launcher = psutil.Process(launcher_pid)
        self.procs = {LAUNCHER: self.launcher}
        self.pids = {LAUNCHER: launcher_pid}
        self.samples = {LAUNCHER: []}   # name -> [(t_mono, rss_bytes, cpu_s, threads)]
        self.gone = set()

    def discover(self) -> None:
        try:
            children = self.launcher.children(recursive=False)
        except psutil.Error:
            return
        known = {p.pid for p in self.procs.values()}
        for c in children:
            if c.pid in known:
                continue
            name = node_name(c)
            if name in self.procs:
                name = f'{name}.{c.pid}'
            self.procs[name] = c
            self.pids[name] = c.pid
            self.samples[name] = []

    def sample(self) -> bool:
        """One sample of every process; False if one of them has gone (the run is ending)."""
        ok = True
        for name, p in self.procs.items():
            if name in self.gone:
                continue
            try:
                with p.oneshot():
                    rss = p.memory_info().rss
                    ct = p.cpu_times()
                    nt = p.num_threads()
                if p.status() == psutil.STATUS_ZOMBIE:
                    raise psutil.NoSuchProcess(p.pid)
            except psutil.Error:
                self.gone.add(name)
                ok = False
                continue
            self.samples[name].append((time.monotonic(), rss, ct.user + ct.system, nt))
        return ok

    def totals(self):
        """(total RSS [MB], total CPU [% of one core] between the last two samples) over every process."""
        rss, cpu = 0.0, 0.0
        for s in self.samples.values():
            if s:
                rss += s[-1][1] / MB
            if len(s) >= 2 and s[-1][0] > s[-2][0]:
                cpu += 100.0 * (s[-1][2] - s[-2][2]) / (s[-1][0] - s[-2][0])
        return rss, cpu

    def report(self) -> dict:
        out = {}
        for name, s in self.samples.items():
            if not s:
                out[name] = {'pid': self.pids[name], 'samples': 0}
                continue
            t = np.array([x[0] for x in s]) - s[0][0]
            rss = np.array([x[1] for x in s]) / MB
            hours = (t[-1] - t[0]) / 3600.0
            growth = rss[-1] - rss[0]
            keep = t >= 0.1 * t[-1]
            fit = (float(np.polyfit(t[keep] / 3600.0, rss[keep], 1)[0])
                   if keep.sum() >= 3 and np.ptp(t[keep]) > 0 else None)
            cpu = (100.0 * (s[-1][2] - s[0][2]) / (s[-1][0] - s[0][0])) if s[-1][0] > s[0][0] else None
            out[name] = {
                'pid': self.pids[name], 'samples': len(s), 'sampled_s': num(t[-1]),
                'rss_start_mb': num(rss[0]), 'rss_end_mb': num(rss[-1]), 'rss_peak_mb': num(rss.max()),
                'growth_mb': num(growth), 'growth_mb_per_h': num(growth / hours) if hours > 0 else None,
                'fit_mb_per_h_after_warmup': num(fit),
                'threads_start': s[0][3], 'threads_end': s[-1][3], 'cpu_mean_percent': num(cpu),
                'series': {'t_s': [round(float(x), 2) for x in t], 'rss_mb': [round(float(x), 3) for x in rss],
                           'cpu_s': [round(x[2], 3) for x in s], 'threads': [x[3] for x in s]},
            }
        return out


def run_graph(scenario: Path, run_dir: Path, duration_s: float, sample_s: float):
    """Start the run, sample it until it ends; returns (exit code of fgs run, sampler, timing, launcher)."""
    log(f'fgs run {scenario} --time-mode realtime --duration-s {duration_s:g} --out {run_dir} --quiet')
    t_launch = time.monotonic()
    launcher = Launcher(scenario, run_dir, duration_s)
    sampler = Sampler(launcher.popen.pid)
    clock = ClockLog(run_dir / 'logs' / 'lockstep_clock.log')
    connected = None      # monotonic time GRAPH_CONNECTED was seen
    next_sample = final_at = None
    sampling = True
    next_progress = t_launch + PROGRESS_EVERY_S
    interrupted = False
    try:
        while launcher.popen.poll() is None:
            clock.poll()
            now = time.monotonic()
            if connected is None and clock.seen('GRAPH_CONNECTED'):
                connected = now
                sampler.discover()
                sampler.sample()
                next_sample = now + sample_s
                final_at = connected + START_DELAY_S + duration_s - 1.0
                log(f'graph connected {now - t_launch:.1f} s after launch; sampling {len(sampler.procs) - 1} '
                    f'node processes and the launcher every {sample_s:g} s: {", ".join(sorted(sampler.procs))}')
            if sampling and clock.seen('CLOCK_DONE'):
                sampling = False
            if sampling and connected is not None and (now >= next_sample or (final_at and now >= final_at)):
                sampler.discover()
                if not sampler.sample():
                    sampling = False
                if final_at and now >= final_at:
                    sampling = False
                while next_sample <= now:
                    next_sample += sample_s
                if final_at and next_sample > final_at and sampling:
                    next_sample = final_at
            if now >= next_progress:
                next_progress += PROGRESS_EVERY_S
                if connected is None:
                    log(f'{hms(now - t_launch)} since launch: waiting for the graph to connect')
                else:
                    el = now - connected - START_DELAY_S
                    rss, cpu = sampler.totals()
                    prog = clock.seen('PROGRESS')
                    step = f', step {prog[1]["step"]}/{prog[1]["steps"]}' if prog and isinstance(prog[1], dict) else ''
                    log(f'{hms(el)} / {hms(duration_s)} run time ({100 * el / duration_s:3.0f} %), '
                        f'ETA {hms(max(duration_s - el, 0))}; RSS {rss:.0f} MB, CPU {cpu:.0f} % '
                        f'in {len(sampler.procs)} processes{step}')
            time.sleep(POLL_S)
    except KeyboardInterrupt:
        interrupted = True
        log('interrupted: stopping the run (fgs run stops the graph and finishes the bag)')
        try:
            launcher.popen.send_signal(signal.SIGINT)
        except OSError:
            pass
    # fgs run stops every node within about 15 s (SIGINT, SIGTERM, SIGKILL stages); a launcher stuck beyond
    # that gets SIGTERM, then SIGKILL (its nodes get SIGTERM from their parent-death signal)
    stages = [(120.0, signal.SIGTERM), (30.0, signal.SIGKILL), (30.0, None)]
    while True:
        try:
            rc = launcher.wait(timeout=stages[0][0])
            break
        except KeyboardInterrupt:   # another Ctrl-C while it stops: go on waiting
            continue
        except subprocess.TimeoutExpired:
            _, sig = stages.pop(0)
            if sig is None:
                rc = 1
                log('fgs run did not exit: given up')
                break
            log(f'fgs run did not exit: {signal.Signals(sig).name}')
            launcher.popen.send_signal(sig)
    clock.poll()
    timing = {'launch_to_connected_s': num(connected - t_launch) if connected else None,
              'launch_to_exit_s': num(time.monotonic() - t_launch), 'interrupted': interrupted,
              'clock_events': {k: v[1] for k, v in clock.events.items()}}
    return rc, sampler, timing, launcher


# ---------------------------------------------------------------- the bag

def camera_mean_rate_hz(p: dict, n: int = 1_000_000) -> float:
    """1 / E[1/f], f ~ N(rate_hz, rate_sigma_hz^2) redrawn below min_rate_hz (core.camera.draw_interval_s)."""
    rng = np.random.default_rng(0)
    f = p['rate_hz'] + p['rate_sigma_hz'] * rng.standard_normal(n)
    f = f[f >= p['min_rate_hz']]
    return float(1.0 / np.mean(1.0 / f))


def read_bag_series(bag: Path, cameras) -> dict:
    """One pass over the bag: per topic the log times [ns] and, where it has one, the sequence number
    (``step``, ``frame_seq``); the realtime start t0 from /clock; per camera its acks (step, frames)."""
    infos = B.topic_infos(bag)
    ts = B.decoder(infos)
    cams = {T.centroid_topic(c) for c in cameras}
    log_ns = {t: [] for t in infos}
    seq = {t: [] for t in infos if t in PER_STEP or t in cams}
    acks = {}           # node -> [steps], frames published (max)
    frames = {}
    clock_ns = []
    att_epoch = []      # stamp - k dt of the first attitude messages [ns], for a t0 cross-check
    for t, topic, raw in B.messages(bag):
        log_ns[topic].append(t)
        if topic in seq:
            m = ts.deserialize_cdr(raw, infos[topic].msgtype)
            seq[topic].append(int(m.step if topic in PER_STEP else m.frame_seq))
            if topic == T.ATTITUDE and len(att_epoch) < 100:
                att_epoch.append((B.stamp_ns(raw), int(m.step)))
        elif topic == T.LOCKSTEP_ACK:
            m = ts.deserialize_cdr(raw, infos[topic].msgtype)
            acks.setdefault(m.node_name, []).append(int(m.step))
            frames[m.node_name] = max(frames.get(m.node_name, 0), int(m.frames_published))
        elif topic == T.CLOCK:
            clock_ns.append(B.stamp_ns(raw))
    return {'infos': infos, 'log_ns': log_ns, 'seq': seq, 'acks': acks, 'frames': frames, 'clock_ns': clock_ns,
            'att_epoch': att_epoch}


def seq_stats(seq, first: int, last: int | None) -> dict:
    """Missing numbers of ``first..last`` (``last`` None: up to the highest received), gaps, duplicates,
    out-of-order arrivals, of the sequence numbers ``seq`` in log order."""
    s = np.asarray(seq, np.int64)
    if s.size == 0:
        n = (last - first + 1) if last is not None else 0
        return {'expected': n, 'received': 0, 'missing': n, 'missing_head': n, 'missing_tail': 0, 'gaps': 1 if n else 0,
                'largest_gap': n, 'duplicates': 0, 'out_of_order': 0, 'out_of_range': 0, 'first': None, 'last': None}
    u = np.unique(s)
    hi = int(u.max()) if last is None else int(last)
    inr = u[(u >= first) & (u <= hi)]
    expected = hi - first + 1
    full = np.concatenate([[first - 1], inr, [hi + 1]])
    d = np.diff(full) - 1
    g = d[d > 0]
    return {'expected': int(expected), 'received': int(inr.size), 'missing': int(expected - inr.size),
            'missing_head': int(inr[0] - first) if inr.size else int(expected),
            'missing_tail': int(hi - inr[-1]) if inr.size else 0,
            'gaps': int(g.size), 'largest_gap': int(g.max()) if g.size else 0,
            'duplicates': int(s.size - u.size), 'out_of_order': int(np.sum(np.diff(s) < 0)),
            'out_of_range': int(u.size - inr.size), 'first': int(u.min()), 'last': int(u.max())}


def rate_hz(t_s) -> float | None:
    t = np.asarray(t_s)
    return float((t.size - 1) / (t[-1] - t[0])) if t.size >= 3 and t[-1] > t[0] else None


def lag_window(lag_ms) -> dict:
    a = np.asarray(lag_ms)
    if a.size == 0:
        return {'n': 0, 'p50_ms': None, 'p99_ms': None, 'max_ms': None}
    return {'n': int(a.size), 'p50_ms': num(np.percentile(a, 50)), 'p99_ms': num(np.percentile(a, 99)),
            'max_ms': num(a.max())}


def analyse_bag(bag: Path, sc_fallback) -> dict:
    try:
        sc = B.bag_scenario(bag)
        sc_from = 'bag'
    except B.BagError:
        sc, sc_from = sc_fallback, 'scenario file'
    dt, K, D, cams = sc.dt_s, sc.n_steps, sc.duration_s, list(sc.cameras)
    r = read_bag_series(bag, cams)
    # t0: the coordinator's realtime start on /clock; else from the attitude stamps (t0 + k dt)
    epochs = [s - round(k * dt * 1e9) for s, k in r['att_epoch']]
    t0_att = float(np.median(epochs)) * 1e-9 if epochs else None
    if r['clock_ns']:
        t0, t0_from = r['clock_ns'][0] * 1e-9, '/clock'
    elif t0_att is not None:
        t0, t0_from = t0_att, 'attitude stamps'
    else:
        all_t = [v[0] for v in r['log_ns'].values() if v]
        t0, t0_from = (min(all_t) * 1e-9 if all_t else 0.0), 'first log time'
    out = {'scenario_from': sc_from, 'scenario': sc.name, 'dt_s': dt, 'steps': K, 'duration_s': D,
           'cameras': cams, 't0_unix_s': t0, 't0_from': t0_from,
           't0_attitude_minus_clock_ms': num((t0_att - t0) * 1e3) if t0_att is not None and t0_from == '/clock'
           else None,
           'counts': {t: len(v) for t, v in r['log_ns'].items()}}

    # ---- dropped messages by sequence number
    drops = {}
    for topic, first in PER_STEP.items():
        if topic in r['seq']:
            drops[topic] = {'field': 'step', **seq_stats(r['seq'][topic], first, first + K - 1)}
    for c in cams:
        topic = T.centroid_topic(c)
        published = r['frames'].get(c)
        last = (published - 1) if published else None
        drops[topic] = {'field': 'frame_seq', 'frames_published': published,
                        **seq_stats(r['seq'].get(topic, []), 0, last)}
    ack_drops = {c: {'field': 'step', **seq_stats(r['acks'].get(c, []), 0, K - 1)} for c in cams}
    out['dropped'] = drops
    out['camera_acks'] = ack_drops

    # ---- rates, first / last 10 % of the run vs nominal
    nominal, mean = {}, {}
    for topic in PER_STEP:
        nominal[topic] = 1.0 / dt
    for c in cams:
        p = sc.ros_parameters(c)
        nominal[T.centroid_topic(c)] = float(p['rate_hz'])
        mean[T.centroid_topic(c)] = camera_mean_rate_hz(p)
    nominal[T.LOCKSTEP_ACK] = len(cams) / dt
    edges = t0 + D * np.linspace(0.0, 1.0, 11)
    rates = {}
    for topic, v in r['log_ns'].items():
        if len(v) < 10:
            continue
        t = np.sort(np.asarray(v, np.int64)) * 1e-9
        first = rate_hz(t[(t >= t0) & (t < t0 + WINDOW * D)])
        last = rate_hz(t[(t >= t0 + (1 - WINDOW) * D) & (t <= t0 + D)])
        whole = rate_hz(t[(t >= t0) & (t <= t0 + D)])
        dec = [rate_hz(t[(t >= a) & (t < b)]) for a, b in zip(edges[:-1], edges[1:])]
        nom = nominal.get(topic)
        rates[topic] = {
            'nominal_hz': nom, 'mean_draw_hz': mean.get(topic), 'first_hz': num(first), 'last_hz': num(last),
            'whole_hz': num(whole), 'deciles_hz': [num(x) for x in dec],
            'drift_percent': num(100.0 * (last - first) / first) if first and last else None,
            'first_vs_nominal_percent': num(100.0 * (first - nom) / nom) if first and nom else None,
            'last_vs_nominal_percent': num(100.0 * (last - nom) / nom) if last and nom else None,
            'whole_vs_nominal_percent': num(100.0 * (whole - nom) / nom) if whole and nom else None,
            'last_vs_mean_draw_percent': num(100.0 * (last - mean[topic]) / mean[topic])
            if last and topic in mean else None,
        }
    out['rates'] = rates

    # ---- lag per step: log time of message(k) - (t0 + k dt), first vs last 10 % of the steps
    lags = {}
    for topic, first in PER_STEP.items():
        if not r['seq'].get(topic):
            continue
        s = np.asarray(r['seq'][topic], np.int64) - first          # the step whose deadline it answers
        lt = np.asarray(r['log_ns'][topic], np.int64)
        _, idx = np.unique(s, return_index=True)                   # first arrival of each step
        s, lt = s[idx], lt[idx]
        lag = (lt * 1e-9 - (t0 + s * dt)) * 1e3
        a, b = s < WINDOW * K, s >= (1 - WINDOW) * K
        bins = np.minimum((s * 10) // max(K, 1), 9)
        med = [(float(np.median(lag[bins == i])), (i + 0.5) * D / 10) for i in range(10) if np.any(bins == i)]
        trend = (float(np.polyfit([m[1] / 3600.0 for m in med], [m[0] for m in med], 1)[0])
                 if len(med) >= 3 else None)
        lags[topic] = {'start': lag_window(lag[a]), 'end': lag_window(lag[b]), 'all': lag_window(lag),
                       'decile_p50_ms': [num(m[0]) for m in med], 'trend_ms_per_h': num(trend)}
    out['lag'] = lags
    return out


# ---------------------------------------------------------------- report

def fmt(x, spec='.2f', width=8, none='-'):
    return f'{format(x, spec) if x is not None else none:>{width}}'


def print_report(res: dict) -> None:
    s = res.get('summary') or {}
    print(f"\nsoak: {res['scenario']} realtime, {res['duration_s']:g} s requested "
          f"(fgs run exit {res['fgs_run_exit_code']}"
          + (f", summary exit {s.get('exit_code')}" if s else '') + ')')
    if s:
        rec = s.get('recorder') or {}
        print(f"  sim {s.get('sim_s', 0):.2f} s in {s.get('run_wall_s') or 0:.2f} wall-s "
              f"({(s.get('sim_s_per_wall_s') or 0):.4f}x real time); {s.get('total_wall_s') or 0:.1f} s with "
              f"start-up and stop; graph connected in {s.get('graph_connect_s') or float('nan'):.1f} s; "
              f"recorder {rec.get('why', '?')}, {rec.get('flushes', '?')} flushes")
        how = ', '.join(f"{n} {v.get('returncode')}/{v.get('stopped_by') or '-'}"
                        for n, v in (s.get('exit_status') or {}).items())
        print(f'  node exit code / stopped by: {how}')
        if s.get('message'):
            print(f"  message: {s['message']}")
    if res.get('run_dir'):
        print(f"  run folder {res['run_dir']} (bag, logs, summary.json, soak.json)")
    for line in res.get('launcher_stderr') or []:
        print(f'  fgs run: {line}')

    mem = res.get('memory') or {}
    n_samples = max((v.get('samples', 0) for v in mem.values()), default=0)
    sampled = max((v.get('sampled_s') or 0 for v in mem.values()), default=0)
    print(f'\nmemory (RSS) and CPU per process: {n_samples} samples over {sampled:.0f} s, '
          f'every {res["sample_s"]:g} s')
    print('  process           pid  RSS start    end   peak  growth  growth/h   fit/h  threads    CPU')
    print('                              [MB]   [MB]   [MB]    [MB]    [MB/h]  [MB/h]         [% core]')
    order = sorted(mem, key=lambda n: (n == LAUNCHER, n))
    for n in order:
        v = mem[n]
        if not v.get('samples'):
            print(f"  {n:<15} {v['pid']:>6}  (no sample)")
            continue
        print(f"  {n:<15} {v['pid']:>6} {fmt(v['rss_start_mb'], '.1f', 9)} {fmt(v['rss_end_mb'], '.1f', 6)} "
              f"{fmt(v['rss_peak_mb'], '.1f', 6)} {fmt(v['growth_mb'], '+.2f', 7)} {fmt(v['growth_mb_per_h'], '+.1f', 9)} "
              f"{fmt(v['fit_mb_per_h_after_warmup'], '+.1f', 7)} {v['threads_start']:>4}>{v['threads_end']:<3} "
              f"{fmt(v['cpu_mean_percent'], '.1f', 6)}")
    tot = [v for n, v in mem.items() if v.get('samples')]
    if tot:
        print(f"  {'total':<15} {'':>6} {sum(v['rss_start_mb'] for v in tot):9.1f} {sum(v['rss_end_mb'] for v in tot):6.1f}"
              f" {'':>6} {sum(v['growth_mb'] for v in tot):+7.2f} {'':>9} {'':>7} {'':>8} "
              f"{sum(v['cpu_mean_percent'] or 0 for v in tot):6.1f}")

    b = res.get('bag')
    if not b:
        print(f"\nbag: not analysed ({res.get('bag_error', 'no bag')})")
        return
    print(f"\ndropped messages by sequence number (bag {b['counts'] and sum(b['counts'].values())} messages; "
          f"K = {b['steps']} steps):")
    print('  topic            field       expected  received  missing (head/tail)  gaps  largest   dup   ooo')
    rows = [(label(t), v) for t, v in b['dropped'].items()] + [(f'ack {c}', v) for c, v in b['camera_acks'].items()]
    for name, v in rows:
        ht = f"({v['missing_head']}/{v['missing_tail']})"
        print(f"  {name:<16} {v['field']:<10} {v['expected']:>9} {v['received']:>9} {v['missing']:>8} {ht:<11}"
              f"{v['gaps']:>5} {v['largest_gap']:>8} {v['duplicates']:>5} {v['out_of_order']:>5}")
    print('  (centroid expected: frames the camera says it published, on /fgs/lockstep/ack; ack <camera>: the '
          'steps whose PlantTruth the camera received)')

    print(f"\nrates from the bag's log times, first / last {100 * WINDOW:.0f} % of the run "
          f"(t0 from {b['t0_from']}):")
    print('  topic              nominal     mean    first     last    whole   drift  last-nom')
    print('                        [Hz]     [Hz]     [Hz]     [Hz]     [Hz]     [%]       [%]')
    for t, v in b['rates'].items():
        if v['nominal_hz'] is None:
            continue
        print(f"  {label(t):<16} {fmt(v['nominal_hz'], '.2f', 9)} {fmt(v['mean_draw_hz'], '.2f')} "
              f"{fmt(v['first_hz'], '.3f')} {fmt(v['last_hz'], '.3f')} {fmt(v['whole_hz'], '.3f')} "
              f"{fmt(v['drift_percent'], '+.2f', 7)} {fmt(v['last_vs_nominal_percent'], '+.2f', 9)}")
    print('  (mean: the camera\'s average drawn rate 1/E[1/f]; drift: last vs first window)')

    print(f"\nlag: log time of message(k) - (t0 + k dt), first / last {100 * WINDOW:.0f} % of the steps [ms]:")
    print('  topic             start p50   p99      end p50   p99      max  trend [ms/h]')
    for t, v in b['lag'].items():
        print(f"  {label(t):<16} {fmt(v['start']['p50_ms'], '.2f', 10)} {fmt(v['start']['p99_ms'], '.2f', 7)} "
              f"{fmt(v['end']['p50_ms'], '.2f', 12)} {fmt(v['end']['p99_ms'], '.2f', 7)} "
              f"{fmt(v['all']['max_ms'], '.1f', 8)} {fmt(v['trend_ms_per_h'], '+.2f', 13)}")
    print('  (attitude: the plant step lag; FSM state(k+1) against the deadline of step k)')
    if b.get('t0_attitude_minus_clock_ms') is not None:
        print(f"  t0 from the attitude stamps - t0 on /clock: {b['t0_attitude_minus_clock_ms']:.3f} ms")


# ---------------------------------------------------------------- main

def _sigterm(signum, frame):
    raise KeyboardInterrupt


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--duration-s', type=float, default=1800.0, help='run length [s] (default 1800: 30 min)')
    ap.add_argument('--scenario', type=Path, default=SCENARIO, help='scenario YAML (default superbit_multi)')
    ap.add_argument('--out', type=Path, help='run folder to keep (default: a temporary one, removed)')
    ap.add_argument('--json', type=Path, help='write every figure here')
    ap.add_argument('--sample-s', type=float, default=10.0, help='memory / CPU sample period [s] (default 10)')
    args = ap.parse_args(argv)
    if not (args.duration_s > 0 and math.isfinite(args.duration_s)):
        ap.error('--duration-s: expected a positive number')
    if not (args.sample_s > 0 and math.isfinite(args.sample_s)):
        ap.error('--sample-s: expected a positive number')
    scenario = args.scenario if args.scenario.is_absolute() else (Path.cwd() / args.scenario)
    try:
        sc = load_scenario(scenario, duration_s=args.duration_s, time_mode='realtime')
    except (OSError, ValueError) as exc:
        print(f'soak: {exc}', file=sys.stderr)
        return 2
    signal.signal(signal.SIGINT, signal.default_int_handler)   # also where SIGINT was inherited as ignored
    signal.signal(signal.SIGTERM, _sigterm)   # SIGTERM: like Ctrl-C, the run is stopped and what it recorded reported
    tmp = None
    if args.out is None:
        tmp = Path(tempfile.mkdtemp(prefix='fgs-soak-'))
        run_dir = tmp / 'run'
    else:
        run_dir = args.out if args.out.is_absolute() else Path.cwd() / args.out
    res = {'scenario': sc.name, 'scenario_file': str(scenario), 'duration_s': args.duration_s,
           'sample_s': args.sample_s, 'run_dir': str(run_dir) if tmp is None else None,
           'started': time.strftime('%Y-%m-%dT%H:%M:%S'), 'host_cpus': os.cpu_count()}
    try:
        rc, sampler, timing, launcher = run_graph(scenario, run_dir, args.duration_s, args.sample_s)
        res.update(fgs_run_exit_code=rc, fgs_run_command=launcher.cmd, timing=timing,
                   launcher_stdout=launcher.out, launcher_stderr=launcher.err, memory=sampler.report())
        try:
            res['summary'] = json.loads((run_dir / 'summary.json').read_text())
        except (OSError, ValueError) as exc:
            res['summary'] = None
            res['summary_error'] = str(exc)
        bag = run_dir / 'bag'
        if bag.exists():
            log(f'reading the bag ({sum(f.stat().st_size for f in bag.iterdir()) / MB:.0f} MB) ...')
            t = time.monotonic()
            try:
                res['bag'] = analyse_bag(bag, sc)
            except Exception as exc:  # noqa: BLE001 - a bag that cannot be read is a result too
                res['bag'] = None
                res['bag_error'] = f'{type(exc).__name__}: {exc}'
            log(f'bag read in {time.monotonic() - t:.1f} s')
        else:
            res['bag'] = None
            res['bag_error'] = 'no bag (the run did not start)'
        print_report(res)
        text = json.dumps(res, indent=2, default=str)
        if args.json:
            args.json.write_text(text)
        if tmp is None and run_dir.is_dir():
            (run_dir / 'soak.json').write_text(text)
    except KeyboardInterrupt:
        log('interrupted')
        return 130
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
    if rc != 0:
        return rc if 0 < rc < 256 else 1
    summary_code = (res.get('summary') or {}).get('exit_code', 1)
    if summary_code != 0 or res.get('bag') is None:
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
