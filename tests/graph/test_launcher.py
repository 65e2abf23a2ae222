"""Launcher behaviour on real node processes: signals, realtime mode, the paper's literal
actuator delay, bad input, `quad bench`. (A bad configuration, refused before any process
starts: tests/quad_bringup/test_config.py; the colcon build: tests/integration/test_packages.py.)"""
from __future__ import annotations

import json
import signal
import time

import pytest

from graphutil import (HANG_WATCHDOG_S, PACER, fixture_env, fly, graph_session, kept_up,
                       leftover_pids, quad, read_bag_rosbags, start_flight)

from quad_msgs_py import topics as T


@pytest.mark.graph
def test_sigterm_mid_flight_leaves_no_process_and_a_readable_bag(tmp_path):
    """SIGTERM to `quad fly` at sim time 2 s (sent from the /clock callback, not after a
    wall-clock sleep): the run is aborted, the bag finished and readable."""
    out = tmp_path / 'run'
    proc, graph = start_flight(out, '--duration', '60')
    try:
        with graph_session(graph['domain_id']) as session:
            t_signal = session.signal_at(2.0, proc.pid, signal.SIGTERM)
        assert t_signal is not None, 'the flight did not reach sim time 2 s'
        _, err = proc.communicate(timeout=HANG_WATCHDOG_S)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 4, err[-3000:]       # aborted
    assert leftover_pids(out) == []
    score = json.loads((out / 'score.json').read_text())
    assert score['outcome'] == 'aborted'
    msgs, _ = read_bag_rosbags(out / 'flight')
    assert 0 < len(msgs[T.TRUTH]) < 60 * 200


@pytest.mark.graph
def test_realtime_60_s_flight_counts_and_reports_late_commands(tmp_path):
    """Realtime, every observer, 60 s: the plant holds each late command and counts it
    once; the count is in score.json (`plant`), in the CLI's report, and in the plant's
    1 Hz health in the bag, non-decreasing. The actuator is instantaneous here (no delay,
    no lag), so the bag itself shows which commands were held: the rotor speeds applied at
    k+1 are rotor_cmd_k unless it came late; that count must be the plant's. The accounting
    holds whatever the outcome: a flight that leaves the envelope (held commands on a busy
    machine can do that) is checked over the steps it flew. Whether a realtime flight
    completes is a matter of the machine's headroom, measured by `quad bench`, not here."""
    import re

    import numpy as np

    from quad_msgs_py import convert as C
    from quad_msgs_py.diagnostics import parse_health
    run = fly(tmp_path / 'rt', '--realtime', '--duration', '60', '--feedback', 'ekf',
              '--set', 'plant.actuator.delay_s=0.0', '--set', 'plant.actuator.time_constant_s=0.0')
    score = run['score']
    steps = score['steps']                      # steps flown (published)
    # an overloaded machine can also starve the controller past the plant's hold limit
    assert score['outcome'] in ('completed', 'diverged') or (
        score['outcome'] == 'aborted' and not kept_up(score)), score
    assert steps == 12000 if score['outcome'] == 'completed' else 0 < steps < 12000, score
    late = score['plant']['late_commands']
    printed = re.search(r'late commands \(held\): (\d+)', run['proc'].stderr)
    assert printed is not None and int(printed.group(1)) == late, run['proc'].stderr
    assert 0 <= late <= steps
    assert score['plant']['timeouts'] == 0 or score['outcome'] == 'aborted', score['plant']
    msgs, _ = read_bag_rosbags(run['out'] / 'flight')
    counts = [int(h['values']['late_commands']) for _, m in msgs[T.DIAGNOSTICS]
              for h in map(parse_health, m.status) if h and h['node'] == 'plant']
    assert len(counts) >= steps // 200 and counts == sorted(counts) and counts[-1] == late
    commanded = {C.header_ns(m): np.array(m.velocity) for _, m in msgs[T.ROTOR_CMD]}
    applied = {C.header_ns(m): np.array(m.velocity) for _, m in msgs[T.ROTOR_SPEEDS]}
    assert len(applied) == steps
    held = sum(1 for k in range(steps - 1)
               if not np.allclose(applied[C.stamp_ns(k + 1, 200)],
                                  commanded.get(C.stamp_ns(k, 200), np.full(4, np.nan)),
                                  rtol=0, atol=1e-9))
    # the command of the last step flown is counted, but no later step shows it applied
    assert late - 1 <= held <= late, (held, late)
    print(f'\nrealtime 60 s: {score["outcome"]} after {steps} steps, {late} late commands')
    assert leftover_pids(run['out']) == []


@pytest.mark.graph
def test_paper_literal_delay_ends_with_a_clear_outcome(tmp_path):
    """T = 0.25 s with the literal /l on U4 (and the literal neural observers) leaves the
    tilt envelope within seconds (measured with SMO feedback: 5.13 s, seed 1) and ends
    cleanly as `diverged`, exit code 3."""
    run = fly(tmp_path / 'literal', '--config', 'paper-literal')
    score = run['score']
    assert score['outcome'] == 'diverged', score
    assert run['proc'].returncode == 3
    diverged = [e for e in score['events'] if e['kind'] == 'diverged']
    assert len(diverged) == 1 and 'tilt' in diverged[0]['detail'], score['events']
    assert diverged[0]['t'] < 20.0
    assert leftover_pids(run['out']) == []


@pytest.mark.graph
def test_nan_and_missized_inputs_are_reported_and_the_graph_flies_on(tmp_path):
    """Inject a NaN measurement and a 3-rotor command (future stamps) into a live run: the
    observer and plant report bad_input, keep their last good value, and stay up."""
    import numpy as np
    import rclpy
    from geometry_msgs.msg import PoseWithCovarianceStamped
    from sensor_msgs.msg import JointState

    from quad_msgs_py import convert as C
    from quad_msgs_py.qos import STEP_QOS

    out = tmp_path / 'run'
    graph = out / 'graph.json'
    # the pacer: the flight lasts long enough in wall time for the injector to discover it
    proc, live = start_flight(out, '--duration', '20', '--observers', 'mlnn,shlnn,ekf,smo,pacer',
                              *PACER, env=fixture_env())
    domain = live['domain_id']
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    try:
        node = rclpy.create_node('injector', context=context)
        pub_y = node.create_publisher(PoseWithCovarianceStamped, T.MEASUREMENT, STEP_QOS)
        pub_cmd = node.create_publisher(JointState, T.ROTOR_CMD, STEP_QOS)
        wait = time.monotonic() + 30
        while time.monotonic() < wait and (pub_y.get_subscription_count() < 2
                                           or pub_cmd.get_subscription_count() < 2):
            time.sleep(0.05)
        bad_y = C.measurement_to_msg(np.zeros(6), C.stamp_ns(3000, 200.0), np.full(6, 0.01))
        bad_y.pose.pose.position.x = float('nan')
        pub_y.publish(bad_y)
        bad_cmd = JointState(name=['rotor_1', 'rotor_2', 'rotor_3'], velocity=[1.0, 2.0, 3.0],
                             position=[0.0] * 3, effort=[0.0] * 3)
        bad_cmd.header.stamp = C.time_msg(C.stamp_ns(3100, 200.0))
        pub_cmd.publish(bad_cmd)
        _, err = proc.communicate(timeout=HANG_WATCHDOG_S)
    finally:
        rclpy.try_shutdown(context=context)
    assert proc.returncode == 0, err[-3000:]
    score = json.loads((out / 'score.json').read_text())
    assert score['outcome'] == 'completed' and score['steps'] == 4000
    kinds = {(e['kind'], e['detail'].split(' at ')[0]) for e in score['events']}
    assert ('bad_input', 'measurement') in kinds, score['events']
    assert ('bad_input', 'rotor_cmd') in kinds, score['events']
    codes = json.loads(graph.read_text())
    msgs, _ = read_bag_rosbags(out / 'flight')
    est = msgs[T.estimate_topic('smo')]
    assert len(est) == 4000                       # the observer never stopped publishing
    assert all(np.isfinite(m.pose.pose.position.x) for _, m in est)
    assert all(np.isfinite(m.pose.pose.position.x) for _, m in msgs[T.TRUTH])
    assert leftover_pids(out) == [] and codes['live'] is False


@pytest.mark.graph
def test_bench_reports_every_ratio():
    """A smoke run of `quad bench --quick`: every row is printed with a positive number.
    (Speed itself is reported, never asserted.)"""
    proc = quad('bench', '--quick')
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    costs = summary.pop('core_us_per_step')
    uncompiled = summary.pop('core_us_per_step_uncompiled')
    assert set(uncompiled) == set(costs) and all(v > 0 for v in uncompiled.values())
    throughput = summary.pop('sweep_sim_s_per_wall_s')
    assert set(throughput) == {'inprocess_1', 'inprocess_2', 'graph_1', 'graph_2'}
    assert all(v > 0 for v in throughput.values())
    assert summary.pop('scoring_over_rosbags') > 0
    assert set(costs) == {'plant', 'controller', 'mlnn', 'shlnn', 'ekf', 'smo'}
    assert all(v > 0 for v in costs.values())
    goals = summary.pop('goals')
    assert goals and all(isinstance(v, bool) for v in goals.values())
    scalars = {'ping_pong_rtps', 'inprocess_rtf', 'graph_rtf', 'graph_default_rtf',
               'study_projected_s'}
    tables = {'inprocess', 'lean_sweep', 'ring_rtf', 'counts_per_step',
              'graph_over_ring', 'graph_layouts', 'quad_fly', 'quad_fly_marginal', 'realtime',
              'live_view_us_per_step'}
    live_view = summary['live_view_us_per_step']
    assert live_view['base_wall_us'] > 0 and live_view['no_client_wall_us'] > 0
    assert set(summary) == scalars | tables
    assert all(summary[k] > 0 for k in scalars)
    assert all(v > 0 for v in summary['ring_rtf'].values())
    # every graph in every layout beside its ring in that layout (issue 22)
    for table in ('graph_layouts', 'graph_over_ring'):
        assert {label: set(by) for label, by in summary[table].items()} == {
            'smo': {'processes', 'composed', 'mixed'},
            'default': {'processes', 'composed', 'mixed'}}, summary[table]
        assert all(v > 0 for by in summary[table].values() for v in by.values())
    assert set(summary['quad_fly_marginal']) == {'smo', 'default'}
    assert set(summary['inprocess']) == {f'{graph}_{path}' for graph in ('smo', 'four')
                                         for path in ('bag', 'cdr', 'lean')}
    assert all(v > 0 for v in summary['inprocess'].values())
    assert set(summary['lean_sweep']) == {'1', '2'}
    assert proc.stdout.count('core cost: ') == 6
    assert proc.stdout.count('added observer node') == 2
