"""The controller node: u_k from the `feedback` observer's estimate stamped t_k.

Publishes /quad/control (U1..U4 = mix of the clipped rotor speeds), /quad/rotor_cmd and
/quad/reference, all stamped t_k; /quad/feedback (transient local) names the observer in use.
Core: quad_smc.controller.SlidingModeController.

It hears every observer's estimates, so the feedback can change while it flies:
- `quad switch NAME` sets the ROS parameter `feedback`; the request is validated (a known
  observer that is publishing) and takes effect at the next step boundary, integrators
  untouched; a `switch` event and /quad/feedback record it.
- Fallback: when the feedback observer publishes a non-finite estimate, or has not
  delivered step k `controller.fallback_timeout_s` (wall) after another observer did, the
  controller switches to the first observer of `controller.fallback_order` (then any other)
  that has step k: a `fallback` event with the reason, /quad/feedback.
"""
from __future__ import annotations

import time

from rcl_interfaces.msg import SetParametersResult
from std_msgs.msg import String

from quad_msgs_py import convert as C
from quad_msgs_py import topics as T
from quad_msgs_py.matching import StampMatcher
from quad_msgs_py.quadnode import QuadNode, node_main
from quad_plant.mixing import rotor_thrusts

from .controller import SlidingModeController, controller_model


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
        self.estimates = StampMatcher(capacity=256)
        self.latest_step = {name: -1 for name in self.observer_names}
        for name in self.observer_names:
            self.subscription(T.estimate_topic(name),
                              lambda msg, n=name: self.on_estimate(n, msg))
        self.next_step = 0
        self.requested = None
        self.waiting_since = None        # wall time another observer delivered next_step
        self.declare_parameter('feedback', self.feedback)
        self.add_on_set_parameters_callback(self.on_set_parameters)
        self.create_timer(0.05, self.on_watchdog)
        self.start_handshake()
        self.pub_feedback.publish(String(data=self.feedback))

    # -- inputs ------------------------------------------------------------------------------
    def on_estimate(self, name: str, msg):
        stamp = C.header_ns(msg)
        k = self.step_of(stamp)
        if k < self.next_step:
            if name == self.feedback:
                self.event('duplicate', f'estimate of {name} for step {k} after step '
                           f'{self.next_step - 1} was computed; ignored', stamp)
            return
        x_hat = self.decode(C.odometry_to_state, msg, stamp, f'estimate of {name}')
        if x_hat is None:
            if name == self.feedback:
                self.fall_back(f'{name} published a bad estimate for step {k}')
            return
        self.latest_step[name] = max(self.latest_step[name], k)
        if self.put_first(self.estimates, name, stamp, x_hat, f'estimate of {name}'):
            if k == self.next_step and self.waiting_since is None:
                self.waiting_since = time.monotonic()
            self.try_compute()

    def on_set_parameters(self, params):
        for param in params:
            if param.name != 'feedback':
                continue
            name = param.value
            if not isinstance(name, str) or name not in self.observer_names:
                return SetParametersResult(
                    successful=False, reason=f'unknown observer {name!r}: the observers of '
                                             f'this run are {self.observer_names}')
            # Publishing: an estimate within the last 0.1 s of steps (each observer's
            # messages reach the controller on their own; a few steps of lag are normal).
            if self.latest_step[name] < self.next_step - max(5, int(self.rate_hz * 0.1)):
                return SetParametersResult(
                    successful=False, reason=f'{name} is not publishing (its latest '
                                             f'estimate is for step {self.latest_step[name]}, '
                                             f'the controller is at step {self.next_step})')
            self.requested = name
        return SetParametersResult(successful=True)

    # -- stepping ----------------------------------------------------------------------------
    def try_compute(self):
        while True:
            k = self.next_step
            stamp = C.stamp_ns(k, self.rate_hz)
            if self.requested is not None and self.requested != self.feedback:
                self.change_feedback(self.requested, 'switch', f'requested at step {k}')
            self.requested = None
            x_hat = self.estimates.get(self.feedback, stamp)
            if x_hat is None:
                return
            self._last_stamp_ns = stamp
            out = self.core.step(k / self.rate_hz, x_hat)
            self.pub_rotor_cmd.publish(C.rotors_to_joint_state(
                out.rotor_cmd, rotor_thrusts(out.rotor_cmd, self.core.model), stamp))
            self.pub_control.publish(C.control_to_wrench(out.U, stamp))
            self.pub_reference.publish(C.state_to_odometry(out.reference, stamp))
            self.next_step = k + 1
            self.estimates.discard_before(C.stamp_ns(k + 1, self.rate_hz))
            self.waiting_since = (time.monotonic() if any(
                self.estimates.has(n, C.stamp_ns(k + 1, self.rate_hz))
                for n in self.observer_names) else None)
            if k % int(round(self.rate_hz)) == 0:
                self.health(stamp, {'step': k, 'U1': float(out.U[0])})

    def change_feedback(self, name: str, kind: str, why: str):
        old, self.feedback = self.feedback, name
        self.pub_feedback.publish(String(data=name))
        self.event(kind, f'{old} -> {name} at step {self.next_step}: {why}',
                   C.stamp_ns(self.next_step, self.rate_hz))

    def fall_back(self, why: str):
        """Switch to the first observer (fallback order first) that has the current step."""
        stamp = C.stamp_ns(self.next_step, self.rate_hz)
        others = [n for n in self.fallback_order + self.observer_names if n != self.feedback]
        for name in dict.fromkeys(others):
            if self.estimates.has(name, stamp):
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
