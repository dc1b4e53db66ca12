"""A graph run's result: :class:`RunSummary` and ``summary.json`` (message counts and rates, every node's exit,
what the nodes rejected), from what the recorder reported when it closed the bag, else from the bag."""
from __future__ import annotations

import json
import sys
from dataclasses import dataclass, field
from pathlib import Path

from .supervise import RECORDER_NODE

CONFLICT_CODE = 3  # exit code of a run refused because its domain is taken (claimed, or carrying another graph)


@dataclass
class RunSummary:
    """The result of :func:`run_scenario` (``data`` is ``summary.json``)."""
    run_dir: Path
    bag_path: Path
    exit_code: int
    failed: list = field(default_factory=list)
    message: str = ''
    data: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.exit_code == 0


def _counts(d) -> bool:
    """``d`` is ``{name: count}``, every count a non-negative int."""
    return isinstance(d, dict) and all(isinstance(n, int) and not isinstance(n, bool) and n >= 0 for n in d.values())


def recorder_report(events, procs) -> tuple[dict, dict] | None:
    """``(counts, rejections)`` from the recorder's ``RECORDER_DONE`` when it closed the bag (``complete`` or
    ``interrupted``, exit 0) and said both; else None (the bag is then read)."""
    done = events.get('recorder_done') or {}
    rec = next((p for p in procs if p.name == RECORDER_NODE), None)
    if rec is None or rec.poll() != 0 or done.get('why') not in ('complete', 'interrupted'):
        return None
    counts, rejections = done.get('counts'), done.get('rejections')
    if not (_counts(counts) and isinstance(rejections, dict)   # {node: {topic: {reason: n}}}
            and all(isinstance(by_topic, dict) and all(map(_counts, by_topic.values())) for by_topic in rejections.values())):
        return None   # not the report the recorder writes: the bag is read instead
    return counts, rejections


def summarise(sc, mode, run_dir, domain_id, procs, how, events, failed, message, interrupted, wall,
               progress, conflict=False, namespace='/', stacks=None) -> RunSummary:
    """The bag's topic counts and rejected messages (from the recorder's last report, else read from the bag),
    written to ``summary.json``; print the one-line result. A run refused
    for a domain conflict has no bag (its recorder never started, or its bag, which may hold the other
    graph's messages, is removed)."""
    import shutil

    from .. import bag as B
    exit_status = {p.name: {'returncode': p.poll(), 'stopped_by': how.get(p.name)} for p in procs}
    stacks = dict(stacks or {})   # nodes that did not stop on a signal: where their Python stacks are
    if stacks:
        message = '; '.join([message] * bool(message) + [
            f'node {n} did not stop on {s["stage"]}: ' + (f'its Python stacks are in {s["log"]}' if s['dumped'] else
                                                         f'its log {s["log"]} got no Python stacks')
            for n, s in stacks.items()])
    bag_path = run_dir / 'bag'
    counts, rejections = {}, None
    if conflict:
        if bag_path.exists():
            shutil.rmtree(bag_path, ignore_errors=True)
            message += '; its bag, which may hold the other graph\'s messages, was removed'
    elif (report := recorder_report(events, procs)) is not None:   # what the recorder wrote, as it said closing the bag
        counts, rejections = report
    else:
        try:
            counts = B.topic_counts(bag_path)
            rejections = B.read_rejections(bag_path)
        except Exception as exc:  # bag unreadable: report it
            message = (message + '; ' if message else '') + f'bag not readable: {exc}'
            failed = failed or ['recorder']
    cd = events.get('clock_done') or {}
    run_wall = cd.get('wall_s') or wall
    sim_s = cd.get('sim_s') or (events.get('progress') or {}).get('sim_s', 0.0)
    rates = {t: {'count': n, 'per_wall_s': n / run_wall if run_wall else None,
                 'per_sim_s': n / sim_s if sim_s else None} for t, n in counts.items()}
    code = 130 if interrupted else (CONFLICT_CODE if conflict else (1 if failed else 0))
    data = {
        'scenario': sc.name, 'seed': sc.seed, 'mode': mode, 'duration_s': sc.duration_s, 'dt_s': sc.dt_s,
        'domain_id': domain_id, 'namespace': namespace, 'sim_s': sim_s, 'run_wall_s': run_wall, 'total_wall_s': wall,
        'sim_s_per_wall_s': (sim_s / run_wall) if run_wall else None,
        'graph_connect_s': (events.get('connected') or {}).get('wait_s'),
        'topics': rates, 'exit_status': exit_status, 'stuck_nodes': stacks, 'failed_nodes': failed, 'message': message,
        'exit_code': code, 'bag': None if conflict else str(bag_path), 'recorder': events.get('recorder_done'),
        'cpu_affinity': {p.name: list(getattr(p, 'cpus', ())) for p in procs},   # as the OS had it at the start
        'conflict': events.get('conflict') if conflict else None,
        'stalled': events.get('stalled'),   # the coordinator's GRAPH_STALLED: the nodes silent past the liveness bound
        # every node reported silent (realtime with on_silent_node continue: the run carried on)
        'silent_nodes': (events.get('stalled') or {}).get('silent') or cd.get('silent_nodes') or [],
        # {node: {topic: {reason: n}}}: received messages each node rejected (its last /diagnostics)
        'input_rejections': rejections,
        'rejected_messages': (sum(n for t in rejections.values() for r in t.values() for n in r.values())
                              if rejections is not None else None),
    }
    try:   # atomic: a reader sees the whole summary or none; a full disk / read-only folder is reported
        B.atomic_write_text(run_dir / 'summary.json', json.dumps(data, indent=2, default=str))
    except OSError as exc:
        code = code or 1
        message = (message + '; ' if message else '') + f'summary.json not written: {exc.strerror or exc}'
        data.update(exit_code=code, message=message)
    if progress:
        rejected = data['rejected_messages']
        print(f'{sc.name} {mode}: ' + (f'FAILED: {message}' if code else
                                       f'{sim_s:.1f} sim-s in {run_wall:.1f} wall-s, bag {bag_path}'
                                       + (f'; {rejected} received messages rejected (summary.json: '
                                          'input_rejections)' if rejected else '')),
              file=sys.stderr, flush=True)
    return RunSummary(run_dir, bag_path, code, failed, message, data)
