"""`quad observer start|stop` on a live lockstep graph: a user's class (the README's own
example) joins mid-flight, a built-in observer leaves; both are scored over the time they
ran, and the joined observer's estimates equal its class re-run offline from the bag.
Observers slow to start (constructor, first update) join without a lockstep timeout.

Each flight carries the `Pacer` fixture observer (tests/observer_fixtures.py), which keeps
the lockstep graph at most a few times real time: the `quad observer` CLI takes seconds
to start, and the flight must not end before it acts, however fast the machine."""
from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

import pytest

from graphutil import (HANG_WATCHDOG_S, PACER, fixture_env, graph_session, leftover_pids,
                       pid_alive, quad, start_flight)

from quad_msgs_py import convert as C

pytestmark = pytest.mark.graph

ROOT = Path(__file__).resolve().parents[2]
RATE = 200.0
DURATION_S = 40


def readme_observer_module(folder: Path) -> Path:
    """The README's "Your own observer" example, written out as my_observer.py."""
    text = (ROOT / 'README.md').read_text()
    section = text[text.index('### Your own observer'):]
    code = re.search(r'```python\n(.*?)```', section, re.S).group(1)
    (folder / 'my_observer.py').write_text(code)
    return folder


def test_start_a_user_class_and_stop_a_builtin_mid_flight(tmp_path):
    import sys
    user_dir = readme_observer_module(tmp_path)
    env = fixture_env(user_dir)
    out = tmp_path / 'run'
    proc, graph = start_flight(out, '--duration', str(DURATION_S), '--observers',
                               'smo,ekf,shlnn,pacer', '--feedback', 'smo', *PACER, env=env)
    session = graph_session(graph['domain_id'])
    try:
        session.wait_sim_time(2.0)
        # Refusals, each with its reason (the launcher's parameter service, as the CLI uses it)
        for request, words in [
            ({'action': 'start', 'name': 'ekf'}, 'already in the graph'),
            ({'action': 'stop', 'name': 'smo'}, 'feeds the controller'),
            ({'action': 'stop', 'name': 'nosuch'}, 'not in the graph'),
            ({'action': 'start', 'name': 'Bad-Name'}, 'invalid observer name'),
            ({'action': 'start', 'name': 'lp', 'class': 'no_such_module:X'}, 'cannot import'),
            ({'action': 'start', 'name': 'lp', 'class': 'my_observer:LowPass'}, 'tau_s'),
            ({'action': 'start', 'name': 'lp', 'class': 'my_observer:LowPass',
              'set': ['ekf.q=1']}, 'own section only'),
            ({'action': 'fly', 'name': 'x'}, 'unknown action'),
        ]:
            result = session.set_parameter('launcher', 'observer_request', json.dumps(request))
            assert not result.successful and words in result.reason, (request, result.reason)
        started = quad('observer', 'start', 'my_observer:LowPass', '--name', 'lowpass',
                       '--set', 'lowpass.tau_s=0.3', '--run', out, check=False, env=env)
        assert started.returncode == 0, started.stderr
        k0 = int(re.search(r'joined at step (\d+)', started.stdout).group(1))
        stopped = quad('observer', 'stop', 'shlnn', '--run', out, check=False)
        assert stopped.returncode == 0, stopped.stderr
        k_left = int(re.search(r'left after step (\d+)', stopped.stdout).group(1))
        _, err = proc.communicate(timeout=HANG_WATCHDOG_S)
    finally:
        session.close()
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err[-3000:]
    n = int(DURATION_S * RATE)
    score = json.loads((out / 'score.json').read_text())
    assert score['outcome'] == 'completed' and score['steps'] == n
    kinds = [e['kind'] for e in score['events']]
    assert kinds == ['join', 'leave'], score['events']          # no timeout: a clean leave
    assert f'lowpass joins at step {k0}' in score['events'][0]['detail']
    assert f'shlnn left the graph after step {k_left}' in score['events'][1]['detail']
    assert 0 < k0 < k_left < n

    # Scored over the time each ran
    lowpass, shlnn = score['mse']['lowpass'], score['mse']['shlnn']
    assert lowpass['t_start'] == k0 / RATE and lowpass['n'] == n - k0
    assert lowpass['t_end'] == (n - 1) / RATE
    # `left after step k`: the barrier awaited it up to step k - 1; its estimate for k (the
    # plant's step when the remove came) may or may not have been sent before it exited
    assert shlnn['t_start'] == 0.0
    assert (k_left - 1) / RATE <= shlnn['t_end'] <= k_left / RATE + 0.05, (shlnn, k_left)
    assert score['mse']['smo']['n'] == score['mse']['ekf']['n'] == n

    # The recorder had the topic before the first estimate: every step from k0 is in the bag,
    # and the estimates are the class re-run offline from the bag (reset from y_k0, u_k0-1).
    from quad_bringup.evaluate.flightdata import FlightData
    from quad_observers.registry import observer_config
    data = FlightData(out / 'flight')
    stamp = lambda k: C.stamp_ns(k, RATE)  # noqa: E731
    recorded = data.estimates['lowpass']
    assert sorted(recorded) == [stamp(k) for k in range(k0, n)]
    sys.path.insert(0, str(user_dir))
    try:
        from my_observer import LowPass
    finally:
        sys.path.remove(str(user_dir))
    cfg = json.loads((out / 'config.lowpass.json').read_text())
    core = LowPass(observer_config(cfg, 'lowpass'), 1.0 / RATE)
    core.reset(data.measurement[stamp(k0)], data.control[stamp(k0 - 1)])
    worst = 0.0
    for k in range(k0, n):
        x = core.step(data.measurement[stamp(k)], data.control[stamp(k - 1)], 1.0 / RATE)
        worst = max(worst, float(np.max(np.abs(x - recorded[stamp(k)]))))
    assert worst < 1e-9, worst

    # Processes: the started one was the launcher's child, listed in graph.json, in a process
    # of its own (the default layout composes the others: the stopped shlnn left the
    # container, which flew on); none left
    final = json.loads((out / 'graph.json').read_text())
    assert 'lowpass' in final['nodes'] and not final['live']
    assert final['nodes']['lowpass']['process'] == 'lowpass'
    assert final['nodes']['shlnn']['process'] == final['nodes']['smo']['process'] == 'container'
    assert not pid_alive(final['nodes']['shlnn']['pid'])
    assert leftover_pids(out) == []


def test_observers_slow_to_start_join_without_a_lockstep_timeout(tmp_path):
    """Start-up latency never fires a lockstep watchdog: an observer whose constructor takes
    3 s and one whose first update takes 3 s (both beyond run.timeout_s = 2 s) are started
    into a running lockstep graph at once. Each joins when it is ready (its writers matched,
    its inputs heard, the plant's reader of its estimates matched), the plant waits for its
    first estimate as start-up (run.startup_timeout_s), and the flight has no timeout: every
    step from k0 on is in the bag, the held measurement each class returns."""
    import subprocess
    import sys
    from observer_fixtures import SLOW_S
    env = fixture_env()
    duration_s = 30
    out = tmp_path / 'run'
    # pace 1: the 30 s flight lasts at least 30 s of wall time, ample for the two CLIs
    proc, graph = start_flight(out, '--duration', str(duration_s), '--observers', 'smo,pacer',
                               '--feedback', 'smo', *PACER, '--set', 'pacer.pace=1', env=env)
    joiners = {'slowinit': 'SlowConstructor', 'slowstep': 'SlowFirstUpdate'}
    try:
        with graph_session(graph['domain_id']) as session:
            session.wait_sim_time(1.0)
        starts = {name: subprocess.Popen(
            [sys.executable, '-m', 'quad_bringup.cli', 'observer', 'start',
             f'observer_fixtures:{cls}', '--name', name, '--run', str(out)],
            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            for name, cls in joiners.items()}
        k0 = {}
        for name, start in starts.items():
            stdout, stderr = start.communicate(timeout=HANG_WATCHDOG_S)
            assert start.returncode == 0, stderr
            k0[name] = int(re.search(r'joined at step (\d+)', stdout).group(1))
        _, err = proc.communicate(timeout=HANG_WATCHDOG_S)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err[-3000:]
    n = int(duration_s * RATE)
    score = json.loads((out / 'score.json').read_text())
    assert score['outcome'] == 'completed' and score['steps'] == n
    assert score['plant']['timeouts'] == 0, score['events']
    assert sorted(e['kind'] for e in score['events']) == ['join', 'join'], score['events']
    from quad_bringup.evaluate.flightdata import FlightData
    data = FlightData(out / 'flight')
    for name, k_join in k0.items():
        assert 0 < k_join < n, k0
        assert f'{name} joins at step {k_join}' in ' '.join(e['detail'] for e in score['events'])
        recorded = data.estimates[name]
        assert sorted(recorded) == [C.stamp_ns(k, RATE) for k in range(k_join, n)], name
        for k in (k_join, k_join + 1, n - 1):
            stamp = C.stamp_ns(k, RATE)
            assert np.allclose(recorded[stamp][0::2], data.measurement[stamp], rtol=0,
                               atol=1e-9), (name, k)
    # the slow first update held the graph for its SLOW_S (start-up), within one flight
    assert SLOW_S > float(json.loads((out / 'config.json').read_text())['run']['timeout_s'])
    assert leftover_pids(out) == []
