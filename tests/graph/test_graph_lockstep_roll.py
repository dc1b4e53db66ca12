"""The node graph in lockstep with the roll loop on (the ``roll_actuator`` node): the bag equals the reference
engine's run bit for bit (centroids, estimates, FSM, the plant's truth, and the roll command and applied roll),
for the derotator (``gigabit_derotator``: the science field alone turns) and the roll stage
(``gigabit_roll_feedback``: the whole boresight turns); every step of the roll topics is recorded; and the
evaluation of the bag reports the roll loop's figures (``core.roll.roll_metrics``) as the engine's metrics do.
One short graph run per scenario, shared by the module; and one short realtime run of the derotator (marked
``realtime``)."""
import numpy as np
import pytest

from conftest import REPO_ROOT
from engine_compare import assert_bag_equals_engine, graph_run

from fgs_nodes import bag as B
from fgs_nodes import topics as T
from fgs_nodes.bag import read_bag
from fgs_nodes.core.model import roll_actuator_params
from fgs_nodes.core.roll import initial_applied_rad
from fgs_nodes.evaluate import bagmetrics
from fgs_nodes.evaluate.report import markdown_report

DURATION_S = 3.0
STEPS = int(DURATION_S * 100)
NAMES = ('gigabit_derotator', 'gigabit_roll_feedback')


@pytest.fixture(scope='module')
def runs(tmp_path_factory):
    base = tmp_path_factory.mktemp('roll')
    out = {}
    for n in NAMES:
        s = graph_run(f'{REPO_ROOT}/scenarios/{n}.yaml', base / n, duration_s=DURATION_S, timeout_s=100)
        a, ref = assert_bag_equals_engine(s.bag_path, tol=1e-12, steps=STEPS)
        out[n] = (s, a, ref)
    return out


@pytest.mark.parametrize('name', NAMES)
def test_roll_loop_lockstep_equals_reference_engine(runs, name):
    s, a, ref = runs[name]
    sc = B.bag_scenario(s.bag_path)
    assert sc.nodes['roll_actuator']['architecture'] == {'gigabit_derotator': 'derotator',
                                                         'gigabit_roll_feedback': 'roll_stage'}[name]
    K = STEPS
    assert np.abs(ref.roll_actuator_rad).max() > 1e-5 and ref.roll_valid.any()   # the loop moves the actuator
    # the plant applied the roll where it acts: its truth is the engine's, bit for bit
    assert (a.science_truth_mm == ref.science_truth_mm).all() and (a.camera_truth_mm == ref.camera_truth_mm).all()
    assert (a.roll_command_step == np.arange(K)).all()
    assert (a.roll_command_rad == ref.roll_command_rad).all()
    assert (a.roll_command_held == ~ref.roll_valid).all()
    assert (a.roll_state_step == np.arange(1, K + 1)).all()        # RollState(k+1) for Estimate(k), as FsmState
    assert (a.roll_state_rad[:-1] == ref.roll_actuator_rad[1:]).all()
    assert initial_applied_rad(roll_actuator_params(sc), sc.seed) == ref.roll_actuator_rad[0]
    applied = np.concatenate([ref.roll_actuator_rad, a.roll_state_rad[-1:]])
    np.testing.assert_allclose(a.roll_state_rate_rad_per_s, np.diff(applied) / sc.dt_s, rtol=1e-12, atol=0)


@pytest.mark.parametrize('name', NAMES)
def test_roll_topics_every_step_recorded(runs, name):
    s, _a, _ref = runs[name]
    counts = B.topic_counts(s.bag_path)
    assert counts[T.ROLL_COMMAND] == counts[T.ROLL_STATE] == counts[T.FSM_COMMAND] == STEPS
    assert s.data['recorder']['why'] == 'complete'
    msgs = B.read_messages(s.bag_path)
    diag = {st.name for m in msgs[T.DIAGNOSTICS] for st in m.status}
    assert 'fgs/roll_actuator' in diag
    log = (s.run_dir / 'logs' / 'roll_actuator.log').read_text()
    line = next(x for x in log.splitlines() if '/roll_actuator: ' in x)
    assert 'lockstep; publishes ' in line and T.ROLL_STATE in line and T.ESTIMATE in line, line


@pytest.mark.parametrize('name', NAMES)
def test_evaluation_reports_the_roll_loop_as_the_engine(runs, name, tmp_path):
    s, _a, ref = runs[name]
    m = bagmetrics.evaluate(read_bag(s.bag_path))[0]
    assert m['roll_actuator'] == ref.metrics()['roll_actuator']
    assert m['roll_actuator']['travel_rad'] > 1e-5
    text = markdown_report(m, {}, tmp_path)
    assert f"Roll actuator ({m['roll_actuator']['architecture']}): travel " in text


@pytest.mark.realtime
def test_realtime_roll_loop_runs_and_halves_the_science_residual(tmp_path, ros_domain):
    """Realtime (wall clock, 3 s): the roll actuator keeps up, every node's inputs pass their checks, and the
    derotator takes σ̄_sci to the engine's with the roll loop (within 25 %), under 0.6 of the engine's without it."""
    from fgs_nodes.core.engine import run
    from fgs_nodes.core.scenario import load_scenario
    from fgs_nodes.graph.run import run_scenario
    path = f'{REPO_ROOT}/scenarios/gigabit_derotator.yaml'
    s = run_scenario(path, out_dir=tmp_path / 'rt', time_mode='realtime', domain_id=ros_domain, duration_s=DURATION_S,
                     progress=False)
    assert s.ok, s.message
    counts = B.topic_counts(s.bag_path)
    assert min(counts[T.ROLL_COMMAND], counts[T.ROLL_STATE]) >= 0.9 * STEPS, counts
    m = bagmetrics.evaluate(read_bag(s.bag_path))[0]
    assert m['input_rejections']['total'] == 0, m['input_rejections']
    assert m['roll_actuator']['architecture'] == 'derotator' and m['roll_actuator']['travel_rad'] > 1e-5
    with_roll = run(load_scenario(path, duration_s=DURATION_S)).metrics()['sigma_sci_arcsec']
    # the scenario the derotator's extends: the same loop without the roll actuator
    without = run(load_scenario(f'{REPO_ROOT}/scenarios/gigabit_rigid.yaml', duration_s=DURATION_S)).metrics()
    assert m['sigma_sci_arcsec'] == pytest.approx(with_roll, rel=0.25)
    assert m['sigma_sci_arcsec'] < 0.6 * without['sigma_sci_arcsec']
