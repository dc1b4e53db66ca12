"""Where the suite's CPU goes: with ``FGS_TEST_CPU_CSV=<file>`` set, every test's wall time and CPU time
(its own process's, and the children it waited for in that test: graph nodes through the fork server,
CLI subprocesses) is appended to ``<file>`` as ``nodeid,wall_s,self_cpu_s,children_cpu_s`` (one line a
test, setup and teardown included; xdist workers append to the same file). Loaded by tests/conftest.py.

``python tests/helpers/cpu_log.py <file>`` prints the per-file totals, largest first.
"""
import os
import resource
import sys
import time
from collections import defaultdict

import pytest

ENV = 'FGS_TEST_CPU_CSV'


def _cpu(who):
    r = resource.getrusage(who)
    return r.ru_utime + r.ru_stime


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    t0, s0, c0 = time.monotonic(), _cpu(resource.RUSAGE_SELF), _cpu(resource.RUSAGE_CHILDREN)
    yield
    line = (f'{item.nodeid},{time.monotonic() - t0:.3f},{_cpu(resource.RUSAGE_SELF) - s0:.3f},'
            f'{_cpu(resource.RUSAGE_CHILDREN) - c0:.3f}\n')
    with open(os.environ[ENV], 'a', encoding='utf-8') as f:
        f.write(line)


def totals(path):
    """{file: [wall_s, self_cpu_s, children_cpu_s, tests]} from a log."""
    out = defaultdict(lambda: [0.0, 0.0, 0.0, 0])
    with open(path, encoding='utf-8') as f:
        for line in f:
            nodeid, wall, own, kids = line.rsplit(',', 3)
            row = out[nodeid.split('::')[0]]
            row[0] += float(wall)
            row[1] += float(own)
            row[2] += float(kids)
            row[3] += 1
    return dict(out)


if __name__ == '__main__':
    rows = sorted(totals(sys.argv[1]).items(), key=lambda kv: -(kv[1][1] + kv[1][2]))
    print(f'{"file":60s} {"tests":>5s} {"wall_s":>8s} {"cpu_s":>8s} {"self":>7s} {"children":>8s}')
    for name, (wall, own, kids, n) in rows:
        print(f'{name:60s} {n:5d} {wall:8.1f} {own + kids:8.1f} {own:7.1f} {kids:8.1f}')
    print(f'{"all":60s} {sum(r[3] for _, r in rows):5d} {sum(r[0] for _, r in rows):8.1f} '
          f'{sum(r[1] + r[2] for _, r in rows):8.1f}')
