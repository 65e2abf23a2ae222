"""Paired statistics for comparing observers (docs/statistics.md): paired_stats against
hand-computed values and against scipy, Holm against a hand example, compare_scores on
synthetic scores (left-out flights, duplicates, other keys, tracking RMSE), and
`quad score BAG... --compare A,B` end to end on three short in-process bags."""
from __future__ import annotations

import csv
import io
import json
import math
import subprocess
import sys

import numpy as np
import pytest
from scipy import stats as sps

from quad_bringup.evaluate.paired import (compare_scores, compare_values, comparison_result,
                                          format_compare_csv, format_compare_table, holm,
                                          paired_stats)
from quad_bringup.evaluate.summary import STATES, TRACKING_KEYS

# Student t 0.975 quantiles: 2 degrees of freedom in closed form, (2p - 1) / sqrt(2p(1 - p));
# 3 from a table.
T_975 = {2: 0.95 / math.sqrt(2 * 0.975 * 0.025), 3: 3.18244630528}


# --------------------------------------------------------------------------------------
# paired_stats
# --------------------------------------------------------------------------------------

def test_paired_stats_linear_by_hand():
    s = paired_stats([3.0, 5.0, 4.0, 8.0], [1.0, 2.0, 3.0, 4.0], log=False)
    # d = [2, 3, 1, 4]: mean 2.5, sd sqrt(5/3), all positive -> exact p = 2 / 2^4
    sd = math.sqrt(5 / 3)
    half = T_975[3] * sd / 2
    assert s['n'] == 4 and s['log'] is False
    assert s['mean_diff'] == 2.5 and s['sd_diff'] == pytest.approx(sd, rel=1e-14)
    assert s['ci_low'] == pytest.approx(2.5 - half, rel=1e-11)
    assert s['ci_high'] == pytest.approx(2.5 + half, rel=1e-11)
    assert s['ratio'] is None and s['ratio_ci'] is None
    assert (s['wins_a'], s['wins_b'], s['ties']) == (0, 4, 0)
    assert s['p_wilcoxon'] == pytest.approx(0.125, rel=1e-12)


def test_paired_stats_log_by_hand():
    b = np.array([1.0, 2.0, 0.5])
    a = np.exp([-1.0, -2.0, -3.0]) * b            # d = log a - log b = [-1, -2, -3]
    s = paired_stats(list(a), list(b))
    half = T_975[2] * 1.0 / math.sqrt(3)
    assert s['log'] is True
    assert s['mean_diff'] == pytest.approx(-2.0, rel=1e-14)
    assert s['sd_diff'] == pytest.approx(1.0, rel=1e-14)
    assert s['ci_low'] == pytest.approx(-2.0 - half, rel=1e-12)
    assert s['ci_high'] == pytest.approx(-2.0 + half, rel=1e-12)
    assert s['ratio'] == pytest.approx(math.exp(-2.0), rel=1e-14)
    assert s['ratio_ci'] == pytest.approx([math.exp(-2.0 - half), math.exp(-2.0 + half)],
                                          rel=1e-12)
    assert (s['wins_a'], s['wins_b'], s['ties']) == (3, 0, 0)
    assert s['p_wilcoxon'] == pytest.approx(0.25, rel=1e-12)     # the floor for n = 3


def test_paired_stats_against_scipy():
    a = [0.012, 0.020, 0.0071, 0.030, 0.011, 0.0093, 0.016]
    b = [0.010, 0.025, 0.0050, 0.021, 0.009, 0.0094, 0.012]
    s = paired_stats(a, b)
    d = np.log(a) - np.log(b)
    ttest = sps.ttest_rel(np.log(a), np.log(b))
    interval = ttest.confidence_interval(0.95)
    assert s['mean_diff'] == pytest.approx(float(np.mean(d)), rel=1e-14)
    assert s['sd_diff'] == pytest.approx(float(np.std(d, ddof=1)), rel=1e-14)
    assert s['ci_low'] == pytest.approx(interval.low, rel=1e-12)
    assert s['ci_high'] == pytest.approx(interval.high, rel=1e-12)
    assert s['p_wilcoxon'] == sps.wilcoxon(d, zero_method='wilcox').pvalue
    assert (s['wins_a'], s['wins_b'], s['ties']) == (2, 5, 0)


def test_paired_stats_small_and_degenerate():
    one = paired_stats([1.0], [2.0])
    assert one['n'] == 1 and one['sd_diff'] is None
    assert one['ci_low'] is None and one['ci_high'] is None and one['ratio_ci'] is None
    assert one['p_wilcoxon'] is None and one['ratio'] == 0.5
    same = paired_stats([1.0, 2.0], [1.0, 2.0])
    assert same['ties'] == 2 and same['p_wilcoxon'] is None
    assert same['ci_low'] == same['ci_high'] == 0.0
    json.dumps(same, allow_nan=False)


@pytest.mark.parametrize('a, b, log, match', [
    ([1.0, 0.0], [1.0, 2.0], True, r'a\[1\] = 0\.0.*positive'),
    ([1.0, 2.0], [-1.0, 2.0], True, r'b\[0\].*positive'),
    ([1.0, math.nan], [1.0, 2.0], False, r'a\[1\].*finite'),
    ([1.0, math.inf], [1.0, 2.0], True, r'a\[1\]'),
    ([1.0, 2.0], [1.0], True, 'one length'),
    ([], [], True, 'no pairs'),
])
def test_paired_stats_refuses_what_it_cannot_take(a, b, log, match):
    with pytest.raises(ValueError, match=match):
        paired_stats(a, b, log=log)


def test_paired_stats_linear_takes_zero_and_negative():
    s = paired_stats([0.0, -1.0, 2.0], [1.0, 1.0, 1.0], log=False)    # d = -1, -2, 1
    assert s['mean_diff'] == pytest.approx(-2 / 3) and s['wins_a'] == 2


# --------------------------------------------------------------------------------------
# holm
# --------------------------------------------------------------------------------------

def test_holm_by_hand():
    assert holm([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06], rel=1e-12)
    # sorted 0.01, 0.02, 0.04, 0.5 times 4, 3, 2, 1 -> 0.04, 0.06, 0.08, 0.5
    assert holm([0.04, 0.01, 0.5, 0.02]) == pytest.approx([0.08, 0.04, 0.5, 0.06], rel=1e-12)


def test_holm_caps_at_one_stays_monotone_and_passes_none():
    assert holm([0.6, 0.7]) == [1.0, 1.0]
    assert holm([0.01, 0.011, 0.9]) == pytest.approx([0.03, 0.03, 0.9])   # not 0.022
    assert holm([None, 0.01, None, 0.04]) == pytest.approx([None, 0.02, None, 0.04])
    assert holm([]) == [] and holm([None]) == [None]
    with pytest.raises(ValueError):
        holm([0.5, 1.5])


# --------------------------------------------------------------------------------------
# compare_values, compare_scores
# --------------------------------------------------------------------------------------

def _row(scale, seed):
    return {st: scale * (1 + i) * (1 + 0.1 * seed) for i, st in enumerate(STATES)} | {'n': 100}


def _score(case, seed, scales: dict, feedback='ekf', tracking=None, bag=None):
    return {'case': case, 'seed': seed, 'feedback': feedback, 'outcome': 'completed',
            'bag': bag or f'{case}-{seed}-{feedback}',
            'mse': {name: _row(scale, seed * (j + 1)) for j, (name, scale) in
                    enumerate(scales.items())},
            'tracking_rmse': tracking or {}}


def test_compare_values_pairs_common_keys():
    r = compare_values({1: 1.0, 2: 2.0, 3: 4.0}, {2: 1.0, 3: 1.0, 4: 9.0})
    assert r['keys'] == [2, 3] and r['only_a'] == [1] and r['only_b'] == [4]
    assert r['mean_diff'] == pytest.approx((math.log(2) + math.log(4)) / 2)
    with pytest.raises(ValueError, match='no key in common'):
        compare_values({1: 1.0}, {2: 1.0})
    with pytest.raises(ValueError, match=r"a at \['A', 2\] is 0"):
        compare_values({('A', 2): 0.0}, {('A', 2): 1.0})


def test_compare_scores_rows_left_out_and_holm():
    scores = [_score('A', s, {'ekf': 1e-4, 'smo': 5e-3, 'mlnn': 4e-3}) for s in (1, 2, 3, 4)]
    scores.append(_score('A', 5, {'ekf': 1e-4, 'mlnn': 4e-3}))            # no smo
    scores += [_score('B', s, {'ekf': 1e-4, 'smo': 2e-2}) for s in (1, 2)]
    scores[1]['mse']['smo']['z'] = math.nan                               # not usable
    result = compare_scores(scores, [('ekf', 'smo'), ('mlnn', 'smo')])
    json.dumps(result, allow_nan=False)
    assert result['metric'] == 'mse' and result['log'] is True and result['alpha'] == 0.05
    rows = result['comparisons']
    # ekf,smo: A (seeds 1, 3, 4) and B (1, 2); mlnn,smo: A only (mlnn never flew B)
    assert [(r['a'], r['case']) for r in rows[::6]] == [('ekf', 'A'), ('ekf', 'B'),
                                                         ('mlnn', 'A')]
    assert [r['state'] for r in rows[:6]] == list(STATES)
    assert result['holm_m'] == len(rows) == 18
    ekf_a_x = rows[0]
    assert ekf_a_x['keys'] == [['A', 1], ['A', 3], ['A', 4]] and ekf_a_x['n'] == 3
    expected = paired_stats([scores[i]['mse']['ekf']['x'] for i in (0, 2, 3)],
                            [scores[i]['mse']['smo']['x'] for i in (0, 2, 3)])
    assert {k: ekf_a_x[k] for k in expected} == expected
    assert [r['p_holm'] for r in rows] == holm([r['p_wilcoxon'] for r in rows])
    assert all(r['significant'] == (r['p_holm'] <= 0.05) for r in rows)
    left = {(e['a'], e['b']): e for e in result['left_out']}
    assert left['ekf', 'smo']['count'] == 2                                 # seeds 2 and 5
    assert {(f['case'], f['seed']): f['missing'] for f in left['ekf', 'smo']['flights']} == {
        ('A', 2): ['smo'], ('A', 5): ['smo']}
    assert {(f['case'], f['seed']) for f in left['mlnn', 'smo']['flights']} == {
        ('A', 2), ('A', 5), ('B', 1), ('B', 2)}


def test_a_single_pair_gives_no_p_and_no_holm_share():
    scores = [_score('A', 1, {'ekf': 1e-4, 'smo': 5e-3}),
              _score('A', 2, {'ekf': 1e-4, 'smo': 5e-3}),
              _score('B', 1, {'ekf': 1e-4, 'smo': 5e-3})]
    result = compare_scores(scores, [('ekf', 'smo')])
    single = [r for r in result['comparisons'] if r['case'] == 'B']
    assert len(single) == 6 and all(r['n'] == 1 and r['p_wilcoxon'] is None
                                    and r['p_holm'] is None and not r['significant']
                                    for r in single)
    assert result['holm_m'] == 6


def test_duplicate_flights_are_refused_unless_keyed():
    scores = [_score('A', s, {'smo': 5e-3, 'smo_tuned': 2e-3}, bag=f'g{g}-{s}')
              for g in (1, 2) for s in (1, 2, 3)]
    with pytest.raises(ValueError, match=r'two flights of case A seed 1: g1-1 and g2-1'):
        compare_scores(scores, [('smo_tuned', 'smo')])
    result = compare_scores(scores, [('smo_tuned', 'smo')],
                            key=lambda sc: (sc['bag'][:2], sc['seed']))
    assert {r['n'] for r in result['comparisons']} == {6}
    assert result['paired_by'] == 'case, key'
    assert all(r['wins_a'] == 6 and r['ratio'] < 1 for r in result['comparisons'])


def test_tracking_rmse_pairs_flights_of_two_feedback_observers():
    def tracking(scale, seed):
        return {'x': scale * seed, 'y': 2 * scale, 'z': scale + seed, 'psi': 0.1 * scale,
                'window': [10.0, 20.0]}
    scores = [_score('A', s, {'ekf': 1e-4}, feedback='ekf', tracking=tracking(1.0, s))
              for s in (1, 2, 3)]
    scores += [_score('A', s, {'mlnn': 1e-3}, feedback='mlnn', tracking=tracking(1.5, s))
               for s in (1, 2, 3, 4)]
    scores.append(_score('A', 1, {'smo': 1e-3}, feedback='smo', tracking=tracking(9.0, 1)))
    result = compare_scores(scores, [('mlnn', 'ekf')], metric='tracking_rmse')
    rows = result['comparisons']
    assert [r['state'] for r in rows] == list(TRACKING_KEYS) and rows[0]['n'] == 3
    assert rows[0]['mean_diff'] == pytest.approx(math.log(1.5))
    assert result['left_out'][0]['count'] == 1                      # mlnn's seed 4 only
    with pytest.raises(ValueError, match='with mlnn feeding the controller'):
        compare_scores(scores + scores[3:4], [('mlnn', 'ekf')], metric='tracking_rmse')
    with pytest.raises(ValueError, match='metric'):
        compare_scores(scores, [('mlnn', 'ekf')], metric='rmse')


def test_rows_made_by_hand_are_one_holm_family():
    rows = []
    for case in 'AB':
        for quantity in ('x', 'psi'):
            a = {seed: 0.5 * seed for seed in (1, 2, 3, 4)}
            b = {seed: 1.0 * seed + (0.1 if quantity == 'psi' else 0) for seed in (1, 2, 3)}
            rows.append({'case': case, 'state': quantity, 'a': 'mlnn', 'b': 'ekf',
                         **compare_values(a, b)})
    result = comparison_result(rows, metric='tracking_rmse', log=True)
    assert result['holm_m'] == 4 and result['metric'] == 'tracking_rmse'
    assert [r['p_holm'] for r in result['comparisons']] == holm([0.25] * 4) == [1.0] * 4
    assert result['comparisons'][0]['only_a'] == [4]
    assert 'mean Δlog tracking RMSE [95 % CI]' in format_compare_table(result)
    json.dumps(result, allow_nan=False)


def test_formats():
    scores = [_score(c, s, {'ekf': 1e-4, 'smo': 5e-3}) for c in 'AB' for s in (1, 2, 3)]
    scores.append(_score('A', 4, {'ekf': 1e-4}))
    result = compare_scores(scores, [('ekf', 'smo')])
    table = format_compare_table(result)
    assert '### Case A' in table and '### Case B' in table
    assert '| state | A vs B | mean Δlog MSE [95 % CI] | ratio [95 % CI] | wins | p | p Holm |' \
        in table
    assert '| x | ekf vs smo |' in table and '3–0 of 3' in table
    assert 'left out of ekf vs smo: 1 flight(s)' in table and 'case A seed 4 (no smo)' in table
    rows = list(csv.DictReader(io.StringIO(format_compare_csv(result))))
    assert len(rows) == 12
    for row, expected in zip(rows, result['comparisons']):
        assert float(row['mean_diff']) == expected['mean_diff']
        assert float(row['p_holm']) == expected['p_holm']
        assert float(row['ratio_ci_low']) == expected['ratio_ci'][0]
        assert row['significant'] == 'false' and row['case'] == expected['case']


def test_paired_is_ros_free():
    code = ('import sys, quad_bringup.evaluate.paired; '
            'sys.exit(any(m.split(".")[0] == "rclpy" for m in sys.modules))')
    assert subprocess.run([sys.executable, '-c', code]).returncode == 0


# --------------------------------------------------------------------------------------
# quad score --compare, end to end
# --------------------------------------------------------------------------------------

@pytest.fixture(scope='module')
def runs(tmp_path_factory):
    from quad_bringup.config import resolve
    from quad_bringup.evaluate.sweep import fly_run
    root = tmp_path_factory.mktemp('paired')
    out = []
    for seed in (1, 2, 3):
        cfg = resolve(None, ['run.observers=[ekf,smo]', 'controller.feedback=ekf'], case='A',
                      seed=seed, duration_s=3)
        fly_run(cfg, root / f'run-{seed}', 'inprocess')
        out.append(root / f'run-{seed}')
    return out


def _quad(capsys, *argv):
    from quad_bringup.cli import main
    code = main(['score', *map(str, argv)])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_cli_compare_equals_paired_stats_of_the_score_files(runs, capsys):
    code, out, err = _quad(capsys, *(r / 'flight' for r in runs), '--compare', 'ekf,smo',
                           '--format', 'json')
    assert code == 0, err
    result = json.loads(out)
    files = [json.loads((r / 'score.json').read_text()) for r in runs]
    assert [f['seed'] for f in files] == [1, 2, 3]
    rows = result['comparisons']
    assert [(r['case'], r['state'], r['a'], r['b']) for r in rows] == [
        ('A', st, 'ekf', 'smo') for st in STATES]
    for row in rows:
        expected = paired_stats([f['mse']['ekf'][row['state']] for f in files],
                                [f['mse']['smo'][row['state']] for f in files])
        assert {k: row[k] for k in expected} == expected, row['state']
        assert row['keys'] == [['A', 1], ['A', 2], ['A', 3]]
    assert [r['p_holm'] for r in rows] == holm([r['p_wilcoxon'] for r in rows])
    assert result['left_out'] == [{'a': 'ekf', 'b': 'smo', 'count': 0, 'flights': []}]


def test_cli_compare_table_and_csv(runs, capsys):
    bags = [r / 'flight' for r in runs]
    code, out, _ = _quad(capsys, *bags, '--compare', 'ekf,smo', '--compare', 'smo,measurement')
    assert code == 0 and '| x | ekf vs smo |' in out and '| psi | smo vs measurement |' in out
    assert 'Holm over the 12 p-values' in out
    code, out, _ = _quad(capsys, *bags, '--compare', 'ekf,smo', '--format', 'csv')
    assert code == 0 and out.startswith('metric,log,case,state,a,b,n,') and out.count('\n') == 7


def test_cli_without_compare_is_unchanged(runs, capsys):
    code, out, _ = _quad(capsys, *(r / 'flight' for r in runs), '--format', 'json')
    assert code == 0 and json.loads(out)['kind'] == 'quadsitl score summary'


@pytest.mark.parametrize('argv, message', [
    (('--compare', 'ekf,mlnn'), "no scored bag has observer 'mlnn' (observers: ekf, "
                                'measurement, smo)'),
    (('--compare', 'ekf'), "--compare expects two observer names A,B, got 'ekf'"),
    (('--compare', 'ekf,smo,mlnn'), 'expects two observer names'),
    (('--compare', 'ekf,ekf'), 'compared with itself'),
])
def test_cli_compare_refuses_bad_names(runs, capsys, argv, message):
    code, out, err = _quad(capsys, *(r / 'flight' for r in runs), *argv)
    assert code == 2 and out == ''
    assert err.startswith('quad: configuration error: ') and message in err


def test_cli_compare_needs_two_paired_flights_and_distinct_seeds(runs, capsys):
    code, _, err = _quad(capsys, runs[0] / 'flight', '--compare', 'ekf,smo')
    assert code == 2 and 'at most 1 paired flight(s)' in err
    code, _, err = _quad(capsys, runs[0] / 'flight', runs[0] / 'flight', '--compare', 'ekf,smo')
    assert code == 2 and 'two flights of case A seed 1' in err
