"""The observer interface (SPEC.md): a plain Python class, no ROS needed.

    class MyObserver(Observer):
        def __init__(self, config: dict, dt: float): ...
        def reset(self, y0, u0): ...                   # first measurement (6,), control U1..U4
        def step(self, y, u_prev, dt) -> np.ndarray:   # paper-order estimate (12,)
        def diagnostics(self) -> dict[str, float]:     # optional

`config` is the observer's own configuration section plus `vehicle` (the nominal model's
parameters, `vehicle_params(config['vehicle'])`) and `rate_hz`.
"""
from __future__ import annotations

import numpy as np


class ObserverInputError(ValueError):
    """A measurement or control of the wrong shape or with non-finite values."""


def check_vector(name: str, value, size: int) -> np.ndarray:
    array = np.asarray(value, dtype=float)
    if array.shape != (size,):
        raise ObserverInputError(f'{name} must have shape ({size},), got {array.shape}')
    if not np.all(np.isfinite(array)):
        raise ObserverInputError(f'{name} must be finite, got {array.tolist()}')
    return array


class Observer:
    """Base class with the input checks; subclasses implement _reset and _step."""

    #: True for the diagnostic truth oracle, which is fed the true state instead of y.
    uses_truth = False

    def __init__(self, config: dict, dt: float):
        self.config = config
        self.dt = float(dt)

    def reset(self, y0, u0) -> None:
        self._reset(check_vector('y0', y0, 6), check_vector('u0', u0, 4))

    def step(self, y, u_prev, dt) -> np.ndarray:
        estimate = self._step(check_vector('y', y, 6), check_vector('u_prev', u_prev, 4), float(dt))
        return np.asarray(estimate, dtype=float)

    def diagnostics(self) -> dict:
        return {}

    def _reset(self, y0: np.ndarray, u0: np.ndarray) -> None:  # pragma: no cover - interface
        raise NotImplementedError

    def _step(self, y: np.ndarray, u_prev: np.ndarray, dt: float) -> np.ndarray:  # pragma: no cover
        raise NotImplementedError
