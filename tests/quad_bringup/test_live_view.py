"""quad_bringup.record.live_view (docs/live-view.md) without the graph: a LiveView on a free
port of 127.0.0.1 and clients speaking the Foxglove WebSocket protocol (tests/
foxglove_client.py, on `websockets`): the subprotocol, the advertised channels and their
schemas (the bag's), message data frames whose CDR payloads rosbags decodes to the values
logged, clients that drop or stall changing nothing for the logger; `quad fly`'s options;
the shipped layout (docs/foxglove-layout.json) against the topic table and the message
types. Hang watchdogs only; no speed is asserted.
"""
from __future__ import annotations

import math
import socket
import threading
import time

import numpy as np
import pytest
from foxglove_client import (
    LEGACY_SUBPROTOCOL,
    SCRIPT_PREFIX,
    Collector,
    FoxgloveClient,
    free_port,
    layout,
    layout_paths,
    layout_topics,
)

from quad_bringup import api
from quad_bringup.cli import build_parser
from quad_bringup.errors import QuadError
from quad_bringup.cli import fly as fly_cli
from quad_bringup.record import live_view as LV
from quad_bringup.record.bag import BagWriter, qos_yaml
from quad_bringup.record.live_view import LiveView, parse_address
from quad_msgs_py import convert as C
from quad_msgs_py import topics as T
from quad_msgs_py import wire

WATCHDOG_S = 120          # a hang fails the test; speed is never asserted
ODOM = T.ODOMETRY_TYPE
OBSERVERS = ('mlnn', 'shlnn', 'ekf', 'smo')


def store():
    from rosbags.typesys import Stores, get_typestore
    return get_typestore(Stores.ROS2_JAZZY)


def states(n: int, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x = rng.uniform(-2.0, 2.0, size=(n, 12))
    x[:, 6:12:2] = rng.uniform(-0.6, 0.6, size=(n, 3))     # phi, theta, psi
    return x


def stamp(k: int) -> int:
    return C.stamp_ns(k, 200.0)


@pytest.fixture
def view():
    port = free_port()
    v = LiveView('127.0.0.1', port)
    assert v.port == port and v.url == f'ws://127.0.0.1:{port}'
    yield v
    v.close()


PROBE = '/live_view_test/probe'


def client_of(view, topics=(), max_queue=None) -> FoxgloveClient:
    """A connected client; with `topics`: subscribed to them, and (the protocol has no
    acknowledgement) known to be: it has received a probe message logged after its
    subscription, and nothing is left in flight."""
    client = FoxgloveClient.connect(view.url, timeout=WATCHDOG_S, max_queue=max_queue)
    if topics:
        view.add_topic(PROBE, 'std_msgs/msg/String')
        client.wait_topics([*topics, PROBE], WATCHDOG_S)
        client.subscribe([*topics, PROBE])
        sync(view, client)
    return client


def sync(view, client):
    """Log numbered probes until the last one sent has arrived (messages reach a client
    in the order logged, so every earlier probe has arrived too)."""
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String
    limit = time.monotonic() + WATCHDOG_S
    sent = 0
    while True:
        sent += 1
        view.forward(PROBE, serialize_message(String(data=str(sent))), 0)
        try:
            while True:
                m = client.recv_message(0.05)
                assert m.topic == PROBE, f'{m.topic} before the subscription was confirmed'
                if m.data == serialize_message(String(data=str(sent))):
                    return
        except TimeoutError:
            assert time.monotonic() < limit, 'the subscription never took effect'


def test_the_legacy_subprotocol_is_refused_and_the_sdk_one_accepted(view):
    from websockets.exceptions import InvalidHandshake
    with pytest.raises(InvalidHandshake):
        FoxgloveClient.connect(view.url, subprotocol=LEGACY_SUBPROTOCOL, timeout=WATCHDOG_S)
    client = client_of(view)
    try:
        assert client.ws.subprotocol == 'foxglove.sdk.v1'
        assert client.server_info['op'] == 'serverInfo'
        assert client.server_info['name'] == LV.SERVER_NAME
    finally:
        client.close()


def test_each_topic_is_advertised_once_with_the_schema_the_bag_stores(view, tmp_path):
    from mcap.reader import make_reader
    recorded = T.recorded_topics(list(OBSERVERS))
    for topic, type_name in recorded:
        assert view.add_topic(topic, type_name)
        assert view.add_topic(topic, type_name)          # a second time: no second channel
    assert view.topics == [t for t, _ in recorded]
    # the bag writer's schemas for the same topics, read back from its file
    with BagWriter(tmp_path / 'bag') as writer:
        for topic, type_name in recorded:
            writer.add_topic(topic, type_name, qos_yaml())
    (mcap_file,) = (tmp_path / 'bag').glob('*.mcap')
    with open(mcap_file, 'rb') as f:
        summary = make_reader(f).get_summary()
    bag = {ch.topic: summary.schemas[ch.schema_id] for ch in summary.channels.values()}
    client = client_of(view)
    try:
        advertised = client.wait_topics([t for t, _ in recorded], WATCHDOG_S)
        assert len(client.channels) == len(recorded)
        for topic, type_name in recorded:
            channel = advertised[topic]
            assert channel['encoding'] == 'cdr'
            assert channel['schemaEncoding'] == 'ros2msg'
            assert channel['schemaName'] == type_name == bag[topic].name
            assert channel['schema'].encode() == bag[topic].data
            assert bag[topic].encoding == 'ros2msg'
    finally:
        client.close()


def test_a_topic_added_in_flight_is_advertised_to_a_connected_client(view):
    view.add_topic(T.TRUTH, ODOM)
    client = client_of(view, [T.TRUTH])
    try:
        topic = T.estimate_topic('lowpass')           # an observer started in flight
        view.add_topic(topic, T.type_of(topic))
        client.wait_topics([topic], WATCHDOG_S)
    finally:
        client.close()


def test_messages_arrive_as_logged_and_rosbags_decodes_them_to_the_values(view):
    topics = [T.TRUTH, T.estimate_topic('ekf'), T.CONTROL]
    for topic in topics:
        view.add_topic(topic, T.type_of(topic))
    client = client_of(view, [T.TRUTH, T.CONTROL])
    n = 300
    xs = states(n)
    us = np.random.default_rng(2).uniform(-1.0, 20.0, size=(n, 4))
    sent = []
    try:
        for k in range(n):
            truth = wire.encode_odometry(xs[k], stamp(k))
            view.forward(T.TRUTH, truth, stamp(k))
            view.forward(T.estimate_topic('ekf'), wire.encode_odometry(xs[k], stamp(k)),
                         stamp(k))                       # advertised, not subscribed
            control = wire.encode_control(us[k], stamp(k))
            view.forward(T.CONTROL, control, stamp(k))
            view.forward('/not/added', truth, stamp(k))  # ignored
            sent += [(T.TRUTH, stamp(k), truth), (T.CONTROL, stamp(k), control)]
        got = client.collect(len(sent), WATCHDOG_S)
    finally:
        client.close()
    assert [(m.topic, m.log_time, m.data) for m in got] == sent
    ts = store()
    for m in got:
        if m.topic != T.TRUTH:
            continue
        k = m.log_time // stamp(1)
        msg = ts.deserialize_cdr(m.data, ODOM)
        ref = C.state_to_odometry(xs[k], stamp(k))
        assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == divmod(stamp(k), 10**9)
        assert (msg.header.frame_id, msg.child_frame_id) == (T.WORLD_FRAME, T.BODY_FRAME)
        for part in ('position', 'orientation'):
            for axis in ('x', 'y', 'z') + (('w',) if part == 'orientation' else ()):
                assert getattr(getattr(msg.pose.pose, part), axis) == \
                    getattr(getattr(ref.pose.pose, part), axis)
        for part in ('linear', 'angular'):
            for axis in 'xyz':
                assert getattr(getattr(msg.twist.twist, part), axis) == \
                    getattr(getattr(ref.twist.twist, part), axis)
        p = msg.pose.pose.position
        assert (p.x, p.y, p.z) == tuple(xs[k][[0, 2, 4]])
        q = msg.pose.pose.orientation                 # ZYX Euler, textbook formulas
        phi = math.atan2(2 * (q.w * q.x + q.y * q.z), 1 - 2 * (q.x ** 2 + q.y ** 2))
        theta = math.asin(2 * (q.w * q.y - q.z * q.x))
        psi = math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y ** 2 + q.z ** 2))
        np.testing.assert_allclose([phi, theta, psi], xs[k][[6, 8, 10]], atol=1e-12)
    controls = [ts.deserialize_cdr(m.data, T.type_of(T.CONTROL)) for m in got
                if m.topic == T.CONTROL]
    np.testing.assert_array_equal(
        [[w.wrench.force.z, w.wrench.torque.x, w.wrench.torque.y, w.wrench.torque.z]
         for w in controls], us)


def test_a_client_that_drops_mid_stream_changes_nothing_for_the_logger(view):
    warnings = []
    view._warn = warnings.append
    view.add_topic(T.TRUTH, ODOM)
    steady = Collector(client_of(view, [T.TRUTH]))
    steady.start()
    leaving = client_of(view, [T.TRUTH])
    n, cut, batch = 2000, 200, 100
    payloads = [wire.encode_odometry(x, stamp(k)) for k, x in enumerate(states(n))]

    def forward(first, last):
        # in batches the steady client has received before the next one: well inside the
        # SDK's per-client queue, so that it loses nothing to its own slowness
        for start in range(first, last, batch):
            for k in range(start, min(start + batch, last)):
                view.forward(T.TRUTH, payloads[k], stamp(k))
            assert steady.wait_for(min(start + batch, last), WATCHDOG_S, T.TRUTH)
    try:
        forward(0, cut)
        assert len(leaving.collect(20, WATCHDOG_S)) == 20
        leaving.drop()                                 # TCP cut: no close handshake
        forward(cut, n)
    finally:
        steady.stop()
        steady.client.close()
    got = [m for m in steady.messages if m.topic == T.TRUTH]    # (not the probes)
    assert steady.error is None
    assert [m.data for m in got] == payloads
    assert [m.log_time for m in got] == [stamp(k) for k in range(n)]
    assert view.failures == 0 and warnings == []
    # and a client connecting afterwards is served as the first one was
    later = client_of(view, [T.TRUTH])
    try:
        view.forward(T.TRUTH, payloads[0], stamp(n))
        assert later.recv_message(WATCHDOG_S).data == payloads[0]
    finally:
        later.close()


def test_a_stalled_client_never_blocks_log(view):
    """A client that subscribes and then reads nothing: its queue fills (the SDK drops its
    oldest messages, or the client), forward() keeps returning; a healthy client connected
    afterwards gets new messages."""
    view.add_topic(T.TRUTH, ODOM)
    stalled = client_of(view, [T.TRUTH], max_queue=4)
    stalled.ws.socket.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    big = bytes(wire.encode_odometry(states(1)[0], 0)) + bytes(64 * 1024)  # ~64 KiB each
    n = 3000                                           # ~190 MiB: far beyond every buffer
    done = threading.Event()

    def log_all():
        for k in range(n):
            view.forward(T.TRUTH, big, stamp(k))
        done.set()

    worker = threading.Thread(target=log_all, daemon=True)
    worker.start()
    worker.join(WATCHDOG_S)
    try:
        assert done.is_set(), 'forward() blocked behind a stalled client'
        healthy = client_of(view, [T.TRUTH])
        try:
            marker = wire.encode_odometry(states(1, seed=9)[0], stamp(n))
            view.forward(T.TRUTH, marker, stamp(n))
            assert healthy.recv_message(WATCHDOG_S).data == marker
        finally:
            healthy.close()
        assert view.failures == 0
    finally:
        stalled.drop()


def test_without_clients_after_close_and_on_bad_input_forward_never_raises():
    warnings = []
    v = LiveView('127.0.0.1', 0, warn=warnings.append)
    assert v.port > 0
    v.add_topic(T.TRUTH, ODOM)
    data = wire.encode_odometry(states(1)[0], 0)
    for k in range(100):
        v.forward(T.TRUTH, data, stamp(k))           # no client: nothing to send
    v.forward(T.TRUTH, bytearray(data), 0)           # any bytes-like object
    v.forward(T.TRUTH, memoryview(data), 0)
    assert v.failures == 0
    v.forward(T.TRUTH, data, -1)                     # refused by the SDK: counted, not raised
    v.forward(T.TRUTH, object(), 0)
    assert v.failures == 2 and len(warnings) == 1
    assert not v.add_topic('/bad', 'no_such_pkg/msg/Nothing') and len(warnings) == 2
    v.close()
    v.close()
    v.forward(T.TRUTH, data, 0)
    assert not v.add_topic(T.CONTROL, T.type_of(T.CONTROL))
    # the server stops listening (the SDK's stop() may return a moment before its accept
    # loop has closed the socket: a connection in that moment is reset, not served)
    limit = time.monotonic() + WATCHDOG_S
    while True:
        with socket.socket() as probe:
            try:
                probe.connect(('127.0.0.1', v.port))
            except ConnectionRefusedError:
                break
            except OSError:                          # accepted and reset: still closing
                pass
        assert time.monotonic() < limit, 'the server still listens after close()'
        time.sleep(0.01)


def test_a_port_in_use_is_refused_by_the_view_and_by_quad_fly(tmp_path):
    with socket.socket() as busy:
        busy.bind(('127.0.0.1', 0))
        busy.listen()
        port = busy.getsockname()[1]
        with pytest.raises(RuntimeError, match='in use'):
            LiveView('127.0.0.1', port)
        with pytest.raises(OSError):
            LV.listen_address('127.0.0.1', port)
        with pytest.raises(QuadError, match='--foxglove: cannot listen on'):
            api.fly(foxglove=port, duration=1, out=tmp_path / 'run')
        assert not (tmp_path / 'run').exists()


def test_quad_fly_options():
    parse = build_parser().parse_args
    assert parse(['fly']).foxglove is None
    args = parse(['fly', '--foxglove'])
    assert (args.foxglove, args.foxglove_host) == (8765, '127.0.0.1')
    assert parse(['fly', '--foxglove', '9001', '--seed', '3']).foxglove == 9001
    assert parse(['fly', '--foxglove', '--seed', '3']).foxglove == 8765
    assert parse(['fly', '--foxglove', '1', '--foxglove-host', '::1']).foxglove_host == '::1'
    for bad in ('0', '65536', 'x'):
        with pytest.raises(SystemExit):
            parse(['fly', '--foxglove', bad])
    assert (fly_cli.DEFAULT_HOST, fly_cli.DEFAULT_PORT) == (LV.DEFAULT_HOST, LV.DEFAULT_PORT)
    port = free_port()
    assert LV.listen_address('127.0.0.1', port) == f'127.0.0.1:{port}'


def test_parse_address():
    assert parse_address('127.0.0.1:8765') == ('127.0.0.1', 8765)
    assert parse_address('localhost:0') == ('localhost', 0)
    assert parse_address('[::1]:9000') == ('::1', 9000)
    for bad in ('8765', ':8765', '127.0.0.1:', '127.0.0.1:x', '127.0.0.1:70000'):
        with pytest.raises(ValueError):
            parse_address(bad)


def _field_type(ts, type_name: str, fields: list[str]):
    """The ROS type at the end of `fields` in `type_name` (rosbags' definitions)."""
    from rosbags.typesys.base import Nodetype
    current = type_name
    for name in fields:
        defs = dict(ts.fielddefs[current][1])
        assert name in defs, f'{current} has no field {name!r}'
        kind, detail = defs[name]
        if kind == Nodetype.NAME:
            current = detail
        else:
            assert name == fields[-1], f'{current}.{name} is not a message'
            return detail[0] if kind == Nodetype.BASE else detail
    return current


def test_the_layout_names_recorded_topics_and_fields_of_their_types():
    doc = layout()
    assert set(doc) >= {'configById', 'layout', 'userNodes', 'globalVariables',
                        'playbackConfig'}

    def leaves(node):
        return [node] if isinstance(node, str) else leaves(node['first']) + \
            leaves(node['second'])
    assert sorted(leaves(doc['layout'])) == sorted(doc['configById'])
    topics = layout_topics(doc)
    wanted = {T.TRUTH, T.REFERENCE, T.CONTROL, *(T.estimate_topic(n) for n in OBSERVERS)}
    assert topics == wanted
    recorded = dict(T.recorded_topics(list(OBSERVERS)))
    assert topics <= set(recorded)
    (three,) = [c for i, c in doc['configById'].items() if i.startswith('3D!')]
    assert three['followTf'] == T.WORLD_FRAME
    assert set(three['topics']) == {T.TRUTH, T.REFERENCE, *(T.estimate_topic(n) for n in OBSERVERS)}
    ts = store()
    scripts = {}
    for node in doc['userNodes'].values():
        src = node['sourceCode']
        (out_line,) = [x for x in src.splitlines() if x.startswith('export const output')]
        scripts[out_line.split('"')[1]] = src
    for path in layout_paths(doc):
        topic, *fields = path.split('.')
        if topic.startswith(SCRIPT_PREFIX):
            assert topic in scripts and fields[0] in ('phi', 'theta', 'psi'), path
            continue
        assert _field_type(ts, recorded[topic], fields) == 'float64', path
    # every state is plotted for truth, reference and each observer
    plots = {i: [p['value'] for p in c['paths']] for i, c in doc['configById'].items()
             if i.startswith('Plot!')}
    for state in ('x', 'y', 'z', 'phi', 'theta', 'psi'):
        assert len(plots[f'Plot!{state}']) == 2 + len(OBSERVERS)
    assert sorted(plots['Plot!U1'] + plots['Plot!U234']) == sorted(
        f'{T.CONTROL}.wrench.{f}' for f in ('force.z', 'torque.x', 'torque.y', 'torque.z'))
