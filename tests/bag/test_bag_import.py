"""fgs import / fgs export (fgs_nodes.bag.logmap, .logtables, .logimport, .logexport): bag -> CSV -> bag round
trips with units converted, the shipped example log (what tools/make_example_log.py writes; importing it gives the engine run back and
evaluates with the flight-style rho / k_fit analysis), the scenario stub and putting it in the bag, and the
refusals of bad mapping files and tables, each naming the file, the key or column, the row and what was
expected, with nothing written.

Stated tolerance: a value that goes bag -> CSV (another unit, every float64 digit) -> bag differs by the
two roundings of the unit conversion, at most FLOAT_RTOL relative (measured: 2.5e-16); stamps and every
integer, flag and name are exact; a centroid's exposure_start (recomputed from the stamp and exposure_s)
within 1 ns.
"""
import importlib.util
import math
import os

import numpy as np
import pytest
import yaml

from fgs_nodes import bag as B
from fgs_nodes import topics as T
from fgs_nodes.bag.logexport import export_log
from fgs_nodes.bag.logimport import import_log
from fgs_nodes.bag.logmap import LogMappingError
from fgs_nodes.bag.logtables import read_log
from fgs_nodes.core.attitude_series import ANGLE_UNITS, load_attitude_csv
from fgs_nodes.core.scenario import from_document, load_scenario, parse_yaml
from fgs_nodes.core.timebase import ns_from_s, stamp_ns

pytestmark = pytest.mark.background   # CPU only (no graph, no clock): make test runs it at idle CPU priority

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
EXAMPLE = os.path.join(REPO, 'tests', 'data', 'import_example')
FLOAT_RTOL = 1e-15
ARCSEC = ANGLE_UNITS['arcsec']


def _tool():
    spec = importlib.util.spec_from_file_location('make_example_log', os.path.join(REPO, 'tools', 'make_example_log.py'))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope='module')
def engine_bag(tmp_path_factory):
    """A 5 s reference-engine run with an RSC, recorded as a bag (write_result)."""
    from fgs_nodes.core.engine import run
    result = run(load_scenario(os.path.join(REPO, 'scenarios', 'superbit_single_rsc.yaml'), duration_s=5.0))
    return B.write_result(result, tmp_path_factory.mktemp('engine') / 'bag')


@pytest.fixture(scope='module')
def example(tmp_path_factory):
    """(the tool module, the example's engine run, the shipped example imported into a run folder)."""
    tool = _tool()
    out = tmp_path_factory.mktemp('example') / 'imported'
    import_log(os.path.join(EXAMPLE, 'mapping.yaml'), out)
    return tool, tool.engine_run(), out


def _same_messages(a_path, b_path, topics):
    """Every message of ``topics`` equal in both bags: stamps, integers, flags and names exactly, floats within
    FLOAT_RTOL, a nested Time within 1 ns; returns the largest relative float difference seen."""
    a, b = B.read_messages(a_path), B.read_messages(b_path)
    worst = 0.0

    def cmp(x, y, where):
        nonlocal worst
        if hasattr(x, 'sec') and hasattr(x, 'nanosec'):
            assert abs(stamp_ns(x) - stamp_ns(y)) <= 1, where
        elif hasattr(x, '__dataclass_fields__'):
            for f in x.__dataclass_fields__:
                if f != '__msgtype__':
                    cmp(getattr(x, f), getattr(y, f), f'{where}.{f}')
        elif isinstance(x, float):
            assert math.isclose(x, y, rel_tol=FLOAT_RTOL, abs_tol=0.0), (where, x, y)
            if x != y:
                worst = max(worst, abs(x - y) / abs(x))
        elif isinstance(x, np.ndarray):
            np.testing.assert_allclose(y, x, rtol=FLOAT_RTOL, atol=0, err_msg=where)
        else:
            assert x == y, (where, x, y)

    for t in topics:
        assert len(a[t]) == len(b[t]) > 0, t
        for i, (x, y) in enumerate(zip(a[t], b[t])):
            assert stamp_ns(x.header.stamp) == stamp_ns(y.header.stamp), (t, i)
            cmp(x, y, f'{t}[{i}]')
    return worst


IMPORTED = (T.ATTITUDE, T.FSM_COMMAND, T.FSM_STATE, T.centroid_topic('fsc1'), T.centroid_topic('fsc2'),
            T.centroid_topic('rsc'))


@pytest.mark.parametrize('angle_unit,length_unit', [('arcsec', 'um'), ('mas', 'mm')])
def test_round_trip_bag_csv_bag_with_units_converted(engine_bag, tmp_path, angle_unit, length_unit):
    files = export_log(engine_bag, tmp_path / 'csv', angle_unit=angle_unit, length_unit=length_unit)
    assert set(files) == {'attitude', 'fsm_command', 'fsm_state', 'centroids.fsc1', 'centroids.fsc2', 'centroids.rsc'}
    orig = B.read_bag(engine_bag)
    # the CSV is in the asked units: attitude in angle_unit, centroids in length_unit
    att = np.genfromtxt(tmp_path / 'csv' / 'attitude.csv', delimiter=',', names=True)
    np.testing.assert_allclose(att[f'roll_{angle_unit}'] * ANGLE_UNITS[angle_unit], orig.attitude_rad[:, 2],
                               rtol=FLOAT_RTOL, atol=0)
    cen = np.genfromtxt(tmp_path / 'csv' / 'centroids_fsc1.csv', delimiter=',', names=True)
    scale = {'um': 1e3, 'mm': 1.0}[length_unit]
    np.testing.assert_allclose(cen[f'x_{length_unit}'], orig.cameras['fsc1'].x_mm * scale, rtol=FLOAT_RTOL, atol=0)
    # ... and the attitude file is also an attitude CSV (disturbance.attitude_csv)
    series = load_attitude_csv(tmp_path / 'csv' / 'attitude.csv')
    np.testing.assert_allclose(series.samples_rad, orig.attitude_rad, rtol=FLOAT_RTOL, atol=0)
    rep = import_log(tmp_path / 'csv' / 'mapping.yaml', tmp_path / 'run')
    assert rep['streams']['centroids.fsc1']['conversions']['x_' + length_unit].startswith(f'{length_unit} -> mm')
    assert rep['streams']['attitude']['conversions'][f'roll_{angle_unit}'].startswith(f'{angle_unit} -> rad')
    assert set(B.topic_counts(tmp_path / 'run' / 'bag')) == set(IMPORTED)
    worst = _same_messages(engine_bag, tmp_path / 'run' / 'bag', IMPORTED)
    print(f'bag -> CSV ({angle_unit}, {length_unit}) -> bag: largest relative difference {worst:.2e} '
          f'(tolerance {FLOAT_RTOL:g})')


def test_example_is_what_the_script_writes(example, tmp_path):
    tool, result, _ = example
    for p in tool.write_example(tmp_path, result):
        with open(os.path.join(EXAMPLE, p.name), 'rb') as f:
            assert p.read_bytes() == f.read(), f'{p.name}: run python tools/make_example_log.py'


def test_example_imports_to_the_engine_run(example):
    tool, r, out = example
    d = B.read_bag(out / 'bag')
    np.testing.assert_array_equal([ns_from_s(t) for t in d.attitude_t_s], [ns_from_s(t) for t in r.t_s])
    np.testing.assert_allclose(d.attitude_rad, r.attitude_rad, rtol=FLOAT_RTOL, atol=0)   # mas -> rad
    np.testing.assert_allclose(d.command_rad, r.command_rad, rtol=FLOAT_RTOL, atol=0)     # urad -> rad
    np.testing.assert_allclose(d.integral_mm_s, r.integral_mm_s, rtol=FLOAT_RTOL, atol=0)  # um*s -> mm*s
    np.testing.assert_allclose(d.fsm_rad, r.fsm_rad, rtol=FLOAT_RTOL, atol=0)
    for name in ('fsc1', 'fsc2', 'rsc'):
        c, e = d.cameras[name], r.cameras[name]
        assert [ns_from_s(t) for t in c.stamp_s] == [ns_from_s(t) for t in e.stamp_s], name
        assert (c.camera_id, c.role) == (e.camera_id, e.role)
        np.testing.assert_array_equal(c.valid, e.valid)
        np.testing.assert_array_equal(c.frame_seq, e.frame_seq)   # rsc: filled with the row index, = the engine's
        for f in ('x_mm', 'y_mm', 'x_px', 'y_px'):
            np.testing.assert_allclose(getattr(c, f), getattr(e, f), rtol=1e-14, atol=0, err_msg=f'{name}.{f}')
    gyro = B.read_messages(out / 'bag')[T.GYRO]
    w = np.array([[m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z] for m in gyro])
    np.testing.assert_allclose(w, tool.gyro_rad_s(r), rtol=FLOAT_RTOL, atol=0)            # deg/s -> rad/s
    assert B.topic_infos(out / 'bag')[T.GYRO].msgtype == 'sensor_msgs/msg/Imu'


def test_example_evaluates_with_the_flight_analysis(example, tmp_path):
    from fgs_nodes.evaluate.bagmetrics import evaluate
    _tool, r, out = example
    m, _ = evaluate(B.read_bag(out / 'bag'))
    ref, _ = evaluate(B.read_bag(B.write_result(r, tmp_path / 'engine')))
    got, want = m['flight_analysis']['by_fsc']['fsc1'], ref['flight_analysis']['by_fsc']['fsc1']
    print(f"imported example: rho {got['rho']:.6f} k_fit {got['k_fit']:.6f} (engine bag: {want['rho']:.6f}, "
          f"{want['k_fit']:.6f})")
    for k in ('rho', 'k_fit', 'k_fit_stderr', 'rsc_rms_px', 'max_fsc_range_px'):
        assert math.isclose(got[k], want[k], rel_tol=1e-12), k
    assert got['samples'] == want['samples'] > 50
    assert any('/fgs/plant/truth is absent' in x for x in m['missing'])


def test_import_export_import_keeps_every_stream(example, tmp_path):
    """The example (epoch times, Parquet, gyro) -> bag -> CSV -> bag: the two bags agree."""
    _tool, _r, out = example
    export_log(out / 'bag', tmp_path / 'csv', angle_unit='deg', length_unit='mm')
    import_log(tmp_path / 'csv' / 'mapping.yaml', tmp_path / 'again')
    _same_messages(out / 'bag', tmp_path / 'again' / 'bag', IMPORTED + (T.GYRO,))


def test_imported_bag_is_replayable(example):
    from argparse import Namespace
    from fgs_nodes.cli.replay import prepare_replay
    _tool, _r, out = example
    bag, msgs, _ = prepare_replay(Namespace(bag=out / 'bag', rate=1.0, remap=[], topics=None, exclude=[],
                                            start_offset=0.0))
    assert len(msgs) == sum(B.topic_counts(out / 'bag').values()) and T.GYRO in bag.topics


def test_stub_marks_guesses_and_goes_into_the_bag(example, tmp_path):
    _tool, _r, out = example
    text = (out / 'scenario.yaml').read_text()
    sc = from_document(parse_yaml(text))          # loads as it stands
    assert sc.cameras == ['fsc1', 'fsc2', 'rsc'] and sc.dt_s == 0.01 and sc.duration_s == 10.0
    assert [(sc.nodes[c]['camera_id'], sc.nodes[c]['role'], sc.nodes[c]['pixel_um']) for c in sc.cameras] == [
        (1, 'passive', 3.45), (2, 'active', 4.54), (3, 'roll_sensor', 3.45)]
    assert sc.nodes['estimator']['active_camera'] == 'fsc2' and sc.nodes['estimator']['inputs'] == ['fsc1', 'fsc2']
    assert abs(sc.nodes['fsc2']['rate_hz'] - 18.3) < 0.5
    lines = text.splitlines()
    note = {lines[i + 1].strip().split(':')[0]: lines[i] for i in range(len(lines) - 1) if lines[i].strip().startswith('#')}
    assert 'GUESSED (superbit_single_rsc.yaml)' in note['fsm_to_focal_plane_mm']
    assert 'from the log' in note['rate_hz'] and 'from the log' in note['dt_s']
    assert 'from the mapping' in note['pixel_um']
    # the completed stub goes into the bag: evaluation then knows the instrument
    rep = import_log(os.path.join(EXAMPLE, 'mapping.yaml'), tmp_path / 'run', scenario=out / 'scenario.yaml')
    assert rep['scenario_stub'] is None and not (tmp_path / 'run' / 'scenario.yaml').exists()
    assert B.bag_scenario(tmp_path / 'run' / 'bag').cameras == sc.cameras
    from fgs_nodes.evaluate.bagmetrics import evaluate
    m, _ = evaluate(B.read_bag(tmp_path / 'run' / 'bag'))
    assert not any('/fgs/scenario' in x for x in m['missing']) and m.get('partial') is None


def test_a_scenario_that_disagrees_with_the_mapping_is_refused(example, tmp_path):
    _tool, _r, out = example
    bad = tmp_path / 'bad.yaml'
    bad.write_text((out / 'scenario.yaml').read_text().replace('pixel_um: 4.54', 'pixel_um: 5.0'))
    with pytest.raises(LogMappingError, match=r"bad\.yaml: fsc2\.ros__parameters\.pixel_um: 5\.0, but .*mapping\.yaml: "
                                              r"centroids\.fsc2\.pixel_um is 4\.54 \(expected them to agree\)"):
        import_log(os.path.join(EXAMPLE, 'mapping.yaml'), tmp_path / 'run', scenario=bad)
    assert not (tmp_path / 'run').exists()


# --- refusals ---------------------------------------------------------------------------------------

def _small(tmp_path, edit=None, att=None, cam=None):
    """A tiny log (attitude.csv, fsc1.csv) and its mapping, ``edit(mapping)`` applied; the mapping's path."""
    (tmp_path / 'attitude.csv').write_text(att or 't_s,roll_arcsec,pitch_arcsec\n0.00,1.0,0.5\n0.01,2.0,0.25\n'
                                                  '0.02,3.0,0.0\n')
    (tmp_path / 'fsc1.csv').write_text(cam or 't_ms,x_um,y_um,ok\n0,1.5,2.5,1\n50,1.0,2.0,0\n100,0.5,1.5,1\n')
    m = {'attitude': {'file': 'attitude.csv', 'time': {'column': 't_s', 'unit': 's', 'base': 'start'},
                      'columns': {'roll': 'roll_arcsec', 'pitch': 'pitch_arcsec'},
                      'units': {'roll_arcsec': 'arcsec', 'pitch_arcsec': 'arcsec'}},
         'centroids': {'fsc1': {'file': 'fsc1.csv', 'role': 'passive', 'pixel_um': 3.45,
                                'time': {'column': 't_ms', 'unit': 'ms', 'base': 'start'},
                                'columns': {'x': 'x_um', 'y': 'y_um', 'valid': 'ok'},
                                'units': {'x_um': 'um', 'y_um': 'um'}}}}
    if edit:
        edit(m)
    p = tmp_path / 'map.yaml'
    p.write_text(yaml.safe_dump(m, sort_keys=False))
    return p


def test_the_small_log_imports(tmp_path):
    log = read_log(_small(tmp_path))
    a = log.stream('attitude')
    assert a.t_ns.tolist() == [0, 10_000_000, 20_000_000]
    np.testing.assert_allclose(a.values['roll'], np.array([1.0, 2.0, 3.0]) * ARCSEC, rtol=FLOAT_RTOL)
    np.testing.assert_array_equal(a.values['cross_pitch'], 0.0)
    c = log.cameras[0]
    np.testing.assert_allclose(c.values['x_mm'], [1.5e-3, 1e-3, 0.5e-3], rtol=FLOAT_RTOL)
    np.testing.assert_allclose(c.values['x_px'], np.array([1.5, 1.0, 0.5]) / 3.45, rtol=FLOAT_RTOL)
    assert c.values['valid'].tolist() == [True, False, True] and c.t_ns.tolist() == [0, 50_000_000, 100_000_000]
    assert c.stream.camera_id == 1 and 'frame_seq: the row index (not in the log)' in c.filled


def _set(path, value):
    def edit(m):
        d = m
        for k in path[:-1]:
            d = d[k]
        if value is DELETE:
            del d[path[-1]]
        else:
            d[path[-1]] = value
    return edit


DELETE = object()
CAM = ('centroids', 'fsc1')
REFUSALS = [
    ('unknown top key', _set(('atitude',), {}), None, None,
     r"map\.yaml: atitude: unknown key \(known: version, name, attitude, gyro, fsm_command, fsm_state, centroids\)"),
    ('unknown stream key', _set(('attitude', 'colums'), {}), None, None,
     r"map\.yaml: attitude\.colums: unknown key \(known: file, time, columns, units\)"),
    ('unknown field', _set(('attitude', 'columns', 'rol'), 'roll_arcsec'), None, None,
     r"map\.yaml: attitude\.columns\.rol: unknown key \(known: pitch, cross_pitch, roll, step\)"),
    ('unknown time key', _set(('attitude', 'time', 'ofset_s'), 1.0), None, None,
     r"map\.yaml: attitude\.time\.ofset_s: unknown key \(known: column, unit, base, offset_s\)"),
    ('missing column', lambda m: (_set(('attitude', 'columns', 'roll'), 'roll_as')(m),
                                  _set(('attitude', 'units'), {'roll_as': 'arcsec', 'pitch_arcsec': 'arcsec'})(m)),
     None, None,
     r"attitude\.csv: attitude\.columns\.roll: column 'roll_as' is not in the file \(columns: t_s, roll_arcsec, "
     r"pitch_arcsec\)"),
    ('missing time column', _set(('attitude', 'time', 'column'), 'time'), None, None,
     r"attitude\.csv: attitude\.time\.column: column 'time' is not in the file"),
    ('unknown unit', _set(('attitude', 'units', 'roll_arcsec'), 'arcsecs'), None, None,
     r"map\.yaml: attitude\.units\.roll_arcsec: unknown unit 'arcsecs' for the roll field \(expected one of rad, mrad, "
     r"urad, deg, arcsec, mas\)"),
    ('unknown length unit', _set(CAM + ('units', 'x_um'), 'microns'), None, None,
     r"map\.yaml: centroids\.fsc1\.units\.x_um: unknown unit 'microns' for the x field \(expected one of mm, um, px\)"),
    ('unit missing', _set(('attitude', 'units'), {'roll_arcsec': 'arcsec'}), None, None,
     r"map\.yaml: attitude\.units\.pitch_arcsec: required: the unit of column 'pitch_arcsec'"),
    ('unit of a unitless column', _set(CAM + ('units', 'ok'), 'px'), None, None,
     r"map\.yaml: centroids\.fsc1\.units\.ok: the valid column takes no unit"),
    ('unknown time unit', _set(('attitude', 'time', 'unit'), 'sec'), None, None,
     r"map\.yaml: attitude\.time\.unit: unknown time unit 'sec' \(expected one of s, ms, us, ns"),
    ('unknown time base', _set(('attitude', 'time', 'base'), 'boot'), None, None,
     r"map\.yaml: attitude\.time\.base: unknown time base 'boot' \(expected start"),
    ('time base missing', _set(('attitude', 'time', 'base'), DELETE), None, None,
     r"map\.yaml: attitude\.time\.base: required key missing \(start: "),
    ('pixel pitch missing', _set(CAM + ('pixel_um',), DELETE), None, None,
     r"map\.yaml: centroids\.fsc1\.pixel_um: required key missing \(\[um\] the pixel pitch"),
    ('bad role', _set(CAM + ('role',), 'guide'), None, None,
     r"map\.yaml: centroids\.fsc1\.role: expected one of \['active', 'passive', 'estimator_input', 'roll_sensor'\], "
     r"got 'guide'"),
    ('non-finite offset', _set(('attitude', 'time', 'offset_s'), float('nan')), None, None,
     r"map\.yaml: attitude\.time\.offset_s: expected a finite number, got nan"),
    ('no file', _set(('attitude', 'file'), 'nope.csv'), None, None, r"nope\.csv: file not found"),
    ('not a table', _set(('attitude', 'file'), 'attitude.txt'), None, None,
     r"map\.yaml: attitude\.file: 'attitude\.txt': expected a \.csv or \.parquet file"),
    ('non-monotonic time', None, 't_s,roll_arcsec,pitch_arcsec\n0.00,1,0\n0.02,2,0\n0.01,3,0\n', None,
     r"attitude\.csv: attitude\.time: column 't_s': row 3 \(line 4\): time 0\.01 is not after row 2 \(line 3\)'s "
     r"0\.02 \(expected strictly increasing times\)"),
    ('repeated time', None, 't_s,roll_arcsec,pitch_arcsec\n0.00,1,0\n0.00,2,0\n', None,
     r"row 2 \(line 3\): time 0\.00 is not after row 1 \(line 2\)'s 0\.00"),
    ('NaN cell', None, 't_s,roll_arcsec,pitch_arcsec\n# a comment line\n0.00,1,0\n0.01,nan,0\n', None,
     r"attitude\.csv: attitude\.columns\.roll: column 'roll_arcsec': row 2 \(line 4\): nan \(expected a finite "
     r"number: NaN and inf are refused\)"),
    ('inf cell', None, 't_s,roll_arcsec,pitch_arcsec\n0.00,1,0\n0.01,2,-inf\n', None,
     r"column 'pitch_arcsec': row 2 \(line 3\): -inf \(expected a finite number"),
    ('NaN time', None, 't_s,roll_arcsec,pitch_arcsec\n0.00,1,0\nNaN,2,0\n', None,
     r"attitude\.time: column 't_s': row 2 \(line 3\): 'NaN' \(expected a finite time"),
    ('empty cell', None, 't_s,roll_arcsec,pitch_arcsec\n0.00,1,0\n0.01,,0\n', None,
     r"column 'roll_arcsec': row 2 \(line 3\): empty cell \(expected a finite number\)"),
    ('not a number', None, 't_s,roll_arcsec,pitch_arcsec\n0.00,1,0\n0.01,1.2.3,0\n', None,
     r"column 'roll_arcsec': row 2 \(line 3\): '1\.2\.3' is not a number"),
    ('short row', None, 't_s,roll_arcsec,pitch_arcsec\n0.00,1,0\n0.01,2\n', None,
     r"attitude\.csv: line 3: expected 3 cells \(as the header\), got 2"),
    ('bad flag', None, None, 't_ms,x_um,y_um,ok\n0,1,2,yes\n50,1,2,maybe\n',
     r"fsc1\.csv: centroids\.fsc1\.columns\.valid: column 'ok': row 2 \(line 3\): 'maybe' \(expected 1/0 or "
     r"true/false\)"),
    ('negative time', _set(('attitude', 'time', 'offset_s'), -0.005), None, None,
     r"attitude\.time: column 't_s': row 1 \(line 2\): time -0\.005 s is before the start of the log"),
]


@pytest.mark.parametrize('edit,att,cam,message', [r[1:] for r in REFUSALS], ids=[r[0] for r in REFUSALS])
def test_bad_mapping_or_table_is_refused_before_anything_is_written(tmp_path, edit, att, cam, message):
    mapping = _small(tmp_path, edit, att, cam)
    with pytest.raises(LogMappingError, match=message):
        import_log(mapping, tmp_path / 'run')
    assert not (tmp_path / 'run').exists()


def test_key_given_twice_is_refused(tmp_path):
    p = _small(tmp_path)
    p.write_text(p.read_text() + 'attitude: {}\n')
    with pytest.raises(LogMappingError, match=r"map\.yaml: not valid YAML: .*key 'attitude' given twice"):
        read_log(p)


def test_parquet_refusals_and_timestamps(tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq
    t0 = 1_767_225_600_000_000   # [us] a Unix time

    def log(table, unit='timestamp'):
        pq.write_table(table, tmp_path / 'att.parquet')
        p = tmp_path / 'map.yaml'
        p.write_text(yaml.safe_dump({'attitude': {'file': 'att.parquet',
                                                  'time': {'column': 't', 'unit': unit, 'base': 'epoch'},
                                                  'columns': {'roll': 'roll'}, 'units': {'roll': 'rad'}}}))
        return p

    ts = pa.array([t0, t0 + 10_000, t0 + 20_000], pa.timestamp('us', tz='UTC'))
    got = read_log(log(pa.table({'t': ts, 'roll': [0.0, 1.0, 2.0]})))
    assert got.epoch_start_ns == t0 * 1000 and got.streams[0].t_ns.tolist() == [0, 10_000_000, 20_000_000]
    with pytest.raises(LogMappingError, match=r"att\.parquet: attitude\.columns\.roll: column 'roll': row 2: nan "
                                              r"\(expected a finite number"):
        read_log(log(pa.table({'t': ts, 'roll': [0.0, float('nan'), 2.0]})))
    with pytest.raises(LogMappingError, match=r"column 'roll': row 3: empty \(null\) cell"):
        read_log(log(pa.table({'t': ts, 'roll': pa.array([0.0, 1.0, None], pa.float64())})))
    with pytest.raises(LogMappingError, match=r"column 'roll': Arrow type string: expected numbers"):
        read_log(log(pa.table({'t': ts, 'roll': ['a', 'b', 'c']})))
    with pytest.raises(LogMappingError, match=r"column 't': Arrow type timestamp\[us, tz=UTC\]: a timestamp column: "
                                              r"expected time\.unit: timestamp"):
        read_log(log(pa.table({'t': ts, 'roll': [0.0, 1.0, 2.0]}), unit='ns'))


def test_out_folder_not_empty_is_refused(tmp_path):
    mapping = _small(tmp_path)
    (tmp_path / 'run').mkdir()
    (tmp_path / 'run' / 'keep.txt').write_text('x')
    with pytest.raises(B.BagError, match=r"run: exists and is not empty \(--force replaces its bag, import\.json, "
                                         r"scenario\.yaml\)"):
        import_log(mapping, tmp_path / 'run')
    import_log(mapping, tmp_path / 'run', force=True)
    assert (tmp_path / 'run' / 'keep.txt').exists() and (tmp_path / 'run' / 'bag' / 'metadata.yaml').exists()


def test_cli_one_line_errors_exit_2(tmp_path, capsys, engine_bag):
    from fgs_nodes.cli import main
    mapping = _small(tmp_path, _set(('attitude', 'units', 'roll_arcsec'), 'furlong'))
    assert main(['import', str(mapping), '--out', str(tmp_path / 'run')]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith('fgs import: error: ') and 'attitude.units.roll_arcsec' in err and '\n' not in err
    with pytest.raises(SystemExit) as exc:
        main(['export', str(engine_bag), '--out', str(tmp_path / 'csv'), '--angle-unit', 'furlong'])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith('fgs export: argument --angle-unit: invalid choice') and '\n' not in err
    assert main(['export', str(engine_bag), '--out', str(tmp_path / 'csv')]) == 0
    assert main(['import', str(tmp_path / 'csv' / 'mapping.yaml'), '--out', str(tmp_path / 'run')]) == 0
    assert 'scenario.yaml (a stub' in capsys.readouterr().out
    assert main(['export', str(engine_bag), '--out', str(tmp_path / 'csv')]) == 2
    assert 'exists and is not empty' in capsys.readouterr().err
