"""Helpers for tests that fly the real node graph (separate processes, real DDS)."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HANG_WATCHDOG_S = 600      # generous: a hang fails the test, speed is never asserted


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


def start_flight(out: Path, *args, env: dict | None = None):
    """`quad fly` in the background; returns (process, graph.json) once the graph is live."""
    env = dict(env or os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    proc = subprocess.Popen([sys.executable, '-m', 'quad_bringup.cli', 'fly', '--quiet',
                             '--out', str(out), *args], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    graph = out / 'graph.json'
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not (graph.exists() and
                                               json.loads(graph.read_text()).get('topics')):
        time.sleep(0.1)
    return proc, json.loads(graph.read_text())


def wait_sim_time(domain_id: int, seconds: float) -> float:
    """Block until the graph's /clock passes `seconds` (a hang watchdog, not a speed claim)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rosgraph_msgs.msg import Clock

    from quad_msgs_py import topics as T
    from quad_msgs_py.qos import STEP_QOS
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    latest = [0.0]
    try:
        node = rclpy.create_node('clock_watch', context=context)
        node.create_subscription(Clock, T.CLOCK, lambda m: latest.__setitem__(
            0, m.clock.sec + m.clock.nanosec * 1e-9), STEP_QOS)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        deadline = time.monotonic() + 180
        while time.monotonic() < deadline and latest[0] < seconds:
            executor.spin_once(timeout_sec=0.05)
    finally:
        rclpy.try_shutdown(context=context)
    return latest[0]


class GraphSession:
    """One rclpy session in a live run's domain: its sim clock, and parameter requests to
    its nodes (what `quad switch` does, without a process start per request)."""

    def __init__(self, domain_id: int):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rosgraph_msgs.msg import Clock

        from quad_msgs_py import topics as T
        from quad_msgs_py.qos import STEP_QOS
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node('test_session', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.sim_time = 0.0
        self.node.create_subscription(Clock, T.CLOCK, self._on_clock, STEP_QOS)
        from std_msgs.msg import String

        from quad_msgs_py.qos import qos_for
        self.feedback: list[str] = []          # /quad/feedback as heard
        self.node.create_subscription(String, T.FEEDBACK, lambda m: self.feedback.append(m.data),
                                      qos_for(T.FEEDBACK))
        self.clients = {}

    def _on_clock(self, msg):
        self.sim_time = max(self.sim_time, msg.clock.sec + msg.clock.nanosec * 1e-9)

    def wait_sim_time(self, seconds: float, watchdog_s: float = 180) -> float:
        deadline = time.monotonic() + watchdog_s
        while time.monotonic() < deadline and self.sim_time < seconds:
            self.executor.spin_once(timeout_sec=0.02)
        return self.sim_time

    def wait_feedback(self, name: str, watchdog_s: float = 60) -> None:
        """Until /quad/feedback names `name` (the switch took effect)."""
        deadline = time.monotonic() + watchdog_s
        while time.monotonic() < deadline and (not self.feedback or self.feedback[-1] != name):
            self.executor.spin_once(timeout_sec=0.02)
        assert self.feedback and self.feedback[-1] == name, (name, self.feedback)

    def set_parameter(self, node_name: str, name: str, value: str):
        """SetParameters on /<node_name>; returns the SetParametersResult."""
        from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
        from rcl_interfaces.srv import SetParameters
        client = self.clients.get(node_name)
        if client is None:
            client = self.clients[node_name] = self.node.create_client(
                SetParameters, f'/{node_name}/set_parameters')
            assert client.wait_for_service(timeout_sec=30.0), f'no parameter service on {node_name}'
        future = client.call_async(SetParameters.Request(parameters=[Parameter(
            name=name, value=ParameterValue(type=ParameterType.PARAMETER_STRING,
                                            string_value=value))]))
        deadline = time.monotonic() + 30
        while not future.done() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.02)
        assert future.done(), f'no answer from {node_name}'
        return future.result().results[0]

    def close(self):
        import rclpy
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def switch_events(score: dict) -> list[tuple[str, str, int]]:
    """(from, to, step) of every switch / fallback event in score.json, in order."""
    import re
    out = []
    for e in score['events']:
        if e['kind'] in ('switch', 'fallback'):
            m = re.search(r'(\w+) -> (\w+) at step (\d+)', e['detail'])
            out.append((m.group(1), m.group(2), int(m.group(3))))
    return out
