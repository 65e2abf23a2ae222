"""The neural Luenberger observers (MLNN, SHLNN): gradients, learning, safeguards, weights, on
the cores' own defaults (quad_plant's and quad_observers' default_config). Learning on an
in-process flight: tests/integration/test_nn_observer_flight.py; the weights pinned by the
run configuration: tests/quad_bringup/test_config_validation.py.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from coreconfig import configure, hover_control, observer_section

from quad_observers.nn_observer import (INPUT_SETS, MLNNObserver, SHLNNObserver,
                                        structure_matrices)
from quad_observers.registry import default_config as observer_defaults
from quad_observers.weights import load_network, shipped_path
from quad_plant.dynamics import MEASURED_INDICES
from quad_plant.params import default_config as plant_defaults

DT = 0.005


def section(name='mlnn', sets=(), **changes):
    """Observer `name`'s configuration from the defaults (its weights file not pinned)."""
    cfg = configure(plant_defaults(), observer_defaults(), sets=sets, rate_hz=1.0 / DT)
    return observer_section(cfg, name, **changes)


def hover():
    return hover_control(configure(plant_defaults()))


# -- structure ---------------------------------------------------------------------------
def test_observer_gain_places_the_configured_double_poles():
    A, B, C, F, S = structure_matrices([5, 5, 5, 3, 3, 1])
    poles = np.sort(np.linalg.eigvals(A - F @ C).real)
    assert np.allclose(poles, np.sort([-5] * 6 + [-3] * 4 + [-1] * 2), atol=1e-6)
    # static sensitivity of each position error to its channel's g_hat: -1/omega^2
    assert np.allclose(np.diag(S), [-1 / 25] * 3 + [-1 / 9] * 2 + [-1.0])


def test_default_sizes_are_the_papers():
    mlnn = MLNNObserver(section('mlnn', weights='none'), DT)
    assert mlnn.network.sizes == [10, 10, 15, 20, 15, 6]
    shlnn = SHLNNObserver(section('shlnn', weights='none'), DT)
    assert shlnn.network.sizes == [10, 60, 6]
    assert abs(shlnn.network.parameter_count - mlnn.network.parameter_count) < 50


# -- gradient check ----------------------------------------------------------------------
@pytest.mark.parametrize('name, cls', [('mlnn', MLNNObserver), ('shlnn', SHLNNObserver)])
def test_backpropagated_gradients_match_finite_differences_of_the_surrogate(name, cls):
    """J~(w) = 1/2 |e_y + C G^-1 B (g(w) - g(w0))|^2; its gradient at w0 is eq. (14)-(15)."""
    rng = np.random.default_rng(3)
    obs = cls(section(name, weights='none', seed=11), DT)
    for layer in obs.network.layers:      # non-trivial weights and biases everywhere
        layer.W += rng.normal(0, 0.5, layer.W.shape)
        layer.b += rng.normal(0, 0.5, layer.b.shape)
    z0 = rng.normal(0, 1, obs.network.sizes[0])
    e_y = rng.normal(0, 0.3, 6)
    g0, acts = obs.network.forward(z0)
    grads = obs.gradients(acts, e_y)

    def surrogate():
        r = e_y + obs.S @ (obs.network.forward(z0)[0] - g0)
        return 0.5 * float(r @ r)

    h = 1e-5
    for i, layer in enumerate(obs.network.layers):
        for which, array, analytic in (('W', layer.W, grads[i][0]), ('b', layer.b, grads[i][1])):
            numeric = np.zeros_like(array)
            for idx in np.ndindex(array.shape):
                keep = array[idx]
                array[idx] = keep + h
                up = surrogate()
                array[idx] = keep - h
                down = surrogate()
                array[idx] = keep
                numeric[idx] = (up - down) / (2 * h)
            rel = np.linalg.norm(numeric - analytic) / np.linalg.norm(analytic)
            assert rel < 1e-6, f'layer {i + 1} {which}: relative error {rel:.2e}'


# -- learning ------------------------------------------------------------------------------
def _double_integrator_run(obs, g_true, u, seconds):
    """Exact data of x' = A x + B g_true (Euler at DT, like the observer), y = C x."""
    A, B, _, _, _ = structure_matrices(obs.poles)
    x = np.zeros(12)
    x[1::2] = 0.1
    obs.reset(x[list(MEASURED_INDICES)], u)
    for _ in range(int(seconds / DT)):
        obs.step(x[list(MEASURED_INDICES)], u, DT)
        x = x + DT * (A @ x + B @ g_true)
    return obs


def test_output_layer_recovers_a_constant_nonlinearity_with_frozen_hidden_layers():
    g_true = np.array([0.8, -0.5, 1.5, 2.0, -1.0, 0.3])
    obs = MLNNObserver(section('mlnn', weights='none', seed=5, model_prior='none',
                               input_set='controls', learning_rate_hidden=0.0, e_modification=0.0,
                               rate_scale=0.05,
                               max_weight_drift=100.0), DT)
    hidden_before = [layer.W.copy() for layer in obs.network.layers[:-1]]
    u = hover()
    _double_integrator_run(obs, g_true, u, 120.0)
    z0 = (u - obs.input_mean) / obs.input_scale
    g_hat = obs.network.forward(z0)[0]
    assert np.allclose(g_hat, g_true, rtol=0.02, atol=0.01), g_hat
    for before, layer in zip(hidden_before, obs.network.layers[:-1]):
        assert np.array_equal(before, layer.W)


# -- safeguards ------------------------------------------------------------------------------
def _run_steps(obs, n, rng, u):
    for _ in range(n):
        y = rng.normal(0, 0.1, 6)
        estimate = obs.step(y, u, DT)
    return estimate


def test_nan_in_an_update_restores_the_last_good_weights_bit_for_bit():
    rng = np.random.default_rng(0)
    u = hover()
    obs = MLNNObserver(section('mlnn', weights='none', seed=3, rate_scale=1.0), DT)
    obs.reset(np.zeros(6), u)
    _run_steps(obs, 50, rng, u)
    snapshot = [a.copy() for a in obs.network.arrays()]
    obs.network.layers[2].W[0, 0] = np.nan          # an update gone wrong
    estimate = obs.step(rng.normal(0, 0.1, 6), u, DT)
    assert np.all(np.isfinite(estimate))
    for good, now in zip(snapshot, obs.network.arrays()):
        assert good.tobytes() == now.tobytes()
    assert [kind for kind, _ in obs.drain_events()] == ['nan']
    assert obs.diagnostics()['nan_resets'] == 1
    assert np.all(np.isfinite(_run_steps(obs, 50, rng, u)))    # and it keeps going


def test_overflowing_inputs_are_caught_not_published():
    u = hover()
    obs = MLNNObserver(section('mlnn', weights='none', seed=3), DT)
    obs.reset(np.zeros(6), u)
    obs.x[1] = np.inf                                # a corrupted estimate
    estimate = obs.step(np.zeros(6), u, DT)
    assert np.all(np.isfinite(estimate))
    assert [kind for kind, _ in obs.drain_events()] == ['nan']


def test_projection_bounds_the_weights_and_is_counted():
    rng = np.random.default_rng(1)
    u = hover()
    obs = MLNNObserver(section('mlnn', weights='none', seed=3, rate_scale=100.0,
                               max_weight_drift=0.2), DT)
    obs.reset(np.zeros(6), u)
    _run_steps(obs, 400, rng, u)
    diag = obs.diagnostics()
    assert diag['projections'] > 0
    for i, radius in enumerate(obs.radius, start=1):
        assert diag[f'drift_{i}'] <= radius * (1 + 1e-12)


# -- configuration and weights ----------------------------------------------------------------
@pytest.mark.parametrize('key, value, words', [
    ('input_set', 'everything', 'input_set'),
    ('model_prior', 'physics', 'model_prior'),
    ('hidden_sizes', [10, 0], 'hidden_sizes'),
    ('observer_poles', [5, 5, 5, 3, 3, -1], 'observer_poles'),
    ('rate_scale', -1.0, 'rate_scale'),
    ('max_output', [1, 2], 'max_output'),
])
def test_bad_configuration_names_the_key(key, value, words):
    with pytest.raises(ValueError, match=words):
        MLNNObserver(section('mlnn', weights='none', **{key: value}), DT)


def test_shipped_weights_load_with_their_metadata():
    doc = json.loads(shipped_path().read_text())
    assert set(doc['data']['seeds']).isdisjoint(range(1, 1000))
    assert doc['data']['case'] == 'A'
    for kind in ('mlnn', 'shlnn'):
        obs_cfg = section(kind)
        cls = MLNNObserver if kind == 'mlnn' else SHLNNObserver
        obs = cls(obs_cfg, DT)
        entry = doc['networks'][obs.entry]
        assert entry['inputs'] == list(INPUT_SETS[obs.input_set])
        assert obs.network.sizes == entry['sizes']
        assert obs.weights_info['source'] == str(shipped_path())


def test_weights_file_problems_are_clear(tmp_path):
    with pytest.raises(ValueError, match='not found'):
        load_network(str(tmp_path / 'missing.json'), 'mlnn/paper/nominal')
    bad = tmp_path / 'bad.json'
    bad.write_text('{"format": "something else"}')
    with pytest.raises(ValueError, match='format'):
        load_network(str(bad), 'mlnn/paper/nominal')
    with pytest.raises(ValueError, match='has no network'):
        load_network('shipped', 'mlnn/paper/unknown')
    with pytest.raises(ValueError, match='sha256'):
        load_network('shipped', 'mlnn/paper/nominal', expected_sha256='0' * 64)
    with pytest.raises(ValueError, match='layer sizes'):
        MLNNObserver(section('mlnn', hidden_sizes=[10, 15]), DT)
