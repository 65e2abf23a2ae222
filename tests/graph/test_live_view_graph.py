"""`quad fly --foxglove PORT` on the real node graph (docs/live-view.md): a Foxglove
WebSocket client (tests/foxglove_client.py) connected from the start receives the flight's
/quad/truth and /observers/ekf/estimate as the bag holds them, the server advertises every
topic the shipped layout names, and the run's score.json is the one of the same flight
without the live view; a client that drops its connection mid-flight changes nothing
either. (Named *_graph: tests/quad_bringup/test_live_view.py has the basename taken.)
Hang watchdogs only; no speed is asserted.
"""
from __future__ import annotations

import json
import time
from pathlib import Path

import pytest
from foxglove_client import Collector, FoxgloveClient, free_port, layout_topics
from graphutil import HANG_WATCHDOG_S, finish, fly, leftover_pids, read_bag_rosbags, start_flight

from quad_msgs_py import topics as T

pytestmark = pytest.mark.graph

FLIGHT = ('--duration', '10', '--seed', '3')           # lockstep, the default observers
OBSERVERS = ('mlnn', 'shlnn', 'ekf', 'smo')
WATCHED = (T.TRUTH, T.estimate_topic('ekf'))
MIN_FRACTION = 0.95


@pytest.fixture(scope='module')
def plain(tmp_path_factory) -> dict:
    """The same flight without --foxglove."""
    return fly(tmp_path_factory.mktemp('live-view') / 'plain', *FLIGHT)


def raw_bag(bag_dir: Path, topics) -> dict:
    """{topic: {log time: raw CDR bytes}} of per-step `topics`, by rosbags' reader."""
    from rosbags.rosbag2 import Reader
    out: dict = {}
    with Reader(bag_dir) as reader:
        for conn, timestamp, raw in reader.messages(
                connections=[c for c in reader.connections if c.topic in topics]):
            topic = out.setdefault(conn.topic, {})
            assert timestamp not in topic, f'{conn.topic}: two messages at {timestamp}'
            topic[timestamp] = bytes(raw)
    return out


def fly_viewed(out: Path, port: int):
    """`quad fly FLIGHT --foxglove port` in the background and a client connected as soon
    as the recorder's server listens: (process, client), every recorded topic advertised."""
    proc, _ = start_flight(out, *FLIGHT, '--foxglove', str(port), need_topics=False)
    try:
        client = FoxgloveClient.connect_when_up(f'ws://127.0.0.1:{port}', HANG_WATCHDOG_S,
                                                alive=lambda: proc.poll() is None)
        client.wait_topics([t for t, _ in T.recorded_topics(list(OBSERVERS))], HANG_WATCHDOG_S)
    except BaseException:
        proc.kill()
        proc.wait()
        raise
    return proc, client


def test_a_client_connected_from_the_start_sees_the_flight_as_the_bag_holds_it(tmp_path, plain):
    from rosbags.typesys import Stores, get_typestore
    port = free_port()
    out = tmp_path / 'viewed'
    proc, client = fly_viewed(out, port)
    advertised = set(client.topics)
    client.subscribe(WATCHED)
    collector = Collector(client)
    collector.start()
    err = finish(proc)
    collector.join(60)                 # the recorder stops its server when the bag is done
    server_closed = collector.closed_by_server
    collector.stop()
    client.close()
    assert proc.returncode == 0, err[-3000:]
    assert f'live view on ws://127.0.0.1:{port}' in err
    assert leftover_pids(out) == []
    assert collector.error is None, collector.error
    assert server_closed, 'the server did not close the connection at the end of the flight'

    # every topic the shipped layout names was advertised
    assert layout_topics() <= advertised, sorted(layout_topics() - advertised)

    # the viewer changed nothing: the same score.json as the flight without it
    score = json.loads((out / 'score.json').read_text())
    assert score['outcome'] == 'completed'
    assert score == plain['score']

    # what arrived is what the bag holds, message for message
    bag = raw_bag(out / 'flight', WATCHED)
    decoded, _ = read_bag_rosbags(out / 'flight')
    store = get_typestore(Stores.ROS2_JAZZY)
    for topic in WATCHED:
        got = [m for m in collector.messages if m.topic == topic]
        times = [m.log_time for m in got]
        assert times == sorted(set(times)), f'{topic}: out of order or twice'
        fraction = len(got) / len(bag[topic])
        print(f'{topic}: {len(got)} of {len(bag[topic])} bag messages received '
              f'({fraction:.1%}); first at {times[0] / 1e9 if times else None} s')
        assert fraction >= MIN_FRACTION, (
            f'{topic}: {len(got)} of {len(bag[topic])} messages; the first received at '
            f'sim time {times[0] / 1e9 if times else None} s')
        # the ones missed are the first ones (before the subscription), none in between
        assert times == sorted(bag[topic])[-len(got):]
        by_time = dict(decoded[topic])
        for m in got:
            assert m.data == bag[topic][m.log_time]
            msg, ref = store.deserialize_cdr(m.data, T.ODOMETRY_TYPE), by_time[m.log_time]
            assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == m.log_time
            for part in ('position', 'orientation'):
                a, b = getattr(msg.pose.pose, part), getattr(ref.pose.pose, part)
                assert (a.x, a.y, a.z) == (b.x, b.y, b.z)
            assert msg.pose.pose.orientation.w == ref.pose.pose.orientation.w
            for part in ('linear', 'angular'):
                a, b = getattr(msg.twist.twist, part), getattr(ref.twist.twist, part)
                assert (a.x, a.y, a.z) == (b.x, b.y, b.z)


def test_a_client_dropping_mid_flight_changes_nothing(tmp_path, plain):
    port = free_port()
    out = tmp_path / 'dropped'
    proc, client = fly_viewed(out, port)
    client.subscribe(list(client.topics))              # everything, as the app may
    limit = time.monotonic() + HANG_WATCHDOG_S
    latest = 0
    try:
        while latest < 3 * 10**9:                      # until sim time 3 s (of 10)
            assert time.monotonic() < limit and proc.poll() is None, \
                f'the flight ended or hung before sim time 3 s (latest {latest / 1e9} s)'
            try:
                latest = max(latest, client.recv_message(5.0).log_time)
            except TimeoutError:
                pass
    finally:
        client.drop()                                  # TCP cut, no close handshake
    err = finish(proc)
    assert proc.returncode == 0, err[-3000:]
    assert leftover_pids(out) == []
    score = json.loads((out / 'score.json').read_text())
    assert score['outcome'] == 'completed'
    assert score == plain['score']
