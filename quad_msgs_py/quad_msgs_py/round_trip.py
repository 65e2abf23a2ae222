"""What a value is after a trip over a topic, without the bytes (issue 23, the lean path).

Each function gives, bit for bit, what the receiving node decodes from what the sending node
encoded: ``odometry(x)`` is ``wire.decode_odometry(wire.encode_odometry(x, stamp))`` (the
Euler angles through the quaternion, the rates through the body frame), and so on. They
are the arithmetic of :mod:`quad_msgs_py.convert`'s value helpers, which the codecs of
:mod:`quad_msgs_py.wire` pack and unpack (CDR carries a double exactly): for a finite float64
vector both compiled halves in one call (quad_msgs_py.rotations.odometry_round_trip,
measurement_round_trip); for anything else, or a value a decoder would refuse, the codecs'
checked path itself. So the in-process engine's lean path (`quad sweep --no-bag`, `quad
study`, `quad tune`) computes what the graph computes, with the same MessageError for a
value the encoder refuses, and no CDR.
tests/quad_msgs_py/test_round_trip.py holds them to the codecs.
"""
from __future__ import annotations

import numpy as np

from . import convert as _c
from . import rotations as R

_F8 = np.dtype(np.float64)
_isfinite = _c._isfinite

__all__ = ['odometry', 'measurement', 'rotors', 'control']


def _finite_vector(value, size: int) -> bool:
    """A writable C-contiguous float64 vector of `size` finite values: the fast path (the
    array type the kernels are compiled for); anything else takes the codecs' checked path,
    which says what is wrong."""
    return (type(value) is np.ndarray and value.shape == (size,) and value.dtype == _F8
            and value.flags.c_contiguous and value.flags.writeable
            and _isfinite(sum(value.tolist())))


def odometry(x12) -> np.ndarray:
    """The state (12,) a nav_msgs/Odometry of x12 decodes to (estimates, truth, reference)."""
    if _finite_vector(x12, 12):
        out = np.empty(12)
        if R.odometry_round_trip(x12, out, _c.GIMBAL_EPS):
            return out
    return _c._state_of_odometry_values(_c._odometry_values(x12))


def measurement(y6, variances6) -> np.ndarray:
    """y6 (6,) as the observers decode the plant's measurement of y6 with those variances."""
    if _finite_vector(y6, 6):
        _c._checked_variances(variances6)
        out = np.empty(6)
        if R.measurement_round_trip(y6, out):
            return out
    pose, _ = _c._measurement_values(y6, variances6)
    return _c._measurement_of_pose_values(pose)


def rotors(omega4, thrust4) -> np.ndarray:
    """The rotor speeds (4,) a rotor JointState of (omega4, thrust4) decodes to (doubles
    cross as they are: a copy)."""
    if _finite_vector(omega4, 4) and _finite_vector(thrust4, 4):
        return omega4.copy()
    _c._floats(thrust4, 4, 'rotor thrusts thrust4')
    return _c._finite_array(_c._floats(omega4, 4, 'rotor speeds omega4'),
                            'rotor JointState velocity')


def control(U4) -> np.ndarray:
    """U4 (4,) as a geometry_msgs/WrenchStamped of U4 decodes (a copy)."""
    if _finite_vector(U4, 4):
        return U4.copy()
    return _c._control_of_values(_c._control_values(U4))
