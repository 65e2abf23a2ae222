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

from math import sqrt

import numpy as np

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
    operations in the same order, without numpy: the controller's hot path)."""
    s1, s2, s3, s4 = o1 * o1, o2 * o2, o3 * o3, o4 * o4
    b, d = p.b, p.d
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
    """`unmix` of U1..U4 given as Python floats, as a tuple of rotor speeds (the same
    operations in the same order; math.sqrt and np.sqrt are both the correctly rounded
    IEEE square root)."""
    quarter = U1 / (4.0 * p.b)
    yaw = U4 / (4.0 * p.d)
    two_b = 2.0 * p.b
    s1 = quarter - U3 / two_b - yaw
    s2 = quarter - U2 / two_b + yaw
    s3 = quarter + U3 / two_b - yaw
    s4 = quarter + U2 / two_b + yaw
    lo, hi = p.rotor_speed_min ** 2, p.rotor_speed_max ** 2
    return (sqrt(_clip(s1, lo, hi)), sqrt(_clip(s2, lo, hi)),
            sqrt(_clip(s3, lo, hi)), sqrt(_clip(s4, lo, hi)))


def _clip(value: float, lo: float, hi: float) -> float:
    """np.clip of one float: NaN stays NaN; max with lo, then min with hi (a tie gives the
    bound)."""
    if value != value:
        return value
    value = value if value > lo else lo
    return value if value < hi else hi
