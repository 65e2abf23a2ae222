"""The generic observer node: hosts any class of the observer interface (quad_observers.base).

Each step k it holds y_k (/quad/measurement) and the controller's u_{k-1} (/quad/control,
matched by stamp), steps the core through quad_observers.host.ObserverHost (the reset at the
first step, u_{k-1} at k = 0 and when joining, the non-finite guard, the core's events;
docs/protocol.md "One step k") and publishes the estimate stamped t_k on
/observers/<name>/estimate. The truth oracle is fed /quad/truth. Messages that fail
validation are reported on /diagnostics and replaced by the last good value; the node never
exits on a message.

Started into a running graph (`--join`, by `quad observer start`; docs/protocol.md
"Observers in flight"), it also waits until it has received a message on every input topic
(so their writers have matched its readers and deliver every later step), then announces
itself; the plant names the step k0 it joins at on /quad/sync/joined, and it starts there.
It exits when the plant says it `left` (`quad observer stop`).

Realtime (docs/protocol.md "Realtime"): the inputs are read with depth 1 (QuadNode's acting
readers: the newest step only) and nothing waits. Each measurement y_j of a step after the
last one taken is stepped at once with the newest control heard stamped at or before t_{j-1}
(hover at j = 0 or if none was heard) and the gap since the last step taken
(quad_observers.host.LatestInputs, ObserverHost.step's `gap`); the estimate is stamped t_j.
The skipped steps are counted (`stale_steps` in the 1 Hz health, which is sent at the first
step at or after each whole second); a measurement of a step already taken is not stepped.
The truth oracle reads /quad/truth the same way. Lockstep is unchanged: every step, in order.
"""
from __future__ import annotations

from quad_msgs_py import convert as C
from quad_msgs_py import diagnostics as D
from quad_msgs_py import sync as M
from quad_msgs_py import topics as T
from quad_msgs_py import wire as W
from quad_msgs_py import wire_nan as WN
from quad_msgs_py.matching import StampMatcher
from quad_msgs_py.quadnode import QuadNode, node_main
from quad_plant.mixing import mix
from quad_plant.params import initial_rotor_speeds, vehicle_params

from .base import live_keys_of, reconfigure
from .host import LatestInputs, ObserverHost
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
        dt = 1.0 / self.rate_hz
        self.host = ObserverHost(cls(observer_config(config, name), dt),
                                 mix(initial_rotor_speeds(config), vehicle_params(config['vehicle'])),
                                 dt, D.EVENT_KINDS,
                                 max_gap_steps=config['run']['realtime']['max_gap_steps'])
        self.inputs = StampMatcher(capacity=1024)
        #: realtime: the newest inputs, the gap and the stale steps (None in lockstep)
        self.latest = LatestInputs(self.host.hover) if self.realtime else None
        self.pending = None             # realtime, joining: the newest (stamp, y or x) before k0
        self.pub_estimate = self.publisher(T.estimate_topic(name))
        # acting readers: depth 1 in realtime (the newest step); lockstep: qos_for, as before
        if self.host.uses_truth:
            self.input_subscriptions = [self.subscription(T.TRUTH, self.on_truth, raw=True,
                                                          acting=True)]
        else:
            self.input_subscriptions = [
                self.subscription(T.MEASUREMENT, self.on_measurement, raw=True, acting=True),
                self.subscription(T.CONTROL, self.on_control, raw=True, acting=True)]
        self.listen_sync(on_joined=self.on_joined)
        self.next_step = None           # step index of the next estimate (realtime: k0 joining)
        self.last_y = None
        self.last_u = None
        live = live_keys_of(cls)
        spec = f'{cls.__module__}.{cls.__qualname__}'
        self.declare_configuration(
            live, {p.key: (p.low, p.high) for p in getattr(cls, 'search_space', None) or ()},
            read_only_reason=(f'{spec} takes it at start-up only' if live else
                              f'{spec} takes no live changes: it has no reconfigure hook '
                              'or lists no live_keys'))
        self.start_handshake()

    # -- live parameter changes (quad set NAME.KEY=VALUE) ------------------------------------
    def live_step(self) -> int:
        """The next step the core computes: lockstep's next_step, realtime's after the last
        one taken."""
        if self.realtime:
            last = self.latest.last_step
            return 0 if last is None else last + 1
        return 0 if self.next_step is None else self.next_step

    def live_change(self, changes: dict) -> None:
        if self.joining and self.next_step is None:
            raise ValueError(f'{self.observer_name} has not joined the graph yet (no join '
                             'step): try again once it has')
        reconfigure(self.host.core, changes)

    # -- inputs --------------------------------------------------------------------------
    def on_measurement(self, data: bytes):
        self.heard.add(T.MEASUREMENT)
        stamp = self.stamp_of_msg(data, 'measurement')
        if stamp is None:
            return
        y = self.decode(W.decode_measurement, data, stamp, 'measurement', self.last_y)
        if y is None:
            return
        self.last_y = y
        if self.realtime:
            return self.step_now(stamp, y)
        if not self.put_first(self.inputs, MEASUREMENT_KEY, stamp, y, 'measurement'):
            return
        if self.next_step is None and not self.joining:
            self.next_step = self.step_of(stamp)
        self.try_step()

    def on_control(self, data: bytes):
        self.heard.add(T.CONTROL)
        stamp = self.stamp_of_msg(data, 'control')
        if stamp is None:
            return
        last = self.last_u if self.last_u is not None else self.host.hover
        u = self.decode(W.decode_control, data, stamp, 'control', last)
        self.last_u = u
        if self.realtime:
            if not self.latest.put_control(self.step_of(stamp), u):
                self.event('duplicate', f'second control stamped {stamp} ns ignored', stamp)
            return
        if self.put_first(self.inputs, CONTROL_KEY, stamp, u, 'control'):
            self.try_step()

    def on_truth(self, data: bytes):
        self.heard.add(T.TRUTH)
        stamp = self.stamp_of_msg(data, 'truth')
        if stamp is None:
            return
        if self.realtime:
            x = self.decode(W.decode_odometry, data, stamp, 'truth')
            if x is not None:
                self.step_now(stamp, x)
            return
        if self.joining and (self.next_step is None or self.step_of(stamp) < self.next_step):
            return
        x = self.decode(W.decode_odometry, data, stamp, 'truth')
        if x is not None:
            self.publish(stamp, self.host.truth(self.step_of(stamp), x))

    def on_joined(self, change: dict):
        if change['name'] != self.observer_name:
            return
        if change['action'] == M.LEFT:
            self.get_logger().info(f'left the graph after step {change["step"]}')
            self.finished = True
        elif self.joining and self.next_step is None:
            self.next_step = change['step']
            if self.realtime:
                pending, self.pending = self.pending, None
                if pending is not None:
                    self.step_now(*pending)
                return
            self.inputs.discard_before(C.stamp_ns(self.next_step - 1, self.rate_hz))
            self.try_step()

    def unmatched(self) -> list[str]:
        out = super().unmatched()
        if not self.joining:
            return out
        # Joining a running graph: a message received proves its writer matched this reader;
        # a reliable writer then delivers every later sample, y_k0 and u_{k0-1} included.
        return out + [f'{sub.topic_name} (nothing received yet)'
                      for sub in self.input_subscriptions if sub.topic_name not in self.heard]

    # -- stepping ----------------------------------------------------------------------------
    def try_step(self):
        while self.next_step is not None:
            k = self.next_step
            stamp = C.stamp_ns(k, self.rate_hz)
            y = self.inputs.get(MEASUREMENT_KEY, stamp)
            u_prev = None if y is None else self.host.control_for(
                k, self.inputs.get(CONTROL_KEY, C.stamp_ns(k - 1, self.rate_hz)), self.last_u)
            if u_prev is None:
                return
            result = self.host.step(k, y, u_prev)
            if not result.done:
                for kind, detail in result.reports():
                    self.event(kind, detail, stamp)
                return
            self.next_step = k + 1
            self.inputs.discard_before(C.stamp_ns(k - 1, self.rate_hz))
            self.publish(stamp, result)

    def step_now(self, stamp: int, value):
        """Realtime: step j of `stamp` at once (y_j, or x_j for the truth oracle) unless a
        step at or after j was taken already; the skipped steps are stale."""
        j = self.step_of(stamp)
        if self.joining and (self.next_step is None or j < self.next_step):
            if self.next_step is None:
                self.pending = (stamp, value)          # stepped when k0 is known, if >= k0
            return
        gap = self.latest.gap(j)
        if gap is None:                                # a step already taken: not stepped
            if j == self.latest.last_step:
                what = 'truth' if self.host.uses_truth else 'measurement'
                self.event('duplicate', f'second {what} stamped {stamp} ns ignored', stamp)
            return
        if self.host.uses_truth:
            result = self.host.truth(j, value)
        else:
            result = self.host.step(j, value, self.latest.control_for(j), gap)
        if result.done:
            self.latest.taken(j)
        self.publish(stamp, result)

    def publish(self, stamp: int, result):
        """The step's events, then its estimate (if any) and, once a second, the health."""
        for kind, detail in result.reports():
            self.event(kind, detail, stamp)
        if result.estimate is None:
            return
        self._last_stamp_ns = stamp
        self.fault_step(result.k)
        self.pub_estimate.publish(WN.odometry(stamp) if self.faults.nan else
                                  W.encode_odometry(result.estimate, stamp))
        if not self.realtime:
            if result.k % int(round(self.rate_hz)) == 0:
                self.health(stamp, self.host.diagnostics(result.k))
        elif self.health_due(result.k):
            values = self.host.diagnostics(result.k)
            values['stale_steps'] = self.latest.stale_steps
            values['old_inputs'] = self.latest.old_inputs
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
