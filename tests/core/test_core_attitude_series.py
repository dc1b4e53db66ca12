"""Attitude replay (issue 6): a CSV of time + pitch/cross-pitch/roll with units in
the header, validated, resampled to the plant rate with the stated
interpolation, and selectable by a scenario (disturbance.attitude_csv), so the
reference engine (and the disturbance node) play it instead of the synthetic modes."""
from __future__ import annotations

import numpy as np
import pytest

from conftest import REPO_ROOT

from fgs_nodes.core.attitude_series import (ANGLE_UNITS, AttitudeSeries, AttitudeSeriesError, load_attitude_csv,
                                            write_attitude_csv)
from fgs_nodes.core.engine import run
from fgs_nodes.core.model import disturbance_modes
from fgs_nodes.core.scenario import from_document, load_scenario

AS = np.pi / (180 * 3600)


def _scen(name):
    import pathlib
    return pathlib.Path(REPO_ROOT) / 'scenarios' / f'{name}.yaml'


def _with_csv(sc, path, interpolation='linear', offset=0.0):
    doc = sc.to_document()
    doc['disturbance']['ros__parameters'].update(attitude_csv=str(path), attitude_interpolation=interpolation,
                                                 attitude_time_offset_s=offset)
    return from_document(doc)


def _write(tmp_path, text, name='a.csv'):
    p = tmp_path / name
    p.write_text(text)
    return p


# --- parsing and units ---------------------------------------------------------------------

def test_units_in_header_convert_to_rad(tmp_path):
    p = _write(tmp_path, '# a comment line\nt_ms,roll_arcsec,pitch_deg,cross_pitch_mrad\n0,1,0,0\n1000,2,1,3\n')
    s = load_attitude_csv(p)
    assert s.t_s.tolist() == [0.0, 1.0]
    np.testing.assert_allclose(s.samples_rad[1], [np.pi / 180, 3e-3, 2 * AS], rtol=1e-15)
    np.testing.assert_allclose(s.attitude_rad(0.5), [np.pi / 360, 1.5e-3, 1.5 * AS], rtol=1e-12)
    assert s.attitude_rad(0.5).shape == (3,)
    assert s.attitude_rad([[0.0, 0.5]]).shape == (1, 2, 3)


def test_missing_axes_are_zero_and_all_units_known(tmp_path):
    for unit, scale in ANGLE_UNITS.items():
        s = load_attitude_csv(_write(tmp_path, f't_s,roll_{unit}\n0,0\n1,1\n'))
        np.testing.assert_allclose(s.attitude_rad(1.0), [0, 0, scale])


def test_time_offset_and_epoch_times(tmp_path):
    # flight data stamped with an epoch: run time 0 = first sample (+ offset)
    p = _write(tmp_path, 't_s,roll_rad\n1700000000.0,0\n1700000001.0,1\n1700000002.0,2\n')
    np.testing.assert_allclose(load_attitude_csv(p).attitude_rad(0.25)[2], 0.25)
    np.testing.assert_allclose(load_attitude_csv(p, time_offset_s=1.0).attitude_rad(0.25)[2], 1.25)


@pytest.mark.parametrize('text, match', [
    ('t_s,roll_furlongs\n0,0\n1,1\n', "unknown angle unit 'furlongs'"),
    ('t_fortnight,roll_rad\n0,0\n1,1\n', "unknown time unit 'fortnight'"),
    ('t_s,roll\n0,0\n1,1\n', "column 'roll' not understood"),
    ('t_s,yaw_rad\n0,0\n1,1\n', "column 'yaw_rad' not understood"),
    ('roll_rad,pitch_rad\n0,0\n1,1\n', 'no time column'),
    ('t_s\n0\n1\n', 'no attitude column'),
    ('t_s,roll_rad\n0,0\n1,1\n1,2\n', 'line 4: time is not strictly increasing'),
    ('t_s,roll_rad\n0,0\n2,1\n1,2\n', 'line 4: time is not strictly increasing'),
    ('t_s,roll_rad\n0,0\n1,x\n', 'line 3: not a number'),
    ('t_s,roll_rad\n0,0\n1\n', 'line 3: expected 2 values'),
    ('t_s,roll_rad\n0,0\n1,nan\n', 'non-finite'),
    ('t_s,roll_rad\n0,0\n', 'at least 2 samples'),
    ('', 'empty file'),
])
def test_bad_csv_is_a_clear_error(tmp_path, text, match):
    with pytest.raises(AttitudeSeriesError, match=match):
        load_attitude_csv(_write(tmp_path, text))


def test_missing_file_and_bad_interpolation(tmp_path):
    with pytest.raises(AttitudeSeriesError, match='not found'):
        load_attitude_csv(tmp_path / 'nope.csv')
    with pytest.raises(AttitudeSeriesError, match='unknown interpolation'):
        load_attitude_csv(_write(tmp_path, 't_s,roll_rad\n0,0\n1,1\n'), interpolation='sinc')


# --- interpolation ---------------------------------------------------------------------------

def test_interpolations_stated_behaviour():
    t = np.linspace(0, 2, 41)
    y = np.column_stack([np.zeros_like(t), t ** 2, np.sin(3 * t)])
    tq = np.linspace(0, 2, 397)
    lin = AttitudeSeries(t, y, 'linear').attitude_rad(tq)
    np.testing.assert_allclose(lin, np.column_stack([np.interp(tq, t, y[:, j]) for j in range(3)]), atol=1e-15)
    cub = AttitudeSeries(t, y, 'cubic')
    # passes through the samples, and is far closer to the smooth signal than linear between them
    np.testing.assert_allclose(cub.attitude_rad(t), y, atol=1e-14)
    truth = np.sin(3 * tq)
    err_c, err_l = np.abs(cub.attitude_rad(tq)[:, 2] - truth), np.abs(lin[:, 2] - truth)
    inner = (tq > 0.2) & (tq < 1.8)   # natural end conditions (zero curvature) cost accuracy at the ends
    assert np.max(err_c[inner]) < 0.05 * np.max(err_l[inner]) and np.max(err_c) < 0.2 * np.max(err_l)
    prev = AttitudeSeries(t, y, 'previous').attitude_rad(tq)
    idx = np.searchsorted(t, tq, side='right') - 1
    np.testing.assert_array_equal(prev, y[idx])


def test_outside_span_is_an_error_not_extrapolation():
    s = AttitudeSeries(np.array([0.0, 1.0]), np.zeros((2, 3)), source='x.csv')
    with pytest.raises(AttitudeSeriesError, match='covers run time 0..1 s'):
        s.attitude_rad([0.5, 1.5])
    assert s.resample(0.01, 101).shape == (101, 3)


# --- scenario selection, engine --------------------------------------------------------------

def test_scenario_too_long_for_csv_fails_before_running(tmp_path):
    sc = load_scenario(_scen('superbit_single'), duration_s=10.0)
    p = write_attitude_csv(tmp_path / 'short.csv', np.arange(0, 5.0, 0.01), np.zeros((500, 3)))
    with pytest.raises(AttitudeSeriesError, match='the run needs 0..9.99 s'):
        run(_with_csv(sc, p))


def test_unknown_interpolation_rejected_by_schema(tmp_path):
    from fgs_nodes.core.scenario import ScenarioError
    sc = load_scenario(_scen('superbit_single'), duration_s=1.0)
    with pytest.raises(ScenarioError, match='attitude_interpolation'):
        _with_csv(sc, tmp_path / 'x.csv', interpolation='sinc')


def test_default_is_synthetic():
    sc = load_scenario(_scen('superbit_single'), duration_s=1.0)
    assert sc.nodes['disturbance']['attitude_csv'] == ''
    assert not hasattr(disturbance_modes(sc.nodes['disturbance']), 'samples_rad')


@pytest.mark.parametrize('name', ['superbit_single', 'superbit_multi'])
def test_csv_of_study_roll_gives_synthetic_sigma_sci(tmp_path, name):
    """Issue 6 'must show': a CSV encoding the study's roll disturbance (spec §7: 1" at 0.5 Hz + 4" at
    1/300 Hz) gives the synthetic run's sigma_sci within 1 % — on the full 300 s study run. Written at
    the plant rate (exact samples) and at 25 Hz resampled linearly and by cubic spline to 100 Hz."""
    sc = load_scenario(_scen(name))
    assert sc.duration_s == 300.0 and sc.nodes['disturbance']['roll_amplitudes_arcsec'] == [1.0, 4.0]
    synthetic = run(sc).metrics()['sigma_sci_arcsec']
    modes = disturbance_modes(sc.nodes['disturbance'])
    out = {}
    for rate, interp in ((100, 'linear'), (25, 'linear'), (25, 'cubic')):
        t = np.arange(0, 300.0 + 1e-9, 1.0 / rate)
        p = write_attitude_csv(tmp_path / f'roll_{rate}.csv', t, modes.attitude_rad(t), unit='arcsec')
        out[(rate, interp)] = run(_with_csv(sc, p, interp)).metrics()['sigma_sci_arcsec']
    print(f'{name}: synthetic sigma_sci {synthetic:.6f}"; CSV ' +
          ', '.join(f'{r} Hz {i} {v:.6f}" ({(v - synthetic) / synthetic:+.2e})' for (r, i), v in out.items()))
    for v in out.values():
        assert abs(v - synthetic) / synthetic < 0.01
    # at the plant rate the samples are played back exactly (float round trip through repr)
    assert abs(out[(100, 'linear')] - synthetic) / synthetic < 1e-9
