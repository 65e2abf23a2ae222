"""`quad tune` (docs/tuning.md): the search is deterministic whatever the worker count, flies
tuning seeds only, and writes an overlay `quad fly --config` accepts."""
import json
import math
import re
import sys
from pathlib import Path

import pytest
import yaml

from quad_bringup.cli import main
from quad_bringup.config import ConfigError, RUN_SEEDS, TUNING_SEEDS, resolve
from quad_bringup.evaluate.tune import (DIVERGED_RMSE_M, FAILED_LOG_MSE_SUM, FEEDBACK_TWIN,
                                        TuneSetup, flight_value)

ROOT = Path(__file__).resolve().parents[2]
#: The issue's command, on one tuning seed to keep the test short.
TUNE = ['tune', 'smo', '--trials', '12', '--seed', '3', '--duration', '10', '--cases', 'A',
        '--tuning-seeds', '2000001', '--quiet']


@pytest.fixture(scope='module')
def tuned(tmp_path_factory):
    out = tmp_path_factory.mktemp('tune')
    runs = {}
    for workers in (1, 2):
        overlay = out / f'w{workers}' / 'smo.yaml'
        assert main(TUNE + ['--workers', str(workers), '--out', str(overlay)]) == 0
        runs[workers] = overlay
    return runs


def test_one_and_two_workers_give_the_same_overlay(tuned):
    one, two = (tuned[w].read_text() for w in (1, 2))
    assert one == two
    records = [json.loads(tuned[w].with_suffix('.tune.json').read_text()) for w in (1, 2)]
    assert [h['value'] for h in records[0]['history']] == [h['value'] for h in records[1]['history']]
    assert [h['params'] for h in records[0]['history']] == [h['params'] for h in records[1]['history']]


def test_the_search_flies_tuning_seeds_only_and_starts_from_the_configured_setting(tuned):
    record = json.loads(tuned[1].with_suffix('.tune.json').read_text())
    seeds = {f['seed'] for h in record['history'] for f in h['flights']}
    assert seeds == {2000001} and all(s in TUNING_SEEDS for s in seeds)
    assert not seeds & set(range(101, 121)) and not any(s in RUN_SEEDS for s in seeds)
    assert len(record['history']) == 12 and record['flights_per_trial'] == 1
    assert record['history'][0]['params'] == record['default']['params']
    assert record['best']['value'] <= record['default']['value']
    assert record['best_by_trials'] == sorted(record['best_by_trials'], reverse=True)
    assert record['best_by_trials'][-1] == record['best']['value']
    # l1, l2, k1, k2 in the four channel groups x-y, z, phi-theta, psi
    assert [d['name'] for d in record['dimensions'][:4]] == \
        ['l1[xy]', 'l1[z]', 'l1[phi_theta]', 'l1[psi]'] and len(record['dimensions']) == 16
    rows = tuned[1].with_suffix('.trials.csv').read_text().splitlines()
    assert len(rows) == 13 and rows[0].startswith('trial,value,best_so_far,l1[xy],l1[z]')
    assert tuned[1].with_suffix('.history.png').stat().st_size > 1000


def test_the_overlay_is_a_configuration_quad_fly_accepts(tuned):
    record = json.loads(tuned[1].with_suffix('.tune.json').read_text())
    cfg = resolve(str(tuned[1]))
    for key, value in record['best']['overlay'].items():
        assert cfg['smo'][key] == value
    doc = yaml.safe_load(tuned[1].read_text())
    assert list(doc) == ['smo'] and list(doc['smo']) == ['ros__parameters']


def test_the_ekf_is_tuned_on_flights_a_separate_ekf_flies():
    setup = TuneSetup('ekf', ['A', 'B'], [2000001, 2000002], 2.0)
    assert setup.feedback == FEEDBACK_TWIN and len(setup.flights) == 4
    cfg = setup.trial_config(setup.flights[0], {d.name: d.high for d in setup.dimensions})
    assert cfg['run']['observers'] == ['ekf', FEEDBACK_TWIN]
    assert cfg['controller']['feedback'] == FEEDBACK_TWIN
    assert cfg[FEEDBACK_TWIN]['process_noise_accel'] == resolve()['ekf']['process_noise_accel']
    assert cfg['ekf']['process_noise_accel'] == [100.0] * 6
    assert {c['run']['seed'] for c in setup.flights} == {2000001, 2000002}
    closed = TuneSetup('smo', ['A'], [2000001], 2.0, closed_loop=True)
    assert closed.feedback == 'smo' and closed.flights[0]['run']['observers'] == ['smo']


def test_objective_values_of_one_flight():
    states = {s: math.exp(-i) for i, s in enumerate(['x', 'y', 'z', 'phi', 'theta', 'psi'])}
    score = {'outcome': 'completed', 'mse': {'smo': states},
             'tracking_rmse': {'x': 3.0, 'y': 0.0, 'z': 4.0, 'psi': 9.0}}
    assert flight_value(score, 'smo', False) == pytest.approx(-15.0)
    assert flight_value(score, 'smo', True) == pytest.approx(5.0)
    assert flight_value(dict(score, outcome='diverged'), 'smo', True) == DIVERGED_RMSE_M
    assert flight_value(dict(score, mse={}), 'smo', False) == FAILED_LOG_MSE_SUM
    bad = dict(score, mse={'smo': dict(states, z=float('nan'))})
    assert flight_value(bad, 'smo', False) == FAILED_LOG_MSE_SUM


@pytest.mark.parametrize('argv, words', [
    (['tune', 'nope'], "unknown observer 'nope'"),
    (['tune', 'smo', '--tuning-seeds', '5'], r'--tuning-seeds must be an integer in \[2,000,000'),
    (['tune', 'smo', '--tuning-seeds', '1000001'], 'reserved: training data'),
    (['tune', 'smo', '--trials', '0', '--tuning-seeds', '2000001', '--cases', 'A',
      '--duration', '1'], '--trials must be a positive integer'),
])
def test_bad_requests_are_refused_with_the_reason(argv, words, capsys):
    assert main(argv) == 2
    assert re.search(words, capsys.readouterr().err)


def test_a_user_class_declares_its_space_like_the_readme_example(tmp_path, monkeypatch):
    """The README's example observer, written out, is tuned by name like a built-in one."""
    text = (ROOT / 'README.md').read_text()
    section = text[text.index('### Your own observer'):]
    code = re.search(r'```python\n(.*?)```', section, re.S).group(1)
    (tmp_path / 'my_observer.py').write_text(code)
    monkeypatch.syspath_prepend(str(tmp_path))
    sets = ['run.observer_classes.lowpass=my_observer:LowPass', 'lowpass.tau_s=0.3']
    setup = TuneSetup('lowpass', ['A'], [2000001], 2.0, sets=sets)
    assert [d.name for d in setup.dimensions] == ['tau_s']
    assert setup.flights[0]['run']['observers'] == ['lowpass', 'ekf']
    # its overlay names the class, so `quad fly --config` can start it
    from quad_bringup.evaluate.tune import overlay_text
    record = {'observer': 'lowpass', 'class': 'my_observer:LowPass', 'trials': 1,
              'best': {'trial': 0, 'value': -1.0, 'overlay': {'tau_s': 0.05}}, 'default': None,
              'objective': setup.objective_text(), 'cases': ['A'], 'tuning_seeds': [2000001],
              'duration_s': 2.0, 'sampler': 'TPE', 'batch': 4}
    overlay = tmp_path / 'lowpass.yaml'
    overlay.write_text(overlay_text(record))
    cfg = resolve(str(overlay), ['run.observers=[lowpass,ekf]', 'controller.feedback=ekf'])
    assert cfg['lowpass']['tau_s'] == 0.05
    assert cfg['run']['observer_classes']['lowpass'] == 'my_observer:LowPass'
    sys.modules.pop('my_observer', None)


COMMITTED = sorted((ROOT / 'docs' / 'tuned').rglob('*-[ABC].yaml'))


@pytest.mark.parametrize('overlay', COMMITTED, ids=lambda p: str(p.relative_to(ROOT / 'docs')))
def test_the_committed_tuned_overlays_are_configurations_and_match_their_record(overlay):
    """docs/tuned/ (the README's results): one overlay per observer and case, open loop and
    (closed-loop/) feeding; each resolves, sets what its record's best trial set (with the
    weights retrained there, which the observer accepts), and was tuned on its own case with
    the budget every observer got."""
    name, _, case = overlay.stem.rpartition('-')
    record = json.loads(overlay.with_suffix('.tune.json').read_text())
    cfg = resolve(str(overlay))                 # builds the observers: provenance checked
    assert {k: cfg[name][k] for k in record['best']['overlay'] if k != 'weights'} == \
        {k: v for k, v in record['best']['overlay'].items() if k != 'weights'}
    if 'weights' in record['best']['overlay']:
        assert cfg[name]['weights'] == str(overlay.parent / record['best']['overlay']['weights'])
    assert all(f['seed'] in TUNING_SEEDS for h in record['history'] for f in h['flights'])
    assert record['cases'] == [case] and record['trials'] == 40 and len(record['history']) == 40
    assert record['closed_loop'] == (overlay.parent.name == 'closed-loop')


def test_every_observer_and_case_has_a_committed_tuned_overlay():
    names = {p.stem for p in COMMITTED if p.parent.name == 'tuned'}
    assert names == {f'{n}-{c}' for n in ('smo', 'ekf', 'mlnn', 'shlnn') for c in 'ABC'}
