"""The scripts of examples/ run as documented, ``python examples/NAME.py`` from the repository root, here with
shorter runs (their options): each exits 0 and prints its figures with units; every script is run here and
named in docs/usage.md."""
import re
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import REPO_ROOT

REPO = Path(REPO_ROOT)
EXAMPLES = REPO / 'examples'

#: script: (options that shorten it, what its output must hold: regular expressions)
RUNS = {
    'graph_metrics.py': (['--duration-s', '3'], [
        r'superbit_multi on the node graph: 3\.0 s simulated in [0-9.]+ s wall',
        r'sigma_sci, science-field image motion, rms: +0\.\d{4} arcsec',
        r'fsc1 guide-star residual, rms: +0\.\d{4} arcsec',
        r'FSM tilt command, rms: +\d+\.\d{4} urad',
        r'reference engine, same scenario: sigma_sci 0\.\d{4} arcsec \(equal, bit for bit\)']),
    'compare_estimators.py': (['--duration-s', '5', '--seeds', '1:2'], [
        r'decay 0\.25 s: sigma_sci 0\.\d{4} arcsec \(min 0\.\d{4}, max 0\.\d{4}\); guide-star residuals '
        r'\[arcsec rms\]: fsc1 0\.\d{4}, fsc2 0\.\d{4}',
        r'decay 2 s against decay 0\.25 s: sigma_sci [+-]\d+\.\d\d % \(per seed: [+-]\d+\.\d\d %, [+-]\d+\.\d\d %\); '
        r'2 seeds of 5 s']),
    'sweep_gain.py': (['--duration-s', '5', '--gains', '0.5,3', '--workers', '1'], [
        r'\n +0\.5 +0\.\d{4} arcsec +0\.\d{4} arcsec\n',            # guided at gain_scale 0.5, both modes
        r'\n +3 +\d+\.\d{4} arcsec unstable +\d+\.\d{4} arcsec unstable\n',
        r'multi-star: largest stable gain_scale 0\.5',
        r'4 points of 5 s in .*: points\.csv, points\.parquet, summary\.json, sweep\.png']),
}


def test_every_example_is_run_here_and_documented():
    scripts = sorted(p.name for p in EXAMPLES.glob('*.py'))
    assert scripts == sorted(RUNS)
    usage = (REPO / 'docs' / 'usage.md').read_text(encoding='utf-8')
    for name in scripts:
        assert f'python examples/{name}' in usage, f'{name} is not in docs/usage.md'
        assert f'python examples/{name}' in (EXAMPLES / name).read_text(), f'{name}: its docstring says how to run it'


@pytest.mark.parametrize('name', sorted(RUNS))
def test_an_example_runs_and_prints_its_figures(name, tmp_path):
    options, expected = RUNS[name]
    if '--out' in (EXAMPLES / name).read_text():
        options = options + ['--out', str(tmp_path / 'out')]
    r = subprocess.run([sys.executable, f'examples/{name}', *options], cwd=REPO, capture_output=True, text=True,
                       timeout=220)
    assert r.returncode == 0, f'{name} exited {r.returncode}\n{r.stdout}\n{r.stderr[-3000:]}'
    for pattern in expected:
        assert re.search(pattern, r.stdout), f'{name}: no {pattern!r} in\n{r.stdout}'
    assert 'Traceback' not in r.stderr, r.stderr


@pytest.mark.parametrize('name,options,message', [
    ('compare_estimators.py', ['--duration-s', 'nan'], "argument --duration-s: expected a finite number, got 'nan'"),
    ('sweep_gain.py', ['--gains', '-1'], 'fsm_controller.gain_scale: expected >= 0.0, got -1.0'),
])
def test_an_example_refuses_bad_options(name, options, message, tmp_path):
    r = subprocess.run([sys.executable, str(EXAMPLES / name), *options], cwd=tmp_path, capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 2 and message in r.stderr and 'Traceback' not in r.stderr, r.stderr
    assert not any(tmp_path.iterdir()), 'nothing ran'

