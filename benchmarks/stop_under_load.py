"""An orderly stop, again and again, with both cores kept busy: does every node stop on SIGINT?

Each run starts ``fgs run`` (superbit_single, 120 s, lockstep by default), waits for the
coordinator's first PROGRESS line, sends ``fgs run`` SIGTERM (or SIGINT) and reads its
``summary.json``: every node must have exited 0 on the SIGINT the launcher sent it. A node
that needed more (``stuck_nodes``) is printed with the Python stacks its log holds (the
launcher asks for them with SIGUSR1 before it escalates). Busy-loop processes (``--load``,
one per CPU by default) run beside it the whole time.

Run:  . ros2_ws/env.sh && python benchmarks/stop_under_load.py [--runs 50] [--mode lockstep|realtime]
      [--signal TERM|INT] [--load N]

Exit status: 0 when every run stopped in order, 1 otherwise.
"""
from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SCENARIO = REPO / 'scenarios' / 'superbit_single.yaml'


def _busy() -> None:
    while True:
        pass


def _wait(pred, timeout_s: float, poll_s: float = 0.05) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(poll_s)
    return pred()


def one_run(out: Path, *, mode: str, sig: int) -> dict:
    """One ``fgs run`` stopped by ``sig`` once it makes progress: its summary (or why there is none)."""
    cmd = [sys.executable, '-m', 'fgs_nodes.cli', 'run', str(SCENARIO), '--out', str(out), '--duration-s', '120',
           '--quiet', '--time-mode', mode]
    env = {k: v for k, v in os.environ.items() if k != 'ROS_DOMAIN_ID'}   # a free domain is leased per run
    p = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    log = out / 'logs' / 'lockstep_clock.log'
    progress = (lambda: log.is_file() and 'PROGRESS' in log.read_text()) if mode == 'lockstep' else (
        lambda: (out / 'logs' / 'recorder.log').is_file() and (out / 'bag').is_dir())
    try:
        if not _wait(lambda: progress() or p.poll() is not None, 120):
            return {'error': 'no progress within 120 s'}
        if mode == 'realtime':
            time.sleep(2.0)   # let it run a moment: the realtime graph has no PROGRESS line to wait for
        if p.poll() is not None:
            return {'error': f'fgs run ended before the signal: {p.returncode}', 'stderr': p.stderr.read().decode()}
        p.send_signal(sig)
        if not _wait(lambda: p.poll() is not None, 90):
            os.killpg(p.pid, signal.SIGKILL)
            return {'error': 'fgs run did not end within 90 s of the signal'}
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    try:
        s = json.loads((out / 'summary.json').read_text())
    except (OSError, ValueError) as exc:
        return {'error': f'no summary.json: {exc}', 'stderr': p.stderr.read().decode()}
    bad = {n: st for n, st in s['exit_status'].items() if st != {'returncode': 0, 'stopped_by': 'SIGINT'}}
    return {'exit_code': s['exit_code'], 'bad': bad, 'stuck': s.get('stuck_nodes', {})}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--runs', type=int, default=50, help='how many stops (default 50)')
    ap.add_argument('--mode', choices=['lockstep', 'realtime'], default='lockstep')
    ap.add_argument('--signal', choices=['TERM', 'INT'], default='TERM', help="the signal sent to fgs run")
    ap.add_argument('--load', type=int, default=os.cpu_count(), help='busy-loop processes beside it (default: one per CPU)')
    ap.add_argument('--keep', type=Path, help='keep each run folder under this folder')
    a = ap.parse_args(argv)
    sig = getattr(signal, f'SIG{a.signal}')
    load = [multiprocessing.Process(target=_busy, daemon=True) for _ in range(a.load)]
    for w in load:
        w.start()
    failed = 0
    t0 = time.monotonic()
    try:
        with tempfile.TemporaryDirectory(prefix='fgs-stop-') as tmp:
            root = a.keep or Path(tmp)
            for i in range(1, a.runs + 1):
                out = root / f'run{i:03d}'
                r = one_run(out, mode=a.mode, sig=sig)
                ok = 'error' not in r and r['exit_code'] == 130 and not r['bad'] and not r['stuck']
                failed += not ok
                print(f'run {i:3d}/{a.runs}: {"ok" if ok else "FAILED"}  {time.monotonic() - t0:6.0f} s'
                      + ('' if ok else f'  {json.dumps(r)}'), flush=True)
                for name, st in ({} if ok else r.get('stuck', {})).items():
                    text = Path(st['log']).read_text(errors='replace')
                    at = text.find('(most recent call first)')
                    print(f'--- {name}: {st["log"]}\n' + (text[max(0, at - 200):at + 4000] if at >= 0 else text[-3000:]))
    finally:
        for w in load:
            w.terminate()
    print(f'{a.runs - failed}/{a.runs} orderly stops ({a.mode}, SIG{a.signal}, {a.load} busy processes beside it)')
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
