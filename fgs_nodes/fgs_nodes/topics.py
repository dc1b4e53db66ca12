"""Topic names, message types and the lockstep step constants of the FGS node graph, defined once.

Every node, the recorder, the launcher, the bag layer and the evaluation import
this module; nothing else spells a topic name. It imports nothing from ROS, so
the bag layer and the evaluation stay rclpy-free; the QoS profiles of these
topics are in :mod:`fgs_nodes.qos`.

Names, said once:

* the constants here (``ATTITUDE = '/fgs/disturbance/attitude'``, ``CLOCK = '/clock'``, ...) are the
  **canonical** names: those of a graph in the root namespace, and the names a bag records whatever
  the namespace of the run (so a bag, its evaluation and its replay do not depend on where it ran);
* nodes create their publishers and subscriptions with the **relative** name, :func:`wire`
  (``fgs/disturbance/attitude``, ``clock``, ``diagnostics``), which ROS resolves against the node's
  namespace: ``--ros-args -r __ns:=/bench1`` (``fgs run --namespace bench1``) moves every topic of
  the graph, ``/clock`` and ``/diagnostics`` included, to ``/bench1/...``, so two graphs share one
  ROS domain without seeing each other. :func:`resolved` is the name on the wire for a namespace.

The ``fgs/`` prefix is part of the relative name, not the nodes' namespace, so that the root
namespace keeps ROS's conventional ``/clock`` (``use_sim_time``) and ``/diagnostics``.
"""
from __future__ import annotations

import re

NS = '/fgs'
ATTITUDE = '/fgs/disturbance/attitude'
PLANT_TRUTH = '/fgs/plant/truth'
ESTIMATE = '/fgs/estimator/estimate'
FSM_COMMAND = '/fgs/fsm/command'
FSM_STATE = '/fgs/fsm/state'
ROLL_COMMAND = '/fgs/roll/command'   # the roll actuator node's PI roll command (a scenario with a roll_actuator block)
ROLL_STATE = '/fgs/roll/state'       # its applied roll angle (what the plant applies)
LOCKSTEP_ACK = '/fgs/lockstep/ack'
CLOCK = '/clock'
SCENARIO = '/fgs/scenario'
DIAGNOSTICS = '/diagnostics'  # the ROS convention's topic: what each node received and rejected
APPLIED_PARAMETERS = '/fgs/parameters/applied'  # run-time parameter changes, stamped with the step they apply from
GYRO = '/fgs/gyro/rate'    # gondola body rates (sensor_msgs/Imu angular_velocity [rad/s]; fgs import, the gyro node)
RECORDER_PROGRESS = '/fgs/recorder/progress'  # the recorder's progress (fgs_msgs/StepAck, step = steps recorded) every
#                                              RECORDER_ACK_EVERY steps: what paces the lockstep /clock. Not recorded
GRAPH_MATCHED = '/fgs/graph/matched'  # realtime: each node's matched endpoint counts (std_msgs/String, JSON) before the
#                                       start; the coordinator starts time only once every one is connected. Not
#                                       recorded (not in MSG_TYPES): it says how the graph connected, not what it did

GRAPH_ALIVE = '/fgs/graph/alive'  # every node's heartbeat (std_msgs/String, JSON: node, its last callback) every
#                                   ALIVE_PERIOD_S on the steady clock, from its executor: the coordinator names a node
#                                   that falls silent (a hang, a deadlock, SIGSTOP). Not recorded (not in MSG_TYPES)
ALIVE_PERIOD_S = 0.25   # [s] the heartbeat's period

STEP_TOPICS = (ATTITUDE, PLANT_TRUTH, ESTIMATE, FSM_COMMAND, FSM_STATE)  # one message per step (K per run)
ROLL_TOPICS = (ROLL_COMMAND, ROLL_STATE)   # per-step too, in a run with a roll actuator (:func:`step_topics`)
"""lockstep: the messages of :data:`STEP_TOPICS` travel in blocks, runs of consecutive steps as one
``fgs_msgs/StepBlock`` sample on :func:`block_topic` (``/fgs/plant/truth/block``): each node sends at the end of
a callback every step it computed in it, and between two camera frames the loop has nothing to wait for, so a
block carries the steps up to the next frame. The recorder records each carried message on its own topic, so a
bag is the same; realtime sends one message per step on the topic itself."""
CAMERA_TRUTH = '/fgs/plant/camera_truth'
"""lockstep: the cameras' share of each step's PlantTruth, sent in blocks before the rest (fgs_msgs/PlantTruth
with no science stars: the fields up to ``camera_y_mm`` as in the full one, the science arrays empty). A frame
waits for the cameras' truth only; the science stars are traced after it goes out, while the cameras work. Not
recorded (the bag has the full PlantTruth on :data:`PLANT_TRUTH`); realtime has no such topic (the cameras read
PlantTruth)."""
BLOCK_TOPICS = STEP_TOPICS + ROLL_TOPICS + (CAMERA_TRUTH,)  # lockstep: the topics that travel in blocks (K per run)


def step_topics(roll: bool = False) -> tuple[str, ...]:
    """The per-step topics of a run (one message per step, K per run): :data:`STEP_TOPICS`, and with a roll
    actuator (``roll``) :data:`ROLL_TOPICS`."""
    return STEP_TOPICS + (ROLL_TOPICS if roll else ())


def block_topic(topic: str) -> str:
    """``/fgs/plant/truth`` -> ``/fgs/plant/truth/block``: where ``topic``'s messages travel in lockstep."""
    return topic + '/block'


def wire_topic(topic: str, time_mode: str) -> str:
    """The canonical name ``topic``'s messages travel on in ``time_mode``: its :func:`block_topic` for a
    per-step topic in lockstep (:data:`BLOCK_TOPICS`), else ``topic`` itself."""
    return block_topic(topic) if time_mode == 'lockstep' and topic in BLOCK_TOPICS else topic


RUN_AHEAD_STEPS = 100      # (> CLOCK_EVERY_STEPS) disturbance / cameras may work this far ahead of /clock
RECORDER_LAG_STEPS = 300  # /clock waits when the recorder is this far behind
RECORDER_ACK_EVERY = 10    # recorder reports its progress every N steps
CLOCK_EVERY_STEPS = 50     # lockstep /clock ticks at every 50th completed step (and at the end)
MAX_STEP_GAP = 100         # realtime: a per-step message whose step jumps further ahead is rejected
DIAGNOSTICS_EVERY_STEPS = 100  # each checking node publishes its counts every 100th step (and at the last)
DIAGNOSTIC_NODES = ('optics_plant', 'estimator', 'fsm_controller')  # + every camera (and a roll actuator)


_NS_SEGMENT = re.compile(r'[A-Za-z_][A-Za-z0-9_]*$')


def normalize_namespace(namespace: str | None) -> str:
    """``'/bench1'`` from ``'bench1'``, ``'/bench1'`` or ``'/bench1/'``; ``'/'`` for none or ``'/'``.

    Raises
    ------
    ValueError
        Not a ROS namespace: segments of letters, digits and ``_``, not starting with a digit (ROS 2's
        rules), e.g. ``'bench-1'`` or ``'1st'``.
    """
    ns = (namespace or '/').strip()
    segments = [s for s in ns.strip('/').split('/')] if ns.strip('/') else []
    for seg in segments:
        if not _NS_SEGMENT.match(seg):
            raise ValueError(f'namespace {namespace!r}: expected ROS name segments of letters, digits and _, '
                             f'not starting with a digit, separated by / (e.g. bench1 or lab/bench1); '
                             f'{seg!r} is not one')
    return '/' + '/'.join(segments)


def wire(topic: str) -> str:
    """The relative name a node uses for the canonical ``topic``: ``'/fgs/fsm/command'`` -> ``'fgs/fsm/command'``."""
    if not topic.startswith('/'):
        raise ValueError(f'{topic!r}: expected a canonical (absolute) FGS topic name')
    return topic[1:]


def resolved(topic: str, namespace: str | None = '/') -> str:
    """The canonical ``topic`` as seen on the wire in ``namespace``: ``('/clock', '/bench1')`` -> ``'/bench1/clock'``."""
    ns = normalize_namespace(namespace)
    return topic if ns == '/' else ns + topic


def node_remaps(name: str, namespace: str | None = '/') -> list[str]:
    """The ``--ros-args`` remaps of an FGS node named ``name`` in ``namespace``: ``-r __node:=<name>``, and in a
    namespace ``-r __ns:=<ns> -r /clock:=<ns>/clock`` (rclpy's sim-time subscription is the absolute
    ``/clock``; the graph's coordinator publishes the namespace's). A node process and a node of a composed
    process get the same."""
    ns = normalize_namespace(namespace)
    remaps = ['-r', f'__node:={name}']
    if ns != '/':
        remaps += ['-r', f'__ns:={ns}', '-r', f'{CLOCK}:={resolved(CLOCK, ns)}']
    return remaps


def canonical(name: str, namespace: str | None = '/') -> str:
    """Inverse of :func:`resolved`: ``('/bench1/clock', '/bench1')`` -> ``'/clock'``; a name outside
    ``namespace`` is returned unchanged."""
    ns = normalize_namespace(namespace)
    return name[len(ns):] if ns != '/' and name.startswith(ns + '/') else name


def clock_ticks(n_steps: int) -> list[int]:
    """Steps at which the lockstep coordinator publishes /clock: 0, 50, 100, ... (< K) and K."""
    return list(range(0, n_steps, CLOCK_EVERY_STEPS)) + [n_steps]


def diagnostics_steps(n_steps: int) -> list[int]:
    """Steps after which each node of :func:`diagnostic_nodes` publishes /diagnostics: 99, 199, ... and K-1."""
    every = DIAGNOSTICS_EVERY_STEPS
    out = list(range(every - 1, n_steps, every))
    return out + ([n_steps - 1] if n_steps and (not out or out[-1] != n_steps - 1) else [])


def diagnostic_nodes(cameras, *, roll: bool = False) -> list[str]:
    """The nodes that check what they receive and publish their counts on /diagnostics (with a roll actuator,
    ``roll``, keyword only: ``roll_actuator`` too)."""
    return [*DIAGNOSTIC_NODES, *cameras, *(('roll_actuator',) if roll else ())]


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
    ROLL_COMMAND: 'fgs_msgs/msg/RollCommand',
    ROLL_STATE: 'fgs_msgs/msg/RollState',
    LOCKSTEP_ACK: 'fgs_msgs/msg/StepAck',
    CLOCK: 'rosgraph_msgs/msg/Clock',
    SCENARIO: 'std_msgs/msg/String',
    DIAGNOSTICS: 'diagnostic_msgs/msg/DiagnosticArray',
    APPLIED_PARAMETERS: 'rcl_interfaces/msg/ParameterEvent',
    GYRO: 'sensor_msgs/msg/Imu',
}
CENTROID_TYPE = 'fgs_msgs/msg/Centroid'

SENSOR_TOPICS = (ATTITUDE, PLANT_TRUTH, ESTIMATE, GYRO)  # + centroid topics
COMMAND_TOPICS = (FSM_COMMAND, FSM_STATE, ROLL_COMMAND, ROLL_STATE, LOCKSTEP_ACK, CLOCK, DIAGNOSTICS, APPLIED_PARAMETERS,
                  RECORDER_PROGRESS)


VIEWER_NODE = 'foxglove_bridge'   # the Foxglove bridge (fgs run --foxglove): an observer of the graph
VIEWED_TOPICS = (ESTIMATE, FSM_COMMAND, FSM_STATE, PLANT_TRUTH, DIAGNOSTICS, SCENARIO)  # + centroid topics
"""What the Foxglove bridge serves (``fgs run --foxglove``), with every camera's centroids (and, with a roll
actuator, :data:`ROLL_TOPICS`): the loop's signals, the science-field residual (the science stars' displacements in
PlantTruth), the nodes' checks and the scenario. It subscribes to each but /fgs/scenario (which it has from the
run's scenario file)."""


def viewed_topics(cameras, *, roll: bool = False) -> dict[str, str]:
    """``{topic: type}`` the Foxglove bridge serves for these cameras (:data:`VIEWED_TOPICS`), centroids first; with
    a roll actuator (``roll``, keyword only) also the roll command and state (:data:`ROLL_TOPICS`)."""
    out = {centroid_topic(c): CENTROID_TYPE for c in cameras}
    out.update((t, MSG_TYPES[t]) for t in VIEWED_TOPICS + (ROLL_TOPICS if roll else ()))
    return out


def all_topics(cameras, *, roll: bool = False) -> dict[str, str]:
    """``{topic: type}`` of every FGS topic for these cameras (what the recorder records); the
    :data:`ROLL_TOPICS` only with a roll actuator (``roll``, keyword only)."""
    out = {t: ty for t, ty in MSG_TYPES.items() if roll or t not in ROLL_TOPICS}
    for c in cameras:
        out[centroid_topic(c)] = CENTROID_TYPE
    return out
