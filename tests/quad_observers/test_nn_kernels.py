"""The neural Luenberger observers' compiled step (quad_observers.nn_kernels, issue 23)
against the plain formulation (Network.forward / backward and one numpy expression per
equation, eq. (10)-(18)), and the class around the kernel: the packing rule, live changes
reaching the kernel, the finiteness checks. The observers' behaviour (learning, safeguards,
weights): test_nn_observer.py; the shipped weights against frozen numbers:
test_golden_observers.py.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from coreconfig import configure, hover_control, observer_section

from quad_observers import nn_kernels
from quad_observers.base import reconfigure
from quad_observers.nn_observer import (MLNNObserver, SHLNNObserver, network_input,
                                        nominal_accelerations, output_error)
from quad_observers.registry import default_config as observer_defaults
from quad_msgs_py.jit import KERNEL_MODULES
from quad_plant.params import default_config as plant_defaults

DT = 0.005
CLASSES = {'mlnn': MLNNObserver, 'shlnn': SHLNNObserver}


def make(name='mlnn', **changes):
    cfg = configure(plant_defaults(), observer_defaults(), rate_hz=1.0 / DT)
    return CLASSES[name](observer_section(cfg, name, weights='none', seed=7, **changes), DT)


def hover():
    return hover_control(configure(plant_defaults()))


def plain_step(obs, network, x, y, u, dt):
    """The step of the plain formulation on `network` (updated in place): (x_new, clamped,
    projections)."""
    e_y = output_error(y, x)
    z0 = (network_input(obs.input_set, x, u, e_y) - obs.input_mean) / obs.input_scale
    g_net, activations = network.forward(z0)
    clamped = bool(np.any(np.abs(g_net) > obs.max_output))
    g_hat = np.clip(g_net, -obs.max_output, obs.max_output)
    if obs.model_prior == 'nominal':
        g_hat = g_hat + nominal_accelerations(x, u, obs.model)
    x_new = x + dt * (obs.A @ x + obs.B @ g_hat + obs.F @ e_y)            # eq. (10)
    projections = 0
    if obs.adapt:
        grads = network.backward(activations, obs.S.T @ e_y)               # eq. (14)-(15)
        layers = network.layers
        L = len(layers)
        norms = [np.linalg.norm(layer.W) + obs.xi for layer in layers]
        leak = obs.k_e * np.linalg.norm(e_y)
        bias_norm = np.linalg.norm(layers[-1].b) if obs.bias_uses_output_norm else 1.0
        for i, (layer, (dW, db)) in enumerate(zip(layers, grads)):        # eq. (16)
            if i == L - 1:
                rate_W = rate_b = obs.eta
            else:
                rate_W = obs.beta / math.prod(norms[i + 1:L - 1])
                rate_b = obs.beta * bias_norm / math.prod(norms[i + 1:L])
            layer.W = layer.W + (-rate_W * dW - leak * layer.W) * dt
            layer.b = layer.b + (-rate_b * db - leak * layer.b) * dt
        for layer, start, radius in zip(layers, obs.initial.layers, obs.radius):
            dW, db = layer.W - start.W, layer.b - start.b
            drift = math.sqrt(float(np.sum(dW * dW)) + float(np.sum(db * db)))
            if drift > radius:
                layer.W = start.W + radius / drift * dW
                layer.b = start.b + radius / drift * db
                projections += 1
    return x_new, clamped, projections


def close(a, b, tolerance=1e-11):
    return np.all(np.abs(np.asarray(a) - np.asarray(b))
                  <= tolerance * np.maximum(1.0, np.abs(np.asarray(b))))


@pytest.mark.parametrize('name', ['mlnn', 'shlnn'])
@pytest.mark.parametrize('input_set, prior', [('paper', 'nominal'), ('paper', 'none'),
                                              ('state', 'nominal'), ('controls', 'none')])
@pytest.mark.parametrize('safeguards', [False, True])
def test_the_kernel_step_is_the_plain_formulation(name, input_set, prior, safeguards):
    """Estimates, weights and counts after 150 adapting steps; with the safeguards tight,
    g_hat is clamped and the layers are projected."""
    changes = {'max_weight_drift': 0.05, 'max_output': [1e-3] * 6} if safeguards else {}
    obs = make(name, input_set=input_set, model_prior=prior, rate_scale=1.0, **changes)
    network = obs.network.copy()
    rng = np.random.default_rng(5)
    u0 = hover()
    obs.reset(np.zeros(6), u0)
    x = obs.x.copy()
    clamps = projections = 0
    for _ in range(150):
        y = rng.normal(0, 0.2, 6)
        u = u0 * (1.0 + 0.05 * rng.normal(size=4))
        estimate = obs.step(y, u, DT)
        x, clamped, projected = plain_step(obs, network, x, y, u, DT)
        clamps += clamped
        projections += projected
        assert close(estimate, x)
    for layer, plain in zip(obs.network.layers, network.layers):
        assert close(layer.W, plain.W) and close(layer.b, plain.b)
    assert obs.counts == {'projections': projections, 'output_clamps': clamps, 'nan_resets': 0}
    if safeguards:
        assert projections > 0 and clamps > 0


def test_a_frozen_network_keeps_its_weights_bit_for_bit():
    obs = make('shlnn', adapt=False)
    before = [a.copy() for a in obs.network.arrays()]
    obs.reset(np.zeros(6), hover())
    rng = np.random.default_rng(2)
    for _ in range(20):
        obs.step(rng.normal(0, 0.1, 6), hover(), DT)
    assert all(np.array_equal(a, b) for a, b in zip(before, obs.network.arrays()))


def test_a_rebound_layer_is_packed_before_the_next_step():
    """The kernel works on theta: a layer whose W or b is rebound is copied in (and its
    arrays become views of theta again), a later in-place change is seen too."""
    obs = make('mlnn', adapt=False, input_set='controls', max_output=[1e6] * 6)
    obs.reset(np.zeros(6), hover())
    y, u = np.full(6, 0.01), hover()
    obs.step(y, u, DT)
    first = obs.last_network_output
    output = obs.network.layers[-1]
    output.b = output.b + 1.0                        # rebound
    obs.step(y, u, DT)
    assert close(obs.last_network_output, first + 1.0, 1e-12)
    output.b[0] += 1.0                               # in place, in the view of theta
    obs.step(y, u, DT)
    assert close(obs.last_network_output[0], first[0] + 2.0, 1e-12)
    obs.network = obs.network.copy()                 # a new network object of the same layout
    obs.network.layers[-1].b[:] = 0.0
    obs.step(y, u, DT)
    assert close(obs.last_network_output, first - obs.initial.layers[-1].b, 1e-12)


def test_a_network_of_another_layout_is_refused():
    obs = make('mlnn')
    obs.network = make('shlnn').network
    obs.reset(np.zeros(6), hover())
    with pytest.raises(ValueError, match='weight shapes'):
        obs.step(np.zeros(6), hover(), DT)


@pytest.mark.parametrize('change', [{'observer_poles': [9.0, 9.0, 9.0, 4.0, 4.0, 4.0]},
                                    {'adapt': False}, {'rate_scale': 0.5},
                                    {'max_output': [0.2] * 6}, {'e_modification': 1.0},
                                    {'bias_factor_output_norm': False}])
def test_a_live_change_reaches_the_kernel(change):
    """After reconfigure the observer steps as a fresh one of the new configuration from
    the same estimate and weights, bit for bit."""
    rng = np.random.default_rng(4)
    live, fresh = make('mlnn'), make('mlnn', **change)
    live.reset(np.zeros(6), hover())
    for _ in range(30):
        live.step(rng.normal(0, 0.1, 6), hover(), DT)
    reconfigure(live, change)
    fresh.reset(np.zeros(6), hover())
    fresh.x = live.x.copy()
    fresh.network = live.network.copy()
    for _ in range(30):
        y = rng.normal(0, 0.1, 6)
        assert np.array_equal(live.step(y, hover(), DT), fresh.step(y, hover(), DT))
    assert all(np.array_equal(a, b) for a, b in zip(live.network.arrays(),
                                                     fresh.network.arrays()))


@pytest.mark.parametrize('adapt', [True, False])
def test_an_infinite_hidden_weight_is_caught_though_the_output_is_finite(adapt):
    """A saturated sigmoid hides an infinite hidden weight from g_hat: the weights' own
    check restores the last good ones."""
    obs = make('mlnn', adapt=adapt)
    obs.reset(np.zeros(6), hover())
    obs.step(np.full(6, 0.01), hover(), DT)
    good = [a.copy() for a in obs.network.arrays()]
    obs.network.layers[0].W[0, 0] = np.inf
    estimate = obs.step(np.full(6, 0.01), hover(), DT)
    assert np.all(np.isfinite(estimate))
    assert all(np.array_equal(a, b) for a, b in zip(good, obs.network.arrays()))
    assert [kind for kind, _ in obs.drain_events()] == ['nan']
    assert np.array_equal(obs.last_network_output, np.zeros(6))


def test_the_step_returns_fresh_arrays():
    obs = make('shlnn')
    obs.reset(np.zeros(6), hover())
    inputs, estimates = [], []
    for k in range(3):
        estimates.append(obs.step(np.full(6, 0.01 * k), hover(), DT))
        inputs.append(obs.last_raw_input)
    assert not np.shares_memory(estimates[-1], obs.x)
    assert not np.array_equal(inputs[0], inputs[2])


def test_the_kernels_are_warmed_with_the_others():
    assert 'quad_observers.nn_kernels' in KERNEL_MODULES
    nn_kernels.warm_kernels()
