"""quad_bringup.evaluate.score and quad_bringup.evaluate.summary on real flights of the node
graph: one bag checked against an independent computation, real bags summarised (mean, sd
ddof=1, min, max, n over seeds). Their layouts and arithmetic on synthetic scores:
tests/quad_bringup/test_score.py.

The independent check reads the bag with rosbags (its own MCAP reader, CDR deserializer and
typestore) and computes every number with numpy from the raw message fields: quaternion to
ZYX Euler angles by the textbook formulas, stamps from the headers, no quadsitl code.

Real flights: case A seeds 1 (5 s) and 2, case B seed 1 (3 s), flown once per session
(test_bag_robust_graph reuses the seed-1 flight).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from evalutil import assert_close
from graphutil import flies_the_graph, fly, read_bag_rosbags

from quad_bringup.evaluate.score import format_table, score_bag
from quad_bringup.evaluate.summary import (
    CONTROL_NAMES,
    STATES,
    TRACKING_KEYS,
    format_problem,
    format_summary_table,
    score_bags,
    summarise,
)

pytestmark = pytest.mark.graph

OBSERVERS = ('smo', 'ekf')
FLIGHTS = {
    'A1': ('--duration', '5', '--observers', 'smo,ekf', '--feedback', 'smo', '--seed', '1'),
    'A2': ('--duration', '3', '--observers', 'smo,ekf', '--feedback', 'smo', '--seed', '2'),
    'B1': ('--duration', '3', '--observers', 'smo,ekf', '--feedback', 'smo', '--seed', '1',
           '--case', 'B'),
}


def session_flight(tmp_path_factory, key: str) -> Path:
    """The run folder of flight `key`, flown at most once per test session (shared with
    test_bag_robust_graph through the session's base temporary directory)."""
    out = tmp_path_factory.getbasetemp() / 'score-flights' / key
    if not (out / 'score.json').exists():
        out.parent.mkdir(parents=True, exist_ok=True)
        fly(out, *FLIGHTS[key])
    return out


@pytest.fixture(scope='module')
@flies_the_graph
def run_a1(tmp_path_factory):
    return session_flight(tmp_path_factory, 'A1')


@pytest.fixture(scope='module')
@flies_the_graph
def runs(tmp_path_factory, run_a1):
    return {'A1': run_a1, **{k: session_flight(tmp_path_factory, k) for k in ('A2', 'B1')}}


# ----------------------------------------------------------------- independent reference

def _stamp(msg) -> int:
    return int(msg.header.stamp.sec) * 10**9 + int(msg.header.stamp.nanosec)


def _pose6(pose) -> list[float]:
    """x, y, z, phi, theta, psi of a geometry_msgs Pose (ZYX Euler, textbook formulas)."""
    p, q = pose.position, pose.orientation
    w, x, y, z = q.w, q.x, q.y, q.z
    phi = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    theta = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    psi = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return [p.x, p.y, p.z, phi, theta, psi]


def _series(msgs) -> dict[int, list[float]]:
    out = {}
    for _, m in msgs:
        out.setdefault(_stamp(m), _pose6(m.pose.pose))
    return out


def independent_scores(bag_dir: Path, window=None) -> dict:
    """MSE per observer and state, tracking RMSE and control effort, from rosbags + numpy."""
    msgs, types = read_bag_rosbags(bag_dir)
    assert types['/quad/truth'] == 'nav_msgs/msg/Odometry'
    truth = _series(msgs['/quad/truth'])
    rows = {name: _series(msgs[f'/observers/{name}/estimate']) for name in OBSERVERS}
    rows['measurement'] = _series(msgs['/quad/measurement'])

    def in_window(stamps, t0, t1):
        t = np.asarray(stamps, dtype=np.int64) / 1e9
        return np.asarray(stamps)[(t >= t0 - 1e-12) & (t <= t1 + 1e-12)]

    out = {'mse': {}}
    for name, est in rows.items():
        common = sorted(set(truth) & set(est))
        if window:
            common = list(in_window(common, *window))
        a = np.array([truth[s] for s in common])
        b = np.array([est[s] for s in common])
        err = a - b
        err[:, 3:] = np.arctan2(np.sin(err[:, 3:]), np.cos(err[:, 3:]))
        mse = (err ** 2).mean(axis=0)
        out['mse'][name] = dict(zip(STATES, mse), n=len(common), t_start=common[0] / 1e9,
                                t_end=common[-1] / 1e9)
    ref = _series(msgs['/quad/reference'])
    common = sorted(set(truth) & set(ref))
    t0, t1 = window if window else (10.0, max(truth) / 1e9)
    sel = list(in_window(common, t0, t1))
    out['tracking'] = {}
    if sel:
        a = np.array([truth[s] for s in sel])
        r = np.array([ref[s] for s in sel])
        err = r - a
        err[:, 5] = np.arctan2(np.sin(err[:, 5]), np.cos(err[:, 5]))
        out['tracking'] = {k: float(np.sqrt(np.mean(err[:, i] ** 2)))
                           for k, i in (('x', 0), ('y', 1), ('z', 2), ('psi', 5))}
        out['tracking']['window'] = [sel[0] / 1e9, sel[-1] / 1e9]
    control = {}
    for _, m in msgs['/quad/control']:
        w = m.wrench
        control.setdefault(_stamp(m), [w.force.z, w.torque.x, w.torque.y, w.torque.z])
    cs = sorted(control)
    if window:
        cs = list(in_window(cs, *window))
    u = np.array([control[s] for s in cs])
    out['control'] = {name: {'total_variation': float(np.abs(np.diff(u[:, j])).sum()),
                             'rms': float(np.sqrt(np.mean(u[:, j] ** 2)))}
                      for j, name in enumerate(CONTROL_NAMES)}
    out['steps'] = len(truth)
    return out


@pytest.mark.parametrize('window', [None, (0.5, 4.25)])
def test_score_bag_agrees_with_independent_computation(run_a1, window):
    bag = run_a1 / 'flight'
    score = score_bag(bag, window)
    ref = independent_scores(bag, window)
    assert set(score['mse']) == {'smo', 'ekf', 'measurement'}
    for name, row in ref['mse'].items():
        got = score['mse'][name]
        assert got['n'] == row['n'] and row['n'] >= (700 if window else 990), name
        assert got['t_start'] == pytest.approx(row['t_start'], abs=1e-12)
        assert got['t_end'] == pytest.approx(row['t_end'], abs=1e-12)
        for state in STATES:
            assert row[state] > 0, (name, state)
            assert_close(got[state], row[state], f'mse {name} {state}')
    assert score['steps'] == ref['steps'] == 1000
    if window:
        assert ref['tracking'], 'the window makes tracking RMSE computable on 5 s'
        assert score['tracking_rmse']['window'] == pytest.approx(ref['tracking']['window'])
        for k in TRACKING_KEYS:
            assert_close(score['tracking_rmse'][k], ref['tracking'][k], f'tracking {k}')
    else:
        assert score['tracking_rmse'] == ref['tracking'] == {}
    for name in CONTROL_NAMES:
        for q in ('total_variation', 'rms'):
            assert_close(score['control'][name][q], ref['control'][name][q], f'{name} {q}')
    # the estimators beat the raw measurement on this flight (the numbers mean something)
    assert score['mse']['ekf']['x'] < score['mse']['measurement']['x']


def test_score_json_is_the_runs_score_and_run_folder_resolves(run_a1):
    on_disk = json.loads((run_a1 / 'score.json').read_text())
    again = json.loads(json.dumps(score_bag(run_a1 / 'flight')))
    assert again == on_disk
    assert json.loads(json.dumps(score_bag(run_a1))) == on_disk   # run folder -> flight/
    assert on_disk['case'] == 'A' and on_disk['seed'] == 1 and on_disk['feedback'] == 'smo'
    assert on_disk['outcome'] == 'completed' and 'problems' not in on_disk
    table = format_table(on_disk)
    assert '| state | ekf | smo | measurement |' in table


# ------------------------------------------------------------------- summaries, real bags

def test_score_bags_and_summarise_real_flights(runs, tmp_path):
    junk = tmp_path / 'notes.txt'
    junk.write_text('not a bag\n')
    paths = [runs['A1'] / 'flight', junk, runs['A2'] / 'flight', tmp_path / 'missing',
             runs['B1'] / 'flight']
    scores, problems = score_bags(paths)
    assert [s['bag'] for s in scores] == [str(p) for p in paths[0::2]]
    unscored = [p for p in problems if not p['scored']]
    assert [p['bag'] for p in unscored] == [str(junk), str(tmp_path / 'missing')]
    assert 'not an MCAP file' in unscored[0]['reason']
    assert 'does not exist' in unscored[1]['reason']
    assert format_problem(unscored[0]).startswith(f'{junk}: not scored: ')
    assert not [p for p in problems if p['scored']], problems

    summary = summarise(scores, problems)
    assert summary['schema'] == 1 and summary['bags'] == 5 and summary['scored'] == 3
    assert summary['cases'] == ['A', 'B']
    assert summary['observers'] == ['ekf', 'smo', 'measurement']
    assert [u['bag'] for u in summary['unscored']] == [str(junk), str(tmp_path / 'missing')]
    by = {(s['case'], s['seed']): s for s in scores}
    for observer in summary['observers']:
        a = summary['mse']['A'][observer]
        assert a['seeds'] == [1, 2] and a['n'] == 2
        for state in STATES:
            v = np.array([by['A', 1]['mse'][observer][state], by['A', 2]['mse'][observer][state]])
            st = a[state]
            assert st['n'] == 2
            assert_close(st['mean'], float(np.mean(v)), f'mean {observer} {state}')
            assert_close(st['sd'], float(np.std(v, ddof=1)), f'sd {observer} {state}')
            assert st['min'] == v.min() and st['max'] == v.max()
        b = summary['mse']['B'][observer]
        assert b['seeds'] == [1] and b['n'] == 1
        for state in STATES:
            assert b[state]['sd'] is None and b[state]['n'] == 1
            assert b[state]['mean'] == b[state]['min'] == b[state]['max'] == \
                by['B', 1]['mse'][observer][state]
    fa = summary['flights']['A']['smo']
    assert fa['outcomes'] == {'completed': 2, 'diverged': 0, 'aborted': 0}
    assert fa['tracking_rmse'] is None          # 3-5 s flights end before the 10 s window
    tv = np.array([by['A', s]['control']['U1']['total_variation'] for s in (1, 2)])
    assert_close(fa['control_total_variation']['U1']['mean'], float(tv.mean()), 'TV mean')
    assert summary['outcomes'] == {'A': {'completed': 2, 'diverged': 0, 'aborted': 0},
                                   'B': {'completed': 1, 'diverged': 0, 'aborted': 0}}
    assert [(r['bag'], r['case'], r['seed'], r['outcome']) for r in summary['runs']] == [
        (str(paths[0]), 'A', 1, 'completed'), (str(paths[2]), 'A', 2, 'completed'),
        (str(paths[4]), 'B', 1, 'completed')]
    json.dumps(summary, allow_nan=False)
    table = format_summary_table(summary)
    assert '| state | ekf A | ekf B | smo A | smo B | measurement A | measurement B |' in table
    assert f"not scored: {junk}" in table

    # --window reaches every bag
    wscores, _ = score_bags([runs['A1'] / 'flight', runs['B1'] / 'flight'], (1.0, 2.5))
    for s in wscores:
        assert s['window'] == [1.0, 2.5]
        assert s['mse']['smo']['t_start'] == 1.0 and s['mse']['smo']['t_end'] == 2.5
        assert set(s['tracking_rmse']) == {'x', 'y', 'z', 'psi', 'window'}
    wsummary = summarise(wscores)
    assert wsummary['window'] == [1.0, 2.5]
    assert wsummary['flights']['A']['smo']['tracking_rmse']['x']['n'] == 1
