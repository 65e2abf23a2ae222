"""Conversions between the paper's vectors and the ROS 2 messages of the graph.

Conventions (docs/protocol.md "Topics"): world frame ``odom`` ENU, body frame ``base_link`` FLU, ZYX Euler angles
with R = Rz(psi) Ry(theta) Rx(phi) mapping body to world.

- x12 (paper eq. 2) = [x, xdot, y, ydot, z, zdot, phi, phidot, theta, thetadot, psi, psidot]:
  world positions and velocities, Euler angles and their time derivatives.
- y6 = [x, y, z, phi, theta, psi]; U4 = [U1 thrust N, U2, U3, U4 torques N m];
  omega4 = rotor speeds rad/s.
- Odometry: pose in ``odom`` (position, quaternion), twist in the child frame ``base_link``
  (body linear velocity R^T v_world, body rates p, q, r), covariances zero.

Every function validates its input and raises :class:`MessageError` (a ValueError) with a
clear message on wrong sizes, non-finite values, bad stamps or wrong joint names.
Decoders use attribute access only, so they accept rclpy messages and the objects of the
``rosbags`` deserializer alike. The hot paths (state <-> Odometry) run at the step rate for
every observer: their arithmetic is compiled (quad_msgs_py.rotations), the checks here.
"""
from __future__ import annotations

import math
import operator
import struct
from fractions import Fraction

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseWithCovarianceStamped, Vector3Stamped, WrenchStamped
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from . import rotations as R
from .topics import BODY_FRAME, ROTOR_NAMES, WORLD_FRAME

__all__ = [
    'MessageError', 'GIMBAL_EPS',
    'stamp_ns', 'time_msg', 'time_ns', 'header_ns', 'raw_stamp_ns',
    'wrap_angle', 'euler_to_quaternion', 'quaternion_to_euler', 'rotation_matrix',
    'euler_rates_to_body_rates', 'body_rates_to_euler_rates',
    'state_to_odometry', 'odometry_to_state',
    'measurement_to_msg', 'msg_to_measurement', 'msg_to_measurement_variances',
    'rotors_to_joint_state', 'joint_state_to_rotors', 'joint_state_to_thrusts',
    'control_to_wrench', 'wrench_to_control', 'wind_to_msg', 'msg_to_wind', 'clock_msg',
]


class MessageError(ValueError):
    """A value or message that does not fit the quadsitl message contract."""


PI = math.pi
TWO_PI = 2.0 * math.pi
#: |cos(theta)| below this: the Euler-rate <-> body-rate map is singular (theta = +-90 deg).
GIMBAL_EPS = 1e-9
NS_PER_S = 1_000_000_000
_INT32_MIN, _INT32_MAX = -2 ** 31, 2 ** 31 - 1
_ROTOR_LIST = list(ROTOR_NAMES)
_isfinite = math.isfinite
_sin, _cos = math.sin, math.cos


# --- validation helpers ------------------------------------------------------------------
def _bad_values(vals, what):
    for i, v in enumerate(vals):
        if not _isfinite(v):
            raise MessageError(f'{what}: element {i} is {v!r} (all values must be finite)')


def _floats(v, n, what):
    """``v`` as a list of ``n`` finite Python floats, else MessageError."""
    if isinstance(v, np.ndarray):
        if v.shape != (n,):
            raise MessageError(f'{what}: expected shape ({n},), got array of shape {v.shape}')
        kind = v.dtype.kind
        if kind == 'f':
            vals = v.tolist()
        elif kind in 'iu':
            vals = [float(a) for a in v.tolist()]
        else:
            raise MessageError(f'{what}: expected a real numeric array, got dtype {v.dtype}')
    else:
        if isinstance(v, (str, bytes)):
            raise MessageError(f'{what}: expected {n} numbers, got {type(v).__name__}')
        try:
            vals = [float(a) for a in v]
        except (TypeError, ValueError) as exc:
            raise MessageError(f'{what}: expected {n} real numbers ({exc})') from None
        if len(vals) != n:
            raise MessageError(f'{what}: expected {n} values, got {len(vals)}')
    s = sum(vals)
    if not _isfinite(s):
        _bad_values(vals, what)     # raises unless the sum merely overflowed
    return vals


def _check_scalars(what, *vals):
    """The arguments as finite Python floats, else MessageError."""
    try:
        vals = tuple(map(float, vals))
    except (TypeError, ValueError):
        raise MessageError(f'{what}: expected real numbers, got {vals!r}') from None
    if not _isfinite(sum(vals)):
        _bad_values(vals, what)
    return vals


def as_int(value, what: str) -> int:
    """`value` as a Python int (numpy integers too; bool and float refused: MessageError)."""
    if type(value) is int:
        return value
    if isinstance(value, bool):
        raise MessageError(f'{what} must be an int, got {value!r}')
    try:
        return operator.index(value)
    except TypeError:
        raise MessageError(f'{what} must be an int, got {type(value).__name__} {value!r}') \
            from None


def _split_ns(ns):
    """(sec, nanosec) of an integer nanosecond stamp that fits builtin_interfaces/Time."""
    ns = as_int(ns, 'stamp (integer nanoseconds)')
    sec, nsec = divmod(ns, NS_PER_S)
    if sec < _INT32_MIN or sec > _INT32_MAX:
        raise MessageError(f'stamp {ns} ns out of range of builtin_interfaces/Time (int32 sec)')
    return sec, nsec


def _set_stamp(header, stamp, frame):
    sec, nsec = _split_ns(stamp)
    st = header.stamp
    st.sec = sec
    st.nanosec = nsec
    header.frame_id = frame


# --- time --------------------------------------------------------------------------------
def stamp_ns(k: int, rate_hz: float) -> int:
    """Stamp of step k: round(k * 1e9 / rate_hz) in integer nanoseconds.

    Computed exactly (integer arithmetic for integral rates, exact rationals otherwise),
    rounding half to even like round(); so stamps never drift with k.
    """
    k = as_int(k, 'step index')
    if isinstance(rate_hz, bool) or not isinstance(rate_hz, (int, float, np.integer, np.floating)):
        raise MessageError(f'rate must be a number in Hz, got {rate_hz!r}')
    if not (_isfinite(rate_hz) and rate_hz > 0):
        raise MessageError(f'rate must be finite and > 0 Hz, got {rate_hz!r}')
    if float(rate_hz).is_integer():
        r = int(rate_hz)
        q, rem = divmod(k * NS_PER_S, r)
        twice = 2 * rem
        if twice > r or (twice == r and q & 1):
            q += 1
        return q
    return round(Fraction(k * NS_PER_S) / Fraction(float(rate_hz)))


def time_msg(ns: int) -> Time:
    """builtin_interfaces/Time for an integer nanosecond stamp (nanosec in [0, 1e9))."""
    sec, nsec = _split_ns(ns)
    return Time(sec=sec, nanosec=nsec)


def time_ns(msg_time) -> int:
    """Integer nanoseconds of a builtin_interfaces/Time."""
    try:
        sec, nsec = msg_time.sec, msg_time.nanosec
    except AttributeError:
        raise MessageError(f'expected builtin_interfaces/Time, got {type(msg_time).__name__}') \
            from None
    if not 0 <= nsec < NS_PER_S:
        raise MessageError(f'Time.nanosec must be in [0, 1e9), got {nsec}')
    return sec * NS_PER_S + nsec


def header_ns(msg) -> int:
    """Integer nanoseconds of ``msg.header.stamp`` (or of a Clock's ``clock``)."""
    header = getattr(msg, 'header', None)
    if header is not None:
        return time_ns(header.stamp)
    clock = getattr(msg, 'clock', None)
    if clock is not None:
        return time_ns(clock)
    raise MessageError(f'{type(msg).__name__} has no header (nor clock) to take a stamp from')


_CDR_LE = b'\x00\x01'
_STAMP = struct.Struct('<iI')


def raw_stamp_ns(data) -> int:
    """Stamp of a serialized (CDR, little-endian) message whose first field is a
    std_msgs/Header or builtin_interfaces/Time, without deserializing it.

    Reads int32 sec and uint32 nanosec right after the 4-byte encapsulation header. True
    for every stamped topic of the graph (Clock too); not for std_msgs/String (/quad/feedback).
    """
    if len(data) < 12:
        raise MessageError(f'serialized message too short for a stamp: {len(data)} bytes '
                           '(need 4 encapsulation + 8 stamp)')
    head = bytes(data[0:2])
    if head != _CDR_LE:
        raise MessageError(f'unsupported CDR encapsulation {head.hex()} '
                           '(expected 0001, plain little-endian CDR)')
    sec, nsec = _STAMP.unpack_from(data, 4)
    if nsec >= NS_PER_S:
        raise MessageError(f'serialized stamp has nanosec {nsec} >= 1e9: not a stamped message?')
    return sec * NS_PER_S + nsec


# --- angles and rotations ----------------------------------------------------------------
def _wrap(a):
    if -PI < a <= PI:
        return a
    r = PI - (PI - a) % TWO_PI
    if r <= -PI:
        r += TWO_PI
    return r


def wrap_angle(a):
    """Wrap an angle (float, or numpy array elementwise) to (-pi, pi]; pi and -pi -> pi."""
    if isinstance(a, np.ndarray):
        a = np.asarray(a, dtype=float)
        if not np.all(np.isfinite(a)):
            raise MessageError('wrap_angle: non-finite angle in array')
        inside = (a > -PI) & (a <= PI)
        r = np.where(inside, a, PI - np.mod(PI - a, TWO_PI))
        r = np.where(r <= -PI, r + TWO_PI, r)
        return r
    try:
        a = float(a)
    except (TypeError, ValueError):
        raise MessageError(f'wrap_angle: expected a real number, got {a!r}') from None
    if not _isfinite(a):
        raise MessageError(f'wrap_angle: angle must be finite, got {a!r}')
    return _wrap(a)


_quat = R.quaternion_of_euler


def euler_to_quaternion(phi, theta, psi):
    """Unit quaternion (x, y, z, w) of the ZYX Euler angles: R = Rz(psi) Ry(theta) Rx(phi)."""
    phi, theta, psi = _check_scalars('euler_to_quaternion', phi, theta, psi)
    return _quat(phi, theta, psi)


# The arithmetic is quad_msgs_py.rotations' (compiled kernels; the bulk decoder,
# wire.decode_many, runs the same functions on numpy arrays); here: validation.
_quat_norm2 = R.quaternion_norm2
_r_of_quat = R.rotation_of_quaternion
_r_to_euler = R.euler_of_rotation
_euler_rates = R.euler_rates


def _checked_norm2(x, y, z, w, what):
    """|q|^2 of a quaternion, MessageError unless finite and not (near) zero."""
    n2 = _quat_norm2(x, y, z, w)
    if not _isfinite(n2):
        _bad_values((x, y, z, w), what)
        raise MessageError(f'{what}: quaternion norm overflows')
    if n2 < 1e-20:
        raise MessageError(f'{what}: quaternion ({x}, {y}, {z}, {w}) has (near) zero norm')
    return n2


def _quat_to_r(x, y, z, w, what):
    """Rotation matrix entries (row-major tuple of 9) of a quaternion, normalised."""
    return _r_of_quat(x, y, z, w, _checked_norm2(x, y, z, w, what))


def quaternion_to_euler(x, y, z, w):
    """ZYX Euler angles (phi, theta, psi) of a quaternion (normalised first), each wrapped to
    (-pi, pi], theta in [-pi/2, pi/2]. MessageError on a zero or non-finite quaternion."""
    x, y, z, w = _check_scalars('quaternion_to_euler', x, y, z, w)
    r = _quat_to_r(x, y, z, w, 'quaternion_to_euler')
    return _r_to_euler(r[0], r[3], r[6], r[7], r[8])


def rotation_matrix(phi, theta, psi) -> np.ndarray:
    """(3, 3) body->world rotation R = Rz(psi) Ry(theta) Rx(phi)."""
    phi, theta, psi = _check_scalars('rotation_matrix', phi, theta, psi)
    cf, sf = _cos(phi), _sin(phi)
    ct, st = _cos(theta), _sin(theta)
    cs, ss = _cos(psi), _sin(psi)
    return np.array([[cs * ct, cs * st * sf - ss * cf, cs * st * cf + ss * sf],
                     [ss * ct, ss * st * sf + cs * cf, ss * st * cf - cs * sf],
                     [-st, ct * sf, ct * cf]])


def euler_rates_to_body_rates(phi, theta, phidot, thetadot, psidot):
    """Body rates (p, q, r) from ZYX Euler angles and their rates."""
    phi, theta, phidot, thetadot, psidot = _check_scalars(
        'euler_rates_to_body_rates', phi, theta, phidot, thetadot,
        psidot)
    cf, sf = _cos(phi), _sin(phi)
    ct, st = _cos(theta), _sin(theta)
    return (phidot - psidot * st,
            thetadot * cf + psidot * ct * sf,
            -thetadot * sf + psidot * ct * cf)


def body_rates_to_euler_rates(phi, theta, p, q, r):
    """ZYX Euler-angle rates (phidot, thetadot, psidot) from body rates p, q, r.
    MessageError at the gimbal singularity (|cos(theta)| < GIMBAL_EPS)."""
    phi, theta, p, q, r = _check_scalars(
        'body_rates_to_euler_rates', phi, theta, p, q, r)
    return _body_to_euler(_cos(phi), _sin(phi), _cos(theta), _sin(theta), p, q, r)


def _gimbal_error(ct):
    return MessageError(f'Euler rates undefined at the gimbal singularity: cos(theta) = {ct:g} '
                        '(|theta| = 90 deg)')


def _body_to_euler(cf, sf, ct, st, p, q, r):
    if -GIMBAL_EPS < ct < GIMBAL_EPS:
        raise _gimbal_error(ct)
    return _euler_rates(cf, sf, ct, st, p, q, r)


# --- state <-> Odometry ------------------------------------------------------------------
def state_to_odometry(x12, stamp_ns: int, child_frame: str = BODY_FRAME) -> Odometry:
    """nav_msgs/Odometry of a paper-order state: pose in 'odom', twist in ``child_frame``
    (body velocity R^T v_world and body rates p, q, r); covariances zero."""
    (x, y, z, qx, qy, qz, qw, lx, ly, lz, ax, ay, az) = _odometry_values(x12)
    msg = Odometry()
    _set_stamp(msg.header, stamp_ns, WORLD_FRAME)
    msg.child_frame_id = child_frame
    pose = msg.pose.pose
    pos = pose.position
    pos.x, pos.y, pos.z = x, y, z
    o = pose.orientation
    o.x, o.y, o.z, o.w = qx, qy, qz, qw
    twist = msg.twist.twist
    lin = twist.linear
    lin.x, lin.y, lin.z = lx, ly, lz
    ang = twist.angular
    ang.x, ang.y, ang.z = ax, ay, az
    return msg


def _odometry_values(x12):
    """(position xyz, quaternion xyzw, twist linear xyz, twist angular xyz) of a state: the
    13 Odometry fields state_to_odometry (and wire.encode_odometry) write.

    The twist is computed from the rotation of the quaternion exactly as stored (R from
    the rounded quaternion, the Euler angles odometry_to_state will recover from it), so
    the message is self-consistent and decoding inverts encoding to rounding error even
    near theta = 89 deg, where the Euler-rate map amplifies a 1e-16 angle change ~3000x.
    Only on the principal branch away from the singularity (cos(theta) > 1e-3, where the
    recovered angles differ from the given ones by < 1e-13 rad); otherwise (|theta| >= 90
    deg, or within 0.06 deg of it) the given angles define the body rates
    (rotations.odometry_fields)."""
    return R.odometry_fields(*_floats(x12, 12, 'state x12'))


def odometry_to_state(msg) -> np.ndarray:
    """Paper-order state (12,) of an Odometry made by state_to_odometry (angles wrapped to
    (-pi, pi], theta in [-pi/2, pi/2]). MessageError on non-finite fields, a zero
    quaternion or the gimbal singularity."""
    try:
        pose = msg.pose.pose
        p, o = pose.position, pose.orientation
        tw = msg.twist.twist
        lin, ang = tw.linear, tw.angular
        vals = (p.x, p.y, p.z, o.x, o.y, o.z, o.w, lin.x, lin.y, lin.z, ang.x, ang.y, ang.z)
    except AttributeError:
        raise MessageError(f'expected nav_msgs/msg/Odometry, got {type(msg).__name__}') from None
    return _state_of_odometry_values(vals)


def _state_of_odometry_values(vals):
    """odometry_to_state of the 13 Odometry fields (position, orientation, twist.linear,
    twist.angular) as a tuple of floats."""
    s = sum(vals)
    if not _isfinite(s):
        _bad_values(vals, 'Odometry [position, orientation, twist.linear, twist.angular]')
    n2 = _checked_norm2(vals[3], vals[4], vals[5], vals[6], 'Odometry orientation')
    ct, state = R.state_of_odometry_fields(*map(float, vals), n2, GIMBAL_EPS)
    if -GIMBAL_EPS < ct < GIMBAL_EPS:
        raise _gimbal_error(ct)
    return np.array(state)


# --- measurement -------------------------------------------------------------------------
def measurement_to_msg(y6, stamp_ns: int, variances6) -> PoseWithCovarianceStamped:
    """PoseWithCovarianceStamped (frame 'odom') of y6 = [x, y, z, phi, theta, psi].

    Covariance: 6x6 row-major diagonal with the position variances and, for the rotation
    block, the Euler-angle noise variances (phi, theta, psi) as an approximation of the
    rotation-vector covariance ROS defines there (exact for small angles)."""
    (x, y, z, qx, qy, qz, qw), var = _measurement_values(y6, variances6)
    msg = PoseWithCovarianceStamped()
    _set_stamp(msg.header, stamp_ns, WORLD_FRAME)
    pose = msg.pose.pose
    pos = pose.position
    pos.x, pos.y, pos.z = x, y, z
    o = pose.orientation
    o.x, o.y, o.z, o.w = qx, qy, qz, qw
    msg.pose.covariance[0::7] = var
    return msg


def _measurement_values(y6, variances6):
    """((position xyz, quaternion xyzw), the 6 variances) measurement_to_msg writes."""
    x, y, z, phi, theta, psi = _floats(y6, 6, 'measurement y6')
    return (x, y, z) + _quat(phi, theta, psi), _checked_variances(variances6)


def _checked_variances(variances6):
    """The 6 measurement variances as floats, MessageError unless finite and >= 0."""
    var = _floats(variances6, 6, 'measurement variances6')
    for i, v in enumerate(var):
        if v < 0.0:
            raise MessageError(f'measurement variances6: element {i} is negative ({v})')
    return var


def msg_to_measurement(msg) -> np.ndarray:
    """y6 = [x, y, z, phi, theta, psi] (6,) of a PoseWithCovarianceStamped."""
    try:
        pose = msg.pose.pose
        p, o = pose.position, pose.orientation
        vals = (p.x, p.y, p.z, o.x, o.y, o.z, o.w)
    except AttributeError:
        raise MessageError(
            f'expected geometry_msgs/msg/PoseWithCovarianceStamped, got {type(msg).__name__}') \
            from None
    return _measurement_of_pose_values(vals)


def _measurement_of_pose_values(vals):
    """msg_to_measurement of the 7 pose fields (position xyz, orientation xyzw)."""
    if not _isfinite(sum(vals)):
        _bad_values(vals, 'measurement [position, orientation]')
    n2 = _checked_norm2(vals[3], vals[4], vals[5], vals[6], 'measurement orientation')
    phi, theta, psi = R.euler_of_quaternion(*map(float, vals[3:7]), n2)
    return np.array((vals[0], vals[1], vals[2], phi, theta, psi))


def msg_to_measurement_variances(msg) -> np.ndarray:
    """The 6 diagonal variances (x, y, z, phi, theta, psi) of a measurement's covariance."""
    try:
        cov = msg.pose.covariance
    except AttributeError:
        raise MessageError(
            f'expected geometry_msgs/msg/PoseWithCovarianceStamped, got {type(msg).__name__}') \
            from None
    return _variances_of_covariance(cov)


def _variances_of_covariance(cov):
    """msg_to_measurement_variances of the 36 covariance entries."""
    if len(cov) != 36:
        raise MessageError(f'measurement covariance must have 36 entries, got {len(cov)}')
    var = np.array(cov, dtype=float)[0::7]
    if not np.all(np.isfinite(var)):
        raise MessageError(f'measurement covariance diagonal is not finite: {var}')
    return var


# --- rotors ------------------------------------------------------------------------------
def rotors_to_joint_state(omega4, thrust4, stamp_ns: int) -> JointState:
    """JointState with names rotor_1..rotor_4, velocity = omega4 (rad/s), position = 4
    zeros, effort = thrust4 (N). Frame id empty (joint states have no frame)."""
    omega = _floats(omega4, 4, 'rotor speeds omega4')
    thrust = _floats(thrust4, 4, 'rotor thrusts thrust4')
    msg = JointState()
    _set_stamp(msg.header, stamp_ns, '')
    msg.name = list(_ROTOR_LIST)
    msg.position = [0.0, 0.0, 0.0, 0.0]
    msg.velocity = omega
    msg.effort = thrust
    return msg


def _joint_arrays(msg):
    try:
        names, pos, vel, eff = msg.name, msg.position, msg.velocity, msg.effort
    except AttributeError:
        raise MessageError(f'expected sensor_msgs/msg/JointState, got {type(msg).__name__}') \
            from None
    _check_joint_arrays(names, pos, vel, eff)
    return vel, eff


def _check_joint_arrays(names, pos, vel, eff):
    """MessageError unless names are rotor_1..4 in order and each array has 4 entries."""
    if list(names) != _ROTOR_LIST:
        raise MessageError(f'rotor JointState names must be {_ROTOR_LIST} in this order, '
                           f'got {list(names)}')
    for field, arr in (('velocity', vel), ('position', pos), ('effort', eff)):
        if len(arr) != 4:
            raise MessageError(f'rotor JointState {field} must have 4 entries, got {len(arr)}')


def joint_state_to_rotors(msg) -> np.ndarray:
    """Rotor speeds (4,) rad/s of a rotor JointState; validates names (exactly rotor_1..4 in
    order), that position, velocity and effort have 4 entries, and finite velocities."""
    vel, _ = _joint_arrays(msg)
    return _finite_array(vel, 'rotor JointState velocity')


def _finite_array(seq, what):
    """The numbers of ``seq`` as a float array, MessageError unless all are finite."""
    vals = [float(v) for v in seq]
    if not _isfinite(sum(vals)):
        _bad_values(vals, what)
    return np.array(vals)


def joint_state_to_thrusts(msg) -> np.ndarray:
    """Rotor thrusts (4,) N (the ``effort`` field) of a rotor JointState, validated likewise."""
    _, eff = _joint_arrays(msg)
    return _finite_array(eff, 'rotor JointState effort')


# --- control, wind, clock ----------------------------------------------------------------
def control_to_wrench(U4, stamp_ns: int) -> WrenchStamped:
    """WrenchStamped (frame 'base_link'): force.z = U1 (N), torque = (U2, U3, U4) (N m)."""
    u1, u2, u3, u4 = _control_values(U4)
    msg = WrenchStamped()
    _set_stamp(msg.header, stamp_ns, BODY_FRAME)
    w = msg.wrench
    w.force.z = u1
    t = w.torque
    t.x, t.y, t.z = u2, u3, u4
    return msg


def _control_values(U4):
    return _floats(U4, 4, 'control U4')


def wrench_to_control(msg) -> np.ndarray:
    """U4 = [U1, U2, U3, U4] (4,) of a WrenchStamped (force.x and force.y are ignored)."""
    try:
        w = msg.wrench
        vals = (w.force.z, w.torque.x, w.torque.y, w.torque.z)
    except AttributeError:
        raise MessageError(
            f'expected geometry_msgs/msg/WrenchStamped, got {type(msg).__name__}') from None
    return _control_of_values(vals)


def _control_of_values(vals):
    """wrench_to_control of (force.z, torque.x, torque.y, torque.z)."""
    if not _isfinite(sum(vals)):
        _bad_values(vals, 'control [force.z, torque.x, torque.y, torque.z]')
    return np.array(vals, dtype=float)


def wind_to_msg(v3, stamp_ns: int) -> Vector3Stamped:
    """Vector3Stamped (frame 'odom') of the gust velocity (m/s, world frame)."""
    vx, vy, vz = _wind_values(v3)
    msg = Vector3Stamped()
    _set_stamp(msg.header, stamp_ns, WORLD_FRAME)
    v = msg.vector
    v.x, v.y, v.z = vx, vy, vz
    return msg


def _wind_values(v3):
    return _floats(v3, 3, 'wind v3')


def msg_to_wind(msg) -> np.ndarray:
    """Wind velocity (3,) m/s of a Vector3Stamped."""
    try:
        v = msg.vector
        vals = (v.x, v.y, v.z)
    except AttributeError:
        raise MessageError(
            f'expected geometry_msgs/msg/Vector3Stamped, got {type(msg).__name__}') from None
    return _wind_of_values(vals)


def _wind_of_values(vals):
    """msg_to_wind of (x, y, z)."""
    if not _isfinite(sum(vals)):
        _bad_values(vals, 'wind vector')
    return np.array(vals, dtype=float)


def clock_msg(stamp_ns: int) -> Clock:
    """rosgraph_msgs/Clock for a stamp in integer nanoseconds."""
    return Clock(clock=time_msg(stamp_ns))
