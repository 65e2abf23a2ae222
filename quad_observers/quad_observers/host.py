"""What hosts an observer core (quad_observers.base) in the graph, as a plain Python class:
the observer node (quad_observers.node) and the in-process engine
(quad_bringup.engine.inprocess) both step their cores through it.

docs/protocol.md "One step k": at its first step k the core is reset from (y_k, u_{k-1})
(`start_step = k`) and then stepped once; u_{k-1} is the nominal hover at k = 0, and an
observer joining a running graph that has not heard u_{k-1} takes the last u it heard (hover
if none). The core gets copies of the inputs. docs/protocol.md "Faults": a non-finite or
mis-sized estimate is a `nan` event and is not published; an ObserverInputError is a
`bad_input` event and the step is not consumed. The core's own events (Observer.report) are
reported under a kind /diagnostics knows (others as 'observer'). The truth oracle
(`uses_truth`) is fed the true state instead.

Realtime (docs/protocol.md "Realtime"): a node that fell behind acts on the newest step and
skips the stale ones. `step(k, y, u_prev, gap)` then gets the steps since the core's previous
step (gap 1: none skipped, the lockstep call exactly): up to `max_gap_steps` the core takes
one step of dt * gap (its own integration over the gap) and its `start_step` is advanced by
the gap - 1 steps skipped (start_step + its steps since reset stays the graph step k);
beyond, it is reset from (y_k, u) and stepped once with dt, a `late` event. `LatestInputs`
is the realtime input rule: for a measurement of step j the newest control heard stamped at
or before t_{j-1} (hover at j = 0 or when none was heard; the plant likewise holds its last
command when the new one is late), the gap, and the count of skipped (stale) steps.
"""
from __future__ import annotations

import math
import numbers
from typing import NamedTuple

import numpy as np

from .base import ObserverInputError, drained_events

__all__ = ['HostStep', 'LatestInputs', 'ObserverHost']

#: run.realtime.max_gap_steps's default (bringup/quad_bringup/config/default.yaml).
MAX_GAP_STEPS = 20


class HostStep(NamedTuple):
    """What one step k of the core gave."""
    k: int
    estimate: np.ndarray | None     # to publish (None: nothing to publish)
    events: list                    # the core's events: (kind, detail), detail without 'step k: '
    guard: list = []                # the host's: ('late', 'nan' or 'bad_input', detail)

    @property
    def done(self) -> bool:
        """The step was consumed (the next one is k + 1); not after a bad input."""
        return all(kind != 'bad_input' for kind, _ in self.guard)

    def reports(self) -> list[tuple[str, str]]:
        """Every event of this step as (kind, detail) for /diagnostics, in order."""
        return [(kind, f'step {self.k}: {detail}') for kind, detail in self.events] + self.guard


class ObserverHost:
    def __init__(self, core, hover, dt: float, event_kinds=(), max_gap_steps: int = MAX_GAP_STEPS):
        """hover: u_{-1} (U1..U4); event_kinds: the kinds /diagnostics knows
        (quad_msgs_py.diagnostics.EVENT_KINDS); max_gap_steps: the longest gap (realtime,
        run.realtime.max_gap_steps) the core integrates over in one step; a longer one resets
        it."""
        if isinstance(max_gap_steps, bool) or not isinstance(max_gap_steps, int) \
                or max_gap_steps < 1:
            raise ValueError(f'max_gap_steps must be an integer >= 1, got {max_gap_steps!r}')
        self.core = core
        self.hover = np.array(hover, dtype=float)
        self.dt = float(dt)
        self.event_kinds = frozenset(event_kinds)
        self.max_gap_steps = max_gap_steps
        self.uses_truth = bool(getattr(core, 'uses_truth', False))
        self.steps = 0                  # estimates published

    def control_for(self, k: int, u_prev, last_u=None):
        """u_{k-1} for step k: hover at k = 0, else the u_{k-1} heard (u_prev); an observer
        that has published nothing yet (joining) takes the last u heard, or hover. None: wait
        for u_{k-1}."""
        if k == 0:
            return self.hover
        if u_prev is not None:
            return u_prev
        if self.steps == 0:
            return last_u if last_u is not None else self.hover
        return None

    def step(self, k: int, y, u_prev, gap: int = 1) -> HostStep:
        """Step the core with y_k and u_{k-1} (reset first at its first step).

        gap (realtime): steps since the core's previous step, 1 when none was skipped (the
        lockstep call: the constructor's dt). Up to max_gap_steps: one step of dt * gap,
        the core's start_step advanced by gap - 1 (undone if the step is not consumed);
        beyond: the core is reset from (y_k, u_prev) and stepped once with dt, reported as a
        `late` event. The gap of the core's first step does not matter (it is reset)."""
        if type(gap) is not int or gap != 1:
            if isinstance(gap, bool) or not isinstance(gap, numbers.Integral) or gap < 1:
                raise ValueError(f'gap must be an integer >= 1, got {gap!r}')
            gap = int(gap)
        dt = self.dt
        late = []
        skipped = 0                 # steps start_step was advanced by (undone if not consumed)
        try:
            if self.steps == 0:
                self.core.start_step = k
                self.core.reset(np.array(y, dtype=float), np.array(u_prev, dtype=float))
            elif gap > self.max_gap_steps:
                previous_start = getattr(self.core, 'start_step', None)
                self.core.start_step = k
                try:
                    self.core.reset(np.array(y, dtype=float), np.array(u_prev, dtype=float))
                except ObserverInputError:
                    self.core.start_step = previous_start      # not reset: as it was
                    raise
                late = [('late', (
                    f'step {k}: {gap - 1} steps skipped (a gap of {gap} steps, more than '
                    f'run.realtime.max_gap_steps = {self.max_gap_steps}): the core was reset '
                    f'from y_k'))]
            elif gap != 1:
                dt = self.dt * gap
                # start_step + the core's steps since its reset stays the graph step (for a
                # core that counts its steps: the EKF's noise hold phase; base.py)
                if isinstance(getattr(self.core, 'start_step', None), numbers.Integral):
                    skipped = gap - 1
                    self.core.start_step += skipped
            estimate = self.core.step(np.array(y, dtype=float), np.array(u_prev, dtype=float),
                                      dt)
        except ObserverInputError as exc:
            if skipped:
                self.core.start_step -= skipped                # not consumed: as it was
            return HostStep(k, None, [], [('bad_input', f'step {k}: {exc}')])
        return self._checked(k, estimate, late)

    def truth(self, k: int, state) -> HostStep:
        """The truth oracle's step k from the true state x_k."""
        try:
            estimate = self.core.estimate_from_truth(np.array(state, dtype=float))
        except ObserverInputError as exc:
            return HostStep(k, None, [], [('bad_input', f'step {k}: {exc}')])
        return self._checked(k, estimate)

    def _checked(self, k: int, estimate, guard=()) -> HostStep:
        """guard: the host's events of this step so far (a `late` reset)."""
        events = [(kind, detail) if kind in self.event_kinds else ('observer', f'{kind}: {detail}')
                  for kind, detail in drained_events(self.core)]
        estimate = np.asarray(estimate, dtype=float)
        # finite: a finite sum proves it (NaN and inf propagate); else check each value
        if estimate.shape != (12,) or not (math.isfinite(sum(estimate.tolist()))
                                           or bool(np.all(np.isfinite(estimate)))):
            return HostStep(k, None, events, [*guard, ('nan', (
                f'step {k}: the observer returned a non-finite or mis-sized estimate '
                f'{estimate.tolist()}; not published'))])
        self.steps += 1
        return HostStep(k, estimate, events, list(guard))

    def diagnostics(self, k: int) -> dict:
        """The health values of step k: the core's finite diagnostics (a failing
        diagnostics() is reported as `diagnostics_error`, never raised)."""
        values = {'step': k}
        try:
            values.update({key: float(v) for key, v in self.core.diagnostics().items()
                           if math.isfinite(float(v))})
        except Exception as exc:  # noqa: BLE001 - a user's diagnostics must not kill the node
            values['diagnostics_error'] = str(exc)
        return values


class LatestInputs:
    """The realtime input rule of an observer node, without ROS (docs/protocol.md "Realtime").

    Nothing waits in realtime: a measurement y_j is stepped at once with the newest control
    heard stamped at or before t_{j-1} (hover at j = 0 or when none has been heard), as the
    plant holds its last command when the new one is late. A node that fell behind acts on
    the newest step only: `gap(j)` is the number of steps since the last step taken (1: none
    skipped), and `taken(j)` counts the skipped ones in `stale_steps`. A measurement (or,
    for the truth oracle, a true state) of a step at or before the last one taken is not
    stepped (`gap` is None) and is counted in `old_inputs`.

    Controls are held by step index (the node rounds stamps to steps); at most `capacity`
    (the oldest dropped first), and none older than the one the last step used.
    """

    def __init__(self, hover, capacity: int = 256):
        if isinstance(capacity, bool) or not isinstance(capacity, int) or capacity < 1:
            raise ValueError(f'capacity must be an integer >= 1, got {capacity!r}')
        self.hover = np.array(hover, dtype=float)
        self.capacity = capacity
        self.controls: dict[int, np.ndarray] = {}    # step i -> u_i
        self.last_step: int | None = None            # the last step taken
        self.stale_steps = 0                          # steps skipped (sum of gap - 1)
        self.old_inputs = 0                           # measurements of a step <= last_step

    def put_control(self, i: int, u) -> bool:
        """u_i heard (stamped t_i); False if one of step i is held already (the first wins).
        Any order: a control older than the one the last step used can never be used again
        and is dropped."""
        if i in self.controls:
            return False
        floor = self._used()
        if floor is not None and i < floor:
            return True
        self.controls[i] = np.array(u, dtype=float)
        if len(self.controls) > self.capacity:
            del self.controls[min(self.controls)]
        return True

    def control_for(self, j: int) -> np.ndarray:
        """The control for step j: the newest u_i heard with i <= j - 1; hover at j = 0 or
        if none was heard (a copy)."""
        i = self._newest_before(j)
        return (self.hover if i is None else self.controls[i]).copy()

    def gap(self, j: int) -> int | None:
        """Steps from the last step taken to j (1 at the first step); None for a measurement
        of a step at or before the last one taken (counted in old_inputs: not stepped)."""
        if self.last_step is None:
            return 1
        if j <= self.last_step:
            self.old_inputs += 1
            return None
        return j - self.last_step

    def taken(self, j: int) -> None:
        """Step j was consumed: the steps skipped since the last one are stale; controls
        older than the one j used are forgotten."""
        if self.last_step is not None and j > self.last_step:
            self.stale_steps += j - self.last_step - 1
        if self.last_step is None or j > self.last_step:
            self.last_step = j
        used = self._newest_before(j)
        if used is not None:
            for i in [i for i in self.controls if i < used]:
                del self.controls[i]

    def _newest_before(self, j: int) -> int | None:
        if j <= 0:
            return None
        candidates = [i for i in self.controls if i <= j - 1]
        return max(candidates) if candidates else None

    def _used(self) -> int | None:
        return None if self.last_step is None else self._newest_before(self.last_step)
