"""The neural Luenberger observers (MLNN) learning on an in-process flight. Their unit tests
(gradients, learning on exact data, safeguards, weights): tests/quad_observers/test_nn_observer.py.
"""
from __future__ import annotations

import numpy as np
import pytest

from coreconfig import hover_control, observer_section

from quad_bringup.config import resolve
from quad_bringup.engine.inprocess import fly
from quad_observers.nn_observer import MLNNObserver, output_error

DT = 0.005


@pytest.fixture(scope='module')
def noise_free_flight():
    """Noise and gusts off: what is left to learn is a deterministic function."""
    cfg = resolve(sets=['plant.noise.enabled=false', 'plant.wind.enabled=false'],
                  duration_s=40.0, pin_weights=False)
    return cfg, fly(cfg)


def _output_errors(obs, record, cfg):
    u_prev = np.vstack([hover_control(cfg), record.control[:-1]])
    obs.reset(record.measurement[0], u_prev[0])
    errors = []
    for k in range(len(record.t)):
        errors.append(np.linalg.norm(output_error(record.measurement[k], obs.x)))
        obs.step(record.measurement[k], u_prev[k], DT)
    return np.array(errors)


def test_all_layers_adapting_halve_the_output_error_on_a_noise_free_flight(noise_free_flight):
    cfg, record = noise_free_flight
    ten = int(10.0 / DT)
    results = {}
    for adapt in (True, False):
        obs = MLNNObserver(observer_section(resolve(pin_weights=False), 'mlnn', weights='none',
                                            seed=2, model_prior='none', adapt=adapt,
                                            rate_scale=0.01), DT)
        errors = _output_errors(obs, record, cfg)
        results[adapt] = (np.sqrt(np.mean(errors[:ten] ** 2)),
                          np.sqrt(np.mean(errors[-ten:] ** 2)))
        if adapt:
            assert all(layer_drift > 0 for key, layer_drift in obs.diagnostics().items()
                       if key.startswith('drift_'))
    first, last = results[True]
    assert last <= 0.5 * first, results           # measured 0.016 -> 0.0010 (frozen: 0.019)
    assert last < results[False][1], f'adapting does not beat frozen weights: {results}'
