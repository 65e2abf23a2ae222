"""The diagnostic `truth` oracle: publishes the true state as its estimate.

It separates estimation error from control error (feed the controller with it and
compare); it is never scored as an observer. Its node is the only observer node that
subscribes to /quad/truth.
"""
from __future__ import annotations

import numpy as np

from .base import Observer, check_vector


class TruthOracle(Observer):
    uses_truth = True

    def _reset(self, y0, u0):
        pass

    def estimate_from_truth(self, state) -> np.ndarray:
        return check_vector('truth state', state, 12)

    def _step(self, y, u_prev, dt):  # pragma: no cover - the node feeds truth instead
        raise RuntimeError('the truth oracle is fed the true state, not measurements')
