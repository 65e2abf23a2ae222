"""Tests of quad_msgs_py.wire: CDR codecs against rclpy's own serializer and convert.

Every codec both ways: our bytes deserialized by rclpy equal convert's builder's message
field for field (bitwise); rclpy's bytes decoded by us equal convert's decoder bit for bit;
our bytes equal rclpy's with the padding bytes masked (rclpy leaves them uninitialised). The
padding mask comes from an independent layout walker in this file, not from wire.py.
No DDS: nothing here creates a node.
"""
import math
import struct

import numpy as np
import pytest
from geometry_msgs.msg import PoseWithCovarianceStamped, Vector3Stamped, WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from quad_msgs_py import convert as c
from quad_msgs_py import wire as w
from quad_msgs_py.convert import MessageError

PI = math.pi
DEG = PI / 180.0
NS = 1_000_000_000
STAMP_MAX = (2 ** 31 - 1) * NS + NS - 1
STAMP_MIN = -2 ** 31 * NS
ODOM, POSE, JOINT = ('nav_msgs/msg/Odometry', 'geometry_msgs/msg/PoseWithCovarianceStamped',
                     'sensor_msgs/msg/JointState')
WRENCH, VEC3 = 'geometry_msgs/msg/WrenchStamped', 'geometry_msgs/msg/Vector3Stamped'


# --- an independent CDR layout walker (for the padding mask) ----------------------------
HEADER = [('i32',), ('u32',), ('str',)]
SCHEMAS = {
    Odometry: HEADER + [('str',), ('f64', 7), ('f64', 36), ('f64', 6), ('f64', 36)],
    PoseWithCovarianceStamped: HEADER + [('f64', 7), ('f64', 36)],
    JointState: HEADER + [('seqstr',), ('seqf64',), ('seqf64',), ('seqf64',)],
    WrenchStamped: HEADER + [('f64', 6)],
    Vector3Stamped: HEADER + [('f64', 3)],
    Clock: [('i32',), ('u32',)],
}


def padding_mask(data, cls):
    """Boolean array over ``data``: True at alignment padding bytes; also the end offset."""
    mask = np.zeros(len(data), dtype=bool)
    pos = 0                                   # relative to byte 4

    def align(a):
        nonlocal pos
        p = -pos % a
        mask[4 + pos:4 + pos + p] = True
        pos += p

    def u32():
        nonlocal pos
        align(4)
        (v,) = struct.unpack_from('<I', data, 4 + pos)
        pos += 4
        return v

    for item in SCHEMAS[cls]:
        kind = item[0]
        if kind in ('i32', 'u32'):
            u32()
        elif kind == 'str':
            length = u32()              # (not pos += u32(): that would read pos first)
            pos += length
        elif kind == 'f64':
            align(8)
            pos += 8 * item[1]
        elif kind == 'seqstr':
            for _ in range(u32()):
                length = u32()
                pos += length
        elif kind == 'seqf64':
            k = u32()
            if k:
                align(8)
                pos += 8 * k
    return mask, 4 + pos


def bits(a):
    return np.asarray(a, dtype=np.float64).view(np.uint64)


def assert_bits_equal(got, want):
    got, want = np.asarray(got), np.asarray(want)
    assert got.dtype == np.float64 and got.shape == want.shape, (got.dtype, got.shape)
    assert np.array_equal(bits(got), bits(want)), (got, want)


def fields_equal(a, b, path='msg'):
    """Bitwise field-by-field equality of two rclpy messages (floats by their bits)."""
    if hasattr(a, 'get_fields_and_field_types'):
        assert type(a) is type(b), path
        for name in a.get_fields_and_field_types():
            fields_equal(getattr(a, name), getattr(b, name), f'{path}.{name}')
    elif isinstance(a, float) or isinstance(b, float):
        assert struct.pack('<d', a) == struct.pack('<d', b), (path, a, b)
    elif isinstance(a, (list, tuple, np.ndarray)) or hasattr(a, 'typecode'):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            fields_equal(float(x) if isinstance(x, np.floating) else x,
                         float(y) if isinstance(y, np.floating) else y, f'{path}[{i}]')
    else:
        assert a == b, (path, a, b)


def assert_same_bytes(ours, theirs, cls):
    """Our encoding equals rclpy's outside the padding; our padding is zero."""
    assert isinstance(ours, bytes)
    mask, end = padding_mask(theirs, cls)
    assert end == len(theirs) == len(ours)
    a = np.frombuffer(ours, np.uint8)
    b = np.frombuffer(theirs, np.uint8)
    assert np.array_equal(a[~mask], b[~mask])
    assert not a[mask].any()
    assert ours[:4] == b'\x00\x01\x00\x00'


def outcome(fn, *args):
    """('ok', value) or ('err', message) of a call; other exceptions propagate."""
    try:
        return 'ok', fn(*args)
    except MessageError as exc:
        return 'err', str(exc)


def assert_same_outcome(ours, theirs):
    assert ours[0] == theirs[0], (ours, theirs)
    if ours[0] == 'ok':
        assert_bits_equal(ours[1], theirs[1])
    else:
        assert ours[1] == theirs[1]


# --- the codecs, table-driven -------------------------------------------------------------
def random_state(rng):
    x = rng.uniform(-30, 30, 12)
    x[6] = rng.uniform(-3 * PI, 3 * PI)
    x[8] = rng.uniform(-89, 89) * DEG
    x[10] = rng.uniform(-3 * PI, 3 * PI)
    return x


# name -> (message class, builder, encoder, [(convert decoder, wire decoder)], random args)
CODECS = {
    'odometry': (Odometry, c.state_to_odometry, w.encode_odometry,
                 [(c.odometry_to_state, w.decode_odometry)],
                 lambda rng: (random_state(rng),)),
    'measurement': (PoseWithCovarianceStamped, c.measurement_to_msg, w.encode_measurement,
                    [(c.msg_to_measurement, w.decode_measurement),
                     (c.msg_to_measurement_variances, w.decode_measurement_variances)],
                    lambda rng: (random_state(rng)[[0, 2, 4, 6, 8, 10]],
                                 rng.uniform(0, 2, 6))),
    'rotors': (JointState, c.rotors_to_joint_state, w.encode_rotors,
               [(c.joint_state_to_rotors, w.decode_rotors),
                (c.joint_state_to_thrusts, w.decode_rotor_thrusts)],
               lambda rng: (rng.uniform(0, 1000, 4), rng.uniform(0, 20, 4))),
    'control': (WrenchStamped, c.control_to_wrench, w.encode_control,
                [(c.wrench_to_control, w.decode_control)],
                lambda rng: (rng.normal(0, 10, 4),)),
    'wind': (Vector3Stamped, c.wind_to_msg, w.encode_wind, [(c.msg_to_wind, w.decode_wind)],
             lambda rng: (rng.normal(0, 5, 3),)),
}


def call_builder(name, fn, args, stamp):
    """Builders and encoders take (values..., stamp) except measurement (y6, stamp, var)."""
    if name == 'measurement':
        return fn(args[0], stamp, args[1])
    if name == 'rotors':
        return fn(args[0], args[1], stamp)
    return fn(args[0], stamp)


def check_both_ways(name, args, stamp):
    cls, build, enc, decoders, _ = CODECS[name]
    msg = call_builder(name, build, args, stamp)
    ours = call_builder(name, enc, args, stamp)
    theirs = serialize_message(msg)
    assert_same_bytes(ours, theirs, cls)
    fields_equal(deserialize_message(ours, cls), msg)
    assert c.raw_stamp_ns(ours) == stamp
    for cdec, wdec in decoders:
        want = outcome(cdec, deserialize_message(theirs, cls))
        assert_same_outcome(outcome(wdec, theirs), want)
        assert_same_outcome(outcome(wdec, ours), want)
    return ours


@pytest.mark.parametrize('name', sorted(CODECS))
def test_random_values_both_ways(name):
    rng = np.random.default_rng(sum(map(ord, name)))
    for _ in range(300):
        args = CODECS[name][4](rng)
        stamp = int(rng.integers(-10 ** 15, 10 ** 15))
        check_both_ways(name, args, stamp)


EDGE_STAMPS = [0, 1, -1, NS - 1, NS, -NS, STAMP_MAX, STAMP_MIN, STAMP_MAX - NS + 1,
               2 ** 31 - 1, -2 ** 31, 123_456_789_012_345]


@pytest.mark.parametrize('stamp', EDGE_STAMPS)
@pytest.mark.parametrize('name', sorted(CODECS))
def test_edge_stamps(name, stamp):
    rng = np.random.default_rng(5)
    check_both_ways(name, CODECS[name][4](rng), stamp)
    if name == 'odometry':
        assert w.encode_clock(stamp) == serialize_message(c.clock_msg(stamp))


EDGE_SCALARS = [0.0, -0.0, 1e300, -1e300, 5e-324, -5e-324, 2.2250738585072014e-308, 1e-300,
                PI, -PI, math.nextafter(PI, 0), math.nextafter(-PI, 0), 3 * PI, -3 * PI, 1.0]


def test_edge_values_both_ways():
    rng = np.random.default_rng(7)
    thetas = [90 * DEG, -90 * DEG, math.nextafter(90 * DEG, 0), 89.99 * DEG, -89.999999 * DEG,
              89.94 * DEG, 89.95 * DEG, 0.0, -0.0, PI, -PI, 100 * DEG]
    for i in range(600):
        x = random_state(rng)
        k = rng.integers(0, 12, 3)
        x[k] = rng.choice(EDGE_SCALARS, 3)
        if i % 2:
            x[8] = thetas[i % len(thetas)]
        if i % 5 == 0:
            x[[6, 10]] = rng.choice([PI, -PI, math.nextafter(PI, 0), math.nextafter(-PI, 0)], 2)
        stamp = EDGE_STAMPS[i % len(EDGE_STAMPS)]
        check_both_ways('odometry', (x,), stamp)
        check_both_ways('measurement', (x[[0, 2, 4, 6, 8, 10]],
                                        np.abs(rng.choice(EDGE_SCALARS, 6))), stamp)
        check_both_ways('rotors', (x[:4], x[4:8]), stamp)
        check_both_ways('control', (x[8:12],), stamp)
        check_both_ways('wind', (x[1:4],), stamp)


def test_theta_at_90_deg_is_the_gimbal_error():
    x = np.zeros(12)
    x[8] = 90 * DEG
    data = w.encode_odometry(x, 0)
    with pytest.raises(MessageError, match='gimbal'):
        w.decode_odometry(data)
    with pytest.raises(MessageError, match='gimbal'):
        c.odometry_to_state(deserialize_message(data, Odometry))


def test_clock_bytes():
    for stamp in EDGE_STAMPS:
        data = w.encode_clock(stamp)
        assert data == serialize_message(c.clock_msg(stamp))
        assert c.raw_stamp_ns(data) == stamp
        fields_equal(deserialize_message(data, Clock), c.clock_msg(stamp))


# --- encoders validate as the builders do ---------------------------------------------------
BAD_VALUES = [[1.0, 2.0], 'abcd', None, 3.0, np.zeros((2, 2)), np.array(['a'] * 12),
              [float('nan')] * 12, [float('inf')] * 12, [-float('inf')] * 12]


@pytest.mark.parametrize('name', sorted(CODECS))
def test_encoders_refuse_what_builders_refuse(name):
    _, build, enc, _, gen = CODECS[name]
    rng = np.random.default_rng(3)
    good = gen(rng)
    cases = []
    for j in range(len(good)):
        n = len(good[j])
        for bad in BAD_VALUES + [[1.0] * (n - 1) + [float('nan')],
                                 [float('inf')] + [0.0] * (n - 1),
                                 [1e308] * n, np.full(n, np.nan), list(range(n + 1))]:
            args = list(good)
            args[j] = bad
            cases.append((tuple(args), 0))
    if name == 'measurement':
        cases.append(((good[0], np.array([1.0, 1.0, -1e-9, 1.0, 1.0, 1.0])), 0))
        cases.append(((good[0], np.array([-0.0] * 6)), 0))       # allowed
    for stamp in (1.0, True, '1', None, STAMP_MAX + 1, STAMP_MIN - 1, np.int64(5),
                  np.float64(1.0), 2 ** 80):
        cases.append((good, stamp))
    cases.append(((np.array([float('nan')] * len(good[0])),) + tuple(good[1:]), 2 ** 80))
    refused = 0
    for args, stamp in cases:
        want = outcome(lambda: serialize_message(call_builder(name, build, args, stamp)))
        got = outcome(lambda: call_builder(name, enc, args, stamp))
        assert got[0] == want[0], (args, stamp, got, want)
        if got[0] == 'err':
            assert got[1] == want[1]
            refused += 1
        else:
            assert_same_bytes(got[1], want[1], CODECS[name][0])
    assert refused >= len(cases) - 4


def test_encode_odometry_child_frames():
    x = random_state(np.random.default_rng(1))
    for frame in ('', 'a', 'abc', 'abcd', 'base_link', 'body_frame_name_that_is_long', 'ü'):
        ours = w.encode_odometry(x, 17, frame)
        theirs = serialize_message(c.state_to_odometry(x, 17, frame))
        assert_same_bytes(ours, theirs, Odometry)
        assert_bits_equal(w.decode_odometry(ours), w.decode_odometry(theirs))
    for bad in (None, 3, b'base_link', 'a\x00b'):
        with pytest.raises(MessageError):
            w.encode_odometry(x, 0, bad)
    assert_same_bytes(w.encode_odometry(x, 3, child_frame='base_link'),
                      serialize_message(c.state_to_odometry(x, 3)), Odometry)


# --- decoders refuse bad data ---------------------------------------------------------------
def sample_payloads():
    rng = np.random.default_rng(11)
    out = {}
    for name, (cls, build, enc, decoders, gen) in CODECS.items():
        args = gen(rng)
        out[name] = (call_builder(name, enc, args, 12345), decoders)
    return out


@pytest.mark.parametrize('name', sorted(CODECS))
def test_truncated_and_extended_payloads(name):
    data, decoders = sample_payloads()[name]
    for _, wdec in decoders:
        wdec(data)
        for n in range(len(data)):
            with pytest.raises(MessageError):
                wdec(data[:n])
        for extra in (1, 2, 3, 4, 7, 8, 16):
            with pytest.raises(MessageError, match='too long'):
                wdec(data + b'\x00' * extra)
        for head in (b'\x00\x00', b'\x01\x00', b'\x00\x03', b'\x01\x01', b'\xff\xff'):
            with pytest.raises(MessageError, match='encapsulation'):
                wdec(head + data[2:])
        # XCDR: the options' low two bits announce trailing padding bytes
        for pad in (1, 2, 3):
            padded = data[:3] + bytes([pad]) + data[4:] + b'\x00' * pad
            assert_bits_equal(wdec(padded), wdec(data))
            with pytest.raises(MessageError, match='too long'):
                wdec(padded + b'\x00')
        for bad in (None, 'abc', 12, [0, 1, 0, 0]):
            with pytest.raises(MessageError):
                wdec(bad)
        assert_bits_equal(wdec(bytearray(data)), wdec(data))
        assert_bits_equal(wdec(memoryview(data)), wdec(data))


@pytest.mark.parametrize('name', sorted(CODECS))
def test_string_lengths_running_off_the_end(name):
    data, decoders = sample_payloads()[name]
    for _, wdec in decoders:
        for length in (len(data), len(data) - 12, 2 ** 31, 2 ** 32 - 1):
            bad = bytearray(data)
            struct.pack_into('<I', bad, 12, length)
            with pytest.raises(MessageError):
                wdec(bytes(bad))
        if name == 'rotors':                  # the names count, one name's length
            for off, v in ((16 + 4, 2 ** 32 - 1), (16 + 4, 5), (16 + 4, 3), (16 + 8, 1000)):
                bad = bytearray(data)
                struct.pack_into('<I', bad, off, v)
                with pytest.raises(MessageError):
                    wdec(bytes(bad))


NONFINITE = [float('nan'), float('inf'), -float('inf')]


def test_nonfinite_and_zero_quaternion_refused_on_decode():
    rng = np.random.default_rng(13)
    cases = []
    for bad in NONFINITE:
        for i in range(13):
            m = c.state_to_odometry(random_state(rng), 1)
            p, o = m.pose.pose.position, m.pose.pose.orientation
            lin, ang = m.twist.twist.linear, m.twist.twist.angular
            obj, attr = [(p, 'x'), (p, 'y'), (p, 'z'), (o, 'x'), (o, 'y'), (o, 'z'), (o, 'w'),
                         (lin, 'x'), (lin, 'y'), (lin, 'z'), (ang, 'x'), (ang, 'y'),
                         (ang, 'z')][i]
            setattr(obj, attr, bad)
            cases.append((m, c.odometry_to_state, w.decode_odometry))
        for i in range(7):
            m = c.measurement_to_msg([1, 2, 3, .1, .2, .3], 1, [1] * 6)
            p, o = m.pose.pose.position, m.pose.pose.orientation
            obj, attr = [(p, 'x'), (p, 'y'), (p, 'z'), (o, 'x'), (o, 'y'), (o, 'z'),
                         (o, 'w')][i]
            setattr(obj, attr, bad)
            cases.append((m, c.msg_to_measurement, w.decode_measurement))
        for i in (0, 7, 14, 21, 28, 35, 1):
            m = c.measurement_to_msg([1, 2, 3, .1, .2, .3], 1, [1] * 6)
            m.pose.covariance[i] = bad
            cases.append((m, c.msg_to_measurement_variances, w.decode_measurement_variances))
        for i in range(4):
            for field in ('velocity', 'effort'):
                m = c.rotors_to_joint_state([1, 2, 3, 4], [5, 6, 7, 8], 1)
                getattr(m, field)[i] = bad
                cases.append((m, c.joint_state_to_rotors, w.decode_rotors))
                cases.append((m, c.joint_state_to_thrusts, w.decode_rotor_thrusts))
            m = c.control_to_wrench([1, 2, 3, 4], 1)
            obj, attr = [(m.wrench.force, 'z'), (m.wrench.torque, 'x'), (m.wrench.torque, 'y'),
                         (m.wrench.torque, 'z')][i]
            setattr(obj, attr, bad)
            cases.append((m, c.wrench_to_control, w.decode_control))
            m = c.control_to_wrench([1, 2, 3, 4], 1)
            m.wrench.force.x = bad                    # ignored by both
            cases.append((m, c.wrench_to_control, w.decode_control))
        for i in range(3):
            m = c.wind_to_msg([1, 2, 3], 1)
            setattr(m.vector, 'xyz'[i], bad)
            cases.append((m, c.msg_to_wind, w.decode_wind))
    for q in ((0.0, 0.0, 0.0, 0.0), (1e-11, 0.0, 0.0, 0.0), (0.0, -0.0, 1e-300, 0.0),
              (1e200, 1e200, 0.0, 0.0), (1e-9, 1e-9, 0.0, 0.0), (1e-10, 0.0, 0.0, 0.0)):
        m = c.state_to_odometry(np.zeros(12), 1)
        o = m.pose.pose.orientation
        o.x, o.y, o.z, o.w = q
        cases.append((m, c.odometry_to_state, w.decode_odometry))
        m = c.measurement_to_msg(np.zeros(6), 1, np.ones(6))
        o = m.pose.pose.orientation
        o.x, o.y, o.z, o.w = q
        cases.append((m, c.msg_to_measurement, w.decode_measurement))
    errors = 0
    for m, cdec, wdec in cases:
        data = serialize_message(m)
        want = outcome(cdec, deserialize_message(data, type(m)))
        assert_same_outcome(outcome(wdec, data), want)
        errors += want[0] == 'err'
    # not errors: per non-finite value, the 8 JointState cases read by the other decoder,
    # 4 force.x and 1 off-diagonal covariance; and 4 tiny but nonzero quaternions
    assert errors == len(cases) - 3 * (8 + 4 + 1) - 4


def joint_state(names, pos, vel, eff, frame=''):
    m = JointState()
    m.header.frame_id = frame
    m.name, m.position, m.velocity, m.effort = list(names), list(pos), list(vel), list(eff)
    return m


def test_joint_state_names_and_lengths():
    rn = ['rotor_1', 'rotor_2', 'rotor_3', 'rotor_4']
    four = [1.0, 2.0, 3.0, 4.0]
    cases = [
        joint_state(rn, [0] * 4, four, four),
        joint_state(rn, [0] * 4, four, four, frame='base_link'),
        joint_state(rn, [9] * 4, four, [5.0, 6.0, 7.0, -0.0], frame='abc'),
        joint_state(['a', 'b', 'c', 'd'], [0] * 4, four, four),
        joint_state(rn[::-1], [0] * 4, four, four),
        joint_state(rn[:3], [0] * 4, four, four),
        joint_state(rn + ['rotor_5'], [0] * 4, four, four),
        joint_state([], [0] * 4, four, four),
        joint_state(['rotor_1 ', 'rotor_2', 'rotor_3', 'rotor_4'], [0] * 4, four, four),
        joint_state(['rotor_1', 'rotor_2', 'rotor_3', 'rotör_4'], [0] * 4, four, four),
        joint_state(rn, [], four, four),
        joint_state(rn, [0] * 4, [], four),
        joint_state(rn, [0] * 4, four, []),
        joint_state(rn, [], [], []),
        joint_state(rn, [0] * 3, four, four),
        joint_state(rn, [0] * 4, four * 2, four),
        joint_state(rn, [0] * 4, four, four[:1]),
        joint_state(rn, [0] * 5, four[:3], four),
    ]
    ok = 0
    for m in cases:
        data = serialize_message(m)      # rclpy may append unused bytes for empty arrays
        for cdec, wdec in ((c.joint_state_to_rotors, w.decode_rotors),
                           (c.joint_state_to_thrusts, w.decode_rotor_thrusts)):
            want = outcome(cdec, deserialize_message(data, JointState))
            assert_same_outcome(outcome(wdec, data), want)
            ok += want[0] == 'ok'
        mask, end = padding_mask(data, JointState)
        exact = data[:end]               # the same message without rclpy's unused tail
        for cdec, wdec in ((c.joint_state_to_rotors, w.decode_rotors),
                           (c.joint_state_to_thrusts, w.decode_rotor_thrusts)):
            assert_same_outcome(outcome(wdec, exact), outcome(cdec, m))
    assert ok == 6


def test_other_frame_strings_decode():
    rng = np.random.default_rng(17)
    frames = ['', 'a', 'ab', 'abc', 'abcd', 'abcdefg', 'odom', 'map', 'world_frame_long_name',
              'ü' * 5]
    for i in range(200):
        x = random_state(rng)
        m = c.state_to_odometry(x, i)
        m.header.frame_id = frames[i % len(frames)]
        m.child_frame_id = frames[(i * 7 + 3) % len(frames)]
        m.pose.covariance[i % 36] = rng.normal()
        m.twist.covariance[(i * 5) % 36] = rng.normal()
        data = serialize_message(m)
        assert_same_outcome(outcome(w.decode_odometry, data),
                            outcome(c.odometry_to_state, deserialize_message(data, Odometry)))
        frame = frames[i % len(frames)]
        for build, cdec, wdec in (
                (lambda: c.measurement_to_msg(x[[0, 2, 4, 6, 8, 10]], i, np.ones(6)),
                 c.msg_to_measurement, w.decode_measurement),
                (lambda: c.measurement_to_msg(x[[0, 2, 4, 6, 8, 10]], i, np.ones(6)),
                 c.msg_to_measurement_variances, w.decode_measurement_variances),
                (lambda: c.control_to_wrench(x[:4], i), c.wrench_to_control, w.decode_control),
                (lambda: c.wind_to_msg(x[:3], i), c.msg_to_wind, w.decode_wind)):
            m = build()
            m.header.frame_id = frame
            data = serialize_message(m)
            assert_same_outcome(outcome(wdec, data), outcome(cdec, deserialize_message(
                data, type(m))))


# --- decode_many ----------------------------------------------------------------------------
@pytest.fixture
def spy(monkeypatch):
    """Counts the calls of the one-by-one fallback of decode_many."""
    calls = []
    real = w._decode_each

    def each(*args):
        calls.append(args[0])
        return real(*args)
    monkeypatch.setattr(w, '_decode_each', each)
    return calls


MANY = [(ODOM, None, w.decode_odometry), (POSE, None, w.decode_measurement),
        (POSE, 'variances', w.decode_measurement_variances), (JOINT, None, w.decode_rotors),
        (JOINT, 'effort', w.decode_rotor_thrusts), (JOINT, 'velocity', w.decode_rotors),
        (WRENCH, None, w.decode_control), (VEC3, None, w.decode_wind),
        (ODOM, 'state', w.decode_odometry)]
TYPE_OF = {ODOM: 'odometry', POSE: 'measurement', JOINT: 'rotors', WRENCH: 'control',
           VEC3: 'wind'}


def many_payloads(type_name, n, seed, via_rclpy=False, edge=False):
    name = TYPE_OF[type_name]
    _, build, enc, _, gen = CODECS[name]
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        args = gen(rng)
        if edge and name == 'odometry':
            x = args[0]
            x[rng.integers(0, 12)] = rng.choice(EDGE_SCALARS)
            if i % 3 == 0:
                x[8] = rng.choice([89.99, -89.99, 89.95, 89.94, 0.0]) * DEG
            if i % 4 == 0:
                x[[6, 10]] = rng.choice([PI, -PI, math.nextafter(-PI, 0)], 2)
        stamp = int(rng.integers(STAMP_MIN, STAMP_MAX))
        if via_rclpy:
            out.append(serialize_message(call_builder(name, build, args, stamp)))
        else:
            out.append(call_builder(name, enc, args, stamp))
    return out


def assert_many_equal(type_name, field, dec, payloads):
    stamps, values = w.decode_many(type_name, payloads, field=field)
    assert stamps.dtype == np.int64 and stamps.shape == (len(payloads),)
    assert values.dtype == np.float64 and values.shape[0] == len(payloads)
    assert stamps.tolist() == [c.raw_stamp_ns(p) for p in payloads]
    want = np.array([dec(p) for p in payloads]).reshape(len(payloads), -1)
    assert_bits_equal(values, want)


@pytest.mark.parametrize('type_name,field,dec', MANY)
def test_decode_many_fast_path(type_name, field, dec, spy):
    for via_rclpy in (False, True):        # rclpy's payloads: garbage padding, still fast
        payloads = many_payloads(type_name, 300, 21, via_rclpy, edge=True)
        assert_many_equal(type_name, field, dec, payloads)
    assert spy == []
    stamps, values = w.decode_many(type_name, [], field=field)
    assert stamps.shape == (0,) and values.shape[0] == 0


@pytest.mark.parametrize('type_name,field,dec', MANY)
def test_decode_many_fallback_path(type_name, field, dec, spy):
    payloads = many_payloads(type_name, 60, 23, via_rclpy=True)
    cls = CODECS[TYPE_OF[type_name]][0]
    mixed = []
    for i, p in enumerate(payloads):
        m = deserialize_message(p, cls)
        m.header.frame_id = ['odom', 'map', 'a_much_longer_frame'][i % 3]
        mixed.append(serialize_message(m))
    assert_many_equal(type_name, field, dec, mixed)
    assert spy == [type_name]
    assert_many_equal(type_name, field, dec, payloads[:5] + [payloads[5] + b''] +
                      [bytearray(payloads[6])])


def test_decode_many_fast_path_vectorised_math_matches_scalar_near_singular():
    """Many angles near the gimbal and +-pi: the vectorised rows equal the scalar ones."""
    rng = np.random.default_rng(29)
    xs = []
    for i in range(2000):
        x = random_state(rng)
        x[8] = rng.choice([1, -1]) * (90 - 10 ** rng.uniform(-6, 1)) * DEG
        x[[6, 10]] += rng.choice([0, PI, -PI])
        xs.append(w.encode_odometry(x, i))
    good = []
    for p in xs:
        try:
            w.decode_odometry(p)
            good.append(p)
        except MessageError:
            pass
    assert len(good) > 1500
    assert_many_equal(ODOM, None, w.decode_odometry, good)
    ys = [w.encode_measurement(np.array([1, 2, 3, a, b, g]), 0, np.ones(6))
          for a, b, g in rng.choice([PI, -PI, math.nextafter(PI, 0), 0.0, -0.0, PI / 2,
                                     -PI / 2, 1e-300], (500, 3))]
    assert_many_equal(POSE, None, w.decode_measurement, ys)


@pytest.mark.parametrize('type_name,field,dec', MANY)
def test_decode_many_names_the_bad_index(type_name, field, dec):
    payloads = many_payloads(type_name, 50, 31)
    bads = [payloads[17][:-1], payloads[17] + b'\x00' * 8, b'\x01\x00' + payloads[17][2:],
            b'', None, 'text']
    nsec = bytearray(payloads[17])
    struct.pack_into('<I', nsec, 8, NS)
    bads.append(bytes(nsec))
    nan = bytearray(payloads[17])
    mask, _ = padding_mask(payloads[17], CODECS[TYPE_OF[type_name]][0])
    # every double of the body set to NaN in turn that the decoder reads
    for off in range(len(nan) - 8, 15, -8):
        if not mask[off]:
            trial = bytearray(payloads[17])
            struct.pack_into('<d', trial, off, float('nan'))
            try:
                dec(bytes(trial))
            except MessageError:
                bads.append(bytes(trial))
                break
    assert len(bads) == 8
    for bad in bads:
        for where in (17, 0, 49):
            trial = list(payloads)
            trial[where] = bad
            with pytest.raises(MessageError, match=rf'message {where}\b'):
                w.decode_many(type_name, trial, field=field)
        trial = list(payloads)
        trial[17] = bad
        trial[40] = bad
        with pytest.raises(MessageError, match=r'message 17\b'):
            w.decode_many(type_name, trial, field=field)


def test_decode_many_gimbal_and_zero_quaternion_index():
    x = np.zeros(12)
    payloads = [w.encode_odometry(x, i) for i in range(30)]
    x[8] = 90 * DEG
    payloads[12] = w.encode_odometry(x, 12)
    with pytest.raises(MessageError, match=r'message 12\b.*gimbal'):
        w.decode_many(ODOM, payloads)
    m = c.state_to_odometry(np.zeros(12), 5)
    m.pose.pose.orientation.w = 0.0
    payloads[7] = serialize_message(m)
    with pytest.raises(MessageError, match=r'message 7\b.*zero norm'):
        w.decode_many(ODOM, payloads)
    meas = [w.encode_measurement(np.zeros(6), i, np.ones(6)) for i in range(5)]
    m = c.measurement_to_msg(np.zeros(6), 3, np.ones(6))
    m.pose.pose.orientation.w = 0.0
    meas[3] = serialize_message(m)
    with pytest.raises(MessageError, match=r'message 3\b.*zero norm'):
        w.decode_many(POSE, meas)


def test_decode_many_bad_arguments():
    with pytest.raises(MessageError, match='no bulk decoder'):
        w.decode_many('std_msgs/msg/String', [])
    with pytest.raises(MessageError, match='no bulk decoder'):
        w.decode_many(ODOM, [], field='effort')
    with pytest.raises(MessageError, match='list of payloads'):
        w.decode_many(ODOM, w.encode_odometry(np.zeros(12), 0))
    stamps, values = w.decode_many(JOINT, iter([w.encode_rotors([1] * 4, [2] * 4, 3)]),
                                   field='effort')
    assert stamps.tolist() == [3] and values.tolist() == [[2.0] * 4]


# --- an independent CDR implementation: rosbags --------------------------------------------
@pytest.fixture(scope='module')
def typestore():
    from rosbags.typesys import Stores, get_typestore
    return get_typestore(Stores.ROS2_JAZZY)


@pytest.mark.parametrize('name', sorted(CODECS))
def test_rosbags_reads_and_rewrites_our_bytes(name, typestore):
    """rosbags (zero padding, like us) deserializes our bytes and serializes them back to
    the very same bytes; its fields equal convert's builder's."""
    cls, build, enc, decoders, gen = CODECS[name]
    type_name = {v: k for k, v in TYPE_OF.items()}[name]
    rng = np.random.default_rng(41)
    for i in range(50):
        args = gen(rng)
        ours = call_builder(name, enc, args, i * 7919 - 100_000)
        theirs = typestore.deserialize_cdr(ours, type_name)
        assert bytes(typestore.serialize_cdr(theirs, type_name)) == ours
        for cdec, wdec in decoders:
            assert_bits_equal(wdec(ours), cdec(theirs))
    clock = w.encode_clock(-7)
    msg = typestore.deserialize_cdr(clock, 'rosgraph_msgs/msg/Clock')
    assert bytes(typestore.serialize_cdr(msg, 'rosgraph_msgs/msg/Clock')) == clock
