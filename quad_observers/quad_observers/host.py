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
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .base import ObserverInputError, drained_events

__all__ = ['HostStep', 'ObserverHost']


class HostStep(NamedTuple):
    """What one step k of the core gave."""
    k: int
    estimate: np.ndarray | None     # to publish (None: nothing to publish)
    events: list                    # the core's events: (kind, detail), detail without 'step k: '
    guard: list = []                # the host's: ('nan', detail) or ('bad_input', detail)

    @property
    def done(self) -> bool:
        """The step was consumed (the next one is k + 1); not after a bad input."""
        return all(kind != 'bad_input' for kind, _ in self.guard)

    def reports(self) -> list[tuple[str, str]]:
        """Every event of this step as (kind, detail) for /diagnostics, in order."""
        return [(kind, f'step {self.k}: {detail}') for kind, detail in self.events] + self.guard


class ObserverHost:
    def __init__(self, core, hover, dt: float, event_kinds=()):
        """hover: u_{-1} (U1..U4); event_kinds: the kinds /diagnostics knows
        (quad_msgs_py.diagnostics.EVENT_KINDS)."""
        self.core = core
        self.hover = np.array(hover, dtype=float)
        self.dt = float(dt)
        self.event_kinds = frozenset(event_kinds)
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

    def step(self, k: int, y, u_prev) -> HostStep:
        """Step the core with y_k and u_{k-1} (reset first at its first step)."""
        try:
            if self.steps == 0:
                self.core.start_step = k
                self.core.reset(np.array(y, dtype=float), np.array(u_prev, dtype=float))
            estimate = self.core.step(np.array(y, dtype=float), np.array(u_prev, dtype=float),
                                      self.dt)
        except ObserverInputError as exc:
            return HostStep(k, None, [], [('bad_input', f'step {k}: {exc}')])
        return self._checked(k, estimate)

    def truth(self, k: int, state) -> HostStep:
        """The truth oracle's step k from the true state x_k."""
        try:
            estimate = self.core.estimate_from_truth(np.array(state, dtype=float))
        except ObserverInputError as exc:
            return HostStep(k, None, [], [('bad_input', f'step {k}: {exc}')])
        return self._checked(k, estimate)

    def _checked(self, k: int, estimate) -> HostStep:
        events = [(kind, detail) if kind in self.event_kinds else ('observer', f'{kind}: {detail}')
                  for kind, detail in drained_events(self.core)]
        estimate = np.asarray(estimate, dtype=float)
        if estimate.shape != (12,) or not np.all(np.isfinite(estimate)):
            return HostStep(k, None, events, [('nan', (
                f'step {k}: the observer returned a non-finite or mis-sized estimate '
                f'{estimate.tolist()}; not published'))])
        self.steps += 1
        return HostStep(k, estimate, events)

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
