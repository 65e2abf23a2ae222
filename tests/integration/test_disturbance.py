"""`quad study --tuned FILE... --wind-gains G,...` (evaluate/disturbance.py, issue 24): the
tuned study's open-loop flight at each gust gain, Table 4 per gain, the paper's ordering per
gain, and the gain at which our MSE meets the paper's."""
from __future__ import annotations

import json
import math

import pytest

from quad_bringup.cli import main
from quad_bringup.config import ConfigError
from quad_bringup.evaluate import disturbance as D
from quad_bringup.evaluate import tuned_study as TS
from quad_bringup.evaluate.study import PAPER_TABLE_4, flight_config, run_folder_name
from quad_bringup.evaluate.summary import STATES

SMO_TUNED = """# quad tune smo: a made-up overlay for the test
smo:
  ros__parameters:
    l1: [20.0, 20.0, 20.0, 4.0, 4.0, 4.0]
    k2: [0.2, 0.2, 0.2, 0.1, 0.1, 0.1]
"""

# --------------------------------------------------------------------------------------
# The implied gain, on made-up numbers
# --------------------------------------------------------------------------------------

#: Our mean MSE doubling from gain to gain, with a noise-only floor at gain 0.
CURVE = {0.0: 1e-3, 0.03: 2e-3, 0.1: 4e-3, 0.3: 8e-3, 1.0: 1.6e-2}


def test_a_bracketed_value_is_interpolated_in_log_mse_against_log_gain():
    paper = 4e-3 * math.sqrt(2.0)              # halfway between 0.1 and 0.3 in ln MSE
    result = D.implied_gain(CURVE, paper)
    assert result['status'] == D.BRACKETED and result['monotone']
    assert result['gain'] == pytest.approx(math.sqrt(0.1 * 0.3), rel=1e-12)
    assert result['crossings'] == [{'low': 0.1, 'high': 0.3, 'gain': result['gain']}]
    # a quarter of the way in ln MSE is a quarter of the way in ln gain
    quarter = D.implied_gain(CURVE, 8e-3 * 2.0 ** 0.25)
    assert quarter['gain'] == pytest.approx(math.exp(math.log(0.3) + 0.25 * math.log(1 / 0.3)))
    assert D.implied_gain(CURVE, 4e-3)['gain'] == pytest.approx(0.1)     # on a swept gain
    assert len(D.implied_gain(CURVE, 4e-3)['crossings']) == 1


def test_below_the_noise_only_floor():
    result = D.implied_gain(CURVE, 5e-4)
    assert result['status'] == D.BELOW_FLOOR and result['gain'] is None
    assert result['text'] == '< floor' and result['crossings'] == []


def test_above_the_strongest_gust_swept():
    result = D.implied_gain(CURVE, 0.1)
    assert result['status'] == D.ABOVE_LARGEST and result['gain'] is None
    assert result['text'] == '> 1'


def test_between_gain_zero_and_the_smallest_positive_gain():
    result = D.implied_gain(CURVE, 1.5e-3)
    assert result['status'] == D.BETWEEN_ZERO and result['gain'] is None
    assert result['text'] == '0–0.03'
    assert result['crossings'] == [{'low': 0.0, 'high': 0.03, 'gain': None}]


def test_a_curve_that_is_not_monotone_reports_every_crossing():
    curve = {0.0: 1e-3, 0.1: 4e-3, 0.3: 2e-3, 1.0: 8e-3}
    result = D.implied_gain(curve, 3e-3)
    assert not result['monotone'] and result['status'] == D.BRACKETED
    assert [c['low'] for c in result['crossings']] == [0.0, 0.1, 0.3]
    assert result['gain'] == pytest.approx(
        math.exp(math.log(0.1) + math.log(3 / 4) / math.log(2 / 4) * math.log(3)))
    assert 'also' in result['text']


def test_without_gain_zero_below_is_below_the_weakest_gust():
    result = D.implied_gain({0.1: 4e-3, 1.0: 8e-3}, 1e-3)
    assert result['status'] == D.BELOW_WEAKEST and result['text'] == '< 0.1'


@pytest.mark.parametrize('curve, paper', [({}, 1e-3), ({0.1: 0.0}, 1e-3),
                                          ({-0.1: 1e-3}, 1e-3), ({0.1: 1e-3}, float('nan'))])
def test_the_implied_gain_refuses_what_it_cannot_interpolate(curve, paper):
    with pytest.raises(ValueError):
        D.implied_gain(curve, paper)


def test_implied_gains_and_the_ordering_read_the_summaries_per_gain():
    tuned = {'smo': {'class': 'x', 'cases': {}}, 'mlnn': {'class': 'y', 'cases': {}}}
    means = {1.0: {'mlnn_tuned': 1e-3, 'shlnn': 2e-3, 'smo_tuned': 3e-3},
             0.0: {'mlnn_tuned': 5e-3, 'shlnn': 2e-3, 'smo_tuned': 1e-3}}
    summaries = {D.group_name(g): {'mse': {'A': {n: {s: {'mean': m} for s in STATES}
                                                 for n, m in row.items()}}}
                 for g, row in means.items()}
    rows = D.ordering(summaries, {}, [1.0, 0.0], tuned, 'A')
    assert [r['in_means'] for r in rows] == [True] * 6 + [False] * 6
    assert rows[-1]['order'] == ['smo_tuned', 'shlnn', 'mlnn_tuned']
    assert not any(r['significant'] for r in rows)
    implied = D.implied_gains(summaries, [1.0, 0.0], tuned, 'A')
    assert {r['observer'] for r in implied} == {'mlnn_tuned', 'shlnn', 'smo_tuned'}
    [row] = [r for r in implied if r['observer'] == 'smo_tuned' and r['state'] == 'x']
    assert row['paper'] == PAPER_TABLE_4['smo']['A'][0] and row['status'] == D.ABOVE_LARGEST


# --------------------------------------------------------------------------------------
# Gains and jobs
# --------------------------------------------------------------------------------------

def test_gains_parse_in_order_and_name_distinct_groups_and_folders():
    assert D.parse_gains('1, 0.3,0.1,0.03,0') == [1.0, 0.3, 0.1, 0.03, 0.0]
    assert [D.gain_text(g) for g in (1.0, 0.3, 0.0, 1e-5)] == ['1', '0.3', '0', '0.00001']
    folders = {run_folder_name(dict(group=D.group_name(g), case='A', seed=101))
               for g in D.DEFAULT_GAINS}
    assert len(folders) == len(D.DEFAULT_GAINS)


@pytest.mark.parametrize('text, words', [
    ('', 'no gains'), (' ', 'no gains'), ('0.3,,0', 'empty item'), ('0.3,', 'empty item'),
    ('a', 'not a number'), ('-1', 'finite number >= 0'), ('nan', 'finite number >= 0'),
    ('inf', 'finite number >= 0'), ('0.3,0.30', 'given twice')])
def test_bad_gains_are_refused(text, words):
    with pytest.raises(ConfigError, match=words):
        D.parse_gains(text)


def test_each_job_is_the_tuned_open_loop_flight_with_the_gain_set(tmp_path):
    path = tmp_path / 'smo.yaml'
    path.write_text(SMO_TUNED)
    tuned = TS.load_tuned([path])
    planned = D.jobs(tuned, [0.3, 0.0], [101, 102], 5.0, 'AB')
    assert len(planned) == 2 * 2 * 2
    assert {j['wind_gain'] for j in planned} == {0.3, 0.0}
    assert len({run_folder_name(j) for j in planned}) == len(planned)
    job = planned[-1]
    assert job['sets'][-1] == 'plant.wind.gain=0' and job['group'] == D.group_name(0.0)
    assert set(job['instances']) == {'smo_tuned'}
    cfg = flight_config(job)
    assert cfg['plant']['wind']['gain'] == 0 and cfg['controller']['feedback'] == 'ekf'
    assert cfg['run']['observers'] == ['mlnn', 'shlnn', 'ekf', 'smo', 'smo_tuned']
    assert cfg['smo_tuned']['l1'] == [20.0, 20.0, 20.0, 4.0, 4.0, 4.0]


# --------------------------------------------------------------------------------------
# The command line
# --------------------------------------------------------------------------------------

@pytest.mark.parametrize('value', ['', 'a,0', '0.3,,0', '-1', 'nan'])
def test_a_bad_wind_gains_value_is_a_configuration_error(tmp_path, capsys, value):
    path = tmp_path / 'smo.yaml'
    path.write_text(SMO_TUNED)
    out = tmp_path / 'o'
    assert main(['study', '--tuned', str(path), f'--wind-gains={value}', '--out', str(out)]) == 2
    err = capsys.readouterr().err
    assert 'quad: configuration error: --wind-gains' in err
    assert not out.exists()                               # refused before any flight


def test_wind_gains_need_tuned(tmp_path, capsys):
    assert main(['study', '--wind-gains', '0.3,0', '--out', str(tmp_path / 'o')]) == 2
    assert '--wind-gains needs --tuned' in capsys.readouterr().err


@pytest.fixture(scope='module')
def sweep(tmp_path_factory):
    folder = tmp_path_factory.mktemp('disturbance')
    overlay = folder / 'smo.yaml'
    overlay.write_text(SMO_TUNED)
    out = folder / 'out'
    code = main(['study', '--tuned', str(overlay), '--wind-gains', '0.3,0', '--seeds', '101',
                 '--duration', '5', '--out', str(out), '--workers', '2', '--quiet'])
    return code, out, json.loads((out / 'disturbance.json').read_text())


def test_a_tiny_sweep_flies_each_gain_as_a_group_of_its_own(sweep):
    code, out, doc = sweep
    assert code == 0 and doc['failures'] == [] and doc['flight_count'] == 2 * 3
    assert doc['gains'] == [0.3, 0.0] and doc['seeds'] == [101]
    groups = {f['job']['group'] for f in doc['flights']}
    assert groups == {D.group_name(0.3), D.group_name(0.0)} == set(doc['summary'])
    for flight in doc['flights']:
        assert f"plant.wind.gain={D.gain_text(flight['job']['wind_gain'])}" in flight['job']['sets']
        assert (out / 'flights' / flight['bag'] / 'score.json').is_file()
        assert {'mlnn', 'shlnn', 'ekf', 'smo', 'smo_tuned'} <= set(flight['mse'])
        for row in flight['mse'].values():
            assert all(math.isfinite(row[s]) and row[s] > 0 for s in STATES)
    for group, summary in doc['summary'].items():
        assert summary['cases'] == ['A', 'B', 'C'] and summary['scored'] == 3
    assert set(doc['comparisons']) == {'0.3', '0'}


def test_the_two_gains_fly_different_flights_on_the_same_draws(sweep):
    _, _, doc = sweep
    by = {(f['job']['wind_gain'], f['case']): f for f in doc['flights']}
    for case in 'ABC':
        gusty, calm = by[(0.3, case)], by[(0.0, case)]
        assert gusty['control'] != calm['control']
        assert all(gusty['mse'][n] != calm['mse'][n] for n in ('ekf', 'mlnn', 'smo_tuned'))
        for state in STATES:             # the same noise draws (up to the last bit of truth)
            assert gusty['mse']['measurement'][state] == pytest.approx(
                calm['mse']['measurement'][state], rel=1e-9)


def test_the_report_has_table_4_per_gain_the_ordering_and_the_implied_gains(sweep):
    _, out, doc = sweep
    text = (out / 'disturbance.md').read_text()
    assert doc['command'] in text and 'ros2_ws/run quad study --tuned' in doc['command']
    for heading in ('### Wind gain 0.3 1/s', '### Wind gain 0 1/s', '#### Case A: mean MSE',
                    "## The paper's ordering", '## The gain the paper\'s numbers imply',
                    'Wind gain 0.3 1/s: between observers at their tuned settings'):
        assert heading in text
    assert '| *paper mlnn* |' in text and 'made-up overlay for the test' in text
    assert (out / 'disturbance.png').stat().st_size > 10_000
    implied = {(r['observer'], r['case'], r['state']) for r in doc['implied_gains']}
    assert implied == {(n, c, s) for n in ('mlnn', 'shlnn', 'smo_tuned', 'smo') for c in 'ABC'
                       for s in STATES}
    assert all(r['status'] in (D.BRACKETED, D.BELOW_FLOOR, D.ABOVE_LARGEST, D.BETWEEN_ZERO)
               for r in doc['implied_gains'])
    assert doc['wall_s'] > 0 and doc['throughput']['sim_s'] == pytest.approx(6 * 5.0)
