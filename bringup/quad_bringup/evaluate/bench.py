"""`quad bench`: performance, reported as ratios against anchors measured in the same run.

Anchors (the floors): a two-process rclpy ping-pong on this run's own domain (the
middleware floor: one round trip = two hops, the least a lockstep step can cost) and the
in-process engine stepping the same core classes (the compute floor). Measured: each
observer core's cost per update (relative to the SMO's), the lockstep real-time factor of
plant + controller + SMO + recorder, the cost of each added observer node, the time to
score a bag against the time rosbags alone needs to read it, and sweep throughput for both
engines on 1 and 2 Dask workers (LocalCluster on 127.0.0.1), and the fault latencies:
wall time from a SIGKILL of the feedback observer to the controller's fallback and to the
plant's lockstep timeout, against their configured timeouts (`quad bench --faults` alone).
Issue 12 adds the floors beside each measurement, measured in the same invocation: the bare
lockstep ring (quad_bringup.evaluate.ring: the graph's nodes doing only the graph's
publishes and takes per step, empty payloads) for the SMO graph and the default
four-observer graph, with the count table, in three process layouts (issue 22: one process
per node, all composed in one, a mixed one; quad_bringup.evaluate.bench_ring); the graph's
lockstep real-time factor for both in the same three layouts, each against the ring in its
layout, with each process's CPU per step (quad_bringup.evaluate.bench_graph); the whole
`quad fly` (scoring and plots) against real time; a realtime flight's late commands. Issue 23:
each core's step cost compiled against the same source uncompiled, the in-process engine
with the bag, CDR in memory and lean, lean sweeps on 1 and 2 workers and the tuned study's
projection (quad_bringup.evaluate.bench_numerics); and each goal of the issue next to its
measurement ("met" / "not met"). `--only` picks
sections (SECTIONS). `live_view`: the CPU per step `quad fly --foxglove` adds to the
recorder (live_view_costs, docs/live-view.md).
Nothing here is asserted; tests never assert speed.
"""
from __future__ import annotations

import copy
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from ..config import resolve
from ..launch.domain import DomainLease, apply_to_this_process, run_environment

PING_TOPIC = '/quad/sync/bench_ping'
PONG_TOPIC = '/quad/sync/bench_pong'

_ECHO = r'''
import rclpy, sys
from rclpy.experimental import EventsExecutor
from std_msgs.msg import Float64MultiArray
from quad_msgs_py.qos import STEP_QOS
rclpy.init()
node = rclpy.create_node('bench_echo')
pub = node.create_publisher(Float64MultiArray, sys.argv[2], STEP_QOS)
node.create_subscription(Float64MultiArray, sys.argv[1], pub.publish, STEP_QOS)
ex = EventsExecutor(); ex.add_node(node)
try:
    while rclpy.ok():
        ex.spin_once(timeout_sec=0.1)
except BaseException:
    pass
'''


def ping_pong(round_trips: int = 2000) -> float:
    """Round trips per second between this process and an echo process (24 float64)."""
    import rclpy
    from rclpy.experimental import EventsExecutor
    from std_msgs.msg import Float64MultiArray

    from quad_msgs_py.qos import STEP_QOS
    lease = DomainLease.acquire()
    env = run_environment(lease.domain_id, 'bench')
    apply_to_this_process(lease.domain_id, 'bench')
    echo = subprocess.Popen([sys.executable, '-c', _ECHO, PING_TOPIC, PONG_TOPIC], env=env,
                            start_new_session=True)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=lease.domain_id)
    try:
        node = rclpy.create_node('bench_ping', context=context)
        got = []
        pub = node.create_publisher(Float64MultiArray, PING_TOPIC, STEP_QOS)
        node.create_subscription(Float64MultiArray, PONG_TOPIC, lambda m: got.append(1), STEP_QOS)
        ex = EventsExecutor(context=context)
        ex.add_node(node)
        msg = Float64MultiArray(data=[0.0] * 24)
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and not got:       # until matched both ways
            pub.publish(msg)
            ex.spin_once(timeout_sec=0.05)
        time.sleep(0.3)
        for _ in range(50):
            ex.spin_once(timeout_sec=0.01)
        got.clear()
        t0 = time.perf_counter()
        for i in range(round_trips):
            pub.publish(msg)
            n = len(got)
            while len(got) == n:
                ex.spin_once(timeout_sec=1.0)
                if time.perf_counter() - t0 > 120:
                    raise RuntimeError('ping-pong stalled')
        return round_trips / (time.perf_counter() - t0)
    finally:
        rclpy.try_shutdown(context=context)
        echo.terminate()
        echo.wait(timeout=10)
        lease.release()


def scoring_ratio(duration_s: float) -> tuple[float, float, float]:
    """(score_bag seconds, rosbags read seconds, ratio) on an all-observer in-process bag."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    from ..engine.inprocess import fly
    from .score import score_bag
    with tempfile.TemporaryDirectory(prefix='quad-bench-') as tmp:
        bag = Path(tmp) / 'flight'
        fly(resolve(None, [], duration_s=duration_s), bag)
        store = get_typestore(Stores.ROS2_JAZZY)
        t0 = time.perf_counter()
        with Reader(bag) as reader:
            for conn, _, raw in reader.messages():
                store.deserialize_cdr(raw, conn.msgtype)
        t_rosbags = time.perf_counter() - t0
        t0 = time.perf_counter()
        score_bag(bag)
        t_score = time.perf_counter() - t0
    return t_score, t_rosbags, t_score / t_rosbags


def sweep_throughput(engine: str, workers: int, flights: int, duration_s: float) -> float:
    """Simulated seconds per wall second of a sweep of `flights` case-A flights."""
    from .sweep import run_sweep
    jobs = []
    for seed in range(1, flights + 1):
        cfg = resolve(None, [], seed=seed, duration_s=duration_s)
        jobs.append({'name': f'A-{seed}-mlnn', 'config': cfg, 'engine': engine,
                     'shared_dir': None})
    with tempfile.TemporaryDirectory(prefix='quad-bench-sweep-') as tmp:
        result = run_sweep(jobs, Path(tmp), None, workers, show_progress=False)
    if result['failures']:
        raise RuntimeError(f'bench sweep failed: {result["failures"]}')
    return result['sim_s'] / result['wall_s']


def fault_latency(mode: str, kill_at_s: float = 3.0) -> dict:
    """SIGKILL the feedback observer (smo; ekf beside it) of a live graph at sim time
    kill_at_s (as this process hears /clock); wall seconds from the kill to the controller's
    fallback (/quad/feedback) and, in lockstep, to the plant's timeout event for it."""
    import signal

    from diagnostic_msgs.msg import DiagnosticArray
    from std_msgs.msg import String

    from quad_msgs_py import topics as T
    from quad_msgs_py.diagnostics import parse_event
    from quad_msgs_py.qos import qos_for

    from ..launch.session import GraphSession, wait_live_graph

    with tempfile.TemporaryDirectory(prefix='quad-bench-') as tmp:
        out = Path(tmp) / 'run'
        argv = [sys.executable, '-m', 'quad_bringup.cli', 'fly', '--quiet', '--out', str(out),
                '--duration', str(kill_at_s + 8.0), '--observers', 'smo,ekf', '--feedback', 'smo',
                '--layout', 'processes']            # a signal to one node: its own process
        if mode == 'realtime':
            argv.append('--realtime')
        env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
        proc = subprocess.Popen(argv, env=env, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
        seen = {'fallback': None, 'timeout': None, 'fallback_event': False}
        try:
            graph = wait_live_graph(out, proc, need_topics=False)
            with GraphSession(graph['domain_id'], graph['run_id'], 'bench_faults') as session:
                def on_diagnostics(m):
                    for e in filter(None, map(parse_event, m.status)):
                        if (e['kind'] == 'timeout' and e['node'] == 'plant' and 'smo' in
                                e['detail'] and seen['timeout'] is None):
                            seen['timeout'] = time.monotonic()
                        seen['fallback_event'] |= e['kind'] == 'fallback'

                def on_feedback(m):
                    if m.data != 'smo' and seen['fallback'] is None:
                        seen['fallback'] = time.monotonic()
                session.node.create_subscription(DiagnosticArray, T.DIAGNOSTICS,
                                                 on_diagnostics, qos_for(T.DIAGNOSTICS))
                session.node.create_subscription(String, T.FEEDBACK, on_feedback,
                                                 qos_for(T.FEEDBACK))
                if session.signal_at(kill_at_s, graph['nodes']['smo']['pid'],
                                     signal.SIGKILL) is None:
                    raise RuntimeError('bench flight did not reach the kill time')
                killed = time.monotonic()
                session.spin_until(lambda: seen['fallback'] is not None and seen['fallback_event']
                                   and (mode == 'realtime' or seen['timeout'] is not None), 30.0)
            proc.wait(timeout=300)
            steps = _fallback_steps(out, 'smo')
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    return {'fallback_s': None if seen['fallback'] is None else seen['fallback'] - killed,
            'timeout_s': None if seen['timeout'] is None else seen['timeout'] - killed,
            'fallback_steps': steps}


def _fallback_steps(out: Path, victim: str) -> int | None:
    """Steps of the plant's clock from the victim's last estimate in the bag to the
    controller's fallback from it (its event names the clock as the controller heard it).
    None without both."""
    import re

    from .flightdata import FlightData, ScoreError
    try:
        score = json.loads((out / 'score.json').read_text())
        data = FlightData(out / 'flight')
        rate = float(json.loads((out / 'config.json').read_text())['run']['rate_hz'])
    except (OSError, ValueError, KeyError, ScoreError):
        return None
    clock = next((re.search(r"the plant's clock at step (\d+)", e['detail'])
                  for e in score['events'] if e['kind'] == 'fallback'
                  and e['detail'].startswith(f'{victim} -> ')), None)
    series = data.estimates.get(victim)
    if clock is None or series is None or not len(series.stamps):
        return None
    return int(clock.group(1)) - int(round(int(series.stamps.max()) * rate / 1e9))


def fault_rows(reps: int) -> list:
    """Worst case over `reps` kills per mode, against the configured timeouts."""
    cfg = resolve(None, [])
    fallback_cfg = cfg['controller']['fallback_timeout_s']
    timeout_cfg = cfg['run']['timeout_s']
    rows = []
    rate = cfg['run']['rate_hz']
    for mode in ('lockstep', 'realtime'):
        # realtime: after the start-up grace of run.realtime.deadline_grace_steps (3 s), when
        # a missed deadline falls back (before it, liveliness: its lease, 40 steps)
        kill_at = 3.0 if mode == 'lockstep' else max(
            3.0, cfg['run']['realtime']['deadline_grace_steps'] / rate + 3.0)
        runs = [fault_latency(mode, kill_at) for _ in range(reps)]
        fallback = max(r['fallback_s'] for r in runs if r['fallback_s'] is not None)
        typical = sorted(r['fallback_s'] for r in runs if r['fallback_s'] is not None)
        where = f'median {typical[len(typical) // 2]:.2f} s'
        if mode == 'realtime':
            steps = sorted(r['fallback_steps'] for r in runs if r['fallback_steps'] is not None)
            deadline = cfg['run']['realtime']['deadline_steps']
            rows.append((f'fault, realtime: SIGKILL of the feedback observer to fallback, worst '
                         f'of {reps} (steps of the plant\'s clock after its last estimate)',
                         steps[-1] if steps else None,
                         f'median {steps[len(steps) // 2] if steps else None}; the QoS deadline '
                         f'run.realtime.deadline_steps = {deadline}; the plant holds its last '
                         f'command meanwhile; wall {where}'))
            continue
        rows.append((f'fault, {mode}: SIGKILL of the feedback observer to fallback, worst '
                     f'of {reps} (wall s)', fallback,
                     f'{fallback / fallback_cfg:.2f} x controller.fallback_timeout_s = '
                     f'{fallback_cfg:g}; {where}'))
        if mode == 'lockstep':
            timeout = max(r['timeout_s'] for r in runs if r['timeout_s'] is not None)
            rows.append((f'fault, lockstep: SIGKILL to the plant\'s timeout, worst of {reps} '
                         f'(wall s)', timeout,
                         f'{timeout / timeout_cfg:.2f} x run.timeout_s = {timeout_cfg:g}'))
    return rows


def _fly_argv(out: Path, duration_s: float, realtime: bool = False, extra=()) -> list:
    argv = [sys.executable, '-m', 'quad_bringup.cli', 'fly', '--quiet', '--out', str(out),
            '--duration', str(duration_s), *extra]
    return argv + (['--realtime'] if realtime else [])


def _parse_flight_line(stderr: str) -> tuple[float | None, float | None]:
    """(sim s, wall s) from `quad fly`'s last line ('... X sim s in Y wall s ...')."""
    import re
    m = re.search(r'([0-9.]+) sim s in ([0-9.]+) wall s', stderr)
    return (float(m.group(1)), float(m.group(2))) if m else (None, None)


def quad_fly_timing(duration_s: float, extra=()) -> dict:
    """The whole `quad fly` of the default graph (a new process: imports, start-up, the
    flight, scoring, plots, the table), wall seconds from spawn to exit; start-up = spawn
    to the launcher writing the flight's DDS graph (at the recorder's first progress, the
    moment the launcher's wall_s starts); flight_s = the launcher's wall_s."""
    from ..launch.session import wait_live_graph
    with tempfile.TemporaryDirectory(prefix='quad-bench-fly-') as tmp:
        out = Path(tmp) / 'run'
        err = open(Path(tmp) / 'stderr.txt', 'w+')
        t0 = time.monotonic()
        proc = subprocess.Popen(_fly_argv(out, duration_s, extra=extra), stdout=subprocess.DEVNULL,
                                stderr=err, env=dict(os.environ,
                                                     ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST'))
        try:
            wait_live_graph(out, proc, need_topics=True, timeout_s=180)
            startup = time.monotonic() - t0
            code = proc.wait(timeout=1800)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        total = time.monotonic() - t0
        err.seek(0)
        sim, flight = _parse_flight_line(err.read())
        err.close()
        plotted = (out / 'plots').is_dir() and any((out / 'plots').iterdir())
        scored = (out / 'score.json').exists()
    if code != 0:
        raise RuntimeError(f'bench quad fly exited with {code}')
    sim = sim if sim is not None else duration_s
    return {'sim_s': sim, 'total_s': total, 'startup_s': startup, 'flight_s': flight,
            'after_startup_s': total - startup, 'rtf_whole': sim / total,
            'rtf_after_startup': sim / (total - startup), 'scored': scored, 'plotted': plotted}


# A Foxglove WebSocket client in its own process (so its CPU is not the bench's): subscribes
# to every advertised channel, prints "first" at its first message data frame, counts those
# not logged at the warm-up's log time (argv[2]), prints the count when the server closes
# the connection. Needs `websockets` (a test dependency, ros2_ws/requirements.txt).
_WARM_LOG_TIME = 2 ** 62
_FOXGLOVE_CLIENT = r'''
import json, struct, sys
from websockets.sync.client import connect
warm = int(sys.argv[2])
ws = connect(sys.argv[1], subprotocols=['foxglove.sdk.v1'], proxy=None, compression=None,
             max_size=None, max_queue=None, legacy=True)
n, state = 0, 'advertised?'
try:
    while True:
        frame = ws.recv()
        if isinstance(frame, str):
            msg = json.loads(frame)
            if msg.get('op') == 'advertise' and state == 'advertised?':
                state = 'subscribed'
                ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
                    {'id': c['id'], 'channelId': c['id']} for c in msg['channels']]}))
        elif frame[:1] == b'\x01':
            if state == 'subscribed':
                state = 'receiving'
                print('first', flush=True)
            n += struct.unpack_from('<Q', frame, 5)[0] != warm
except Exception:
    pass
print(n, flush=True)
'''


def live_view_costs(cfg: dict, seconds: float, repeats: int = 3) -> dict:
    """Microseconds per step the live view (quad_bringup.record.live_view, `quad fly
    --foxglove`) adds to the recorder: one in-process flight's per-step messages (the bytes
    the recorder receives, `engine.inprocess.fly(on_message=...)`), fed step by step through
    the recorder's per-message work (its stamp read and BagWriter.write into a temporary
    bag) alone, then with LiveView.forward and no client, then with a client (another
    process) subscribed to every channel. Best of `repeats` per variant; wall and process
    CPU (the SDK's sending threads included) per step."""
    import threading

    from quad_msgs_py import convert as C
    from quad_msgs_py import topics as T

    from ..engine.inprocess import fly
    from ..record.bag import BagWriter, qos_yaml
    from ..record.live_view import LiveView
    flight_cfg = copy.deepcopy(cfg)
    flight_cfg['run'].update(duration_s=seconds)
    observers = list(flight_cfg['run']['observers'])
    topics = dict(T.per_step_topics(observers))
    by_step: dict[int, list] = {}

    def keep(topic, data, stamp_ns):
        if topic in topics:
            by_step.setdefault(stamp_ns, []).append((topic, bytes(data)))
    fly(flight_cfg, on_message=keep)
    steps = [by_step[s] for s in sorted(by_step)]
    n_steps = len(steps)
    per_step = sum(len(s) for s in steps) / n_steps
    bytes_per_step = sum(len(d) for s in steps for _, d in s) / n_steps

    def run(view) -> tuple[float, float]:
        with tempfile.TemporaryDirectory(prefix='quad-bench-live-') as tmp:
            writer = BagWriter(Path(tmp) / 'bag')
            for topic, type_name in topics.items():
                writer.add_topic(topic, type_name, qos_yaml())
            forward = view.forward if view is not None else None
            w0, c0 = time.perf_counter(), time.process_time()
            for messages in steps:
                for topic, data in messages:
                    stamp = C.raw_stamp_ns(data)
                    writer.write(topic, data, stamp, stamp)
                    if forward is not None:
                        forward(topic, data, stamp)
            wall, cpu = time.perf_counter() - w0, time.process_time() - c0
            writer.close()
        return wall / n_steps * 1e6, cpu / n_steps * 1e6

    def best(view):
        runs = [run(view) for _ in range(repeats)]
        return min(r[0] for r in runs), min(r[1] for r in runs)

    out = {'steps': n_steps, 'messages_per_step': per_step, 'bytes_per_step': bytes_per_step,
           'topics': len(topics)}
    out['base_wall_us'], out['base_cpu_us'] = best(None)
    view = LiveView('127.0.0.1', 0)
    try:
        for topic, type_name in topics.items():
            view.add_topic(topic, type_name)
        out['no_client_wall_us'], out['no_client_cpu_us'] = best(view)
        try:
            import websockets  # noqa: F401 - the client process needs it
        except ImportError:
            return out
        client = subprocess.Popen([sys.executable, '-c', _FOXGLOVE_CLIENT, view.url,
                                   str(_WARM_LOG_TIME)],
                                  stdout=subprocess.PIPE, text=True, start_new_session=True)
        try:
            first = []
            reader = threading.Thread(target=lambda: first.append(client.stdout.readline()),
                                      daemon=True)
            reader.start()
            warm = steps[0]
            deadline = time.monotonic() + 60
            while reader.is_alive() and time.monotonic() < deadline:   # until it receives
                for topic, data in warm:
                    view.forward(topic, data, _WARM_LOG_TIME)
                reader.join(0.01)
            if not first or first[0].strip() != 'first':
                return out
            out['client_wall_us'], out['client_cpu_us'] = best(view)
            sent = repeats * n_steps * per_step
            view.close()                                # the client sees the end and counts
            count = client.communicate(timeout=60)[0].split()
            if count and count[-1].isdigit():
                out['client_delivered'] = min(1.0, int(count[-1]) / sent)
        finally:
            if client.poll() is None:
                client.kill()
                client.wait()
    finally:
        view.close()
    return out


def realtime_flight(duration_s: float) -> dict:
    """A default-graph realtime `quad fly`: the plant's late commands (score.json's `plant`
    section) over the steps flown, and the lateness of each command as a bench listener
    hears it: arrival of rotor_cmd_k minus arrival of /clock for step k+1 (the plant holds
    cmd_k if it has not got it when its timer publishes k+1), worst and count > 0. The
    listener is one more reliable reader of /clock and /quad/rotor_cmd, joined once the
    flight is under way (the first steps are not heard)."""
    from quad_msgs_py import convert as C
    from quad_msgs_py import topics as T
    from quad_msgs_py.qos import STEP_QOS
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    from ..launch.session import GraphSession, wait_live_graph
    rate = 200.0
    with tempfile.TemporaryDirectory(prefix='quad-bench-rt-') as tmp:
        out = Path(tmp) / 'run'
        proc = subprocess.Popen(_fly_argv(out, duration_s, realtime=True),
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST'))
        clock_at, cmd_at = {}, {}
        try:
            graph = wait_live_graph(out, proc, need_topics=False, timeout_s=180)
            with GraphSession(graph['domain_id'], graph['run_id'], 'bench_realtime') as session:
                def heard(store):
                    def on(data):
                        try:
                            store[int(round(C.raw_stamp_ns(data) * rate / 1e9))] = time.monotonic()
                        except C.MessageError:
                            pass
                    return on
                session.node.create_subscription(Clock, T.CLOCK, heard(clock_at), STEP_QOS,
                                                 raw=True)
                session.node.create_subscription(JointState, T.ROTOR_CMD, heard(cmd_at),
                                                 STEP_QOS, raw=True)
                session.spin_until(lambda: proc.poll() is not None, duration_s * 3 + 120)
            proc.wait(timeout=300)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        score = json.loads((out / 'score.json').read_text()) if (out / 'score.json').exists() \
            else {}
    plant = score.get('plant') or {}
    steps = score.get('steps') or int(duration_s * rate)
    late = [cmd_at[k] - clock_at[k + 1] for k in cmd_at if k + 1 in clock_at]
    positive = [x for x in late if x > 0]
    return {'late_commands': plant.get('late_commands'), 'steps': steps,
            'late_fraction': (plant['late_commands'] / steps
                              if plant.get('late_commands') is not None else None),
            'outcome': score.get('outcome'),
            'heard_pairs': len(late), 'heard_late': len(positive),
            'worst_late_ms': max(positive) * 1e3 if positive else 0.0 if late else None,
            'plant_max_late_ms': plant.get('max_late_ms')}


SECTIONS = ('ping', 'costs', 'ring', 'graph', 'inprocess', 'sweep', 'fly', 'realtime',
            'scoring', 'faults', 'live_view')
DEFAULT_OBSERVERS = ['mlnn', 'shlnn', 'ekf', 'smo']


def print_rows(rows):
    width = max(len(r[0]) for r in rows)
    for name, value, ratio in rows:
        shown = f'{value:10.2f}' if value is not None else f'{"n/a":>10}'
        print(f'{name:<{width}}  {shown}' + (f'   ({ratio})' if ratio else ''))


def print_goals(goals):
    """Each goal of the performance issues (12, 22, 23) beside its measurement."""
    if not goals:
        return
    width = max(len(g[0]) for g in goals)
    print('goals (issues 12, 22, 23):')
    for name, measured, target, met in goals:
        print(f'  {name:<{width}}  {measured:<28} goal {target:<14} '
              f'{"met" if met else "not met"}')


def parse_only(text: str | None) -> set:
    if not text:
        return set(SECTIONS)
    picked = {s.strip() for s in text.split(',') if s.strip()}
    unknown = picked - set(SECTIONS)
    if unknown:
        raise SystemExit(f'quad bench: unknown section(s) {sorted(unknown)}; '
                         f'choose from {",".join(SECTIONS)}')
    return picked


def main(args) -> int:
    if args.faults:
        print_rows(fault_rows(1 if args.quick else 3))
        return 0
    only = parse_only(getattr(args, 'only', None))
    quick = args.quick
    duration = 2.0 if quick else float(args.duration)
    # The base graph: the SMO alone feeding the controller (the cheapest observer).
    smo_sets = ['run.observers=[smo]', 'controller.feedback=smo']
    cfg = resolve(None, smo_sets, duration_s=duration)
    default_cfg = resolve(None, [], duration_s=duration)
    rate = cfg['run']['rate_hz']
    rows, goals, summary = [], [], {}
    print(f'quad bench: {duration} sim s per graph run, {rate} Hz, {os.cpu_count()} cores, '
          f'sections {",".join(s for s in SECTIONS if s in only)}', file=sys.stderr)
    pp = ip = None
    if 'ping' in only:
        pp = ping_pong(500 if quick else 3000)
        rows.append(('middleware floor: ping-pong round trips/s', pp, None))
        summary['ping_pong_rtps'] = pp
    if 'inprocess' in only:
        from .bench_numerics import inprocess_section
        inprocess_section(rows, goals, summary, 10.0 if quick else 30.0, quick)
        ip = summary['inprocess_rtf']
    if 'costs' in only:
        from .bench_numerics import costs_section
        costs_section(rows, goals, summary, 2.0 if quick else 10.0, rate)
    if 'ring' in only:
        from .bench_ring import ring_section
        ring_section(
            rows, goals, summary,
            [('smo', ['smo'], 'smo'),
             ('default', DEFAULT_OBSERVERS, default_cfg['controller']['feedback'])],
            n_steps=1000 if quick else 4000, rate=rate,
            window=int(cfg['run']['recorder_window_steps']), ping_pong=pp)
    if 'graph' in only:
        from .bench_graph import graph_section
        graph_section(rows, goals, summary, [('smo', cfg), ('default', default_cfg)],
                      ring_rtf=summary.get('ring_rtf', {}), duration=duration, rate=rate,
                      inprocess_rtf=ip, ping_pong=pp)
    if 'fly' in only:
        fly_s = 10.0 if quick else 100.0
        f = quad_fly_timing(fly_s)
        rows.append((f'quad fly, default graph, {fly_s:.0f} s: whole wall s (start-up, flight, '
                     'scoring, plots)', f['total_s'],
                     f'{f["rtf_whole"]:.2f} x real time; start-up {f["startup_s"]:.1f} s, '
                     f'flight {f["flight_s"] or float("nan"):.1f} s, scoring + plots + exit '
                     f'{f["total_s"] - f["startup_s"] - (f["flight_s"] or 0):.1f} s'))
        rows.append(('quad fly real-time factor, start-up excluded (flight, scoring, plots)',
                     f['rtf_after_startup'], f'{f["sim_s"]:.0f} sim s in '
                     f'{f["after_startup_s"]:.1f} s; scored {f["scored"]}, plotted {f["plotted"]}'))
        goals.append(('quad fly (start-up excluded)', f'{f["rtf_after_startup"]:.2f} x real time',
                      '>= 5 x', f['rtf_after_startup'] >= 5))
        summary['quad_fly'] = f
        # issue 22: the marginal real-time factor of a whole quad fly (scoring and plots
        # included), a long flight against a short one, in the default layout
        short_s, long_s = (5.0, 15.0) if quick else (10.0, 60.0)
        marginal = {}
        for label, extra, goal in (('smo', ('--observers', 'smo', '--feedback', 'smo'), 10),
                                   ('default', (), 5)):
            short, long = quad_fly_timing(short_s, extra), quad_fly_timing(long_s, extra)
            marginal[label] = m = (long['sim_s'] - short['sim_s']) / (long['total_s']
                                                                      - short['total_s'])
            rows.append((f'quad fly marginal real-time factor, {label} graph '
                         f'({default_cfg["run"]["layout"]})', m,
                         f'{long_s:.0f} s flight {long["total_s"]:.1f} s against {short_s:.0f} '
                         f's {short["total_s"]:.1f} s, scoring and plots included'))
            goals.append((f'quad fly marginal, {label} graph (issue 22)', f'{m:.2f} x real time',
                          f'>= {goal} x', m >= goal))
        summary['quad_fly_marginal'] = marginal
    if 'realtime' in only:
        rt_s = 10.0 if quick else 60.0
        r = realtime_flight(rt_s)
        frac = r['late_fraction']
        rows.append((f'realtime, default graph, {rt_s:.0f} s: late commands held (% of steps)',
                     None if frac is None else frac * 100,
                     f'{r["late_commands"]} of {r["steps"]} steps (plant, score.json); '
                     f'outcome {r["outcome"]}'))
        rows.append(('realtime: worst lateness of a held command, as the plant measured it (ms)',
                     r['plant_max_late_ms'], 'score.json plant.max_late_ms: arrival minus the '
                     'wall time it was due; a command that never came is not in it'))
        rows.append(('realtime: worst lateness of a command, as a listener hears it (ms)',
                     r['worst_late_ms'],
                     f'{r["heard_late"]} of {r["heard_pairs"]} heard commands after the next '
                     '/clock'))
        if frac is not None:
            goals.append(('realtime late commands', f'{frac * 100:.3f} % of steps', '<= 0.1 %',
                          frac <= 0.001))
        summary['realtime'] = r
    if 'scoring' in only:
        t_score, t_rosbags, score_ratio = scoring_ratio(10.0 if quick else 100.0)
        rows.append((f'scoring a {10 if quick else 100} s all-observer bag (s)', t_score,
                     f'{score_ratio:.2f} x the {t_rosbags:.2f} s rosbags alone needs to read it'))
        goals.append(('scoring faster than rosbags reading', f'{score_ratio:.2f} x rosbags',
                      '< 1 x', score_ratio < 1))
        summary['scoring_over_rosbags'] = score_ratio
    if 'sweep' in only:
        flights, sweep_s = (2, 2.0) if quick else (4, 20.0)
        throughput = {}
        for engine in ('inprocess', 'graph'):
            for workers in (1, 2):
                throughput[f'{engine}_{workers}'] = r = sweep_throughput(engine, workers,
                                                                         flights, sweep_s)
                rows.append((f'sweep throughput, {engine} engine, {workers} Dask worker(s) '
                             f'(sim s / wall s)', r,
                             f'{flights} flights of {sweep_s:.0f} s' + (
                                 f'; {r / throughput[f"{engine}_1"]:.2f} x 1 worker'
                                 if workers == 2 else '')))
        flight_rate = throughput['inprocess_1']
        versus = summary.get('inprocess', {}).get('four_bag')
        goals.append(('sweep flight (in-process, 1 worker)', f'{flight_rate:.1f} x real time'
                      + (f' = {flight_rate / versus:.2f} of in-process with bag' if versus else ''),
                      '>= 20 x (half)', flight_rate >= 20 and (versus is None
                                                              or flight_rate >= versus / 2)))
        summary['sweep_sim_s_per_wall_s'] = throughput
    if 'faults' in only:
        rows += fault_rows(1 if quick else 3)
    if 'live_view' in only:
        lv_s = 2.0 if quick else 10.0
        lv = live_view_costs(default_cfg, lv_s, repeats=2 if quick else 3)
        base = lv['base_wall_us']
        what = (f'{lv["messages_per_step"]:.0f} per-step messages, '
                f'{lv["bytes_per_step"]:.0f} B per step, {lv["steps"]} steps of a '
                f'{lv_s:.0f} s default flight')
        rows.append(('live view: recorder per-message work (stamp, bag write), us per step',
                     base, f'{what}; CPU {lv["base_cpu_us"]:.1f} us'))
        for key, label in (('no_client', 'no client'), ('client', 'a client subscribed to all')):
            if f'{key}_wall_us' not in lv:
                rows.append((f'live view: + forward, {label}, us per step', None,
                             'not measured (no `websockets`, or the client did not connect)'))
                continue
            wall, cpu = lv[f'{key}_wall_us'], lv[f'{key}_cpu_us']
            delivered = (f'; the client got {lv["client_delivered"]:.1%} of the messages'
                         if key == 'client' and 'client_delivered' in lv else '')
            rows.append((f'live view: + forward, {label}, us per step', wall,
                         f'+{wall - base:.1f} us wall, +{cpu - lv["base_cpu_us"]:.1f} us CPU '
                         f'(all threads) per step over the loop without it{delivered}'))
        summary['live_view_us_per_step'] = lv
    if rows:
        print_rows(rows)
    print_goals(goals)
    summary['goals'] = {name: bool(met) for name, _, _, met in goals}
    print(json.dumps(summary))
    return 0
