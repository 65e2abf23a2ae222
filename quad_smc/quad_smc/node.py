"""The controller node: u_k from the `feedback` observer's estimate stamped t_k.

Publishes /quad/control (U1..U4 = mix of the clipped rotor speeds), /quad/rotor_cmd and
/quad/reference, all stamped t_k; /quad/feedback (transient local) names the observer in use.
Core: quad_smc.controller.SlidingModeController.
"""
from __future__ import annotations

import argparse

from std_msgs.msg import String

from quad_msgs_py import convert as C
from quad_msgs_py import topics as T
from quad_msgs_py.quadnode import QuadNode, load_run_config, spin
from quad_plant.mixing import rotor_thrusts

from .controller import SlidingModeController, controller_model


class ControllerNode(QuadNode):
    def __init__(self, config: dict):
        super().__init__('controller', config)
        self.core = SlidingModeController(config['controller'], controller_model(config),
                                          1.0 / self.rate_hz)
        self.feedback = config['controller']['feedback']
        self.pub_control = self.publisher(T.CONTROL)
        self.pub_rotor_cmd = self.publisher(T.ROTOR_CMD)
        self.pub_reference = self.publisher(T.REFERENCE)
        self.pub_feedback = self.publisher(T.FEEDBACK)
        self.subscription(T.estimate_topic(self.feedback), self.on_estimate)
        self.next_step = 0
        self.last_estimate = None
        self.start_handshake()
        self.pub_feedback.publish(String(data=self.feedback))

    def on_estimate(self, msg):
        stamp = C.header_ns(msg)
        k = self.step_of(stamp)
        if k < self.next_step:
            self.event('duplicate', f'estimate of {self.feedback} for step {k} after step '
                       f'{self.next_step - 1} was computed; ignored', stamp)
            return
        try:
            x_hat = C.odometry_to_state(msg)
        except C.MessageError as exc:
            if self.last_estimate is None:
                self.event('bad_input', f'estimate of {self.feedback} at step {k}: {exc}; no '
                           'good estimate yet, skipped', stamp)
                return
            self.event('bad_input', f'estimate of {self.feedback} at step {k}: {exc}; using the '
                       'last good estimate', stamp)
            x_hat = self.last_estimate
        self.last_estimate = x_hat
        self._last_stamp_ns = stamp
        out = self.core.step(k / self.rate_hz, x_hat)
        self.pub_rotor_cmd.publish(C.rotors_to_joint_state(
            out.rotor_cmd, rotor_thrusts(out.rotor_cmd, self.core.model), stamp))
        self.pub_control.publish(C.control_to_wrench(out.U, stamp))
        self.pub_reference.publish(C.state_to_odometry(out.reference, stamp))
        self.next_step = k + 1
        if k % int(round(self.rate_hz)) == 0:
            self.health(stamp, {'step': k, 'U1': float(out.U[0])})


def main(argv=None):
    parser = argparse.ArgumentParser(description='quadsitl sliding mode controller node')
    parser.add_argument('--config', required=True, help='resolved run configuration (JSON)')
    args, ros_args = parser.parse_known_args(argv)
    config = load_run_config(args.config)
    spin(lambda: ControllerNode(config), ros_args)


if __name__ == '__main__':
    main()
