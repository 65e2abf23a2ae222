"""Runtime feedback changes in the live graph: `quad switch`, refusals, fallback on a dead
feedback observer. Outcomes are read from the bag (rosbags reader) and score.json."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np

from graphutil import HANG_WATCHDOG_S, leftover_pids, quad, read_bag_rosbags

from quad_msgs_py import topics as T


def _start(out, *args):
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    proc = subprocess.Popen([sys.executable, '-m', 'quad_bringup.cli', 'fly', '--quiet',
                             '--out', str(out), *args], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    graph = out / 'graph.json'
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not (graph.exists() and
                                               json.loads(graph.read_text()).get('topics')):
        time.sleep(0.1)
    return proc, json.loads(graph.read_text())


def _wait_sim_time(domain_id, seconds):
    """Block until the graph's /clock passes `seconds` (a hang watchdog, not a speed claim)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rosgraph_msgs.msg import Clock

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


def test_switch_mid_flight_and_refusals(tmp_path):
    out = tmp_path / 'run'
    # 30 s: the `quad switch` process itself takes seconds to start and discover the
    # controller while the flight goes on; the request must land before the end.
    proc, graph = _start(out, '--duration', '30', '--observers', 'mlnn,ekf,smo')
    try:
        t_switch = _wait_sim_time(graph['domain_id'], 4.0)
        refused = quad('switch', 'nosuch', '--run', out, check=False)
        assert refused.returncode == 1
        assert 'unknown observer' in refused.stderr
        done = quad('switch', 'ekf', '--run', out, check=False)
        assert done.returncode == 0, done.stderr
        _, err = proc.communicate(timeout=HANG_WATCHDOG_S)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err[-3000:]
    score = json.loads((out / 'score.json').read_text())
    assert score['outcome'] == 'completed' and score['steps'] == 6000
    switches = [e for e in score['events'] if e['kind'] == 'switch']
    assert len(switches) == 1 and 'mlnn -> ekf' in switches[0]['detail'], score['events']
    assert switches[0]['t'] >= t_switch - 0.5
    msgs, _ = read_bag_rosbags(out / 'flight')
    assert [m.data for _, m in msgs[T.FEEDBACK]] == ['mlnn', 'ekf']
    assert len(msgs[T.CONTROL]) == 6000          # no step lost at the switch
    assert all(np.isfinite(m.wrench.force.z) for _, m in msgs[T.CONTROL])
    assert leftover_pids(out) == []


def test_sigkill_of_the_feedback_observer_falls_back_and_flies_on(tmp_path):
    out = tmp_path / 'run'
    proc, graph = _start(out, '--duration', '12', '--observers', 'mlnn,ekf,smo')
    try:
        t_kill = _wait_sim_time(graph['domain_id'], 4.0)
        os.kill(graph['nodes']['mlnn']['pid'], signal.SIGKILL)
        _, err = proc.communicate(timeout=HANG_WATCHDOG_S)
    finally:
        if proc.poll() is None:
            proc.kill()
    score = json.loads((out / 'score.json').read_text())
    assert score['steps'] == 2400, score          # the flight went on to the end
    fallbacks = [e for e in score['events'] if e['kind'] == 'fallback']
    assert len(fallbacks) == 1 and 'mlnn -> shlnn' not in fallbacks[0]['detail']
    assert 'mlnn -> ekf' in fallbacks[0]['detail'], fallbacks   # the configured order, shlnn absent
    assert fallbacks[0]['t'] - t_kill < 0.5, (fallbacks[0]['t'], t_kill)
    msgs, _ = read_bag_rosbags(out / 'flight')
    assert [m.data for _, m in msgs[T.FEEDBACK]] == ['mlnn', 'ekf']
    for topic in (T.TRUTH, T.CONTROL, T.estimate_topic('ekf'), T.estimate_topic('smo')):
        assert len(msgs[topic]) == 2400, topic    # every other topic has its full count
    assert score['mse']['mlnn']['t_end'] < 12.0
    assert leftover_pids(out) == []
