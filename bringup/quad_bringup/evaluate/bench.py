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


def inprocess_rtf(cfg: dict) -> float:
    from ..engine.inprocess import fly
    t0 = time.perf_counter()
    fly(cfg)
    return cfg['run']['duration_s'] / (time.perf_counter() - t0)


def graph_run(cfg: dict):
    from ..launch.launcher import launch
    with tempfile.TemporaryDirectory(prefix='quad-bench-') as tmp:
        result = launch(cfg, Path(tmp) / 'run', show_progress=False, score=False)
    if result.outcome != 'completed':
        raise RuntimeError(f'bench flight {result.outcome}: {result.reason}')
    return result


def with_extra_observers(cfg: dict, n: int) -> dict:
    """n more SMO instances as user-class observers (smo_2, smo_3, ...)."""
    cfg = copy.deepcopy(cfg)
    for i in range(2, 2 + n):
        name = f'smo_{i}'
        cfg['run']['observers'].append(name)
        cfg['run']['observer_classes'][name] = 'quad_observers.smo:SlidingModeObserver'
        cfg[name] = copy.deepcopy(cfg['smo'])
    return cfg


def observer_costs(cfg: dict, seconds: float) -> dict:
    """Microseconds per update of each built-in observer core, replayed on one recorded
    in-process flight (the numerics alone, no messages)."""
    from quad_observers.registry import BUILTIN, load_class, observer_config
    from quad_plant.mixing import mix
    from quad_plant.params import initial_rotor_speeds, vehicle_params

    from ..engine.inprocess import fly
    flight_cfg = copy.deepcopy(cfg)
    flight_cfg['run'].update(duration_s=seconds, observers=['smo'], truth_oracle=False)
    flight_cfg['controller']['feedback'] = 'smo'
    record = fly(flight_cfg)
    dt = 1.0 / cfg['run']['rate_hz']
    hover = mix(initial_rotor_speeds(cfg), vehicle_params(cfg['vehicle']))
    costs = {}
    for name in sorted(n for n in BUILTIN if n != 'truth'):
        observer = load_class(name)(observer_config(cfg, name), dt)
        observer.reset(record.measurement[0], hover)
        u_prev = [hover] + list(record.control[:-1])
        t0 = time.perf_counter()
        for y, u in zip(record.measurement, u_prev):
            observer.step(y, u, dt)
        costs[name] = (time.perf_counter() - t0) / len(record.t) * 1e6
    return costs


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
                '--duration', str(kill_at_s + 8.0), '--observers', 'smo,ekf', '--feedback', 'smo']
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
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    return {'fallback_s': None if seen['fallback'] is None else seen['fallback'] - killed,
            'timeout_s': None if seen['timeout'] is None else seen['timeout'] - killed}


def fault_rows(reps: int) -> list:
    """Worst case over `reps` kills per mode, against the configured timeouts."""
    cfg = resolve(None, [])
    fallback_cfg = cfg['controller']['fallback_timeout_s']
    timeout_cfg = cfg['run']['timeout_s']
    rows = []
    rate = cfg['run']['rate_hz']
    for mode in ('lockstep', 'realtime'):
        runs = [fault_latency(mode) for _ in range(reps)]
        fallback = max(r['fallback_s'] for r in runs if r['fallback_s'] is not None)
        typical = sorted(r['fallback_s'] for r in runs if r['fallback_s'] is not None)
        where = f'median {typical[len(typical) // 2]:.2f} s'
        if mode == 'realtime':
            where += f'; the plant held its last command meanwhile, about {fallback * rate:.0f} steps'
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


def print_rows(rows):
    width = max(len(r[0]) for r in rows)
    for name, value, ratio in rows:
        print(f'{name:<{width}}  {value:10.2f}' + (f'   ({ratio})' if ratio else ''))


def main(args) -> int:
    if args.faults:
        print_rows(fault_rows(1 if args.quick else 3))
        return 0
    duration = 2.0 if args.quick else float(args.duration)
    # The base graph: the SMO alone feeding the controller (the cheapest observer).
    cfg = resolve(None, ['run.observers=[smo]', 'controller.feedback=smo'], duration_s=duration)
    rows = []
    print(f'quad bench: {duration} sim s per graph run, {cfg["run"]["rate_hz"]} Hz, '
          f'{os.cpu_count()} cores', file=sys.stderr)
    pp = ping_pong(500 if args.quick else 3000)
    rows.append(('middleware floor: ping-pong round trips/s', pp, None))
    ip = inprocess_rtf(resolve(None, ['run.observers=[smo]', 'controller.feedback=smo'],
                               duration_s=max(duration, 10.0)))
    rows.append(('compute floor: in-process real-time factor', ip, None))
    costs = observer_costs(resolve(None, []), 2.0 if args.quick else 10.0)
    for name, micros in costs.items():
        rows.append((f'observer core cost: {name}, us per update', micros,
                     f'{micros / costs["smo"]:.2f} x smo; {micros * cfg["run"]["rate_hz"] / 1e4:.1f} '
                     f'% of one core at {cfg["run"]["rate_hz"]:.0f} Hz'))
    run = graph_run(cfg)
    base = run.real_time_factor
    steps_per_s = base * cfg['run']['rate_hz']
    rows.append(('graph lockstep real-time factor (plant, controller, smo, recorder)', base,
                 f'{base / ip:.3f} of in-process; {steps_per_s / pp:.3f} steps per ping-pong round trip'))
    for n in (1, 2):
        rtf = graph_run(with_extra_observers(cfg, n)).real_time_factor
        per_obs_ms = (1 / (rtf * cfg['run']['rate_hz']) - 1 / steps_per_s) * 1e3 / n
        rows.append((f'graph real-time factor with {n} added observer node(s)', rtf,
                     f'{rtf / base:.3f} of the base graph; {per_obs_ms:.3f} ms per step per added observer'))
    # Where the time goes: each process's CPU time per step of the base graph run (the
    # launcher includes its start-up imports); wall per step is what lockstep pays.
    n_steps = duration * cfg['run']['rate_hz']
    wall_ms = run.wall_s / n_steps * 1e3
    for name, cpu in sorted(run.cpu_s.items(), key=lambda kv: -kv[1]):
        rows.append((f'  CPU ms per step: {name}', cpu / n_steps * 1e3,
                     f'{cpu / run.wall_s:.0%} of one core'))
    rows.append(('  wall ms per step (lockstep)', wall_ms,
                 f'{sum(run.cpu_s.values()) / n_steps * 1e3 / wall_ms:.2f} cores busy on average'))
    t_score, t_rosbags, score_ratio = scoring_ratio(10.0 if args.quick else 100.0)
    rows.append((f'scoring a {10 if args.quick else 100} s all-observer bag (s)', t_score,
                 f'{score_ratio:.2f} x the {t_rosbags:.2f} s rosbags alone needs to read it'))
    flights, sweep_s = (2, 2.0) if args.quick else (4, 20.0)
    throughput = {}
    for engine in ('inprocess', 'graph'):
        for workers in (1, 2):
            throughput[f'{engine}_{workers}'] = rate = sweep_throughput(engine, workers,
                                                                        flights, sweep_s)
            rows.append((f'sweep throughput, {engine} engine, {workers} Dask worker(s) '
                         f'(sim s / wall s)', rate,
                         f'{flights} flights of {sweep_s:.0f} s' + (
                             f'; {rate / throughput[f"{engine}_1"]:.2f} x 1 worker'
                             if workers == 2 else '')))
    rows += fault_rows(1 if args.quick else 3)
    print_rows(rows)
    goal = 10.0
    print(f'goal: real-time factor >= {goal} at 200 Hz; reached {base:.2f} '
          f'({"met" if base >= goal else "not met"})')
    print(json.dumps({'ping_pong_rtps': pp, 'inprocess_rtf': ip, 'graph_rtf': base,
                      'observer_us_per_update': costs, 'scoring_over_rosbags': score_ratio,
                      'sweep_sim_s_per_wall_s': throughput}))
    return 0
