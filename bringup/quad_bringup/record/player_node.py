"""The player: `quad replay`'s stand-in for the plant and the controller.

It plays a recorded flight step by step in lockstep: at step k it republishes, byte for byte,
the source bag's plant messages (measurement, truth, wind, rotor speeds, clock) and
controller messages (rotor command, control, reference) stamped t_k, then waits, like the
plant, for every observer's estimate stamped t_k and the recorder's progress (same barrier,
same timeouts, same end report). The observers see exactly what they saw in flight: y_k and
u_{k-1} from the same bytes.
"""
from __future__ import annotations

import time

from std_msgs.msg import String

from quad_msgs_py import convert as C
from quad_msgs_py import topics as T
from quad_msgs_py.quadnode import node_main
from quad_plant.barrier import CONTROLLER
from quad_plant.node import PlantNode

from .bag import open_bag

#: Topics played from the source, in the order the graph publishes them within a step.
PLAYED = (T.MEASUREMENT, T.TRUTH, T.WIND, T.ROTOR_SPEEDS, T.CLOCK, T.ROTOR_CMD, T.CONTROL,
          T.REFERENCE)


def load_source(path, rate_hz: float) -> tuple[dict, int, str | None]:
    """{topic: {step: bytes}}, the number of steps every played topic has, the feedback name."""
    series = {topic: {} for topic in PLAYED}
    feedback = None
    for topic, _type, log_time, data in open_bag(path).messages():
        if topic in series:
            series[topic].setdefault(int(round(log_time * rate_hz / 1e9)), bytes(data))
        elif topic == T.FEEDBACK and feedback is None:
            from rclpy.serialization import deserialize_message
            feedback = deserialize_message(data, String).data
    steps = 0
    while all(steps in by_step for by_step in series.values()):
        steps += 1
    return series, steps, feedback


class PlayerNode(PlantNode):
    def __init__(self, config: dict):
        super().__init__(config, handshake=False)
        self.series, self.n_steps, source_feedback = load_source(
            config['run']['replay_source'], self.rate_hz)
        if self.n_steps == 0:
            raise ValueError(f"{config['run']['replay_source']}: no step has every played topic "
                             f'({", ".join(PLAYED)})')
        self.barrier.drop(CONTROLLER)
        self.destroy_subscription(self.rotor_cmd_subscription)   # the player plays commands
        self.created = time.monotonic()        # the start-up timeout counts from here
        self.raw_publishers = {T.MEASUREMENT: self.pub_measurement, T.TRUTH: self.pub_truth,
                               T.WIND: self.pub_wind, T.ROTOR_SPEEDS: self.pub_rotors,
                               T.CLOCK: self.pub_clock, T.ROTOR_CMD: self.publisher(T.ROTOR_CMD),
                               T.CONTROL: self.publisher(T.CONTROL),
                               T.REFERENCE: self.publisher(T.REFERENCE)}
        self.pub_feedback = self.publisher(T.FEEDBACK)
        self.pub_feedback.publish(String(data=source_feedback or ''))
        self.start_handshake()

    def advance(self):
        if self.k >= self.n_steps - 1:
            self.end('completed', '')
            return
        self.publish_step()

    def publish_step(self):
        k = self.k + 1
        self.k = k
        stamp = C.stamp_ns(k, self.rate_hz)
        self._last_stamp_ns = stamp
        for topic in PLAYED:
            self.raw_publishers[topic].publish(self.series[topic][k])
        self.barrier.published(k)
        if k % int(round(self.rate_hz)) == 0:
            self.health(stamp, {'step': k, 'timeouts': self.barrier.timeouts,
                                'waiting_for': len(self.barrier.observers)})


def main(argv=None):
    node_main('quadsitl replay player', lambda config, args: PlayerNode(config), argv)


if __name__ == '__main__':
    main()
