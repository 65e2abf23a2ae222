"""Process layouts (docs/protocol.md "Process layout") and injected faults ("Injected
faults") on the real graph: every layout flies the same numbers; a killed container ends the
run aborted with its bag recovered; scheduled and runtime faults in a composed graph, each an
event at the step it began; a callback holding the container is named in its log."""
from __future__ import annotations

import json
import math
import re
import signal

import pytest

from graphutil import (HANG_WATCHDOG_S, PACER, fixture_env, fly, graph_session, leftover_pids,
                       quad, read_bag_rosbags, signal_mid_flight, start_flight, switch_events)

from quad_msgs_py import topics as T

pytestmark = pytest.mark.graph

RATE = 200
FLIGHT = ('--observers', 'smo,ekf', '--feedback', 'smo', '--duration', '5')
LAYOUTS = {'composed': [['recorder', 'smo', 'ekf', 'controller', 'plant']],
           'processes': [['recorder'], ['smo'], ['ekf'], ['controller'], ['plant']],
           'smo,ekf;plant,controller': [['recorder'], ['smo', 'ekf'], ['controller', 'plant']]}


def stamp_step(m) -> int:
    return int(round((m.header.stamp.sec * 1e9 + m.header.stamp.nanosec) * RATE / 1e9))


def test_every_layout_flies_the_same_numbers(tmp_path):
    """Lockstep: score.json byte for byte the same in every layout; the recorder (in a
    container or not) closes its bag itself; graph.json
    says which node ran in which process; nothing is left running."""
    texts = {}
    for layout, groups in LAYOUTS.items():
        out = tmp_path / layout.replace(',', '_').replace(';', '-')
        run = fly(out, *FLIGHT, '--layout', layout)
        assert run['score']['outcome'] == 'completed', run['proc'].stderr[-2000:]
        texts[layout] = (out / 'score.json').read_bytes()
        assert not (out / 'flight.raw').exists()          # the recorder closed its own bag
        graph = json.loads((out / 'graph.json').read_text())
        assert sorted(p['nodes'] for p in graph['processes'].values()) == sorted(groups)
        for name, process in graph['processes'].items():
            for node in process['nodes']:
                assert graph['nodes'][node]['process'] == name
                assert graph['nodes'][node]['pid'] == process['pid']
        assert leftover_pids(out) == []
    assert len(set(texts.values())) == 1, {k: len(v) for k, v in texts.items()}


def test_a_killed_container_ends_the_run_aborted_with_its_bag_recovered(tmp_path):
    out = tmp_path / 'run'
    proc, err, graph, t_kill = signal_mid_flight(out, 'plant', 2.0, '--observers', 'smo',
                                                 '--feedback', 'smo', '--duration', '30',
                                                 '--layout', 'composed', sig=signal.SIGKILL,
                                                 need_topics=False)
    assert graph['nodes']['plant']['process'] == 'container'
    score = json.loads((out / 'score.json').read_text())
    assert score['outcome'] == 'aborted' and proc.returncode == 4, err[-2000:]
    assert 'container exited with code -9 (process container: recorder, smo' in err, err
    assert (out / 'flight.raw').is_dir() and (out / 'flight' / 'metadata.yaml').is_file()
    assert 0 < score['steps'] < 30 * RATE
    assert leftover_pids(out) == []


def test_scheduled_faults_in_a_composed_flight(tmp_path):
    """smo (feeding) silent at 2 s, ekf nan at 3 s, shlnn stalls 1.5 s at 4 s, all in one
    container: each a `fault` event at its step; the silent SMO's estimates end there and
    the controller falls back from it at that step; the EKF's estimates are NaN from its
    step on; the container's log names the stalled callback."""
    out = tmp_path / 'run'
    faults = ('[{node: smo, at_s: 2.0, kind: silent}, {node: ekf, at_s: 3.0, kind: nan}, '
              '{node: shlnn, at_s: 4.0, kind: stall, for_s: 1.5}]')
    run = fly(out, '--observers', 'smo,ekf,shlnn', '--feedback', 'smo', '--duration', '6',
              '--layout', 'composed', '--set', f'run.faults={faults}')
    score = run['score']
    began = {e['detail']: e['t'] for e in score['events'] if e['kind'] == 'fault'}
    assert began == {'smo silent from step 400': 2.0, 'ekf nan from step 600': 3.0,
                     'shlnn stall for 1.5 s from step 800': 4.0}, score['events']
    assert score['outcome'] in ('completed', 'diverged'), score['events']
    msgs, _ = read_bag_rosbags(out / 'flight')
    smo_steps = [stamp_step(m) for _, m in msgs[T.estimate_topic('smo')]]
    assert max(smo_steps) == 399
    assert switch_events(score)[0][:2] == ('smo', 'ekf') and switch_events(score)[0][2] == 400
    ekf = [(stamp_step(m), m.pose.pose.position.x) for _, m in msgs[T.estimate_topic('ekf')]]
    assert all(math.isfinite(x) for k, x in ekf if k < 600)
    assert all(math.isnan(x) for k, x in ekf if k >= 600) and max(k for k, _ in ekf) >= 600
    log = (out / 'logs' / 'container.log').read_text()
    blocked = re.search(r'^BLOCKED (\{.*\})$', log, re.M)
    assert blocked, log[-3000:]
    record = json.loads(blocked.group(1))
    assert record['node'] == 'shlnn' and record['held_s'] >= 1.0, record
    assert '/quad/' in record['callback'], record
    assert leftover_pids(out) == []


def test_quad_fault_at_runtime(tmp_path):
    """`quad fault` addresses a node by name in a composed graph: refusals with reasons,
    then a nan, its clear and a freeze, each reported at the step it began; the frozen EKF
    is dropped by the plant's barrier (a timeout) and the flight completes."""
    env = fixture_env()
    out = tmp_path / 'run'
    proc, graph = start_flight(out, '--observers', 'smo,ekf,pacer', '--feedback', 'smo',
                               '--duration', '30', '--layout', 'composed', *PACER, env=env)
    try:
        with graph_session(graph['domain_id']) as session:
            session.wait_sim_time(2.0)
        for args, code, words in [(('recorder', 'nan'), 2, 'publishes none'),
                                  (('nosuch', 'silent'), 2, "no node 'nosuch'"),
                                  (('ekf', 'explode'), 2, "unknown fault kind 'explode'"),
                                  (('ekf', 'silent', '--for', '2'), 2, 'only a stall')]:
            result = quad('fault', *args, '--run', out, check=False)
            assert result.returncode == code and words in result.stderr, (args, result.stderr)
        reported = []
        for args in (('ekf', 'nan'), ('ekf', 'clear'), ('ekf', 'freeze')):
            result = quad('fault', *args, '--run', out, check=False)
            assert result.returncode == 0, result.stderr
            reported.append(result.stdout)
        _, err = proc.communicate(timeout=HANG_WATCHDOG_S)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    score = json.loads((out / 'score.json').read_text())
    events = [e['detail'] for e in score['events'] if e['kind'] == 'fault']
    assert [re.sub(r' \d+$', '', d) for d in events] == [
        'ekf nan from step', 'ekf cleared at step', 'ekf freeze from step'], events
    steps = [int(d.rsplit(' ', 1)[1]) for d in events]
    assert steps == sorted(steps) and steps[0] >= 400, steps
    assert 'ekf nan from step' in reported[0]
    assert score['outcome'] == 'completed', err[-2000:]
    assert any(e['kind'] == 'timeout' and e['detail'].startswith('ekf silent')
               for e in score['events']), score['events']
    assert leftover_pids(out) == []
