"""User-defined observer classes for tests (importable as `observer_fixtures:CLASS`)."""
from __future__ import annotations

import time

import numpy as np

from quad_observers.base import Observer


class FlakyObserver(Observer):
    """Holds the measurement; reports a custom event at step 3 and returns NaN at step 5."""

    def _reset(self, y0, u0):
        self.k = 0

    def _step(self, y, u_prev, dt):
        self.k += 1
        x = np.zeros(12)
        x[0::2] = y
        if self.k == 3:
            self.report('hello', 'a user event')
        if self.k == 5:
            x[0] = np.nan
        return x


def held_measurement(y) -> np.ndarray:
    x = np.zeros(12)
    x[0::2] = y
    return x


class Pacer(Observer):
    """Holds the measurement and keeps the lockstep graph at most `pace` times real time
    (its config key, default 2): a test that must act on a running flight from another
    process (a CLI that takes seconds to start) then has the wall time to, on any machine."""

    def __init__(self, config, dt):
        super().__init__(config, dt)
        self.pace = float(config.get('pace', 2.0))

    def _reset(self, y0, u0):
        self.k = 0
        self.wall0 = time.monotonic()

    def _step(self, y, u_prev, dt):
        self.k += 1
        lag = self.wall0 + self.k * dt / self.pace - time.monotonic()
        if lag > 0:
            time.sleep(lag)
        return held_measurement(y)


SLOW_S = 3.0        # longer than run.timeout_s (2 s): start-up, never a lockstep timeout


class SlowConstructor(Observer):
    """Holds the measurement; its constructor takes SLOW_S (a heavy import, a model load)."""

    def __init__(self, config, dt):
        super().__init__(config, dt)
        time.sleep(SLOW_S)

    def _reset(self, y0, u0):
        pass

    def _step(self, y, u_prev, dt):
        return held_measurement(y)


class SlowFirstUpdate(SlowConstructor):
    """Holds the measurement; its first update takes SLOW_S (lazy initialisation)."""

    def __init__(self, config, dt):
        Observer.__init__(self, config, dt)
        self.first = True

    def _step(self, y, u_prev, dt):
        if self.first:
            self.first = False
            time.sleep(SLOW_S)
        return held_measurement(y)
