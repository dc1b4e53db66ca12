"""fgs_nodes.loop.tune and ``fgs tune``: the margin constraint binds (a 12 dB request is met at the optimum,
which differs from the 6 dB one), a tuned scenario never scores worse than its start, the overlay is a scenario
``fgs run`` takes, and the tuned gains on the node graph in lockstep give the engine's σ̄_sci."""
import json

import pytest

from conftest import REPO_ROOT

from fgs_nodes.cli import main
from fgs_nodes.core.engine import run
from fgs_nodes.core.scenario import load_scenario
from fgs_nodes.loop.model import LoopError
from fgs_nodes.loop.tune import tune

SC = f'{REPO_ROOT}/scenarios'
SMALL = dict(duration_s=10.0, ratio_factors=(1.0, 4.0), gain_fractions=(0.5, 1.0), refine=2, sim_s=60.0)


@pytest.fixture(scope='module')
def tuned_3axis():
    """SuperBIT multi-star under the 3-axis disturbance (translation the loop rejects), 10 s runs, at 6 and 12 dB."""
    sc = load_scenario(f'{SC}/superbit_3axis_multi.yaml')
    return {gm: tune(sc, min_gm_db=gm, **SMALL) for gm in (6.0, 12.0)}


@pytest.mark.background   # the engine only: make test runs it at idle CPU priority
def test_the_gain_margin_constraint_binds(tuned_3axis):
    r6, r12 = tuned_3axis[6.0]['best'], tuned_3axis[12.0]['best']
    assert r12['margins']['gain_margin_db'] >= 12.0 - 1e-6 and r6['margins']['gain_margin_db'] >= 6.0 - 1e-6
    assert r6['margins']['gain_margin_db'] < 12.0            # the 6 dB optimum would break the 12 dB request
    assert r12['margins']['gain_margin_db'] == pytest.approx(12.0, abs=0.05)   # binding: at the limit
    assert r12['gain_factor'] < r6['gain_factor'] and r12['sigma_sci_arcsec'] > r6['sigma_sci_arcsec']
    for r in (r6, r12):
        assert r['margins']['phase_margin_deg'] >= 30.0 and all(r['margins'][ax]['stable'] for ax in 'xy')


@pytest.mark.background   # the engine only: make test runs it at idle CPU priority
def test_a_tuned_scenario_never_scores_worse_than_its_start(tuned_3axis):
    res = tuned_3axis[6.0]
    assert res['start_meets_margins'] and res['best']['sigma_sci_arcsec'] <= res['start']['sigma_sci_arcsec']
    assert not tuned_3axis[12.0]['start_meets_margins']    # the study's gains have 8.9 dB: the tuned ones lower them
    for res in tuned_3axis.values():
        ran = run(res['tuned_scenario'].with_overrides(duration_s=10.0)).metrics()['sigma_sci_arcsec']
        assert ran == res['best']['sigma_sci_arcsec']
        assert all(p['gain_margin_db'] >= res['min_gain_margin_db'] - 1e-6 for p in res['points'][1:])


@pytest.mark.background   # the engine only: make test runs it at idle CPU priority
def test_when_no_point_beats_the_start_the_start_is_kept():
    """Only lower gains on a grid that cannot reach the start: all worse than it on a translation disturbance."""
    sc = load_scenario(f'{SC}/superbit_3axis_multi.yaml')
    res = tune(sc, **{**SMALL, 'gain_fractions': (0.05, 0.1), 'refine': 0})
    assert res['best']['gain_factor'] == 1.0 and res['best']['sigma_sci_arcsec'] == res['start']['sigma_sci_arcsec']
    assert res['tuned_scenario'] is sc


@pytest.mark.background   # the engine only: make test runs it at idle CPU priority
def test_estimator_needs_multi_star():
    with pytest.raises(LoopError, match='must be multi'):
        tune(load_scenario(f'{SC}/superbit_single.yaml'), estimator=True, **SMALL)


def test_fgs_tune_overlay_runs_and_the_graph_gives_the_engines_sigma(tmp_path, capsys):
    out = tmp_path / 'tune'
    assert main(['tune', f'{SC}/superbit_multi.yaml', '--out', str(out), '--duration-s', '3', '--refine', '1',
                 '--estimator', '--ratios', '1,4', '--fractions', '0.5,1', '--schedule-s', '60',
                 '--graph-check']) == 0
    res = json.loads((out / 'tune.json').read_text())
    tuned = load_scenario(out / 'tuned.yaml')
    assert tuned.name == 'superbit_multi_tuned' and (out / 'tune.png').stat().st_size > 10000
    for k, v in res['best']['gains'].items():
        assert tuned.nodes['fsm_controller'][k] == pytest.approx(v, rel=1e-12)
    assert tuned.nodes['estimator']['decay_s'] == pytest.approx(res['best']['decay_s'], rel=1e-12)
    assert res['best']['sigma_sci_arcsec'] <= res['start']['sigma_sci_arcsec']
    assert res['graph_check']['equals_engine'], res['graph_check']
    assert 'node graph (lockstep)' in capsys.readouterr().out
