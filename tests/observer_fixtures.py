"""User-defined observer classes for tests (importable as `observer_fixtures:CLASS`)."""
from __future__ import annotations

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
