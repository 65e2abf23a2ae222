"""The plant node: publishes step k, waits for the graph (lockstep) or the wall clock
(realtime), applies the rotor command and integrates to k+1. Core: quad_plant.plant.Plant.

Lockstep barrier for stepping past k: rotor_cmd stamped t_k, every registered observer's
estimate stamped t_k, and the recorder's progress >= k - recorder_window_steps. A
participant silent for `run.timeout_s` (wall) is dropped from the barrier (event `timeout`);
a missing rotor command is then held (zero-order hold). A participant's first delivery is
start-up (imports, discovery, a core's lazy first update): it is allowed
`run.startup_timeout_s` from the step it first owes, not `run.timeout_s`.

Observers join and leave in flight (quad_msgs_py.sync): on the launcher's `add` the
plant subscribes to the new estimate topic; once that observer has announced itself ready
(its writers matched, its inputs heard) and the plant's own reader of its estimates has
matched its writer, the plant names k0 = its next step on /quad/sync/joined and waits for
it from k0 on. On `remove` it stops waiting at once and says after which step (`left`).
"""
from __future__ import annotations

import time

from std_msgs.msg import Int64, String

from quad_msgs_py import convert as C
from quad_msgs_py import sync as M
from quad_msgs_py import topics as T
from quad_msgs_py.graph import RECORDER, nodes_that_announce
from quad_msgs_py.matching import StampMatcher
from quad_msgs_py.qos import qos_for
from quad_msgs_py.quadnode import QuadNode, node_main

from .params import initial_rotor_speeds
from .plant import Plant, steps_for

CONTROLLER_KEY = 'rotor_cmd'


class PlantNode(QuadNode):
    def __init__(self, config: dict, handshake: bool = True):
        """handshake=False: a subclass adds publishers first, then calls start_handshake()."""
        super().__init__('plant', config)
        run = config['run']
        self.core = Plant(config)
        self.lockstep = run['mode'] == 'lockstep'
        self.n_steps = steps_for(run['duration_s'], self.rate_hz, 'run.duration_s')
        self.timeout_s = float(run['timeout_s'])
        self.startup_timeout_s = float(run['startup_timeout_s'])
        self.window = int(run['recorder_window_steps'])
        self.noise_variance = self.core.noise_variance

        self.pub_clock = self.publisher(T.CLOCK)
        self.pub_truth = self.publisher(T.TRUTH)
        self.pub_measurement = self.publisher(T.MEASUREMENT)
        self.pub_wind = self.publisher(T.WIND)
        self.pub_rotors = self.publisher(T.ROTOR_SPEEDS)
        self.pub_end = self.publisher(T.SYNC_END, String)

        self.commands = StampMatcher(capacity=4 * self.window + 16)
        self.rotor_cmd_subscription = self.subscription(T.ROTOR_CMD, self.on_rotor_cmd)
        # The barrier only needs the estimates' stamps: raw subscriptions, no deserialisation.
        self.waiting_for = set(self.observer_names)        # observers in the barrier
        self.observer_step = {}
        self.estimate_subscriptions = {}
        for name in self.observer_names:
            self.hear_observer(name)
        self.joining: dict[str, str] = {}         # added, not yet joined: name -> request id
        self.ready_to_join: list[str] = []        # announced ready; join once heard
        # Participants that have delivered nothing yet: name -> (first step owed, wall time
        # from which it is owed); their silence limit is startup_timeout_s.
        self.first_due: dict[str, tuple[int, float | None]] = {}
        self.pub_joined = self.publisher(T.SYNC_JOINED, String)
        self.listen_sync(on_membership=self.on_membership)
        self.recorder_step = -1
        self.recorder_in_barrier = True
        self.controller_in_barrier = True
        self.create_subscription(Int64, T.SYNC_PROGRESS, self.on_progress, qos_for(T.SYNC_PROGRESS))
        self.announced: set[str] = set()
        self.expected = nodes_that_announce(self.plan)
        self.create_subscription(String, T.SYNC_READY, self.on_ready_msg, qos_for(T.SYNC_READY))

        hover = initial_rotor_speeds(config)
        self.last_cmd = hover
        self.sample = self.core.reset(hover)
        self.k = -1                 # last published step
        self.started = False
        self.ended = False
        self.wait_started = time.monotonic()
        self.created = time.monotonic()
        self.late_commands = 0
        self.timeouts = 0
        if handshake:
            self.start_handshake()
        self.create_timer(0.05, self.on_watchdog)
        self.realtime_timer = None

    # -- inputs ---------------------------------------------------------------------------
    def on_rotor_cmd(self, msg):
        stamp = self.stamp_of_msg(msg, 'rotor_cmd')
        if stamp is None:
            return
        cmd = self.decode(C.joint_state_to_rotors, msg, stamp, 'rotor_cmd', self.last_cmd)
        if self.put_first(self.commands, CONTROLLER_KEY, stamp, cmd, 'rotor_cmd'):
            self.first_due.pop('controller', None)
            self.try_advance()

    def hear_observer(self, name: str):
        """Subscribe to an observer's estimates (raw: the barrier only needs the stamps)."""
        if name not in self.observer_step:
            self.observer_step[name] = -1
            self.estimate_subscriptions[name] = self.subscription(
                T.estimate_topic(name), lambda data, n=name: self.on_estimate(n, data), raw=True)

    def on_membership(self, change: dict):
        name = change['name']
        if change['action'] == M.ADD:
            self.hear_observer(name)
            # Its process starts after this message: only a ready announcement that comes
            # later is its own (a name can be started again after a stop or a crash).
            self.announced.discard(name)
            self.joining[name] = change['request']
        elif name not in self.observer_step:
            self.event('bad_input', f'membership: remove {name!r}: no such observer; ignored')
        else:
            self.joining.pop(name, None)
            if name in self.ready_to_join:
                self.ready_to_join.remove(name)
            self.first_due.pop(name, None)
            self.waiting_for.discard(name)
            self.pub_joined.publish(M.encode(M.LEFT, name, change['request'], self.k))
            self.event('leave', f'{name} left the graph after step {self.k}')
            self.try_advance()

    def join_ready_observers(self):
        """Join each observer that announced itself ready once this plant's reader of its
        estimates has matched its writer (so its first estimate cannot be lost)."""
        for name in list(self.ready_to_join):
            if self.estimate_subscriptions[name].get_publisher_count() >= 1:
                self.ready_to_join.remove(name)
                self.join(name)

    def join(self, name: str):
        """A started observer is ready: it owes estimates from the next step k0 on."""
        request = self.joining.pop(name)
        k0 = self.k + 1
        self.observer_step[name] = k0 - 1
        self.waiting_for.add(name)
        self.first_due[name] = (k0, None)       # owed from the wall time step k0 is published
        self.pub_joined.publish(M.encode(M.JOINED, name, request, k0))
        self.event('join', f'{name} joins at step {k0}', C.stamp_ns(k0, self.rate_hz))

    def on_estimate(self, name: str, data: bytes):
        try:
            step = self.step_of(C.raw_stamp_ns(data))
        except C.MessageError as exc:
            self.event('bad_input', f'estimate of {name}: {exc}')
            return
        if step > self.k:           # no observer can have estimated a step not yet published
            self.event('bad_input', f'estimate of {name} for step {step}, but the plant is at '
                       f'step {self.k}; ignored')
            return
        if step > self.observer_step[name]:
            self.observer_step[name] = step
            self.first_due.pop(name, None)
        self.try_advance()

    def on_progress(self, msg):
        if msg.data > self.k:       # the recorder cannot hold a step not yet published
            self.event('bad_input', f'recorder progress {msg.data} beyond step {self.k}; '
                       'ignored')
            return
        if msg.data > self.recorder_step:
            self.recorder_step = int(msg.data)
            self.first_due.pop(RECORDER, None)
            self.try_advance()

    def on_ready_msg(self, msg):
        self.announced.add(msg.data)
        if msg.data in self.joining and msg.data not in self.ready_to_join:
            self.ready_to_join.append(msg.data)
            self.join_ready_observers()

    # -- stepping -------------------------------------------------------------------------
    def missing(self) -> list[str]:
        """Barrier participants that have not delivered what step self.k needs."""
        k = self.k
        stamp = C.stamp_ns(k, self.rate_hz)
        out = []
        if self.controller_in_barrier and not self.commands.has(CONTROLLER_KEY, stamp):
            out.append('controller')
        out += [n for n in self.waiting_for if self.observer_step[n] < k]
        if self.recorder_in_barrier and self.recorder_step < k - self.window:
            out.append(RECORDER)
        return out

    def try_advance(self):
        if not self.started or self.ended or not self.lockstep:
            return
        while not self.ended and not self.missing():
            self.advance()

    def advance(self):
        """Apply rotor_cmd_k (or hold the last one) and publish step k+1."""
        stamp = C.stamp_ns(self.k, self.rate_hz)
        cmd = self.commands.get(CONTROLLER_KEY, stamp)
        if cmd is None:
            self.late_commands += 1
            cmd = self.last_cmd
        self.commands.discard_before(stamp)
        self.last_cmd = cmd
        if self.k >= self.n_steps - 1:
            self.end('completed', '')
            return
        sample = self.core.step(cmd)
        if sample.violation:
            self.event('diverged', f'step {self.k + 1}: {sample.violation}',
                       C.stamp_ns(self.k + 1, self.rate_hz))
            self.end('diverged', sample.violation)
            return
        self.sample = sample
        self.publish_step()

    def publish_step(self):
        s = self.sample
        self.k = s.k
        stamp = C.stamp_ns(s.k, self.rate_hz)
        self._last_stamp_ns = stamp
        # The measurement is on the critical path of the step: first.
        self.pub_measurement.publish(C.measurement_to_msg(s.measurement, stamp, self.noise_variance))
        self.pub_truth.publish(C.state_to_odometry(s.state, stamp))
        self.pub_wind.publish(C.wind_to_msg(s.wind, stamp))
        self.pub_rotors.publish(C.rotors_to_joint_state(s.rotor_speeds, s.thrusts, stamp))
        self.pub_clock.publish(C.clock_msg(stamp))
        self.wait_started = time.monotonic()
        for who, (k_first, since) in self.first_due.items():
            if since is None and k_first <= s.k:
                self.first_due[who] = (k_first, self.wait_started)
        if s.k % int(round(self.rate_hz)) == 0:
            self.report_health()

    def report_health(self):
        """Once a second of sim time and at the end (score.json's `plant` section)."""
        self.health(C.stamp_ns(max(self.k, 0), self.rate_hz),
                    {'step': self.k, 'late_commands': self.late_commands,
                     'timeouts': self.timeouts, 'waiting_for': len(self.waiting_for)})

    def end(self, outcome: str, reason: str):
        self.ended = True
        self.report_health()
        self.pub_end.publish(M.encode_end(self.k, outcome, reason,
                                          late_commands=self.late_commands,
                                          timeouts=self.timeouts))
        self.get_logger().info(f'flight ended at step {self.k}: {outcome} {reason}')

    def on_watchdog(self):
        if self.ended:
            return
        now = time.monotonic()
        if not self.started:
            if self._ready_sent and self.expected <= self.announced | {'plant'}:
                self.start()
            elif now - self.created > self.startup_timeout_s:
                missing = sorted(self.expected - self.announced - {'plant'})
                self.event('timeout', f'startup: nodes not ready after {self.startup_timeout_s}'
                           f' s: {missing}; unmatched publishers: {self.unmatched()}', 0)
                self.end('aborted', f'startup timeout waiting for {missing}')
            return
        self.join_ready_observers()
        if not self.lockstep:
            return
        dropped = False
        for who in self.missing():
            k_first, since = self.first_due.get(who, (None, None))
            if k_first is not None:
                if since is None or now - since <= self.startup_timeout_s:
                    continue
                detail = (f'{who} delivered nothing within {self.startup_timeout_s} s of step '
                          f'{k_first}, its first (run.startup_timeout_s)')
                del self.first_due[who]
            elif now - self.wait_started > self.timeout_s:
                detail = f'{who} silent for {self.timeout_s} s at step {self.k}'
            else:
                continue
            self.timeouts += 1
            self.event('timeout', f'{detail}; no longer waiting for it',
                       C.stamp_ns(self.k, self.rate_hz))
            if who == 'controller':
                self.controller_in_barrier = False
            elif who == RECORDER:
                self.recorder_in_barrier = False
            else:
                self.waiting_for.discard(who)
            dropped = True
        if dropped:
            self.wait_started = now
            self.try_advance()

    def start(self):
        self.started = True
        self.first_due = {who: (0, None) for who in ['controller', RECORDER, *self.waiting_for]}
        self.get_logger().info(f'all {len(self.expected)} nodes ready: step 0 '
                               f'({self.config["run"]["mode"]})')
        self.publish_step()
        if self.lockstep:
            self.try_advance()
        else:
            self.realtime_timer = self.create_timer(1.0 / self.rate_hz, self.on_realtime_tick)

    def on_realtime_tick(self):
        """Realtime: step on the wall clock; a late command is held and counted, not awaited."""
        if not self.ended:
            self.advance()


def main(argv=None):
    node_main('quadsitl plant node', lambda config, args: PlantNode(config), argv)


if __name__ == '__main__':
    main()
