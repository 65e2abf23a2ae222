"""Realtime that holds (docs/protocol.md "Realtime", "Fallback"), on real node processes over
real DDS, every outcome read from the bag and score.json:

- the default graph and configuration fly 30 s in realtime to the end, with the late and
  stale counts reported, and each acting node's stale count equal to the bag's;
- a dead or stopped feedback observer (SIGKILL, SIGSTOP of the SMO's process at 6 s in the
  processes layout, or a silent or freeze fault injected into the SMO node in the composed
  layout; the EKF, then its fallback candidate 2 s later) is replaced within 10 steps of its last estimate by the
  estimate topics' QoS deadline, the flight completes and tracks as well as flights without
  the fault;
- a dead or stopped controller (the same four faults): the plant holds, then ends the flight (aborted) before the
  vehicle leaves its envelope;
- a bounded CPU hog beside a realtime flight: the flight completes, the controller's
  parameter service answers within 1 s, the controller's lag stays bounded, the stale
  counts match the bag.

Realtime verdicts depend on the machine carrying the graph at 1x. The realtime bounds
(fallback within 10 steps, tracking, answers within 1 s, the lag bound, completing) are judged
when the flight kept up; a flight on a machine that could not carry it must say so instead
(the plant's `overload` warning, with the measured lag: docs/protocol.md "Realtime"), end
cleanly, leave no process and keep its stale counts equal to the bag's: those are asserted
always. Measured on this machine when quiet, every flight kept up; later in the session, with
the machine about twice as slow, several did not (docs/results.md "Realtime").
"""
from __future__ import annotations

import json
import math
import signal
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from graphutil import (HANG_WATCHDOG_S, INJECTED_FAULTS, SIGNAL_FAULTS, fault_mid_flight,
                       graph_session, kept_up, leftover_pids, read_bag_rosbags, start_flight,
                       switch_events, tilt_of)

from quad_bringup.evaluate.score import score_bag
from quad_msgs_py import topics as T

pytestmark = pytest.mark.graph

RATE = 200
#: Each fault test: SIGKILL and SIGSTOP of the node's process (processes layout), the
#: injected silent and freeze faults of the node (composed layout).
FAULTS = [*SIGNAL_FAULTS, *INJECTED_FAULTS]

T_FAULT = 6.0
AFTER_FAULT_S = 20.0
FAULT_FLIGHT_S = T_FAULT + AFTER_FAULT_S
FALLBACK_WITHIN_STEPS = 10          # the bound: 50 ms at 200 Hz
# Position tracking over the 20 s after the fault, against three flights without it: at most
# the worst of them plus their spread (max - min), and never less than 25 % above the worst
# (three samples understate the spread). Measured: docs/protocol.md "Fallback".
SPREAD_FACTOR = 1.25
SERVICE_ANSWER_S = 1.0              # the bound for parameter requests under load
LAG_BOUND_STEPS = 40                # docs/protocol.md "Realtime": 200 ms


def stamp_step(m) -> int:
    return int(round((m.header.stamp.sec * 1e9 + m.header.stamp.nanosec) * RATE / 1e9))


def position_rms(score: dict) -> float:
    tr = score['tracking_rmse']
    return float(math.sqrt(tr['x'] ** 2 + tr['y'] ** 2 + tr['z'] ** 2))


def after_fault_tracking(out: Path) -> float:
    """Position tracking RMSE (m) over [T_FAULT, T_FAULT + 20 s]."""
    return position_rms(score_bag(out, window=(T_FAULT, FAULT_FLIGHT_S)))


def check_stale_counts(score: dict):
    """Each acting node's own stale count equals the bag's over the same steps."""
    stale = score.get('stale', {})
    assert 'controller' in stale, score.keys()
    for node, row in stale.items():
        assert row['stale_steps'] == row['bag_stale_steps'], (node, row)
    return {node: row['stale_steps'] for node, row in stale.items()}


def check_realtime_plant(score: dict):
    plant = score['plant']
    for key in ('late_commands', 'max_late_ms', 'sim_lag_ms', 'max_sim_lag_ms', 'slipped_steps'):
        assert key in plant, plant
    return plant


def changes(score: dict) -> list[dict]:
    """The switch and fallback events, in the order of switch_events(score)."""
    return [e for e in score['events'] if e['kind'] in ('switch', 'fallback')]


def fallbacks(score: dict) -> list[tuple[str, str, int]]:
    return [s for s, e in zip(switch_events(score), changes(score)) if e['kind'] == 'fallback']


def last_estimate_step(msgs, name: str) -> int:
    return max(stamp_step(m) for _, m in msgs[T.estimate_topic(name)])


def fallback_latency(score: dict, msgs, victim: str) -> int | None:
    """Steps of the plant's clock from the victim's last estimate in the bag to the
    controller's fallback from it after that estimate (its event names the plant's clock as
    it heard it); None if there was none (e.g. an overloaded flight had left it already)."""
    import re
    last = last_estimate_step(msgs, victim)
    clocks = [int(re.search(r"the plant's clock at step (\d+)", e['detail']).group(1))
              for e, (old, _, step) in zip(changes(score), switch_events(score))
              if e['kind'] == 'fallback' and old == victim and step >= last]
    return clocks[0] - last if clocks else None


def check_victim_replaced(score: dict, msgs, victim: str, feedback: str, t_signal):
    """What holds on any machine, keeping up or not: a feedback observer that died (its last
    estimate in the bag) is not the feedback from a second after that on, and nothing
    switches back to it; None when the flight ended within that second (not judged), else
    the feedback at the end."""
    if t_signal is None:
        return None
    last = last_estimate_step(msgs, victim)
    if max(stamp_step(m) for _, m in msgs[T.TRUTH]) < last + RATE:
        return None
    timeline = [(0, feedback)] + [(step, new) for _, new, step in switch_events(score)]
    assert not any(new == victim and step > last for step, new in timeline), timeline
    in_use = [new for step, new in timeline if step <= last + RATE][-1]
    assert in_use != victim, (last, timeline)
    return timeline[-1][1]


@pytest.fixture(scope='module')
def no_fault_tracking(tmp_path_factory):
    """Three realtime flights of the default graph with SMO feedback and no fault."""
    values = []
    for i in range(3):
        out = tmp_path_factory.mktemp('rt-nofault') / f'run{i}'
        proc, graph = start_flight(out, '--realtime', '--duration', str(FAULT_FLIGHT_S),
                                   '--feedback', 'smo', need_topics=False)
        proc.communicate(timeout=HANG_WATCHDOG_S)
        score = json.loads((out / 'score.json').read_text())
        if score['outcome'] == 'completed' and kept_up(score) and not fallbacks(score):
            values.append(after_fault_tracking(out))
        else:
            assert not kept_up(score), score['events'][-5:]   # only an overloaded machine
            print(f'\nrealtime, no fault, run {i}: overloaded ({score["outcome"]}, '
                  f'{len(fallbacks(score))} fallbacks): not a yardstick')
    print(f'\nrealtime, no fault: position tracking after {T_FAULT} s {values} m')
    return values


def tracking_bound(values: list[float]) -> float:
    return max(max(values) + (max(values) - min(values)), SPREAD_FACTOR * max(values))


@pytest.mark.parametrize('fault', FAULTS)
def test_dead_feedback_observer_is_replaced_within_steps(tmp_path, fault, no_fault_tracking):
    """SIGKILL, SIGSTOP of the SMO's process (processes layout); silent, freeze injected
    into the SMO node (composed layout)."""
    out = tmp_path / 'run'
    proc, err, graph, t_sig = fault_mid_flight(out, 'smo', fault, T_FAULT, '--realtime',
                                               '--duration', str(FAULT_FLIGHT_S),
                                               '--feedback', 'smo')
    score = json.loads((out / 'score.json').read_text())
    msgs, _ = read_bag_rosbags(out / 'flight')
    # always: an orderly end, the stale counts, the dead SMO not feeding
    check_stale_counts(score)
    assert leftover_pids(out) == []
    assert score['outcome'] in ('completed', 'diverged', 'aborted'), score['outcome']
    check_victim_replaced(score, msgs, 'smo', 'smo', t_sig)
    found = fallbacks(score)
    latency = fallback_latency(score, msgs, 'smo')
    if not kept_up(score):
        # an overloaded machine: the chain can differ (a live observer missing its own
        # deadline falls back too, CI saw ekf -> shlnn 0.5 s later), the flight can end early
        print(f'\nrealtime {fault} of the SMO at {t_sig} s: the machine did not keep up '
              f'(fallbacks {found}, {latency} steps to the SMO\'s, {score["outcome"]}): the '
              'realtime bounds are not judged')
        return
    assert t_sig is not None, f'a flight that kept up did not reach {T_FAULT} s'
    assert len(found) == 1, found
    old, new, step = found[0]
    assert old == 'smo' and new in ('ekf', 'shlnn', 'mlnn'), score['events']
    assert latency is not None and 0 < latency <= FALLBACK_WITHIN_STEPS, (found, latency)
    assert score['outcome'] == 'completed', score['events'][-5:]
    tracking = after_fault_tracking(out)
    print(f'\nrealtime {fault} of the feedback SMO at {t_sig} s: fallback to {new}, '
          f'{latency} steps of the plant\'s clock after its last estimate; tracking '
          f'{tracking:.3f} m (no-fault runs {no_fault_tracking})')
    if no_fault_tracking:
        assert tracking <= tracking_bound(no_fault_tracking), (tracking, no_fault_tracking)


def test_dead_feedback_and_then_its_fallback_falls_back_again(tmp_path):
    """The EKF feeds; killed at 6 s, the controller falls back to the first of the fallback
    order; that one is killed 2 s later: it falls back again."""
    from quad_bringup.config import resolve
    order = [n for n in resolve()['controller']['fallback_order'] if n != 'ekf']
    out = tmp_path / 'run'
    proc, graph = start_flight(out, '--realtime', '--duration', '14', '--feedback', 'ekf',
                               '--layout', 'processes', need_topics=False)
    ended = lambda: proc.poll() is not None          # noqa: E731
    try:
        with graph_session(graph['domain_id']) as session:
            t_first = session.signal_at(T_FAULT, graph['nodes']['ekf']['pid'], signal.SIGKILL,
                                        stop=ended)
            t_second = session.signal_at(T_FAULT + 2.0, graph['nodes'][order[0]]['pid'],
                                         signal.SIGKILL, stop=ended) if t_first is not None else None
        proc.communicate(timeout=HANG_WATCHDOG_S)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    score = json.loads((out / 'score.json').read_text())
    msgs, _ = read_bag_rosbags(out / 'flight')
    found = fallbacks(score)
    check_stale_counts(score)
    assert leftover_pids(out) == []
    assert score['outcome'] in ('completed', 'diverged', 'aborted'), score['outcome']
    check_victim_replaced(score, msgs, 'ekf', 'ekf', t_first)
    check_victim_replaced(score, msgs, order[0], 'ekf', t_second)
    if not kept_up(score):
        print(f'\nrealtime fallback chain {found} (kills at {t_first}, {t_second} s, '
              f'{score["outcome"]}): the machine did not keep up: not judged')
        return
    assert t_first is not None and t_second is not None, (t_first, t_second)
    # the first healthy one of the order each time: the SMO, then (the SHLNN, or the MLNN if
    # the SHLNN was missing its own deadline at that instant: seen on a loaded machine)
    assert [(a, b) for a, b, _ in found[:1]] == [('ekf', order[0])], found
    assert len(found) == 2 and found[1][0] == order[0] and found[1][1] in order[1:], found
    latencies = [fallback_latency(score, msgs, old) for old, _, _ in found]
    print(f'\nrealtime fallback chain {found}: {latencies} steps of the plant\'s clock after '
          'the last estimates')
    assert all(n is not None and 0 < n <= FALLBACK_WITHIN_STEPS for n in latencies), latencies
    assert score['outcome'] == 'completed', score['events'][-5:]


@pytest.mark.parametrize('fault', FAULTS)
def test_dead_controller_the_plant_holds_then_stops_the_flight(tmp_path, fault):
    """docs/protocol.md "Realtime": the plant holds the last command for
    run.realtime.command_hold_limit_steps, then ends the flight `aborted`, before the held
    command loses the vehicle (in lockstep the same fault diverges: test_faults.py)."""
    from quad_bringup.config import resolve
    limit = resolve()['run']['realtime']['command_hold_limit_steps']
    out = tmp_path / 'run'
    proc, err, graph, t_sig = fault_mid_flight(out, 'controller', fault, 3.0, '--realtime',
                                               '--duration', '12', '--observers', 'smo,ekf',
                                               '--feedback', 'ekf')
    score = json.loads((out / 'score.json').read_text())
    assert leftover_pids(out) == []
    if not kept_up(score) and (score['outcome'] == 'diverged' or t_sig is None):
        print(f'\nrealtime {fault} of the controller at {t_sig} s: overloaded, '
              f'{score["outcome"]}: not judged')
        return
    assert t_sig is not None, 'a flight that kept up did not reach 3 s'
    assert score['outcome'] == 'aborted', score['events'][-5:]
    assert proc.returncode == 4
    assert any(e['kind'] == 'timeout' and 'no command from the controller' in e['detail']
               for e in score['events']), score['events']
    assert not any(e['kind'] == 'diverged' for e in score['events'])
    msgs, _ = read_bag_rosbags(out / 'flight')
    last_cmd = max(stamp_step(m) for _, m in msgs[T.ROTOR_CMD])
    last_truth = max(stamp_step(m) for _, m in msgs[T.TRUTH])
    # held for the limit (a step or two more: the command in flight when it died), then ended;
    # an overloaded controller was behind the plant's clock when it died, by up to its lag
    assert limit <= last_truth - last_cmd, (last_cmd, last_truth)
    if kept_up(score):
        assert last_truth - last_cmd <= limit + 3, (last_cmd, last_truth)
    # inside the envelope (1.2 rad) when it stopped: measured 0.08 rad with this EKF feedback;
    # with SMO feedback (an agitated vehicle) 0.79-1.06 rad, on a loaded machine the most
    tilt = max(tilt_of(m) for _, m in msgs[T.TRUTH])
    print(f'\nrealtime {fault} of the controller: held {last_truth - last_cmd} steps, '
          f'then aborted; tilt at most {tilt:.3f} rad')
    assert tilt < 1.2
    assert leftover_pids(out) == []


def test_default_realtime_flight_completes_with_late_and_stale_counts(tmp_path):
    """`quad fly --realtime`, the default graph and configuration, 30 s."""
    out = tmp_path / 'run'
    proc, graph = start_flight(out, '--realtime', '--duration', '30', need_topics=False)
    _, err = proc.communicate(timeout=HANG_WATCHDOG_S)
    score = json.loads((out / 'score.json').read_text())
    plant = check_realtime_plant(score)
    stale = check_stale_counts(score)
    overload = [e for e in score['events'] if e['kind'] == 'overload']
    print(f'\nrealtime default 30 s: {score["outcome"]}, plant {plant}, stale {stale}, '
          f'{len(overload)} overload warnings')
    # Completes; a machine that cannot carry the graph says so instead: the overload warning
    # with the measured lag, or (in the first second, which the plant does not judge) the
    # late count
    assert score['outcome'] == 'completed' or not kept_up(score), score['events'][-5:]
    assert not fallbacks(score) or not kept_up(score), score['events']
    assert 'late commands' in err or proc.returncode == 0
    assert leftover_pids(out) == []


def cpu_hog(seconds: float):
    """A process that busy-loops one core for `seconds`."""
    import subprocess
    return subprocess.Popen([sys.executable, '-c',
                             f'import time\nend = time.monotonic() + {seconds}\n'
                             'while time.monotonic() < end:\n    pass\n'])


def test_cpu_hog_beside_a_realtime_flight(tmp_path):
    """A test process busy-loops one core for 20 s beside a 30 s realtime flight of the
    default graph (EKF feeding): the flight completes, every parameter request to the
    controller is answered within 1 s, its lag stays within the bound, the stale counts match
    the bag. The requests ask for the feedback in use, so they change nothing. (With the
    MLNN feeding, in one run of four the loaded flight fell back twice and diverged.)"""
    out = tmp_path / 'run'
    proc, graph = start_flight(out, '--realtime', '--duration', '30', '--feedback', 'ekf',
                               need_topics=False)
    answers = []
    hog = None
    try:
        with graph_session(graph['domain_id']) as session:
            session.parameter_client('controller')
            session.wait_sim_time(3.0)
            hog = cpu_hog(20.0)
            for i in range(8):
                t_ask = 4.0 + 2.0 * i
                session.spin_until(lambda: session.sim_time >= t_ask or proc.poll() is not None,
                                   180.0)
                if proc.poll() is not None:
                    break                   # the flight ended (an overloaded machine)
                asked = time.monotonic()
                in_use = session.feedback[-1] if session.feedback else 'ekf'
                result = session.set_parameter('controller', 'feedback', in_use)
                answers.append(time.monotonic() - asked)
                assert result.successful, result.reason
        proc.communicate(timeout=HANG_WATCHDOG_S)
    finally:
        if hog is not None:
            hog.kill()
            hog.wait()
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    score = json.loads((out / 'score.json').read_text())
    msgs, _ = read_bag_rosbags(out / 'flight')
    from quad_msgs_py.diagnostics import parse_health
    health = [h['values'] for _, m in msgs[T.DIAGNOSTICS] for h in map(parse_health, m.status)
              if h and h['node'] == 'controller']
    max_lag = max(int(h['max_lag_steps']) for h in health)
    stale = check_stale_counts(score)
    print(f'\nrealtime with a CPU hog: {score["outcome"]}, answers {np.round(answers, 3)} s, '
          f'controller max lag {max_lag} steps, plant {score["plant"]}, stale {stale}')
    assert leftover_pids(out) == []
    assert score['outcome'] == 'completed' or not kept_up(score), score['events'][-5:]
    if score['outcome'] == 'completed':
        # judged loaded (the point of the test): measured answers 4-15 ms, lag 2 steps
        assert len(answers) == 8 and max(answers) <= SERVICE_ANSWER_S, answers
        assert max_lag <= LAG_BOUND_STEPS, max_lag
