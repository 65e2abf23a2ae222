"""The same classes as the graph, stepped in one process in the graph's order.

Order of one step k (docs/protocol.md "One step k"): plant sample k -> every observer steps
with y_k and u_{k-1} -> controller computes u_k from the feedback observer's estimate ->
plant applies rotor_cmd_k and integrates to k+1. Not only the numerics are the graph's: the
protocol's rules are the very objects the nodes delegate to, each observer hosted by a
quad_observers.host.ObserverHost, the feedback chosen by a quad_smc.selector.FeedbackSelector
and the step order checked by a quad_plant.barrier.LockstepBarrier, on a wall clock of this
engine's own that stands still except to let a wait of the graph run out (the controller's
fallback on a feedback observer that published no estimate for step k).

Every value that crosses a topic in the graph crosses it here too: it is serialized by the
wire codecs the sending node uses (quad_msgs_py.wire) and read back by the decoder the
receiving node uses (measurement, control, estimates, rotor commands, truth for the oracle),
so the numbers are the graph's (the round trips are not exact: Euler angles pass through
quaternions, rates through the body frame). With `bag_dir`, the serialized messages are
also written to a bag of the recorder's format (same topics, QoS metadata, log times and
quad_run record), so `quad score` treats both engines' bags alike. Where nobody reads the
bytes (no bag, no on_message: studies, tuning, training; issue 23), the lean path skips
them: each value takes the codecs' own conversions without the CDR
(quad_msgs_py.round_trip), which give the same numbers bit for bit.

Live parameter changes (docs/protocol.md "Live parameter changes"): `fly(..., schedule=)`
takes the changes `quad set` makes in the graph as a schedule of (k, node, changes). Each is
taken before that node computes step k, through the same hook its node calls (an observer
core's `quad_observers.base.reconfigure`, the controller core's `reconfigure`), and reported
as the node reports it: a `param` event stamped t_k whose detail is
`quad_msgs_py.parameters.param_detail(k, changes)`. `check_schedule` refuses a schedule the
graph would refuse (by trial on fresh cores) before anything flies.
"""
from __future__ import annotations

import copy
import math
import numbers
from dataclasses import dataclass, field

import numpy as np

from quad_msgs_py import convert as C
from quad_msgs_py import diagnostics as D
from quad_msgs_py import parameters as P
from quad_msgs_py import round_trip as RT
from quad_msgs_py import topics as T
from quad_msgs_py import wire as W
from quad_msgs_py.graph import active_observers
from quad_observers.base import reconfigure
from quad_observers.host import ObserverHost
from quad_observers.registry import load_class, observer_config
from quad_plant.barrier import CONTROLLER, LockstepBarrier
from quad_plant.mixing import mix, rotor_thrusts
from quad_plant.params import initial_rotor_speeds, vehicle_params
from quad_plant.plant import Plant, steps_for
from quad_smc.controller import SlidingModeController, controller_model
from quad_smc.selector import Compute, FeedbackSelector

from ..errors import QuadError


@dataclass
class FlightRecord:
    t: np.ndarray
    truth: np.ndarray                     # (N, 12)
    measurement: np.ndarray               # (N, 6)
    wind: np.ndarray                      # (N, 3)
    rotor_speeds: np.ndarray              # (N, 4) applied
    rotor_cmd: np.ndarray                 # (N, 4)
    control: np.ndarray                   # (N, 4)
    reference: np.ndarray                 # (N, 12)
    estimates: dict = field(default_factory=dict)   # name -> (N, 12)
    events: list = field(default_factory=list)      # (step, observer, kind, detail)
    outcome: str = 'completed'
    reason: str = ''


class _Wire:
    """The graph's messages serialized by the wire codecs the sending nodes use and read
    back by the decoders the receivers use; optionally written to a bag as the recorder
    does. Each method returns the value as its receiver decodes it."""

    def __init__(self, cfg: dict, bag_dir, on_message=None):
        self.writer = None
        self.on_message = on_message
        if bag_dir is not None:
            from quad_msgs_py.qos import offered_qos_yaml, qos_for

            from ..record.bag import BagWriter
            from ..runinfo import quad_run_record, run_metadata
            self.writer = BagWriter(bag_dir)
            self.writer.add_metadata('quad_run', quad_run_record(run_metadata(cfg)))
            for topic, type_name in T.recorded_topics(active_observers(cfg)):
                self.writer.add_topic(topic, type_name, offered_qos_yaml(qos_for(topic)))

    def send(self, topic: str, data: bytes, stamp: int) -> bytes:
        if self.writer is not None:
            self.writer.write(topic, data, stamp, stamp)
        if self.on_message is not None:
            self.on_message(topic, data, stamp)
        return data

    def measurement(self, y, stamp: int, variances) -> np.ndarray:
        return W.decode_measurement(self.send(
            T.MEASUREMENT, W.encode_measurement(y, stamp, variances), stamp))

    def odometry(self, topic: str, x, stamp: int) -> np.ndarray:
        return W.decode_odometry(self.send(topic, W.encode_odometry(x, stamp), stamp))

    def rotor_command(self, omega, thrust, stamp: int) -> np.ndarray:
        return W.decode_rotors(self.send(T.ROTOR_CMD, W.encode_rotors(omega, thrust, stamp),
                                         stamp))

    def control(self, U, stamp: int) -> np.ndarray:
        return W.decode_control(self.send(T.CONTROL, W.encode_control(U, stamp), stamp))

    def plant_record(self, sample, stamp: int) -> None:
        """The plant's messages only the recorder reads: wind, rotor speeds, clock."""
        self.send(T.WIND, W.encode_wind(sample.wind, stamp), stamp)
        self.send(T.ROTOR_SPEEDS, W.encode_rotors(sample.rotor_speeds, sample.thrusts, stamp),
                  stamp)
        self.send(T.CLOCK, W.encode_clock(stamp), stamp)

    def send_message(self, topic: str, msg, stamp: int):
        """A message the wire codecs do not cover (feedback, diagnostics): rclpy serializes."""
        if self.writer is not None or self.on_message is not None:
            from rclpy.serialization import serialize_message
            self.send(topic, serialize_message(msg), stamp)

    def event(self, node: str, kind: str, stamp: int, detail: str):
        """An event as the node would publish it on /diagnostics."""
        if self.writer is not None or self.on_message is not None:
            status = D.event_status(node, kind, stamp, detail)
            self.send_message(T.DIAGNOSTICS, D.diagnostic_array(stamp, [status]), stamp)

    def close(self):
        if self.writer is not None:
            self.writer.close()


def _nobody(topic: str, row, stamp: int) -> None:
    """No reader of the values (a flight kept only as its FlightRecord)."""


class _LeanWire:
    """The lean path (`fly(..., on_values=)`, and every flight whose bytes nobody reads):
    no bytes. Each value is what its receiver would decode (quad_msgs_py.round_trip: the
    codecs' own conversions, bit for bit); on_values(topic, row, stamp) gets the per-step
    values of the scored topics as the scorer would decode them, on_message(topic, msg,
    stamp) the few messages without a codec (feedback, diagnostics) as message objects."""

    def __init__(self, on_values=None, on_message=None):
        self.on_values = on_values if on_values is not None else _nobody
        self.on_message = on_message

    def measurement(self, y, stamp: int, variances) -> np.ndarray:
        values = RT.measurement(y, variances)
        self.on_values(T.MEASUREMENT, values, stamp)
        return values

    def odometry(self, topic: str, x, stamp: int) -> np.ndarray:
        values = RT.odometry(x)
        self.on_values(topic, values, stamp)
        return values

    def rotor_command(self, omega, thrust, stamp: int) -> np.ndarray:
        return RT.rotors(omega, thrust)

    def control(self, U, stamp: int) -> np.ndarray:
        values = RT.control(U)
        self.on_values(T.CONTROL, values, stamp)
        return values

    def plant_record(self, sample, stamp: int) -> None:
        """Wind, rotor speeds and clock have no reader in process."""

    def send_message(self, topic: str, msg, stamp: int):
        if self.on_message is not None:
            self.on_message(topic, msg, stamp)

    def event(self, node: str, kind: str, stamp: int, detail: str):
        if self.on_message is not None:
            status = D.event_status(node, kind, stamp, detail)
            self.on_message(T.DIAGNOSTICS, D.diagnostic_array(stamp, [status]), stamp)

    def close(self):
        pass


class _Clock:
    """The engine's wall clock (s): it stands still; wait() lets a wait of the graph run out."""

    def __init__(self):
        self.now = 0.0

    def __call__(self) -> float:
        return self.now

    def wait(self, seconds: float):
        self.now += seconds


class ScheduleError(QuadError, ValueError):
    """A schedule of live changes the graph would refuse; the message says which entry and
    why. Raised before the flight starts."""


def check_schedule(cfg: dict, schedule) -> list[tuple[int, str, dict]]:
    """The schedule of live changes [(k, node, changes)], checked as the graph's nodes check
    `quad set`, and as they take it: each entry's changes as the node's section's nested keys
    ({key: value}; dotted names accepted too), every value of a declared parameter of that
    node's own section, converted to the parameter's type as `quad set` converts its text
    (an integer for a double becomes a float), then taken by a fresh core of the node built
    from the configuration, every entry of a node in step order (so a change is checked
    after the ones before it). Sorted by step (stable). ScheduleError: an entry that is not
    (k, node, changes), a step outside the flight (0 <= k < its steps), a node that takes
    no live changes (not an observer of the run nor the controller), a key that is not a
    parameter of its section, a value of the wrong type, or changes the core refuses (a
    read-only key, an invalid value: its own reason)."""
    run = cfg['run']
    rate = float(run['rate_hz'])
    n_steps = steps_for(run['duration_s'], rate, 'run.duration_s')
    names = active_observers(cfg)
    entries = []
    for i, entry in enumerate(schedule or ()):
        try:
            k, node, changes = entry
        except (TypeError, ValueError):
            raise ScheduleError(f'schedule entry {i}: expected (step, node, changes), got '
                                f'{entry!r}') from None
        where = f'schedule entry {i} (step {k!r}, node {node!r})'
        if isinstance(k, bool) or not isinstance(k, numbers.Integral):
            raise ScheduleError(f'{where}: the step must be an integer, got {k!r}')
        k = int(k)
        if not 0 <= k < n_steps:
            raise ScheduleError(f'{where}: step {k} is outside the flight (steps 0 to '
                                f'{n_steps - 1}: {n_steps} steps of {rate:g} Hz)')
        if node != CONTROLLER and node not in names:
            why = ('its parameters are read-only' if node in ('plant', 'recorder') else
                   'no such node in this run')
            raise ScheduleError(f"{where}: {node!r} takes no live changes ({why}); the nodes "
                                f"that do: the observers {names} and 'controller'")
        if node == CONTROLLER and isinstance(changes, dict) and 'feedback' in changes:
            raise ScheduleError(f'{where}: controller.feedback is not a live change of the '
                                "controller's core but a switch (`quad switch`), which a "
                                'schedule does not take')
        entries.append((k, node, _declared_changes(cfg, node, changes, where), where))
    entries.sort(key=lambda e: e[0])
    # by trial: each node's fresh core takes its changes in step order (on a copy)
    trial_cfg = copy.deepcopy(cfg)
    dt = 1.0 / rate
    classes = run['observer_classes']
    cores = {}
    for k, node, changes, where in entries:
        if node not in cores:
            if node == CONTROLLER:
                cores[node] = SlidingModeController(trial_cfg[CONTROLLER],
                                                    controller_model(trial_cfg), dt)
            else:
                cores[node] = load_class(classes.get(node, node))(
                    observer_config(trial_cfg, node), dt)
        try:
            if node == CONTROLLER:
                cores[node].reconfigure(changes)
            else:
                reconfigure(cores[node], changes)
        except ValueError as exc:
            raise ScheduleError(f'{where}: refused: {exc}') from None
    return [(k, node, changes) for k, node, changes, _ in entries]


def _declared_changes(cfg: dict, node: str, changes, where: str) -> dict:
    """The changes as the node's parameters hold them (unflatten of the declared
    names, each value of its parameter's type), or ScheduleError."""
    if not isinstance(changes, dict) or not changes:
        raise ScheduleError(f'{where}: changes must be a non-empty mapping {{key: value}}, '
                            f'got {changes!r}')
    section = P.own_section(cfg, node)
    declared, _ = P.node_parameters(cfg, node)
    flat = {}
    for name, value in _flat(changes, where).items():
        if name not in declared:
            if section is None:
                raise ScheduleError(f'{where}: {node} has no configuration section of its '
                                    'own: nothing of it can change in flight')
            raise ScheduleError(f'{where}: {section}.{name} is not a parameter of {node} '
                                f'(its own: {", ".join(declared)})')
        flat[name] = _as_declared(value, declared[name], f'{where}: {section}.{name}')
    return P.unflatten(flat)


def _flat(changes: dict, where: str, prefix: str = '') -> dict:
    out = {}
    for key, value in changes.items():
        if not isinstance(key, str) or not key:
            raise ScheduleError(f'{where}: keys must be non-empty strings, got {key!r}')
        if isinstance(value, dict):
            out.update(_flat(value, where, f'{prefix}{key}.'))
        else:
            out[f'{prefix}{key}'] = value
    return out


def _as_declared(value, declared, where: str):
    """value as the declared parameter's type (quad_msgs_py.parameters.convert_text's rule,
    for a value instead of text), or ScheduleError."""
    kind = P.parameter_kind(declared)
    scalar = kind.removesuffix('_array')
    if kind.endswith('_array'):
        if not isinstance(value, (list, tuple)) or not value:
            raise ScheduleError(f'{where} is a {kind.replace("_", " ")}: give a non-empty '
                                f'list, got {value!r}')
        return [_as_scalar(v, scalar, f'{where}[{i}]') for i, v in enumerate(value)]
    return _as_scalar(value, scalar, where)


def _as_scalar(value, kind: str, where: str):
    number = isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))
    if kind == 'bool' and isinstance(value, (bool, np.bool_)):
        return bool(value)
    if kind == 'integer' and number and float(value).is_integer():
        return int(value)
    if kind == 'double' and number and math.isfinite(float(value)):
        return float(value)
    if kind == 'string' and isinstance(value, str):
        return value
    raise ScheduleError(f'{where} is a {kind}, got {value!r}')


def fly(cfg: dict, bag_dir=None, on_message=None, schedule=None, on_values=None) -> FlightRecord:
    """Fly one flight. bag_dir: write the bag there. on_message(topic, data, stamp_ns): called
    with every message the graph would send, serialized (the bytes the recorder would
    write), in order. on_values(topic, row, stamp_ns): the lean path instead (no bag
    then; also taken, with no one to call, when there is neither a bag nor on_message):
    no CDR at all, every value converted as its receiver would decode it
    (quad_msgs_py.round_trip), the scored topics' rows given to on_values as decoded and
    the feedback and diagnostics messages to on_message as message objects (in the order
    sent; what `evaluate.flightdata.FlightData.add_values` and `add_message` take).
    schedule: live changes [(k, node, changes)] (module docstring;
    `check_schedule`, ScheduleError before flying): each taken before `node` (an observer's
    name or 'controller') computes step k, a `param` event stamped t_k in the record and on
    /diagnostics. The engine then flies a copy of cfg that it keeps up to date with the
    changes, as each node keeps its own (the bag's quad_run is the configuration at the
    start; cfg itself is not changed). None or []: the flight without changes."""
    from std_msgs.msg import String
    live = {}                           # (k, node) -> [changes, ...] in schedule order
    if schedule:
        for k, node, changes in check_schedule(cfg, schedule):
            live.setdefault((k, node), []).append(changes)
        cfg = copy.deepcopy(cfg)
    run, ctrl = cfg['run'], cfg['controller']
    rate = float(run['rate_hz'])
    dt = 1.0 / rate
    n_steps = steps_for(run['duration_s'], rate, 'run.duration_s')
    plant = Plant(cfg)
    controller = SlidingModeController(ctrl, controller_model(cfg), dt)
    names = active_observers(cfg)
    classes = run['observer_classes']
    rotor_prev = initial_rotor_speeds(cfg)
    hover = mix(rotor_prev, vehicle_params(cfg['vehicle']))          # u_{-1}
    hosts = {name: ObserverHost(load_class(classes.get(name, name))(observer_config(cfg, name), dt),
                                hover, dt, D.EVENT_KINDS) for name in names}
    clock = _Clock()
    stamps = [C.stamp_ns(k, rate) for k in range(n_steps + 2)]     # (the flight's, once)

    def stamp_of(k: int) -> int:
        return stamps[k] if 0 <= k < len(stamps) else C.stamp_ns(k, rate)

    selector = FeedbackSelector(ctrl['feedback'], names, ctrl['fallback_order'],
                                ctrl['fallback_timeout_s'], stamp_of=stamp_of,
                                clock=clock)
    barrier = LockstepBarrier(names, run['timeout_s'], run['startup_timeout_s'],
                              run['recorder_window_steps'], clock=clock)
    if on_values is not None and bag_dir is not None:
        raise ValueError('fly: on_values is the lean path, which writes no bag')
    if on_values is not None or (bag_dir is None and on_message is None):
        wire = _LeanWire(on_values, on_message)     # (nobody reads bytes: no CDR)
    else:
        wire = _Wire(cfg, bag_dir, on_message)
    topics = {name: T.estimate_topic(name) for name in names}
    wire.send_message(T.FEEDBACK, String(data=selector.feedback), 0)

    u_prev = None                       # the control of the step before
    noise_variance = plant.noise_variance
    sample = plant.reset(rotor_prev)
    # The record, preallocated (a row per step: 0.15 MB per flight second, not a list of
    # small arrays).
    widths = {'truth': 12, 'measurement': 6, 'wind': 3, 'rotor_speeds': 4, 'rotor_cmd': 4,
              'control': 4, 'reference': 12}
    rec = {key: np.empty((n_steps, width)) for key, width in widths.items()}
    est = {name: np.empty((n_steps, 12)) for name in names}
    n = 0                               # steps recorded
    events = []
    outcome, reason = 'completed', ''

    def take_live(k: int, node: str, apply, stamp: int):
        """The changes scheduled for `node` at step k, before it computes it: the core's
        hook, the configuration, the `param` event."""
        for changes in live.pop((k, node), ()):
            apply(changes)
            P.merge_changes(cfg[P.own_section(cfg, node)], changes)
            detail = P.param_detail(k, changes)
            events.append((k, node, 'param', detail))
            wire.event(node, 'param', stamp, detail)

    barrier.start()
    try:
        for k in range(n_steps):
            stamp = stamps[k]
            # plant -> observers, recorder
            y = wire.measurement(sample.measurement, stamp, noise_variance)
            truth = wire.odometry(T.TRUTH, sample.state, stamp)
            wire.plant_record(sample, stamp)
            barrier.published(k)
            # observers -> controller, recorder
            estimates = {}
            for name, host in hosts.items():
                if live:
                    take_live(k, name, lambda changes: reconfigure(host.core, changes), stamp)
                result = (host.truth(k, truth) if host.uses_truth else
                          host.step(k, y, host.control_for(k, u_prev)))
                if result.events or result.guard:
                    # (the record keeps the core's own detail, /diagnostics prefixes 'step k: ')
                    events += [(k, name, kind, detail)
                               for kind, detail in result.events + result.guard]
                    for kind, detail in result.reports():
                        wire.event(name, kind, stamp, detail)
                # (every participant delivers here: the graph's stall on an estimate that
                # was not published is not modelled)
                barrier.delivered(name, k)
                if result.estimate is None:
                    # The node does not publish it; the controller falls back (below).
                    estimates[name] = np.full(12, np.nan)
                    continue
                estimates[name] = wire.odometry(topics[name], result.estimate, stamp)
                selector.offer(name, k, stamp, estimates[name])
            # controller -> plant, observers, recorder
            decision = selector.decide()
            while not isinstance(decision, Compute):
                if decision is None:
                    # The feedback observer delivered no estimate for step k: the graph's
                    # controller falls back after fallback_timeout_s (wall).
                    clock.wait(2 * selector.fallback_timeout_s)
                    decision = selector.check()
                    if decision is None:
                        raise RuntimeError(f'no observer has a finite estimate at step {k}')
                wire.send_message(T.FEEDBACK, String(data=decision.feedback), stamp)
                events.append((k, CONTROLLER, decision.kind, decision.detail))
                wire.event(CONTROLLER, decision.kind, stamp, decision.detail)
                decision = selector.decide()
            if live:
                take_live(k, CONTROLLER, controller.reconfigure, stamp)
            out = controller.step(k / rate, decision.estimate)      # t_k as the node does
            cmd = wire.rotor_command(out.rotor_cmd, rotor_thrusts(out.rotor_cmd, controller.model),
                                     stamp)
            barrier.delivered(CONTROLLER, k)
            control = wire.control(out.U, stamp)
            reference = wire.odometry(T.REFERENCE, out.reference, stamp)
            for key, value in (('truth', truth), ('measurement', y), ('wind', sample.wind),
                               ('rotor_speeds', sample.rotor_speeds), ('rotor_cmd', cmd),
                               ('control', control), ('reference', reference)):
                rec[key][k] = value
            for name in names:
                est[name][k] = estimates[name]
            n = k + 1
            barrier.recorder_progress(k)            # (the wire wrote the step synchronously)
            missing = barrier.missing()
            if missing:
                raise RuntimeError(f'step {k}: the lockstep barrier still waits for {missing}')
            if k == n_steps - 1:
                break
            sample = plant.step(cmd)
            u_prev = control
            if sample.violation:
                outcome, reason = 'diverged', sample.violation
                wire.event('plant', 'diverged', C.stamp_ns(k + 1, rate),
                           f'step {k + 1}: {sample.violation}')
                break
    finally:
        wire.close()
    return FlightRecord(t=np.arange(n) * dt, **{k: v[:n] for k, v in rec.items()},
                        estimates={k: v[:n] for k, v in est.items()},
                        events=events, outcome=outcome, reason=reason)
