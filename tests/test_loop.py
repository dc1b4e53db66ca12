"""fgs_nodes.loop and ``fgs loop``: the linear model of a loop with a closed form (pure integrator plus delay)
gives the textbook margins; the sensitivity measured on a broadband SuperBIT multi-star engine run agrees with
the model's across the coherent band (and a model with other gains does not); the command's outputs and its
refusals."""
import json
import math

import numpy as np
import pytest

from conftest import REPO_ROOT

from fgs_nodes.cli import main
from fgs_nodes.core.engine import run
from fgs_nodes.core.scenario import load_scenario
from fgs_nodes.loop.analysis import margins
from fgs_nodes.loop.measure import broadband_scenario, estimate_s, summary
from fgs_nodes.loop.model import LoopError, build_loop

pytestmark = pytest.mark.background   # CPU only: make test runs it at idle CPU priority all along

SC = f'{REPO_ROOT}/scenarios'
LATENCY_S = 0.1
KI = {'x': 2e-4, 'y': 1e-4}


def integrator_plus_delay():
    """FSC2 alone at exactly 100 Hz with a 0.1 s latency, no proportional gain, an FSM of 1 µs, the uniform
    projection: L(z) = K Δt z^-D / (z - 1), K = |B| κi, D = 10, i.e. K e^(-sτ)/s with τ = (D + 1/2) Δt (the
    integral takes the current sample, so the FSM's step and the PI's z cancel; half a step is the hold's)."""
    return load_scenario(f'{SC}/superbit_single.yaml', {
        'optics_plant.projection': 'uniform', 'fsm_controller.tau_s': 1e-6,
        'fsm_controller.kp_x_rad_per_mm': 0.0, 'fsm_controller.kp_y_rad_per_mm': 0.0,
        'fsm_controller.ki_x_rad_per_mm_s': KI['x'], 'fsm_controller.ki_y_rad_per_mm_s': KI['y'],
        'fsc2.rate_hz': 100.0, 'fsc2.rate_sigma_hz': 0.0, 'fsc2.processing_latency_s': LATENCY_S})


@pytest.mark.parametrize('axis', ['x', 'y'])
def test_integrator_plus_delay_gives_the_textbook_margins(axis):
    import control as ct
    model = build_loop(integrator_plus_delay(), sim_s=20.0)
    k = model.kernels[1]
    assert k.latency_steps == 10 and k.weight == pytest.approx(1.0) and k.mean_age_s == pytest.approx(LATENCY_S)
    K = abs(model.axes[axis].plant_mm_per_rad[1]) * KI[axis]          # [1/s]
    tau = (10 + 0.5) * model.dt_s
    m = margins(model, axis)
    assert m['phase_margin_deg'] == pytest.approx(90.0 - math.degrees(K * tau), abs=0.5)
    assert m['gain_margin_db'] == pytest.approx(20 * math.log10(math.pi / (2 * K * tau)), abs=0.1)
    assert m['crossover_hz'] == pytest.approx(K / (2 * math.pi), rel=1e-3)
    assert m['phase_crossover_hz'] == pytest.approx(1 / (4 * tau), rel=1e-6)
    assert m['stable']
    # python-control on the same loop as a transfer function: the same margins
    gm, pm, _, _ = ct.margin(model.transfer_functions(axis)['L'])
    assert 20 * math.log10(gm) == pytest.approx(m['gain_margin_db'], abs=1e-3)
    assert pm == pytest.approx(m['phase_margin_deg'], abs=1e-3)


def test_a_higher_integral_gain_costs_its_margins_and_past_them_the_loop_is_unstable():
    base = build_loop(integrator_plus_delay(), sim_s=20.0)
    m1 = margins(base, 'x')
    sc = integrator_plus_delay().with_overrides({'fsm_controller.ki_x_rad_per_mm_s': KI['x'] * 10 ** (m1['gain_margin_db'] / 20) * 1.05})
    m2 = margins(build_loop(sc, timing=base.timing), 'x')
    assert m2['gain_margin_db'] == pytest.approx(-20 * math.log10(1.05), abs=1e-6)
    assert not m2['stable'] and m1['stable']


@pytest.fixture(scope='module')
def measured_multi():
    """60 s of SuperBIT multi-star on the reference engine, pitch and cross-pitch driven 0.05-4 Hz, 1" rms each."""
    sc = broadband_scenario(load_scenario(f'{SC}/superbit_multi.yaml'), duration_s=60.0)
    model = build_loop(sc, sim_s=200.0)
    r = run(sc)
    return model, r


@pytest.mark.parametrize('axis', ['x', 'y'])
def test_measured_sensitivity_agrees_with_the_model_superbit_multi(measured_multi, axis):
    model, r = measured_multi
    me = estimate_s(model, r.attitude_rad, r.camera_truth_mm, list(r.cameras), nperseg=512)
    s = summary(me)[axis]
    assert s['n_compared'] >= 6 and s['band_compared_hz'][1] - s['band_compared_hz'][0] > 2.0
    assert s['max_abs_diff_db'] <= 2.0 and s['agree']
    # the comparison can fail: the model of a loop with a third of the gains does not agree
    other = model.scenario.with_overrides({'fsm_controller.gain_scale': 1 / 3})
    wrong = estimate_s(build_loop(other, timing=model.timing), r.attitude_rad, r.camera_truth_mm,
                       list(r.cameras), nperseg=512)
    assert summary(wrong)[axis]['max_abs_diff_db'] > 2.0


def test_broadband_scenario_drives_pitch_and_cross_pitch_only():
    sc = broadband_scenario(load_scenario(f'{SC}/superbit_multi.yaml'), duration_s=20.0, rms_arcsec=2.0)
    att = run(sc.with_overrides(duration_s=20.0)).attitude_rad
    rms_arcsec = np.degrees(att.std(axis=0)) * 3600
    assert rms_arcsec[:2] == pytest.approx([2.0, 2.0], rel=0.05) and rms_arcsec[2] == 0.0


def test_fgs_loop_writes_the_report_and_figure(tmp_path, capsys):
    assert main(['loop', f'{SC}/superbit_single.yaml', '--out', str(tmp_path), '--schedule-s', '60']) == 0
    rep = json.loads((tmp_path / 'loop.json').read_text())
    assert rep['stable'] and set(rep['axes']) == {'x', 'y'} and (tmp_path / 'loop.png').stat().st_size > 10000
    for ax in 'xy':
        m = rep['axes'][ax]
        assert m['gain_margin_db'] > 6 and m['phase_margin_deg'] > 30 and 0 < m['rejection_bandwidth_hz'] < m['crossover_hz'] * 2
    assert rep['cameras'][1]['name'] == 'fsc2' and rep['cameras'][1]['weight'] == pytest.approx(1.0)
    assert 'GM' in capsys.readouterr().out


@pytest.mark.parametrize('argv,fragment', [
    (['--set', 'estimator.mode=rigid'], 'covers single, multi'),
    (['--graph'], '--graph: only with --measure'),
    (['--measure', '--band-hz', '3', '1'], 'LO < HI'),
])
def test_fgs_loop_refuses(tmp_path, capsys, argv, fragment):
    assert main(['loop', f'{SC}/superbit_multi.yaml', '--out', str(tmp_path)] + argv) == 2
    assert fragment in capsys.readouterr().err


def test_build_loop_refuses_an_open_loop():
    with pytest.raises(LoopError, match='loop_closed'):
        build_loop(load_scenario(f'{SC}/open_loop_roll.yaml'))
