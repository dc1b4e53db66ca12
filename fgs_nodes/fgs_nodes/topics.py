"""Topic names, message types and the lockstep step constants of the FGS node graph, defined once.

Every node, the recorder, the launcher, the bag layer and the evaluation import
this module; nothing else spells a topic name. It imports nothing from ROS, so
the bag layer and the evaluation stay rclpy-free; the QoS profiles of these
topics are in :mod:`fgs_nodes.qos`.
"""
from __future__ import annotations

NS = '/fgs'
ATTITUDE = '/fgs/disturbance/attitude'
PLANT_TRUTH = '/fgs/plant/truth'
ESTIMATE = '/fgs/estimator/estimate'
FSM_COMMAND = '/fgs/fsm/command'
FSM_STATE = '/fgs/fsm/state'
LOCKSTEP_ACK = '/fgs/lockstep/ack'
CLOCK = '/clock'
SCENARIO = '/fgs/scenario'
DIAGNOSTICS = '/diagnostics'  # the ROS convention's topic: what each node received and rejected
APPLIED_PARAMETERS = '/fgs/parameters/applied'  # run-time parameter changes, stamped with the step they apply from

RUN_AHEAD_STEPS = 100      # (> CLOCK_EVERY_STEPS) disturbance / cameras may work this far ahead of /clock
RECORDER_LAG_STEPS = 300  # /clock waits when the recorder is this far behind
RECORDER_ACK_EVERY = 10    # recorder reports its progress every N steps
CLOCK_EVERY_STEPS = 50     # lockstep /clock ticks at every 50th completed step (and at the end)
MAX_STEP_GAP = 100         # realtime: a per-step message whose step jumps further ahead is rejected
DIAGNOSTICS_EVERY_STEPS = 100  # each checking node publishes its counts every 100th step (and at the last)
DIAGNOSTIC_NODES = ('optics_plant', 'estimator', 'fsm_controller')  # + every camera


def clock_ticks(n_steps: int) -> list[int]:
    """Steps at which the lockstep coordinator publishes /clock: 0, 50, 100, ... (< K) and K."""
    return list(range(0, n_steps, CLOCK_EVERY_STEPS)) + [n_steps]


def diagnostics_steps(n_steps: int) -> list[int]:
    """Steps after which each node of :func:`diagnostic_nodes` publishes /diagnostics: 99, 199, ... and K-1."""
    every = DIAGNOSTICS_EVERY_STEPS
    out = list(range(every - 1, n_steps, every))
    return out + ([n_steps - 1] if n_steps and (not out or out[-1] != n_steps - 1) else [])


def diagnostic_nodes(cameras) -> list[str]:
    """The nodes that check what they receive and publish their counts on /diagnostics."""
    return [*DIAGNOSTIC_NODES, *cameras]


def centroid_topic(camera: str) -> str:
    """``/fgs/<camera>/centroid``."""
    return f'{NS}/{camera}/centroid'


# topic -> ROS type name (rosbags / rosidl spelling); centroid topics are added per camera
MSG_TYPES = {
    ATTITUDE: 'fgs_msgs/msg/Attitude',
    PLANT_TRUTH: 'fgs_msgs/msg/PlantTruth',
    ESTIMATE: 'fgs_msgs/msg/Estimate',
    FSM_COMMAND: 'fgs_msgs/msg/FsmCommand',
    FSM_STATE: 'fgs_msgs/msg/FsmState',
    LOCKSTEP_ACK: 'fgs_msgs/msg/StepAck',
    CLOCK: 'rosgraph_msgs/msg/Clock',
    SCENARIO: 'std_msgs/msg/String',
    DIAGNOSTICS: 'diagnostic_msgs/msg/DiagnosticArray',
    APPLIED_PARAMETERS: 'rcl_interfaces/msg/ParameterEvent',
}
CENTROID_TYPE = 'fgs_msgs/msg/Centroid'

SENSOR_TOPICS = (ATTITUDE, PLANT_TRUTH, ESTIMATE)  # + centroid topics
COMMAND_TOPICS = (FSM_COMMAND, FSM_STATE, LOCKSTEP_ACK, CLOCK, DIAGNOSTICS, APPLIED_PARAMETERS)


def all_topics(cameras) -> dict[str, str]:
    """``{topic: type}`` of every FGS topic for these cameras (what the recorder records)."""
    out = dict(MSG_TYPES)
    for c in cameras:
        out[centroid_topic(c)] = CENTROID_TYPE
    return out
