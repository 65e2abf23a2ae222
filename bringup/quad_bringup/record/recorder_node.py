"""The recorder node: every topic of the docs/protocol.md "Topics" table into a rosbag2 MCAP bag, losslessly.

Raw (serialized) subscriptions: messages go to the bag without being deserialized; the
log time of each message is its header stamp (sim time), so a bag is the same run after
run. The recorder takes part in the lockstep barrier: it publishes on
/quad/sync/recorder_progress the last step k for which it holds every per-step topic, and
the plant never runs more than `run.recorder_window_steps` ahead of it.
It finishes the bag and exits once the plant's /quad/sync/end has been received and every
per-step topic has reached the last step (or, for a topic whose publisher died, after
`run.timeout_s` without new messages); SIGINT/SIGTERM also finish the bag.
The progress rule (a silent topic stops holding it back; a first delivery is start-up) is
quad_bringup.record.progress.RecordingProgress; this node feeds it and publishes.
Observers started in flight (quad_msgs_py.membership): the recorder adds the topic to the
bag on the launcher's `add`, before the observer exists, counts it from its join step k0 and
stops counting it when it has left.
Live view (`--foxglove HOST:PORT`, docs/live-view.md): every message the bag gets is also
logged, as the same bytes with the same stamp, on a Foxglove WebSocket server
(quad_bringup.record.live_view); it is off the lockstep barrier and never changes the bag.
"""
from __future__ import annotations

import time

from rclpy.serialization import serialize_message
from std_msgs.msg import Int64, String

from quad_msgs_py import convert as C
from quad_msgs_py import diagnostics as D
from quad_msgs_py import sync as M
from quad_msgs_py import topics as T
from quad_msgs_py.qos import offered_qos_yaml, qos_for
from quad_msgs_py.quadnode import QuadNode, load_run_config, node_main

from ..runinfo import quad_run_record
from .bag import BagWriter
from .live_view import LiveView, parse_address
from .progress import RecordingProgress

PROGRESS_EVERY_STEPS = 10


#: The longest a chunk stays open, in sim time. Small chunks make small bursts: closing one
#: (a copy, its CRC, the write) holds the recorder's thread, and with it every node of its
#: process when composed; chunks of 0.5 s (about 530 KB of the default graph) held realtime
#: commands late at every close, chunks of 0.1 s (about 110 KB) do not (issue 22).
MAX_CHUNK_S = 0.1


#: The bag writer flushes every MAX_CHUNK_S of sim time. A recorder killed when the plant is
#: at sim time t then leaves every message up to t - lag - MAX_CHUNK_S, lag the recorder's
#: at most recorder_window_steps behind the plant: up to t - 1 s while that lag is at most
#: 0.9 s (the default, 100 steps at 200 Hz, is 0.5 s).
FLUSH_INTERVAL_NS = int(round(MAX_CHUNK_S * 1e9))


class RecorderNode(QuadNode):
    def __init__(self, config: dict, bag_dir: str, run_metadata: dict,
                 foxglove: str | None = None):
        super().__init__('recorder', config)
        self.writer = BagWriter(bag_dir, flush_interval_ns=FLUSH_INTERVAL_NS)
        self.writer.add_metadata('quad_run', quad_run_record(run_metadata))
        self.live = self.start_live_view(foxglove) if foxglove else None
        self.timeout_s = float(config['run']['timeout_s'])
        # Stamps beyond the flight's last step (or negative) cannot be a step of this run.
        run = config['run']
        self.last_stamp_ns = C.stamp_ns(int(round(float(run['duration_s']) * self.rate_hz)),
                                        self.rate_hz)
        self.steps = RecordingProgress([t for t, _ in T.per_step_topics(self.observer_names)],
                                       run['timeout_s'], run['startup_timeout_s'],
                                       time.monotonic())
        self.recorded: set[str] = set()
        for topic, type_name in T.recorded_topics(self.observer_names):
            self.record(topic, type_name)
        self.pub_progress = self.publisher(T.SYNC_PROGRESS, Int64)
        self.create_subscription(String, T.SYNC_END, self.on_end, qos_for(T.SYNC_END))
        self.listen_sync(on_membership=self.on_membership, on_joined=self.on_joined)
        self.progress = -1
        self.published_progress = -1
        self.end_info = None
        self.last_message_wall = time.monotonic()
        self.latest_stamp = 0
        self.closed = False
        self.pending_feedback: list[tuple[bytes, float]] = []   # /quad/feedback, held
        self.feedback_changes: list[tuple[str, int]] = []       # (event detail, t_ns) heard
        self.create_timer(0.1, self.on_timer)
        self.start_handshake()

    def record(self, topic: str, type_name: str):
        if topic not in self.recorded:
            self.recorded.add(topic)
            self.writer.add_topic(topic, type_name,
                                  offered_qos_yaml(qos_for(topic, self.realtime_qos)))
            if self.live is not None:
                self.live.add_topic(topic, type_name)
            self.subscription(topic, lambda data, t=topic: self.on_message(t, data), raw=True)

    def on_membership(self, change: dict):
        if change['action'] == M.ADD and not self.closed:
            topic = T.estimate_topic(change['name'])
            self.record(topic, T.type_of(topic))

    def start_live_view(self, address: str) -> LiveView | None:
        """The live view on HOST:PORT, or None (a warning) if it cannot start: a viewer
        never stops the flight."""
        warn = self.get_logger().warning
        try:
            view = LiveView(*parse_address(address), warn=warn)
        except Exception as exc:  # noqa: BLE001 - bad address, port taken, SDK missing
            warn(f'live view on {address} not started ({type(exc).__name__}: {exc}); '
                 'recording without it')
            return None
        self.get_logger().info(f'live view: {view.url} (Foxglove WebSocket)')
        return view

    def write(self, topic: str, data: bytes, stamp: int):
        """Into the bag at `stamp` and, the same bytes at the same stamp, to the live view."""
        self.writer.write(topic, data, stamp, stamp)
        if self.live is not None:
            self.live.forward(topic, data, stamp)

    def on_joined(self, change: dict):
        topic = T.estimate_topic(change['name'])
        if change['action'] == M.JOINED:
            self.steps.joined(topic, change['step'], time.monotonic())
        else:
            self.steps.left(topic)
        self.update_progress()

    def on_message(self, topic: str, data: bytes):
        now = self.last_message_wall = time.monotonic()
        if topic == T.FEEDBACK:
            if self.steps.step_of(T.CONTROL) >= 0:
                # std_msgs/String has no stamp: a change is logged at t_k, the step it took
                # effect, which the controller's switch or fallback event names; it is held
                # until that event is heard (another topic: it may come first or later)
                self.pending_feedback.append((data, now))
                return self.match_feedback()
            stamp = 0                             # the first announcement
        elif topic == T.DIAGNOSTICS:
            changes = _changes(data)
            if changes:
                self.feedback_changes = (self.feedback_changes + [
                    (e['detail'], e['t_ns']) for e in changes])[-64:]
                self.match_feedback()
        if topic != T.FEEDBACK:
            try:
                stamp = C.raw_stamp_ns(data)
            except C.MessageError as exc:
                self.event('bad_input', f'{topic}: unreadable stamp ({exc}); recorded at the '
                           'latest sim time')
                stamp = self.latest_stamp
            else:
                if not 0 <= stamp <= self.last_stamp_ns:
                    self.event('bad_input', f'{topic}: stamp {stamp} ns outside the flight '
                               f'[0, {self.last_stamp_ns}] ns; recorded at the latest sim time')
                    stamp = self.latest_stamp
        if stamp > self.latest_stamp:
            self.latest_stamp = stamp
        self.write(topic, data, stamp)
        if self.steps.counts(topic):
            k = self.step_of(stamp)
            spoke_again, advanced = self.steps.heard(topic, k, now)
            if spoke_again:
                self.get_logger().info(f'{topic} speaks again: progress waits for it')
            if advanced and (k > self.progress + PROGRESS_EVERY_STEPS - 1 or self.end_info):
                self.update_progress()

    def match_feedback(self, give_up_s: float | None = None):
        """Log each held /quad/feedback at the step of the controller's event naming it (or,
        held longer than `give_up_s`, at the step after the latest command recorded)."""
        while self.pending_feedback:
            data, since = self.pending_feedback[0]
            name = _feedback_name(data)
            match = next((i for i, (detail, _) in enumerate(self.feedback_changes)
                          if f'-> {name} at step ' in detail), None)
            if match is not None:
                stamp = self.feedback_changes.pop(match)[1]
            elif give_up_s is not None and time.monotonic() - since > give_up_s:
                stamp = C.stamp_ns(self.steps.step_of(T.CONTROL) + 1, self.rate_hz)
            else:
                return
            self.pending_feedback.pop(0)
            self.write(T.FEEDBACK, data, stamp)

    def check_silent(self):
        for topic, limit, k in self.steps.check_silent(time.monotonic()):
            self.event('timeout', f'recorder: {topic} silent for {limit} s at '
                       f'step {k}; progress no longer waits for it')

    def event(self, kind: str, detail: str, stamp_ns: int | None = None):
        """The recorder has no /diagnostics publisher (graph plan): its own events go into
        the bag's /diagnostics directly (so into score.json), at the latest sim time."""
        stamp = self.latest_stamp if stamp_ns is None else stamp_ns
        super().event(kind, detail, stamp)
        if not self.closed:
            array = D.diagnostic_array(stamp, [D.event_status(self.get_name(), kind, stamp,
                                                              detail)])
            self.write(T.DIAGNOSTICS, serialize_message(array), stamp)

    def update_progress(self):
        self.progress = self.steps.progress()
        if self.progress > self.published_progress:
            self.published_progress = self.progress
            self.fault_step(self.progress)
            self.pub_progress.publish(Int64(data=self.progress))
        self.maybe_finish()

    def on_end(self, msg):
        try:
            self.end_info = M.parse_end(msg.data)
        except C.MessageError as exc:
            self.event('bad_input', f'{T.SYNC_END}: {exc}; ignored')
            return
        self.update_progress()

    def on_timer(self):
        if self.closed:
            return
        self.check_silent()
        self.match_feedback(give_up_s=self.timeout_s)
        self.update_progress()
        if self.end_info and time.monotonic() - self.last_message_wall > self.timeout_s:
            lagging = self.steps.lagging(self.end_info.get('last_step', -1))
            if lagging:
                self.event('timeout', f'recorder: topics stopped before the last step: {lagging}')
            self.finish()

    def maybe_finish(self):
        if self.end_info and self.progress >= int(self.end_info.get('last_step', -1)):
            self.finish()

    def finish(self):
        if not self.closed:
            self.match_feedback(give_up_s=-1.0)
            self.closed = True
            try:
                self.writer.close()
            finally:
                if self.live is not None:
                    self.live.close()
            self.finished = True

    def on_shutdown(self):
        self.finish()


def _feedback_name(data: bytes) -> str:
    from rclpy.serialization import deserialize_message
    try:
        return deserialize_message(data, String).data
    except Exception:  # noqa: BLE001 - a malformed message matches no event
        return ''


def _changes(data: bytes) -> list[dict]:
    """The controller's switch and fallback events in a serialized DiagnosticArray. Only a
    message that holds the word of one is decoded (a 1 Hz health never does: decoding each
    was the recorder's share of the health burst, docs/protocol.md "Realtime")."""
    if b'switch' not in data and b'fallback' not in data:
        return []
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.serialization import deserialize_message
    try:
        statuses = deserialize_message(data, DiagnosticArray).status
    except Exception:  # noqa: BLE001 - bad input is the writer's business; recorded as is
        return []
    return [e for e in map(D.parse_event, statuses)
            if e is not None and e['node'] == 'controller' and e['kind'] in ('switch', 'fallback')]


def _arguments(parser):
    parser.add_argument('--out', required=True, help='bag directory to create')
    parser.add_argument('--metadata', required=True, help='JSON stored in the bag as quad_run')
    parser.add_argument('--foxglove', metavar='HOST:PORT',
                        help='also serve the recorded messages on a Foxglove WebSocket server '
                             '(docs/live-view.md)')


def main(argv=None):
    node_main('quadsitl recorder node',
              lambda config, args: RecorderNode(config, args.out, load_run_config(args.metadata),
                                                args.foxglove),
              argv, _arguments)


if __name__ == '__main__':
    main()
