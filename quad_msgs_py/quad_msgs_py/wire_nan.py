"""The per-step messages of a node under an injected `nan` fault (quad_msgs_py.faults): the
CDR of the same message, layout and stamp as quad_msgs_py.wire's encoders, with every value
NaN. The encoders refuse non-finite values (a node never sends one by mistake); a fault
sends them on purpose, so that the readers' guards (bad_input, the controller's fallback,
the observers' non-finite guard) meet a real one on the wire."""
from __future__ import annotations

from . import wire as W

_NAN = float('nan')


def odometry(stamp_ns: int) -> bytes:
    """An observer's estimate (nav_msgs/Odometry, frame 'odom', child 'base_link')."""
    st, mid = W._ODOM_DEFAULT
    return st.pack(W._ENC, *W._split_ns(stamp_ns), mid, *[_NAN] * 13)


def measurement(stamp_ns: int, variances6) -> bytes:
    """The plant's measurement (PoseWithCovarianceStamped), its variances kept."""
    _, var = W._c._measurement_values([0.0] * 6, variances6)
    return W._MEAS.pack(W._ENC, *W._split_ns(stamp_ns), W._MEAS_MID, *[_NAN] * 7, *var)


def rotors(stamp_ns: int) -> bytes:
    """The controller's rotor command (JointState rotor_1..4: speeds and thrusts NaN)."""
    return W._JS.pack(W._ENC, *W._split_ns(stamp_ns), W._JS_MID, W._JS_COUNT, *[_NAN] * 4,
                      W._JS_COUNT, *[_NAN] * 4)


def control(stamp_ns: int) -> bytes:
    """The controller's U (WrenchStamped)."""
    return W._WRENCH.pack(W._ENC, *W._split_ns(stamp_ns), W._WRENCH_MID, *[_NAN] * 4)
