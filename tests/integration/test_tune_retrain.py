"""Neural observers' weights at tuned settings (issue 24, docs/tuning.md): trials that move the
poles reuse the configured weights, accepted explicitly; the best setting gets weights
trained there, scored again with them; the overlay names them and an observer built from it
accepts them. `quad study --tuned` retrains for an overlay that moves the poles and names no
weights."""
from __future__ import annotations

import json

import pytest

from quad_bringup.config import resolve
from quad_bringup.evaluate import tuned_study as TS
from quad_bringup.evaluate.study import flight_config
from quad_bringup.evaluate.tune import TuneSetup, retrain_best, run_tune, write_outputs
from quad_observers.weights import read_weights_file

POLES = [4.0, 4.0, 4.0, 2.0, 2.0, 2.0]          # not the shipped weights' [5, 5, 5, 3, 3, 3]


@pytest.fixture(scope='module')
def tuned(tmp_path_factory):
    folder = tmp_path_factory.mktemp('tune-retrain')
    setup = TuneSetup('mlnn', ['A'], [2000001], 3.0,
                      sets=[f'mlnn.observer_poles=[{",".join(map(str, POLES))}]',
                            'mlnn.weights_mismatch=accept'])
    record = run_tune(setup, trials=2, seed=0, workers=1, batch=2, show_progress=False)
    out = folder / 'mlnn-A.yaml'
    retrained = retrain_best(setup, record, out, log=lambda text: None, small=True)
    files = write_outputs(record, out)
    return setup, record, retrained, files


def test_trials_reuse_the_weights_explicitly_and_the_best_is_scored_with_retrained_ones(tuned):
    setup, record, retrained, files = tuned
    trial = setup.trial_config(setup.flights[0], record['history'][0]['params'])
    assert trial['mlnn']['weights_mismatch'] == 'accept'
    assert setup.moved_weight_settings(setup.overlay(record['best']['params']))[0].startswith(
        'observer_poles')
    assert retrained is record['best']['retrained'] and retrained['moved']
    assert all(f['outcome'] == 'completed' for f in retrained['flights'])
    assert retrained['reused_value'] == record['best']['value']
    assert retrained['value'] != retrained['reused_value']          # other weights, other value
    assert len(retrained['validation_r2']) == 6
    assert files['weights'].name == 'mlnn-A.weights.json'
    recorded = json.loads(files['record'].read_text())['best']['retrained']
    assert recorded['value'] == retrained['value']
    assert 'weights retrained at this setting (observer_poles)' in files['overlay'].read_text()


def test_the_overlay_names_its_weights_and_the_observer_accepts_them(tuned, tmp_path,
                                                                     monkeypatch):
    _, record, _, files = tuned
    monkeypatch.chdir(tmp_path)                   # found beside the overlay, not in the cwd
    cfg = resolve(str(files['overlay']))          # builds the observer: no weights_mismatch
    assert cfg['mlnn']['weights'] == str(files['weights'])
    assert cfg['mlnn']['weights_mismatch'] == 'refuse'
    entry = read_weights_file(files['weights'])['networks']['mlnn/paper/nominal']
    assert entry['provenance']['observer_poles'] == cfg['mlnn']['observer_poles']
    assert cfg['mlnn']['observer_poles'] == record['best']['overlay']['observer_poles']


def test_the_tuned_study_retrains_for_an_overlay_that_moves_the_poles(tmp_path):
    path = tmp_path / 'mlnn.yaml'
    path.write_text('mlnn:\n  ros__parameters:\n    observer_poles: [4.0, 4.0, 4.0, 2.0, 2.0, 2.0]\n')
    tuned = TS.load_tuned([f'B:{path}'])
    trained = TS.retrain_where_moved(tuned, tmp_path / 'weights', log=lambda text: None,
                                     small=True)
    assert [t['observer'] for t in trained] == ['mlnn'] and trained[0]['case'] == 'B'
    overlay = tuned['mlnn']['cases']['B']['overlay']
    assert overlay['weights'] == trained[0]['weights']
    [job] = [j for j in TS.jobs(tuned, [101], 2.0, 'B') if j['group'] == 'mlnn feeding (tuned)']
    cfg = flight_config(job)                      # the tuned instance builds with them
    assert cfg['mlnn_tuned']['observer_poles'] == POLES
    assert TS.retrain_where_moved(tuned, tmp_path / 'again', log=lambda text: None,
                                  small=True) == []          # it names its weights now


def test_the_tuned_study_flies_an_overlay_that_names_its_weights(tuned):
    """The overlay's own weights file, not the shipped one's pinned hash."""
    _, _, _, files = tuned
    loaded = TS.load_tuned([f'A:{files["overlay"]}'])
    assert loaded['mlnn']['cases']['A']['overlay']['weights_sha256'] == ''
    assert TS.retrain_where_moved(loaded, files['overlay'].parent / 'w', log=lambda t: None,
                                  small=True) == []
    [job] = [j for j in TS.jobs(loaded, [101], 2.0, 'A') if j['group'] == TS.OPEN_LOOP]
    cfg = flight_config(job)
    assert cfg['mlnn_tuned']['weights'] == str(files['weights'])
    assert cfg['mlnn_tuned']['weights_sha256'] != cfg['mlnn']['weights_sha256']
