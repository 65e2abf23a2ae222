"""Fuzz the live node graph: thousands of malformed messages at every node's inputs.

Real processes, real DDS, no mocks. A short lockstep flight (smo feeding the controller,
ekf in shadow) is started; once it flies, this process publishes a few thousand malformed
messages on every topic a node subscribes to:

- /quad/rotor_cmd (plant): JointState with 0/3/5 entries, wrong, empty or reordered joint
  names, name/velocity/position/effort length mismatches, NaN, +-Inf, 1e30, 1e308 and
  negative speeds;
- /observers/<name>/estimate (controller decodes them, the plant reads their stamps raw):
  Odometry with NaN/Inf/huge fields, a zero or non-finite quaternion, theta at the gimbal
  singularity, wrong frame ids;
- /quad/measurement and /quad/control (observers): NaN/Inf/huge fields, zero quaternions,
  wrong frame ids, a NaN covariance;
- /quad/sync/recorder_progress (plant, launcher): negative, INT64_MIN, stale, INT64_MAX;
- /quad/sync/ready (plant): empty, unknown, huge, non-ASCII names;
- /quad/sync/end (recorder, launcher): junk that is not an end message: not JSON, JSON
  that is not an object, objects without a usable last_step or outcome;
- /quad/sync/membership and /quad/sync/joined (controller), if the graph has them: junk.

What is safe to fuzz: stamps are a message's only identity, so a *well-formed* message at
a step the graph still waits for would legitimately be taken. Every stamped message
therefore carries a stamp no node can still use: stale (a step already consumed), before
step 0 (negative seconds, INT32_MIN), far beyond the flight's end, off the step grid in the
past, or a malformed stamp (nanosec >= 1e9); malformed contents additionally come at
those stale stamps. /quad/truth is not fuzzed (no `truth` oracle in this flight, and the
recorded truth is what proves the plant stayed finite).

Asserted: every node process of graph.json is alive right after the fuzzing (the flight
still running); the flight completes; the recorded /quad/truth (read with the independent
rosbags reader, only that topic and /diagnostics: fuzzed JointStates with empty arrays
are in the bag too) holds one finite state per step; the nodes reported the bad input as
`bad_input` events (score.json and the bag's /diagnostics), a substantial count; no node
process is left afterwards. Timeouts are hang watchdogs, never speed claims.
"""
from __future__ import annotations

import json
import math
import os
import random
import subprocess
import time

import numpy as np

import pytest

from graphutil import (HANG_WATCHDOG_S, PACER, fixture_env, leftover_pids, pid_alive,
                       start_flight, wait_sim_time)

from quad_msgs_py import convert as C
from quad_msgs_py import topics as T

pytestmark = pytest.mark.graph

DURATION_S = 30
RATE_HZ = 200
OBSERVERS = ('smo', 'ekf')
FEEDBACK = 'smo'
FUZZ_AT_S = 2.0
SEED = 20240605
BATCH = 10                  # messages per burst; a pause between bursts lets the nodes'
PAUSE_S = 0.02              # readers and /diagnostics (KEEP_LAST 100) keep up: a flood is
                            # not a fuzz (about 6 s of wall time for the whole fuzz)
MATCH_WATCHDOG_S = 60.0

NAN, INF = math.nan, math.inf
BAD_FLOATS = (NAN, INF, -INF, 1e30, -1e30, 1e308, -1e308, -1.0, -600.0, 5e-324)
NON_FINITE = (NAN, INF, -INF)
INT32_MIN, INT32_MAX = -2 ** 31, 2 ** 31 - 1
INT64_MIN, INT64_MAX = -2 ** 63, 2 ** 63 - 1
NS = 1_000_000_000


# --- stamps ------------------------------------------------------------------------------
class Stamps:
    """Stamps no node can still take: (sec, nanosec) pairs, built from the graph's clock."""

    def __init__(self, rng: random.Random, clock_step):
        self.rng = rng
        self.clock_step = clock_step          # callable: latest step seen on /clock

    def stale(self):
        """A grid stamp of a step every node has consumed (>= 3 steps behind /clock)."""
        k = self.clock_step()
        j = self.rng.randint(max(0, k - 150), max(0, k - 3))
        return divmod(C.stamp_ns(j, RATE_HZ), NS)

    def stale_offgrid(self):
        sec, nsec = self.stale()
        return sec, (nsec + self.rng.randint(1, NS // RATE_HZ // 2 - 1)) % NS

    def negative(self):
        return (self.rng.choice((-1, -2, -60, -1000, INT32_MIN)),
                self.rng.choice((0, 1, NS // 2, NS - 1)))

    def future(self):
        """Far beyond the flight's end (and beyond any step it will publish)."""
        sec = self.rng.choice((DURATION_S + 1000, 10 ** 6, 10 ** 9, INT32_MAX))
        return min(INT32_MAX, sec + self.rng.randint(0, 1000)), self.rng.randint(0, NS - 1)

    def bad_nanosec(self):
        """A malformed builtin_interfaces/Time: nanosec >= 1e9 (uint32 allows it)."""
        sec = self.clock_step() // RATE_HZ
        return sec, self.rng.choice((NS, NS + 1, 3 * NS, 2 ** 32 - 1))

    def any(self, kinds=('stale', 'stale_offgrid', 'negative', 'future', 'bad_nanosec')):
        kind = self.rng.choice(kinds)
        return kind, getattr(self, kind)()


def _stamp(header, sec_nsec, frame=None):
    header.stamp.sec, header.stamp.nanosec = sec_nsec
    if frame is not None:
        header.frame_id = frame


BAD_FRAMES = ('', 'map', 'base_link', 'odom ', '/odom', 'x' * 300, 'é\u2603', 'odom\x01')


# --- message generators (each returns (label, msg)) --------------------------------------
def rotor_cmd(rng, stamps):
    from sensor_msgs.msg import JointState
    m = JointState()
    kind, st = stamps.any()
    names = list(T.ROTOR_NAMES)
    vel, pos, eff = [400.0] * 4, [0.0] * 4, [2.0] * 4
    case = rng.choice(('len0', 'len3', 'len5', 'names', 'mismatch', 'bad_value', 'valid'))
    if case == 'len0':
        names, vel, pos, eff = [], [], [], []
    elif case == 'len3':
        names, vel, pos, eff = names[:3], vel[:3], pos[:3], eff[:3]
    elif case == 'len5':
        names, vel, pos, eff = names + ['rotor_5'], vel + [1.0], pos + [0.0], eff + [1.0]
    elif case == 'names':
        names = rng.choice(([''] * 4, ['rotor_4', 'rotor_3', 'rotor_2', 'rotor_1'],
                            ['a', 'b', 'c', 'd'], ['rotor_1'] * 4, ['rotor_1', 'rotor_2', '',
                                                                     'rotor_4']))
    elif case == 'mismatch':
        which = rng.choice(('vel', 'pos', 'eff', 'names'))
        if which == 'vel':
            vel = vel[:rng.choice((0, 2, 3))] if rng.random() < 0.5 else vel + [1.0, 2.0]
        elif which == 'pos':
            pos = []
        elif which == 'eff':
            eff = eff[:1]
        else:
            names = names[:2]
    elif case == 'bad_value':
        i = rng.randrange(4)
        vel[i] = rng.choice(BAD_FLOATS)
        if rng.random() < 0.3:
            eff[rng.randrange(4)] = rng.choice(NON_FINITE)
    # 'valid': well-formed contents, at a stamp nobody can take
    m.name, m.velocity, m.position, m.effort = names, vel, pos, eff
    _stamp(m.header, st, rng.choice(('',) + BAD_FRAMES))
    return f'rotor_cmd/{case}/{kind}', m


def odometry(rng, stamps):
    from nav_msgs.msg import Odometry
    m = Odometry()
    kind, st = stamps.any()
    m.pose.pose.orientation.w = 1.0
    m.pose.pose.position.z = 1.0
    case = rng.choice(('bad_value', 'zero_quat', 'bad_quat', 'gimbal', 'frames', 'valid'))
    p, o, tw = m.pose.pose.position, m.pose.pose.orientation, m.twist.twist
    if case == 'bad_value':
        obj, field = rng.choice(((p, 'x'), (p, 'y'), (p, 'z'), (tw.linear, 'x'),
                                 (tw.linear, 'z'), (tw.angular, 'x'), (tw.angular, 'z')))
        setattr(obj, field, rng.choice(BAD_FLOATS))
    elif case == 'zero_quat':
        o.x = o.y = o.z = o.w = 0.0
    elif case == 'bad_quat':
        setattr(o, rng.choice('xyzw'), rng.choice(NON_FINITE + (1e200, -1e200)))
    elif case == 'gimbal':            # theta = 90 deg with a body rate: Euler rates undefined
        o.x, o.y, o.z, o.w = 0.0, math.sqrt(0.5), 0.0, math.sqrt(0.5)
        tw.angular.z = 1.0
    elif case == 'frames':
        m.child_frame_id = rng.choice(BAD_FRAMES)
    _stamp(m.header, st, rng.choice(('odom',) + BAD_FRAMES))
    return f'estimate/{case}/{kind}', m


def measurement(rng, stamps):
    from geometry_msgs.msg import PoseWithCovarianceStamped
    m = PoseWithCovarianceStamped()
    kind, st = stamps.any()
    m.pose.pose.orientation.w = 1.0
    p, o = m.pose.pose.position, m.pose.pose.orientation
    case = rng.choice(('bad_value', 'zero_quat', 'bad_quat', 'covariance', 'valid'))
    if case == 'bad_value':
        setattr(p, rng.choice('xyz'), rng.choice(BAD_FLOATS))
    elif case == 'zero_quat':
        o.w = 0.0
    elif case == 'bad_quat':
        setattr(o, rng.choice('xyzw'), rng.choice(NON_FINITE + (1e200,)))
    elif case == 'covariance':
        cov = np.zeros(36)
        cov[rng.randrange(36)] = rng.choice(BAD_FLOATS)
        m.pose.covariance = cov
    _stamp(m.header, st, rng.choice(('odom',) + BAD_FRAMES))
    return f'measurement/{case}/{kind}', m


def control(rng, stamps):
    from geometry_msgs.msg import WrenchStamped
    m = WrenchStamped()
    kind, st = stamps.any()
    w = m.wrench
    w.force.z = 9.81
    case = rng.choice(('bad_value', 'bad_force_xy', 'valid'))
    if case == 'bad_value':
        obj, field = rng.choice(((w.force, 'z'), (w.torque, 'x'), (w.torque, 'y'),
                                 (w.torque, 'z')))
        setattr(obj, field, rng.choice(BAD_FLOATS))
    elif case == 'bad_force_xy':
        w.force.x = rng.choice(NON_FINITE)
    _stamp(m.header, st, rng.choice(('base_link',) + BAD_FRAMES))
    return f'control/{case}/{kind}', m


def progress(rng, stamps):
    from std_msgs.msg import Int64
    case = rng.choice(('negative', 'int64_min', 'stale', 'int64_max'))
    value = {'negative': -rng.randint(1, 10 ** 9), 'int64_min': INT64_MIN,
             'stale': max(0, stamps.clock_step() - 200 - rng.randint(0, 100)),
             'int64_max': INT64_MAX}[case]
    return f'progress/{case}', Int64(data=value)


def _string(value):
    from std_msgs.msg import String
    return String(data=value)


def ready(rng, stamps):
    case, value = rng.choice((('empty', ''), ('unknown', 'nosuchnode'), ('space', ' '),
                              ('huge', 'n' * 100_000), ('unicode', 'plänt\u2603'),
                              ('ros_name', '/plant'), ('json', '{"node": "plant"}')))
    return f'ready/{case}', _string(value)


END_JUNK = (('empty', ''), ('not_json', 'the end'), ('truncated', '{"last_step": 1'),
            ('array', '[]'), ('number', '5'), ('null', 'null'), ('string', '"completed"'),
            ('bool', 'true'), ('no_last_step', '{"outcome": "completed"}'),
            ('last_step_str', '{"last_step": "x", "outcome": "completed"}'),
            ('last_step_null', '{"last_step": null, "outcome": "aborted"}'),
            ('last_step_float', '{"last_step": 1e400, "outcome": "completed"}'),
            ('last_step_list', '{"last_step": [3], "outcome": "completed"}'),
            ('outcome_int', '{"last_step": 99999999, "outcome": 7}'),
            ('huge', '{' * 100_000), ('deep', '[' * 100_000))


def end(rng, stamps):
    case, value = rng.choice(END_JUNK)
    return f'end/{case}', _string(value)


MEMBERSHIP_JUNK = ('', 'x', '{}', '[]', 'null', '{"action": "add"}', '{"name": "smo"}',
                   '{"action": "add", "name": "Bad Name"}', '{"action": "nuke", "name": "smo"}',
                   '{"action": "add", "name": 5}', '{' * 10_000, '[' * 100_000)


def membership(rng, stamps):
    return 'membership/junk', _string(rng.choice(MEMBERSHIP_JUNK))


# --- the fuzzer ----------------------------------------------------------------------------
def _plan():
    """(topic, message type, generator, number of messages, expected subscribers)."""
    from nav_msgs.msg import Odometry
    from geometry_msgs.msg import PoseWithCovarianceStamped, WrenchStamped
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Int64, String
    plan = [(T.ROTOR_CMD, JointState, rotor_cmd, 700, 2),          # plant, recorder
            (T.MEASUREMENT, PoseWithCovarianceStamped, measurement, 500, 3),
            (T.CONTROL, WrenchStamped, control, 500, 3)]            # smo, ekf, recorder
    for name in OBSERVERS:                                          # plant, controller, recorder
        plan.append((T.estimate_topic(name), Odometry, odometry, 350, 3))
    plan += [(T.SYNC_PROGRESS, Int64, progress, 150, 1),
             (T.SYNC_READY, String, ready, 100, 1),
             (T.SYNC_END, String, end, 100, 1)]
    for attr in ('SYNC_MEMBERSHIP', 'SYNC_JOINED'):
        topic = getattr(T, attr, None)
        if topic is not None:
            plan.append((topic, String, membership, 50, 0))
    return plan


def fuzz(domain_id: int) -> dict:
    """Publish the malformed messages into the live graph; {label: count}, and the sim
    times (s) of /clock at the start and the end of the fuzzing."""
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rosgraph_msgs.msg import Clock

    from quad_msgs_py.qos import qos_for

    rng = random.Random(SEED)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    clock = [0]
    counts: dict[str, int] = {}
    try:
        node = rclpy.create_node('fuzzer', context=context)
        node.create_subscription(Clock, T.CLOCK, lambda m: clock.__setitem__(
            0, max(clock[0], round((m.clock.sec * NS + m.clock.nanosec) * RATE_HZ / NS))),
            qos_for(T.CLOCK))
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        stamps = Stamps(rng, lambda: clock[0])
        plan = _plan()
        pubs = [(node.create_publisher(cls, topic, qos_for(topic)), topic, gen, n, need)
                for topic, cls, gen, n, need in plan]
        deadline = time.monotonic() + MATCH_WATCHDOG_S
        while True:            # volatile topics: publish only once every reader has matched
            executor.spin_once(timeout_sec=0.02)
            unmatched = [(topic, pub.get_subscription_count(), need)
                         for pub, topic, _, _, need in pubs
                         if pub.get_subscription_count() < need]
            if not unmatched and clock[0] > 0:
                break
            assert time.monotonic() < deadline, f'fuzz publishers never matched: {unmatched}'
        # Interleave the topics at random, in short bursts.
        queue = [i for i, (_, _, _, n, _) in enumerate(pubs) for _ in range(n)]
        rng.shuffle(queue)
        t_start = clock[0] / RATE_HZ
        for start in range(0, len(queue), BATCH):
            for i in queue[start:start + BATCH]:
                pub, topic, gen, _, _ = pubs[i]
                label, msg = gen(rng, stamps)
                pub.publish(msg)
                counts[label] = counts.get(label, 0) + 1
            executor.spin_once(timeout_sec=0.0)
            time.sleep(PAUSE_S)
        # Let the readers drain before the publishers (and their history) go away.
        drain_until = time.monotonic() + 1.0
        while time.monotonic() < drain_until:
            executor.spin_once(timeout_sec=0.02)
        t_end = clock[0] / RATE_HZ
    finally:
        rclpy.try_shutdown(context=context)
    return {'counts': counts, 't_start': t_start, 't_end': t_end}


def _read(bag_dir, topics):
    """{topic: [msg]} of the given topics only (rosbags, the independent reader)."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    out = {t: [] for t in topics}
    with Reader(bag_dir) as reader:
        conns = [c for c in reader.connections if c.topic in topics]
        for conn, _, raw in reader.messages(connections=conns):
            out[conn.topic].append(store.deserialize_cdr(raw, conn.msgtype))
    return out


def _bad_input_events(diagnostics):
    from quad_msgs_py.diagnostics import parse_event
    events = []
    for msg in diagnostics:
        for status in msg.status:
            ev = parse_event(status)
            if ev is not None and ev['kind'] == 'bad_input':
                events.append(ev)
    return events


def test_fuzzed_inputs_no_node_exits_plant_stays_finite(tmp_path):
    wall0 = time.monotonic()
    out = tmp_path / 'run'
    # the pacer: the flight lasts at least DURATION_S / 2 of wall time, so the fuzzing (about
    # 6 s) ends before the flight does on any machine
    proc, graph = start_flight(out, '--duration', str(DURATION_S), '--rate', str(RATE_HZ),
                               '--observers', ','.join(OBSERVERS + ('pacer',)),
                               '--feedback', FEEDBACK, *PACER, env=fixture_env())
    nodes = graph['nodes']
    try:
        assert set(nodes) >= {'plant', 'controller', 'recorder', *OBSERVERS}, nodes
        wait_sim_time(graph['domain_id'], FUZZ_AT_S)
        result = fuzz(graph['domain_id'])
        # Right after the fuzzing, before the flight ends: every node is alive.
        dead = {name: n['pid'] for name, n in nodes.items() if not pid_alive(n['pid'])}
        flight_running = proc.poll() is None
        try:
            stdout, stderr = proc.communicate(timeout=HANG_WATCHDOG_S)
        except subprocess.TimeoutExpired:
            proc.kill()
            stdout, stderr = proc.communicate()
            raise AssertionError('quad fly hung after the fuzzing')
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    counts = result['counts']
    total = sum(counts.values())
    print(f'fuzz: {total} messages at sim t = {result["t_start"]:.2f}..{result["t_end"]:.2f} s;'
          f' by topic: ' + json.dumps(_by_prefix(counts)))
    logs = _node_logs(out)
    assert total >= 2000
    assert not dead, f'node processes died under the fuzz: {dead}\n{logs}'
    assert flight_running and result['t_end'] < DURATION_S, (
        'the flight ended before the fuzzing did: the liveness check would prove nothing', result,
        stderr[-3000:])
    assert proc.returncode == 0, (f'quad fly exited {proc.returncode}\nstdout:\n{stdout[-3000:]}'
                                  f'\nstderr:\n{stderr[-3000:]}\n{logs}')
    score = json.loads((out / 'score.json').read_text())
    assert score['outcome'] == 'completed', (score['outcome'], score['events'][:20])
    assert score['steps'] == DURATION_S * RATE_HZ

    bag = _read(out / 'flight', {T.TRUTH, T.DIAGNOSTICS})
    truth = bag[T.TRUTH]
    stamps = [C.header_ns(m) for m in truth]
    assert sorted(set(stamps)) == [C.stamp_ns(k, RATE_HZ) for k in range(DURATION_S * RATE_HZ)]
    assert len(stamps) == len(set(stamps))        # /quad/truth is not fuzzed: one per step
    states = np.array([C.odometry_to_state(m) for m in truth])
    assert np.all(np.isfinite(states)) and np.all(np.abs(states[:, (0, 2, 4)]) < 100.0)

    bad_bag = _bad_input_events(bag[T.DIAGNOSTICS])
    bad_score = [e for e in score['events'] if e['kind'] == 'bad_input']
    by_node: dict[str, int] = {}
    for ev in bad_bag:
        by_node[ev['node']] = by_node.get(ev['node'], 0) + 1
    print(f'bad_input events: score.json {len(bad_score)}, bag /diagnostics {len(bad_bag)}, '
          f'by node {by_node}; test wall {time.monotonic() - wall0:.1f} s')
    # Every malformed message a node reads is one event (about 2000 here, the recorder's
    # own not counted: it publishes no /diagnostics); a burst overflows /diagnostics'
    # KEEP_LAST 100 history, so fewer reach the bag (measured 1115).
    assert len(bad_bag) >= 600, by_node
    assert len(bad_score) >= 600
    for name in ('plant', 'controller', *OBSERVERS):
        assert by_node.get(name, 0) >= 20, by_node
    assert leftover_pids(out) == []


def _by_prefix(counts):
    out: dict[str, int] = {}
    for label, n in counts.items():
        key = label.split('/')[0]
        out[key] = out.get(key, 0) + n
    return out


def _node_logs(out, tail=1500):
    text = []
    for path in sorted((out / 'logs').glob('*.log')):
        body = path.read_text(errors='replace')
        if 'Traceback' in body:
            text.append(f'--- {path.name} ---\n{body[body.index("Traceback"):][:tail]}')
    return '\n'.join(text)
