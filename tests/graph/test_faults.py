"""SIGKILL and SIGSTOP of every node kind (observer, controller, recorder, plant) in the real
node graph: the run ends (a hang watchdog derived from the configuration, never a speed
claim), no node process is left, the bag in out/flight is finished and readable (recovered
when the recorder died), and each case has the outcome the design promises, read from the
bag (rosbags reader) and score.json.

Design under test (quad_plant.node, quad_bringup.record.recorder_node, quad_bringup.launch.launcher):
- lockstep: a barrier participant silent for run.timeout_s is dropped (`timeout` event);
  a missing rotor command is then held;
- the recorder stops waiting for a per-step topic silent for run.timeout_s while others
  advance; it finishes the bag on the plant's end report or on SIGINT/SIGTERM;
- the launcher ends a run whose /clock stopped for stall_limit_s, stops a recorder still
  busy recorder_grace_s after the end report, stops every group SIGINT -> SIGTERM -> SIGKILL
  (each with SIGCONT, so a stopped process dies too) and recovers the bag of a recorder that
  did not exit 0.

One short lockstep flight per case (12 s sim, observers smo + ekf, smo feeding the
controller), the signal at sim time ~3 s; the cases run one after the other.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from graphutil import leftover_pids, pid_alive, read_bag_rosbags, signal_mid_flight

from quad_bringup.config import resolve
from quad_bringup.launch.launcher import recorder_grace_s, stall_limit_s
from quad_bringup.launch.processes import STOP_GRACE_S
from quad_msgs_py import topics as T

pytestmark = pytest.mark.graph

DURATION_S = 12.0
RATE_HZ = 200
N_STEPS = int(DURATION_S * RATE_HZ)
T_SIGNAL = 3.0
OBSERVERS = ('smo', 'ekf')
FEEDBACK = 'smo'
FLY_ARGS = ('--duration', str(int(DURATION_S)), '--observers', ','.join(OBSERVERS),
            '--feedback', FEEDBACK)
EXIT = {'completed': 0, 'diverged': 3, 'aborted': 4}
SLOWEST_RTF = 0.1       # the hang watchdog allows the rest of the flight at 1/10 real time
AFTER_RUN_S = 90.0      # scoring, plotting, interpreter start/exit: generous


def exit_bound_s(cfg: dict, n_nodes: int) -> float:
    """Wall seconds from the signal to `quad fly`'s exit beyond which the run is hung.

    The rest of the flight (at a pessimistic real-time factor) + every participant dropped
    by the plant one after another (timeout_s each) + the launcher's stall watchdog + the
    recorder's grace after the end report + two full stop sequences (producers, then the
    recorder: SIGINT, SIGTERM, SIGKILL graces) + scoring and plotting."""
    timeout_s = float(cfg['run']['timeout_s'])
    stop_s = sum(STOP_GRACE_S) + 2.0
    return ((DURATION_S - T_SIGNAL) / SLOWEST_RTF + timeout_s * n_nodes
            + stall_limit_s(cfg, n_nodes) + recorder_grace_s(cfg) + 2 * stop_s + AFTER_RUN_S)


def _kill_leftovers(graph: dict):
    """Test hygiene after a failure: no node (stopped or not) outlives the test."""
    for node in graph.get('nodes', {}).values():
        for sig in (signal.SIGCONT, signal.SIGKILL):
            try:
                os.killpg(node['pid'], sig)
            except (ProcessLookupError, PermissionError):
                pass


def fly_and_signal(out, kind: str, sig: signal.Signals) -> dict:
    cfg = resolve(duration_s=DURATION_S)
    n_nodes = 3 + len(OBSERVERS)                     # recorder, plant, controller, observers
    bound = exit_bound_s(cfg, n_nodes)
    started = time.monotonic()
    try:
        # need_topics=False: the clock watcher discovers the graph while it starts up, so
        # the signal lands at the sim time asked for
        proc, err, graph, t_sig = signal_mid_flight(out, kind, T_SIGNAL, *FLY_ARGS, sig=sig,
                                                    timeout=bound, need_topics=False)
    except subprocess.TimeoutExpired:
        _kill_leftovers(json.loads((out / 'graph.json').read_text()))
        pytest.fail(f'quad fly still running {bound:.0f} s after {sig.name} of {kind} '
                    '(hang watchdog)')
    assert set(graph['nodes']) == {'recorder', 'plant', 'controller', *OBSERVERS}, graph
    exited = time.monotonic()
    timing = {'case': f'{kind}-{sig.name}', 't_signal_sim': round(t_sig, 3),
              'total_wall_s': round(exited - started, 1), 'bound_s': round(bound, 1),
              'exit': proc.returncode}
    leftovers = leftover_pids(out)
    if leftovers:
        _kill_leftovers(graph)
    assert leftovers == [], f'node processes left 5 s after quad fly exited: {leftovers}'
    assert not pid_alive(graph.get('launcher_pid', proc.pid))
    assert (out / 'score.json').is_file(), err[-3000:]
    score = json.loads((out / 'score.json').read_text())
    assert (out / 'flight' / 'metadata.yaml').is_file(), 'the bag is not finished'
    msgs, types = read_bag_rosbags(out / 'flight')       # the independent reader opens it
    assert T.TRUTH in msgs and T.DIAGNOSTICS in msgs, sorted(msgs)
    timing.update(outcome=score['outcome'], steps=score['steps'],
                  bag_truth_end_s=round(truth_end_s(msgs), 3),
                  recovered=(out / 'flight.raw').exists(),
                  counts={t.rsplit('/', 2)[-2] if 'estimate' in t else t.rsplit('/', 1)[-1]: c
                          for t, c in counts(msgs).items()},
                  events=[(e['t'], e['kind'], e['detail'][:60]) for e in score['events']])
    print(f'\nfault case {json.dumps(timing)}', file=sys.stderr)
    return {'proc': proc, 'err': err, 'score': score, 'msgs': msgs, 'types': types,
            't_sig': t_sig, 'cfg': cfg, 'timing': timing}


def counts(msgs) -> dict:
    return {topic: len(msgs.get(topic, [])) for topic, _ in T.per_step_topics(OBSERVERS)}


def events(score, kind: str, *words) -> list[dict]:
    return [e for e in score['events'] if e['kind'] == kind
            and all(w in e['detail'] for w in words)]


def truth_end_s(msgs) -> float:
    """Sim time of the last truth message in the bag."""
    return max(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for _, m in msgs[T.TRUTH])


CASES = [(kind, sig) for kind in ('ekf', 'controller', 'recorder', 'plant')
         for sig in (signal.SIGKILL, signal.SIGSTOP)]


@pytest.mark.parametrize('kind,sig', CASES, ids=[f'{k}-{s.name}' for k, s in CASES])
def test_fault(tmp_path, kind, sig):
    out = tmp_path / 'run'
    r = fly_and_signal(out, kind, sig)
    CHECKS[kind](out, sig, r)


def check_observer(out, sig, r):
    """The non-feedback observer dies or freezes: the plant and the recorder stop waiting for
    it after timeout_s; the flight completes with every other per-step topic complete."""
    score, msgs, t_sig = r['score'], r['msgs'], r['t_sig']
    assert r['proc'].returncode == EXIT['completed'], r['err'][-3000:]
    assert score['outcome'] == 'completed' and score['steps'] == N_STEPS, score
    n = counts(msgs)
    ekf = T.estimate_topic('ekf')
    assert all(c == N_STEPS for t, c in n.items() if t != ekf), n
    dropped = events(score, 'timeout', 'ekf silent')          # the plant's
    assert len(dropped) == 1, score['events']
    t_drop = dropped[0]['t']
    assert t_sig <= t_drop <= t_sig + 0.5, (dropped, t_sig)
    # estimates up to the step before the one the plant waited at; a SIGSTOP can land
    # inside the publication of that step's estimate, which then reaches the recorder but
    # not the plant
    k_drop = round(t_drop * RATE_HZ)
    assert k_drop <= n[ekf] <= k_drop + 1, (n, t_drop)
    assert not events(score, 'timeout', 'controller') and not events(score, 'fallback')
    assert not events(score, 'timeout', 'smo'), score['events']
    row = score['mse']['ekf']
    assert row['t_start'] == 0.0
    assert t_drop - 0.05 <= row['t_end'] <= t_drop, (row, dropped)
    assert score['mse']['smo']['t_end'] >= DURATION_S - 0.01
    assert not (out / 'flight.raw').exists()               # the recorder finished it itself
    # the recorder stopped holding its progress back for the estimate topic, and says so
    # in /diagnostics (every timeout event goes to /diagnostics and score.json); it
    # is the only topic it gave up on
    mine = events(score, 'timeout', 'recorder:')
    assert [e for e in mine if ekf in e['detail']] and all(ekf in e['detail'] for e in mine), \
        score['events']


def check_controller(out, sig, r):
    """The controller dies or freezes: no rotor command and no control any more, so the
    observers (which need u_{k-1}) stop too; the plant drops all three after timeout_s and
    flies on with the held command: measured, that diverges (tilt) soon after."""
    score, msgs, t_sig = r['score'], r['msgs'], r['t_sig']
    dropped = events(score, 'timeout', 'controller silent')
    assert len(dropped) == 1, score['events']
    t_drop = dropped[0]['t']
    assert t_sig <= t_drop <= t_sig + 0.5, (dropped, t_sig)
    n = counts(msgs)
    k_drop = round(t_drop * RATE_HZ)
    # the plant stepped to k_drop on rotor_cmd k_drop - 1 and never got another. The signal
    # may land between the controller's three publications of its last step (rotor_cmd
    # first, then control), and inside one: a publication goes to its readers one after
    # the other, so the plant may hold a message the recorder (or an observer) never got.
    # The other way round too: the rotor command of step k_drop itself reached the recorder
    # but not the plant, which then waited at k_drop (seen once in CI: 1176 rotor commands
    # recorded, the plant silent-dropping the controller at step 1175).
    assert k_drop - 1 <= n[T.ROTOR_CMD] <= k_drop + 1, (n, k_drop)
    for topic in (T.CONTROL, T.REFERENCE):
        assert k_drop - 1 <= n[topic] <= k_drop, (topic, n, k_drop)
    # Starved of u_{k-1}: with control k_drop - 1 an observer estimates the step the plant
    # waited at, then nothing, and the plant, having held the command one step, drops it
    # timeout_s later, once; without it (the signal landed before that publication reached
    # it) it cannot estimate k_drop and is dropped with the controller.
    for name in OBSERVERS:
        last = n[T.estimate_topic(name)] - 1                    # its last estimate (0 .. last)
        assert last in (k_drop - 1, k_drop), (name, n, k_drop)
        assert [e['t'] for e in events(score, 'timeout', f'{name} silent')] == [
            (last + 1) / RATE_HZ], score['events']
        assert score['mse'][name]['t_end'] == pytest.approx(last / RATE_HZ)
    # Measured: the rotor speeds held from the last command (step k_drop - 1) leave the
    # attitude unregulated in case A's gusts: the tilt passes plant.envelope.max_tilt_rad
    # within about a second and the flight ends cleanly as diverged (exit 3).
    assert r['proc'].returncode == EXIT['diverged'], r['err'][-3000:]
    assert score['outcome'] == 'diverged', score
    diverged = events(score, 'diverged', 'tilt')
    assert len(diverged) == 1 and t_drop < diverged[0]['t'] < t_drop + 3.0, score['events']
    assert n[T.TRUTH] == score['steps'] == round(diverged[0]['t'] * RATE_HZ) < N_STEPS
    for topic in (T.TRUTH, T.MEASUREMENT, T.WIND, T.ROTOR_SPEEDS, T.CLOCK):
        assert n[topic] == n[T.TRUTH], n          # the plant's own topics are complete
    assert not (out / 'flight.raw').exists()     # the recorder finished the bag itself
    # the recorder gave up on exactly the topics that stopped, and says so (score.json)
    mine = {e['detail'].split()[1] for e in events(score, 'timeout', 'recorder:')
            if 'silent for' in e['detail']}
    assert mine == {T.ROTOR_CMD, T.CONTROL, T.REFERENCE,
                    *map(T.estimate_topic, OBSERVERS)}, score['events']


def check_recorder(out, sig, r):
    """SIGKILL: the launcher sees the recorder gone, stops the flight and recovers the bag
    (flight.raw kept). SIGSTOP: the plant drops it from the barrier and completes; the
    launcher stops it recorder_grace_s after the end report (SIGINT + SIGCONT) and it
    finishes its bag itself. Either way the bag is short: aborted (exit 4)."""
    score, msgs, t_sig = r['score'], r['msgs'], r['t_sig']
    assert r['proc'].returncode == EXIT['aborted'], r['err'][-3000:]   # the record is short
    assert score['outcome'] == 'aborted' and score['steps'] < N_STEPS, score
    n = counts(msgs)
    t_end = truth_end_s(msgs)
    if sig == signal.SIGKILL:
        # recovered: every complete chunk, i.e. everything up to t_sig - 1 s (flush policy)
        assert (out / 'flight.raw').is_dir(), 'the raw file is kept'
        assert t_sig - 1.0 <= t_end <= t_sig + 1.5, (t_end, t_sig)
    else:
        # frozen: the plant drops it and completes; the launcher stops it after its grace,
        # SIGINT + SIGCONT: it finishes the bag itself (exit 0, nothing to recover)
        assert not (out / 'flight.raw').exists()
        # the plant's `timeout` event dropping it was sent while it was frozen: not in the
        # bag; `quad fly` says the flight completed (the plant's end report) but the bag is
        # short
        assert 'the flight completed but the bag holds only' in r['err'], r['err'][-3000:]
        assert t_sig - 0.5 <= t_end <= t_sig + 2.0, (t_end, t_sig)
    assert all(c >= (t_sig - 1.0) * RATE_HZ for c in n.values()), n
    assert score['mse']['smo']['t_end'] >= t_sig - 1.0


def check_plant(out, sig, r):
    """The plant dies (launcher: plant exited) or freezes (launcher: no /clock for
    stall_limit_s): aborted; the recorder, stopped by SIGINT, finishes the bag itself."""
    score, msgs, t_sig = r['score'], r['msgs'], r['t_sig']
    assert r['proc'].returncode == EXIT['aborted'], r['err'][-3000:]
    assert score['outcome'] == 'aborted' and score['steps'] < N_STEPS, score
    assert not (out / 'flight.raw').exists(), 'the recorder exited 0: nothing to recover'
    n = counts(msgs)
    t_end = truth_end_s(msgs)
    assert t_sig <= t_end <= t_sig + 1.5, (t_end, t_sig)
    assert score['steps'] == n[T.TRUTH]
    # the producers were stopped first: the recorder had every message of the last steps
    # (a SIGKILL may land between the plant's publications of its last step)
    assert all(n[T.TRUTH] - 1 <= c <= n[T.TRUTH] + 1 for c in n.values()), n
    reason = 'plant exited with code -9' if sig == signal.SIGKILL else 'hang watchdog'
    assert reason in r['err'], r['err'][-3000:]


CHECKS = {'ekf': check_observer, 'controller': check_controller,
          'recorder': check_recorder, 'plant': check_plant}
