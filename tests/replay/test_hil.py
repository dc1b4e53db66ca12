"""fgs hil (issue 6): record a lockstep run, replay its camera centroids into the live
estimator and FSM controller in lockstep, and the new commands equal the recorded
ones exactly; a different unit under test (--estimator multi) is reported with
its per-axis differences and first divergence; bad input fails before anything
starts. Attitude replay on the graph: a CSV of the run's own disturbance played
by the disturbance node reproduces the synthetic run."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import REPO_ROOT

from fgs_nodes import bag as B
from fgs_nodes import topics as T
from fgs_nodes.graph import ros_env
from fgs_nodes.bag import BagError
from fgs_nodes.evaluate import bagmetrics
from fgs_nodes.replay import ReplayError
from fgs_nodes.replay.hil import run_hil
from fgs_nodes.replay.hilcompare import compare
from fgs_nodes.replay.hilplan import plan

SCEN = Path(REPO_ROOT) / 'scenarios'


@pytest.fixture(scope='module')
def recorded(superbit_single_bag):
    """A 5 s SuperBIT single-star lockstep run on the node graph (tests/conftest.py: recorded once a session)."""
    return superbit_single_bag


@pytest.fixture(scope='module')
def hil_runs(recorded, tmp_path_factory):
    """The two HIL runs of the recorded bag, through ``fgs hil --quiet --expect-identical`` (each on its own leased
    domain): the round trip (the recorded units again) and a multi-star estimator as the unit under test.
    ``{name: (CompletedProcess, out folder, report.json)}``; run_hil's report is report.json."""
    from conftest import allocate_domain_id
    base = tmp_path_factory.mktemp('hil')
    out = {}
    for name, extra in (('round_trip', []), ('multi', ['--estimator', 'multi'])):
        lease = allocate_domain_id()
        try:
            r = subprocess.run([sys.executable, '-m', 'fgs_nodes.cli', 'hil', str(recorded), '--replace', 'fsc1,fsc2',
                                *extra, '--out', str(base / name), '--quiet', '--expect-identical', '--domain-id',
                                str(lease.domain_id)], capture_output=True, text=True, timeout=180,
                               env=ros_env(lease.domain_id))
        finally:
            lease.release()
        report = base / name / 'report.json'
        out[name] = (r, base / name, json.loads(report.read_text()) if report.is_file() else None)
    return out


def test_round_trip_commands_exact(recorded, hil_runs):
    proc, out, r = hil_runs['round_trip']
    assert r is not None, proc.stderr[-3000:]
    c = r['comparison']
    print(f"HIL round trip: {r['steps']} steps, tip max |diff| {c['axes']['tip']['max_abs_diff_rad']:.3e} rad, "
          f"tilt {c['axes']['tilt']['max_abs_diff_rad']:.3e} rad, identical {c['identical']}, "
          f"run {r['run_wall_s']:.2f} s wall")
    assert r['ok'] and r['steps'] == 500
    assert c['identical'] and c['first_divergence_step'] is None
    assert c['axes']['tip']['max_abs_diff_rad'] == 0.0 and c['axes']['tilt']['max_abs_diff_rad'] == 0.0
    # the new bag holds the units' outputs; its commands are bit-identical to the recorded ones
    old = B.read_messages(recorded)[T.FSM_COMMAND]
    new = B.read_messages(out / 'bag')
    oc = {m.step: (m.tip_rad, m.tilt_rad, m.integral_x_mm_s, m.integral_y_mm_s) for m in old}
    nc = {m.step: (m.tip_rad, m.tilt_rad, m.integral_x_mm_s, m.integral_y_mm_s) for m in new[T.FSM_COMMAND]}
    assert nc == oc
    oe = {m.step: (m.x_mm, m.y_mm, m.valid) for m in B.read_messages(recorded)[T.ESTIMATE]}
    assert {m.step: (m.x_mm, m.y_mm, m.valid) for m in new[T.ESTIMATE]} == oe
    # the replayed centroids went out as recorded
    for cam in ('fsc1', 'fsc2'):
        rec_c = [(m.frame_seq, m.x_mm, m.y_mm) for m in B.read_messages(recorded)[T.centroid_topic(cam)]]
        assert sorted((m.frame_seq, m.x_mm, m.y_mm) for m in new[T.centroid_topic(cam)]) == sorted(rec_c)


def test_multi_star_unit_under_test_diverges_and_is_reported(hil_runs):
    proc, _out, r = hil_runs['multi']
    assert r is not None, proc.stderr[-3000:]
    c = r['comparison']
    print(f"HIL multi on single-star data: first divergence {c['first_divergence_s']} s, "
          + ', '.join(f"{a} rms {v['rms_diff_rad']:.3e} max {v['max_abs_diff_rad']:.3e} rad"
                      for a, v in c['axes'].items()))
    assert r['ok'] and r['estimator'] == 'multi' and not c['identical']
    assert c['first_divergence_s'] is not None and c['axes']['tilt']['max_abs_diff_rad'] > 0


def test_compare_figures():
    rec = np.zeros((10, 2))
    new = rec.copy()
    new[4:, 0] = 1e-6
    c = compare(rec, new, 0.01)
    assert c['first_divergence_step'] == 4 and c['first_divergence_s'] == pytest.approx(0.04)
    assert c['axes']['tip']['max_abs_diff_rad'] == 1e-6
    assert c['axes']['tip']['rms_diff_rad'] == pytest.approx(1e-6 * np.sqrt(0.6))
    assert c['axes']['tilt']['first_divergence_step'] is None
    assert compare(rec, new, 0.01, tolerance_rad=2e-6)['first_divergence_step'] is None


def test_bad_input_before_anything_starts(recorded, tmp_path):
    with pytest.raises(ReplayError, match="'fsc9' is not a camera"):
        plan(recorded, ['fsc1', 'fsc9'])
    with pytest.raises(ReplayError, match=r"estimator inputs \['fsc2'\] are not replaced"):
        plan(recorded, ['fsc1'])
    with pytest.raises(BagError, match='no such bag'):
        plan(tmp_path / 'nope', ['fsc1'])
    r = subprocess.run([sys.executable, '-m', 'fgs_nodes.cli', 'hil', str(tmp_path / 'nope'), '--replace', 'fsc1',
                        '--out', str(tmp_path / 'o')], capture_output=True, text=True, timeout=60, env=ros_env(0))
    assert r.returncode == 2 and 'no such bag' in r.stderr and not (tmp_path / 'o').exists()


def _sigma_sci_recorded_and_rerun(recorded, doc, out_dir, domain_id):
    """sigma_sci [arcsec] of the recorded bag and of scenario document ``doc`` run on the graph."""
    from fgs_nodes.core.scenario import from_document
    from fgs_nodes.graph.run import run_scenario
    s = run_scenario(from_document(doc), out_dir=out_dir, progress=False, domain_id=domain_id)
    assert s.ok, s.message
    return tuple(bagmetrics.evaluate(B.read_bag(p))[0]['sigma_sci_arcsec'] for p in (recorded, s.bag_path))


def test_attitude_replay_on_the_graph(recorded, tmp_path, ros_domain):
    """Attitude replay from a bag topic: export the recorded attitude (fgs attitude-csv), play it through
    disturbance.attitude_csv on the node graph; the run reproduces the synthetic one (sigma_sci within 1 %)."""
    csv = tmp_path / 'att.csv'
    r = subprocess.run([sys.executable, '-m', 'fgs_nodes.cli', 'attitude-csv', str(recorded), '--out', str(csv)],
                       capture_output=True, text=True, timeout=60, env=ros_env(0))
    assert r.returncode == 0, r.stderr
    sc = B.bag_scenario(recorded)
    doc = sc.to_document()
    doc['disturbance']['ros__parameters']['attitude_csv'] = str(csv)
    m0, m1 = _sigma_sci_recorded_and_rerun(recorded, doc, tmp_path / 'run', ros_domain)
    print(f'graph: synthetic sigma_sci {m0:.6f}", attitude CSV from the bag {m1:.6f}" ({(m1 - m0) / m0:+.2e})')
    assert abs(m1 - m0) / m0 < 0.01


def test_study_roll_csv_on_the_graph(recorded, tmp_path, ros_domain):
    """The study's roll disturbance (spec §7) as a 25 Hz CSV, cubic-resampled to the 100 Hz plant by the
    disturbance node: the graph run's sigma_sci equals the synthetic graph run's within 1 %."""
    from fgs_nodes.core.attitude_series import write_attitude_csv
    from fgs_nodes.core.model import disturbance_modes
    sc = B.bag_scenario(recorded)
    t = np.arange(0.0, sc.duration_s + 1e-9, 0.04)
    csv = write_attitude_csv(tmp_path / 'roll_25hz.csv', t, disturbance_modes(sc.nodes['disturbance']).attitude_rad(t))
    doc = sc.to_document()
    doc['disturbance']['ros__parameters'].update(attitude_csv=str(csv), attitude_interpolation='cubic')
    m0, m1 = _sigma_sci_recorded_and_rerun(recorded, doc, tmp_path / 'run', ros_domain)
    print(f'graph: synthetic sigma_sci {m0:.6f}", 25 Hz cubic CSV {m1:.6f}" ({(m1 - m0) / m0:+.2e})')
    assert abs(m1 - m0) / m0 < 0.01


def test_fgs_hil_cli(hil_runs):
    """The CLI of the two runs above: stdout is the comparison of report.json, --expect-identical is the exit code."""
    r, out, report = hil_runs['round_trip']
    assert r.returncode == 0, r.stderr[-3000:]
    assert json.loads(r.stdout)['identical'] is True and json.loads(r.stdout) == report['comparison']
    assert 'commands identical to the recorded ones' in r.stderr
    assert (out / 'bag' / 'metadata.yaml').is_file()
    r, out, report = hil_runs['multi']
    assert r.returncode == 1 and 'differ from 0.0 s' in r.stderr, r.stderr[-3000:]
    assert json.loads(r.stdout) == report['comparison']


def test_plan_without_recorded_acks_counts_frames_from_stamps(recorded, tmp_path):
    """A bag without the camera acks (e.g. recorded with --exclude): frames_published per step is counted
    from the centroid stamps (t_k in lockstep) and gives the same per-step feed."""
    from rclpy.serialization import deserialize_message
    from fgs_msgs.msg import StepAck
    bag = B.raw_messages(recorded)
    topics = {t: ty for t, ty in T.all_topics(['fsc1', 'fsc2']).items() if t in bag and t != T.LOCKSTEP_ACK}
    w = B.BagWriter(tmp_path / 'noack', topics, scenario_yaml=B.bag_scenario(recorded).to_yaml(), time_mode='lockstep')
    for t in topics:
        for ts, raw in bag[t]:
            w.write(t, ts, raw)
    w.close()
    a, b = plan(recorded, ['fsc1', 'fsc2']), plan(tmp_path / 'noack', ['fsc1', 'fsc2'])
    assert a['K'] == b['K'] and np.array_equal(a['recorded_cmd'], b['recorded_cmd'])
    for sa, sb in zip(a['steps'], b['steps']):
        assert [x for x in sa if x[0] != T.LOCKSTEP_ACK] == [x for x in sb if x[0] != T.LOCKSTEP_ACK]
        fa = [(m.node_name, m.step, m.frames_published) for m in
              (deserialize_message(r, StepAck) for t, r in sa if t == T.LOCKSTEP_ACK)]
        fb = [(m.node_name, m.step, m.frames_published) for m in
              (deserialize_message(r, StepAck) for t, r in sb if t == T.LOCKSTEP_ACK)]
        assert fa == fb


@pytest.mark.realtime
def test_realtime_hil_close_to_the_recorded_commands(recorded, tmp_path, ros_domain):
    """Issue 14: the recorded centroids published on the wall clock into the live units in realtime. The
    commands are compared statistically: rms difference per axis under 10 % of the recorded commands'
    rms (timing now matters: a centroid may reach the estimator a step later than in lockstep), the
    lag by cross-correlation within ±1 step, σ̄_sci re-evaluated through the plant model within 10 % of
    the recorded run's; the loop's centroid-to-command latency is printed beside the floor measured in
    the same run (the driver's own lateness) and held to a generous bound."""
    r = run_hil(recorded, replace=['fsc1', 'fsc2'], out_dir=tmp_path / 'hil_rt', progress=False, domain_id=ros_domain,
                time_mode='realtime')
    rt = r['realtime']
    lat, floor = rt['centroid_to_command'], rt['floor_driver_lateness']
    print(f"\nrealtime HIL: {rt['steps_compared']}/{r['steps']} steps, " + ', '.join(
        f"{a}: rms diff {v['rms_diff_rad']:.3e} rad of rms {v['recorded_rms_rad']:.3e}, lag {v['lag_steps']} steps, "
        f"corr {v['correlation']:.4f}" for a, v in rt['axes'].items())
        + f"; sigma_sci {rt['sigma_sci_arcsec']:.4f} arcsec (recorded {rt['recorded_sigma_sci_arcsec']:.4f}); "
        f"centroid->command p50 {lat['p50_ms']:.2f} ms p99 {lat['p99_ms']:.2f} ms; floor p50 {floor['p50_ms']:.3f} ms "
        f"p99 {floor['p99_ms']:.3f} ms")
    assert r['ok'] and r['time_mode'] == 'realtime' and rt['steps_without_command'] <= 5
    assert rt['steps_compared'] >= 0.99 * r['steps']
    for ax, v in rt['axes'].items():
        assert v['recorded_rms_rad'] > 0, ax
        assert v['rms_diff_rad'] <= 0.10 * v['recorded_rms_rad'], (ax, v)
        assert abs(v['lag_steps']) <= 1 and v['correlation'] > 0.99, (ax, v)
    assert rt['sigma_sci_arcsec'] == pytest.approx(rt['recorded_sigma_sci_arcsec'], rel=0.10)
    assert lat['n'] > 50 and lat['p50_ms'] < 10.0 and lat['p99_ms'] < floor['p99_ms'] + 50.0
    new = B.read_messages(tmp_path / 'hil_rt' / 'bag')
    assert B.custom_data(tmp_path / 'hil_rt' / 'bag')[B.TIME_MODE_KEY] == 'realtime'
    assert len(new[T.FSM_COMMAND]) >= 0.99 * r['steps']


def _fgs_run(*args, domain_id):
    return subprocess.run([sys.executable, '-m', 'fgs_nodes.cli', 'run', *map(str, args), '--domain-id', str(domain_id),
                           '--quiet'], capture_output=True, text=True, timeout=150, env=ros_env(domain_id))


def test_attitude_from_a_bag_reproduces_the_run_to_the_last_bit(recorded, tmp_path, ros_domain):
    """Issue 14: `fgs run --attitude-bag` plays the recorded /fgs/disturbance/attitude in place of the
    scenario's disturbance. Lockstep, same scenario and seed: every recorded topic of the new bag equals
    the original's byte for byte (only /fgs/scenario differs: it names the attitude file)."""
    r = _fgs_run(SCEN / 'superbit_single.yaml', '--attitude-bag', recorded, '--duration-s', 5, '--out', tmp_path / 'r',
                 domain_id=ros_domain)
    assert r.returncode == 0, r.stderr[-2000:]
    assert (tmp_path / 'r' / 'attitude_from_bag.csv').is_file()
    a, b = B.raw_messages(recorded), B.raw_messages(tmp_path / 'r' / 'bag')
    assert set(a) == set(b)
    for topic in a:
        if topic == T.SCENARIO:
            continue
        ra, rb = a[topic], b[topic]
        if topic in (T.LOCKSTEP_ACK, T.DIAGNOSTICS):  # several publishers: their interleaving is delivery order
            ra, rb = sorted(ra), sorted(rb)
        assert ra == rb, topic
    assert 'attitude_from_bag.csv' in B.read_messages(tmp_path / 'r' / 'bag')[T.SCENARIO][0].data


@pytest.mark.realtime
def test_attitude_from_a_bag_in_realtime(recorded, tmp_path, ros_domain):
    """Realtime: the disturbance node publishes the recorded attitude at each step (values equal by step)."""
    r = _fgs_run(SCEN / 'superbit_single.yaml', '--attitude-bag', recorded, '--duration-s', 3, '--time-mode', 'realtime',
                 '--out', tmp_path / 'rt', domain_id=ros_domain)
    assert r.returncode == 0, r.stderr[-2000:]
    old = {m.step: (m.pitch_rad, m.cross_pitch_rad, m.roll_rad) for m in B.read_messages(recorded)[T.ATTITUDE]}
    new = {m.step: (m.pitch_rad, m.cross_pitch_rad, m.roll_rad) for m in B.read_messages(tmp_path / 'rt' / 'bag')[T.ATTITUDE]}
    assert len(new) >= 290 and all(new[k] == old[k] for k in new)


def test_attitude_bag_of_another_geometry_is_refused(recorded, tmp_path):
    r = _fgs_run(SCEN / 'gigabit_single.yaml', '--attitude-bag', recorded, '--out', tmp_path / 'g', domain_id=0)
    assert r.returncode == 2 and 'Traceback' not in r.stderr
    line = r.stderr.strip().splitlines()[-1]
    assert line.startswith(f'fgs run: --attitude-bag {recorded}: recorded with another geometry than gigabit_single: ')
    assert 'optics_plant.fsm_to_focal_plane_mm: bag ' in line and '--any-geometry plays it anyway' in line
    assert not (tmp_path / 'g').exists()   # refused before anything is written
    r = _fgs_run(SCEN / 'superbit_single.yaml', '--attitude-bag', tmp_path / 'nope', '--out', tmp_path / 'n', domain_id=0)
    assert r.returncode == 2 and 'no such bag' in r.stderr and not (tmp_path / 'n').exists()
    r = _fgs_run(SCEN / 'superbit_single.yaml', '--any-geometry', '--out', tmp_path / 'h', domain_id=0)
    assert r.returncode == 2 and 'fgs run: --any-geometry: only with --attitude-bag' in r.stderr
    assert not (tmp_path / 'h').exists()


def test_hil_external_device_under_test(recorded, tmp_path, procs, ros_domain):
    """--external: fgs hil starts no units; the estimator and controller started by the user (here: this test,
    as `ros2 run` would) on the domain are played to and recorded, and reproduce the commands exactly."""
    from fgs_nodes.graph import NodeSpec, executable, write_params
    sc = plan(recorded, ['fsc1', 'fsc2'])['scenario']
    units = []
    for unit in ('estimator', 'fsm_controller'):
        pf = write_params(tmp_path / 'dut', NodeSpec(unit, unit, sc.ros_parameters(unit)), time_mode='lockstep')
        units.append(procs.start([str(executable(unit)), '--ros-args', '-r', f'__node:={unit}', '--params-file', str(pf)],
                                 env=ros_env(ros_domain), name=unit))
    r = run_hil(recorded, replace=['fsc1', 'fsc2'], out_dir=tmp_path / 'hil', progress=False, domain_id=ros_domain,
                external=True)
    assert r['ok'] and r['external'] and r['comparison']['identical'], r['comparison']
    assert all(u.popen.poll() is None for u in units)   # not fgs hil's to stop
    with pytest.raises(ReplayError, match='--external: give --domain-id'):
        run_hil(recorded, replace=['fsc1', 'fsc2'], out_dir=tmp_path / 'x', progress=False, external=True)
