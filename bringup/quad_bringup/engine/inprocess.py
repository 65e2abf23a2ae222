"""The same core classes as the graph, stepped in one process in the graph's order.

Order of one step k (README.md "One step k"): plant sample k -> every observer steps with y_k and
u_{k-1} -> controller computes u_k from the feedback observer's estimate -> plant applies
rotor_cmd_k and integrates to k+1.

Every value that crosses a topic in the graph crosses it here too: it is converted to its
ROS message by quad_msgs_py.convert and read back by the converter the receiving node uses
(measurement, control, estimates, rotor commands, truth for the oracle), so the numbers are
the graph's (the round trips are not exact: Euler angles pass through quaternions, rates
through the body frame). With `bag_dir`, the messages are also serialized and written to a
bag of the recorder's format (same topics, QoS metadata, log times and quad_run record), so
`quad score` treats both engines' bags alike.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from quad_msgs_py import convert as C
from quad_msgs_py import diagnostics as D
from quad_msgs_py import topics as T
from quad_msgs_py.graph import active_observers
from quad_observers.base import drained_events
from quad_observers.registry import load_class, observer_config
from quad_plant.mixing import mix, rotor_thrusts
from quad_plant.params import initial_rotor_speeds, vehicle_params
from quad_plant.plant import Plant, steps_for
from quad_smc.controller import SlidingModeController, controller_model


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
    """Messages as the graph sends them; optionally written to a bag as the recorder does."""

    def __init__(self, cfg: dict, bag_dir, on_message=None):
        self.writer = None
        self.on_message = on_message
        if bag_dir is not None:
            from rclpy.serialization import serialize_message

            from quad_msgs_py.qos import offered_qos_yaml, qos_for

            import json

            from ..record.bag import BagWriter
            from ..runinfo import run_metadata
            self.serialize = serialize_message
            self.writer = BagWriter(bag_dir)
            self.writer.add_metadata('quad_run', {'config': json.dumps(run_metadata(cfg),
                                                                       sort_keys=True)})
            for topic, type_name in T.recorded_topics(active_observers(cfg)):
                self.writer.add_topic(topic, type_name, offered_qos_yaml(qos_for(topic)))

    def send(self, topic: str, msg, stamp: int):
        if self.writer is not None:
            self.writer.write(topic, self.serialize(msg), stamp, stamp)
        if self.on_message is not None:
            self.on_message(topic, msg, stamp)
        return msg

    def event(self, node: str, kind: str, stamp: int, detail: str):
        """An event as the node would publish it on /diagnostics."""
        if self.writer is not None or self.on_message is not None:
            status = D.event_status(node, kind, stamp, detail)
            self.send(T.DIAGNOSTICS, D.diagnostic_array(stamp, [status]), stamp)

    def close(self):
        if self.writer is not None:
            self.writer.close()


def fly(cfg: dict, bag_dir=None, on_message=None) -> FlightRecord:
    """Fly one flight. bag_dir: write the bag there. on_message(topic, msg, stamp_ns): called
    with every message the graph would send (what the recorder would write), in order."""
    from std_msgs.msg import String
    run = cfg['run']
    rate = float(run['rate_hz'])
    dt = 1.0 / rate
    n_steps = steps_for(run['duration_s'], rate, 'run.duration_s')
    plant = Plant(cfg)
    controller = SlidingModeController(cfg['controller'], controller_model(cfg), dt)
    names = active_observers(cfg)
    classes = run['observer_classes']
    observers = {name: load_class(classes.get(name, name))(observer_config(cfg, name), dt)
                 for name in names}
    feedback = cfg['controller']['feedback']
    wire = _Wire(cfg, bag_dir, on_message)
    wire.send(T.FEEDBACK, String(data=feedback), 0)

    rotor_prev = initial_rotor_speeds(cfg)
    u_prev = mix(rotor_prev, vehicle_params(cfg['vehicle']))      # u_{-1}: hover
    noise_variance = plant.noise_variance
    sample = plant.reset(rotor_prev)
    rec = {key: [] for key in ('truth', 'measurement', 'wind', 'rotor_speeds', 'rotor_cmd',
                               'control', 'reference')}
    est = {name: [] for name in names}
    events = []
    outcome, reason = 'completed', ''
    try:
        for k in range(n_steps):
            stamp = C.stamp_ns(k, rate)
            # plant -> observers, recorder
            y = C.msg_to_measurement(wire.send(
                T.MEASUREMENT, C.measurement_to_msg(sample.measurement, stamp, noise_variance), stamp))
            truth = C.odometry_to_state(wire.send(T.TRUTH, C.state_to_odometry(sample.state, stamp),
                                                  stamp))
            wire.send(T.WIND, C.wind_to_msg(sample.wind, stamp), stamp)
            wire.send(T.ROTOR_SPEEDS, C.rotors_to_joint_state(sample.rotor_speeds, sample.thrusts,
                                                              stamp), stamp)
            wire.send(T.CLOCK, C.clock_msg(stamp), stamp)
            # observers -> controller, recorder
            estimates = {}
            for name, obs in observers.items():
                if getattr(obs, 'uses_truth', False):
                    value = np.asarray(obs.estimate_from_truth(truth.copy()), dtype=float)
                else:
                    if k == 0:
                        obs.start_step = 0
                        obs.reset(y.copy(), u_prev.copy())
                    value = np.asarray(obs.step(y.copy(), u_prev.copy(), dt), dtype=float)
                    for kind, detail in drained_events(obs):
                        if kind not in D.EVENT_KINDS:       # as the observer node maps them
                            kind, detail = 'observer', f'{kind}: {detail}'
                        events.append((k, name, kind, detail))
                        wire.event(name, kind, stamp, f'step {k}: {detail}')
                if value.shape != (12,) or not np.all(np.isfinite(value)):
                    # The node does not publish it; the controller holds the last estimate.
                    detail = (f'step {k}: the observer returned a non-finite or mis-sized '
                              f'estimate {value.tolist()}; not published')
                    events.append((k, name, 'nan', detail))
                    wire.event(name, 'nan', stamp, detail)
                    estimates[name] = np.full(12, np.nan)
                    continue
                estimates[name] = C.odometry_to_state(wire.send(
                    T.estimate_topic(name), C.state_to_odometry(value, stamp), stamp))
            # controller -> plant, observers, recorder
            if not np.all(np.isfinite(estimates[feedback])):
                # as the controller node: fall back to the first observer that has step k
                order = [n for n in cfg['controller']['fallback_order'] if n in names] + names
                usable = [n for n in dict.fromkeys(order) if n != feedback
                          and np.all(np.isfinite(estimates[n]))]
                if not usable:
                    raise RuntimeError(f'no observer has a finite estimate at step {k}')
                # (the node does not publish a non-finite estimate: the controller's
                # fallback timeout is what the graph sees)
                detail = (f'{feedback} -> {usable[0]} at step {k}: {feedback} delivered no '
                          f"estimate for step {k} within {cfg['controller']['fallback_timeout_s']}"
                          f' s of another observer')
                feedback = usable[0]
                wire.send(T.FEEDBACK, String(data=feedback), stamp)
                events.append((k, 'controller', 'fallback', detail))
                wire.event('controller', 'fallback', stamp, detail)
            out = controller.step(k / rate, estimates[feedback])     # t_k as the node does
            cmd = C.joint_state_to_rotors(wire.send(T.ROTOR_CMD, C.rotors_to_joint_state(
                out.rotor_cmd, rotor_thrusts(out.rotor_cmd, controller.model), stamp), stamp))
            control = C.wrench_to_control(wire.send(T.CONTROL, C.control_to_wrench(out.U, stamp),
                                                    stamp))
            reference = C.odometry_to_state(wire.send(
                T.REFERENCE, C.state_to_odometry(out.reference, stamp), stamp))
            for key, value in (('truth', truth), ('measurement', y), ('wind', sample.wind),
                               ('rotor_speeds', sample.rotor_speeds), ('rotor_cmd', cmd),
                               ('control', control), ('reference', reference)):
                rec[key].append(value)
            for name in names:
                est[name].append(estimates[name])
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
    n = len(rec['truth'])
    return FlightRecord(t=np.arange(n) * dt, **{k: np.array(v) for k, v in rec.items()},
                        estimates={k: np.array(v) for k, v in est.items()},
                        events=events, outcome=outcome, reason=reason)
