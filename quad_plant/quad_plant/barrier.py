"""The lockstep barrier (docs/protocol.md "Lockstep"): who owes what before the plant leaves
step k. Plain Python, no ROS: the plant node (quad_plant.node) feeds it what arrives and
the in-process engine (quad_bringup.engine.inprocess) steps the same rules.

Stepping past k needs the controller's rotor command for step k, the estimate for step k of
every observer in the barrier, and the recorder's progress >= k - recorder_window_steps.
A participant that has not delivered `timeout_s` (wall) after step k was published is
dropped (a `timeout`); a participant's first delivery (step 0, or an observer's k0 after
joining) is start-up: it is allowed `startup_timeout_s` from the publication of the step it
first owes. Observers join at k0 and leave after step k (docs/protocol.md "Observers in
flight"). The clock is injected: `clock()` in seconds (time.monotonic by default), or an
explicit `now` for check().
"""
from __future__ import annotations

import time

from quad_msgs_py.graph import CONTROLLER, RECORDER

__all__ = ['CONTROLLER', 'RECORDER', 'LockstepBarrier']


class LockstepBarrier:
    """The participants are CONTROLLER, RECORDER and the observers (by name)."""

    def __init__(self, observers, timeout_s: float, startup_timeout_s: float,
                 recorder_window_steps: int, clock=time.monotonic):
        self.timeout_s = float(timeout_s)
        self.startup_timeout_s = float(startup_timeout_s)
        self.window = int(recorder_window_steps)
        self.clock = clock
        self.k = -1                                 # the last published step
        self.controller = True                      # in the barrier
        self.recorder = True
        self.observers = dict.fromkeys(observers)   # the observers in the barrier, in order
        self.observer_step = {name: -1 for name in observers}   # latest step delivered
        self.recorder_step = -1
        self.commands: set[int] = set()             # steps >= k the controller delivered
        # Who has delivered nothing yet: name -> (first step owed, clock time from which it
        # is owed: None until that step is published); their limit is startup_timeout_s.
        self.first_due: dict[str, tuple[int, float | None]] = {}
        self.wait_started = clock()
        self.timeouts = 0

    # -- deliveries ---------------------------------------------------------------------
    def delivered(self, who: str, step: int | None) -> bool:
        """`who` (CONTROLLER or an observer) delivered step `step`. False, and ignored, for an
        observer's step not yet published (the caller reports it). A command stamped off the
        step grid (step None) counts for no step, but it is the controller's first delivery."""
        if who == CONTROLLER:
            if step is not None:
                self.commands.add(step)
            self.first_due.pop(CONTROLLER, None)
            return True
        if step > self.k:
            return False
        if step > self.observer_step.get(who, -1):
            self.observer_step[who] = step
            self.first_due.pop(who, None)
        return True

    def recorder_progress(self, step: int) -> bool:
        """The recorder holds every step <= `step`. False, and ignored, beyond step k."""
        if step > self.k:
            return False
        if step > self.recorder_step:
            self.recorder_step = int(step)
            self.first_due.pop(RECORDER, None)
        return True

    # -- steps ----------------------------------------------------------------------------
    def start(self):
        """Step 0 comes next: every participant's first delivery is start-up."""
        self.first_due = {who: (0, None) for who in [CONTROLLER, RECORDER, *self.observers]}

    def published(self, k: int):
        """Step k was published: from now on it is owed (silence counts from here)."""
        self.k = k
        self.wait_started = now = self.clock()
        self.commands = {s for s in self.commands if s >= k}
        for who, (k_first, since) in self.first_due.items():
            if since is None and k_first <= k:
                self.first_due[who] = (k_first, now)

    def missing(self) -> list[str]:
        """The participants that have not delivered what step k needs (empty: leave k)."""
        k = self.k
        out = [CONTROLLER] if self.controller and k not in self.commands else []
        out += [n for n in self.observers if self.observer_step[n] < k]
        if self.recorder and self.recorder_step < k - self.window:
            out.append(RECORDER)
        return out

    # -- membership -----------------------------------------------------------------------
    def join(self, name: str, k0: int | None = None) -> int:
        """An observer owes estimates from k0 on (default: the next step); returns k0."""
        k0 = self.k + 1 if k0 is None else int(k0)
        self.observer_step[name] = k0 - 1
        self.observers[name] = None
        self.first_due[name] = (k0, None)
        return k0

    def leave(self, name: str) -> int:
        """An observer is no longer waited for; returns the step after which it left."""
        self.first_due.pop(name, None)
        self.observers.pop(name, None)
        return self.k

    def drop(self, who: str):
        """No longer wait for `who` (e.g. the replay player's absent controller)."""
        if who == CONTROLLER:
            self.controller = False
        elif who == RECORDER:
            self.recorder = False
        else:
            self.observers.pop(who, None)

    # -- watchdog -------------------------------------------------------------------------
    def check(self, now: float | None = None) -> list[tuple[str, str]]:
        """Drop every participant silent too long: [(who, detail of its `timeout` event)]."""
        now = self.clock() if now is None else now
        dropped = []
        for who in self.missing():
            k_first, since = self.first_due.get(who, (None, None))
            if k_first is not None:
                if since is None or now - since <= self.startup_timeout_s:
                    continue
                detail = (f'{who} delivered nothing within {self.startup_timeout_s} s of step '
                          f'{k_first}, its first (run.startup_timeout_s)')
                del self.first_due[who]
            elif now - self.wait_started > self.timeout_s:
                detail = f'{who} silent for {self.timeout_s} s at step {self.k}'
            else:
                continue
            self.timeouts += 1
            self.drop(who)
            dropped.append((who, f'{detail}; no longer waiting for it'))
        if dropped:
            self.wait_started = now
        return dropped
