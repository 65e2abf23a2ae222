"""A SIGKILLed recorder: the flight goes on, the launcher recovers the bag, it scores.

Flush policy (bag.BagWriter, recorder_node.flush_interval_ns): a chunk is closed and flushed
when it exceeds 768 KiB or when a message's log time is (1 s - the recorder's allowed lag,
0.5 s at the defaults) past the previous flush, so a recorder killed when the plant is at sim
time t leaves every message stamped up to t - 1 s.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

from graphutil import HANG_WATCHDOG_S, leftover_pids, read_bag_rosbags

from quad_msgs_py import topics as T


def test_sigkilled_recorder_leaves_a_recovered_bag_scoring_up_to_t_minus_1s(tmp_path):
    import rclpy
    from rosgraph_msgs.msg import Clock

    from quad_msgs_py.qos import STEP_QOS

    out = tmp_path / 'run'
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    proc = subprocess.Popen([sys.executable, '-m', 'quad_bringup.cli', 'fly', '--quiet',
                             '--duration', '15', '--observers', 'smo', '--feedback', 'smo',
                             '--out', str(out)], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    graph = out / 'graph.json'
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not (graph.exists() and
                                               json.loads(graph.read_text()).get('topics')):
        time.sleep(0.1)
    info = json.loads(graph.read_text())
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=info['domain_id'])
    latest = [0]
    try:
        node = rclpy.create_node('clock_watch', context=context)
        node.create_subscription(Clock, T.CLOCK, lambda m: latest.__setitem__(
            0, m.clock.sec * 10 ** 9 + m.clock.nanosec), STEP_QOS)
        from rclpy.executors import SingleThreadedExecutor
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        wait = time.monotonic() + 120
        while time.monotonic() < wait and latest[0] < 6 * 10 ** 9:
            executor.spin_once(timeout_sec=0.05)
        t_kill = latest[0] / 1e9
        os.kill(info['nodes']['recorder']['pid'], signal.SIGKILL)
        _, err = proc.communicate(timeout=HANG_WATCHDOG_S)
    finally:
        rclpy.try_shutdown(context=context)
        if proc.poll() is None:
            proc.kill()
    assert t_kill >= 6.0
    assert proc.returncode == 4, err[-3000:]           # aborted: the record is incomplete
    assert (out / 'flight.raw').is_dir(), 'the raw file is kept'
    score = json.loads((out / 'score.json').read_text())
    truth = score['mse']['smo']
    assert truth['t_start'] == 0.0
    assert truth['t_end'] >= t_kill - 1.0, (truth['t_end'], t_kill)
    msgs, _ = read_bag_rosbags(out / 'flight')        # a finished bag the independent reader opens
    assert len(msgs[T.TRUTH]) >= int((t_kill - 1.0) * 200)
    assert score['steps'] < 15 * 200            # the bag ends where the recorder died
    assert score['outcome'] == 'aborted'         # ... and says so
    assert leftover_pids(out) == []
