"""Runtime feedback changes in the live graph: `quad switch`, refusals, fallback on a dead
feedback observer. Outcomes are read from the bag (rosbags reader) and score.json."""
from __future__ import annotations

import json
import os
import signal

import numpy as np

from graphutil import (HANG_WATCHDOG_S, leftover_pids, quad, read_bag_rosbags,
                       start_flight, wait_sim_time)

from quad_msgs_py import topics as T


def test_switch_mid_flight_and_refusals(tmp_path):
    out = tmp_path / 'run'
    # 30 s: the `quad switch` process itself takes seconds to start and discover the
    # controller while the flight goes on; the request must land before the end.
    proc, graph = start_flight(out, '--duration', '30', '--observers', 'mlnn,ekf,smo')
    try:
        t_switch = wait_sim_time(graph['domain_id'], 4.0)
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
    proc, graph = start_flight(out, '--duration', '12', '--observers', 'mlnn,ekf,smo')
    try:
        t_kill = wait_sim_time(graph['domain_id'], 4.0)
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
