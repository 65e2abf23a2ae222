"""Which observer feeds the controller (docs/protocol.md "Switching", "Fallback"): a plain
Python class, no ROS, driven by the controller node (quad_smc.node) and the in-process engine
(quad_bringup.engine.inprocess).

- offer() each estimate as it arrives (held by stamp, opaque: serialized or decoded);
- decide() until it returns None: each decision is an Event to report (a `switch` or
  `fallback` names the new feedback, to announce first) or a Compute of step k with the
  feedback observer's estimate; decode(name, stamp, payload) turns a held payload into the
  estimate, None if bad (the caller reports why);
- request() for `quad switch`: a known observer that is publishing (an estimate within
  `fallback_timeout_s`); the switch takes effect at the next step boundary;
- check() on a timer: the feedback has not delivered step k `fallback_timeout_s` after
  another observer did: fall back;
- add() and leave() for observers started or stopped in flight.

Fallback takes the first observer of the fallback order (then any other) that has step k.
The clock is injected (`clock()` in seconds, time.monotonic by default); `stamp_of(k)` is the
stamp of step k (the key estimates are held by).

Realtime (`realtime=True`, docs/protocol.md "Realtime"): nothing waits, so
- decide() computes the feedback's newest estimate at or after the awaited step and skips the
  steps before it (Compute.skipped; counted in `stale_steps`);
- failure is detected in steps by the middleware: deadline_missed() (the estimate topic's
  QoS deadline) and liveliness() (its lease) are fed from the controller's subscription
  events. The feedback missing its deadline falls back at once to the first healthy
  candidate in the order (publishing: live, not itself missing its deadline), provided some
  healthy candidate is at least two steps newer than the feedback's latest: when every
  observer is silent, e.g. the plant or this node stalled, nobody is to blame and nothing
  changes; the deadline fires again one period later. The first `deadline_grace_steps` are
  start-up (the graph's first seconds jitter more), when only liveliness falls back. The
  feedback losing liveliness falls back to the first healthy candidate under the same blame
  rule, checked again at each step until it is ahead or the lease is regained: a starved
  process can lose its lease while its estimates are current (seen on a busy CI machine at
  step 11). Either way decide() then computes the new feedback's newest estimate when it is
  in; a non-finite one falls back again.
"""
from __future__ import annotations

import math
import time
from typing import NamedTuple

import numpy as np

from quad_msgs_py.matching import StampMatcher

__all__ = ['Compute', 'Event', 'FeedbackSelector']


class Event(NamedTuple):
    kind: str
    detail: str
    stamp: int | None = None        # the stamp it carries (None: the reporter's latest)
    feedback: str | None = None     # a switch or fallback: the new feedback observer


class Compute(NamedTuple):
    """Compute step k from this estimate of the feedback observer (realtime: `skipped`
    steps before it were stale and are not computed)."""
    step: int
    stamp: int
    estimate: object
    skipped: int = 0


def _as_is(name, stamp, payload):
    return payload


class FeedbackSelector:
    def __init__(self, feedback: str, observers, fallback_order, fallback_timeout_s: float,
                 stamp_of=lambda k: k, capacity: int = 256, clock=time.monotonic,
                 realtime: bool = False, deadline_grace_steps: int = 0):
        """realtime: the realtime policy (module docstring); deadline_grace_steps: the steps of
        start-up during which a missed deadline does not fall back (liveliness still does)."""
        self.feedback = feedback
        self.realtime = bool(realtime)
        self.deadline_grace_steps = int(deadline_grace_steps)
        self.observers = list(observers)               # the candidates: heard, not left
        self.order = [n for n in fallback_order if n in self.observers]
        self.fallback_timeout_s = float(fallback_timeout_s)
        self.stamp_of = stamp_of
        self.clock = clock
        self.estimates = StampMatcher(capacity=capacity)
        self.latest_step = {name: -1 for name in self.observers}
        self.latest_wall: dict[str, float] = {}        # clock time of each latest estimate
        self.next_step = 0
        self.feedback_since = 0                        # the step the feedback took over
        self.requested = None                          # (name, step awaited, lag in steps)
        self.waiting_since = None                      # another observer delivered next_step
        # realtime: who is missing its deadline now (until its next estimate), who lost
        # liveliness (until regained); the feedback lost with no candidate yet; steps skipped
        self.missed: set[str] = set()
        self.not_alive: set[str] = set()
        self.feedback_lost: str | None = None
        self.stale_steps = 0
        self.deadline_misses: dict[str, int] = {}

    # -- inputs --------------------------------------------------------------------------
    def add(self, name: str) -> bool:
        """An observer is being started: heard from now on. False if heard already."""
        if name in self.latest_step:
            return False
        self.latest_step[name] = -1
        if name not in self.observers:
            self.observers.append(name)
        return True

    def leave(self, name: str, decode=_as_is) -> Event | None:
        """An observer left the graph: no longer a candidate; if it fed, fall back."""
        if name not in self.observers:
            return None
        self.observers.remove(name)
        self.estimates.remove_key(name)
        return self._fall_back(f'{name} left the graph', decode) if name == self.feedback \
            else None

    def offer(self, name: str, k: int, stamp: int, payload) -> bool | Event:
        """An estimate of step k arrived: True if held (then decide()), False if not needed,
        an Event (to report) if refused. A late estimate (of a step already computed) is not
        needed, but its observer is publishing: it counts for the switch and fallback checks
        (latest_step, latest_wall), whichever node's callback came first in the executor."""
        if k < self.next_step:
            if name in self.observers and k > self.latest_step[name]:
                self.latest_step[name] = k
                self.latest_wall[name] = self.clock()
            # a second estimate for a step computed with it (an older step of an observer
            # switched to later was simply not needed)
            if name == self.feedback and k >= self.feedback_since:
                return Event('duplicate', f'estimate of {name} for step {k} after step '
                             f'{self.next_step - 1} was computed; ignored', stamp)
            return False
        if name not in self.observers:
            return False                               # left the graph
        if k >= self.next_step + self.estimates.capacity:
            return Event('bad_input', f'estimate of {name} for step {k}, {k - self.next_step} '
                         f'steps ahead of the controller; ignored')
        now = self.clock()
        self.latest_step[name] = max(self.latest_step[name], k)
        self.latest_wall[name] = now
        self.missed.discard(name)
        if not self.estimates.put(name, stamp, payload):
            return Event('duplicate', f'second estimate of {name} stamped {stamp} ns ignored',
                         stamp)
        if (k == self.next_step or (self.realtime and k > self.next_step)) \
                and self.waiting_since is None:
            self.waiting_since = now
        return True

    def request(self, name, lag_steps: int = 0) -> str | None:
        """`quad switch name` (lag_steps: how far the plant's clock is ahead, realtime): None
        if accepted (it takes effect at the next step boundary), else the refusal."""
        refusal = self.refusal(name)
        if refusal is None:
            self.requested = (name, self.next_step, lag_steps)
        return refusal

    def refusal(self, name) -> str | None:
        """Why request(name) would be refused now, None if it would be accepted."""
        if not isinstance(name, str) or name not in self.observers:
            return f'unknown observer {name!r}: the observers of this run are {self.observers}'
        # Publishing: an estimate arrived within the last fallback_timeout_s, the time after
        # which a silent feedback observer is given up anyway.
        silent_s = self.clock() - self.latest_wall.get(name, float('-inf'))
        if silent_s > self.fallback_timeout_s:
            heard = (f'its latest estimate, for step {self.latest_step[name]}, came '
                     f'{silent_s:.1f} s ago' if self.latest_step[name] >= 0
                     else 'no estimate from it yet')
            return f'{name} is not publishing ({heard}; the controller is at step {self.next_step})'
        return None

    # -- decisions -----------------------------------------------------------------------
    def decide(self, decode=_as_is) -> Event | Compute | None:
        """The next decision for step next_step; None: wait for more estimates (or check())."""
        k = self.next_step
        stamp = self.stamp_of(k)
        if self.requested is not None:
            (name, awaited, lag), self.requested = self.requested, None
            if name != self.feedback:
                lagging = f', {lag} steps behind the plant\'s clock' if lag else ''
                return self._change(name, 'switch',
                                    f'requested while step {awaited} was awaited{lagging}')
        skipped = 0
        if self.realtime:
            if self.feedback_lost is not None:
                # the feedback lost liveliness: fall back once a healthy candidate is ahead
                event = self._fall_back(self.feedback_lost, decode,
                                        ahead_of=self.latest_step[self.feedback] + 1)
                if event is not None:
                    return event
            newest = self._newest(self.feedback)
            if newest is None:
                return None
            skipped = newest - k
            k, stamp = newest, self.stamp_of(newest)
        elif not self.estimates.has(self.feedback, stamp):
            return None
        x_hat = self._estimate(self.feedback, stamp, decode)
        if x_hat is None:
            return self._fall_back(f'{self.feedback} published a bad estimate for step {k}',
                                   decode)
        self.stale_steps += skipped
        self.next_step = k + 1
        after = self.stamp_of(k + 1)
        self.estimates.discard_before(after)
        self.waiting_since = (self.clock() if any(self.estimates.has(n, after)
                                                  for n in self.observers) else None)
        return Compute(k, stamp, x_hat, skipped)

    # -- realtime: the middleware's verdicts -------------------------------------------------
    def deadline_missed(self, name: str, decode=_as_is) -> Event | None:
        """The estimate topic of `name` missed its QoS deadline: a `fallback` Event (then
        decide()) if it feeds and a healthy candidate is ahead of it, else None."""
        if name not in self.observers:
            return None
        self.missed.add(name)
        self.deadline_misses[name] = self.deadline_misses.get(name, 0) + 1
        if name != self.feedback or self.latest_step.get(name, -1) < self.deadline_grace_steps:
            return None                # (start-up: not a failure)
        return self._fall_back(f'{name} missed its deadline after its estimate for step '
                               f'{self.latest_step[name]}', decode,
                               ahead_of=self.latest_step[name] + 1)

    def liveliness(self, name: str, alive: bool, decode=_as_is) -> Event | None:
        """The writer of `name`'s estimates lost (alive=False) or regained liveliness."""
        if name not in self.observers:
            return None
        if alive:
            self.not_alive.discard(name)
            if name == self.feedback:
                self.feedback_lost = None
            return None
        self.not_alive.add(name)
        if name != self.feedback:
            return None
        why = f'{name} lost liveliness after its estimate for step {self.latest_step[name]}'
        event = self._fall_back(why, decode, ahead_of=self.latest_step[name] + 1)
        if event is None:
            self.feedback_lost = why      # decide() checks again at each step
        return event

    def _newest(self, name: str) -> int | None:
        """The newest step held for `name` if not computed yet (realtime acts on it), or None."""
        k = self.latest_step.get(name, -1)
        return k if k >= self.next_step and self.estimates.has(name, self.stamp_of(k)) else None

    def check(self, decode=_as_is) -> Event | None:
        """The lateness fallback: a `fallback` Event (then decide()), or None."""
        if self.waiting_since is None:
            return None
        now = self.clock()
        if now - self.waiting_since <= self.fallback_timeout_s:
            return None
        self.waiting_since = now
        return self._fall_back(f'{self.feedback} delivered no estimate for step {self.next_step} '
                               f'within {self.fallback_timeout_s} s of another observer', decode)

    def _estimate(self, name: str, stamp: int, decode):
        """The estimate of `name` for `stamp`; None if absent or bad (a bad one is dropped)."""
        payload = self.estimates.get(name, stamp)
        if payload is None:
            return None
        x_hat = decode(name, stamp, payload)
        # finite: a finite sum proves it (NaN and inf propagate); else check each value
        if x_hat is None or not (math.isfinite(sum(np.ravel(x_hat).tolist()))
                                 or bool(np.all(np.isfinite(x_hat)))):
            self.estimates.pop(name, stamp)
            return None
        return x_hat

    def _change(self, name: str, kind: str, why: str) -> Event:
        old, self.feedback = self.feedback, name
        self.feedback_since = self.next_step
        self.feedback_lost = None
        return Event(kind, f'{old} -> {name} at step {self.next_step}: {why}',
                     self.stamp_of(self.next_step), feedback=name)

    def _fall_back(self, why: str, decode, ahead_of: int = -1) -> Event | None:
        """Switch to the first observer (fallback order first) that has the current step;
        None if nobody has it yet (the next estimate that arrives is checked again).
        Realtime: the first healthy one (heard, live, meeting its deadline), provided some
        healthy one delivered a step after `ahead_of`; None if none did."""
        others = list(dict.fromkeys(n for n in self.order + self.observers
                                    if n != self.feedback and n in self.observers))
        if not self.realtime:
            for name in others:
                if self._estimate(name, self.stamp_of(self.next_step), decode) is not None:
                    return self._change(name, 'fallback', why)
            return None
        # Healthy: publishing (heard, not missing its deadline, live). The feedback is to
        # blame only if a healthy candidate is ahead of it; the choice then follows the order,
        # whether or not the candidate's next estimate is in yet (a candidate a step behind
        # the others at that instant, e.g. in the hiccup a killed process causes, is as good:
        # decide() computes its newest estimate when it comes, and a bad one falls back on).
        healthy = [name for name in others if name not in self.missed
                   and name not in self.not_alive and self.latest_step.get(name, -1) >= 0]
        if not any(self.latest_step[name] > ahead_of for name in healthy):
            return None
        return self._change(healthy[0], 'fallback', why)
