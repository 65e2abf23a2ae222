"""Which node's callback holds a container's thread (docs/protocol.md "Process layout").

In a container every node's callbacks run on one executor thread, so one slow or hung
callback delays every node of the process. The container installs a CallbackWatch before it
creates its nodes; QuadNode then wraps each subscription and timer callback so the watch
knows which one runs (node, callback, since when). A thread of the watch reports a callback
that has held the thread for longer than `report_after_s`, once, as a `BLOCKED {json}` line
on stderr (the process log, which the launcher reads when its hang watchdog fires), and
`UNBLOCKED {json}` when it returns. No rclpy here.
"""
from __future__ import annotations

import json
import sys
import threading
import time

#: The watch of this process, set by the container (None: one node per process, no watch).
ACTIVE: 'CallbackWatch | None' = None
BLOCKED, UNBLOCKED = 'BLOCKED', 'UNBLOCKED'


class CallbackWatch:
    def __init__(self, report_after_s: float = 1.0, poll_s: float = 0.1, stream=None,
                 repeat_s: float = 5.0):
        """A callback holding the thread beyond report_after_s is reported, then again every
        repeat_s while it holds it (with the time held so far)."""
        self.report_after_s = float(report_after_s)
        self.repeat_s = float(repeat_s)
        self._last_report = 0.0
        self.poll_s = float(poll_s)
        self.stream = stream if stream is not None else sys.stderr
        # what runs now, set by the executor thread around each callback (QuadNode._guarded:
        # since, then node and callback; node None again when it returns)
        self.node = self.callback = None
        self.since = 0.0
        self._reported = None             # (node, callback, since) reported as blocked
        self._stop = threading.Event()
        self._thread = None

    # -- the watch thread ------------------------------------------------------------------
    def start(self) -> 'CallbackWatch':
        self._thread = threading.Thread(target=self._run, name='callback-watch', daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)

    def check(self, now: float | None = None) -> None:
        """One look: report a callback blocking beyond report_after_s, and its return."""
        now = time.monotonic() if now is None else now
        node, callback, since = self.node, self.callback, self.since
        current = (node, callback, since) if node is not None else None
        if self._reported is not None and current != self._reported:
            r_node, r_callback, r_since = self._reported
            self._emit(UNBLOCKED, r_node, r_callback, now - r_since)
            self._reported = None
        if current is None or now - since <= self.report_after_s:
            return
        if self._reported is None or now - self._last_report >= self.repeat_s:
            self._emit(BLOCKED, node, callback, now - since)
            self._reported, self._last_report = current, now

    def _emit(self, what: str, node: str, callback: str, held_s: float | None):
        record = {'node': node, 'callback': callback}
        if held_s is not None:
            record['held_s'] = round(held_s, 3)
        try:
            self.stream.write(f'{what} {json.dumps(record)}\n')
            self.stream.flush()
        except (OSError, ValueError):
            pass

    def _run(self):
        while not self._stop.wait(self.poll_s):
            self.check()


def last_blocked(log_text: str, now_blocked_only: bool = True) -> dict | None:
    """The last BLOCKED record of a container's log ({node, callback, held_s}); with
    now_blocked_only, None if an UNBLOCKED line of the same callback followed it."""
    last = None
    for line in log_text.splitlines():
        what, _, rest = line.partition(' ')
        if what in (BLOCKED, UNBLOCKED):
            try:
                record = json.loads(rest)
            except ValueError:
                continue
            if what == BLOCKED:
                last = record
            elif now_blocked_only and last is not None \
                    and (record.get('node'), record.get('callback')) == \
                    (last.get('node'), last.get('callback')):
                last = None
    return last
