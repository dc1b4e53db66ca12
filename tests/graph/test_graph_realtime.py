"""Node graph in realtime (wall clock) over 15 s: emulated rates within 2 % and
sigma_sci within 10 % of the reference engine's. ~20 s; skip with FGS_SKIP_REALTIME=1
(or deselect with -m 'not realtime'). benchmarks/graph.py runs longer realtime stretches."""
import os

import numpy as np
import pytest

from conftest import REPO_ROOT

from fgs_nodes import bag as B
from fgs_nodes.evaluate import bagmetrics
from fgs_nodes import topics as T
from fgs_nodes.core.engine import run
from fgs_nodes.graph.run import run_scenario

DURATION_S = 15.0   # [s] 1500 steps, ~120 FSC1 and ~280 FSC2 frames (a rate's end-point error of 0.1 s is 0.7 %)

pytestmark = [pytest.mark.realtime,
              pytest.mark.skipif(os.environ.get('FGS_SKIP_REALTIME') == '1', reason='FGS_SKIP_REALTIME=1')]


def _rate(stamps_ns):
    t = np.asarray(stamps_ns, float) * 1e-9
    return (len(t) - 1) / (t[-1] - t[0])


def test_realtime_rates_and_sigma(tmp_path, ros_domain):
    s = run_scenario(f'{REPO_ROOT}/scenarios/superbit_multi.yaml', out_dir=tmp_path / 'rt', time_mode='realtime',
                     domain_id=ros_domain, duration_s=DURATION_S, progress=False)
    assert s.ok, s.message
    sc = B.bag_scenario(s.bag_path)
    ref = run(sc)
    raw = B.raw_messages(s.bag_path)   # realtime: log time = receive wall time
    K = len(ref.t_s)
    # the 100 Hz loop: simulated steps per wall second (steps from absolute deadlines, not timer ticks)
    for topic in (T.ATTITUDE, T.PLANT_TRUTH, T.ESTIMATE, T.FSM_COMMAND):
        assert len(raw[topic]) >= 0.99 * K, topic
        assert _rate([x[0] for x in raw[topic]]) == pytest.approx(1.0 / sc.dt_s, rel=0.02), topic
    # cameras at their own asynchronous rates: frames per wall second vs the model's (engine) rate
    for cam, rec in ref.cameras.items():
        nominal = (len(rec.stamp_s) - 1) / (rec.stamp_s[-1] - rec.stamp_s[0])
        got = _rate([x[0] for x in raw[T.centroid_topic(cam)]])
        assert got == pytest.approx(nominal, rel=0.02), (cam, got, nominal)
        assert got == pytest.approx(sc.nodes[cam]['rate_hz'], rel=0.15), cam   # ~8 Hz / ~20 Hz with jitter
    gm, em = bagmetrics.evaluate(B.read_bag(s.bag_path), scenario=sc)[0], ref.metrics()
    assert gm['sigma_sci_arcsec'] == pytest.approx(em['sigma_sci_arcsec'], rel=0.10)
    # /clock is a clock in realtime too: t0 (the start), then the wall time every 0.1 s, increasing
    ticks = [B.stamp_ns(x[1]) * 1e-9 for x in raw[T.CLOCK]]
    assert all(b > a for a, b in zip(ticks, ticks[1:]))
    assert len(ticks) >= 0.9 * DURATION_S / 0.1 and _rate([x[0] for x in raw[T.CLOCK]]) == pytest.approx(10.0, rel=0.05)
