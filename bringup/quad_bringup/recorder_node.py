"""The recorder node: every topic of the SPEC table into a rosbag2 MCAP bag, losslessly.

Raw (serialized) subscriptions: messages go to the bag without being deserialized; the
log time of each message is its header stamp (sim time), so a bag is the same run after
run. The recorder takes part in the lockstep barrier: it publishes on
/quad/sync/recorder_progress the last step k for which it holds every per-step topic, and
the plant never runs more than `run.recorder_window_steps` ahead of it.
It finishes the bag and exits once the plant's /quad/sync/end has been received and every
per-step topic has reached the last step (or, for a topic whose publisher died, after
`run.timeout_s` without new messages); SIGINT/SIGTERM also finish the bag.
"""
from __future__ import annotations

import json
import time

from std_msgs.msg import Int64, String

from quad_msgs_py import convert as C
from quad_msgs_py import topics as T
from quad_msgs_py.qos import offered_qos_yaml, qos_for
from quad_msgs_py.quadnode import QuadNode, load_run_config, node_main

from .bag import BagWriter

PROGRESS_EVERY_STEPS = 10


def flush_interval_ns(config: dict) -> int:
    """Flush often enough that a recorder killed when the plant is at sim time t leaves
    every message up to t - 1 s: the recorder runs at most recorder_window_steps behind the
    plant, so flush every (1 s - that lag), but at least every 0.1 s of sim time."""
    lag_s = config['run']['recorder_window_steps'] / config['run']['rate_hz']
    return int(round(max(0.1, 1.0 - lag_s) * 1e9))


class RecorderNode(QuadNode):
    def __init__(self, config: dict, bag_dir: str, run_metadata: dict):
        super().__init__('recorder', config)
        self.writer = BagWriter(bag_dir, flush_interval_ns=flush_interval_ns(config))
        self.writer.add_metadata('quad_run', {'config': json.dumps(run_metadata, sort_keys=True)})
        self.timeout_s = float(config['run']['timeout_s'])
        recorded = T.recorded_topics(self.observer_names)
        self.per_step = [t for t, _ in T.per_step_topics(self.observer_names)]
        self.last_step = {t: -1 for t in self.per_step}
        for topic, type_name in recorded:
            self.writer.add_topic(topic, type_name, offered_qos_yaml(qos_for(topic)))
            self.subscription(topic, lambda data, t=topic: self.on_message(t, data), raw=True)
        self.pub_progress = self.publisher(T.SYNC_PROGRESS, Int64)
        self.create_subscription(String, T.SYNC_END, self.on_end, qos_for(T.SYNC_END))
        self.progress = -1
        self.published_progress = -1
        self.end_info = None
        self.last_message_wall = time.monotonic()
        self.latest_stamp = 0
        self.closed = False
        self.create_timer(0.1, self.on_timer)
        self.start_handshake()

    def on_message(self, topic: str, data: bytes):
        self.last_message_wall = time.monotonic()
        if topic == T.FEEDBACK:          # std_msgs/String has no stamp: latest sim time
            stamp = self.latest_stamp
        else:
            try:
                stamp = C.raw_stamp_ns(data)
            except C.MessageError as exc:
                self.event('bad_input', f'{topic}: unreadable stamp ({exc}); recorded at the '
                           'latest sim time')
                stamp = self.latest_stamp
        if stamp > self.latest_stamp:
            self.latest_stamp = stamp
        self.writer.write(topic, data, stamp, stamp)
        if topic in self.last_step:
            k = self.step_of(stamp)
            if k > self.last_step[topic]:
                self.last_step[topic] = k
                if k > self.progress + PROGRESS_EVERY_STEPS - 1 or self.end_info:
                    self.update_progress()

    def update_progress(self):
        self.progress = min(self.last_step.values())
        if self.progress > self.published_progress:
            self.published_progress = self.progress
            self.pub_progress.publish(Int64(data=self.progress))
        self.maybe_finish()

    def on_end(self, msg):
        try:
            self.end_info = json.loads(msg.data)
        except (ValueError, TypeError):
            self.end_info = {'last_step': -1, 'outcome': 'aborted', 'reason': 'bad end message'}
        self.update_progress()

    def on_timer(self):
        if self.closed:
            return
        self.update_progress()
        if self.end_info and time.monotonic() - self.last_message_wall > self.timeout_s:
            lagging = [t for t, k in self.last_step.items()
                       if k < self.end_info.get('last_step', -1)]
            if lagging:
                self.event('timeout', f'recorder: topics stopped before the last step: {lagging}')
            self.finish()

    def maybe_finish(self):
        if self.end_info and self.progress >= int(self.end_info.get('last_step', -1)):
            self.finish()

    def finish(self):
        if not self.closed:
            self.closed = True
            self.writer.close()
            self.finished = True

    def on_shutdown(self):
        self.finish()


def _arguments(parser):
    parser.add_argument('--out', required=True, help='bag directory to create')
    parser.add_argument('--metadata', required=True, help='JSON stored in the bag as quad_run')


def main(argv=None):
    node_main('quadsitl recorder node',
              lambda config, args: RecorderNode(config, args.out, load_run_config(args.metadata)),
              argv, _arguments)


if __name__ == '__main__':
    main()
