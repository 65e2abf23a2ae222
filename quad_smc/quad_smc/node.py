"""The controller node: u_k from the `feedback` observer's estimate stamped t_k.

Publishes /quad/control (U1..U4 = mix of the clipped rotor speeds), /quad/rotor_cmd and
/quad/reference, all stamped t_k; /quad/feedback (transient local) names the observer in use.
Core: quad_smc.controller.SlidingModeController.

It hears every observer's estimates (raw: only the feedback observer's are deserialized), so
the feedback can change while it flies; observers started later are heard from the
launcher's `add` on (quad_msgs_py.membership).
- `quad switch NAME` sets the ROS parameter `feedback`; the request is validated (a known
  observer that is publishing) and takes effect at the next step boundary, integrators
  untouched; a `switch` event and /quad/feedback record it.
- Fallback: when the feedback observer publishes a non-finite estimate, or has not
  delivered step k `controller.fallback_timeout_s` (wall) after another observer did, the
  controller switches to the first observer of `controller.fallback_order` (then any other)
  that has step k: a `fallback` event with the reason, /quad/feedback.
- Realtime: the plant steps on the wall clock and the controller runs behind it (the
  pipeline plant -> observers -> controller takes time, more on a busy machine). The
  controller hears /clock and reports, in its 1 Hz health, `lag_steps` (the plant's latest
  step minus the step it just computed) and `max_lag_steps` over the flight; a `switch`
  event names the step awaited when the request arrived and that lag.
"""
from __future__ import annotations

import time

from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.serialization import deserialize_message
from std_msgs.msg import String

from quad_msgs_py import convert as C
from quad_msgs_py import sync as M
from quad_msgs_py import topics as T
from quad_msgs_py.matching import StampMatcher
from quad_msgs_py.quadnode import QuadNode, node_main
from quad_plant.mixing import rotor_thrusts

from .controller import SlidingModeController, controller_model


def _estimate_state(data: bytes):
    """Paper-order state of a serialized estimate (Odometry); MessageError if unusable."""
    try:
        msg = deserialize_message(data, Odometry)
    except Exception as exc:  # noqa: BLE001 - whatever the CDR layer raises, it is bad input
        raise C.MessageError(f'undecodable estimate: {exc}') from None
    return C.odometry_to_state(msg)


class ControllerNode(QuadNode):
    def __init__(self, config: dict):
        super().__init__('controller', config)
        ctrl = config['controller']
        self.core = SlidingModeController(ctrl, controller_model(config), 1.0 / self.rate_hz)
        self.feedback = ctrl['feedback']
        self.fallback_order = [n for n in ctrl['fallback_order'] if n in self.observer_names]
        self.fallback_timeout_s = float(ctrl['fallback_timeout_s'])
        self.pub_control = self.publisher(T.CONTROL)
        self.pub_rotor_cmd = self.publisher(T.ROTOR_CMD)
        self.pub_reference = self.publisher(T.REFERENCE)
        self.pub_feedback = self.publisher(T.FEEDBACK)
        self.estimates = StampMatcher(capacity=256)      # serialized estimates by stamp
        self.latest_step = {}
        self.latest_wall = {}               # wall time of each observer's latest estimate
        for name in list(self.observer_names):
            self.hear_observer(name)
        self.listen_sync(on_membership=self.on_membership, on_joined=self.on_joined)
        self.next_step = 0
        self.feedback_since = 0              # the step the current feedback took over
        self.requested = None
        self.waiting_since = None        # wall time another observer delivered next_step
        self.declare_parameter('feedback', self.feedback)
        self.add_on_set_parameters_callback(self.on_set_parameters)
        self.create_timer(0.05, self.on_watchdog)
        self.clock_step = None                  # realtime: the plant's latest step heard
        self.max_lag_steps = 0
        self.realtime = config['run']['mode'] == 'realtime'
        if self.realtime:
            self.subscription(T.CLOCK, self.on_clock, raw=True)
        self.start_handshake()
        self.pub_feedback.publish(String(data=self.feedback))

    # -- inputs ------------------------------------------------------------------------------
    def on_clock(self, data: bytes):
        try:
            self.clock_step = self.step_of(C.raw_stamp_ns(data))
        except C.MessageError as exc:
            self.event('bad_input', f'/clock: {exc}; skipped')

    def lag_steps(self, k: int) -> int:
        """How many steps the plant's clock is ahead of step k (0 in lockstep)."""
        return 0 if self.clock_step is None else max(0, self.clock_step - k)

    def hear_observer(self, name: str):
        if name not in self.latest_step:
            self.latest_step[name] = -1
            if name not in self.observer_names:
                self.observer_names.append(name)
            self.subscription(T.estimate_topic(name),
                              lambda data, n=name: self.on_estimate(n, data), raw=True)

    def on_membership(self, change: dict):
        if change['action'] == M.ADD:
            self.hear_observer(change['name'])

    def on_joined(self, change: dict):
        name = change['name']
        if change['action'] == M.LEFT and name in self.observer_names:
            self.observer_names.remove(name)          # no longer a fallback candidate
            self.estimates.remove_key(name)
            if name == self.feedback:
                self.fall_back(f'{name} left the graph')

    def on_estimate(self, name: str, data: bytes):
        try:
            stamp = C.raw_stamp_ns(data)
        except C.MessageError as exc:
            self.event('bad_input', f'estimate of {name}: {exc}; skipped')
            return
        k = self.step_of(stamp)
        if k < self.next_step:
            # a second estimate for a step computed with it (an older step of an observer
            # switched to later was simply not needed)
            if name == self.feedback and k >= self.feedback_since:
                self.event('duplicate', f'estimate of {name} for step {k} after step '
                           f'{self.next_step - 1} was computed; ignored', stamp)
            return
        if name not in self.observer_names:
            return                                  # left the graph
        if k >= self.next_step + self.estimates.capacity:
            self.event('bad_input', f'estimate of {name} for step {k}, {k - self.next_step} '
                       f'steps ahead of the controller; ignored')
            return
        self.latest_step[name] = max(self.latest_step[name], k)
        self.latest_wall[name] = time.monotonic()
        if self.put_first(self.estimates, name, stamp, data, f'estimate of {name}'):
            if k == self.next_step and self.waiting_since is None:
                self.waiting_since = time.monotonic()
            self.try_compute()

    def estimate(self, name: str, stamp: int):
        """The decoded estimate of `name` for `stamp`; None if absent or bad (a bad one is
        reported and dropped; the caller falls back if it was the feedback's)."""
        data = self.estimates.get(name, stamp)
        if data is None:
            return None
        x_hat = self.decode(_estimate_state, data, stamp, f'estimate of {name}')
        if x_hat is None:
            self.estimates.pop(name, stamp)
        return x_hat

    def on_set_parameters(self, params):
        for param in params:
            if param.name != 'feedback':
                continue
            name = param.value
            if not isinstance(name, str) or name not in self.observer_names:
                return SetParametersResult(
                    successful=False, reason=f'unknown observer {name!r}: the observers of '
                                             f'this run are {self.observer_names}')
            # Publishing: an estimate arrived within the last fallback_timeout_s (wall), the
            # time after which a silent feedback observer is given up anyway.
            silent_s = time.monotonic() - self.latest_wall.get(name, float('-inf'))
            if silent_s > self.fallback_timeout_s:
                heard = (f'its latest estimate, for step {self.latest_step[name]}, came '
                         f'{silent_s:.1f} s ago' if self.latest_step[name] >= 0
                         else 'no estimate from it yet')
                return SetParametersResult(
                    successful=False, reason=f'{name} is not publishing ({heard}; the '
                                             f'controller is at step {self.next_step})')
            self.requested = (name, self.next_step, self.lag_steps(self.next_step))
        return SetParametersResult(successful=True)

    # -- stepping ----------------------------------------------------------------------------
    def try_compute(self):
        while True:
            k = self.next_step
            stamp = C.stamp_ns(k, self.rate_hz)
            if self.requested is not None and self.requested[0] != self.feedback:
                name, awaited, lag = self.requested
                lagging = f', {lag} steps behind the plant\'s clock' if lag else ''
                self.change_feedback(name, 'switch',
                                     f'requested while step {awaited} was awaited{lagging}')
            self.requested = None
            if not self.estimates.has(self.feedback, stamp):
                return
            x_hat = self.estimate(self.feedback, stamp)
            if x_hat is None:
                self.fall_back(f'{self.feedback} published a bad estimate for step {k}')
                return
            self._last_stamp_ns = stamp
            out = self.core.step(k / self.rate_hz, x_hat)
            self.pub_rotor_cmd.publish(C.rotors_to_joint_state(
                out.rotor_cmd, rotor_thrusts(out.rotor_cmd, self.core.model), stamp))
            self.pub_control.publish(C.control_to_wrench(out.U, stamp))
            self.pub_reference.publish(C.state_to_odometry(out.reference, stamp))
            self.next_step = k + 1
            if self.clock_step is not None:
                self.max_lag_steps = max(self.max_lag_steps, self.lag_steps(k))
            self.estimates.discard_before(C.stamp_ns(k + 1, self.rate_hz))
            self.waiting_since = (time.monotonic() if any(
                self.estimates.has(n, C.stamp_ns(k + 1, self.rate_hz))
                for n in self.observer_names) else None)
            if k % int(round(self.rate_hz)) == 0:
                values = {'step': k, 'U1': float(out.U[0])}
                if self.realtime:          # (0 until the first /clock is heard)
                    values.update(lag_steps=self.lag_steps(k), max_lag_steps=self.max_lag_steps)
                self.health(stamp, values)

    def change_feedback(self, name: str, kind: str, why: str):
        old, self.feedback = self.feedback, name
        self.feedback_since = self.next_step
        self.pub_feedback.publish(String(data=name))
        self.event(kind, f'{old} -> {name} at step {self.next_step}: {why}',
                   C.stamp_ns(self.next_step, self.rate_hz))

    def fall_back(self, why: str):
        """Switch to the first observer (fallback order first) that has the current step."""
        stamp = C.stamp_ns(self.next_step, self.rate_hz)
        others = [n for n in self.fallback_order + self.observer_names
                  if n != self.feedback and n in self.observer_names]
        for name in dict.fromkeys(others):
            if self.estimate(name, stamp) is not None:
                self.change_feedback(name, 'fallback', why)
                self.try_compute()
                return
        # Nobody has this step yet: the next estimate that arrives is checked again.

    def on_watchdog(self):
        if self.waiting_since is None:
            return
        if time.monotonic() - self.waiting_since > self.fallback_timeout_s:
            self.waiting_since = time.monotonic()
            self.fall_back(f'{self.feedback} delivered no estimate for step {self.next_step} '
                           f'within {self.fallback_timeout_s} s of another observer')


def main(argv=None):
    node_main('quadsitl sliding mode controller node',
              lambda config, args: ControllerNode(config), argv)


if __name__ == '__main__':
    main()
