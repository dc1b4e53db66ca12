"""fgs_nodes.sweep and ``fgs sweep``: SPEC parsing, the plan (product, zip, links, modes, validation before
anything runs), Dask runs equal to the points run one by one (bit-equal), resumption, and the CLI with the
focal-plane-size preset."""
import json
import math
import subprocess
import sys

import pytest

from conftest import REPO_ROOT

from fgs_nodes import sweep as S
from fgs_nodes.core.scenario import from_document, parse_yaml

BASE = f'{REPO_ROOT}/scenarios/superbit_multi.yaml'


@pytest.mark.parametrize('text,values', [
    ('24:72:8', (24.0, 32.0, 40.0, 48.0, 56.0, 64.0, 72.0)),
    ('0.1:0.3:0.1', (0.1, 0.2, 0.30000000000000004)),
    ('1,2.5,3', (1, 2.5, 3)),
    ('[1.0, 4.0]', (1.0, 4.0)),
    ('[[1.0, 2.0], [3.0]]', ([1.0, 2.0], [3.0])),
    ('7', (7,)),
])
def test_values(text, values):
    assert S.parse_values(text) == values


@pytest.mark.parametrize('text,fragment', [
    ('nan', 'finite'), ('1,.inf', 'finite'), ('3:1:1', 'a <= b'), ('1:2:0', 'step > 0'), ('a:b:c', 'numbers'),
    ('[]', 'non-empty'),
])
def test_bad_values_are_refused(text, fragment):
    with pytest.raises(S.SweepError, match=fragment):
        S.parse_values(text)


@pytest.mark.parametrize('text,link', [
    ('fsc2.position_y_mm=-fsc1.position_y_mm', S.Link('fsc2.position_y_mm', 'fsc1.position_y_mm', -1.0)),
    ('fsc2.position_y_mm=fsc1.position_y_mm', S.Link('fsc2.position_y_mm', 'fsc1.position_y_mm', 1.0)),
    ('optics_plant.science_extent_y_mm=0.5*optics_plant.science_extent_x_mm',
     S.Link('optics_plant.science_extent_y_mm', 'optics_plant.science_extent_x_mm', 0.5)),
    ('a.b=-2*c.d', S.Link('a.b', 'c.d', -2.0)),
])
def test_links(text, link):
    assert S.parse_link(text) == link


def test_plan_product_zip_links_and_modes():
    axes = [S.parse_set('fsc1.position_y_mm=20:40:10'), S.parse_set('optics_plant.science_extent_x_mm=30,40,50')]
    link = S.parse_link('fsc2.position_y_mm=-fsc1.position_y_mm')
    product = S.plan(BASE, axes, [link], seeds=(1, 2), duration_s=2.0)
    assert len(product) == 3 * 3 * 2 * 2 and len({p.key for p in product}) == len(product)
    zipped = S.plan(BASE, axes, [link], seeds=(1,), modes=('multi',), duration_s=2.0, zip_axes=True)
    assert [p.params for p in zipped] == [{'fsc1.position_y_mm': y, 'optics_plant.science_extent_x_mm': x}
                                         for y, x in ((20.0, 30), (30.0, 40), (40.0, 50))]
    for p in product:
        sc = from_document(parse_yaml(p.scenario_yaml))
        assert sc.nodes['fsc2']['position_y_mm'] == -sc.nodes['fsc1']['position_y_mm'] == -p.params['fsc1.position_y_mm']
        assert sc.seed == p.seed and sc.duration_s == 2.0 and sc.nodes['estimator']['mode'] == p.mode
        roles = (sc.nodes['fsc1']['role'], sc.nodes['fsc2']['role'])
        assert roles == (('estimator_input',) * 2 if p.mode == 'multi' else ('passive', 'active'))


@pytest.mark.parametrize('axes,fragment', [
    (['optics_plant.science_extent_x_mm=0,10'], 'science_extent_x_mm=0, seed 1, single: .*expected > 0'),
    (['fsc1.rate_hz=8,500'], 'rate_hz'),
    (['fsc9.rate_hz=8'], "no block 'fsc9'|not a parameter"),
    (['fsc1.colour=1'], 'not a parameter'),
])
def test_a_bad_point_is_refused_before_anything_runs(axes, fragment):
    with pytest.raises(S.SweepError, match=fragment):
        S.plan(BASE, [S.parse_set(a) for a in axes], seeds=(1,), duration_s=2.0)


def test_zip_needs_equal_lengths():
    with pytest.raises(S.SweepError, match='same number of values'):
        S.plan(BASE, [S.parse_set('fsc1.noise_px=0.1,0.2'), S.parse_set('fsc2.noise_px=0.1')], zip_axes=True)


@pytest.fixture(scope='module')
def small():
    """A small sweep: 2 values x 2 seeds x 2 modes, 5 s each."""
    return S.plan(BASE, [S.parse_set('optics_plant.science_extent_x_mm=36,54')], seeds=(1, 2), duration_s=5.0)


@pytest.mark.timeout(180)
def test_two_dask_workers_give_the_points_run_one_by_one(small, tmp_path):
    rows = S.run_sweep(small, tmp_path / 'sw', workers=2, log=None)
    assert [r['key'] for r in rows] == [p.key for p in small]
    for p, r in zip(small, rows):
        alone = S.run_point(p.scenario_yaml)
        assert r['sigma_sci_arcsec'] == alone['sigma_sci_arcsec'] and r['fsc_rms_arcsec'] == alone['fsc_rms_arcsec']
        assert math.isfinite(r['sigma_sci_arcsec'])
        assert from_document(parse_yaml(r['scenario_yaml'])).seed == p.seed   # any row re-runs alone
    paths = S.write_outputs(rows, ['optics_plant.science_extent_x_mm'], tmp_path / 'sw')
    assert paths['figure'].stat().st_size > 10_000
    summ = json.loads(paths['summary'].read_text())['points']
    assert [d['params'] for d in summ] == [{'optics_plant.science_extent_x_mm': v} for v in (36, 54)]
    assert all(d['single']['n'] == d['multi']['n'] == d['reduction_pct']['n'] == 2 for d in summ)
    header = paths['csv'].read_text().splitlines()[0].split(',')
    assert header[:4] == ['optics_plant.science_extent_x_mm', 'seed', 'mode', 'sigma_sci_arcsec']


@pytest.mark.timeout(180)
def test_an_interrupted_sweep_resumes_without_re_running_points(small, tmp_path):
    out = tmp_path / 'sw'
    first = S.run_sweep(small, out, workers=1, limit=3, log=None)
    assert len(first) == 3
    with open(out / S.RESULTS, 'a') as f:      # a killed sweep can leave a cut last line
        f.write('{"key": "cut')
    said = []
    rows = S.run_sweep(small, out, workers=1, log=said.append)
    assert said[0] == f'sweep: {len(small)} points, 3 already in {out}, {len(small) - 3} to run'
    assert [r['key'] for r in rows] == [p.key for p in small]
    again = S.run_sweep(small, out, workers=1, log=None)
    assert again == rows
    keys = [json.loads(line)['key'] for line in (out / S.RESULTS).read_text().splitlines() if line.endswith('}')]
    assert sorted(keys) == sorted(p.key for p in small), 'each point ran exactly once'


@pytest.mark.timeout(300)
def test_fgs_sweep_focal_plane_size_preset(tmp_path):
    out = tmp_path / 'fps'
    r = subprocess.run([sys.executable, '-m', 'fgs_nodes.cli', 'sweep', '--preset', 'focal-plane-size', '--points', '3',
                        '--seeds', '1', '--duration-s', '30', '--workers', '2', '--out', str(out)],
                       capture_output=True, text=True, timeout=280, cwd=REPO_ROOT)
    assert r.returncode == 0, r.stderr
    assert 'sweep points: 6/6 (100 %)' in r.stderr and 'ETA' in r.stderr
    summ = json.loads((out / 'summary.json').read_text())['points']
    halves = [d['params']['fsc1.position_y_mm'] for d in summ]
    assert halves == [20.3, 47.65, 75.0]
    red = [d['reduction_pct']['mean'] for d in summ]
    assert red[-1] > red[0] + 20, f'the benefit grows with focal-plane size: {red}'
    assert (out / 'sweep.png').is_file()
    # a finished sweep run again runs nothing
    r2 = subprocess.run([sys.executable, '-m', 'fgs_nodes.cli', 'sweep', '--preset', 'focal-plane-size', '--points',
                         '3', '--seeds', '1', '--duration-s', '30', '--out', str(out)],
                        capture_output=True, text=True, timeout=120, cwd=REPO_ROOT)
    assert r2.returncode == 0 and '6 already in' in r2.stderr and '0 to run' in r2.stderr, r2.stderr
