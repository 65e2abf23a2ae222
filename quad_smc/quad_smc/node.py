"""The controller node: u_k from the `feedback` observer's estimate stamped t_k.

Publishes /quad/control (U1..U4 = mix of the clipped rotor speeds), /quad/rotor_cmd and
/quad/reference, all stamped t_k; /quad/feedback (transient local) names the observer in use.
Core: quad_smc.controller.SlidingModeController.
"""
from __future__ import annotations

from std_msgs.msg import String

from quad_msgs_py import convert as C
from quad_msgs_py import topics as T
from quad_msgs_py.quadnode import QuadNode, node_main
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
        x_hat = self.decode(C.odometry_to_state, msg, stamp, f'estimate of {self.feedback}',
                            self.last_estimate)
        if x_hat is None:
            return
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
    node_main('quadsitl sliding mode controller node',
              lambda config, args: ControllerNode(config), argv)


if __name__ == '__main__':
    main()
