"""``fgs run`` and the ROS domain: an exported ROS_DOMAIN_ID is used (and said), the run prints the
domain and the command to watch it, and a bad exported value is a clear error before anything starts; so is a bad ``--max-speed``."""
import json
import subprocess
import sys

import pytest

from conftest import REPO_ROOT

SCENARIO = f'{REPO_ROOT}/scenarios/superbit_single.yaml'


def _fgs(*args, env):
    return subprocess.run([sys.executable, '-m', 'fgs_nodes.cli', *map(str, args)], env=env, cwd=REPO_ROOT,
                          capture_output=True, text=True, timeout=120)


def test_an_exported_ros_domain_id_is_the_run_s_domain(tmp_path, ros_env):
    did = ros_env['ROS_DOMAIN_ID']
    r = _fgs('run', SCENARIO, '--out', tmp_path / 'run', '--duration-s', '1', env=ros_env)
    assert r.returncode == 0, r.stderr
    assert (f'ROS domain {did} (ROS_DOMAIN_ID from the environment; --domain-id N for another); watch it with: '
            f'ROS_DOMAIN_ID={did} ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ros2 topic hz /fgs/estimator/estimate/block '
            f'(lockstep: the estimates travel in blocks of steps)') in r.stderr
    assert json.loads((tmp_path / 'run' / 'summary.json').read_text())['domain_id'] == int(did)


def test_a_bad_exported_ros_domain_id_is_refused_before_anything_starts(tmp_path, ros_env):
    r = _fgs('run', SCENARIO, '--out', tmp_path / 'run', '--duration-s', '1', env={**ros_env, 'ROS_DOMAIN_ID': 'x7'})
    assert r.returncode == 2 and "ROS_DOMAIN_ID='x7' in the environment" in r.stderr, r.stderr
    assert 'Traceback' not in r.stderr and not (tmp_path / 'run').exists()


@pytest.mark.parametrize('args,message', [
    (['--max-speed', '0'], 'argument --max-speed: expected a number > 0'),
    (['--max-speed', '-1'], 'argument --max-speed: expected a number > 0'),
    (['--max-speed', 'nan'], 'argument --max-speed: expected a finite number'),
    (['--max-speed', '2', '--time-mode', 'realtime'], 'only in lockstep; this run is realtime'),
])
def test_a_bad_max_speed_is_refused_before_anything_starts(tmp_path, ros_env, args, message):
    r = _fgs('run', SCENARIO, '--out', tmp_path / 'run', '--duration-s', '1', *args, env=ros_env)
    assert r.returncode == 2 and message in r.stderr, r.stderr
    assert 'Traceback' not in r.stderr and not (tmp_path / 'run').exists()
