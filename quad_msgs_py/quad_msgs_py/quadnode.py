"""What every quadsitl node shares: readiness handshake, events, diagnostics, spinning.

Nodes stay thin: subclasses convert messages (quad_msgs_py.convert) and delegate to a
ROS-free core; this base only handles the graph plumbing.
"""
from __future__ import annotations

import argparse
import json
import os
import time

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.task import Future

from . import callbacks
from . import diagnostics as D
from . import convert as C
from . import faults as F
from .convert import MessageError, header_ns, raw_stamp_ns
from . import topics as T
from .graph import CONTROLLER as CONTROLLER_NODE, PLANT as PLANT_NODE
from .graph import LAUNCHED_ENV, active_observers, expected_subscribers, graph_plan, is_replay
from .qos import acting_reader_qos, qos_for, realtime_qos

# DDS stays on this machine unless the user opted in (set before any rclpy.init).
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')


def load_run_config(path: str) -> dict:
    with open(path, encoding='utf-8') as f:
        return json.load(f)


class QuadNode(Node):
    """A node of the quadsitl graph, built from the resolved run configuration."""

    def __init__(self, node_name: str, config: dict, joining: tuple[str, ...] = ()):
        """joining: observers started into the running graph, beyond the configured ones."""
        #: injected faults (quad_msgs_py.faults): run.faults' for this node, and quad fault's
        self.faults = F.FaultState([f for f in F.parse_schedule(config['run'].get('faults'))
                                    if f.node == node_name], float(config['run']['rate_hz']))
        self._all_publishers: list = []           # this node's (silenced by a fault)
        super().__init__(node_name)
        self.config = config
        run = config['run']
        self.rate_hz = float(run['rate_hz'])
        self.observer_names = active_observers(config) + [
            n for n in joining if n not in active_observers(config)]
        self.plan = graph_plan(self.observer_names, config['controller']['feedback'],
                               is_replay(config), run['mode'] == 'realtime',
                               launcher=bool(os.environ.get(LAUNCHED_ENV)))
        self.realtime = run['mode'] == 'realtime'
        #: realtime: the estimate topics' deadline and lease (None in lockstep)
        self.realtime_qos = realtime_qos(config)
        self.finished = False
        self._ready_sent = False
        self._publishers_to_match: list = []
        self._diag_pub = None
        self._ready_pub = None
        self._last_stamp_ns = 0
        self._next_health_step: int | None = None
        self._health_phase = self.health_phase()
        self.event_counts: dict[str, int] = {}
        self._own_section = _UNDECLARED           # declare_configuration sets it

    # -- every callback and publisher: faults and the container's watch --------------------
    def create_subscription(self, msg_type, topic, callback, qos_profile, **kwargs):
        return super().create_subscription(msg_type, topic, self._guarded(callback, topic),
                                           qos_profile, **kwargs)

    def create_timer(self, timer_period_sec, callback, *args, **kwargs):
        return super().create_timer(timer_period_sec,
                                    self._guarded(callback, f'timer {timer_period_sec:g} s'),
                                    *args, **kwargs)

    def create_publisher(self, *args, **kwargs):
        """Every publisher, rclpy's own /parameter_events too (Node.__init__ creates it after
        QuadNode set the list up): a `silent` fault silences them all."""
        pub = super().create_publisher(*args, **kwargs)
        self._all_publishers.append(pub)
        if self.faults.silent:
            pub.publish = _dropped
        return pub

    def _guarded(self, callback, what: str):
        """The callback as the executor calls it: nothing once the node has finished (it is
        destroyed after the executor's batch) or while it is frozen (a `freeze` fault), and
        told to the container's CallbackWatch when there is one."""
        node, faults, watch = self, self.faults, callbacks.ACTIVE
        label = f'{getattr(callback, "__name__", "callback")} ({what})'
        if watch is None:
            def guarded(*args):
                if faults.frozen or node.finished:
                    return None
                return callback(*args)
        else:                   # one frame per callback, not two: this is the step's path
            name = self.get_name()

            def guarded(*args):
                if faults.frozen or node.finished:
                    return None
                watch.since = time.monotonic()
                watch.node, watch.callback = name, label
                try:
                    return callback(*args)
                finally:
                    watch.node = None
        guarded.__name__ = label
        return guarded

    def fault_step(self, k: int) -> None:
        """Called by the node at each step k it handles: begin the faults due at k (each
        reported as a `fault` event stamped k, before it can silence the node)."""
        if self.faults.next_step is None or k < self.faults.next_step:
            return
        for fault in self.faults.due(k):
            self._begin_fault(fault, k)

    def _begin_fault(self, fault, k: int) -> None:
        """Report the fault (stamped k) while the node can still publish, then apply it."""
        stamp = C.stamp_ns(max(k, 0), self.rate_hz)
        if fault.kind != F.CLEAR:
            self.event('fault', f'{self.get_name()} {fault.describe()} from step {k}', stamp)
        if fault.kind == F.STALL:
            time.sleep(fault.for_s)           # the callback handling step k blocks
            return
        self.faults.apply(fault)
        for pub in self._all_publishers:
            if self.faults.silent:
                pub.publish = _dropped
            else:
                pub.__dict__.pop('publish', None)
        if fault.kind == F.CLEAR:
            self.event('fault', f'{self.get_name()} cleared at step {k}', stamp)

    # -- construction helpers ----------------------------------------------------------
    def publisher(self, topic: str, msg_type=None):
        msg_type = msg_type or T.message_class(T.type_of(topic))
        pub = self.create_publisher(msg_type, topic, qos_for(topic, self.realtime_qos))
        need = expected_subscribers(self.plan, self.get_name(), topic)
        if need:
            self._publishers_to_match.append((pub, topic, need))
        return pub

    def subscription(self, topic: str, callback, raw: bool = False, msg_type=None,
                     acting: bool = False, event_callbacks=None):
        """acting: a reader this node acts on step by step (realtime: depth 1, the newest
        step; quad_msgs_py.qos.acting_reader_qos); event_callbacks: rclpy's
        SubscriptionEventCallbacks (deadline, liveliness)."""
        msg_type = msg_type or T.message_class(T.type_of(topic))
        qos = (acting_reader_qos if acting else qos_for)(topic, self.realtime_qos)
        return self.create_subscription(msg_type, topic, callback, qos, raw=raw,
                                        event_callbacks=event_callbacks)

    def start_handshake(self):
        """Publish diagnostics/ready; announce readiness once every publisher has matched.
        A node that has not declared its configuration as parameters does so now, all
        read-only (the plant's physics, the recorder's run)."""
        from std_msgs.msg import String
        if self._own_section is _UNDECLARED:
            self.declare_configuration(read_only_reason='the physics and the contract of '
                                                        'the run are fixed at start-up')
        if self._diag_pub is None and T.DIAGNOSTICS in self.plan[self.get_name()]['pub']:
            self._diag_pub = self.publisher(T.DIAGNOSTICS)
        # The announcement's own writer must match the plant's reader too, so the sample is
        # never left to transient-local late-joiner delivery.
        self._ready_pub = self.publisher(T.SYNC_READY, String)
        self._ready_msg = String(data=self.get_name())
        self._handshake_started = time.monotonic()
        self._reported_unmatched = False
        self._ready_timer = self.create_timer(0.02, self._check_ready)

    def unmatched(self) -> list[str]:
        return [f'{topic} ({pub.get_subscription_count()}/{need})'
                for pub, topic, need in self._publishers_to_match
                if pub.get_subscription_count() < need]

    def _check_ready(self):
        if self._ready_sent:
            return
        unmatched = self.unmatched()
        if unmatched:
            waited = time.monotonic() - self._handshake_started
            if waited > 5.0 and not self._reported_unmatched:
                self._reported_unmatched = True
                self.get_logger().warning(f'not ready after {waited:.1f} s: unmatched '
                                          f'publishers {unmatched}')
            return
        self.get_logger().info('ready: every publisher matched')
        self._ready_sent = True
        self._ready_pub.publish(self._ready_msg)
        self.destroy_timer(self._ready_timer)
        self.on_ready()

    def on_ready(self):
        """Called once this node's publishers have all matched (override if needed)."""

    def listen_sync(self, on_membership=None, on_joined=None):
        """Hear observers being added/removed (/quad/sync/membership) and joining/leaving
        (/quad/sync/joined): the handlers get checked dicts (quad_msgs_py.sync); a bad
        message is a `bad_input` event."""
        from std_msgs.msg import String

        from . import sync
        for topic, actions, handler in ((T.SYNC_MEMBERSHIP, (sync.ADD, sync.REMOVE), on_membership),
                                        (T.SYNC_JOINED, (sync.JOINED, sync.LEFT), on_joined)):
            if handler is not None:
                self.create_subscription(
                    String, topic, lambda msg, a=actions, h=handler, t=topic:
                    self._on_sync(msg, a, h, t), qos_for(topic))

    def _on_sync(self, msg, actions, handler, topic):
        from . import sync
        try:
            change = sync.decode(msg, actions)
        except MessageError as exc:
            self.event('bad_input', f'{topic}: {exc}')
            return
        handler(change)

    # -- time ------------------------------------------------------------------------
    def step_of(self, stamp_ns: int) -> int:
        return int(round(stamp_ns * self.rate_hz / 1e9))

    # -- diagnostics -------------------------------------------------------------------
    def event(self, kind: str, detail: str, stamp_ns: int | None = None):
        """Report an event on /diagnostics (and the log); it ends up in score.json."""
        stamp = self._last_stamp_ns if stamp_ns is None else stamp_ns
        self.event_counts[kind] = self.event_counts.get(kind, 0) + 1
        self.get_logger().warning(f'{kind}: {detail}')
        if self._diag_pub is not None:
            status = D.event_status(self.get_name(), kind, stamp, detail)
            self._diag_pub.publish(D.diagnostic_array(stamp, [status]))

    def stamp_of_msg(self, msg, what: str) -> int | None:
        """The stamp of a message, or of its serialized bytes (a raw subscription's);
        None after a `bad_input` event when the stamp is malformed (nanosec >= 1e9, or
        bytes too short): the caller drops the message (a stamp is its only identity)."""
        try:
            return raw_stamp_ns(msg) if isinstance(msg, bytes) else header_ns(msg)
        except MessageError as exc:
            self.event('bad_input', f'{what}: unreadable stamp ({exc}); dropped')
            return None

    def decode(self, convert, msg, stamp_ns: int, what: str, last=None):
        """convert(msg); on a MessageError a `bad_input` event and `last` instead
        (None when there is no good value yet: the caller drops the message)."""
        try:
            return convert(msg)
        except MessageError as exc:
            action = 'using the last good value' if last is not None else \
                'skipped (no good value yet)'
            # The event is stamped with the message's step when that is a step of the run
            # (within a second of this node's latest), else with this node's own time.
            plausible = 0 <= stamp_ns <= self._last_stamp_ns + 1_000_000_000
            self.event('bad_input', f'{what} at {stamp_ns} ns: {exc}; {action}',
                       stamp_ns if plausible else None)
            return last

    def put_first(self, matcher, key, stamp_ns: int, value, what: str) -> bool:
        """Store by stamp; a second message with the same stamp loses (`duplicate` event)."""
        if matcher.put(key, stamp_ns, value):
            return True
        self.event('duplicate', f'second {what} stamped {stamp_ns} ns ignored', stamp_ns)
        return False

    def health_due(self, k: int) -> bool:
        """The 1 Hz health is due at step k: the first step at or after each whole second
        of sim time, shifted by this node's health phase (realtime; 0 in lockstep); a
        realtime node that skips stale steps may skip the due step itself."""
        rate, phase = int(round(self.rate_hz)), self._health_phase
        if self._next_health_step is None:
            self._next_health_step = -(-(k - phase) // rate) * rate + phase
        if k < self._next_health_step:
            return False
        self._next_health_step = ((k - phase) // rate + 1) * rate + phase
        return True

    def health_phase(self) -> int:
        """Realtime: the step within each second at which this node's health is due, the
        nodes spread over the second (plant 0, controller, then each observer); so no one
        step carries every node's health, a burst that held commands late when the nodes
        share a process (docs/protocol.md "Realtime"). Lockstep: 0, the whole second."""
        if not self.realtime:
            return 0
        order = [PLANT_NODE, CONTROLLER_NODE, *self.observer_names]
        name = self.get_name()
        slot = order.index(name) if name in order else len(order)
        return slot * int(round(self.rate_hz)) // (len(order) + 1)

    def health(self, stamp_ns: int, values: dict):
        if self._diag_pub is not None:
            status = D.health_status(self.get_name(), values)
            self._diag_pub.publish(D.diagnostic_array(stamp_ns, [status]))

    def on_shutdown(self):
        """Last words before the node is destroyed (override)."""

    # -- the configuration as ROS parameters (quad_msgs_py.parameters) ----------------------
    def declare_configuration(self, live_keys=(), ranges=None, read_only_reason: str = '',
                              handled=()):
        """Declare this node's configuration as ROS 2 parameters: its own section (keys in
        `live_keys` writable, the rest read-only) and the shared sections (read-only).
        ranges: {key: (low, high)} (the tuning search space's), a double's
        FloatingPointRange when the configured value lies inside it, and named in the
        descriptor's constraints; read_only_reason: why the others cannot change; handled:
        own live keys the subclass takes itself (the controller's `feedback`), through
        check_handled and apply_handled. A value the parameter file (--ros-args
        --params-file) gives must equal the resolved configuration's: ConfigurationMismatch
        otherwise. Live changes go to live_change(changes) (override), then become a `param`
        event."""
        from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor

        from . import parameters as P
        ranges = ranges or {}
        self._own_section = P.own_section(self.config, self.get_name())
        own, shared = P.node_parameters(self.config, self.get_name())
        self._live_parameters = {n for n in own if n.split('.')[0] in live_keys}
        self._handled_parameters = set(handled)
        for name, value in [*own.items(), *shared.items()]:
            is_own = name in own
            where = f'{self._own_section}.{name}' if is_own else name
            live = name in self._live_parameters
            descriptor = ParameterDescriptor(
                name=name, type=_PARAMETER_TYPES[P.parameter_kind(value)],
                description=where + (': changes in flight, from the next step' if live else
                                     ': read-only' + (f' ({read_only_reason})'
                                                      if is_own and read_only_reason else '')),
                read_only=not live)
            low_high = ranges.get(name) if is_own else None
            if low_high is not None:
                descriptor.additional_constraints = (
                    f'tuning search range [{low_high[0]:g}, {low_high[1]:g}] '
                    '(docs/tuning.md); validated by the class')
                if isinstance(value, float) and low_high[0] <= value <= low_high[1]:
                    descriptor.floating_point_range = [FloatingPointRange(
                        from_value=float(low_high[0]), to_value=float(low_high[1]), step=0.0)]
            try:
                declared = self.declare_parameter(name, value, descriptor).value
            except Exception as exc:  # noqa: BLE001 - rclpy's type/range exceptions
                raise ConfigurationMismatch(
                    f'parameter {name}: the parameter file does not fit the resolved '
                    f'configuration\'s {value!r} ({type(exc).__name__}: {exc})') from None
            if _plain(declared) != value:
                raise ConfigurationMismatch(
                    f'parameter {name}: the parameter file gives {_plain(declared)!r}, the '
                    f'resolved configuration (--config) {value!r}; start the node from one '
                    'resolved configuration (the run folder\'s config.json and params.yaml)')
        self.declare_parameter(F.PARAMETER, '', ParameterDescriptor(
            name=F.PARAMETER, type=_PARAMETER_TYPES['string'],
            description='inject a fault: silent, nan, stall[:SECONDS], freeze, clear '
                        '(quad fault; docs/protocol.md "Injected faults")'))
        self.add_on_set_parameters_callback(self._on_set_configuration)

    def _on_set_configuration(self, params):
        """One request, all or nothing (a SetParametersAtomically request can hold a handled
        key and configuration keys together): the handled keys are checked first, then the
        configuration changes applied (the core's hook: all or nothing), then the handled
        keys applied; a refusal at either check changes nothing."""
        from rcl_interfaces.msg import SetParametersResult

        from . import parameters as P
        faults = [p for p in params if p.name == F.PARAMETER]
        if faults:
            if len(params) > 1:
                return SetParametersResult(successful=False, reason=f'{F.PARAMETER} is set '
                                           'alone, not with other parameters')
            return self._on_fault_request(str(faults[0].value))
        handled = {p.name: _plain(p.value) for p in params if p.name in self._handled_parameters}
        flat = {p.name: _plain(p.value) for p in params
                if p.name in self._live_parameters and p.name not in self._handled_parameters}
        refusal = self.check_handled(handled) if handled else None
        if refusal is not None:
            return SetParametersResult(successful=False, reason=refusal)
        if flat:
            changes = P.unflatten(flat)
            step = self.live_step()
            try:
                self.live_change(changes)
            except ValueError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
            P.merge_changes(self.config[self._own_section], changes)
            self.event('param', P.param_detail(step, changes),
                       C.stamp_ns(step, self.rate_hz) if step is not None else None)
        if handled:
            self.apply_handled(handled)
        return SetParametersResult(successful=True)

    def _on_fault_request(self, text: str):
        """`quad fault`: begins at the next step this node handles, and is reported there.
        A `clear` unfreezes the node at once (a frozen node handles no step, but its
        parameter service still answers), the rest of it at that next step."""
        from rcl_interfaces.msg import SetParametersResult
        try:
            fault = F.parse_request(self.get_name(), text)
        except F.FaultError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        if fault.kind == F.CLEAR:
            self.faults.frozen = False
        self.faults.request(fault)
        return SetParametersResult(successful=True)

    def check_handled(self, values: dict) -> str | None:
        """The refusal of new values of the `handled` keys, None to accept (override)."""
        return f'{self.get_name()} takes no {", ".join(values)}'

    def apply_handled(self, values: dict) -> None:
        """Take new values of the `handled` keys, accepted by check_handled (override)."""

    def live_step(self) -> int:
        """The first step a live change is computed with (override)."""
        return 0

    def live_change(self, changes: dict) -> None:
        """Take new values of own-section keys (override); ValueError refuses them."""
        raise ValueError(f'{self.get_name()} takes no live changes')


_UNDECLARED = object()


def _dropped(msg) -> None:
    """A silenced publisher's publish (a `silent` or `freeze` fault)."""


class ConfigurationMismatch(RuntimeError):
    """The parameter file and the resolved configuration disagree (the node does not start)."""


def _parameter_types():
    from rcl_interfaces.msg import ParameterType as T
    return {'bool': T.PARAMETER_BOOL, 'integer': T.PARAMETER_INTEGER,
            'double': T.PARAMETER_DOUBLE, 'string': T.PARAMETER_STRING,
            'bool_array': T.PARAMETER_BOOL_ARRAY, 'integer_array': T.PARAMETER_INTEGER_ARRAY,
            'double_array': T.PARAMETER_DOUBLE_ARRAY, 'string_array': T.PARAMETER_STRING_ARRAY}


_PARAMETER_TYPES = _parameter_types()


def _plain(value):
    """A parameter's value as the configuration holds it (an array as a list)."""
    if isinstance(value, (str, bytes, bool, int, float)) or value is None:
        return value
    return [v.item() if hasattr(v, 'item') else v for v in value]


def make_executor():
    """rclpy's EventsExecutor (2-3x less overhead per callback, driven with spin_once as the
    notes measured), or the SingleThreadedExecutor with QUAD_EXECUTOR=single."""
    if os.environ.get('QUAD_EXECUTOR', 'events') == 'single':
        return SingleThreadedExecutor()
    from rclpy.experimental import EventsExecutor
    return EventsExecutor()


def node_main(description: str, make_node, argv=None, add_arguments=None):
    """The command line of every node: --config RESOLVED.json [own options] [ROS args]."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument('--config', required=True, help='resolved run configuration (JSON)')
    if add_arguments is not None:
        add_arguments(parser)
    args, ros_args = parser.parse_known_args(argv)
    config = load_run_config(args.config)
    spin(lambda: make_node(config, args), ros_args)


def spin(node_factory, argv=None):
    """One node in this process: spin_nodes with one."""
    spin_nodes([node_factory], argv)


def spin_nodes(factories, argv=None, exit_with=()):
    """Load the compiled kernels, create the nodes (one factory each, in start order) and
    spin them on one executor until each has finished (a finished node is destroyed at once,
    the others go on), until one in `exit_with` has, or until SIGINT/SIGTERM; clean up
    always. The nodes' last words
    (on_shutdown) run in reverse start order, so producers stop before the recorder.

    The signals only set a flag the loop checks between batches of callbacks (every 50 ms),
    so a callback is never interrupted half-way (and the node's on_shutdown, e.g. the
    recorder closing its bag, runs on a consistent state)."""
    import signal

    from rclpy.signals import SignalHandlerOptions

    from .jit import warm
    stop = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda signum, frame: stop.append(signum))
    # Every compiled kernel loaded before the node exists (docs/performance.md "The cache"):
    # numba's first load costs about 0.3 s and each kernel's a few ms, which in realtime
    # would be steps missed at the start of the flight.
    warm(out=None)
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    nodes: list = []
    executor = None
    try:
        executor = make_executor()
        for factory in factories:
            node = factory()
            nodes.append(node)
            executor.add_node(node)
        never = Future()
        while rclpy.ok() and nodes and not stop:
            # 50 ms of callbacks per call, not one: the loop's own Python (rclpy.ok, the
            # finished check) once per batch (measured, SMO graph composed, 30 s: 8 % and
            # 22 % less CPU in two A/B pairs, start-up included); a node that finished
            # mid-batch takes no more callbacks (QuadNode._guarded), destroyed after it
            executor.spin_until_future_complete(never, timeout_sec=0.05)
            for node in [n for n in nodes if n.finished]:
                nodes.remove(node)
                name = node.get_name()
                _last_words(node, executor)
                if name in exit_with:
                    stop.append('exit_with')
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        errors = []
        for node in reversed(nodes):          # each node's, whatever another's did
            try:
                _last_words(node, executor)
            except Exception as exc:  # noqa: BLE001 - raised below, after the others
                errors.append(exc)
        rclpy.try_shutdown()
        if errors:
            raise errors[0]


def _last_words(node, executor) -> None:
    try:
        node.on_shutdown()
    finally:
        if executor is not None:
            try:
                executor.remove_node(node)
            except Exception:  # noqa: BLE001 - it may never have been added
                pass
        node.destroy_node()
