"""`quad study --ablation` (evaluate/ablation.py, issue 24): every MLNN variant, the SHLNN,
the SMO and the EKF on the same in-process flights at equal poles, paired statistics, and
the analytic noise floor beside the measured MSE. A tiny run (cases A and B, 2 seeds, 5 s,
one worker) through the command line."""
from __future__ import annotations

import contextlib
import io
import json
import math

import pytest

from quad_bringup.cli import main
from quad_bringup.evaluate import ablation as AB
from quad_bringup.evaluate.study import flight_config
from quad_bringup.evaluate.summary import STATES
from quad_observers.noise_floor import luenberger_floor, observer_floors


@pytest.fixture(scope='module')
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp('ablation') / 'out'
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        code = main(['study', '--ablation', '--cases', 'A,B', '--seeds', '101,102',
                     '--duration', '5', '--workers', '1', '--quiet', '--out', str(out)])
    doc = json.loads((out / 'ablation.json').read_text())
    return code, out, doc, printed.getvalue()


def test_every_variant_flies_on_the_same_flights(run):
    code, out, doc, _ = run
    assert code == 0 and doc['failures'] == [] and doc['flight_count'] == 4
    assert doc['cases'] == ['A', 'B'] and doc['seeds'] == [101, 102] and doc['duration_s'] == 5
    assert sorted((f['case'], f['seed']) for f in doc['flights']) == [
        ('A', 101), ('A', 102), ('B', 101), ('B', 102)]
    for flight in doc['flights']:
        assert flight['feedback'] == 'ekf' and flight['outcome'] == 'completed'
        assert set(AB.VARIANTS) <= set(flight['mse'])
        for name in AB.VARIANTS:
            assert all(math.isfinite(flight['mse'][name][s]) and flight['mse'][name][s] > 0
                       for s in STATES), name
        # the network and its adaptation change the estimate
        for other in ('luenberger', 'mlnn_frozen'):
            assert flight['mse'][other]['x'] != flight['mse']['mlnn']['x']


def test_the_variants_are_configured_at_equal_poles():
    [job] = AB.jobs([101], 5.0, 'A')
    cfg = flight_config(job)
    poles = cfg['mlnn']['observer_poles']
    assert job['poles'] == poles == [5.0, 5.0, 5.0, 3.0, 3.0, 3.0]
    assert cfg['run']['observers'] == list(AB.BASE_OBSERVERS) + list(AB.INSTANCES)
    assert cfg['controller']['feedback'] == 'ekf'
    for name in list(AB.INSTANCES) + ['shlnn']:
        assert cfg[name]['observer_poles'] == poles, name
    assert cfg['smo']['l1'] == [2 * w for w in poles]
    assert cfg['smo']['l2'] == [w * w for w in poles]
    assert cfg['luenberger']['weights'] == 'zero' and cfg['luenberger']['adapt'] is False
    assert cfg['luenberger_free']['model_prior'] == 'none'
    assert cfg['mlnn_zero']['adapt'] is True and cfg['mlnn_untrained']['weights'] == 'none'
    assert cfg['mlnn_frozen']['weights'] == 'shipped' and cfg['mlnn_frozen']['adapt'] is False


def test_the_comparisons_have_the_pairs_in_one_holm_family(run):
    _, _, doc, _ = run
    rows = doc['comparisons']['comparisons']
    assert {(r['a'], r['b']) for r in rows} == set(AB.PAIRS)
    assert {(r['a'], r['b'], r['case'], r['state']) for r in rows} == {
        (a, b, c, s) for a, b in AB.PAIRS for c in 'AB' for s in STATES}
    assert doc['comparisons']['holm_m'] == len(rows) == len(AB.PAIRS) * 2 * len(STATES)
    by_seed = {(f['case'], f['seed']): f for f in doc['flights']}
    row = next(r for r in rows if (r['a'], r['b'], r['case'], r['state'])
               == ('mlnn', 'luenberger', 'A', 'x'))
    expected = math.exp(sum(math.log(by_seed[('A', s)]['mse']['mlnn']['x'])
                            - math.log(by_seed[('A', s)]['mse']['luenberger']['x'])
                            for s in (101, 102)) / 2)
    assert row['ratio'] == pytest.approx(expected, rel=1e-12) and row['n'] == 2


def test_the_floors_are_noise_floors(run):
    _, _, doc, _ = run
    for case in 'AB':
        [job] = AB.jobs([101], 5.0, case)
        cfg = flight_config(job)
        for name in AB.VARIANTS:
            expected = observer_floors(cfg, name)
            assert doc['floors'][case].get(name) == expected, (case, name)
    assert 'ekf' not in doc['floors']['A']
    assert doc['floors']['A']['luenberger']['x'] == pytest.approx(
        luenberger_floor(5.0, 0.005, 20) * 0.01, rel=1e-12)
    for row in doc['floor_table']:
        for case, entry in row['cases'].items():
            assert entry['floor'] == doc['floors'][case][row['observer']][row['state']]
            mean = doc['summary']['mse'][case][row['observer']][row['state']]['mean']
            assert entry['mse'] == mean and entry['ratio'] == pytest.approx(mean / entry['floor'])


def test_the_markdown_and_the_figure(run):
    _, out, doc, printed = run
    text = (out / 'ablation.md').read_text()
    assert text in printed
    for heading in ('## MLNN ablation at equal poles', '### Case A: MSE',
                    '### Paired comparisons', '### Noise floor'):
        assert heading in text
    for (a, b), label in AB.PAIRS.items():
        assert f'| {a} vs {b} | {label} |' in text
    png = (out / 'noise-floor.png').read_bytes()
    assert png.startswith(b'\x89PNG') and len(png) > 10_000


@pytest.mark.parametrize('argv, words', [
    (['--set', 'mlnn.observer_poles=[1,2]'], 'mlnn.observer_poles must be 6 numbers'),
    # the shipped weights were trained at the default poles: refused at others
    (['--set', 'mlnn.observer_poles=[4,4,4,3,3,3]'], 'was trained at observer_poles'),
    (['--cases', 'A,D'], '--cases expects'),
    (['--tuned', 'x.yaml'], '--ablation takes no --tuned'),
])
def test_a_wrong_configuration_is_a_configuration_error(tmp_path, capsys, argv, words):
    out = tmp_path / 'o'
    assert main(['study', '--ablation', '--out', str(out)] + argv) == 2
    err = capsys.readouterr().err
    assert 'quad: configuration error' in err and words in err and 'Traceback' not in err
    assert not out.exists()


def test_ablation_options_need_ablation(tmp_path, capsys):
    assert main(['study', '--cases', 'A', '--out', str(tmp_path / 'o')]) == 2
    assert '--cases and --set are options of --ablation' in capsys.readouterr().err
