"""CDR codecs of the graph's per-step messages: the paper's vectors <-> serialized bytes.

Straight from numpy / Python vectors to the bytes rclpy would publish, and back, with no
message objects: little-endian plain CDR (encapsulation header ``00 01 00 00``), alignment
relative to the end of the 4-byte encapsulation header, strings as uint32 length (NUL
included) + bytes + NUL, sequences as uint32 count + elements, doubles aligned to 8.
Padding bytes are written as zeros (rclpy's serializer leaves them uninitialised).

The math is :mod:`quad_msgs_py.convert`'s own (its private value helpers), so

- ``encode_X(...)`` deserializes to a message whose every field equals convert's builder's
  (``encode_odometry(x, t)`` = ``serialize_message(state_to_odometry(x, t))`` up to padding);
- ``decode_X(data)`` equals convert's decoder of ``deserialize_message(data, X)`` bit for bit,
  for any valid CDR of that type (any frame strings), not only ours.

Every decoder raises :class:`~quad_msgs_py.convert.MessageError` (a ValueError) on bad data:
truncated or over-long payloads, a wrong encapsulation, string lengths running off the end,
non-finite values, a zero quaternion, the gimbal singularity, wrong joint names or lengths.
Stamps are not decoded here (read them with :func:`convert.raw_stamp_ns`), except by
:func:`decode_many`, the bulk decoder of one topic's payloads for scoring.

Trailing bytes: a payload may end with as many padding bytes as the low two bits of its
encapsulation options announce (XCDR), no more.
"""
from __future__ import annotations

import functools
import struct

import numpy as np

from . import convert as _c
from .convert import MessageError, _floats, _split_ns
from .rotations import world_velocity
from .topics import BODY_FRAME, ROTOR_NAMES, WORLD_FRAME

__all__ = [
    'encode_odometry', 'decode_odometry',
    'encode_measurement', 'decode_measurement', 'decode_measurement_variances',
    'encode_rotors', 'decode_rotors', 'decode_rotor_thrusts',
    'encode_control', 'decode_control', 'encode_wind', 'decode_wind', 'encode_clock',
    'decode_many', 'MANY_TYPES',
]

_ENC = b'\x00\x01\x00\x00'       # plain CDR, little endian, options 0
_CDR_LE = b'\x00\x01'
_U32 = struct.Struct('<I')
_NS = _c.NS_PER_S
_BYTES = (bytes, bytearray)


# --- layout helpers (absolute offsets; CDR alignment is relative to byte 4) ------------
def _pad(rel, align):
    return -rel % align


def _string_bytes(s, what):
    if not isinstance(s, str):
        raise MessageError(f'{what} must be a str, got {type(s).__name__} {s!r}')
    try:
        b = s.encode('utf-8')
    except UnicodeEncodeError as exc:
        raise MessageError(f'{what} {s!r} is not encodable as UTF-8 ({exc})') from None
    if b'\x00' in b:
        raise MessageError(f'{what} {s!r} contains a NUL character')
    return b


def _cdr_strings(rel, strings):
    """CDR bytes of consecutive strings starting at relative offset ``rel`` (each length
    field aligned to 4), and the relative offset after them."""
    out = b''
    for b in strings:
        p = _pad(rel, 4)
        out += b'\x00' * p + _U32.pack(len(b) + 1) + b + b'\x00'
        rel += p + 4 + len(b) + 1
    return out, rel


def _header_mid(frame_b):
    """Bytes from header.frame_id (relative offset 8) to the next 8-aligned field."""
    mid, rel = _cdr_strings(8, [frame_b])
    return mid + b'\x00' * _pad(rel, 8)


def _check_data(data, what):
    """``data`` as bytes/bytearray (memoryview copied) and its length; checks the
    encapsulation header."""
    if not isinstance(data, _BYTES):
        if isinstance(data, memoryview):
            data = data.tobytes()
        else:
            raise MessageError(f'{what}: expected serialized bytes, got {type(data).__name__}')
    n = len(data)
    if n < 4:
        raise MessageError(f'{what}: serialized data too short: {n} bytes '
                           '(not even the 4-byte encapsulation header)')
    if data[0:2] != _CDR_LE:
        raise MessageError(f'{what}: unsupported CDR encapsulation {bytes(data[0:4]).hex()} '
                           '(expected 0001xxxx, plain little-endian CDR)')
    return data, n


def _truncated(what, need, n):
    return MessageError(f'{what}: serialized data truncated: {n} bytes, the message needs '
                        f'at least {need}')


def _skip_string(data, pos, n, what, spans=None):
    """Absolute offset after the CDR string whose length field is at (or after, aligned to
    4) ``pos``. ``spans``: append (start, stop) of the string's bytes (length included)."""
    pos = (pos + 3) & ~3
    if pos + 4 > n:
        raise _truncated(what, pos + 4, n)
    (length,) = _U32.unpack_from(data, pos)
    end = pos + 4 + length
    if end > n:
        raise MessageError(f'{what}: string length {length} at byte {pos} runs past the end '
                           f'of the data ({n} bytes)')
    if spans is not None:
        spans.append((pos, end))
    return end


def _align8(pos):
    return ((pos + 3) & ~7) + 4


def _check_end(data, end, n, what):
    if n != end:
        if n < end:
            raise _truncated(what, end, n)
        if n - end > (data[3] & 3):
            raise MessageError(f'{what}: serialized data too long: {n} bytes, the message '
                               f'ends at byte {end}')


def _header_body(data, what, spans=None):
    """(data, n, absolute offset of the first 8-aligned field after header.frame_id)."""
    data, n = _check_data(data, what)
    pos = _skip_string(data, 12, n, f'{what} header.frame_id', spans)
    return data, n, _align8(pos)


# --- Odometry -----------------------------------------------------------------------------
_ODOM_BODY = 680                 # pose (7 d) + covariance (36 d) + twist (6 d) + covariance
_ODOM_VALUES = struct.Struct('<7d288x6d')     # position, orientation, (cov), linear, angular
_ODOM_OFFSETS = tuple(range(0, 56, 8)) + tuple(range(344, 392, 8))
_WORLD_B = WORLD_FRAME.encode()


@functools.lru_cache(maxsize=64)
def _odom_struct(child_frame):
    child_b = _string_bytes(child_frame, 'Odometry child_frame_id')
    mid, rel = _cdr_strings(8, [_WORLD_B, child_b])
    mid += b'\x00' * _pad(rel, 8)
    return struct.Struct(f'<4siI{len(mid)}s7d288x6d288x'), mid


_ODOM_DEFAULT = _odom_struct(BODY_FRAME)


def encode_odometry(x12, stamp_ns: int, child_frame: str = BODY_FRAME) -> bytes:
    """CDR of ``convert.state_to_odometry(x12, stamp_ns, child_frame)`` (frame 'odom',
    covariances zero); MessageError as that function raises it."""
    vals = _c._odometry_values(x12)
    sec, nsec = _split_ns(stamp_ns)
    if child_frame is BODY_FRAME:
        st, mid = _ODOM_DEFAULT
    else:
        if not isinstance(child_frame, str):
            raise MessageError(f'Odometry child_frame_id must be a str, got '
                               f'{type(child_frame).__name__} {child_frame!r}')
        st, mid = _odom_struct(child_frame)
    return st.pack(_ENC, sec, nsec, mid, *vals)


def _odometry_fields(data, spans=None):
    """Absolute offset of Odometry's pose.pose.position.x (structure and length checked)."""
    what = 'Odometry'
    data, n = _check_data(data, what)
    pos = _skip_string(data, 12, n, 'Odometry header.frame_id', spans)
    pos = _skip_string(data, pos, n, 'Odometry child_frame_id', spans)
    pose = _align8(pos)
    _check_end(data, pose + _ODOM_BODY, n, what)
    return data, pose


def decode_odometry(data) -> np.ndarray:
    """Paper-order state (12,) of a serialized nav_msgs/Odometry: equals
    ``convert.odometry_to_state(deserialize_message(data, Odometry))`` bit for bit."""
    data, pose = _odometry_fields(data)
    return _c._state_of_odometry_values(_ODOM_VALUES.unpack_from(data, pose))


# --- measurement (PoseWithCovarianceStamped) ----------------------------------------------
_MEAS_BODY = 56 + 288
_MEAS_MID = _header_mid(_WORLD_B)
_MEAS = struct.Struct(f'<4siI{len(_MEAS_MID)}s7d' + '48x'.join(['d'] * 6))
_POSE7 = struct.Struct('<7d')


def encode_measurement(y6, stamp_ns: int, variances6) -> bytes:
    """CDR of ``convert.measurement_to_msg(y6, stamp_ns, variances6)``."""
    pose, var = _c._measurement_values(y6, variances6)
    sec, nsec = _split_ns(stamp_ns)
    return _MEAS.pack(_ENC, sec, nsec, _MEAS_MID, *pose, *var)


def _measurement_fields(data, spans=None):
    what = 'PoseWithCovarianceStamped'
    data, n, pose = _header_body(data, what, spans)
    _check_end(data, pose + _MEAS_BODY, n, what)
    return data, pose


def decode_measurement(data) -> np.ndarray:
    """y6 (6,) of a serialized PoseWithCovarianceStamped (as convert.msg_to_measurement)."""
    data, pose = _measurement_fields(data)
    return _c._measurement_of_pose_values(_POSE7.unpack_from(data, pose))


def decode_measurement_variances(data) -> np.ndarray:
    """The 6 diagonal variances (6,) of a serialized PoseWithCovarianceStamped (as
    convert.msg_to_measurement_variances)."""
    data, pose = _measurement_fields(data)
    return _c._variances_of_covariance(np.frombuffer(data, '<f8', 36, pose + 56))


# --- rotors (JointState) ------------------------------------------------------------------
_NAMES_B = [s.encode() for s in ROTOR_NAMES]

def _joint_mid():
    """Relative bytes 8..72 of our JointState: frame '', name count and names, position count."""
    mid, rel = _cdr_strings(8, [b''])
    mid += b'\x00' * _pad(rel, 4) + _U32.pack(4)
    names, rel = _cdr_strings(rel + _pad(rel, 4) + 4, _NAMES_B)
    mid += names + b'\x00' * _pad(rel, 4) + _U32.pack(4)
    rel += _pad(rel, 4) + 4
    return mid + b'\x00' * _pad(rel, 8)


_JS_MID = _joint_mid()
_JS = struct.Struct(f'<4siI{len(_JS_MID)}s32x8s4d8s4d')
_JS_COUNT = _U32.pack(4) + b'\x00' * 4
_JS_LEN = _JS.size
# the canonical layout (ours): structural bytes, velocity and effort offsets
_JS_FRAME_CANON = _U32.pack(1) + b'\x00'                 # abs 12..17
_JS_POS_REL = 8 + len(_JS_MID)                           # position doubles (relative)
_JS_NAMES_CANON = _JS_MID[8:]                            # abs 20 .. position doubles
_JS_VEL = 4 + _JS_POS_REL + 32 + 8
_JS_EFF = _JS_VEL + 32 + 8
_D4 = struct.Struct('<4d')


def encode_rotors(omega4, thrust4, stamp_ns: int) -> bytes:
    """CDR of ``convert.rotors_to_joint_state(omega4, thrust4, stamp_ns)``: names
    rotor_1..rotor_4, position zeros, velocity omega4, effort thrust4, frame ''."""
    omega = _floats(omega4, 4, 'rotor speeds omega4')
    thrust = _floats(thrust4, 4, 'rotor thrusts thrust4')
    sec, nsec = _split_ns(stamp_ns)
    return _JS.pack(_ENC, sec, nsec, _JS_MID, _JS_COUNT, *omega, _JS_COUNT, *thrust)


def _joint_fields(data, spans=None):
    """(data, velocity offset, effort offset) of a rotor JointState, validated as
    convert._joint_arrays does (names rotor_1..4 in order, 4 entries per array)."""
    what = 'rotor JointState'
    data, n = _check_data(data, what)
    if (spans is None and n == _JS_LEN and data[12:17] == _JS_FRAME_CANON
            and data[20:_JS_POS_REL + 4] == _JS_NAMES_CANON
            and data[_JS_VEL - 8:_JS_VEL - 4] == _JS_COUNT[:4]
            and data[_JS_EFF - 8:_JS_EFF - 4] == _JS_COUNT[:4]):
        return data, _JS_VEL, _JS_EFF                    # our own layout: nothing to parse
    pos = _skip_string(data, 12, n, 'JointState header.frame_id', spans)
    pos = (pos + 3) & ~3
    if pos + 4 > n:
        raise _truncated(f'{what} name', pos + 4, n)
    (count,) = _U32.unpack_from(data, pos)
    if spans is not None:
        spans.append((pos, pos + 4))
    pos += 4
    if count > (n - pos) // 4:
        raise MessageError(f'{what}: {count} names cannot fit in the remaining '
                           f'{n - pos} bytes')
    names = []
    for i in range(count):
        start = (pos + 3) & ~3
        pos = _skip_string(data, pos, n, f'{what} name[{i}]', spans)
        raw = bytes(data[start + 4:pos])
        if raw.endswith(b'\x00'):
            raw = raw[:-1]
        try:
            names.append(raw.decode('utf-8'))
        except UnicodeDecodeError as exc:
            raise MessageError(f'{what} name[{i}] is not UTF-8 ({exc})') from None
    arrays = []
    for field in ('position', 'velocity', 'effort'):
        pos = (pos + 3) & ~3
        if pos + 4 > n:
            raise _truncated(f'{what} {field}', pos + 4, n)
        (k,) = _U32.unpack_from(data, pos)
        if spans is not None:
            spans.append((pos, pos + 4))
        pos += 4
        if k:                        # Fast CDR aligns an array's first element only
            pos = _align8(pos)
            if pos + 8 * k > n:
                raise MessageError(f'{what} {field}: {k} doubles at byte {pos} run past the '
                                   f'end of the data ({n} bytes)')
        arrays.append((pos, k))
        pos += 8 * k
    (_, kp), (vel, kv), (eff, ke) = arrays
    # convert's validation (names, then each array's length): it only takes len() of them
    _c._check_joint_arrays(names, range(kp), range(kv), range(ke))
    _check_end(data, pos, n, what)
    return data, vel, eff


def decode_rotors(data) -> np.ndarray:
    """Rotor speeds (4,) of a serialized rotor JointState (as convert.joint_state_to_rotors)."""
    data, vel, _ = _joint_fields(data)
    return _c._finite_array(_D4.unpack_from(data, vel), 'rotor JointState velocity')


def decode_rotor_thrusts(data) -> np.ndarray:
    """Rotor thrusts (4,) (effort) of a serialized rotor JointState (as
    convert.joint_state_to_thrusts)."""
    data, _, eff = _joint_fields(data)
    return _c._finite_array(_D4.unpack_from(data, eff), 'rotor JointState effort')


# --- control (WrenchStamped), wind (Vector3Stamped), clock ---------------------------------
_WRENCH_MID = _header_mid(BODY_FRAME.encode())
_WRENCH = struct.Struct(f'<4siI{len(_WRENCH_MID)}s16x4d')
_WRENCH_BODY = 48


def encode_control(U4, stamp_ns: int) -> bytes:
    """CDR of ``convert.control_to_wrench(U4, stamp_ns)`` (frame 'base_link')."""
    vals = _c._control_values(U4)
    sec, nsec = _split_ns(stamp_ns)
    return _WRENCH.pack(_ENC, sec, nsec, _WRENCH_MID, *vals)


def _control_fields(data, spans=None):
    what = 'WrenchStamped'
    data, n, body = _header_body(data, what, spans)
    _check_end(data, body + _WRENCH_BODY, n, what)
    return data, body + 16           # force.z, torque.x, torque.y, torque.z


def decode_control(data) -> np.ndarray:
    """U4 (4,) of a serialized WrenchStamped (as convert.wrench_to_control)."""
    data, off = _control_fields(data)
    return _c._control_of_values(_D4.unpack_from(data, off))


_WIND_MID = _header_mid(_WORLD_B)
_WIND = struct.Struct(f'<4siI{len(_WIND_MID)}s3d')
_D3 = struct.Struct('<3d')


def encode_wind(v3, stamp_ns: int) -> bytes:
    """CDR of ``convert.wind_to_msg(v3, stamp_ns)`` (frame 'odom')."""
    vals = _c._wind_values(v3)
    sec, nsec = _split_ns(stamp_ns)
    return _WIND.pack(_ENC, sec, nsec, _WIND_MID, *vals)


def _wind_fields(data, spans=None):
    what = 'Vector3Stamped'
    data, n, body = _header_body(data, what, spans)
    _check_end(data, body + 24, n, what)
    return data, body


def decode_wind(data) -> np.ndarray:
    """Wind velocity (3,) of a serialized Vector3Stamped (as convert.msg_to_wind)."""
    data, off = _wind_fields(data)
    return _c._wind_of_values(_D3.unpack_from(data, off))


_CLOCK = struct.Struct('<4siI')


def encode_clock(stamp_ns: int) -> bytes:
    """CDR of ``convert.clock_msg(stamp_ns)`` (rosgraph_msgs/Clock)."""
    sec, nsec = _split_ns(stamp_ns)
    return _CLOCK.pack(_ENC, sec, nsec)


# --- bulk decoding ------------------------------------------------------------------------
def _rows_r_to_euler(r):
    """_r_to_euler row by row (math.atan2 / hypot per element, as the scalar code)."""
    eul = list(map(_c._r_to_euler, r[0].tolist(), r[3].tolist(), r[6].tolist(),
                   r[7].tolist(), r[8].tolist()))
    phi, theta, psi = (np.array(a, dtype=np.float64) for a in zip(*eul))
    return phi, theta, psi


def _quat_rows(qx, qy, qz, qw):
    """Rotation entries of quaternion columns, or None if a row would fail the scalar checks."""
    with np.errstate(all='ignore'):
        n2 = _c._quat_norm2(qx, qy, qz, qw)
        if not (np.isfinite(n2) & (n2 >= 1e-20)).all():
            return None
        return _c._r_of_quat(qx, qy, qz, qw, n2)


def _many_odometry(cols):
    x, y, z, qx, qy, qz, qw, u, v, w, pr, qr, rr = cols
    r = _quat_rows(qx, qy, qz, qw)
    if r is None:
        return None
    phi, theta, psi = _rows_r_to_euler(r)
    cos, sin = _c._cos, _c._sin
    phil, thetal = phi.tolist(), theta.tolist()
    cf = np.array([cos(a) for a in phil])
    sf = np.array([sin(a) for a in phil])
    ct = np.array([cos(a) for a in thetal])
    st = np.array([sin(a) for a in thetal])
    eps = _c.GIMBAL_EPS
    if ((-eps < ct) & (ct < eps)).any():
        return None
    dphi, dtheta, dpsi = _c._euler_rates(cf, sf, ct, st, pr, qr, rr)
    vx, vy, vz = world_velocity(*r, u, v, w)
    return np.column_stack((x, vx, y, vy, z, vz, phi, dphi, theta, dtheta, psi, dpsi))


def _many_measurement(cols):
    x, y, z, qx, qy, qz, qw = cols
    r = _quat_rows(qx, qy, qz, qw)
    if r is None:
        return None
    phi, theta, psi = _rows_r_to_euler(r)
    return np.column_stack((x, y, z, phi, theta, psi))


def _many_raw(cols):
    return np.column_stack(cols)


class _Many:
    """How to bulk-decode one (type, field): the scalar decoder, the structure locator
    (returns the absolute offsets of the doubles read, appending structural byte spans),
    and the vectorised math (columns -> (N, n) values, or None to fall back)."""

    def __init__(self, n, decode, locate, math):
        self.n, self.decode, self.locate, self.math = n, decode, locate, math


def _loc_odometry(data, spans):
    _, pose = _odometry_fields(data, spans)
    return [pose + o for o in _ODOM_OFFSETS]


def _loc_measurement(data, spans):
    _, pose = _measurement_fields(data, spans)
    return [pose + 8 * i for i in range(7)]


def _loc_variances(data, spans):
    _, pose = _measurement_fields(data, spans)
    return [pose + 56 + 56 * i for i in range(6)]


def _loc_velocity(data, spans):
    _, vel, _ = _joint_fields(data, spans)
    return [vel + 8 * i for i in range(4)]


def _loc_effort(data, spans):
    _, _, eff = _joint_fields(data, spans)
    return [eff + 8 * i for i in range(4)]


def _loc_control(data, spans):
    _, off = _control_fields(data, spans)
    return [off + 8 * i for i in range(4)]


def _loc_wind(data, spans):
    _, off = _wind_fields(data, spans)
    return [off + 8 * i for i in range(3)]


_MANY = {
    ('nav_msgs/msg/Odometry', None): _Many(12, decode_odometry, _loc_odometry, _many_odometry),
    ('geometry_msgs/msg/PoseWithCovarianceStamped', None):
        _Many(6, decode_measurement, _loc_measurement, _many_measurement),
    ('geometry_msgs/msg/PoseWithCovarianceStamped', 'variances'):
        _Many(6, decode_measurement_variances, _loc_variances, _many_raw),
    ('sensor_msgs/msg/JointState', None): _Many(4, decode_rotors, _loc_velocity, _many_raw),
    ('sensor_msgs/msg/JointState', 'effort'):
        _Many(4, decode_rotor_thrusts, _loc_effort, _many_raw),
    ('geometry_msgs/msg/WrenchStamped', None): _Many(4, decode_control, _loc_control, _many_raw),
    ('geometry_msgs/msg/Vector3Stamped', None): _Many(3, decode_wind, _loc_wind, _many_raw),
}
_FIELD_ALIASES = {('nav_msgs/msg/Odometry', 'state'), ('sensor_msgs/msg/JointState', 'velocity'),
                  ('geometry_msgs/msg/PoseWithCovarianceStamped', 'pose'),
                  ('geometry_msgs/msg/WrenchStamped', 'control'),
                  ('geometry_msgs/msg/Vector3Stamped', 'vector')}
#: (type name, field) pairs decode_many understands (field None: the default of the type).
MANY_TYPES = tuple(sorted(_MANY, key=lambda k: (k[0], k[1] or '')))


def _decode_each(type_name, spec, payloads):
    stamps = np.empty(len(payloads), dtype=np.int64)
    values = np.empty((len(payloads), spec.n), dtype=np.float64)
    dec = spec.decode
    for i, data in enumerate(payloads):
        try:
            if isinstance(data, memoryview):
                data = data.tobytes()
            elif not isinstance(data, _BYTES):
                raise MessageError(f'expected serialized bytes, got {type(data).__name__}')
            stamps[i] = _c.raw_stamp_ns(data)
            values[i] = dec(data)
        except MessageError as exc:
            raise MessageError(f'{type_name} message {i}: {exc}') from None
    return stamps, values


def _decode_fast(spec, payloads):
    """The vectorised path, or None when it does not apply (then decode one by one)."""
    first = payloads[0]
    if not isinstance(first, _BYTES):
        return None
    spans = [(0, 4)]
    try:
        offsets = spec.locate(first, spans)
    except MessageError:
        return None
    size = len(first)
    if any(not isinstance(p, _BYTES) or len(p) != size for p in payloads):
        return None
    buf = b''.join(payloads)
    num = len(payloads)
    # the same structure as the first: encapsulation, string lengths and contents, counts
    # (padding, unused fields, stamps and values may differ)
    idx = np.concatenate([np.arange(a, b) for a, b in spans])
    u8 = np.frombuffer(buf, dtype=np.uint8).reshape(num, size)
    sel = u8[:, idx]
    if not (sel == sel[0]).all():
        return None
    names = ['sec', 'nsec'] + [f'v{j}' for j in range(len(offsets))]
    dt = np.dtype({'names': names, 'formats': ['<i4', '<u4'] + ['<f8'] * len(offsets),
                   'offsets': [4, 8] + offsets, 'itemsize': size})
    rec = np.frombuffer(buf, dtype=dt)
    nsec = rec['nsec'].astype(np.int64)
    if (nsec >= _NS).any():
        return None
    stamps = rec['sec'].astype(np.int64) * _NS + nsec
    cols = [rec[f'v{j}'].astype(np.float64) for j in range(len(offsets))]
    if not np.isfinite(np.column_stack(cols)).all():
        return None
    values = spec.math(cols)
    if values is None:
        return None
    return stamps, np.ascontiguousarray(values, dtype=np.float64)


def decode_many(type_name: str, payloads, field: str | None = None):
    """Decode many serialized messages of one type at once: (stamps int64 (N,) in
    nanoseconds, values float64 (N, n)).

    ``type_name``/``field``: 'nav_msgs/msg/Odometry' (the state, n 12),
    'geometry_msgs/msg/PoseWithCovarianceStamped' (y6; ``field='variances'``: the 6
    variances), 'sensor_msgs/msg/JointState' (velocities; ``field='effort'``: thrusts),
    'geometry_msgs/msg/WrenchStamped' (U4), 'geometry_msgs/msg/Vector3Stamped' (wind).

    Row i is bit-identical to the per-message decoder of payload i (decode_odometry, ...)
    and stamp i to ``convert.raw_stamp_ns``. Payloads of one length and structure (frame
    strings, names, counts) are viewed with one structured np.frombuffer and decoded
    vectorised (transcendental functions through ``math`` per element, as the scalar code);
    anything else is decoded one by one. MessageError names the first bad message's index.
    """
    if (type_name, field) in _FIELD_ALIASES:
        field = None
    spec = _MANY.get((type_name, field))
    if spec is None:
        known = ', '.join(f'{t}' + (f' (field={f!r})' if f else '') for t, f in MANY_TYPES)
        raise MessageError(f'decode_many: no bulk decoder for {type_name!r} field {field!r} '
                           f'(known: {known})')
    if isinstance(payloads, (bytes, bytearray, memoryview, str)):
        raise MessageError('decode_many: expected a list of payloads, got a single '
                           f'{type(payloads).__name__}')
    payloads = list(payloads)
    if not payloads:
        return np.empty(0, dtype=np.int64), np.empty((0, spec.n), dtype=np.float64)
    fast = _decode_fast(spec, payloads)
    if fast is not None:
        return fast
    return _decode_each(type_name, spec, payloads)
