"""Rotor mixing (Bouabdallah & Siegwart 2005) and its inverse.

Rotor numbering: rotor 1 on +x... as in the OS4 layout, with
    U1 = b (O1^2 + O2^2 + O3^2 + O4^2)          total thrust (N)
    U2 = b (O4^2 - O2^2)                         roll torque / l
    U3 = b (O3^2 - O1^2)                         pitch torque / l
    U4 = d (O2^2 + O4^2 - O1^2 - O3^2)           yaw torque
    Omega = O1 - O2 + O3 - O4                    gyroscopic rotor speed of eq. (1)
The plant applies l*U2 and l*U3 as torques (see dynamics.py), so U2, U3 here are in N.
"""
from __future__ import annotations

import math
import numpy as np

from quad_msgs_py.jit import kernel

from .dynamics import DRAG_D, ROTOR_MAX_SQ, ROTOR_MIN_SQ, THRUST_B, model_vector, warm_model
from .params import VehicleParams


def mixing_matrix(p: VehicleParams) -> np.ndarray:
    """M with U = M @ Omega^2."""
    b, d = p.b, p.d
    return np.array([[b, b, b, b],
                     [0.0, -b, 0.0, b],
                     [-b, 0.0, b, 0.0],
                     [-d, d, -d, d]])


def mix(rotor_speeds, p: VehicleParams) -> np.ndarray:
    """U1..U4 from rotor speeds (rad/s)."""
    s = np.square(np.asarray(rotor_speeds, dtype=float))
    b, d = p.b, p.d
    return np.array([b * (s[0] + s[1] + s[2] + s[3]),
                     b * (s[3] - s[1]),
                     b * (s[2] - s[0]),
                     d * (s[1] + s[3] - s[0] - s[2])])


def mix_values(o1: float, o2: float, o3: float, o4: float, p: VehicleParams) -> tuple:
    """`mix` of four rotor speeds given as Python floats, as a tuple of floats (the same
    operations in the same order, without numpy: `mix_of`)."""
    return mix_of(float(o1), float(o2), float(o3), float(o4), model_vector(p))


@kernel
def mix_of(o1, o2, o3, o4, model):
    """U1..U4 of four rotor speeds (the kernels' mix; model: dynamics.model_vector)."""
    s1, s2, s3, s4 = o1 * o1, o2 * o2, o3 * o3, o4 * o4
    b, d = model[THRUST_B], model[DRAG_D]
    return (b * (s1 + s2 + s3 + s4),
            b * (s4 - s2),
            b * (s3 - s1),
            d * (s2 + s4 - s1 - s3))


def rotor_thrusts(rotor_speeds, p: VehicleParams) -> np.ndarray:
    """Each rotor's thrust b Omega_i^2 (N)."""
    return p.b * np.square(np.asarray(rotor_speeds, dtype=float))


def gyro_speed(rotor_speeds) -> float:
    """Omega = O1 - O2 + O3 - O4 of eq. (1)."""
    o = rotor_speeds
    return float(o[0] - o[1] + o[2] - o[3])


def clip_rotor_speeds(rotor_speeds, p: VehicleParams) -> np.ndarray:
    return np.clip(np.asarray(rotor_speeds, dtype=float), p.rotor_speed_min, p.rotor_speed_max)


def unmix(U, p: VehicleParams) -> np.ndarray:
    """Rotor speeds that realise U1..U4, with Omega^2 clipped to the rotor speed limits.

    Closed-form inverse of mixing_matrix; where a rotor saturates the realised U differs
    from the request: callers publish mix(unmix(U)) so U and rotor speeds always agree.
    """
    U1, U2, U3, U4 = (float(u) for u in U)
    return np.array(unmix_values(U1, U2, U3, U4, p))


def unmix_values(U1: float, U2: float, U3: float, U4: float, p: VehicleParams) -> tuple:
    """`unmix` of U1..U4 given as Python floats, as a tuple of rotor speeds (`unmix_of`)."""
    return unmix_of(float(U1), float(U2), float(U3), float(U4), model_vector(p))


@kernel
def unmix_of(U1, U2, U3, U4, model):
    """The rotor speeds that realise U1..U4, Omega^2 clipped to the rotor speed limits (the
    kernels' unmix; math.sqrt and np.sqrt are both the correctly rounded IEEE square root)."""
    b, d = model[THRUST_B], model[DRAG_D]
    quarter = U1 / (4.0 * b)
    yaw = U4 / (4.0 * d)
    two_b = 2.0 * b
    s1 = quarter - U3 / two_b - yaw
    s2 = quarter - U2 / two_b + yaw
    s3 = quarter + U3 / two_b - yaw
    s4 = quarter + U2 / two_b + yaw
    lo, hi = model[ROTOR_MIN_SQ], model[ROTOR_MAX_SQ]
    return (math.sqrt(clip_value(s1, lo, hi)), math.sqrt(clip_value(s2, lo, hi)),
            math.sqrt(clip_value(s3, lo, hi)), math.sqrt(clip_value(s4, lo, hi)))


@kernel
def clip_value(value, lo, hi):
    """np.clip of one float: NaN stays NaN; max with lo, then min with hi (a tie gives the
    bound)."""
    if value != value:
        return value
    value = value if value > lo else lo
    return value if value < hi else hi


@kernel
def commanded_gyro_speed(U1, U2, U3, U4, model):
    """Omega = O1 - O2 + O3 - O4 of the rotor speeds that realise U1..U4, i.e.
    gyro_speed(unmix(U, p)) with the same operations in the same order (a NaN Omega^2 is
    clipped to the upper limit here, as the observers always did); model: `model_vector`."""
    b, d = model[THRUST_B], model[DRAG_D]
    quarter = U1 / (4.0 * b)
    yaw = U4 / (4.0 * d)
    roll, pitch = U2 / (2.0 * b), U3 / (2.0 * b)
    lo, hi = model[ROTOR_MIN_SQ], model[ROTOR_MAX_SQ]
    s1 = quarter - pitch - yaw
    s2 = quarter - roll + yaw
    s3 = quarter + pitch - yaw
    s4 = quarter + roll + yaw
    o1 = math.sqrt(hi if s1 > hi else (lo if s1 < lo else s1))
    o2 = math.sqrt(hi if s2 > hi else (lo if s2 < lo else s2))
    o3 = math.sqrt(hi if s3 > hi else (lo if s3 < lo else s3))
    o4 = math.sqrt(hi if s4 > hi else (lo if s4 < lo else s4))
    return o1 - o2 + o3 - o4


def warm_kernels() -> None:
    """Compile (or load) this module's kernels for the argument types the cores use."""
    model = warm_model()
    commanded_gyro_speed(1.0, 0.0, 0.0, 0.0, model)
    mix_of(1.0, 1.0, 1.0, 1.0, model)
    unmix_of(4.0, 0.0, 0.0, 0.0, model)
    clip_value(0.5, 0.0, 1.0)
