"""The FGS node class: parameters declared from the schema, validated, read once; topics by canonical name."""
from __future__ import annotations

import json

import rclpy
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter

from .. import qos as Q
from .. import topics as T
from .. import trace as TR
from ..blocks import BlockPublisher, block_reading
from ..core.checks import node_problems
from ..core.params import SCHEMA, ParamSpec
from .messages import reading
from .parameters import ParameterError, descriptor
from .profiling import RECEIVED, _profiling

_UNSET = {
    'float': Parameter.Type.DOUBLE, 'int': Parameter.Type.INTEGER, 'bool': Parameter.Type.BOOL,
    'str': Parameter.Type.STRING, 'float_list': Parameter.Type.DOUBLE_ARRAY, 'str_list': Parameter.Type.STRING_ARRAY,
}


CAMERA_PREFIX = 'camera.'  # a node's copy of each camera's block: parameters camera.<name>.<key>


class FgsNode(Node):
    """A node whose parameters are ``SCHEMA[node_type]`` (:mod:`fgs_nodes.core.params`).

    Every parameter is declared with a descriptor (description with unit, range,
    read-only or tunable), checked by an on-set callback with ``ParamSpec.check``
    (bad values are refused with the reason) and read once into ``self.p``. Once
    the node runs (:meth:`announce`), a tunable parameter set with ``ros2 param
    set`` is checked the same way plus the node's cross-key rules, lands in
    ``self.p`` and in :meth:`take_changes`, which the node applies at its next
    step (and records with :meth:`publish_applied`); a structural one is refused.
    """

    node_type = ''
    reports_matched = True   # realtime: reports its matched endpoints (the coordinator waits for them; not an observer)

    def __init__(self, default_name: str, **node_options):
        # node_options: rclpy Node keywords, e.g. cli_args (name, namespace and params file of a node in a
        # composed process, nodes/composed.py)
        super().__init__(default_name, **node_options)
        self._specs: dict[str, ParamSpec] = {}
        self._running = False            # set by announce(): from then on, parameter sets are run-time changes
        self._changes: list[tuple[str, object]] = []
        self.camera_blocks = None        # nodes with camera.<name>.* parameters: {name: block} (cross-key rules)
        self._block_pubs: list[BlockPublisher] = []   # lockstep: the per-step topics' publishers (topic_publisher)
        try:   # $FGS_TRACE_DIR: callbacks and publishes traced (fgs_nodes.trace)
            self.tracer = TR.tracer(self.get_name())
        except OSError as exc:
            self._fail(f'{TR.TRACE_ENV}: cannot write the trace {exc.filename}: {exc.strerror or exc}')
        self.add_on_set_parameters_callback(self._on_set)
        self.add_post_set_parameters_callback(self._after_set)
        self.p = self.declare_specs(SCHEMA[self.node_type])
        self.check_problems(node_problems(self.node_type, self.p))
        self.time_mode = self.p.get('time_mode', 'lockstep')
        self.lockstep = self.time_mode == 'lockstep'

    def topic_publisher(self, msg_type, topic: str):
        """A publisher of ``msg_type`` on the canonical FGS ``topic`` (:mod:`fgs_nodes.topics`), by its
        relative name (so the node's namespace moves it) and with the topic's QoS in this time mode; in lockstep,
        for a per-step topic, a :class:`BlockPublisher` (its messages travel in blocks, ``topics.STEP_TOPICS``)."""
        if T.wire_topic(topic, self.time_mode) != topic:
            bp = BlockPublisher(self, topic)
            self._block_pubs.append(bp)
            return bp
        pub = self.create_publisher(msg_type, T.wire(topic), Q.qos_for(topic, self.time_mode))
        return pub if self.tracer is None else TR.TracedPublisher(pub, topic, self.tracer)

    def topic_subscription(self, msg_type, topic: str, callback, *, raw: bool = False, read=None, checks=None,
                           qos=None):
        """A subscription to the canonical FGS ``topic``, relative name and QoS as :meth:`topic_publisher`
        (profiling, ``$FGS_PROFILE_DIR``: the samples it receives are counted, :data:`RECEIVED`).

        ``read`` (with ``checks``, the node's :class:`~.inputs.InputChecks`): the messages are taken raw and
        read in place, ``callback`` gets ``read``'s view and bytes it refuses are counted as malformed
        (:func:`reading`). In lockstep a per-step topic is read from its blocks (``topics.STEP_TOPICS``):
        ``callback`` gets each carried message as it would have got it alone (typed, raw or read), a block that
        does not parse is counted as malformed (:func:`block_reading`). In lockstep, after each callback the node's
        :meth:`after_callback` runs and its blocks are sent (:meth:`flush_blocks`); with ``$FGS_TRACE_DIR`` the
        whole is traced (``cb0`` / ``cb1``, :mod:`fgs_nodes.trace`). ``qos``: another profile than the topic's
        (an observer's, ``qos.viewer_qos``)."""
        reject = (lambda reason, detail: checks.reject(topic, reason, detail)) if checks is not None else \
            (lambda reason, detail: self.get_logger().warning(f'{topic}: dropped a {reason} message ({detail})'))
        if read is not None:
            raw = True
            callback = reading(read, callback, reject)
        name = T.wire_topic(topic, self.time_mode)
        if name != topic:   # lockstep, a per-step topic: its blocks
            callback = block_reading(callback, reject, topic, None if raw else msg_type)
            from fgs_msgs.msg import StepBlock
            msg_type, raw = StepBlock, True
        inner_any, noted = callback, name

        def callback(msg, _inner=inner_any):   # what this node last did, for its heartbeat (_start_alive)
            _inner(msg)
            self._last_in = noted
            self._n_in += 1
        if _profiling():
            inner = callback

            def callback(msg, _inner=inner, _key=(self.get_name(), name)):
                RECEIVED[_key] = RECEIVED.get(_key, 0) + 1
                return _inner(msg)
        if self.lockstep:
            inner_cb = callback

            def callback(msg, _inner=inner_cb):
                _inner(msg)
                self.after_callback()
                self.flush_blocks()
            if self.tracer is not None:
                traced, trace = callback, self.tracer

                def callback(msg, _inner=traced, _name=name):
                    trace('cb0', _name)
                    _inner(msg)
                    trace('cb1', _name)
        return self.create_subscription(msg_type, T.wire(name), callback, qos or Q.qos_for(topic, self.time_mode),
                                        raw=raw)

    def after_callback(self) -> None:
        """lockstep: runs after each subscription callback, before the node's blocks are sent (a node that
        works on every input a block brought at once overrides it: the plant traces its ready steps here)."""

    def flush_blocks(self) -> None:
        """Send every block publisher's pending messages (lockstep; done after each callback)."""
        for bp in self._block_pubs:
            bp.flush()

    def declare_specs(self, specs, *, prefix: str = '') -> dict:
        """Declare ``specs`` as parameters ``<prefix><name>``; returns ``{name: checked value}``.

        A required parameter that is not set, or a bad value, stops the node with a message naming it.
        """
        out = {}
        for s in specs:
            name = prefix + s.name
            self._specs[name] = s
            try:
                if s.default is None or (isinstance(s.default, (list, tuple)) and not s.default):
                    value = _UNSET[s.type]
                else:
                    value = s.default
                # a copy of another node's block (camera.<name>.*) is read-only here: it is set there
                param = self.declare_parameter(name, value, descriptor(s, name, read_only=True if prefix else None))
            except Exception as exc:  # InvalidParameterValueException, type mismatch
                self._fail(f'parameter {name!r}: {exc}')
            v = param.value
            if v is None:
                if s.default is None:
                    self._fail(f'parameter {name!r} is required ({s.description}) and was not set')
                v = list(s.default) if isinstance(s.default, (list, tuple)) else s.default
            try:
                out[s.name] = s.check(list(v) if s.type.endswith('_list') else v)
            except ValueError as exc:
                self._fail(f'parameter {name!r}: {exc}')
        return out

    def declare_block_copy(self, node_type: str, prefix: str) -> dict | None:
        """A copy of an optional node's block (``params.OPTIONAL_NODE_TYPES``) as ``<prefix><key>`` (read-only
        here), as ``Scenario.ros_parameters`` gives it when the scenario has the block: ``{key: checked value}``,
        or None when the params file does not set its first key (the scenario has no such block)."""
        from ..core.params import OWN
        first, *rest = OWN[node_type]
        name = prefix + first.name
        self._specs[name] = first
        try:
            param = self.declare_parameter(name, _UNSET[first.type], descriptor(first, name, read_only=True))
        except Exception as exc:  # InvalidParameterValueException (the on-set check), type mismatch
            self._fail(f'parameter {name!r}: {exc}')
        if param.value is None:
            return None
        try:
            out = {first.name: first.check(param.value)}
        except ValueError as exc:
            self._fail(f'parameter {name!r}: {exc}')
        out.update(self.declare_specs(rest, prefix=prefix))
        return out

    def declare_cameras(self, names) -> dict:
        """Declare a copy of each named camera's block as ``camera.<name>.<key>`` (the ``fsc_camera``
        schema, read-only here), check this node's cross-key rules against them (kept in
        :attr:`camera_blocks` for run-time sets), and return ``{name: CameraParams}``; a bad block
        stops the node with a message naming it."""
        from ..core.camera import CameraParams
        from ..core.params import OWN
        self.camera_blocks = {n: self.declare_specs(OWN['fsc_camera'], prefix=f'{CAMERA_PREFIX}{n}.') for n in names}
        self.check_problems(node_problems(self.node_type, self.p, cameras=self.camera_blocks))
        try:
            return {n: CameraParams.from_params(n, b) for n, b in self.camera_blocks.items()}
        except ValueError as exc:
            self._fail(str(exc))

    def check_problems(self, problems) -> None:
        """Stop the node on the first ``(parameter, message)`` of ``core.checks.node_problems``."""
        for key, message in problems:
            self._fail(f'parameter {key!r}: {message}')

    def load_run_scenario(self):
        """The run's resolved scenario from the ``scenario_file`` parameter (infrastructure nodes);
        an unreadable or invalid file stops the node with a message naming it."""
        from pathlib import Path

        import yaml

        from ..core.scenario import ScenarioError, from_document
        path = Path(self.p['scenario_file'])
        try:
            text = path.read_text()
            sc = from_document(yaml.safe_load(text), source=path)
        except (OSError, UnicodeDecodeError, yaml.YAMLError, ScenarioError, AttributeError) as exc:
            self._fail(f'scenario_file {str(path)!r}: {exc}')
        self.scenario_text = text  # as read: the recorder stores it, the coordinator publishes it
        self.time_mode = sc.time_mode
        self.lockstep = self.time_mode == 'lockstep'
        return sc

    def describe(self) -> str:
        """What this node is, for its start-up line (nodes add their rates and roles)."""
        return self.node_type

    def announce(self) -> None:
        """The one start-up line a ROS user expects: node, type, time mode, what it publishes and
        subscribes to (topic names as resolved)."""
        pubs = sorted({p.topic_name for p in self.publishers} - {'/rosout', '/parameter_events'})
        subs = sorted({s.topic_name for s in self.subscriptions} - {'/parameter_events'})
        self.get_logger().info(f'{self.get_fully_qualified_name()}: {self.describe()}, {self.time_mode}; '
                               f'publishes {", ".join(pubs) or "nothing"}; subscribes {", ".join(subs) or "nothing"}')
        if any(not spec.read_only for spec in self._specs.values()) and getattr(self, '_applied_pub', None) is None:
            from rcl_interfaces.msg import ParameterEvent
            self._applied_pub = self.topic_publisher(ParameterEvent, T.APPLIED_PARAMETERS)
        if not self.lockstep and self.reports_matched:
            self._start_matched_reports()
        if self.node_type != 'lockstep_clock':
            self._start_alive()
        self._running = True

    # ------------------------------------------------------------ liveness: the heartbeat

    _last_in = None   # the topic of the last subscription callback that returned
    _n_in = 0         # how many returned

    def _start_alive(self) -> None:
        """Publish a heartbeat on ``topics.GRAPH_ALIVE`` every ``topics.ALIVE_PERIOD_S`` on the steady clock
        (sim time stops when the graph does), from this node's executor: a node whose executor hangs falls
        silent, and the coordinator names it (``lockstep_clock``: the liveness bound). JSON: ``node``, ``in``
        (the topic of its last callback, as sent: a lockstep block topic), ``n`` (callbacks so far)."""
        from rclpy.clock import Clock, ClockType
        from std_msgs.msg import String
        self._alive_pub = self.topic_publisher(String, T.GRAPH_ALIVE)
        name = self.get_name()

        def beat():
            self._alive_pub.publish(String(data=json.dumps({'node': name, 'in': self._last_in, 'n': self._n_in})))
        beat()
        self._alive_timer = self.create_timer(T.ALIVE_PERIOD_S, beat, clock=Clock(clock_type=ClockType.STEADY_TIME))

    # ------------------------------------------------------------ realtime: how connected this node is

    MATCHED_REPORT_PERIOD_S = 0.1   # [s] how often a realtime node looks at its endpoints (publishing on a change)

    def matched_counts(self) -> dict:
        """This node's endpoints on FGS topics and what each is matched with, by canonical topic name:
        ``{'pubs': {topic: matched subscriptions}, 'subs': {topic: matched publishers}}`` (ROS's own
        /rosout and /parameter_events left out). A publisher matched with every subscriber it should have
        delivers from its first message: what a realtime run needs before time starts, since its sensor
        topics are volatile (a message sent before the match is lost)."""
        ns, skip = self.get_namespace(), {'/rosout', '/parameter_events', T.GRAPH_MATCHED, T.GRAPH_ALIVE}
        pubs = {T.canonical(p.topic_name, ns): p.get_subscription_count() for p in self.publishers}
        subs = {T.canonical(s.topic_name, ns): s.get_publisher_count() for s in self.subscriptions}
        return {'pubs': {t: n for t, n in sorted(pubs.items()) if t not in skip},
                'subs': {t: n for t, n in sorted(subs.items()) if t not in skip}}

    def _start_matched_reports(self) -> None:
        """Realtime: publish :meth:`matched_counts` on ``topics.GRAPH_MATCHED`` (JSON, with the node's name)
        whenever they change; the coordinator starts time once every node's endpoints are matched."""
        from std_msgs.msg import String
        self._matched_pub = self.topic_publisher(String, T.GRAPH_MATCHED)
        self._matched_last = None

        def report():
            counts = self.matched_counts()
            if counts != self._matched_last:
                self._matched_last = counts
                self._matched_pub.publish(String(data=json.dumps({'node': self.get_name(), **counts})))
        report()
        self._matched_timer = self.create_timer(self.MATCHED_REPORT_PERIOD_S, report)

    # ------------------------------------------------------------ run-time (tunable) parameters

    def take_changes(self) -> list[tuple[str, object]]:
        """Tunable parameters set since the last call, ``[(name, value)]`` in the order set (``self.p``
        already holds them); a node calls it once per step and applies them from that step."""
        out, self._changes = self._changes, []
        return out

    def publish_applied(self, changes, stamp) -> None:
        """Record that ``changes`` apply from the step stamped ``stamp``: an ``rcl_interfaces/ParameterEvent``
        on ``topics.APPLIED_PARAMETERS`` (stamp = that step's time, so a lockstep bag stays deterministic)."""
        from rcl_interfaces.msg import ParameterEvent
        e = ParameterEvent()
        e.stamp = stamp
        e.node = T.canonical(self.get_fully_qualified_name(), self.get_namespace())  # as the bag's topics: namespace-free
        e.changed_parameters = [Parameter(n, value=v).to_parameter_msg() for n, v in changes]
        self._applied_pub.publish(e)
        self.get_logger().info(f'applied from t = {stamp.sec + stamp.nanosec * 1e-9:.3f} s: '
                               + ', '.join(f'{n} = {v}' for n, v in changes))

    _thread = None   # the node's realtime loop (start_loop), if any

    def start_loop(self, target) -> None:
        """Start the node's realtime loop ``target`` on its own thread, once (a second call does nothing);
        the loop ends when :attr:`stop_event` is set (:meth:`stop_threads`) or the context shuts down."""
        import threading
        if self._thread is None:
            self.stop_event = threading.Event()
            self._thread = threading.Thread(target=target, name=f'{self.get_name()}-loop', daemon=True)
            self._thread.start()

    def loop_stopped(self) -> bool:
        """The realtime loop should end: :meth:`stop_threads` was called or the context shut down."""
        return self.stop_event.is_set() or not rclpy.ok(context=self.context)

    def stop_threads(self) -> None:
        """Stop the node's own threads (called before it is destroyed): the :meth:`start_loop` thread."""
        if self._thread is not None:
            self.stop_event.set()
            self._thread.join(timeout=2.0)

    def _fail(self, message: str):
        self.get_logger().error(message)
        raise ParameterError(f'{self.get_name()}: {message}')

    def _on_set(self, params) -> SetParametersResult:
        """Every value against its spec; at run time also the node's cross-key rules on the values it would
        have (``core.checks``: estimator weights pairing with inputs and summing > 0, ...)."""
        proposed = dict(self.p) if self._running else {}
        for prm in params:
            s = self._specs.get(prm.name)
            if s is None or prm.value is None:
                continue
            try:
                v = prm.value
                v = s.check(list(v) if s.type.endswith('_list') else v)
            except ValueError as exc:
                return SetParametersResult(successful=False, reason=f'{prm.name}: {exc}')
            if self._running and s.read_only:
                return SetParametersResult(successful=False, reason=f'{prm.name} is structural (read-only for the '
                                                                    'run): set it in the scenario')
            proposed[prm.name] = v
        if self._running:
            for key, message in node_problems(self.node_type, proposed, cameras=self.camera_blocks):
                return SetParametersResult(successful=False, reason=f'{key}: {message}')
        return SetParametersResult(successful=True)

    def _after_set(self, params) -> None:
        if not self._running:
            return
        for prm in params:
            s = self._specs[prm.name]
            v = s.check(list(prm.value) if s.type.endswith('_list') else prm.value)
            self.p[prm.name] = v
            self._changes.append((prm.name, v))
