"""``--set PATH=VALUE`` of ``fgs run`` and ``fgs engine-record``: the overrides by path of
``Scenario.with_overrides`` (the paths of ``fgs sweep --set``); the run carries them, and a bad path or
value is one line naming it, exit 2, before anything starts."""
import subprocess
import sys

import pytest
import yaml

from conftest import REPO_ROOT

from fgs_nodes.core.engine import run
from fgs_nodes.core.scenario import load_scenario

SCENARIO = f'{REPO_ROOT}/scenarios/superbit_multi.yaml'


def _fgs(*args, env=None):
    return subprocess.run([sys.executable, '-m', 'fgs_nodes.cli', *map(str, args)], env=env, cwd=REPO_ROOT,
                          capture_output=True, text=True, timeout=120)


def test_fgs_run_carries_the_overrides(tmp_path, ros_env):
    r = _fgs('run', SCENARIO, '--out', tmp_path / 'run', '--duration-s', '1', '--quiet',
             '--set', 'estimator.decay_s=0.25', '--set', 'fsc1.noise_px=0.3', env=ros_env)
    assert r.returncode == 0, r.stderr
    doc = yaml.safe_load((tmp_path / 'run' / 'scenario.yaml').read_text())
    assert doc['estimator']['ros__parameters']['decay_s'] == 0.25
    assert doc['fsc1']['ros__parameters']['noise_px'] == 0.3 and doc['scenario']['duration_s'] == 1.0
    params = yaml.safe_load((tmp_path / 'run' / 'params' / 'estimator.yaml').read_text())
    assert params['/**']['ros__parameters']['decay_s'] == 0.25, 'the node is given the override'


def test_fgs_engine_record_runs_the_scenario_with_the_overrides(tmp_path):
    over = {'estimator.decay_s': 0.25, 'fsm_controller.gain_scale': 1.5}
    r = _fgs('engine-record', SCENARIO, '--out', tmp_path / 'bag', '--duration-s', '2',
             *[a for path, v in over.items() for a in ('--set', f'{path}={v}')])
    assert r.returncode == 0, r.stderr
    want = run(load_scenario(SCENARIO, over, duration_s=2.0)).metrics()['sigma_sci_arcsec']
    plain = run(load_scenario(SCENARIO, duration_s=2.0)).metrics()['sigma_sci_arcsec']
    assert f'(sigma_sci = {want:.4f} arcsec)' in r.stdout and f'{want:.4f}' != f'{plain:.4f}', r.stdout


@pytest.mark.parametrize('command,setting,message', [
    ('run', 'estimator.decay=1', "fgs run: error: estimator.decay: not a parameter of block 'estimator' "
                                 "(did you mean decay_s?)"),
    ('run', 'estimatr.decay_s=1', "estimatr.decay_s: no block 'estimatr' in the scenario"),
    ('run', 'estimator.decay_s=fast', "estimator.decay_s: expected a number, got 'fast'"),
    ('run', 'estimator.decay_s=nan', "argument --set: 'nan': expected a finite number"),
    ('run', 'estimator.decay_s', "argument --set: 'estimator.decay_s': expected PATH=VALUE"),
    ('engine-record', 'fsc1.noise_px=-1', 'fgs engine-record: error: fsc1.noise_px: expected >= 0.0, got -1.0'),
    ('engine-record', 'duration_s=inf', "argument --set: 'inf': expected a finite number"),
])
def test_a_bad_override_is_one_line_before_anything_starts(command, setting, message, tmp_path):
    r = _fgs(command, SCENARIO, '--out', tmp_path / 'out', '--set', setting)
    assert r.returncode == 2 and message in r.stderr, r.stderr
    assert 'Traceback' not in r.stderr and not (tmp_path / 'out').exists()
    if 'argument --set' not in message:
        assert len(r.stderr.strip().splitlines()) == 1, r.stderr
