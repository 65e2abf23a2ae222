"""The plant node: publishes step k, waits for the graph (lockstep) or the wall clock
(realtime), applies the rotor command and integrates to k+1. Core: quad_plant.plant.Plant;
the lockstep rules: quad_plant.barrier.LockstepBarrier (docs/protocol.md "Lockstep"). This
node keeps the ROS side: subscriptions, the startup handshake, the realtime timer (paced by
quad_plant.pacer: catch-up, slips, the overload warning, the command hold limit), and the
wait for an observer started in flight (docs/protocol.md "Observers in flight") until it
announced itself ready and this node's reader of its estimates matched its writer.
"""
from __future__ import annotations

import time

from std_msgs.msg import Int64, String

from quad_msgs_py import convert as C, sync as M, topics as T, wire as W, wire_nan as WN
from quad_msgs_py.graph import nodes_that_announce
from quad_msgs_py.matching import StampMatcher
from quad_msgs_py.qos import qos_for
from quad_msgs_py.quadnode import QuadNode, node_main

from .barrier import CONTROLLER, LockstepBarrier
from .pacer import CommandHoldLimit, OverloadMonitor, RealtimePacer
from .params import initial_rotor_speeds
from .plant import Plant, steps_for


class PlantNode(QuadNode):
    def __init__(self, config: dict, handshake: bool = True):
        """handshake=False: a subclass adds publishers first, then calls start_handshake()."""
        super().__init__('plant', config)
        run = config['run']
        self.core = Plant(config)
        self.lockstep = run['mode'] == 'lockstep'
        self.n_steps = steps_for(run['duration_s'], self.rate_hz, 'run.duration_s')
        self.barrier = LockstepBarrier(self.observer_names, run['timeout_s'],
                                       run['startup_timeout_s'], run['recorder_window_steps'])
        self.noise_variance = self.core.noise_variance
        self.pub_clock, self.pub_truth, self.pub_measurement, self.pub_wind, self.pub_rotors = (
            self.publisher(t) for t in (T.CLOCK, T.TRUTH, T.MEASUREMENT, T.WIND, T.ROTOR_SPEEDS))
        self.pub_end = self.publisher(T.SYNC_END, String)
        self.pub_joined = self.publisher(T.SYNC_JOINED, String)
        self.commands = StampMatcher(capacity=4 * self.barrier.window + 16)
        self.rotor_cmd_subscription = self.subscription(T.ROTOR_CMD, self.on_rotor_cmd, raw=True)
        self.estimate_subscriptions = {}          # heard observers (raw: stamps only)
        for name in self.observer_names:
            self.hear_observer(name)
        self.joining: dict[str, str] = {}         # added, not yet joined: name -> request id
        self.listen_sync(on_membership=self.on_membership)
        self.create_subscription(Int64, T.SYNC_PROGRESS, self.on_progress, qos_for(T.SYNC_PROGRESS))
        self.announced: set[str] = set()          # nodes that announced themselves ready
        self.expected = nodes_that_announce(self.plan)
        self.create_subscription(String, T.SYNC_READY, self.on_ready_msg, qos_for(T.SYNC_READY))
        self.last_cmd = initial_rotor_speeds(config)
        self.sample = self.core.reset(self.last_cmd)
        self.k, self.late_commands = -1, 0        # last published step, commands held
        self.started = self.ended = False
        # Realtime: the wall time each held command was due (step -> monotonic s), and the
        # worst lateness of a held command that arrived after all (docs/protocol.md "Realtime").
        self.held_since: dict[int, float] = {}
        self.max_late_s = 0.0
        if not self.lockstep:
            rt = run['realtime']
            self.pacer = RealtimePacer(self.rate_hz, rt['max_catch_up_steps'])
            self.overload = OverloadMonitor(self.rate_hz)
            self.hold_limit = CommandHoldLimit(rt['command_hold_limit_steps'])
        self.created = time.monotonic()
        if handshake:
            self.start_handshake()
        self.create_timer(0.05, self.on_watchdog)

    def on_rotor_cmd(self, data: bytes):
        stamp = self.stamp_of_msg(data, 'rotor_cmd')
        if stamp is None:
            return
        cmd = self.decode(W.decode_rotors, data, stamp, 'rotor_cmd', self.last_cmd)
        if self.put_first(self.commands, CONTROLLER, stamp, cmd, 'rotor_cmd'):
            k = self.step_of(stamp)       # (a stamp off the step grid is no step's command)
            on_grid = C.stamp_ns(k, self.rate_hz) == stamp
            self.barrier.delivered(CONTROLLER, k if on_grid else None)
            if self.lockstep:
                self.try_advance()
            elif on_grid:
                self.command_arrived(k)

    def hear_observer(self, name: str):
        if name not in self.estimate_subscriptions:
            self.estimate_subscriptions[name] = self.subscription(
                T.estimate_topic(name), lambda data, n=name: self.on_estimate(n, data), raw=True)

    def on_membership(self, change: dict):
        name, request = change['name'], change['request']
        if change['action'] == M.ADD:
            self.hear_observer(name)
            # Its process starts after this message: only a ready announcement that comes
            # later is its own (a name can be started again after a stop or a crash).
            self.announced.discard(name)
            self.joining[name] = request
        elif name not in self.estimate_subscriptions:
            self.event('bad_input', f'membership: remove {name!r}: no such observer; ignored')
        else:
            self.joining.pop(name, None)
            k = self.barrier.leave(name)
            self.pub_joined.publish(M.encode(M.LEFT, name, request, k))
            self.event('leave', f'{name} left the graph after step {k}')
            self.try_advance()

    def join_ready_observers(self):
        """Join each added observer that announced itself ready once this plant's reader of
        its estimates has matched its writer (so its first estimate cannot be lost)."""
        for name in [n for n in self.joining if n in self.announced]:
            if self.estimate_subscriptions[name].get_publisher_count() >= 1:
                k0 = self.barrier.join(name)
                self.pub_joined.publish(M.encode(M.JOINED, name, self.joining.pop(name), k0))
                self.event('join', f'{name} joins at step {k0}', C.stamp_ns(k0, self.rate_hz))

    def on_estimate(self, name: str, data: bytes):
        try:
            step = self.step_of(C.raw_stamp_ns(data))
        except C.MessageError as exc:
            return self.event('bad_input', f'estimate of {name}: {exc}')
        if self.barrier.delivered(name, step):
            return self.try_advance()
        self.event('bad_input', f'estimate of {name} for step {step}, but the plant is at step '
                   f'{self.k}; ignored')

    def on_progress(self, msg):
        if self.barrier.recorder_progress(msg.data):
            return self.try_advance()
        self.event('bad_input', f'recorder progress {msg.data} beyond step {self.k}; ignored')

    def on_ready_msg(self, msg):
        self.announced.add(msg.data)
        if msg.data in self.joining:
            self.join_ready_observers()

    def try_advance(self):
        while self.started and self.lockstep and not self.ended and not self.barrier.missing():
            self.advance()

    def advance(self):
        """Apply rotor_cmd_k (or hold the last one) and publish step k+1."""
        if self.k % int(round(self.rate_hz)) == 0:
            # The 1 Hz health of step k, sent as the plant leaves step k: off the step's
            # critical path (in realtime a burst of work at step k made its command late).
            self.report_health()
            if not self.lockstep:
                self.check_overload()
        stamp = C.stamp_ns(self.k, self.rate_hz)
        cmd = self.commands.get(CONTROLLER, stamp)
        if cmd is None:                   # late (realtime) or its sender dropped: held
            self.late_commands += 1
            if not self.lockstep:
                self.held_since[self.k] = time.monotonic()
                # the newest command instead of the held one: step k-1's, if it came after
                # the plant left k-1 (a controller running a step behind still controls)
                cmd = self.commands.get(CONTROLLER, C.stamp_ns(self.k - 1, self.rate_hz))
        if not self.lockstep and self.hold_limit.left(cmd is None):
            n = self.hold_limit.held
            reason = (f'no command from the controller for {n} steps ({n / self.rate_hz:.2f} s): '
                      f'flight stopped before the held command loses the vehicle')
            self.event('timeout', reason)
            return self.end('aborted', reason)
        self.last_cmd = cmd = self.last_cmd if cmd is None else cmd
        self.commands.discard_before(stamp)
        if self.k >= self.n_steps - 1:
            return self.end('completed', '')
        sample = self.core.step(cmd)
        if sample.violation:
            self.event('diverged', f'step {self.k + 1}: {sample.violation}',
                       C.stamp_ns(self.k + 1, self.rate_hz))
            return self.end('diverged', sample.violation)
        self.sample = sample
        self.publish_step()

    def publish_step(self):
        s = self.sample
        self.k = s.k
        stamp = self._last_stamp_ns = C.stamp_ns(s.k, self.rate_hz)
        self.fault_step(s.k)
        # The measurement is on the critical path of the step: first. (Serialized by the
        # wire codecs: the bytes rclpy would send, without building message objects.)
        self.pub_measurement.publish(
            WN.measurement(stamp, self.noise_variance) if self.faults.nan else
            W.encode_measurement(s.measurement, stamp, self.noise_variance))
        self.pub_truth.publish(W.encode_odometry(s.state, stamp))
        self.pub_wind.publish(W.encode_wind(s.wind, stamp))
        self.pub_rotors.publish(W.encode_rotors(s.rotor_speeds, s.thrusts, stamp))
        self.pub_clock.publish(W.encode_clock(stamp))
        self.barrier.published(s.k)

    def command_arrived(self, k: int):
        """Realtime: the command of step k arrived; one that was held is measured (how long
        after it was due)."""
        due = self.held_since.pop(k, None)
        if due is not None:
            self.max_late_s = max(self.max_late_s, time.monotonic() - due)
        for old in [j for j in self.held_since if j < k - 1000]:
            del self.held_since[old]      # (never arrived: counted as held, not measured)

    def report_health(self):
        """Once a second of sim time and at the end (score.json's `plant` section)."""
        values = {'step': self.k, 'late_commands': self.late_commands,
                  'timeouts': self.barrier.timeouts, 'waiting_for': len(self.barrier.observers)}
        if not self.lockstep:
            values['max_late_ms'] = round(self.max_late_s * 1e3, 3)
            values['sim_lag_ms'] = round(self.pacer.sim_lag_ms, 3)
            values['max_sim_lag_ms'] = round(self.pacer.max_sim_lag_ms, 3)
            values['slipped_steps'] = self.pacer.slipped_steps
        self.health(C.stamp_ns(max(self.k, 0), self.rate_hz), values)

    def check_overload(self):
        """Realtime, at the 1 Hz health: warn early when the machine is not keeping up."""
        detail = self.overload.check(self.k, self.late_commands, self.pacer.slipped_steps,
                                     self.pacer.sim_lag_ms)
        if detail is not None:
            self.event('overload', detail)

    def end(self, outcome: str, reason: str):
        self.ended = True
        self.report_health()
        self.pub_end.publish(M.encode_end(self.k, outcome, reason, late_commands=self.late_commands,
                                          timeouts=self.barrier.timeouts))
        self.get_logger().info(f'flight ended at step {self.k}: {outcome} {reason}')

    def on_watchdog(self):
        if self.ended:
            return
        if not self.started:
            if self._ready_sent and self.expected <= self.announced | {'plant'}:
                self.start()
            elif time.monotonic() - self.created > self.barrier.startup_timeout_s:
                missing = sorted(self.expected - self.announced - {'plant'})
                self.event('timeout', f'startup: nodes not ready after '
                           f'{self.barrier.startup_timeout_s} s: {missing}; unmatched '
                           f'publishers: {self.unmatched()}', 0)
                self.end('aborted', f'startup timeout waiting for {missing}')
            return
        self.join_ready_observers()
        for _who, detail in self.barrier.check() if self.lockstep else []:
            self.event('timeout', detail, C.stamp_ns(self.k, self.rate_hz))
        self.try_advance()            # (nothing to do unless somebody was dropped)

    def start(self):
        self.started = True
        self.barrier.start()
        self.get_logger().info(f'all {len(self.expected)} nodes ready: step 0 '
                               f'({self.config["run"]["mode"]})')
        if self.lockstep:
            self.publish_step()
            self.try_advance()
        else:       # realtime: a late command is held and counted, not awaited
            self.pacer.start()
            self.publish_step()
            self.create_timer(1.0 / self.rate_hz, self.on_tick)

    def on_tick(self):
        """Realtime: take the steps that are due (quad_plant.pacer.RealtimePacer)."""
        for _ in range(0 if self.ended else self.pacer.due()):
            if self.ended:
                break
            self.advance()


def main(argv=None):
    node_main('quadsitl plant node', lambda config, args: PlantNode(config), argv)


if __name__ == '__main__':
    main()
