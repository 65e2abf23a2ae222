"""quad_bringup.record.bag: rosbag2-compatible MCAP bags, checked with independent readers.

No DDS: messages are built with the rclpy message classes and serialized with
rclpy.serialization (no rclpy.init). Readers used as referees: rosbags (its own CDR
deserializer and typestore, built only from the schemas stored in the bag), mcap_ros2's
decoder, and mcap's record parsers.
"""

from __future__ import annotations

import array
import io
import json
import math
import os
import random
import shutil
import signal
import struct
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseWithCovarianceStamped, Vector3Stamped, WrenchStamped
from mcap.reader import make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from mcap_ros2.decoder import DecoderFactory
from nav_msgs.msg import Odometry
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Reader as RosbagsReader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from quad_bringup.record import bag as bagmod
from quad_bringup.record.bag import (
    BagError,
    BagWriter,
    message_definition,
    open_bag,
    qos_yaml,
    recover,
    type_hash,
)

RATE = 200
SEP = '\n' + '=' * 80 + '\n'
SPEC_TYPES = {
    '/clock': 'rosgraph_msgs/msg/Clock',
    '/quad/truth': 'nav_msgs/msg/Odometry',
    '/quad/measurement': 'geometry_msgs/msg/PoseWithCovarianceStamped',
    '/quad/wind': 'geometry_msgs/msg/Vector3Stamped',
    '/quad/rotor_speeds': 'sensor_msgs/msg/JointState',
    '/quad/rotor_cmd': 'sensor_msgs/msg/JointState',
    '/quad/control': 'geometry_msgs/msg/WrenchStamped',
    '/quad/reference': 'nav_msgs/msg/Odometry',
    '/observers/ekf/estimate': 'nav_msgs/msg/Odometry',
    '/quad/feedback': 'std_msgs/msg/String',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
}
CONFIG = {'case': 'A', 'seed': 7, 'rate_hz': RATE, 'observers': ['ekf', 'smo'],
          'gains': {'k': [1.0, 2.5]}, 'note': 'unicode ok: \u00e9\u03c9'}


def stamp_ns(k: int) -> int:
    return round(k * 1e9 / RATE)


def to_time(ns: int) -> Time:
    return Time(sec=ns // 10**9, nanosec=ns % 10**9)


# ------------------------------------------------------------------------- messages

def make_messages(k: int) -> dict[str, object]:
    """One step's messages, every field that matters set to a step-dependent value."""
    ns = stamp_ns(k)
    t = to_time(ns)
    x = 0.001 * k + 1.0 / 3.0  # not exactly representable in decimal: exercises floats

    clock = Clock()
    clock.clock = t

    def odom(frame_child: str, scale: float) -> Odometry:
        m = Odometry()
        m.header.stamp = t
        m.header.frame_id = 'odom'
        m.child_frame_id = frame_child
        p = m.pose.pose
        p.position.x, p.position.y, p.position.z = scale * x, -2.0 * x, 10.0 + x
        q = [math.cos(x / 2), 0.1 * math.sin(x), -0.2, math.sin(x / 2)]
        n = math.sqrt(sum(v * v for v in q))
        p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = (
            q[1] / n, q[2] / n, q[3] / n, q[0] / n)
        m.pose.covariance = np.arange(36, dtype=float) * x
        tw = m.twist.twist
        tw.linear.x, tw.linear.y, tw.linear.z = x, 2 * x, -3 * x
        tw.angular.x, tw.angular.y, tw.angular.z = 0.5 * x, -x, 1e-300
        m.twist.covariance = np.linspace(-1, 1, 36) * (k + 1)
        return m

    meas = PoseWithCovarianceStamped()
    meas.header.stamp = t
    meas.header.frame_id = 'odom'
    meas.pose.pose.position.x = x + 0.01
    meas.pose.pose.orientation.w = 1.0
    meas.pose.covariance = np.diag(np.arange(1, 7, dtype=float) * 1e-4).ravel()

    wind = Vector3Stamped()
    wind.header.stamp = t
    wind.header.frame_id = 'odom'
    wind.vector.x, wind.vector.y, wind.vector.z = math.sin(x), math.cos(x), -0.0

    def joints(base: float) -> JointState:
        m = JointState()
        m.header.stamp = t
        m.header.frame_id = 'base_link'
        m.name = [f'rotor_{i}' for i in range(1, 5)]
        m.position = [0.0] * 4
        m.velocity = [base + 10 * i + x for i in range(4)]
        m.effort = [0.25 * (base + i) for i in range(4)]
        return m

    control = WrenchStamped()
    control.header.stamp = t
    control.header.frame_id = 'base_link'
    control.wrench.force.z = 9.81 * 0.65 + x
    control.wrench.torque.x, control.wrench.torque.y, control.wrench.torque.z = (
        0.01 * x, -0.02 * x, 0.003)

    return {
        '/clock': clock,
        '/quad/truth': odom('base_link', 1.0),
        '/quad/measurement': meas,
        '/quad/wind': wind,
        '/quad/rotor_speeds': joints(400.0),
        '/quad/rotor_cmd': joints(401.0),
        '/quad/control': control,
        '/quad/reference': odom('base_link_ref', 0.5),
    }


def make_diagnostics(k: int) -> DiagnosticArray:
    arr = DiagnosticArray()
    arr.header.stamp = to_time(stamp_ns(k))
    for level, name in ((DiagnosticStatus.OK, 'plant'), (DiagnosticStatus.WARN, 'ekf')):
        st = DiagnosticStatus()
        st.level = level
        st.name = name
        st.message = f'step {k}'
        st.hardware_id = 'sim'
        st.values = [KeyValue(key='innovation', value=f'{0.1 * k:.6f}'),
                     KeyValue(key='events', value='timeout,fallback')]
        arr.status.append(st)
    return arr


def plain(value, template):
    """A comparable structure of a message from any of the three libraries, walking the
    fields of the rclpy ``template`` (field names agree across rclpy, rosbags, mcap_ros2)."""
    if hasattr(template, 'get_fields_and_field_types'):
        return {name: plain(getattr(value, name), getattr(template, name))
                for name in template.get_fields_and_field_types()}
    if isinstance(template, bytes) and len(template) == 1:  # rclpy 'byte' field
        return value[0] if isinstance(value, (bytes, bytearray)) else int(value)
    if isinstance(template, str):
        return str(value)
    if isinstance(template, (list, tuple, array.array, np.ndarray)):
        items = list(value)
        tmpl = list(template)
        assert len(items) == len(tmpl), (items, tmpl)
        return [plain(v, t) for v, t in zip(items, tmpl)]
    if isinstance(template, bool):
        return bool(value)
    if isinstance(template, (int, np.integer)):
        return int(value)
    if isinstance(template, (float, np.floating)):
        return float(value)
    raise TypeError(f'unhandled field value {template!r}')


# ------------------------------------------------------------------------- fixtures

QOS_RELIABLE = qos_yaml()
QOS_CLOCK = qos_yaml({'reliability': 'best_effort', 'depth': 1})
QOS_LATCHED = qos_yaml({'durability': 'transient_local', 'depth': 1})

STEPS = 60


@pytest.fixture(scope='module')
def full_bag(tmp_path_factory):
    """A finished bag with every graph message type, one mid-flight topic and a metadata
    record; returns (bag_dir, expected) where expected[topic] = [(t_ns, msg, data), ...]."""
    bag_dir = tmp_path_factory.mktemp('full') / 'flight'
    expected: dict[str, list] = {topic: [] for topic in SPEC_TYPES}
    with BagWriter(bag_dir) as w:
        for topic, type_name in SPEC_TYPES.items():
            if topic == '/observers/ekf/estimate':
                continue  # joins mid-flight
            qos = {'/clock': QOS_CLOCK, '/quad/feedback': QOS_LATCHED}.get(topic, QOS_RELIABLE)
            w.add_topic(topic, type_name, qos)
        w.add_metadata('quad_run', {'config': json.dumps(CONFIG)})

        def put(topic, t, msg):
            data = serialize_message(msg)
            w.write(topic, data, t)
            expected[topic].append((t, msg, data))

        put('/quad/feedback', 0, String(data='smo'))
        for k in range(STEPS):
            t = stamp_ns(k)
            for topic, msg in make_messages(k).items():
                put(topic, t, msg)
            if k == 20:
                assert w.add_topic('/observers/ekf/estimate', 'nav_msgs/msg/Odometry',
                                   QOS_RELIABLE) > 0
            if k >= 20:
                est = make_messages(k)['/quad/truth']
                est.child_frame_id = 'ekf'
                put('/observers/ekf/estimate', t, est)
            if k % 20 == 0:
                put('/diagnostics', t, make_diagnostics(k))
        put('/quad/feedback', stamp_ns(STEPS - 1), String(data='ekf'))
        counts = w.message_counts
    assert counts == {topic: len(v) for topic, v in expected.items()}
    return bag_dir, expected


def mcap_file(bag_dir: Path) -> Path:
    files = list(bag_dir.glob('*.mcap'))
    assert len(files) == 1, files
    return files[0]


# ------------------------------------------------------------------------- definitions

def test_message_definition_format_and_dependencies():
    text = message_definition('nav_msgs/msg/Odometry')
    share = Path(sys.prefix) / 'share'
    root = (share / 'nav_msgs/msg/Odometry.msg').read_text()
    assert text.startswith(root + SEP + 'MSG: ')
    parts = text.split(SEP)
    assert parts[0] == root
    names = [p.split('\n', 1)[0] for p in parts[1:]]
    assert all(n.startswith('MSG: ') for n in names)
    names = [n[5:] for n in names]
    assert len(names) == len(set(names)), 'each dependency exactly once'
    assert set(names) == {
        'std_msgs/Header', 'builtin_interfaces/Time', 'geometry_msgs/PoseWithCovariance',
        'geometry_msgs/Pose', 'geometry_msgs/Point', 'geometry_msgs/Quaternion',
        'geometry_msgs/TwistWithCovariance', 'geometry_msgs/Twist', 'geometry_msgs/Vector3'}
    for part, name in zip(parts[1:], names):
        pkg, typ = name.split('/')
        assert part == f'MSG: {name}\n' + (share / pkg / 'msg' / f'{typ}.msg').read_text()
    # rosbag2 order: depth first, dependencies sorted by name
    assert names[:4] == ['geometry_msgs/PoseWithCovariance', 'geometry_msgs/Pose',
                         'geometry_msgs/Point', 'geometry_msgs/Quaternion']
    assert message_definition('std_msgs/msg/String') == (share / 'std_msgs/msg/String.msg'
                                                         ).read_text()
    assert message_definition('nav_msgs/Odometry') is text  # short form, cached


@pytest.mark.parametrize('type_name', sorted(set(SPEC_TYPES.values())))
def test_definition_and_hash_agree_with_rosbags(type_name):
    """rosbags computes the RIHS01 hash from our schema text alone: it matches the hash
    rosidl generated only if every dependency is present and correct."""
    h = type_hash(type_name)
    assert h.startswith('RIHS01_') and len(h) == 7 + 64
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(message_definition(type_name), type_name))
    assert store.hash_rihs01(type_name) == h
    assert get_typestore(Stores.ROS2_JAZZY).hash_rihs01(type_name) == h


def test_definition_parser_synthetic_package(tmp_path, monkeypatch):
    """Header, arrays, bounded strings and sequences, constants, same-package short names,
    builtin_interfaces: resolved from a share dir found via AMENT_PREFIX_PATH."""
    pkg = tmp_path / 'share' / 'quadsitl_bagtest_msgs' / 'msg'
    pkg.mkdir(parents=True)
    (pkg / 'Outer.msg').write_text(textwrap.dedent('''\
        # comment mentioning Inner and geometry_msgs/Point
        Header header
        uint8 MODE_A=1
        string LABEL="x#y"
        string<=16 short_name
        string<=4[<=3] tags
        Inner[] inners
        Inner[2] pair
        quadsitl_bagtest_msgs/Other[<=5] others
        builtin_interfaces/Duration age
        float64[3] v  # trailing comment Other
        '''))
    (pkg / 'Inner.msg').write_text('geometry_msgs/Point p\nOther o\n')
    (pkg / 'Other.msg').write_text('int32 a\n')
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path) + os.pathsep
                       + os.environ.get('AMENT_PREFIX_PATH', ''))
    text = message_definition('quadsitl_bagtest_msgs/msg/Outer')
    names = [p.split('\n', 1)[0][5:] for p in text.split(SEP)[1:]]
    assert names == ['builtin_interfaces/Duration', 'quadsitl_bagtest_msgs/Inner',
                     'geometry_msgs/Point', 'quadsitl_bagtest_msgs/Other', 'std_msgs/Header',
                     'builtin_interfaces/Time']
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(text, 'quadsitl_bagtest_msgs/msg/Outer'))
    assert 'std_msgs/msg/Header' in store.fielddefs
    with pytest.raises(BagError, match='no .msg definition for quadsitl_bagtest_msgs/msg/Nope'):
        message_definition('quadsitl_bagtest_msgs/msg/Nope')
    with pytest.raises(BagError, match='not understood'):
        message_definition('not a type')


# ------------------------------------------------------------------------- (a) rosbags

def test_rosbags_reader_decodes_every_message(full_bag):
    bag_dir, expected = full_bag
    with RosbagsReader(bag_dir) as reader:
        conns = {c.topic: c for c in reader.connections}
        assert {t: c.msgtype for t, c in conns.items()} == SPEC_TYPES
        assert reader.message_count == sum(len(v) for v in expected.values())
        store = get_typestore(Stores.EMPTY)  # only what the bag itself carries
        for c in conns.values():
            assert c.msgdef.data, f'{c.topic}: no stored schema'
            assert c.msgcount == len(expected[c.topic])
            assert c.digest == type_hash(c.msgtype)
            store.register(get_types_from_msg(c.msgdef.data, c.msgtype))
        for c in conns.values():
            assert store.hash_rihs01(c.msgtype) == c.digest
        seen = {topic: [] for topic in expected}
        for conn, t, raw in reader.messages():
            seen[conn.topic].append((t, store.deserialize_cdr(raw, conn.msgtype)))
    for topic, items in expected.items():
        assert [t for t, _ in seen[topic]] == [t for t, _, _ in items], topic
        for (_, got), (_, msg, _) in zip(seen[topic], items):
            assert plain(got, msg) == plain(msg, msg), topic
    qos = {c.topic: c.ext.offered_qos_profiles[0] for c in conns.values()}
    assert qos['/clock'].reliability.name == 'BEST_EFFORT'
    assert qos['/quad/feedback'].durability.name == 'TRANSIENT_LOCAL'
    assert qos['/quad/truth'].reliability.name == 'RELIABLE'


def test_rosbags_anyreader_and_bare_mcap(full_bag):
    """AnyReader checks every stored schema against its type hash; the bare .mcap (no
    metadata.yaml) reads the same."""
    bag_dir, expected = full_bag
    with AnyReader([bag_dir]) as reader:
        got = {}
        for conn, t, raw in reader.messages():
            got.setdefault(conn.topic, []).append(reader.deserialize(raw, conn.msgtype))
    for topic, items in expected.items():
        assert [plain(g, m) for g, (_, m, _) in zip(got[topic], items)] == [
            plain(m, m) for _, m, _ in items]
        assert len(got[topic]) == len(items)
    with RosbagsReader(mcap_file(bag_dir)) as reader:
        assert reader.message_count == sum(len(v) for v in expected.values())
        raws = {}
        for conn, _, raw in reader.messages():
            raws.setdefault(conn.topic, []).append(bytes(raw))
    assert raws == {topic: [d for _, _, d in items] for topic, items in expected.items()}


# ------------------------------------------------------------------------- (b) mcap_ros2

def test_mcap_ros2_decodes_every_message(full_bag):
    bag_dir, expected = full_bag
    got: dict[str, list] = {}
    with open(mcap_file(bag_dir), 'rb') as f:
        reader = make_reader(f, validate_crcs=True, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        assert header.profile == 'ros2' and 'quadsitl' in header.library
        summary = reader.get_summary()
        assert summary.statistics.chunk_count >= 1
        schemas = {s.name: s for s in summary.schemas.values()}
        assert len(schemas) == len(summary.schemas) == len(set(SPEC_TYPES.values()))
        for name, s in schemas.items():
            assert s.encoding == 'ros2msg' and s.data.decode() == message_definition(name)
        for ch in summary.channels.values():
            assert ch.message_encoding == 'cdr'
            assert ch.metadata['topic_type_hash'] == type_hash(SPEC_TYPES[ch.topic])
            assert yaml.safe_load(ch.metadata['offered_qos_profiles'])[0]['history'] == 'keep_last'
        seqs: dict[str, list] = {}
        for schema, channel, message, decoded in reader.iter_decoded_messages(
                log_time_order=True):
            got.setdefault(channel.topic, []).append((message.log_time, decoded))
            seqs.setdefault(channel.topic, []).append(message.sequence)
    for topic, items in expected.items():
        assert [t for t, _ in got[topic]] == [t for t, _, _ in items]
        assert [plain(d, m) for (_, d), (_, m, _) in zip(got[topic], items)] == [
            plain(m, m) for _, m, _ in items], topic
        assert seqs[topic] == list(range(1, len(items) + 1))


# ------------------------------------------------------------------------- (c) metadata.yaml

def test_metadata_yaml(full_bag):
    bag_dir, expected = full_bag
    doc = yaml.safe_load((bag_dir / 'metadata.yaml').read_text())
    info = doc['rosbag2_bagfile_information']
    assert info['version'] == 9
    assert info['storage_identifier'] == 'mcap'
    assert info['ros_distro'] == 'jazzy'
    assert info['compression_format'] == '' and info['compression_mode'] == ''
    total = sum(len(v) for v in expected.values())
    times = [t for items in expected.values() for t, _, _ in items]
    assert info['message_count'] == total
    assert info['starting_time']['nanoseconds_since_epoch'] == min(times)
    assert info['duration']['nanoseconds'] == max(times) - min(times)
    name = mcap_file(bag_dir).name
    assert name == 'flight_0.mcap'
    assert info['relative_file_paths'] == [name]
    assert info['files'] == [{'path': name,
                              'starting_time': {'nanoseconds_since_epoch': min(times)},
                              'duration': {'nanoseconds': max(times) - min(times)},
                              'message_count': total}]
    topics = {t['topic_metadata']['name']: t for t in info['topics_with_message_count']}
    assert set(topics) == set(SPEC_TYPES)
    for topic, entry in topics.items():
        md = entry['topic_metadata']
        assert md['type'] == SPEC_TYPES[topic]
        assert md['serialization_format'] == 'cdr'
        assert md['type_description_hash'] == type_hash(SPEC_TYPES[topic])
        assert entry['message_count'] == len(expected[topic])
        qos = md['offered_qos_profiles']
        assert isinstance(qos, list) and len(qos) == 1  # version 9: a sequence, not a string
        assert set(qos[0]) == {'history', 'depth', 'reliability', 'durability', 'deadline',
                               'lifespan', 'liveliness', 'liveliness_lease_duration',
                               'avoid_ros_namespace_conventions'}
    assert topics['/clock']['topic_metadata']['offered_qos_profiles'][0]['reliability'] == \
        'best_effort'
    assert topics['/clock']['topic_metadata']['offered_qos_profiles'][0]['depth'] == 1
    assert isinstance(info['custom_data'], dict)


def test_own_reader(full_bag):
    bag_dir, expected = full_bag
    for path in (bag_dir, mcap_file(bag_dir)):
        r = open_bag(path)
        assert r.problems == []
        assert r.complete
        assert r.topics == SPEC_TYPES
        assert r.message_counts() == {t: len(v) for t, v in expected.items()}
        got = list(r.messages())
        times = [t for _, _, t, _ in got]
        assert times == sorted(times)
        by_topic: dict[str, list] = {}
        for topic, type_name, t, data in got:
            assert type_name == SPEC_TYPES[topic]
            by_topic.setdefault(topic, []).append((t, data))
        assert by_topic == {topic: [(t, d) for t, _, d in items]
                            for topic, items in expected.items()}
        only = list(r.messages(topics=['/quad/feedback']))
        assert [d for _, _, _, d in only] == [d for _, _, d in expected['/quad/feedback']]
        assert list(r.messages('/nope')) == []


# ------------------------------------------------------------------------- (f) metadata records

def test_metadata_record_round_trip(full_bag, tmp_path):
    bag_dir, _ = full_bag
    r = open_bag(bag_dir)
    rec = r.metadata('quad_run')
    assert rec is not None and json.loads(rec['config']) == CONFIG
    assert r.metadata('missing') is None
    # the rosbag2 record (what rosbag2_storage_mcap writes at close) mirrors metadata.yaml
    inner = yaml.safe_load(r.metadata('rosbag2')['serialized_metadata'])
    assert inner == yaml.safe_load((bag_dir / 'metadata.yaml').read_text())[
        'rosbag2_bagfile_information']
    with open(mcap_file(bag_dir), 'rb') as f:
        records = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    assert json.loads(records['quad_run']['config']) == CONFIG
    # and survives recovery
    report = recover(mcap_file(bag_dir), tmp_path / 'rec')
    assert report['error'] is None
    assert json.loads(open_bag(tmp_path / 'rec').metadata('quad_run')['config']) == CONFIG


# ------------------------------------------------------------------------- writer API

def test_writer_api_rules(tmp_path):
    d = tmp_path / 'b'
    w = BagWriter(d, storage_name='run')
    assert (d / 'run_0.mcap').is_file()
    a = w.add_topic('/a', 'nav_msgs/msg/Odometry', QOS_RELIABLE)
    assert w.add_topic('/a', 'nav_msgs/msg/Odometry', QOS_RELIABLE) == a
    b = w.add_topic('/b', 'nav_msgs/Odometry', QOS_RELIABLE)
    assert b != a
    with pytest.raises(BagError, match='already recorded with type'):
        w.add_topic('/a', 'std_msgs/msg/String', QOS_RELIABLE)
    with pytest.raises(BagError, match='not added'):
        w.write('/c', b'\x00\x01\x00\x00', 0)
    with pytest.raises(BagError, match='must be a YAML sequence'):
        w.add_topic('/d', 'std_msgs/msg/String', 'depth: 3')
    with pytest.raises(BagError, match='timestamps'):
        w.write('/a', b'', -1)
    with pytest.raises(BagError, match='integer nanoseconds'):
        w.write('/a', b'', 1.5)
    with pytest.raises(BagError, match='bytes'):
        w.write('/a', 'text', 1)
    data = serialize_message(Odometry())
    w.write('/a', data, 5, publish_time_ns=3)
    w.write('/b', data, 6)
    assert w.message_counts == {'/a': 1, '/b': 1}
    w.close()
    w.close()  # idempotent
    with pytest.raises(BagError, match='closed'):
        w.write('/a', data, 7)
    with open(d / 'run_0.mcap', 'rb') as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert len(summary.schemas) == 1  # once per type
        msgs = [(c.topic, m.log_time, m.publish_time) for _, c, m in reader.iter_messages()]
    assert msgs == [('/a', 5, 3), ('/b', 6, 6)]
    with pytest.raises(BagError, match='not empty'):
        BagWriter(d)
    (tmp_path / 'empty').mkdir()
    BagWriter(tmp_path / 'empty').close()  # an existing empty directory is fine
    with RosbagsReader(tmp_path / 'empty') as reader:
        assert reader.message_count == 0


def test_context_manager_finishes_on_exception(tmp_path):
    d = tmp_path / 'b'
    with pytest.raises(RuntimeError):
        with BagWriter(d) as w:
            w.add_topic('/quad/feedback', 'std_msgs/msg/String', QOS_LATCHED)
            w.write('/quad/feedback', serialize_message(String(data='x')), 1)
            raise RuntimeError('boom')
    assert (d / 'metadata.yaml').is_file()
    with RosbagsReader(d) as reader:
        assert reader.message_count == 1


def test_chunks_closed_by_size(tmp_path):
    d = tmp_path / 'b'
    with BagWriter(d, chunk_size=10_000, flush_interval_ns=10**15) as w:
        w.add_topic('/quad/truth', 'nav_msgs/msg/Odometry', QOS_RELIABLE)
        data = serialize_message(Odometry())
        for k in range(100):
            w.write('/quad/truth', data, k)
    with open(mcap_file(d), 'rb') as f:
        chunks = [r for r in StreamReader(f, emit_chunks=True).records
                  if isinstance(r, Chunk)]
    assert len(chunks) >= 100 * len(data) // 10_000
    assert all(c.uncompressed_size <= 10_000 + len(data) + 1024 for c in chunks)
    assert all(c.compression == '' and c.uncompressed_crc != 0 for c in chunks)


def test_write_speed(tmp_path, capsys):
    """The recorder calls write() 2,000-4,000 times per wall second: a generous bound."""
    msgs = make_messages(3)
    payloads = [(topic, serialize_message(m)) for topic, m in msgs.items()]
    n_steps = 3000
    with BagWriter(tmp_path / 'b') as w:
        for topic, _ in payloads:
            w.add_topic(topic, SPEC_TYPES[topic], QOS_RELIABLE)
        t0 = time.perf_counter()
        for k in range(n_steps):
            t = stamp_ns(k)
            for topic, data in payloads:
                w.write(topic, data, t)
        elapsed = time.perf_counter() - t0
    us = elapsed / (n_steps * len(payloads)) * 1e6
    with capsys.disabled():
        print(f'\nBagWriter.write: {us:.1f} us per message '
              f'({n_steps * len(payloads)} writes, {n_steps / RATE:.0f} s sim)')
    assert us < 60


# ------------------------------------------------------------- (d) flush policy and recovery

def _top_level_records(data: bytes):
    """(opcode, start, end) of each complete top-level record after the magic."""
    pos, out = 8, []
    while pos + 9 <= len(data):
        op, length = struct.unpack_from('<BQ', data, pos)
        if pos + 9 + length > len(data):
            break
        out.append((op, pos, pos + 9 + length))
        pos += 9 + length
    return out


def _chunk_messages(data: bytes) -> list[list[tuple[int, int, bytes]]]:
    """Per complete chunk of ``data``: [(channel_id, log_time, payload)], via mcap."""
    chunks = []
    for op, start, end in _top_level_records(data):
        if op == 0x06:
            chunk = next(StreamReader(io.BytesIO(data[start:end]), skip_magic=True,
                                      emit_chunks=True).records)
            chunks.append([(m.channel_id, m.log_time, m.data)
                           for m in breakup_chunk(chunk, validate_crc=True)
                           if isinstance(m, Message)])
    return chunks


@pytest.fixture(scope='module')
def killed_flight(tmp_path_factory):
    """5 s of sim time at 200 Hz; the file is copied while the writer is still open (what a
    SIGKILL leaves). Returns (raw_copy, written, t_kill) with written = [(topic, t, data)]."""
    root = tmp_path_factory.mktemp('killed')
    written = []
    w = BagWriter(root / 'flight')
    topics = ['/clock', '/quad/truth', '/quad/measurement', '/quad/rotor_speeds',
              '/quad/control', '/quad/reference']
    for topic in topics:
        w.add_topic(topic, SPEC_TYPES[topic], QOS_RELIABLE)
    w.add_metadata('quad_run', {'config': json.dumps(CONFIG)})
    t_kill = None
    for k in range(5 * RATE):
        t = stamp_ns(k)
        msgs = make_messages(k)
        for topic in topics:
            data = serialize_message(msgs[topic])
            w.write(topic, data, t)
            written.append((topic, t, data))
        t_kill = t
    raw = root / 'raw_0.mcap'
    shutil.copyfile(w.path, raw)
    w.close()  # after the copy: the copy has no footer
    assert raw.stat().st_size < w.path.stat().st_size
    return raw, written, t_kill


def _rosbags_contents(bag_dir: Path) -> list[tuple[str, int, bytes]]:
    with RosbagsReader(bag_dir) as reader:
        store = get_typestore(Stores.EMPTY)
        for c in reader.connections:
            store.register(get_types_from_msg(c.msgdef.data, c.msgtype))
        out = []
        for conn, t, raw in reader.messages():
            store.deserialize_cdr(raw, conn.msgtype)  # every recovered message decodes
            out.append((conn.topic, t, bytes(raw)))
    return out


def _check_prefix(recovered, written):
    """Per topic, the recovered messages are exactly the first n written, unchanged."""
    by_topic: dict[str, list] = {}
    for topic, t, data in written:
        by_topic.setdefault(topic, []).append((t, data))
    got: dict[str, list] = {}
    for topic, t, data in recovered:
        got.setdefault(topic, []).append((t, data))
    for topic, items in got.items():
        assert items == by_topic[topic][:len(items)], topic


def test_recover_killed_writer(killed_flight, tmp_path):
    raw, written, t_kill = killed_flight
    size = raw.stat().st_size
    with pytest.raises(Exception):  # the independent reader refuses a footer-less file
        with RosbagsReader(raw) as reader:
            list(reader.messages())
    report = recover(raw, tmp_path / 'rec')
    assert raw.stat().st_size == size, 'raw file left in place, unchanged'
    recovered = _rosbags_contents(tmp_path / 'rec')
    assert report['messages'] == len(recovered) > 0
    assert report['error'] and 'footer' in report['error']
    assert report['last_log_time_ns'] == max(t for _, t, _ in recovered)
    _check_prefix(recovered, written)
    must = [(tp, t, d) for tp, t, d in written if t <= t_kill - 1_000_000_000]
    assert len(must) > 0
    assert set(must) <= set(recovered), 'lost data older than t_kill - 1 s'
    assert report['last_log_time_ns'] >= t_kill - 1_000_000_000
    assert json.loads(open_bag(tmp_path / 'rec').metadata('quad_run')['config']) == CONFIG
    # our reader reads the raw file directly, and says what was wrong
    r = open_bag(raw)
    assert not r.complete and r.problems
    assert any('no footer' in p for p in r.problems)
    assert sum(r.message_counts().values()) == len(recovered)
    assert [(tp, t, d) for tp, _, t, d in r.messages()] == sorted(
        recovered, key=lambda x: x[1])
    # a bag directory holding only the raw file (no metadata.yaml) reads too
    d = tmp_path / 'rawdir'
    d.mkdir()
    shutil.copyfile(raw, d / 'flight_0.mcap')
    r = open_bag(d)
    assert any('no metadata.yaml' in p for p in r.problems)
    assert sum(r.message_counts().values()) == len(recovered)


@pytest.mark.parametrize('seed', [1, 2, 3, 4, 5])
def test_recover_torn_last_chunk(killed_flight, tmp_path, seed):
    raw, written, _ = killed_flight
    data = raw.read_bytes()
    chunk_spans = [(s, e) for op, s, e in _top_level_records(data) if op == 0x06]
    # flushed at least once per second of sim time: chunks up to 4 s are in the file
    assert len(chunk_spans) >= 4
    start, end = chunk_spans[-1]
    cut = random.Random(seed).randrange(start + 1, end)
    torn = tmp_path / 'torn_0.mcap'
    torn.write_bytes(data[:cut])
    chunks = _chunk_messages(data)
    report = recover(torn, tmp_path / 'rec')
    assert report['error'] and 'torn' in report['error'], report
    recovered = _rosbags_contents(tmp_path / 'rec')
    # exactly the complete chunks survive
    assert len(recovered) == report['messages'] == sum(len(c) for c in chunks[:-1])
    _check_prefix(recovered, written)
    # the torn chunk was being written at the kill: t_kill >= its last log time
    t_kill = max(t for _, t, _ in chunks[-1])
    must = [(tp, t, d) for tp, t, d in written if t < t_kill - 1_000_000_000]
    assert set(must) <= set(recovered)
    r = open_bag(torn)
    assert any('torn' in p for p in r.problems)
    assert sum(r.message_counts().values()) == len(recovered)


def test_recover_before_first_flush(tmp_path):
    # 0-byte file (SIGKILL before anything reached the file)
    empty = tmp_path / 'empty_0.mcap'
    empty.write_bytes(b'')
    report = recover(empty, tmp_path / 'rec0')
    assert report['messages'] == 0 and report['last_log_time_ns'] is None
    assert 'empty' in report['error']
    with RosbagsReader(tmp_path / 'rec0') as reader:
        assert reader.message_count == 0
    # header + topics + metadata flushed, no message chunk yet
    w = BagWriter(tmp_path / 'w')
    w.add_topic('/quad/truth', 'nav_msgs/msg/Odometry', QOS_RELIABLE)
    w.add_metadata('quad_run', {'config': '{}'})
    w.write('/quad/truth', serialize_message(Odometry()), 0)
    raw = tmp_path / 'early_0.mcap'
    shutil.copyfile(w.path, raw)
    w.close()
    report = recover(raw, tmp_path / 'rec1')
    assert report['messages'] == 0
    assert open_bag(tmp_path / 'rec1').metadata('quad_run') == {'config': '{}'}
    # a finished file recovers without error, identically
    report = recover(w.path, tmp_path / 'rec2')
    assert report['error'] is None and report['messages'] == 1
    with pytest.raises(BagError, match='own directory'):
        recover(w.path, tmp_path / 'w')
    with pytest.raises(BagError, match='no such file'):
        recover(tmp_path / 'nope.mcap', tmp_path / 'rec3')
    (tmp_path / 'junk.mcap').write_bytes(b'PK\x03\x04 not an mcap file at all')
    with pytest.raises(BagError, match='not an MCAP file'):
        recover(tmp_path / 'junk.mcap', tmp_path / 'rec4')


CHILD = r'''
import sys, time
from rclpy.serialization import serialize_message
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from builtin_interfaces.msg import Time
from quad_bringup.record.bag import BagWriter, qos_yaml
w = BagWriter(sys.argv[1])
w.add_topic('/clock', 'rosgraph_msgs/msg/Clock', qos_yaml())
w.add_topic('/quad/truth', 'nav_msgs/msg/Odometry', qos_yaml())
for k in range(10**9):
    t = k * 5_000_000
    c = Clock(); c.clock = Time(sec=t // 10**9, nanosec=t % 10**9)
    o = Odometry(); o.pose.pose.position.x = float(k)
    w.write('/clock', serialize_message(c), t)
    w.write('/quad/truth', serialize_message(o), t)
    if k % 20 == 0:
        print(t, flush=True)
    time.sleep(0.0002)
'''


def test_recover_after_real_sigkill(tmp_path):
    bag_dir = tmp_path / 'flight'
    proc = subprocess.Popen([sys.executable, '-c', CHILD, str(bag_dir)],
                            stdout=subprocess.PIPE, text=True)
    try:
        reported = 0
        deadline = time.monotonic() + 60
        for line in proc.stdout:
            reported = int(line)
            if reported >= 2_500_000_000 or time.monotonic() > deadline:
                break
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert reported >= 2_500_000_000
    raw = bag_dir / 'flight_0.mcap'
    assert not (bag_dir / 'metadata.yaml').exists()
    report = recover(raw, tmp_path / 'rec')
    recovered = _rosbags_contents(tmp_path / 'rec')
    times = sorted({t for tp, t, _ in recovered if tp == '/quad/truth'})
    assert times, 'nothing recovered'
    # the child had written t = reported before printing it
    assert times[0] == 0 and times[-1] >= reported - 1_000_000_000
    assert times == list(range(0, times[-1] + 1, 5_000_000)), 'no gaps'
    assert report['messages'] == len(recovered)


# ------------------------------------------------------------------------- (e) errors

def test_reader_errors(tmp_path, full_bag):
    with pytest.raises(BagError, match='does not exist'):
        open_bag(tmp_path / 'missing')
    empty = tmp_path / 'empty.mcap'
    empty.write_bytes(b'')
    with pytest.raises(BagError, match=r'empty file \(0 bytes\)'):
        open_bag(empty)
    junk = tmp_path / 'junk.mcap'
    junk.write_text('this is a text file, not a bag\n')
    with pytest.raises(BagError, match='not an MCAP file'):
        open_bag(junk)
    torn_magic = tmp_path / 'torn.mcap'
    torn_magic.write_bytes(bagmod.MAGIC[:5])
    with pytest.raises(BagError, match='torn inside the MCAP magic'):
        open_bag(torn_magic)
    (tmp_path / 'nobag').mkdir()
    with pytest.raises(BagError, match='no metadata.yaml and no .mcap'):
        open_bag(tmp_path / 'nobag')
    # a directory whose metadata.yaml lists a missing file
    bag_dir, _ = full_bag
    broken = tmp_path / 'broken'
    broken.mkdir()
    shutil.copyfile(bag_dir / 'metadata.yaml', broken / 'metadata.yaml')
    with pytest.raises(BagError, match='missing'):
        open_bag(broken)
    # an MCAP without the ros2 profile
    for finish in (True, False):
        plainmcap = tmp_path / f'plain{finish}.mcap'
        with open(plainmcap, 'wb') as f:
            w = McapWriter(f, compression=CompressionType.NONE)
            w.start(profile='', library='test')
            w.flush()
            if finish:
                w.finish()
        with pytest.raises(BagError, match='not ros2'):
            open_bag(plainmcap)
    # a directory holding a 0-byte .mcap (recorder killed before its first flush)
    killed = tmp_path / 'killed'
    killed.mkdir()
    (killed / 'killed_0.mcap').write_bytes(b'')
    with pytest.raises(BagError, match='empty file'):
        open_bag(killed)


def test_corrupt_chunk_in_finished_file(full_bag, tmp_path):
    bag_dir, _ = full_bag
    data = bytearray(mcap_file(bag_dir).read_bytes())
    chunks = [(s, e) for op, s, e in _top_level_records(bytes(data)) if op == 0x06]
    s, e = chunks[0]
    data[(s + e) // 2] ^= 0xFF
    bad = tmp_path / 'bad.mcap'
    bad.write_bytes(bytes(data))
    r = open_bag(bad)
    with pytest.raises(BagError, match='corrupt'):
        list(r.messages())


def test_messages_in_log_time_order_when_written_out_of_order(tmp_path):
    """The recorder writes in arrival order; DDS does not order across topics."""
    rng = random.Random(3)
    w = BagWriter(tmp_path / 'b', flush_interval_ns=50_000_000)
    w.add_topic('/clock', 'rosgraph_msgs/msg/Clock', QOS_CLOCK)
    w.add_topic('/quad/control', 'geometry_msgs/msg/WrenchStamped', QOS_RELIABLE)
    written = []
    for k in range(200):
        for topic, lag in (('/clock', 0), ('/quad/control', rng.randrange(0, 4))):
            t = stamp_ns(max(0, k - lag))
            data = serialize_message(make_messages(max(0, k - lag))[topic])
            w.write(topic, data, t)
            written.append((topic, t, data))
    raw = tmp_path / 'raw_0.mcap'
    shutil.copyfile(w.path, raw)
    w.close()
    for path in (tmp_path / 'b', raw):
        got = [(tp, t, d) for tp, _, t, d in open_bag(path).messages()]
        times = [t for _, t, _ in got]
        assert times == sorted(times), path
        assert set(got) <= set(written)
    assert sorted(got, key=lambda x: x[1]) == got
    full = [(tp, t, d) for tp, _, t, d in open_bag(tmp_path / 'b').messages()]
    assert sorted(full, key=lambda x: (x[1], x[0])) == sorted(written, key=lambda x: (x[1], x[0]))
