"""`quad train`: deterministic weights files with their metadata, usable by the observers."""
from __future__ import annotations

import json

import numpy as np

from graphutil import quad

from quad_bringup.config import resolve
from quad_bringup.engine.inprocess import fly


def test_small_training_twice_writes_byte_identical_files(tmp_path):
    paths = [tmp_path / 'a.json', tmp_path / 'b.json']
    for path in paths:
        proc = quad('train', '--small', '--out', path)
        assert proc.returncode == 0, proc.stderr[-3000:]
        assert 'wrote' in proc.stdout
    first, second = (p.read_bytes() for p in paths)
    assert first == second

    doc = json.loads(first)
    assert doc['format'] == 'quadsitl-nn-weights/2'
    assert doc['software_version']
    data = doc['data']
    assert data['case'] == 'A' and data['samples'] > 0
    assert all(seed >= 1_000_000 for seed in data['seeds'] + data['validation_seeds'])
    assert 'target' in data and 'error_inputs' in data and len(data['sha256']) == 64
    recipe = doc['recipe']
    assert recipe['small'] is True and recipe['epochs'] >= 1
    for key, entry in doc['networks'].items():
        kind, input_set, prior = key.split('/')
        assert entry['sizes'][0] == len(entry['inputs']) == len(entry['input_mean'])
        assert entry['sizes'][-1] == len(entry['outputs']) == 6
        assert entry['provenance']['input_set'] == input_set
        assert entry['provenance']['model_prior'] == prior
        assert entry['provenance']['training_seeds'] == data['seeds']
        assert len(entry['fit']['loss_history']) == recipe['epochs']
        # training reduced the loss
        assert entry['fit']['loss_history'][-1] < entry['fit']['loss_history'][0]

    # the observers load the new file and fly with it
    cfg = resolve(sets=['run.observers=[mlnn,shlnn,smo]', 'controller.feedback=smo',
                        f'mlnn.weights={paths[0]}', f'shlnn.weights={paths[0]}'],
                  duration_s=2.0)
    assert len(cfg['mlnn']['weights_sha256']) == 64
    record = fly(cfg)
    assert record.outcome == 'completed'
    assert np.all(np.isfinite(record.estimates['mlnn']))


def test_bad_training_configuration_is_refused(tmp_path):
    proc = quad('train', '--small', '--set', 'training.variants=[mlnn/everything/none]',
                '--out', tmp_path / 'w.json', check=False)
    assert proc.returncode == 2
    assert 'training.variants' in proc.stderr
    assert not (tmp_path / 'w.json').exists()
