"""`quad train` records the observer settings each network was trained at (issue 24): a file
trained at other poles is accepted by an observer at those poles and refused at the
defaults; `weights: zero` needs no file and flies. The observers' side with hand-made files:
tests/quad_observers/test_weights_provenance.py."""
from __future__ import annotations

import json

import numpy as np
import pytest

from graphutil import quad

from quad_bringup.config import resolve
from quad_bringup.engine.inprocess import fly
from quad_observers.nn_observer import MLNNObserver, SHLNNObserver
from quad_observers.registry import observer_config

POLES = [4.0, 4.0, 4.0, 2.0, 2.0, 2.0]
DEFAULT_POLES = [5.0, 5.0, 5.0, 3.0, 3.0, 3.0]


def test_a_file_trained_at_other_poles_records_them_and_only_they_load(tmp_path):
    path = tmp_path / 'w.json'
    proc = quad('train', '--small', '--set', 'mlnn.observer_poles=[4,4,4,2,2,2]',
                '--out', path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    doc = json.loads(path.read_text())
    assert doc['format'] == 'quadsitl-nn-weights/2'
    mlnn = doc['networks']['mlnn/paper/nominal']['provenance']
    assert mlnn['observer_poles'] == POLES
    assert mlnn['hidden_sizes'] == [10, 15, 20, 15]
    assert mlnn['input_set'] == 'paper' and mlnn['model_prior'] == 'nominal'
    assert mlnn['training_seeds'] == doc['data']['seeds']
    assert mlnn['validation_seeds'] == doc['data']['validation_seeds']
    default = resolve(pin_weights=False)
    assert mlnn['nominal_vehicle']['mass'] == default['vehicle']['cases']['A']['mass']
    # shlnn's section was not changed: its entry is at the default poles
    assert doc['networks']['shlnn/paper/nominal']['provenance']['observer_poles'] == DEFAULT_POLES

    def observer(cls, name, *sets):
        cfg = resolve(sets=[f'{name}.weights={path}', *sets])
        return cls(observer_config(cfg, name), 1.0 / cfg['run']['rate_hz'])

    at_poles = observer(MLNNObserver, 'mlnn', 'mlnn.observer_poles=[4,4,4,2,2,2]')
    assert 'mismatch' not in at_poles.weights_info
    assert at_poles.weights_info['sha256'] == doc_sha(path)
    with pytest.raises(ValueError) as info:
        observer(MLNNObserver, 'mlnn')
    text = str(info.value)
    assert 'observer_poles' in text and str(POLES) in text and str(DEFAULT_POLES) in text
    accepted = observer(MLNNObserver, 'mlnn', 'mlnn.weights_mismatch=accept')
    assert accepted.weights_info['mismatch'][0].startswith('observer_poles')
    observer(SHLNNObserver, 'shlnn')                       # default poles: accepted
    with pytest.raises(ValueError, match='observer_poles'):
        observer(SHLNNObserver, 'shlnn', 'shlnn.observer_poles=[4,4,4,2,2,2]')


def doc_sha(path):
    from quad_observers.weights import file_sha256
    return file_sha256(path)


def test_zero_weights_need_no_file_and_fly():
    cfg = resolve(sets=['run.observers=[mlnn,smo]', 'controller.feedback=smo',
                        'mlnn.weights=zero'], duration_s=2.0)
    assert cfg['mlnn']['weights_sha256'] == ''             # nothing to pin
    record = fly(cfg)
    assert record.outcome == 'completed'
    assert np.all(np.isfinite(record.estimates['mlnn']))
