"""Tests of quad_msgs_py: topic table, QoS, conversions, stamps, matching, diagnostics.

No DDS: nothing here creates a node or calls rclpy.init (serialization works without it).
Interop: every message type we publish is serialized with rclpy and decoded both by rclpy
and by the independent ``rosbags`` CDR deserializer.
"""
import math
import os
import random
import subprocess
import sys
import textwrap
import time
from fractions import Fraction

import numpy as np
import pytest
import yaml

from rclpy.serialization import deserialize_message, serialize_message
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.duration import Duration

from quad_msgs_py import convert as c
from quad_msgs_py import diagnostics as d
from quad_msgs_py import qos as q
from quad_msgs_py import topics as t
from quad_msgs_py.convert import MessageError
from quad_msgs_py.matching import StampMatcher

PI = math.pi
DEG = PI / 180.0


@pytest.fixture(scope='module')
def typestore():
    from rosbags.typesys import Stores, get_typestore
    return get_typestore(Stores.ROS2_JAZZY)


def angdiff(a, b):
    """Smallest signed difference of two angles."""
    return math.remainder(a - b, 2 * PI)


def random_state(rng, max_theta_deg=89.0):
    return np.array([
        rng.uniform(-50, 50), rng.uniform(-20, 20),
        rng.uniform(-50, 50), rng.uniform(-20, 20),
        rng.uniform(0, 50), rng.uniform(-20, 20),
        rng.uniform(-3 * PI, 3 * PI), rng.uniform(-5, 5),
        rng.uniform(-max_theta_deg, max_theta_deg) * DEG, rng.uniform(-5, 5),
        rng.uniform(-3 * PI, 3 * PI), rng.uniform(-5, 5)])


def assert_states_close(got, want, tol=1e-12):
    got = np.asarray(got)
    assert got.shape == (12,)
    for i in range(12):
        if i in (6, 8, 10):
            assert -PI < got[i] <= PI, f'angle {i} not wrapped: {got[i]}'
            assert abs(angdiff(got[i], want[i])) <= tol, (i, got[i], want[i])
        else:
            assert abs(got[i] - want[i]) <= tol, (i, got[i], want[i])


# ============================================================================ topics
SPEC_TABLE = [
    ('/clock', 'rosgraph_msgs/msg/Clock'),
    ('/quad/truth', 'nav_msgs/msg/Odometry'),
    ('/quad/measurement', 'geometry_msgs/msg/PoseWithCovarianceStamped'),
    ('/quad/wind', 'geometry_msgs/msg/Vector3Stamped'),
    ('/quad/rotor_speeds', 'sensor_msgs/msg/JointState'),
    ('/quad/rotor_cmd', 'sensor_msgs/msg/JointState'),
    ('/quad/control', 'geometry_msgs/msg/WrenchStamped'),
    ('/quad/reference', 'nav_msgs/msg/Odometry'),
    ('/quad/feedback', 'std_msgs/msg/String'),
    ('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray'),
]


def test_topic_constants():
    assert (t.CLOCK, t.TRUTH, t.MEASUREMENT, t.WIND, t.ROTOR_SPEEDS, t.ROTOR_CMD, t.CONTROL,
            t.REFERENCE, t.FEEDBACK, t.DIAGNOSTICS) == tuple(x for x, _ in SPEC_TABLE)
    assert t.SYNC_READY == '/quad/sync/ready'
    assert t.SYNC_PROGRESS == '/quad/sync/recorder_progress'
    assert t.SYNC_END == '/quad/sync/end'
    assert t.WORLD_FRAME == 'odom' and t.BODY_FRAME == 'base_link'
    assert t.ROTOR_NAMES == ('rotor_1', 'rotor_2', 'rotor_3', 'rotor_4')
    assert dict(SPEC_TABLE) == t.MESSAGE_TYPES


def test_message_class_imports_every_type():
    from nav_msgs.msg import Odometry
    assert t.message_class('nav_msgs/msg/Odometry') is Odometry
    for _, ty in SPEC_TABLE:
        cls = t.message_class(ty)
        pkg, _, name = ty.split('/')
        assert cls.__name__ == name and cls.__module__.startswith(pkg + '.msg')
    for bad in ('nav_msgs/Odometry', 'Odometry', '', 'nav_msgs/msg/odometry', None,
                'no_such_pkg_xyz/msg/Foo', 'nav_msgs/msg/NoSuchType'):
        with pytest.raises(ValueError):
            t.message_class(bad)


@pytest.mark.parametrize('name', ['mlnn', 'shlnn', 'smo', 'ekf', 'truth', 'a', 'my_obs2'])
def test_valid_observer_names(name):
    assert t.validate_observer_name(name) == name
    topic = t.estimate_topic(name)
    assert topic == f'/observers/{name}/estimate'
    assert t.observer_from_topic(topic) == name
    assert t.type_of(topic) == 'nav_msgs/msg/Odometry'
    assert q.qos_for(topic) is q.STEP_QOS


@pytest.mark.parametrize('name', ['', 'Mlnn', '1abc', '_x', 'a-b', 'a b', 'a/b', 'measurement',
                                  'reference', None, 3])
def test_invalid_observer_names(name):
    with pytest.raises(ValueError) as err:
        t.validate_observer_name(name)
    assert repr(name) in str(err.value)
    with pytest.raises(ValueError):
        t.estimate_topic(name)


def test_observer_from_topic_rejects_other_topics():
    for topic in ('/quad/truth', '/observers/Mlnn/estimate', '/observers/mlnn/estimate/x',
                  'observers/mlnn/estimate', '/observers//estimate',
                  '/observers/measurement/estimate', None):
        assert t.observer_from_topic(topic) is None
    with pytest.raises(ValueError):
        t.type_of('/quad/nothing')


def test_recorded_and_per_step_topics():
    rec = t.recorded_topics(['smo', 'mlnn', 'truth'])
    assert rec[:8] == SPEC_TABLE[:8]
    assert rec[8:11] == [('/observers/smo/estimate', 'nav_msgs/msg/Odometry'),
                         ('/observers/mlnn/estimate', 'nav_msgs/msg/Odometry'),
                         ('/observers/truth/estimate', 'nav_msgs/msg/Odometry')]
    assert rec[11:] == SPEC_TABLE[8:]
    per = t.per_step_topics(['smo', 'mlnn', 'truth'])
    assert [x for x, _ in per] == [x for x, _ in rec
                                   if x not in ('/quad/feedback', '/diagnostics')]
    assert t.recorded_topics([]) == SPEC_TABLE
    # sync topics are never recorded by default
    assert not {t.SYNC_READY, t.SYNC_PROGRESS, t.SYNC_END} & {x for x, _ in rec}
    for bad in (['smo', 'smo'], ['measurement'], ['Bad'], 'smo'):
        with pytest.raises(ValueError):
            t.recorded_topics(bad)


# ============================================================================ qos
def test_qos_profiles():
    def check(p, depth, durability):
        assert p.history == HistoryPolicy.KEEP_LAST and p.depth == depth
        assert p.reliability == ReliabilityPolicy.RELIABLE
        assert p.durability == durability
    check(q.STEP_QOS, 1000, DurabilityPolicy.VOLATILE)
    check(q.LATCHED_QOS, 64, DurabilityPolicy.TRANSIENT_LOCAL)
    check(q.DIAGNOSTICS_QOS, 1000, DurabilityPolicy.VOLATILE)
    check(q.SYNC_QOS, 10, DurabilityPolicy.VOLATILE)
    for topic, _ in t.per_step_topics(['smo']):
        assert q.qos_for(topic) is q.STEP_QOS, topic
    for topic in (t.FEEDBACK, t.SYNC_READY, t.SYNC_END):
        assert q.qos_for(topic) is q.LATCHED_QOS
    assert q.qos_for(t.DIAGNOSTICS) is q.DIAGNOSTICS_QOS
    assert q.qos_for(t.SYNC_PROGRESS) is q.SYNC_QOS
    for bad in ('/rosout', '/quad/sync/other', '/observers/Bad/estimate'):
        with pytest.raises(ValueError):
            q.qos_for(bad)


INF = {'sec': 9223372036, 'nsec': 854775807}


@pytest.mark.parametrize('profile,hist,depth,rel,dur', [
    (q.STEP_QOS, 'keep_last', 1000, 'reliable', 'volatile'),
    (q.LATCHED_QOS, 'keep_last', 64, 'reliable', 'transient_local'),
    (q.DIAGNOSTICS_QOS, 'keep_last', 1000, 'reliable', 'volatile'),
    (q.SYNC_QOS, 'keep_last', 10, 'reliable', 'volatile'),
])
def test_offered_qos_yaml(profile, hist, depth, rel, dur):
    text = q.offered_qos_yaml(profile)
    data = yaml.safe_load(text)
    assert data == [{
        'history': hist, 'depth': depth, 'reliability': rel, 'durability': dur,
        'deadline': INF, 'lifespan': INF, 'liveliness': 'automatic',
        'liveliness_lease_duration': INF, 'avoid_ros_namespace_conventions': False}]
    assert not text.endswith('\n')      # yaml-cpp's Dump leaves no trailing newline
    # the independent reader's parser of rosbag2 metadata accepts it
    from rosbags.rosbag2.metadata import parse_qos
    from rosbags.interfaces import QosDurability, QosHistory, QosReliability
    (parsed,) = parse_qos(text)
    assert parsed.history == QosHistory[hist.upper()]
    assert parsed.reliability == QosReliability[rel.upper()]
    assert parsed.durability == QosDurability[dur.upper()]
    assert parsed.depth == depth


def test_offered_qos_yaml_finite_durations_and_lists():
    p = QoSProfile(depth=7, reliability=ReliabilityPolicy.BEST_EFFORT,
                   deadline=Duration(seconds=1, nanoseconds=500),
                   lifespan=Duration(nanoseconds=250_000_000))
    (data,) = yaml.safe_load(q.offered_qos_yaml(p))
    assert data['deadline'] == {'sec': 1, 'nsec': 500}
    assert data['lifespan'] == {'sec': 0, 'nsec': 250_000_000}
    assert data['liveliness_lease_duration'] == INF
    assert data['reliability'] == 'best_effort'
    two = yaml.safe_load(q.offered_qos_yaml([q.STEP_QOS, q.LATCHED_QOS]))
    assert [x['durability'] for x in two] == ['volatile', 'transient_local']
    with pytest.raises(ValueError):
        q.offered_qos_yaml([])
    with pytest.raises(ValueError):
        q.offered_qos_yaml(['not a profile'])


# ============================================================================ time
@pytest.mark.parametrize('k,rate', [(0, 200), (1, 200), (3, 200.0), (12345678, 200),
                                    (1, 3), (2, 3), (7, 3.0), (10 ** 7 + 1, 300), (5, 0.3),
                                    (1, 2e9), (3, 2e9), (5, 2e9), (-3, 200), (-1, 3),
                                    (99991, 333.3)])
def test_stamp_ns_exact(k, rate):
    exact = round(Fraction(k) * 10 ** 9 / Fraction(rate))
    got = c.stamp_ns(k, rate)
    assert type(got) is int and got == exact


def test_stamp_ns_values_and_errors():
    assert c.stamp_ns(1, 200) == 5_000_000
    assert c.stamp_ns(200 * 3600, 200) == 3600 * 10 ** 9
    assert c.stamp_ns(1, 3) == 333_333_333 and c.stamp_ns(2, 3) == 666_666_667
    assert c.stamp_ns(1, 2e9) == 0 and c.stamp_ns(3, 2e9) == 2    # half to even
    assert c.stamp_ns(np.int64(4), 200) == 20_000_000
    for k, rate in ((1.0, 200), (True, 200), ('1', 200), (1, 0), (1, -200), (1, math.nan),
                    (1, math.inf), (1, '200'), (1, None)):
        with pytest.raises(MessageError):
            c.stamp_ns(k, rate)


@pytest.mark.parametrize('ns', [0, 1, 999_999_999, 10 ** 9, 5_000_000 * 12345 + 7, -1,
                                -10 ** 9, (2 ** 31 - 1) * 10 ** 9 + 999_999_999,
                                -2 ** 31 * 10 ** 9])
def test_time_msg_round_trip(ns):
    m = c.time_msg(ns)
    assert 0 <= m.nanosec < 10 ** 9
    assert c.time_ns(m) == ns
    assert c.header_ns(c.clock_msg(ns)) == ns
    assert c.header_ns(c.wind_to_msg([0, 0, 0], ns)) == ns


def test_time_errors():
    for bad in (1.5, 1.0, '5', None, True, 2 ** 31 * 10 ** 9, -2 ** 31 * 10 ** 9 - 1):
        with pytest.raises(MessageError):
            c.time_msg(bad)
    with pytest.raises(MessageError):
        c.time_ns(object())
    with pytest.raises(MessageError):
        c.header_ns(object())
    with pytest.raises(MessageError):
        c.state_to_odometry(np.zeros(12), 0.5)


# ============================================================================ angles
@pytest.mark.parametrize('a,want', [
    (0.0, 0.0), (PI, PI), (-PI, PI), (3 * PI, PI), (-3 * PI, PI), (2 * PI, 0.0),
    (-2 * PI, 0.0), (PI / 2, PI / 2), (-PI / 2, -PI / 2), (PI + 0.5, -PI + 0.5),
    (-PI - 0.5, PI - 0.5), (1.0 + 20 * PI, 1.0), (math.nextafter(PI, 4.0), -PI),
    (math.nextafter(-PI, 0.0), math.nextafter(-PI, 0.0)), (-0.0, 0.0), (7, 7 - 2 * PI),
])
def test_wrap_angle_cases(a, want):
    w = c.wrap_angle(a)
    assert -PI < w <= PI, w
    assert abs(angdiff(w, want)) <= 1e-14, (w, want)
    if a in (PI, -PI, 3 * PI, -3 * PI):
        assert w == PI                        # exactly pi, never -pi
    if -PI < a <= PI:
        assert w == a                         # inside: untouched, bit for bit


def test_wrap_angle_random_and_array():
    rng = np.random.default_rng(1)
    a = np.concatenate([rng.uniform(-1e4, 1e4, 20000), [PI, -PI, 3 * PI, -3 * PI, 0.0,
                                                       math.nextafter(-PI, -4.0)]])
    w = c.wrap_angle(a)
    assert w.shape == a.shape
    assert np.all(w > -PI) and np.all(w <= PI)
    assert np.all(np.abs(np.remainder(w - a + PI, 2 * PI) - PI) < 1e-9)
    for ai, wi in zip(a, w):
        assert c.wrap_angle(float(ai)) == wi
    for bad in (math.nan, math.inf, -math.inf, 'x', None):
        with pytest.raises(MessageError):
            c.wrap_angle(bad)
    with pytest.raises(MessageError):
        c.wrap_angle(np.array([0.0, math.nan]))


def Rx(a):
    return np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])


def Ry(a):
    return np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])


def Rz(a):
    return np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])


def quat_matrix(x, y, z, w):
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def test_rotation_convention():
    # yaw 90 deg turns body x (forward) to world y (north), ENU/FLU
    assert np.allclose(c.rotation_matrix(0, 0, PI / 2) @ [1, 0, 0], [0, 1, 0])
    # positive roll turns body y (left) towards world z (up)
    assert np.allclose(c.rotation_matrix(PI / 2, 0, 0) @ [0, 1, 0], [0, 0, 1])
    # positive pitch turns body x (forward) towards world -z (nose down)
    assert np.allclose(c.rotation_matrix(0, PI / 2, 0) @ [1, 0, 0], [0, 0, -1])
    rng = random.Random(2)
    for _ in range(200):
        phi, theta, psi = (rng.uniform(-PI, PI), rng.uniform(-PI / 2, PI / 2),
                           rng.uniform(-PI, PI))
        R = c.rotation_matrix(phi, theta, psi)
        assert R.shape == (3, 3)
        assert np.allclose(R, Rz(psi) @ Ry(theta) @ Rx(phi), atol=1e-15)
        qx, qy, qz, qw = c.euler_to_quaternion(phi, theta, psi)
        assert abs(qx * qx + qy * qy + qz * qz + qw * qw - 1) < 1e-15
        assert np.allclose(quat_matrix(qx, qy, qz, qw), R, atol=1e-15)


def test_quaternion_euler_round_trip():
    rng = random.Random(3)
    for _ in range(5000):
        phi, psi = rng.uniform(-3 * PI, 3 * PI), rng.uniform(-3 * PI, 3 * PI)
        theta = rng.uniform(-89, 89) * DEG
        quat = c.euler_to_quaternion(phi, theta, psi)
        for scale in (1.0, -1.0, 3.7, 1e-6):           # q and -q, unnormalised
            e = c.quaternion_to_euler(*(scale * v for v in quat))
            assert all(-PI < a <= PI for a in e)
            assert abs(angdiff(e[0], phi)) < 1e-12
            assert abs(e[1] - theta) < 1e-12
            assert abs(angdiff(e[2], psi)) < 1e-12
    # exact edge angles: pi and -pi come back as (+-)pi, wrapped into (-pi, pi]
    for phi, psi in ((PI, PI), (-PI, -PI), (PI, 0.0), (0.0, -PI)):
        e = c.quaternion_to_euler(*c.euler_to_quaternion(phi, 0.3, psi))
        assert all(-PI < a <= PI for a in e)
        assert abs(angdiff(e[0], phi)) < 1e-15 and abs(angdiff(e[2], psi)) < 1e-15
    assert c.quaternion_to_euler(0, 0, 0, 1) == (0.0, 0.0, 0.0)


def test_quaternion_errors():
    for bad in ((0, 0, 0, 0), (1e-12, 0, 0, 0), (math.nan, 0, 0, 1), (0, math.inf, 0, 1),
                (None, 0, 0, 1)):
        with pytest.raises(MessageError):
            c.quaternion_to_euler(*bad)
    with pytest.raises(MessageError, match='zero norm'):
        c.quaternion_to_euler(0, 0, 0, 0)
    for bad in ((math.nan, 0, 0), (0, math.inf, 0), ('a', 0, 0)):
        with pytest.raises(MessageError):
            c.euler_to_quaternion(*bad)
        with pytest.raises(MessageError):
            c.rotation_matrix(*bad)


def skew_inv(S):
    return np.array([S[2, 1], S[0, 2], S[1, 0]])


def test_euler_rates_body_rates():
    rng = random.Random(4)
    for _ in range(2000):
        phi, psi = rng.uniform(-PI, PI), rng.uniform(-PI, PI)
        theta = rng.uniform(-89, 89) * DEG
        rates = [rng.uniform(-5, 5) for _ in range(3)]
        pqr = c.euler_rates_to_body_rates(phi, theta, *rates)
        back = c.body_rates_to_euler_rates(phi, theta, *pqr)
        assert np.allclose(back, rates, rtol=0, atol=1e-12)
    # independent definition: skew(omega_body) = R^T dR/dt (central difference)
    for _ in range(50):
        e = np.array([rng.uniform(-PI, PI), rng.uniform(-1.4, 1.4), rng.uniform(-PI, PI)])
        de = np.array([rng.uniform(-2, 2) for _ in range(3)])
        h = 1e-6
        Rdot = (c.rotation_matrix(*(e + h * de)) - c.rotation_matrix(*(e - h * de))) / (2 * h)
        omega = skew_inv(c.rotation_matrix(*e).T @ Rdot)
        assert np.allclose(c.euler_rates_to_body_rates(e[0], e[1], *de), omega, atol=1e-7)
    with pytest.raises(MessageError, match='singular'):
        c.body_rates_to_euler_rates(0.1, PI / 2, 0.1, 0.2, 0.3)
    with pytest.raises(MessageError, match='singular'):
        c.body_rates_to_euler_rates(0.1, -PI / 2, 0.1, 0.2, 0.3)
    c.body_rates_to_euler_rates(0.1, 89.99 * DEG, 0.1, 0.2, 0.3)      # close, still fine
    c.euler_rates_to_body_rates(0.1, PI / 2, 0.1, 0.2, 0.3)           # forward map: fine
    for bad in ((math.nan, 0, 0, 0, 0), (0, 0, math.inf, 0, 0), (0, 0, 0, None, 0)):
        with pytest.raises(MessageError):
            c.euler_rates_to_body_rates(*bad)
        with pytest.raises(MessageError):
            c.body_rates_to_euler_rates(*bad)


# ============================================================================ state <-> Odometry
def test_state_odometry_round_trip():
    rng = random.Random(5)
    for i in range(3000):
        x = random_state(rng)
        msg = c.state_to_odometry(x if i % 2 else list(x), 5_000_000 * i)
        assert_states_close(c.odometry_to_state(msg), x)


def test_state_odometry_fields():
    rng = random.Random(6)
    x = random_state(rng)
    msg = c.state_to_odometry(x, 123_456_789_012)
    assert msg.header.frame_id == 'odom' and msg.child_frame_id == 'base_link'
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (123, 456_789_012)
    p = msg.pose.pose.position
    assert (p.x, p.y, p.z) == (x[0], x[2], x[4])
    R = c.rotation_matrix(x[6], x[8], x[10])
    o = msg.pose.pose.orientation
    assert np.allclose(quat_matrix(o.x, o.y, o.z, o.w), R, atol=1e-14)
    v_body = R.T @ x[[1, 3, 5]]
    lin, ang = msg.twist.twist.linear, msg.twist.twist.angular
    assert np.allclose([lin.x, lin.y, lin.z], v_body, atol=1e-13)
    assert np.allclose([ang.x, ang.y, ang.z],
                       c.euler_rates_to_body_rates(x[6], x[8], x[7], x[9], x[11]), atol=1e-14)
    assert not np.any(msg.pose.covariance) and not np.any(msg.twist.covariance)
    assert c.state_to_odometry(x, 0, child_frame='base_link_ref').child_frame_id == \
        'base_link_ref'
    assert c.header_ns(msg) == 123_456_789_012


@pytest.mark.parametrize('phi,theta,psi', [
    (PI, 0.0, PI), (-PI, 0.0, -PI), (PI, 0.5, -PI), (-PI, -0.5, 0.0), (0.0, 0.0, PI),
    (PI, 89 * DEG, -PI), (-PI, -89 * DEG, PI), (3 * PI, 0.1, -3 * PI), (0.0, 0.0, 0.0),
])
def test_state_odometry_angle_edges(phi, theta, psi):
    x = np.array([1.0, 2.0, 3.0, -4.0, 5.0, 6.0, phi, 0.3, theta, -0.2, psi, 0.1])
    assert_states_close(c.odometry_to_state(c.state_to_odometry(x, 0)), x)


def test_state_odometry_beyond_90_deg():
    """|theta| >= 90 deg is a valid attitude: the message holds the right rotation and body
    rates, and decodes to the equivalent principal-branch Euler triple."""
    rng = random.Random(12)
    extra = [rng.uniform(1.6, 4.6) for _ in range(50)]
    for theta in [PI / 2, -PI / 2, 2.0, -2.5, PI, 3.0] + extra:
        x = random_state(rng)
        x[8] = theta
        msg = c.state_to_odometry(x, 0)
        ang = msg.twist.twist.angular
        assert np.allclose([ang.x, ang.y, ang.z],
                           c.euler_rates_to_body_rates(x[6], x[8], x[7], x[9], x[11]),
                           atol=1e-12)
        o = msg.pose.pose.orientation
        assert np.allclose(quat_matrix(o.x, o.y, o.z, o.w), c.rotation_matrix(x[6], x[8], x[10]),
                           atol=1e-14)
        if abs(math.cos(theta)) < 1e-6:
            continue            # gimbal: Euler rates undefined, decoding raises
        y = c.odometry_to_state(msg)
        assert abs(y[8]) <= PI / 2
        assert np.allclose(c.rotation_matrix(y[6], y[8], y[10]),
                           c.rotation_matrix(x[6], x[8], x[10]), atol=1e-12)
        assert np.allclose(c.euler_rates_to_body_rates(y[6], y[8], y[7], y[9], y[11]),
                           [ang.x, ang.y, ang.z], atol=1e-9)
        assert np.allclose(y[[0, 1, 2, 3, 4, 5]], x[[0, 1, 2, 3, 4, 5]], atol=1e-12)


def test_hover_is_exact():
    x = np.array([1.0, 0, -2.0, 0, 3.0, 0, 0, 0, 0, 0, 0.7, 0])
    got = c.odometry_to_state(c.state_to_odometry(x, 0))
    assert got[6] == 0.0 and got[8] == 0.0 and abs(got[10] - 0.7) < 1e-15
    assert np.all(got[[1, 3, 5, 7, 9, 11]] == 0.0)


@pytest.mark.parametrize('bad', [
    np.zeros(11), np.zeros(13), np.zeros((12, 1)), np.zeros((3, 4)), [0.0] * 11, [],
    np.array([0.0] * 11 + [math.nan]), [0.0] * 5 + [math.inf] + [0.0] * 6,
    [0.0] * 11 + [-math.inf], ['a'] * 12, None, 'abcdefghijkl', np.zeros(12, dtype=complex),
    np.zeros(12, dtype=bool), [None] * 12,
])
def test_state_to_odometry_rejects(bad):
    with pytest.raises(MessageError):
        c.state_to_odometry(bad, 0)


def test_state_to_odometry_error_names_the_element():
    x = [0.0] * 12
    x[7] = math.nan
    with pytest.raises(MessageError, match='element 7'):
        c.state_to_odometry(x, 0)
    with pytest.raises(MessageError, match=r'shape \(12,\)'):
        c.state_to_odometry(np.zeros(13), 0)
    assert issubclass(MessageError, ValueError)


def test_odometry_to_state_rejects():
    good = c.state_to_odometry(np.zeros(12), 0)
    for mutate in (lambda m: setattr(m.pose.pose.position, 'x', math.nan),
                   lambda m: setattr(m.twist.twist.angular, 'z', math.inf),
                   lambda m: setattr(m.pose.pose.orientation, 'w', 0.0),
                   lambda m: setattr(m.pose.pose.orientation, 'x', math.nan)):
        m = deserialize_message(serialize_message(good), type(good))
        mutate(m)
        with pytest.raises(MessageError):
            c.odometry_to_state(m)
    with pytest.raises(MessageError, match='Odometry'):
        c.odometry_to_state(c.clock_msg(0))
    # theta exactly 90 deg: Euler rates undefined
    gimbal = c.state_to_odometry([0, 0, 0, 0, 0, 0, 0.1, 0, PI / 2, 0, 0.2, 0], 0)
    with pytest.raises(MessageError, match='singular'):
        c.odometry_to_state(gimbal)
    # an unnormalised quaternion is normalised, not rejected
    m = deserialize_message(serialize_message(c.state_to_odometry(
        [0, 0, 0, 0, 0, 0, 0.1, 0, 0.2, 0, 0.3, 0], 0)), type(good))
    o = m.pose.pose.orientation
    o.x, o.y, o.z, o.w = 2 * o.x, 2 * o.y, 2 * o.z, 2 * o.w
    assert np.allclose(c.odometry_to_state(m)[[6, 8, 10]], [0.1, 0.2, 0.3], atol=1e-15)


def test_conversion_speed_sanity():
    """Not a benchmark (see the report for numbers): catches order-of-magnitude slips only."""
    x = random_state(random.Random(7))
    msg = c.state_to_odometry(x, 0)
    n = 2000
    t0 = time.perf_counter()
    for _ in range(n):
        c.state_to_odometry(x, 5_000_000)
    t1 = time.perf_counter()
    for _ in range(n):
        c.odometry_to_state(msg)
    t2 = time.perf_counter()
    assert (t1 - t0) / n < 500e-6 and (t2 - t1) / n < 500e-6


# ============================================================================ measurement
def test_measurement_round_trip():
    rng = random.Random(8)
    for _ in range(500):
        y = [rng.uniform(-50, 50) for _ in range(3)] + [
            rng.uniform(-PI, PI), rng.uniform(-89, 89) * DEG, rng.uniform(-PI, PI)]
        var = [rng.uniform(0, 1) for _ in range(6)]
        m = c.measurement_to_msg(np.array(y), 42, var)
        assert m.header.frame_id == 'odom' and c.header_ns(m) == 42
        back = c.msg_to_measurement(m)
        assert back.shape == (6,)
        assert np.allclose(back[:3], y[:3], rtol=0, atol=0)
        for i in (3, 4, 5):
            assert abs(angdiff(back[i], y[i])) < 1e-12
        cov = np.asarray(m.pose.covariance).reshape(6, 6)
        assert np.array_equal(cov, np.diag(var))
        assert np.array_equal(c.msg_to_measurement_variances(m), var)


def test_measurement_rejects():
    good_y, good_v = [0.0] * 6, [0.01] * 6
    for y, v in (([0.0] * 5, good_v), (good_y, [0.01] * 5), ([math.nan] + [0.0] * 5, good_v),
                 (good_y, [0.01] * 5 + [math.inf]), (good_y, [0.01] * 5 + [-1.0]),
                 (np.zeros(7), good_v), (None, good_v)):
        with pytest.raises(MessageError):
            c.measurement_to_msg(y, 0, v)
    m = c.measurement_to_msg(good_y, 0, good_v)
    m.pose.pose.orientation.w = 0.0
    with pytest.raises(MessageError):
        c.msg_to_measurement(m)
    m = c.measurement_to_msg(good_y, 0, good_v)
    m.pose.pose.position.y = math.nan
    with pytest.raises(MessageError):
        c.msg_to_measurement(m)
    with pytest.raises(MessageError):
        c.msg_to_measurement(c.clock_msg(0))


# ============================================================================ rotors
def test_joint_state_round_trip():
    omega, thrust = [400.0, 410.5, 395.25, 402.0], [1.5, 1.6, 1.4, 1.55]
    m = c.rotors_to_joint_state(np.array(omega), thrust, 5_000_000)
    assert list(m.name) == ['rotor_1', 'rotor_2', 'rotor_3', 'rotor_4']
    assert list(m.position) == [0.0] * 4
    assert list(m.velocity) == omega and list(m.effort) == thrust
    assert c.header_ns(m) == 5_000_000
    assert np.array_equal(c.joint_state_to_rotors(m), omega)
    assert np.array_equal(c.joint_state_to_thrusts(m), thrust)
    m2 = c.rotors_to_joint_state(omega, thrust, 0)
    m2.position[0] = 1.0
    assert list(c.rotors_to_joint_state(omega, thrust, 0).position) == [0.0] * 4   # no sharing


def test_joint_state_rejects():
    omega, thrust = [400.0] * 4, [1.5] * 4
    for o, th in (([400.0] * 3, thrust), (omega, [1.5] * 5), ([math.nan] + [1.0] * 3, thrust),
                  (omega, [math.inf] * 4), (np.zeros((2, 2)), thrust)):
        with pytest.raises(MessageError):
            c.rotors_to_joint_state(o, th, 0)

    def mutated(fn):
        m = c.rotors_to_joint_state(omega, thrust, 0)
        fn(m)
        return m
    bad_msgs = [
        mutated(lambda m: setattr(m, 'name', ['rotor_2', 'rotor_1', 'rotor_3', 'rotor_4'])),
        mutated(lambda m: setattr(m, 'name', ['rotor_1', 'rotor_2', 'rotor_3'])),
        mutated(lambda m: setattr(m, 'name', ['rotor_1', 'rotor_2', 'rotor_3', 'rotor_4', 'x'])),
        mutated(lambda m: setattr(m, 'name', ['m1', 'm2', 'm3', 'm4'])),
        mutated(lambda m: setattr(m, 'velocity', [400.0] * 3)),
        mutated(lambda m: setattr(m, 'position', [])),
        mutated(lambda m: setattr(m, 'effort', [])),
        mutated(lambda m: setattr(m, 'velocity', [400.0, math.nan, 400.0, 400.0])),
    ]
    for m in bad_msgs:
        with pytest.raises(MessageError):
            c.joint_state_to_rotors(m)
    with pytest.raises(MessageError, match='names'):
        c.joint_state_to_rotors(bad_msgs[0])
    with pytest.raises(MessageError):
        c.joint_state_to_thrusts(
            mutated(lambda m: setattr(m, 'effort', [1.0, 1.0, math.inf, 1.0])))
    with pytest.raises(MessageError):
        c.joint_state_to_rotors(c.clock_msg(0))


# ============================================================================ control, wind, clock
def test_wrench_wind_clock():
    u = [9.81 * 1.2, 0.01, -0.02, 0.003]
    m = c.control_to_wrench(np.array(u), 77)
    assert m.header.frame_id == 'base_link' and c.header_ns(m) == 77
    w = m.wrench
    assert (w.force.x, w.force.y, w.force.z) == (0.0, 0.0, u[0])
    assert (w.torque.x, w.torque.y, w.torque.z) == tuple(u[1:])
    assert np.array_equal(c.wrench_to_control(m), u)
    v = c.wind_to_msg((1.0, -2.0, 0.5), 78)
    assert v.header.frame_id == 'odom' and c.header_ns(v) == 78
    assert np.array_equal(c.msg_to_wind(v), [1.0, -2.0, 0.5])
    clk = c.clock_msg(10 ** 9 + 3)
    assert (clk.clock.sec, clk.clock.nanosec) == (1, 3)
    for bad in ([1.0] * 3, [1.0] * 5, [math.nan] * 4, None):
        with pytest.raises(MessageError):
            c.control_to_wrench(bad, 0)
    for bad in ([1.0] * 2, [1.0] * 4, [0.0, math.inf, 0.0]):
        with pytest.raises(MessageError):
            c.wind_to_msg(bad, 0)
    m.wrench.torque.y = math.nan
    with pytest.raises(MessageError):
        c.wrench_to_control(m)
    v.vector.x = math.inf
    with pytest.raises(MessageError):
        c.msg_to_wind(v)
    with pytest.raises(MessageError):
        c.clock_msg(1.5)


# ============================================================================ serialization
def sample_messages():
    """(type name, message) for every type of the topic table, built by our converters."""
    rng = random.Random(9)
    x = random_state(rng)
    return [
        ('rosgraph_msgs/msg/Clock', c.clock_msg(2_147_483_647 * 10 ** 9 + 999_999_999)),
        ('nav_msgs/msg/Odometry', c.state_to_odometry(x, 123_456_789_123)),
        ('nav_msgs/msg/Odometry', c.state_to_odometry(x, 5, child_frame='base_link_ref')),
        ('geometry_msgs/msg/PoseWithCovarianceStamped',
         c.measurement_to_msg([1.0, 2.0, 3.0, 0.1, -0.2, 3.0], 999_999_999,
                              [1e-4] * 3 + [1e-5] * 3)),
        ('geometry_msgs/msg/Vector3Stamped', c.wind_to_msg([1.5, -0.5, 0.25], 10 ** 9)),
        ('sensor_msgs/msg/JointState',
         c.rotors_to_joint_state([400.0, 401.0, 402.0, 403.0], [1.0, 1.1, 1.2, 1.3], 7)),
        ('geometry_msgs/msg/WrenchStamped', c.control_to_wrench([11.8, 0.1, -0.1, 0.01], 8)),
        ('std_msgs/msg/String', t.message_class('std_msgs/msg/String')(data='mlnn')),
        ('diagnostic_msgs/msg/DiagnosticArray', d.diagnostic_array(3 * 10 ** 9, [
            d.event_status('plant', 'timeout', 3 * 10 ** 9, 'controller silent 2.0 s'),
            d.event_status('controller', 'diverged', 3 * 10 ** 9 + 5, ''),
            d.health_status('smo', {'gain': 0.5, 'steps': 12, 'mode': 'sliding'})])),
        ('diagnostic_msgs/msg/DiagnosticArray', d.diagnostic_array(0, [])),
    ]


def test_every_table_type_has_a_sample():
    assert {ty for ty, _ in sample_messages()} == set(t.MESSAGE_TYPES.values())


def assert_same(ours, theirs, path='msg'):
    """Field-by-field comparison of an rclpy message with a rosbags-decoded object."""
    if hasattr(ours, 'get_fields_and_field_types'):
        for field in ours.get_fields_and_field_types():
            assert_same(getattr(ours, field), getattr(theirs, field), f'{path}.{field}')
    elif isinstance(ours, bytes):               # byte fields (DiagnosticStatus.level)
        assert list(ours) == [theirs] if isinstance(theirs, int) else ours == theirs, path
    elif isinstance(ours, str):
        assert ours == theirs, path
    elif hasattr(ours, '__len__'):
        assert len(ours) == len(theirs), path
        for i, (a, b) in enumerate(zip(ours, theirs)):
            assert_same(a, b, f'{path}[{i}]')
    else:
        assert ours == theirs, (path, ours, theirs)


@pytest.mark.parametrize('i', range(len(sample_messages())))
def test_serialization_interop(i, typestore):
    type_name, msg = sample_messages()[i]
    cls = t.message_class(type_name)
    assert isinstance(msg, cls)
    data = serialize_message(msg)
    # rclpy round trip
    back = deserialize_message(data, cls)
    assert back == msg
    # the independent reader decodes the same bytes to the same fields
    theirs = typestore.deserialize_cdr(data, type_name)
    assert_same(msg, theirs)
    # and what it writes, rclpy reads back to the same message
    assert deserialize_message(bytes(typestore.serialize_cdr(theirs, type_name)), cls) == msg
    # the stamp straight from the bytes
    if type_name != 'std_msgs/msg/String':
        assert c.raw_stamp_ns(data) == c.header_ns(msg)
        assert c.raw_stamp_ns(memoryview(data)) == c.header_ns(msg)
        assert c.raw_stamp_ns(bytearray(data)) == c.header_ns(msg)


def test_decoders_accept_rosbags_objects(typestore):
    """The scorer may read bags with rosbags: decoders must give the same numbers."""
    for type_name, msg in sample_messages():
        theirs = typestore.deserialize_cdr(serialize_message(msg), type_name)
        fns = {'nav_msgs/msg/Odometry': [c.odometry_to_state],
               'geometry_msgs/msg/PoseWithCovarianceStamped': [
                   c.msg_to_measurement, c.msg_to_measurement_variances],
               'sensor_msgs/msg/JointState': [c.joint_state_to_rotors, c.joint_state_to_thrusts],
               'geometry_msgs/msg/WrenchStamped': [c.wrench_to_control],
               'geometry_msgs/msg/Vector3Stamped': [c.msg_to_wind]}.get(type_name, [])
        for fn in fns:
            assert np.array_equal(fn(theirs), fn(msg)), (type_name, fn.__name__)
        if type_name != 'std_msgs/msg/String':
            assert c.header_ns(theirs) == c.header_ns(msg)
        if type_name == 'diagnostic_msgs/msg/DiagnosticArray':
            assert [d.parse_event(s) for s in theirs.status] == \
                [d.parse_event(s) for s in msg.status]
            assert [d.parse_health(s) for s in theirs.status] == \
                [d.parse_health(s) for s in msg.status]


@pytest.mark.parametrize('ns', [0, 1, 999_999_999, 10 ** 9, 123_456_789_012, -1, -5 * 10 ** 9,
                                -2 ** 31 * 10 ** 9, (2 ** 31 - 1) * 10 ** 9 + 999_999_999])
def test_raw_stamp_ns_every_type(ns, typestore):
    msgs = [c.clock_msg(ns), c.state_to_odometry(np.zeros(12), ns),
            c.measurement_to_msg(np.zeros(6), ns, np.ones(6)), c.wind_to_msg(np.zeros(3), ns),
            c.rotors_to_joint_state(np.zeros(4), np.zeros(4), ns),
            c.control_to_wrench(np.zeros(4), ns), d.diagnostic_array(ns, [])]
    for m in msgs:
        data = serialize_message(m)
        assert c.raw_stamp_ns(data) == ns, type(m).__name__
        assert c.time_ns(typestore.deserialize_cdr(data, _type_name(m)).header.stamp
                         if hasattr(m, 'header') else
                         typestore.deserialize_cdr(data, _type_name(m)).clock) == ns


def _type_name(msg):
    mod = type(msg).__module__.split('.')
    return f'{mod[0]}/msg/{type(msg).__name__}'


def test_raw_stamp_ns_errors():
    data = serialize_message(c.clock_msg(5))
    assert len(data) >= 12
    for bad in (b'', data[:4], data[:11]):
        with pytest.raises(MessageError, match='short'):
            c.raw_stamp_ns(bad)
    with pytest.raises(MessageError, match='encapsulation'):
        c.raw_stamp_ns(b'\x00\x00' + data[2:])        # big-endian CDR
    with pytest.raises(MessageError, match='encapsulation'):
        c.raw_stamp_ns(b'\x00\x03' + data[2:])        # parameter-list CDR
    with pytest.raises(MessageError, match='nanosec'):
        c.raw_stamp_ns(data[:8] + (10 ** 9).to_bytes(4, 'little') + data[12:])


def test_field_checks_enabled():
    """With ROS_PYTHON_CHECK_FIELDS=1 rclpy type-checks every field we set: still fine."""
    code = textwrap.dedent('''
        import numpy as np
        from rclpy.serialization import serialize_message
        from quad_msgs_py import convert as c, diagnostics as d
        assert c.Odometry()._check_fields
        ms = [c.state_to_odometry(np.arange(12) * 0.1, 5), c.state_to_odometry(list(range(12)), 5),
              c.measurement_to_msg(np.arange(6) * 0.1, 5, [1] * 6),
              c.rotors_to_joint_state(np.arange(4), [1, 2, 3, 4], 5),
              c.control_to_wrench([1, 2, 3, 4], 5), c.wind_to_msg(np.arange(3), 5),
              c.clock_msg(5), d.diagnostic_array(5, [d.event_status('n', 'late', 5, 'x'),
                                                     d.health_status('n', {'a': 1.5, 'b': 2},
                                                                     level=1)])]
        for m in ms:
            serialize_message(m)
        print('ok')
    ''')
    env = dict(os.environ, ROS_PYTHON_CHECK_FIELDS='1')
    out = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == 'ok'


# ============================================================================ matching
def test_matcher_first_wins_and_missing():
    m = StampMatcher(capacity=10)
    assert m.put('y', 5, 'first') is True
    assert m.put('y', 5, 'second') is False
    assert m.duplicates == 1
    assert m.get('y', 5) == 'first'
    assert m.has('y', 5) and not m.has('y', 6) and not m.has('u', 5)
    assert m.get('u', 5, 'dflt') == 'dflt' and m.get('y', 6) is None
    assert m.missing(['y', 'u', 'e'], 5) == ['u', 'e']
    m.put('u', 5, None)                       # None is a value, not absence
    assert m.has('u', 5) and m.missing(['y', 'u'], 5) == []
    assert m.pop('y', 5) == 'first' and not m.has('y', 5)
    assert m.put('y', 5, 'again') is True     # after pop, a new value may come
    m.remove_key('u')
    assert m.missing(['u'], 5) == ['u'] and 'u' not in m.keys()


def test_matcher_capacity_drops_oldest():
    m = StampMatcher(capacity=3)
    for s in range(6):
        assert m.put('k', s, s)
    assert m.stamps('k') == [3, 4, 5] and m.drops == 3 and len(m) == 3
    m.put('j', 0, 0)
    assert len(m) == 4 and m.drops == 3      # per-key bound
    for bad in (0, -1, 1.5, True, None):
        with pytest.raises(ValueError):
            StampMatcher(capacity=bad)


def test_matcher_discard_before():
    m = StampMatcher(capacity=100)
    for s in range(10):
        m.put('a', s * 5, s)
        m.put('b', s * 5, s)
    assert m.discard_before(25) == 10
    assert m.stamps('a') == [25, 30, 35, 40, 45]
    # out of order arrival: 60, 70, 65 -> discard must still be exact
    m2 = StampMatcher()
    for s in (10, 12, 11, 3):
        m2.put('k', s, s)
    assert m2.discard_before(5) == 1
    assert m2.stamps('k') == [10, 11, 12]
    assert m2.discard_before(12) == 2
    assert m2.stamps('k') == [12]
    m2.put('k', 13, 13)
    assert m2.discard_before(14) == 2 and len(m2) == 0


def test_matcher_is_fast():
    m = StampMatcher(capacity=1000)
    keys = [f'obs{i}' for i in range(8)]
    t0 = time.perf_counter()
    for k in range(20000):
        s = k * 5_000_000
        for key in keys:
            m.put(key, s, k)
        assert not m.missing(keys, s)
        if k % 10 == 0:
            m.discard_before(s - 50_000_000)
    dt = time.perf_counter() - t0
    assert len(m) <= 8 * 20 and m.drops == 0
    assert dt < 10.0          # 180k operations; O(n) per op would take far longer


# ============================================================================ diagnostics
@pytest.mark.parametrize('kind', d.EVENT_KINDS)
def test_event_round_trip(kind):
    s = d.event_status('controller', kind, 12_345_678_901, f'detail of {kind}')
    assert s.name == 'controller: event'
    assert s.message == kind
    assert s.level == (d.ERROR if kind in ('diverged', 'nan') else d.WARN)
    keys = [kv.key for kv in s.values]
    assert {'kind', 't', 'detail'} <= set(keys)
    ev = d.parse_event(s)
    assert ev == {'t': 12.345678901, 't_ns': 12_345_678_901, 'kind': kind,
                  'detail': f'detail of {kind}', 'node': 'controller'}
    back = deserialize_message(serialize_message(d.diagnostic_array(0, [s])),
                               t.message_class('diagnostic_msgs/msg/DiagnosticArray'))
    assert d.parse_event(back.status[0]) == ev


def test_event_errors_and_non_events():
    for args in (('n', 'exploded', 0, ''), ('n', 'timeout', 0.5, ''), ('', 'timeout', 0, ''),
                 ('a: b', 'timeout', 0, ''), ('n', 'timeout', 0, 5)):
        with pytest.raises(ValueError):
            d.event_status(*args)
    assert d.parse_event(d.health_status('plant', {'rtf': 2.0})) is None
    from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
    assert d.parse_event(DiagnosticStatus(name='other: thing')) is None
    assert d.parse_event(DiagnosticStatus(name='x: event')) is None            # no values
    assert d.parse_event(DiagnosticStatus(name='x: event', values=[
        KeyValue(key='kind', value='timeout'), KeyValue(key='t', value='abc')])) is None
    legacy = d.parse_event(DiagnosticStatus(name='x: event', values=[
        KeyValue(key='kind', value='switch'), KeyValue(key='t', value='1.5')]))
    assert legacy == {'t': 1.5, 't_ns': 1_500_000_000, 'kind': 'switch', 'detail': '',
                      'node': 'x'}


def test_health_status():
    s = d.health_status('mlnn', {'w_norm': 0.1 + 0.2, 'steps': 7, 'ok': True, 'mode': 'x',
                                 'np': np.float64(2.5), 'ni': np.int64(3),
                                 'f32': np.float32(0.5)}, level=d.WARN, message='slow')
    assert s.name == 'mlnn: health' and s.level == d.WARN and s.message == 'slow'
    h = d.parse_health(s)
    assert h['node'] == 'mlnn' and h['level'] == 1
    assert float(h['values']['w_norm']) == 0.1 + 0.2          # exact round trip
    assert h['values'] == {'w_norm': repr(0.1 + 0.2), 'steps': '7', 'ok': 'true', 'mode': 'x',
                           'np': '2.5', 'ni': '3', 'f32': '0.5'}
    assert d.health_status('n', {}, level=2).level == d.ERROR
    for bad in (dict(level=7), dict(level=b'\x09'), dict(level='OK'), dict(message=3)):
        with pytest.raises(ValueError):
            d.health_status('n', {}, **bad)
    with pytest.raises(ValueError):
        d.health_status('n', {'a': [1, 2]})
    with pytest.raises(ValueError):
        d.health_status('n', {3: 1.0})
    assert d.parse_health(d.event_status('n', 'late', 0, '')) is None


def test_diagnostic_array():
    a = d.diagnostic_array(2 * 10 ** 9 + 1, [d.health_status('plant', {'k': 1})])
    assert c.header_ns(a) == 2 * 10 ** 9 + 1 and len(a.status) == 1
    with pytest.raises(MessageError):
        d.diagnostic_array(0, ['not a status'])
    with pytest.raises(MessageError):
        d.diagnostic_array(0.5, [])


def test_latched_readers_hold_every_nodes_announcement():
    """/quad/sync/ready has one writer per node and a keyless topic keeps one history for
    all of them: a reader shallower than the number of announcing nodes loses
    announcements that arrive together (that hung 2 of 8 launches at startup)."""
    from quad_msgs_py.graph import graph_plan, nodes_that_announce
    observers = ['smo', 'mlnn', 'shlnn', 'ekf', 'truth'] + [f'user_{i}' for i in range(20)]
    announcing = nodes_that_announce(graph_plan(observers, 'smo'))
    assert q.qos_for(t.SYNC_READY).depth >= len(announcing)
