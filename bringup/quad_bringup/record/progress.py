"""The recorder's progress rule, ROS-free (docs/protocol.md "Lockstep", "Watchdogs").

The recorder's progress is the last step k for which it holds every per-step topic; the
plant's barrier (quad_plant.barrier) never runs more than `run.recorder_window_steps` ahead
of it. A per-step topic silent for `timeout_s` (wall) while another advanced past it (its
publisher died or stalls) stops holding the progress back, and counts again as soon as it
speaks. Silence counts from when the topic fell behind: a topic that waited with the others
(before step 0, or while the plant waited for a third node) is not silent. Until a topic's
first message (at step 0, or from an observer's join step) the limit is
`startup_timeout_s`: a first delivery is start-up. Every call takes the wall time `now`
(the caller's clock), so the rule is testable without a clock of its own.
"""
from __future__ import annotations


class RecordingProgress:
    def __init__(self, topics, timeout_s: float, startup_timeout_s: float, now: float):
        self.timeout_s = float(timeout_s)
        self.startup_timeout_s = float(startup_timeout_s)
        self.last_step = {t: -1 for t in topics}              # per-step topic -> last step held
        self.last_heard = dict.fromkeys(self.last_step, now)  # wall time of its latest message
        self.behind_since: dict[str, float] = {}   # wall time a topic was first seen behind
        self.last_check = now
        self.silent: set[str] = set()              # topics the progress no longer waits for
        self.first_pending = set(self.last_step)   # topics not heard from yet

    def counts(self, topic: str) -> bool:
        """Whether `topic` is a per-step topic the progress is made of."""
        return topic in self.last_step

    def step_of(self, topic: str) -> int:
        return self.last_step.get(topic, -1)

    def heard(self, topic: str, k: int, now: float) -> tuple[bool, bool]:
        """A message of per-step topic `topic` for step k. Returns (spoke_again: it had been
        given up as silent, advanced: k is a new step for it)."""
        self.last_heard[topic] = now
        spoke_again = topic in self.silent
        self.silent.discard(topic)
        if k <= self.last_step[topic]:
            return spoke_again, False
        self.last_step[topic] = k
        self.first_pending.discard(topic)
        return spoke_again, True

    def joined(self, topic: str, k0: int, now: float):
        """An observer joined at step k0: complete up to k0 - 1, it owes nothing earlier."""
        self.last_step[topic] = max(self.last_step.get(topic, -1), k0 - 1)
        self.last_heard[topic] = now
        if self.last_step[topic] < k0:
            self.first_pending.add(topic)

    def left(self, topic: str):
        self.last_step.pop(topic, None)
        self.silent.discard(topic)
        self.first_pending.discard(topic)

    def check_silent(self, now: float) -> list[tuple[str, float, int]]:
        """Topics newly given up as silent: (topic, the limit in s, its last step)."""
        if now - self.last_check > self.timeout_s / 2:
            # the recorder itself did not run (stopped, starved of CPU): what it did not
            # hear meanwhile is not the publishers' silence
            self.behind_since = dict.fromkeys(self.behind_since, now)
        self.last_check = now
        ahead = max(self.last_step.values(), default=-1)
        newly = []
        for topic, k in self.last_step.items():
            if k >= ahead:
                self.behind_since.pop(topic, None)
                continue
            behind = self.behind_since.setdefault(topic, now)
            limit = self.startup_timeout_s if topic in self.first_pending else self.timeout_s
            if topic not in self.silent and now - max(behind, self.last_heard[topic]) > limit:
                self.silent.add(topic)
                newly.append((topic, limit, k))
        return newly

    def progress(self) -> int:
        """The last step every counted topic holds (silent topics left out)."""
        counted = [k for t, k in self.last_step.items() if t not in self.silent]
        return min(counted, default=max(self.last_step.values(), default=-1))

    def lagging(self, last_step: int) -> list[str]:
        """Topics that have not reached the flight's last step."""
        return [t for t, k in self.last_step.items() if k < last_step]
