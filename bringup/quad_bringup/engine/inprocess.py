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
quad_run record), so `quad score` treats both engines' bags alike.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from quad_msgs_py import convert as C
from quad_msgs_py import diagnostics as D
from quad_msgs_py import topics as T
from quad_msgs_py import wire as W
from quad_msgs_py.graph import active_observers
from quad_observers.host import ObserverHost
from quad_observers.registry import load_class, observer_config
from quad_plant.barrier import CONTROLLER, LockstepBarrier
from quad_plant.mixing import mix, rotor_thrusts
from quad_plant.params import initial_rotor_speeds, vehicle_params
from quad_plant.plant import Plant, steps_for
from quad_smc.controller import SlidingModeController, controller_model
from quad_smc.selector import Compute, FeedbackSelector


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
    """Serialized messages as the graph sends them; optionally written to a bag as the
    recorder does."""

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


class _Clock:
    """The engine's wall clock (s): it stands still; wait() lets a wait of the graph run out."""

    def __init__(self):
        self.now = 0.0

    def __call__(self) -> float:
        return self.now

    def wait(self, seconds: float):
        self.now += seconds


def fly(cfg: dict, bag_dir=None, on_message=None) -> FlightRecord:
    """Fly one flight. bag_dir: write the bag there. on_message(topic, data, stamp_ns): called
    with every message the graph would send, serialized (the bytes the recorder would
    write), in order."""
    from std_msgs.msg import String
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
    selector = FeedbackSelector(ctrl['feedback'], names, ctrl['fallback_order'],
                                ctrl['fallback_timeout_s'], stamp_of=lambda k: C.stamp_ns(k, rate),
                                clock=clock)
    barrier = LockstepBarrier(names, run['timeout_s'], run['startup_timeout_s'],
                              run['recorder_window_steps'], clock=clock)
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
    barrier.start()
    try:
        for k in range(n_steps):
            stamp = C.stamp_ns(k, rate)
            # plant -> observers, recorder
            y = W.decode_measurement(wire.send(
                T.MEASUREMENT, W.encode_measurement(sample.measurement, stamp, noise_variance),
                stamp))
            truth = W.decode_odometry(wire.send(T.TRUTH, W.encode_odometry(sample.state, stamp),
                                                stamp))
            wire.send(T.WIND, W.encode_wind(sample.wind, stamp), stamp)
            wire.send(T.ROTOR_SPEEDS, W.encode_rotors(sample.rotor_speeds, sample.thrusts, stamp),
                      stamp)
            wire.send(T.CLOCK, W.encode_clock(stamp), stamp)
            barrier.published(k)
            # observers -> controller, recorder
            estimates = {}
            for name, host in hosts.items():
                result = (host.truth(k, truth) if host.uses_truth else
                          host.step(k, y, host.control_for(k, u_prev)))
                # (the record keeps the core's own detail, /diagnostics prefixes 'step k: ')
                events += [(k, name, kind, detail) for kind, detail in result.events + result.guard]
                for kind, detail in result.reports():
                    wire.event(name, kind, stamp, detail)
                # (every participant delivers here: the graph's stall on an estimate that
                # was not published is not modelled)
                barrier.delivered(name, k)
                if result.estimate is None:
                    # The node does not publish it; the controller falls back (below).
                    estimates[name] = np.full(12, np.nan)
                    continue
                estimates[name] = W.decode_odometry(wire.send(
                    topics[name], W.encode_odometry(result.estimate, stamp), stamp))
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
            out = controller.step(k / rate, decision.estimate)      # t_k as the node does
            cmd = W.decode_rotors(wire.send(T.ROTOR_CMD, W.encode_rotors(
                out.rotor_cmd, rotor_thrusts(out.rotor_cmd, controller.model), stamp), stamp))
            barrier.delivered(CONTROLLER, k)
            control = W.decode_control(wire.send(T.CONTROL, W.encode_control(out.U, stamp), stamp))
            reference = W.decode_odometry(wire.send(
                T.REFERENCE, W.encode_odometry(out.reference, stamp), stamp))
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
