"""nodes.signals: a burst of SIGTERM/SIGINT never deadlocks a node's handler.

The handler once set a ``threading.Event``; ``Event.set`` takes a lock, and a second signal landing
inside it re-entered the handler, which then waited for that lock forever: a node that got the
parent-death SIGTERM right after another signal never exited (an orphan). A child process installs
the nodes' handler, busy-loops for 0.5 s and exits; it is sent 3000 SIGTERMs at once. The old handler
hung in 1 to 8 of 10 such trials, depending on the load."""
import os
import signal
import subprocess
import sys

import pytest

CHILD = r'''
import time
from fgs_nodes.nodes import signals
signals.watch_signals()
print("ready", flush=True)
t_end = time.monotonic() + 0.5
while time.monotonic() < t_end:
    pass
print("signalled" if signals._SIGNALLED.is_set() else "not signalled", flush=True)
'''


@pytest.mark.parametrize('trial', range(8))
def test_a_burst_of_sigterm_never_deadlocks_the_handler(trial):
    p = subprocess.Popen([sys.executable, '-c', CHILD], stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == 'ready'
        for _ in range(3000):
            try:
                os.kill(p.pid, signal.SIGTERM)
            except ProcessLookupError:
                break
        out, _ = p.communicate(timeout=20)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 0 and out.strip() == 'signalled'
