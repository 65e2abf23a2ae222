"""`quad observer start|stop` on a live lockstep graph: a user's class (the README's own
example) joins mid-flight, a built-in observer leaves; both are scored over the time they
ran, and the joined observer's estimates equal its class re-run offline from the bag."""
from __future__ import annotations

import json
import os
import re
from pathlib import Path

import numpy as np

from graphutil import (HANG_WATCHDOG_S, graph_session, leftover_pids, pid_alive, quad,
                       start_flight)

from quad_msgs_py import convert as C

ROOT = Path(__file__).resolve().parents[1]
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
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(user_dir), os.environ.get('PYTHONPATH', '')]))
    out = tmp_path / 'run'
    proc, graph = start_flight(out, '--duration', str(DURATION_S), '--observers',
                               'smo,ekf,shlnn', '--feedback', 'smo', env=env)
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
    assert shlnn['t_start'] == 0.0 and k_left / RATE <= shlnn['t_end'] <= k_left / RATE + 0.05
    assert score['mse']['smo']['n'] == score['mse']['ekf']['n'] == n

    # The recorder had the topic before the first estimate: every step from k0 is in the bag,
    # and the estimates are the class re-run offline from the bag (reset from y_k0, u_k0-1).
    from quad_bringup.score import FlightData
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

    # Processes: the started one was the launcher's child, listed in graph.json; none left
    final = json.loads((out / 'graph.json').read_text())
    assert 'lowpass' in final['nodes'] and not final['live']
    assert not pid_alive(final['nodes']['shlnn']['pid'])
    assert leftover_pids(out) == []
