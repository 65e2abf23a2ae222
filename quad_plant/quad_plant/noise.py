"""Held Gaussian measurement noise (ROS-free, numpy only).

The paper (Akhtar et al. 2024, Section IV) adds noise of variance 0.01, seed 1, sample time
0.1 s to the six measured outputs with Simulink's *Random Number* block: a Gaussian value
drawn once per block sample time and held in between.  Here the block's epochs sit on
integer simulation ticks: a fresh value is drawn at every step k with
k % hold_steps == 0 and held for hold_steps steps (20 steps of 5 ms for 0.1 s at 200 Hz).
A rate that does not divide the hold time is rejected by ``hold_steps_for`` rather than
rounded silently.

Held noise is coloured at the simulation rate: consecutive samples within an epoch are
identical, so an estimator that treats each step's noise as independent with variance
``variance`` is about hold_steps times overconfident (see paper-decisions.md).

MATLAB's generator cannot be matched bit for bit; values come from the numpy Generator the
caller passes (one independent stream per noise source, e.g. ``default_rng(seed)``).
"""
from __future__ import annotations

import math
import operator

import numpy as np

#: Relative tolerance within which hold_s * rate_hz must be an integer.
HOLD_RATE_RELATIVE_TOLERANCE = 1e-9


def hold_steps_for(hold_s: float, rate_hz: float) -> int:
    """Number of simulation steps in one hold period: hold_s * rate_hz, which must be an integer.

    Raises ValueError if either argument is not finite and > 0, or if hold_s * rate_hz is
    not within 1e-9 (relative) of an integer >= 1 (e.g. 0.1 s at 200 Hz -> 20 is accepted,
    0.1 s at 333 Hz -> 33.3 is rejected).
    """
    hold_s = float(hold_s)
    rate_hz = float(rate_hz)
    if not (math.isfinite(hold_s) and hold_s > 0):
        raise ValueError(f'hold time must be finite and > 0 s, got {hold_s!r}')
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f'rate must be finite and > 0 Hz, got {rate_hz!r}')
    steps = hold_s * rate_hz
    nearest = round(steps)
    if nearest < 1 or abs(steps - nearest) > HOLD_RATE_RELATIVE_TOLERANCE * steps:
        raise ValueError(
            f'noise hold time {hold_s} s is not a whole number of steps at {rate_hz} Hz '
            f'({hold_s} s x {rate_hz} Hz = {steps:.12g} steps); choose a rate for which '
            f'hold_s * rate_hz is an integer >= 1 (e.g. {hold_s} s at '
            f'{1.0 / hold_s:.12g} Hz x N)')
    return int(nearest)


class HeldGaussianNoise:
    """Zero-mean Gaussian noise per channel, redrawn every ``hold_steps`` steps and held.

    The value for step k belongs to epoch e = k // hold_steps and is the (e+1)-th draw of
    ``rng.standard_normal(n)`` scaled by sqrt(variance); it therefore depends only on the
    rng's seed and k.  ``sample`` must be called with k = 0, 1, 2, ... in non-decreasing
    order; repeating the current k (or any k of the current epoch not before the last one)
    returns the held value again, while going backwards or jumping over a whole epoch
    raises ValueError, because either would break the k -> value mapping.
    """

    def __init__(self, variance, hold_steps: int, rng: np.random.Generator) -> None:
        variance = np.array(variance, dtype=float)
        if variance.ndim != 1 or variance.size == 0:
            raise ValueError(f'variance must be a non-empty 1-D array (one per channel), '
                             f'got shape {variance.shape}')
        if not np.all(np.isfinite(variance)) or np.any(variance < 0):
            raise ValueError(f'variance must be finite and >= 0 per channel, got {variance!r}')
        if isinstance(hold_steps, bool):
            raise ValueError('hold_steps must be an integer >= 1, got a bool')
        try:
            hold_steps = operator.index(hold_steps)
        except TypeError:
            raise ValueError(f'hold_steps must be an integer >= 1, got {hold_steps!r} '
                             '(use hold_steps_for(hold_s, rate_hz))') from None
        if hold_steps < 1:
            raise ValueError(f'hold_steps must be >= 1, got {hold_steps}')
        if not isinstance(rng, np.random.Generator):
            raise TypeError('rng must be a numpy.random.Generator (e.g. numpy.random.default_rng'
                            f'(seed)), got {type(rng).__name__}')
        self._variance = variance
        self._std = np.sqrt(variance)
        self._hold_steps = hold_steps
        self._rng = rng
        self._epoch = -1          # epoch of the held value; -1: nothing drawn yet
        self._last_k = -1
        self._value = np.zeros_like(variance)
        self._values = tuple(self._value.tolist())

    @property
    def variance(self) -> np.ndarray:
        """Per-channel variance of the held values."""
        return self._variance.copy()

    @property
    def hold_steps(self) -> int:
        """Steps per hold epoch."""
        return self._hold_steps

    @property
    def channels(self) -> int:
        """Number of channels n."""
        return self._variance.size

    def is_epoch_start(self, k: int) -> bool:
        """True when step k draws a new value (k % hold_steps == 0)."""
        return operator.index(k) % self._hold_steps == 0

    def sample(self, k: int) -> np.ndarray:
        """The noise value (n,) of step k (a copy; the held value for k's epoch)."""
        self._advance(k)
        return self._value.copy()

    def sample_values(self, k: int) -> tuple:
        """As `sample`, as a tuple of Python floats (the same numbers; no array is made)."""
        self._advance(k)
        return self._values

    def _advance(self, k: int) -> None:
        """Check k against the calling protocol; draw the value of a new epoch."""
        if isinstance(k, bool):
            raise ValueError('k must be an integer step index, got a bool')
        try:
            k = operator.index(k)
        except TypeError:
            raise ValueError(f'k must be an integer step index, got {k!r}') from None
        if k < 0:
            raise ValueError(f'k must be >= 0, got {k}')
        if k < self._last_k:
            raise ValueError(f'step index went backwards: k = {k} after k = {self._last_k}; '
                             'sample() must be called with k = 0, 1, 2, ...')
        epoch = k // self._hold_steps
        if epoch == self._epoch + 1:
            self._value = self._std * self._rng.standard_normal(self._variance.size)
            self._values = tuple(self._value.tolist())
            self._epoch = epoch
        elif epoch != self._epoch:
            raise ValueError(
                f'k = {k} (epoch {epoch}) skips hold epoch(s) {self._epoch + 1}..{epoch - 1} '
                f'after k = {self._last_k}; sample() must be called with k = 0, 1, 2, ... '
                f'(hold_steps = {self._hold_steps})')
        self._last_k = k

    def __repr__(self) -> str:
        return (f'HeldGaussianNoise(variance={self._variance.tolist()}, '
                f'hold_steps={self._hold_steps})')
