"""Tunable parameters set at run time (issue 15): ``ros2 param set`` of a controller gain or an estimator
weight on a running lockstep graph is checked by the schema and the node's cross-key rules, applied from
the next step, and recorded (``/fgs/parameters/applied``, stamped with that step; the evaluation lists
it); a structural parameter is refused saying why.

The parameter client is this test's own rclpy context on the run's domain (the SetParameters service
``ros2 param set`` uses)."""
import json
import re
import sys
import time

import numpy as np
import pytest

from conftest import REPO_ROOT, wait_for

from fgs_nodes import bag as B
from fgs_nodes.core.engine import run
from fgs_nodes.evaluate import bagmetrics, report

SCENARIO = f'{REPO_ROOT}/scenarios/superbit_multi.yaml'


class ParamClient:
    def __init__(self, domain_id):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        self.rclpy = rclpy
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=int(domain_id))
        self.node = rclpy.create_node('param_client', context=self.ctx)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.clients = {}

    def set(self, node, name, value, timeout_s=20.0):
        """``(successful, reason)`` of setting ``/node``'s ``name`` to ``value``."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter
        c = self.clients.get(node)
        if c is None:
            c = self.clients[node] = self.node.create_client(SetParameters, f'/{node}/set_parameters')
        deadline = time.monotonic() + timeout_s
        while not c.service_is_ready():
            assert time.monotonic() < deadline, f'/{node}/set_parameters not available'
            self.ex.spin_once(timeout_sec=0.05)
        req = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
        fut = c.call_async(req)
        self.ex.spin_until_future_complete(fut, timeout_sec=timeout_s)
        r = fut.result().results[0]
        return r.successful, r.reason

    def close(self):
        self.node.destroy_node()
        self.ctx.try_shutdown()


def _applied(log):
    m = re.findall(r'applied from t = ([0-9.]+) s', log.read_text()) if log.is_file() else []
    return [float(x) for x in m]


def test_set_at_run_time_applies_from_the_next_step_and_is_recorded(tmp_path, procs, ros_env, ros_domain):
    run_dir = tmp_path / 'run'
    # 60 s at 3x real time: 20 wall seconds of run, its first PROGRESS line at 2 s, for the parameters to be set
    p = procs.start([sys.executable, '-m', 'fgs_nodes.cli', 'run', SCENARIO, '--out', run_dir, '--duration-s', '60',
                     '--max-speed', '3',
                     '--domain-id', ros_domain, '--quiet'], env=ros_env, name='fgs_run')
    clock_log, logs = run_dir / 'logs' / 'lockstep_clock.log', run_dir / 'logs'
    wait_for(lambda: (clock_log.is_file() and 'PROGRESS' in clock_log.read_text()) or p.popen.poll() is not None, 60,
             'the run to make progress')
    assert p.popen.poll() is None, 'fgs run ended early\n' + procs.describe()
    client = ParamClient(ros_domain)
    try:
        refused = {
            'negative gain': client.set('fsm_controller', 'kp_x_rad_per_mm', -1.0),
            'structural': client.set('fsm_controller', 'tau_s', 0.1),
            'weights summing to 0': client.set('estimator', 'weights', [0.0, 0.0]),
            'weights not pairing': client.set('estimator', 'weights', [1.0]),
            'a copy of a camera block': client.set('estimator', 'camera.fsc1.noise_px', 0.5),
        }
        ok_w = client.set('estimator', 'weights', [1.0, 3.0])
        wait_for(lambda: _applied(logs / 'estimator.log'), 30, 'the estimator to apply the weights')
        # the gain once the run is on past that step (paced, the loop waits at a /clock tick, where the controller
        # is still on the estimator's step): the coordinator's next PROGRESS line, 6 s of the run later
        n = clock_log.read_text().count('PROGRESS')
        wait_for(lambda: clock_log.read_text().count('PROGRESS') > n, 30, 'the run to go on')
        ok_g = client.set('fsm_controller', 'gain_scale', 2.0)
        wait_for(lambda: _applied(logs / 'fsm_controller.log'), 30, 'the controller to apply the gain')
    finally:
        client.close()
    wait_for(lambda: p.popen.poll() is not None, 120, 'fgs run to end\n' + procs.describe())
    assert p.popen.returncode == 0, procs.describe()
    assert ok_w == (True, '') and ok_g == (True, '')
    for what, (ok, reason) in refused.items():
        assert not ok, what
    print({k: v[1] for k, v in refused.items()})
    assert 'out of range Min: 0.0' in refused['negative gain'][1]   # the descriptor's range (from the schema)
    assert 'read-only' in refused['structural'][1] or 'structural' in refused['structural'][1]
    assert 'positive sum' in refused['weights summing to 0'][1]
    assert 'expected 2 values' in refused['weights not pairing'][1]

    data = B.read_bag(run_dir / 'bag')
    changes = data.parameter_changes
    assert [(c['node'], c['name'], c['value']) for c in changes] == [
        ('/estimator', 'weights', [1.0, 3.0]), ('/fsm_controller', 'gain_scale', 2.0)]
    sc = B.bag_scenario(run_dir / 'bag')
    ref = run(sc)
    k_e, k_c = (int(round(c['t_s'] / sc.dt_s)) for c in changes)
    assert 0 < k_e < k_c < sc.n_steps
    # the estimator: the engine's estimate up to step k_e - 1, the new weights from step k_e
    np.testing.assert_array_equal(data.estimate_mm[:k_e], ref.estimate_mm[:k_e])
    w = data.weights[k_e]
    assert not np.allclose(w, ref.weights[k_e]) and w[1] / w[0] == pytest.approx(3 * ref.weights[k_e][1] /
                                                                                   ref.weights[k_e][0], rel=1e-9)
    # the controller: tip = g (kp_y y + ki_y integral_y), with g = 1 up to step k_c - 1 and 2 from k_c on
    fc = sc.nodes['fsm_controller']
    for k, g in ((k_c - 1, 1.0), (k_c, 2.0), (k_c + 50, 2.0)):
        tip = g * (fc['kp_y_rad_per_mm'] * data.estimate_mm[k, 1] + fc['ki_y_rad_per_mm_s'] * data.integral_mm_s[k, 1])
        assert data.command_rad[k, 0] == pytest.approx(tip, rel=1e-12, abs=1e-18), (k, g)
    m, _ = bagmetrics.evaluate(data)
    assert [c['name'] for c in m['parameter_changes']] == ['weights', 'gain_scale']
    assert m['parameter_changes'][1]['t_run_s'] == pytest.approx(k_c * sc.dt_s, abs=1e-9)
    assert '| /fsm_controller | gain_scale | 2.0 |' in report.markdown_report(m, {}, tmp_path)
    summary = json.loads((run_dir / 'summary.json').read_text())
    assert summary['exit_code'] == 0
