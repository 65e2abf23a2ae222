"""The controller node: u_k from the `feedback` observer's estimate stamped t_k.

Publishes /quad/control (U1..U4 = mix of the clipped rotor speeds), /quad/rotor_cmd and
/quad/reference, all stamped t_k; /quad/feedback (transient local) names the observer in use.
Core: quad_smc.controller.SlidingModeController. Which observer feeds it, `quad switch`
(the ROS parameter `feedback`) and the fallback (docs/protocol.md "Switching", "Fallback"):
quad_smc.selector.FeedbackSelector; this node hands it every observer's estimates (raw: only
the ones it uses are deserialized; observers started later from the launcher's `add` on)
and publishes its decisions.

Realtime (docs/protocol.md "Realtime"): the plant steps on the wall clock and the controller
runs behind it. It reads the estimates with depth-1 readers and computes the feedback's newest
(skipped steps are stale: counted, and the core steps over the gap); the estimate topics'
QoS deadline and liveliness events go to the selector, which falls back within a few steps.
It hears /clock and reports, in its 1 Hz health, `lag_steps` (the plant's latest step minus
the step it just computed), `max_lag_steps`, `stale_steps` and the deadline misses heard per
observer; a `switch` event names the lag.
"""
from __future__ import annotations

from rclpy.event_handler import SubscriptionEventCallbacks
from std_msgs.msg import String

from quad_msgs_py import convert as C
from quad_msgs_py import sync as M
from quad_msgs_py import topics as T
from quad_msgs_py import wire as W
from quad_msgs_py import wire_nan as WN
from quad_msgs_py.quadnode import QuadNode, node_main
from quad_plant.mixing import rotor_thrusts

from .controller import SlidingModeController, controller_model
from .selector import Event, FeedbackSelector


class ControllerNode(QuadNode):
    def __init__(self, config: dict):
        super().__init__('controller', config)
        ctrl = config['controller']
        self.core = SlidingModeController(ctrl, controller_model(config), 1.0 / self.rate_hz)
        self.selector = FeedbackSelector(ctrl['feedback'], self.observer_names,
                                         ctrl['fallback_order'], ctrl['fallback_timeout_s'],
                                         stamp_of=lambda k: C.stamp_ns(k, self.rate_hz),
                                         realtime=self.realtime,
                                         deadline_grace_steps=config['run']['realtime'][
                                             'deadline_grace_steps'])
        self.pub_control = self.publisher(T.CONTROL)
        self.pub_rotor_cmd = self.publisher(T.ROTOR_CMD)
        self.pub_reference = self.publisher(T.REFERENCE)
        self.pub_feedback = self.publisher(T.FEEDBACK)
        for name in self.observer_names:
            self.subscribe_estimates(name)
        self.listen_sync(on_membership=self.on_membership, on_joined=self.on_joined)
        # `feedback` is `quad switch`'s (check_handled, apply_handled); the gains change in
        # flight; a request setting both is all or nothing
        self.declare_configuration(self.core.live_keys + ('feedback',), handled=('feedback',),
                                   read_only_reason='fixed at start-up')
        self.create_timer(0.05, self.on_watchdog)
        self.clock_step = None                  # realtime: the plant's latest step heard
        self.max_lag_steps = 0
        if self.realtime:
            self.subscription(T.CLOCK, self.on_clock, raw=True)
        self.start_handshake()
        self.pub_feedback.publish(String(data=self.selector.feedback))

    # -- inputs ------------------------------------------------------------------------------
    def on_clock(self, data: bytes):
        try:
            self.clock_step = self.step_of(C.raw_stamp_ns(data))
        except C.MessageError as exc:
            self.event('bad_input', f'/clock: {exc}; skipped')

    def lag_steps(self, k: int) -> int:
        """How many steps the plant's clock is ahead of step k (0 in lockstep)."""
        return 0 if self.clock_step is None else max(0, self.clock_step - k)

    def subscribe_estimates(self, name: str):
        events = None
        if self.realtime:
            events = SubscriptionEventCallbacks(
                deadline=lambda info, n=name: self.follow(
                    self.selector.deadline_missed(n, self.decode_estimate)),
                liveliness=lambda info, n=name: self.follow(
                    self.selector.liveliness(n, info.alive_count > 0, self.decode_estimate)))
        self.subscription(T.estimate_topic(name), lambda data, n=name: self.on_estimate(n, data),
                          raw=True, acting=True, event_callbacks=events)

    def on_membership(self, change: dict):
        if change['action'] == M.ADD and self.selector.add(change['name']):
            self.subscribe_estimates(change['name'])

    def on_joined(self, change: dict):
        if change['action'] == M.LEFT:
            self.follow(self.selector.leave(change['name'], self.decode_estimate))

    def on_estimate(self, name: str, data: bytes):
        try:
            stamp = C.raw_stamp_ns(data)
        except C.MessageError as exc:
            self.event('bad_input', f'estimate of {name}: {exc}; skipped')
            return
        verdict = self.selector.offer(name, self.step_of(stamp), stamp, data)
        if isinstance(verdict, Event):
            self.report(verdict)
        elif verdict:
            self.run()

    def decode_estimate(self, name: str, stamp: int, data: bytes):
        """The selector's decode: None (after a `bad_input` event) if unusable."""
        return self.decode(W.decode_odometry, data, stamp, f'estimate of {name}')

    def check_handled(self, values: dict) -> str | None:
        return self.selector.refusal(values['feedback'])

    def apply_handled(self, values: dict) -> None:
        self.selector.request(values['feedback'], self.lag_steps(self.selector.next_step))

    def live_step(self) -> int:
        return self.selector.next_step

    def live_change(self, changes: dict) -> None:
        self.core.reconfigure(changes)

    def on_watchdog(self):
        self.follow(self.selector.check(self.decode_estimate))

    # -- decisions ---------------------------------------------------------------------------
    def report(self, event: Event):
        if event.feedback is not None:
            self.pub_feedback.publish(String(data=event.feedback))
        detail = event.detail
        if event.kind == 'fallback' and self.clock_step is not None:
            # realtime: when it happened, in steps of the plant's clock (as heard here)
            detail += f"; the plant's clock at step {self.clock_step}"
        self.event(event.kind, detail, event.stamp)

    def follow(self, event: Event | None):
        """A fallback (or none): report it and compute on."""
        if event is not None:
            self.report(event)
            self.run()

    def run(self):
        """Every step the selector can decide now."""
        while (decision := self.selector.decide(self.decode_estimate)) is not None:
            if isinstance(decision, Event):
                self.report(decision)
                continue
            k, stamp = decision.step, decision.stamp
            self._last_stamp_ns = stamp
            # (realtime: over the skipped steps too; None: the configured step, lockstep)
            dt = (decision.skipped + 1) / self.rate_hz if decision.skipped else None
            out = self.core.step(k / self.rate_hz, decision.estimate, dt)
            self.fault_step(k)
            if self.faults.nan:
                self.pub_rotor_cmd.publish(WN.rotors(stamp))
                self.pub_control.publish(WN.control(stamp))
            else:
                self.pub_rotor_cmd.publish(W.encode_rotors(
                    out.rotor_cmd, rotor_thrusts(out.rotor_cmd, self.core.model), stamp))
                self.pub_control.publish(W.encode_control(out.U, stamp))
            self.pub_reference.publish(W.encode_odometry(out.reference, stamp))
            if self.clock_step is not None:
                self.max_lag_steps = max(self.max_lag_steps, self.lag_steps(k))
            if self.health_due(k):
                values = {'step': k, 'U1': float(out.U[0])}
                if self.realtime:          # (lag: 0 until the first /clock is heard)
                    values.update(lag_steps=self.lag_steps(k), max_lag_steps=self.max_lag_steps,
                                  stale_steps=self.selector.stale_steps,
                                  deadline_misses=sum(self.selector.deadline_misses.values()))
                    values.update({f'deadline_misses.{n}': c
                                   for n, c in self.selector.deadline_misses.items()})
                self.health(stamp, values)


def main(argv=None):
    node_main('quadsitl sliding mode controller node',
              lambda config, args: ControllerNode(config), argv)


if __name__ == '__main__':
    main()
