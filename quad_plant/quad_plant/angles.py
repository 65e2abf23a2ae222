"""The numeric angle wrap of the observers, the controller, scoring and plots (no ROS here).

`wrap_angle_error(e)` wraps an angle error to [-pi, pi] as atan2(sin e, cos e): a Python
or numpy scalar through `math`, a numpy array elementwise through numpy (the two paths are
kept apart because math.atan2 and np.arctan2 may differ in the last bit, and every caller
has always used the one for its type). NaN passes through; the result carries the rounding
of sin, cos and atan2 (inside (-pi, pi) it can differ from the input in the last bit, and
-pi stays -pi).

The message contract's `quad_msgs_py.convert.wrap_angle` is a different function on
purpose: an exact reduction to the canonical (-pi, pi] (pi and -pi both give pi, an angle
inside is returned bit for bit) that rejects non-finite input; the cores' numbers were
made with this one, so they keep it.
"""
from __future__ import annotations

import math

import numpy as np

from quad_msgs_py.jit import kernel

__all__ = ['wrap_angle_error', 'wrap_angle_value']


@kernel
def wrap_angle_value(e):
    """wrap_angle_error of one float, for the kernels (the same math: libm's atan2, sin, cos)."""
    return math.atan2(math.sin(e), math.cos(e))


def wrap_angle_error(e):
    """atan2(sin e, cos e): e (float, numpy scalar or numpy array) wrapped to [-pi, pi]."""
    if isinstance(e, np.ndarray):
        return np.arctan2(np.sin(e), np.cos(e))
    return math.atan2(math.sin(e), math.cos(e))


def warm_kernels() -> None:
    """Compile (or load) this module's kernel."""
    wrap_angle_value(0.5)
