"""Helpers for tests that fly the real node graph (separate processes, real DDS)."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HANG_WATCHDOG_S = 600      # generous: a hang fails the test, speed is never asserted
TESTS = Path(__file__).resolve().parent

#: `quad fly` arguments adding the `pacer` observer (tests/observer_fixtures.Pacer, at most
#: `pacer.pace` = 2x real time): for a test that acts on a running lockstep flight from
#: another process, so the flight cannot end first on a fast machine. Needs fixture_env().
PACER = ('--set', 'run.observer_classes.pacer=observer_fixtures:Pacer')


def flies_the_graph(fixture_function):
    """Mark a fixture function (below @pytest.fixture) as flying the node graph: every test
    that uses it carries the `graph` marker (tests/conftest.py)."""
    fixture_function.flies_the_graph = True
    return fixture_function


def fixture_env(*folders: Path) -> dict:
    """os.environ with loopback discovery and tests/ (observer_fixtures) plus `folders` on
    the node processes' PYTHONPATH."""
    return dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
                PYTHONPATH=os.pathsep.join([*map(str, folders), str(TESTS),
                                            os.environ.get('PYTHONPATH', '')]))


def quad(*args, timeout=HANG_WATCHDOG_S, check=True, env=None) -> subprocess.CompletedProcess:
    env = dict(env or os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    proc = subprocess.run([sys.executable, '-m', 'quad_bringup.cli', *map(str, args)],
                          capture_output=True, text=True, timeout=timeout, env=env)
    if check and proc.returncode not in (0, 3, 4):
        raise AssertionError(f'quad {" ".join(map(str, args))} exited {proc.returncode}\n'
                             f'stdout:\n{proc.stdout}\nstderr:\n{proc.stderr[-4000:]}')
    return proc


def fly(out: Path, *args, **kw) -> dict:
    proc = quad('fly', '--quiet', '--out', out, *args, **kw)
    score = json.loads((Path(out) / 'score.json').read_text())
    return {'proc': proc, 'score': score, 'out': Path(out)}


def pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:                                  # a zombie is dead for our purposes
        state = Path(f'/proc/{pid}/stat').read_text().split(')')[-1].split()[0]
        return state != 'Z'
    except OSError:
        return False


def leftover_pids(out: Path, wait_s: float = 5.0) -> list[int]:
    graph = json.loads((Path(out) / 'graph.json').read_text())
    pids = [n['pid'] for n in graph['nodes'].values()]
    deadline = time.monotonic() + wait_s
    while time.monotonic() < deadline:
        alive = [p for p in pids if pid_alive(p)]
        if not alive:
            return []
        time.sleep(0.1)
    return alive


def read_bag_rosbags(bag_dir: Path):
    """{topic: [(log_time, msg)]} and {topic: msgtype} decoded by the independent reader."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    out, types = {}, {}
    with Reader(bag_dir) as reader:
        for conn in reader.connections:
            types[conn.topic] = conn.msgtype
        for conn, timestamp, raw in reader.messages():
            out.setdefault(conn.topic, []).append((timestamp, store.deserialize_cdr(raw, conn.msgtype)))
    return out, types


def series(msgs, fields):
    return np.array([[f(m) for f in fields] for _, m in msgs])


def odom_position(m):
    p = m.pose.pose.position
    return p.x, p.y, p.z


def tilt_of(m) -> float:
    q = m.pose.pose.orientation
    return float(np.arccos(np.clip(1.0 - 2.0 * (q.x ** 2 + q.y ** 2), -1.0, 1.0)))


def start_flight(out: Path, *args, env: dict | None = None, need_topics: bool = True):
    """`quad fly` in the background; returns (process, graph.json) once the graph is live
    (need_topics=False: as soon as the launcher has spawned the nodes, before step 0)."""
    from quad_bringup.launch.session import wait_live_graph
    env = dict(env or os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    proc = subprocess.Popen([sys.executable, '-m', 'quad_bringup.cli', 'fly', '--quiet',
                             '--out', str(out), *args], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        return proc, wait_live_graph(out, proc, need_topics)
    except Exception:
        proc.kill()
        raise


def graph_session(domain_id: int):
    """A client session in the run's domain (quad_bringup.launch.session.GraphSession)."""
    from quad_bringup.launch.session import GraphSession
    return GraphSession(domain_id, 'test', 'test_session')


def wait_sim_time(domain_id: int, seconds: float) -> float:
    """Block until the graph's /clock passes `seconds` (a hang watchdog, not a speed claim)."""
    with graph_session(domain_id) as session:
        return session.wait_sim_time(seconds)


def signal_mid_flight(out: Path, node: str, at_s: float, *fly_args, sig=signal.SIGKILL,
                      timeout: float = HANG_WATCHDOG_S, need_topics: bool = True,
                      must_reach: bool = True):
    """Fly `quad fly *fly_args`, send `sig` to `node` at sim time `at_s` (from the /clock
    callback), wait for the run to end. Returns (process, stderr, graph.json, sim time of
    the signal: None if the flight ended before it, allowed only when not `must_reach`);
    subprocess.TimeoutExpired after `timeout` s (a hang), the process killed. A signal to one
    node is a test of process isolation: the flight's layout is `processes` unless
    fly_args name another (`--layout composed`: the signal reaches the container)."""
    proc, graph = start_flight(out, *with_layout(fly_args), need_topics=need_topics)
    try:
        with graph_session(graph['domain_id']) as session:
            t_signal = session.signal_at(at_s, graph['nodes'][node]['pid'], sig,
                                         stop=lambda: proc.poll() is not None)
        assert t_signal is not None or not must_reach, \
            f'the flight did not reach sim time {at_s} s'
        _, err = proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return proc, err, graph, t_signal


#: The faults a test injects: a signal to the node's process (processes layout: process
#: isolation), or a fault of run.faults (composed layout: the node shares its process).
SIGNAL_FAULTS = {'SIGKILL': signal.SIGKILL, 'SIGSTOP': signal.SIGSTOP}
INJECTED_FAULTS = ('silent', 'freeze')


def finish(proc, timeout: float = HANG_WATCHDOG_S) -> str:
    """Wait for a `quad fly` started by start_flight; its stderr. Killed if it outlives
    `timeout` (subprocess.TimeoutExpired: a hang)."""
    try:
        _, err = proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return err


def fault_mid_flight(out: Path, node: str, fault: str, at_s: float, *fly_args,
                     timeout: float = HANG_WATCHDOG_S, need_topics: bool = False):
    """`quad fly *fly_args` with `fault` of `node` at sim time `at_s`: SIGKILL or SIGSTOP
    (signal_mid_flight, processes layout), or an injected fault (run.faults: silent, freeze,
    nan, stall; composed layout unless fly_args name one). Returns (process, stderr,
    graph.json, sim time the fault began: None if the flight ended before it)."""
    if fault in SIGNAL_FAULTS:
        return signal_mid_flight(out, node, at_s, *fly_args, sig=SIGNAL_FAULTS[fault],
                                 timeout=timeout, need_topics=need_topics, must_reach=False)
    spec = f'run.faults=[{{node: {node}, at_s: {at_s}, kind: {fault}}}]'
    proc, graph = start_flight(out, *with_layout(fly_args, 'composed'), '--set', spec,
                               need_topics=need_topics)
    err = finish(proc, timeout)
    score = json.loads((Path(out) / 'score.json').read_text())
    began = [e['t'] for e in score['events']
             if e['kind'] == 'fault' and e['detail'].startswith(f'{node} {fault}')]
    return proc, err, json.loads((Path(out) / 'graph.json').read_text()), \
        (began[0] if began else None)


def with_layout(fly_args, layout: str = 'processes') -> tuple:
    """`quad fly` arguments flying `layout` unless they name one (--layout)."""
    fly_args = tuple(map(str, fly_args))
    return fly_args if '--layout' in fly_args else (*fly_args, '--layout', layout)


def switch_events(score: dict) -> list[tuple[str, str, int]]:
    """(from, to, step) of every switch / fallback event in score.json, in order."""
    import re
    out = []
    for e in score['events']:
        if e['kind'] in ('switch', 'fallback'):
            m = re.search(r'(\w+) -> (\w+) at step (\d+)', e['detail'])
            out.append((m.group(1), m.group(2), int(m.group(3))))
    return out


def kept_up(score: dict) -> bool:
    """The flight ran in realtime: no `overload` warning from the plant, no observer reset
    after a gap longer than run.realtime.max_gap_steps (a stall of 100 ms or more), and at
    most 10 % of the commands late (the overload warning's own threshold; the plant does not
    judge the first second, where a busy machine left 180 of 193 commands late and the
    vehicle, one step of delay more, diverged at 0.97 s)."""
    late = score.get('plant', {}).get('late_commands', 0)
    return (not any(e['kind'] in ('overload', 'late') for e in score['events'])
            and late <= 0.1 * max(score['steps'], 1))
