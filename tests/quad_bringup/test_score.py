"""quad_bringup.evaluate.summary (and score's errors and angle wrap) without a flight: many
scores summarised (mean, sd ddof=1, min, max, n over seeds) and checked against numpy, the
table, CSV and JSON layouts. One bag against an independent computation, and real bags
summarised: tests/graph/test_score_graph.py.
"""
from __future__ import annotations

import csv
import io
import json
import math
import re

import numpy as np
import pytest
from evalutil import assert_close

from quad_bringup.evaluate.flightdata import ScoreError
from quad_bringup.evaluate.score import score_bag
from quad_bringup.evaluate.summary import (
    CONTROL_NAMES,
    STATES,
    TRACKING_KEYS,
    format_summary_csv,
    format_summary_table,
    stats,
    summarise,
)


# -------------------------------------------------------------- summaries, synthetic scores

def synthetic_scores(seed=0) -> list[dict]:
    rng = np.random.default_rng(seed)
    scores = []
    plan = [('A', s) for s in (1, 2, 3, 4)] + [('B', s) for s in (1, 2, 3)] + [('C', 7)]
    for i, (case, s) in enumerate(plan):
        observers = ['mlnn', 'smo'] + (['ekf'] if case != 'C' else [])
        mse = {}
        for name in observers + ['measurement']:
            row = {st: float(rng.lognormal(-6, 1)) for st in STATES}
            row.update(n=1000, t_start=0.0, t_end=4.995)
            mse[name] = row
        scores.append({
            'schema': 1, 'case': case, 'seed': s, 'duration_s': 5.0, 'steps': 1000,
            'feedback': 'smo', 'mse': mse,
            'tracking_rmse': {k: float(rng.uniform(0.01, 1)) for k in TRACKING_KEYS}
            | {'window': [10.0, 100.0]},
            'control': {u: {'total_variation': float(rng.uniform(1, 100)), 'rms': 1.0}
                        for u in CONTROL_NAMES},
            'events': [], 'outcome': 'diverged' if i == 2 else 'completed'})
    return scores


def test_summarise_arithmetic_against_numpy():
    scores = synthetic_scores()
    summary = summarise(scores)
    assert summary['cases'] == ['A', 'B', 'C']
    assert summary['observers'] == ['ekf', 'mlnn', 'smo', 'measurement']
    assert 'ekf' not in summary['mse']['C']
    checked = 0
    for case in ('A', 'B', 'C'):
        group = [s for s in scores if s['case'] == case]
        for name in summary['observers']:
            rows = [s['mse'][name] for s in group if name in s['mse']]
            if not rows:
                continue
            entry = summary['mse'][case][name]
            assert entry['seeds'] == sorted(s['seed'] for s in group if name in s['mse'])
            for state in STATES:
                v = np.array([r[state] for r in rows])
                st = entry[state]
                assert st['n'] == len(v)
                assert_close(st['mean'], float(v.mean()), f'{case} {name} {state} mean')
                assert st['min'] == v.min() and st['max'] == v.max()
                if len(v) > 1:
                    assert_close(st['sd'], float(v.std(ddof=1)), f'{case} {name} {state} sd')
                else:
                    assert st['sd'] is None
                checked += 1
        f = summary['flights'][case]['smo']
        for k in TRACKING_KEYS:
            v = np.array([s['tracking_rmse'][k] for s in group])
            assert_close(f['tracking_rmse'][k]['mean'], float(v.mean()), f'{case} tr {k}')
            if len(v) > 1:
                assert_close(f['tracking_rmse'][k]['sd'], float(v.std(ddof=1)), f'tr sd {k}')
        for u in CONTROL_NAMES:
            v = np.array([s['control'][u]['total_variation'] for s in group])
            assert_close(f['control_total_variation'][u]['mean'], float(v.mean()), f'TV {u}')
            assert f['control_total_variation'][u]['max'] == v.max()
    assert checked == (4 + 4 + 3) * 6       # A, B: 4 rows (3 observers + measurement); C: 3
    assert summary['outcomes']['A'] == {'completed': 3, 'diverged': 1, 'aborted': 0}
    assert summary['flights']['C']['smo']['n'] == 1
    assert summary['duplicate_seeds'] == []
    dup = summarise(scores + [scores[0]])
    assert dup['duplicate_seeds'] == [{'case': 'A', 'seed': 1, 'bags': 2}]
    assert dup['mse']['A']['smo']['seeds'] == [1, 1, 2, 3, 4]


def test_stats_edge_cases():
    assert stats([2.5]) == {'mean': 2.5, 'sd': None, 'min': 2.5, 'max': 2.5, 'n': 1}
    st = stats([1.0, 2.0, 4.0])
    assert st['sd'] == pytest.approx(float(np.std([1, 2, 4], ddof=1)), rel=1e-15)
    with pytest.raises(ValueError):
        stats([])


def test_summary_without_case_and_with_partial_scores():
    scores = synthetic_scores()[:2]
    scores[1] = dict(scores[1], case=None, seed=None, tracking_rmse={}, control={},
                     problems=['no quad_run metadata: case, seed and duration unknown'])
    summary = summarise(scores)
    assert summary['cases'] == ['A', '?']
    assert summary['mse']['?']['smo']['seeds'] == [None]
    assert summary['flights']['?']['smo']['tracking_rmse'] is None
    assert summary['warnings'][0]['problem'].startswith('no quad_run metadata')
    header = _md_rows(format_summary_table(summary))[0]
    assert header[header.index('smo A') + 1] == 'smo ?'
    assert header[-2:] == ['measurement A', 'measurement ?']
    json.dumps(summary, allow_nan=False)


def _md_rows(table: str) -> list[list[str]]:
    rows = []
    for line in table.splitlines():
        if line.startswith('| state |') or (rows and line.startswith('|') and
                                             not line.startswith('| case |')):
            if set(line) <= set('|-'):
                continue
            rows.append([c.strip() for c in line.strip('|').split('|')])
        elif rows:
            break
    return rows


def test_summary_table_layout():
    scores = synthetic_scores()
    summary = summarise(scores)
    table = format_summary_table(summary)
    rows = _md_rows(table)
    header, body = rows[0], rows[1:]
    observers, cases = summary['observers'], summary['cases']
    assert header == ['state'] + [f'{o} {c}' for o in observers for c in cases]
    assert [r[0] for r in body] == ['x (m^2)', 'y (m^2)', 'z (m^2)', 'phi (rad^2)',
                                    'theta (rad^2)', 'psi (rad^2)', 'n (seeds)']
    cell = re.compile(r'^(\S+) ± (\S+)$')
    for r, state in zip(body, STATES):
        assert len(r) == len(header)
        for (o, c), text in zip([(o, c) for o in observers for c in cases], r[1:]):
            entry = summary['mse'].get(c, {}).get(o)
            if entry is None:
                assert text == '–', (o, c)
                continue
            st = entry[state]
            if st['sd'] is None:
                assert text == f"{st['mean']:.3e}", (o, c, state)
            else:
                m = cell.match(text)
                assert m, text
                assert m.group(1) == f"{st['mean']:.3e}" and m.group(2) == f"{st['sd']:.3e}"
    n_row = body[-1]
    assert n_row[1 + observers.index('smo') * len(cases)] == '4 (1, 2, 3, 4)'
    assert n_row[1 + observers.index('ekf') * len(cases) + cases.index('C')] == '0'
    # the per-flight table: outcomes counted
    assert re.search(r'\| A \| smo \| 4 \(1, 2, 3, 4\) \| completed 3, diverged 1 \|', table)


def test_summary_csv_layout():
    summary = summarise(synthetic_scores())
    text = format_summary_csv(summary)
    rows = list(csv.DictReader(io.StringIO(text)))
    assert text.splitlines()[0] == 'kind,case,observer,quantity,mean,sd,min,max,n,seeds'
    mse_rows = [r for r in rows if r['kind'] == 'mse']
    assert len(mse_rows) == (4 + 4 + 3) * 6
    for r in mse_rows:
        st = summary['mse'][r['case']][r['observer']][r['quantity']]
        assert float(r['mean']) == st['mean'] and float(r['min']) == st['min']
        assert float(r['max']) == st['max'] and int(r['n']) == st['n']
        assert (r['sd'] == '') == (st['sd'] is None)
        if st['sd'] is not None:
            assert float(r['sd']) == st['sd']
        assert r['seeds'].split() == [str(s) for s in
                                      summary['mse'][r['case']][r['observer']]['seeds']]
    kinds = {r['kind'] for r in rows}
    assert kinds == {'mse', 'tracking_rmse', 'control_total_variation', 'outcome'}
    assert len([r for r in rows if r['kind'] == 'tracking_rmse']) == 3 * 4
    outcome = {(r['case'], r['quantity']): int(r['n']) for r in rows if r['kind'] == 'outcome'}
    assert outcome['A', 'diverged'] == 1 and outcome['A', 'completed'] == 3


def test_summary_json_round_trip():
    summary = summarise(synthetic_scores())
    again = json.loads(json.dumps(summary, allow_nan=False))
    assert again == summary and again['schema'] == 1


def test_score_error_is_the_only_failure(tmp_path):
    (tmp_path / 'x.mcap').write_bytes(b'')
    with pytest.raises(ScoreError, match='empty file'):
        score_bag(tmp_path / 'x.mcap')


def test_angle_errors_are_wrapped():
    from quad_bringup.evaluate.score import mse_row
    from quad_plant.dynamics import MEASURED_INDICES
    truth, est = np.zeros(12), np.zeros(12)
    truth[list(MEASURED_INDICES)] = [1.0, 2.0, 3.0, 0.1, -0.2, math.pi - 0.01]
    est[list(MEASURED_INDICES)] = [1.5, 2.0, 3.0, 0.1, -0.2, -math.pi + 0.02]
    row = mse_row({0: truth, 5_000_000: truth}, {5_000_000: est, 10_000_000: est},
                  MEASURED_INDICES)
    assert row['n'] == 1 and row['t_start'] == row['t_end'] == 0.005
    assert row['x'] == 0.25 and row['y'] == row['phi'] == 0.0
    assert row['psi'] == pytest.approx(0.03 ** 2, rel=1e-9)    # not (2 pi - 0.03)^2
