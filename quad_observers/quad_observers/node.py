"""The generic observer node: hosts any class of the observer interface (quad_observers.base).

Each step k it holds y_k (/quad/measurement) and the controller's u_{k-1} (/quad/control,
matched by stamp; u_{-1} is hover), calls `observer.step(y_k, u_{k-1}, dt)` and publishes
the estimate stamped t_k on /observers/<name>/estimate. The truth oracle is fed /quad/truth.
Messages that fail validation are reported on /diagnostics and replaced by the last good
value; the node never exits on a message.

Started into a running graph (`--join`, by `quad observer start`), it also waits until it
has received a message on every input topic (so their writers have matched its readers and
deliver every later step), then announces itself; the plant names the step k0 it joins at
on /quad/sync/joined, and it starts there, reset from y_k0 and u_{k0-1}. It exits when the
plant says it `left` (`quad observer stop`).
"""
from __future__ import annotations

import math

import numpy as np

from quad_msgs_py import convert as C
from quad_msgs_py import diagnostics as D
from quad_msgs_py import sync as M
from quad_msgs_py import topics as T
from quad_msgs_py.matching import StampMatcher
from quad_msgs_py.quadnode import QuadNode, node_main
from quad_plant.mixing import mix
from quad_plant.params import initial_rotor_speeds, vehicle_params

from .base import ObserverInputError, drained_events
from .registry import load_class, observer_config

MEASUREMENT_KEY = 'y'
CONTROL_KEY = 'u'


class ObserverNode(QuadNode):
    def __init__(self, config: dict, name: str, class_spec: str | None = None,
                 join: bool = False):
        T.validate_observer_name(name)
        super().__init__(name, config, joining=(name,) if join else ())
        self.observer_name = name
        self.joining = join
        self.heard: set[str] = set()        # input topics a message has arrived on
        cls = load_class(class_spec or name)
        self.dt = 1.0 / self.rate_hz
        self.core = cls(observer_config(config, name), self.dt)
        self.uses_truth = bool(getattr(self.core, 'uses_truth', False))
        self.hover = mix(initial_rotor_speeds(config), vehicle_params(config['vehicle']))
        self.inputs = StampMatcher(capacity=1024)
        self.pub_estimate = self.publisher(T.estimate_topic(name))
        if self.uses_truth:
            self.input_subscriptions = [self.subscription(T.TRUTH, self.on_truth)]
        else:
            self.input_subscriptions = [self.subscription(T.MEASUREMENT, self.on_measurement),
                                        self.subscription(T.CONTROL, self.on_control)]
        self.listen_sync(on_joined=self.on_joined)
        self.next_step = None           # step index of the next estimate
        self.last_y = None
        self.last_u = None
        self.steps = 0
        self.start_handshake()

    # -- inputs --------------------------------------------------------------------------
    def on_measurement(self, msg):
        self.heard.add(T.MEASUREMENT)
        stamp = self.stamp_of_msg(msg, 'measurement')
        if stamp is None:
            return
        y = self.decode(C.msg_to_measurement, msg, stamp, 'measurement', self.last_y)
        if y is None:
            return
        self.last_y = y
        if not self.put_first(self.inputs, MEASUREMENT_KEY, stamp, y, 'measurement'):
            return
        if self.next_step is None and not self.joining:
            self.next_step = self.step_of(stamp)
        self.try_step()

    def on_control(self, msg):
        self.heard.add(T.CONTROL)
        stamp = self.stamp_of_msg(msg, 'control')
        if stamp is None:
            return
        last = self.last_u if self.last_u is not None else self.hover
        u = self.decode(C.wrench_to_control, msg, stamp, 'control', last)
        self.last_u = u
        if self.put_first(self.inputs, CONTROL_KEY, stamp, u, 'control'):
            self.try_step()

    def on_truth(self, msg):
        self.heard.add(T.TRUTH)
        stamp = self.stamp_of_msg(msg, 'truth')
        if stamp is None:
            return
        if self.joining and (self.next_step is None or self.step_of(stamp) < self.next_step):
            return
        x = self.decode(C.odometry_to_state, msg, stamp, 'truth')
        if x is not None:
            self.publish(stamp, self.core.estimate_from_truth(x))

    def on_joined(self, change: dict):
        if change['name'] != self.observer_name:
            return
        if change['action'] == M.LEFT:
            self.get_logger().info(f'left the graph after step {change["step"]}')
            self.finished = True
        elif self.joining and self.next_step is None:
            self.next_step = change['step']
            self.inputs.discard_before(C.stamp_ns(self.next_step - 1, self.rate_hz))
            self.try_step()

    # -- joining a running graph ---------------------------------------------------------
    def unmatched(self) -> list[str]:
        out = super().unmatched()
        if not self.joining:
            return out
        # A message received proves its writer matched this reader: a reliable writer then
        # delivers every later sample, y_k0 and u_{k0-1} included.
        return out + [f'{sub.topic_name} (nothing received yet)'
                      for sub in self.input_subscriptions if sub.topic_name not in self.heard]

    # -- stepping ----------------------------------------------------------------------------
    def try_step(self):
        while self.next_step is not None:
            k = self.next_step
            stamp = C.stamp_ns(k, self.rate_hz)
            y = self.inputs.get(MEASUREMENT_KEY, stamp)
            if y is None:
                return
            if k == 0:
                u_prev = self.hover
            else:
                u_prev = self.inputs.get(CONTROL_KEY, C.stamp_ns(k - 1, self.rate_hz))
                if u_prev is None:
                    if self.steps == 0:      # joining a running graph: no u_{k-1} heard
                        u_prev = self.last_u if self.last_u is not None else self.hover
                    else:
                        return
            try:
                if self.steps == 0:
                    self.core.start_step = k
                    self.core.reset(y, u_prev)
                estimate = self.core.step(y, u_prev, self.dt)
            except ObserverInputError as exc:
                self.event('bad_input', f'step {k}: {exc}', stamp)
                return
            for kind, detail in self.drain_core_events():
                self.event(kind, f'step {k}: {detail}', stamp)
            if estimate.shape != (12,) or not np.all(np.isfinite(estimate)):
                self.event('nan', f'step {k}: the observer returned a non-finite or mis-sized '
                           f'estimate {estimate.tolist()}; not published', stamp)
                self.next_step = k + 1
                self.inputs.discard_before(C.stamp_ns(k - 1, self.rate_hz))
                continue
            self.steps += 1
            self.next_step = k + 1
            self.inputs.discard_before(C.stamp_ns(k - 1, self.rate_hz))
            self.publish(stamp, estimate)

    def drain_core_events(self):
        """Events the core queued (Observer.report), under a kind /diagnostics knows."""
        return [(kind, detail) if kind in D.EVENT_KINDS else ('observer', f'{kind}: {detail}')
                for kind, detail in drained_events(self.core)]

    def publish(self, stamp: int, estimate):
        self._last_stamp_ns = stamp
        self.pub_estimate.publish(C.state_to_odometry(estimate, stamp))
        k = self.step_of(stamp)
        if k % int(round(self.rate_hz)) == 0:
            values = {'step': k}
            try:
                values.update({key: float(v) for key, v in self.core.diagnostics().items()
                               if math.isfinite(float(v))})
            except Exception as exc:  # noqa: BLE001 - a user's diagnostics must not kill the node
                values['diagnostics_error'] = str(exc)
            self.health(stamp, values)


def _arguments(parser):
    parser.add_argument('--name', required=True, help='observer name (ROS name)')
    parser.add_argument('--class', dest='class_spec', default=None,
                        help='MODULE:CLASS of a user observer (default: the built-in NAME)')
    parser.add_argument('--join', action='store_true',
                        help='join a running graph (quad observer start)')


def main(argv=None):
    node_main('quadsitl observer node',
              lambda config, args: ObserverNode(config, args.name, args.class_spec, args.join),
              argv, _arguments)


if __name__ == '__main__':
    main()
