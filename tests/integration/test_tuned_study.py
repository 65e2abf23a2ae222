"""`quad study --tuned` (docs/tuning.md "The study on tuned observers"): each tuned observer
flies beside its default in the same open-loop flight and feeds the controller in flights of
its own; the paired statistics are those of the flights' scores."""
from __future__ import annotations

import json

import pytest

from quad_bringup.cli import main
from quad_bringup.config import ConfigError
from quad_bringup.evaluate import tuned_study as TS
from quad_bringup.evaluate.paired import compare_values, paired_stats
from quad_bringup.evaluate.study import flight_config

SMO_TUNED = """smo:
  ros__parameters:
    l1: [20.0, 20.0, 20.0, 4.0, 4.0, 4.0]
    k2: [0.2, 0.2, 0.2, 0.1, 0.1, 0.1]
"""


@pytest.fixture(scope='module')
def study(tmp_path_factory):
    folder = tmp_path_factory.mktemp('tuned-study')
    overlay = folder / 'smo.yaml'
    overlay.write_text(SMO_TUNED)
    doc = TS.run_tuned_study([overlay], [101, 102], 12.0, folder / 'out', workers=2,
                             show_progress=False, cases='A')
    return folder, doc


def test_the_tuned_instance_flies_beside_its_default_and_feeds_on_its_own(study):
    folder, doc = study
    assert doc['failures'] == [] and doc['seeds'] == [101, 102]
    groups = {f['job']['group'] for f in doc['flights']}
    assert groups == {TS.OPEN_LOOP, 'smo feeding (tuned)'} | {
        f'{n} feeding (default)' for n in ('mlnn', 'shlnn', 'ekf', 'smo')}
    open_loop = [f for f in doc['flights'] if f['job']['group'] == TS.OPEN_LOOP]
    assert all({'smo', 'smo_tuned', 'ekf', 'mlnn', 'shlnn'} <= set(f['mse']) for f in open_loop)
    assert all(f['feedback'] == 'ekf' for f in open_loop)
    assert all(f['mse']['smo']['x'] != f['mse']['smo_tuned']['x'] for f in open_loop)
    [job] = [j for j in TS.jobs(TS.load_tuned([folder / 'smo.yaml']), [101], 12.0, 'A')
             if j['group'] == 'smo feeding (tuned)']
    cfg = flight_config(job)
    assert cfg['run']['observers'] == ['smo_tuned'] and cfg['controller']['feedback'] == 'smo_tuned'
    assert cfg['smo_tuned']['l1'] == [20.0, 20.0, 20.0, 4.0, 4.0, 4.0]
    assert cfg['smo_tuned']['l2'] == cfg['smo']['l2']               # untuned keys as default


def test_the_paired_statistics_are_those_of_the_flights(study):
    _, doc = study
    rows = {(r['a'], r['b'], r['state']): r
            for r in doc['analysis']['tuned_vs_default']['comparisons']}
    open_loop = sorted((f for f in doc['flights'] if f['job']['group'] == TS.OPEN_LOOP),
                       key=lambda f: f['seed'])
    for state in ('x', 'y', 'z', 'phi', 'theta', 'psi'):
        expected = paired_stats([f['mse']['smo_tuned'][state] for f in open_loop],
                                [f['mse']['smo'][state] for f in open_loop])
        row = rows[('smo_tuned', 'smo', state)]
        assert row['n'] == 2 and row['mean_diff'] == expected['mean_diff']
        assert row['wins_a'] == expected['wins_a']
    [tracking] = doc['analysis']['tracking_tuned_vs_default']
    feeding = {g: {f['seed']: TS.tracking_value(f) for f in doc['flights']
                   if f['job']['group'] == g}
               for g in ('smo feeding (tuned)', 'smo feeding (default)')}
    expected = compare_values(feeding['smo feeding (tuned)'], feeding['smo feeding (default)'])
    assert tracking['mean_diff'] == expected['mean_diff'] and tracking['n'] == 2
    text = (study[0] / 'out' / 'study.md').read_text()
    for heading in ('### Case A: MSE', '### Open loop: each observer tuned against its default',
                    '### Feeding the controller: tuned against default'):
        assert heading in text
    assert json.loads((study[0] / 'out' / 'study.json').read_text())['analysis'] == doc['analysis']


@pytest.mark.parametrize('text, words', [
    ('smo:\n  ros__parameters: {l1: [1,1,1,1,1,1]}\nekf:\n  ros__parameters: {}\n',
     'one observer section'),
    ('nope:\n  ros__parameters: {a: 1}\n', 'neither built in nor given a class'),
    ('smo: 3\n', 'no ros__parameters'),
    ('[1, 2', 'cannot read it'),
])
def test_bad_overlays_are_refused(tmp_path, text, words):
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    with pytest.raises(ConfigError, match=words):
        TS.load_tuned([path])


def test_the_command_line_refuses_a_bag_with_tuned(tmp_path, capsys):
    path = tmp_path / 'smo.yaml'
    path.write_text(SMO_TUNED)
    assert main(['study', '--tuned', str(path), '--bag', '--out', str(tmp_path / 'o')]) == 2
    assert '--tuned flights are scored without bags' in capsys.readouterr().err
