"""The realtime start condition of the coordinator (nodes/lockstep_clock.py): every node's own endpoints matched.

``unmatched_endpoints`` is the rule (ROS-free); the graph tests run it (every realtime run starts through it)."""
import pytest

from fgs_nodes import topics as T
from fgs_nodes.nodes.lockstep_clock import expected_endpoints, unmatched_endpoints

CAMS = ['fsc1', 'fsc2']
EXPECTED = expected_endpoints(CAMS, CAMS, lockstep=False)   # realtime, with the recorder: acks 2 writers, 2 readers


def _connected():
    """Reports of a fully matched superbit_multi graph's camera fsc1 and estimator (what their endpoints match)."""
    return {
        'fsc1': {'pubs': {T.centroid_topic('fsc1'): 2, T.LOCKSTEP_ACK: 2, T.DIAGNOSTICS: 1,
                          T.APPLIED_PARAMETERS: 0},
                 'subs': {T.PLANT_TRUTH: 1, T.CLOCK: 1}},
        'estimator': {'pubs': {T.ESTIMATE: 2, T.DIAGNOSTICS: 1},
                      'subs': {T.centroid_topic('fsc1'): 1, T.centroid_topic('fsc2'): 1, T.LOCKSTEP_ACK: 2,
                               T.CLOCK: 1}},
    }


def test_a_fully_matched_graph_starts():
    assert unmatched_endpoints(_connected(), EXPECTED, {'fsc1', 'estimator'}) == []


@pytest.mark.parametrize('node,kind,topic,n,line', [
    # the camera's ack writer matched only 1 of its 2 readers (the remote estimator's not yet): no start
    ('fsc1', 'pubs', T.LOCKSTEP_ACK, 1, 'fsc1: /fgs/lockstep/ack matched with 1/2 subscribers'),
    # the estimator's ack reader does not know one camera's writer yet (its data would wait for a heartbeat)
    ('estimator', 'subs', T.LOCKSTEP_ACK, 1, 'estimator: /fgs/lockstep/ack matched with 1/2 publishers'),
    ('estimator', 'subs', T.centroid_topic('fsc2'), 0, 'estimator: /fgs/fsc2/centroid matched with 0/1 publishers'),
    ('fsc1', 'pubs', T.centroid_topic('fsc1'), 1, 'fsc1: /fgs/fsc1/centroid matched with 1/2 subscribers'),
])
def test_an_endpoint_short_of_its_matches_holds_the_start_and_is_named(node, kind, topic, n, line):
    r = _connected()
    r[node][kind][topic] = n
    assert unmatched_endpoints(r, EXPECTED, {'fsc1', 'estimator'}) == [line]


def test_a_node_that_has_not_reported_holds_the_start():
    r = _connected()
    del r['estimator']
    assert unmatched_endpoints(r, EXPECTED, {'fsc1', 'estimator'}) == ['estimator: no endpoint report yet']


def test_only_the_nodes_asked_for_are_needed_and_topics_outside_the_graph_are_not_checked():
    r = _connected()
    r['fsc1']['pubs']['/some/other/topic'] = 0        # e.g. a node's extra publisher: not an FGS graph topic
    assert unmatched_endpoints(r, EXPECTED, {'fsc1'}) == []
    assert unmatched_endpoints(r, EXPECTED, set()) == []


@pytest.mark.parametrize('lockstep,recorder,progress_subs,fsm_subs', [
    (True, True, 1, 2),      # lockstep, recorded: plant + recorder; the coordinator takes the recorder's progress
    (True, False, None, 2),  # no recorder: the FsmState paces the clock (plant + coordinator)
    (False, True, None, 3),  # realtime: plant + recorder + the coordinator (the loop made its steps)
])
def test_what_the_coordinator_subscribes_to_is_in_the_expected_graph(lockstep, recorder, progress_subs, fsm_subs):
    e = expected_endpoints(CAMS, CAMS, lockstep=lockstep, recorder=recorder)
    assert e.get(T.RECORDER_PROGRESS, (None, None))[1] == progress_subs
    # lockstep: the per-step topics are counted where their messages travel, on their blocks
    fsm = T.block_topic(T.FSM_STATE) if lockstep else T.FSM_STATE
    assert e[fsm][1] == fsm_subs
    assert all((T.block_topic(t) in e) == lockstep and (t in e) != lockstep for t in T.STEP_TOPICS), sorted(e)
    assert e[T.LOCKSTEP_ACK] == (2, 1 + int(recorder))   # the cameras' acks: the estimator (and the recorder) take them


@pytest.mark.parametrize('lockstep', [True, False])
def test_a_foxglove_bridge_is_one_more_subscriber_of_what_it_serves(lockstep):
    """fgs run --foxglove: the coordinator starts time once the bridge's subscriptions are connected too."""
    plain = expected_endpoints(CAMS, CAMS, lockstep=lockstep)
    viewed = expected_endpoints(CAMS, CAMS, lockstep=lockstep, viewer=True)
    mode = 'lockstep' if lockstep else 'realtime'
    served = {T.wire_topic(t, mode) for t in T.viewed_topics(CAMS) if t != T.SCENARIO}
    assert served <= set(plain) and len(served) == len(CAMS) + 5
    assert {t: (n[0], n[1] + (t in served)) for t, n in plain.items()} == viewed


@pytest.mark.parametrize('lockstep', [True, False])
def test_a_roll_actuator_adds_its_topics_and_takes_the_estimate(lockstep):
    """A roll actuator: its command (the recorder's) and state (the plant's and the recorder's) on their blocks in
    lockstep, one more reader of the estimate and one more /diagnostics writer; none of it without one."""
    plain = expected_endpoints(CAMS, CAMS, lockstep=lockstep)
    roll = expected_endpoints(CAMS, CAMS, lockstep=lockstep, roll=True)
    wire = (lambda t: T.block_topic(t)) if lockstep else (lambda t: t)
    assert not any(wire(t) in plain for t in T.ROLL_TOPICS)
    assert roll[wire(T.ROLL_COMMAND)] == (1, 1) and roll[wire(T.ROLL_STATE)] == (1, 2)
    assert roll[wire(T.ESTIMATE)] == (1, plain[wire(T.ESTIMATE)][1] + 1)
    assert roll[T.DIAGNOSTICS] == (plain[T.DIAGNOSTICS][0] + 1, plain[T.DIAGNOSTICS][1])
    assert set(roll) - set(plain) == {wire(t) for t in T.ROLL_TOPICS}


def test_a_foxglove_bridge_serves_the_roll_topics_of_a_run_with_a_roll_actuator():
    """fgs run --foxglove with a roll actuator: the bridge's channels add /fgs/roll/command and /fgs/roll/state
    (none without one), and the coordinator waits for its subscriptions to them as to the others'."""
    from conftest import REPO_ROOT
    from fgs_nodes.core.scenario import load_scenario
    from fgs_nodes.nodes.foxglove_bridge import channel_topics
    from fgs_nodes.nodes.lockstep_clock import scenario_endpoints
    sc = load_scenario(f'{REPO_ROOT}/scenarios/gigabit_derotator.yaml')
    plain = sc.without('roll_actuator')
    served = channel_topics(sc)
    assert set(served) - set(channel_topics(plain)) == set(T.ROLL_TOPICS)
    assert served[T.ROLL_COMMAND] == 'fgs_msgs/msg/RollCommand' and served[T.ROLL_STATE] == 'fgs_msgs/msg/RollState'
    assert not set(T.ROLL_TOPICS) & set(channel_topics(plain))
    for s in (sc, plain):
        mode = s.time_mode
        e, viewed = scenario_endpoints(s), scenario_endpoints(s, viewer=True)
        more = {t for t in viewed if viewed[t][1] == e[t][1] + 1}
        assert more == {T.wire_topic(t, mode) for t in channel_topics(s) if t != T.SCENARIO}
