"""Weights that know where they came from (issue 24): each network entry of a weights file
records the observer settings it was trained at (quad_observers.weights.provenance), and the
neural observers refuse an entry trained at other settings unless `weights_mismatch:
accept`; `weights: zero`, the Luenberger observer. The files here are built in the test from
small random networks (no training): `quad train` writing the provenance is
tests/integration/test_train_provenance.py.
"""
from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from coreconfig import configure, hover_control, observer_section

from quad_observers.nn import Network
from quad_observers.nn_observer import (INPUT_SETS, OUTPUT_NAMES, MLNNObserver, SHLNNObserver,
                                        configured_provenance)
from quad_observers.registry import default_config as observer_defaults
from quad_observers.weights import (COMPARED_PROVENANCE, FORMAT, FORMAT_1, network_entry,
                                    provenance, write_weights_file)
from quad_plant.params import default_config as plant_defaults
from quad_plant.params import random_stream, vehicle_params

DT = 0.005
POLES = [5.0, 5.0, 5.0, 3.0, 3.0, 3.0]
OTHER_POLES = [12.8, 12.8, 12.8, 4.5, 4.5, 4.5]
HIDDEN = [3]


def cfg_with(sets=()):
    return configure(plant_defaults(), observer_defaults(), sets=sets, rate_hz=1.0 / DT)


def section(name='mlnn', sets=(), **changes):
    """Observer `name`'s configuration (small hidden layer, the file not pinned)."""
    changes.setdefault('hidden_sizes', list(HIDDEN))
    return observer_section(cfg_with(sets), name, **changes)


def nominal_vehicle(sets=()):
    return dataclasses.asdict(vehicle_params(cfg_with(sets)['vehicle']))


def small_entry(kind='mlnn', input_set='paper', prior='nominal', poles=POLES, hidden=HIDDEN,
                vehicle=None, seed=0):
    sizes = [len(INPUT_SETS[input_set])] + list(hidden) + [6]
    network = Network.random(sizes, random_stream(seed, f'{kind}/{input_set}/{prior}'))
    n = sizes[0]
    record = provenance(poles, input_set, prior, hidden,
                        nominal_vehicle() if vehicle is None else vehicle,
                        [1000001, 1000002], [1000009])
    return network, network_entry(network, np.linspace(-1.0, 1.0, n), np.linspace(0.5, 2.0, n),
                                  INPUT_SETS[input_set], OUTPUT_NAMES, {'note': 'test'}, record)


def weights_file(path, entries: dict) -> str:
    """A format-2 weights file of {key: entry}."""
    write_weights_file(path, {'software_version': 'test', 'recipe': {}, 'data': {},
                              'networks': entries})
    return str(path)


@pytest.fixture
def poles_file(tmp_path):
    """(path, network) of a file whose mlnn/paper/nominal entry was trained at POLES."""
    network, entry = small_entry()
    return weights_file(tmp_path / 'w.json', {'mlnn/paper/nominal': entry}), network


# -- the file -----------------------------------------------------------------------------
def test_the_entry_records_its_provenance_exactly(tmp_path, poles_file):
    path, _ = poles_file
    doc = json.loads(open(path).read())
    assert doc['format'] == FORMAT == 'quadsitl-nn-weights/2'
    record = doc['networks']['mlnn/paper/nominal']['provenance']
    assert record == {'observer_poles': POLES, 'input_set': 'paper', 'model_prior': 'nominal',
                      'hidden_sizes': HIDDEN, 'nominal_vehicle': nominal_vehicle(),
                      'training_seeds': [1000001, 1000002], 'validation_seeds': [1000009]}
    # what an observer at POLES asks for is that record (less the seeds)
    asked = configured_provenance(section(weights=path), 'paper', 'nominal')
    assert {k: v for k, v in asked.items() if 'seeds' not in k} == \
        {k: v for k, v in record.items() if 'seeds' not in k}
    # the own-section keys the class declares its weights depend on are compared
    assert set(MLNNObserver.weights_depend_on) <= set(COMPARED_PROVENANCE)
    # the nominal prior records the vehicle, prior none does not
    assert provenance(POLES, 'paper', 'none', HIDDEN, nominal_vehicle())['nominal_vehicle'] is None


# -- loading and refusing ------------------------------------------------------------------
def test_an_entry_trained_at_the_configured_poles_loads(poles_file):
    path, network = poles_file
    obs = MLNNObserver(section(weights=path), DT)
    assert all(np.array_equal(a, b) for a, b in zip(obs.network.arrays(), network.arrays()))
    assert 'mismatch' not in obs.weights_info
    assert obs.drain_events() == []
    # the poles compared as floats: integers in the configuration are the same poles
    MLNNObserver(section(weights=path, observer_poles=[5, 5, 5, 3, 3, 3]), DT)


def test_other_poles_are_refused_naming_both(poles_file):
    path, _ = poles_file
    with pytest.raises(ValueError) as info:
        MLNNObserver(section(weights=path, observer_poles=OTHER_POLES), DT)
    text = str(info.value)
    assert 'observer_poles' in text and str(POLES) in text and str(OTHER_POLES) in text
    assert "'mlnn/paper/nominal'" in text and path in text
    assert 'quad train --set mlnn.observer_poles=[12.8,12.8,12.8,4.5,4.5,4.5]' in text
    assert 'mlnn.weights_mismatch: accept' in text
    # one pole off by one ulp is another configuration
    off = list(POLES)
    off[5] = math.nextafter(3.0, 4.0)
    with pytest.raises(ValueError, match='observer_poles'):
        MLNNObserver(section(weights=path, observer_poles=off), DT)


def test_accept_loads_and_records_the_mismatch(poles_file):
    path, network = poles_file
    obs = MLNNObserver(section(weights=path, observer_poles=OTHER_POLES,
                               weights_mismatch='accept'), DT)
    assert all(np.array_equal(a, b) for a, b in zip(obs.network.arrays(), network.arrays()))
    [mismatch] = obs.weights_info['mismatch']
    assert mismatch.startswith('observer_poles') and str(OTHER_POLES) in mismatch
    [(kind, detail)] = obs.drain_events()             # published at the first step
    assert kind == 'weights_mismatch' and 'observer_poles' in detail
    assert obs.poles == OTHER_POLES                   # it runs at the configured poles


def test_a_format_1_file_is_refused_naming_quad_train(tmp_path):
    _, entry = small_entry()
    del entry['provenance']
    path = tmp_path / 'old.json'
    path.write_text(json.dumps({'format': FORMAT_1, 'networks': {'mlnn/paper/nominal': entry}}))
    with pytest.raises(ValueError) as info:
        MLNNObserver(section(weights=str(path)), DT)
    text = str(info.value)
    assert FORMAT_1 in text and 'quad train' in text and 'weights_mismatch: accept' in text
    obs = MLNNObserver(section(weights=str(path), weights_mismatch='accept'), DT)
    assert obs.weights_info['mismatch'] == [
        'an unknown setting (the entry records no provenance)']
    # a format-2 entry without provenance is refused as well
    path2 = weights_file(tmp_path / 'w.json', {'mlnn/paper/nominal': entry})
    with pytest.raises(ValueError, match='records no provenance'):
        MLNNObserver(section(weights=path2), DT)


def test_other_hidden_sizes_are_refused_even_when_accepted(poles_file):
    path, _ = poles_file
    for mismatch in ('refuse', 'accept'):
        with pytest.raises(ValueError) as info:
            MLNNObserver(section(weights=path, hidden_sizes=[4],
                                 weights_mismatch=mismatch), DT)
        text = str(info.value)
        assert 'layer sizes' in text and 'hidden_sizes [3], the configuration has [4]' in text


def test_a_recorded_hidden_size_that_differs_is_refused(tmp_path):
    """An entry whose provenance says other sizes than its network (a hand-made file)."""
    network, entry = small_entry()
    entry['provenance']['hidden_sizes'] = [5]
    path = weights_file(tmp_path / 'w.json', {'mlnn/paper/nominal': entry})
    with pytest.raises(ValueError, match=r'hidden_sizes \[5\], the configuration has \[3\]'):
        MLNNObserver(section(weights=path), DT)


def test_another_prior_or_input_set_is_refused(tmp_path):
    _, entry = small_entry(prior='nominal')
    # an entry filed as prior none that was trained with the nominal prior
    path = weights_file(tmp_path / 'w.json', {'mlnn/paper/none': entry})
    with pytest.raises(ValueError) as info:
        MLNNObserver(section(weights=path, model_prior='none'), DT)
    text = str(info.value)
    assert 'model_prior nominal, the configuration has none' in text
    assert 'nominal_vehicle' in text                  # prior none asks for no vehicle
    _, entry = small_entry(input_set='controls', prior='none')
    entry['inputs'] = list(INPUT_SETS['controls'])
    path = weights_file(tmp_path / 'c.json', {'mlnn/controls/none': entry})
    MLNNObserver(section(weights=path, input_set='controls', model_prior='none'), DT)
    entry['provenance']['input_set'] = 'paper'
    path = weights_file(tmp_path / 'c2.json', {'mlnn/controls/none': entry})
    with pytest.raises(ValueError, match='input_set paper, the configuration has controls'):
        MLNNObserver(section(weights=path, input_set='controls', model_prior='none'), DT)


def test_another_nominal_vehicle_is_refused(poles_file, tmp_path):
    path, _ = poles_file
    heavy = ['vehicle.cases.A.mass=0.7']
    with pytest.raises(ValueError) as info:
        MLNNObserver(section(weights=path, sets=heavy), DT)
    text = str(info.value)
    assert "nominal_vehicle {'mass': 0.65}, the configuration has {'mass': 0.7}" in text
    with pytest.raises(ValueError, match='nominal_vehicle'):
        MLNNObserver(section(weights=path, sets=['vehicle.nominal_case=B']), DT)
    # prior none does not use the model: the vehicle is not compared
    _, entry = small_entry(prior='none')
    path = weights_file(tmp_path / 'n.json', {'mlnn/paper/none': entry})
    MLNNObserver(section(weights=path, model_prior='none', sets=heavy), DT)


def test_shlnn_checks_its_own_entry(tmp_path):
    _, entry = small_entry(kind='shlnn')
    path = weights_file(tmp_path / 'w.json', {'shlnn/paper/nominal': entry})
    SHLNNObserver(section('shlnn', weights=path), DT)
    with pytest.raises(ValueError, match='shlnn: .*observer_poles.*--set shlnn.observer_poles='):
        SHLNNObserver(section('shlnn', weights=path, observer_poles=OTHER_POLES), DT)


@pytest.mark.parametrize('value', ['maybe', 'Accept', True, None])
def test_a_bad_weights_mismatch_is_refused(value):
    with pytest.raises(ValueError, match='weights_mismatch must be one of'):
        MLNNObserver(section(weights='none', weights_mismatch=value), DT)


def test_the_shipped_file_was_trained_at_the_default_configuration():
    """The shipped weights load at the defaults (their provenance is the defaults')."""
    for name, cls in (('mlnn', MLNNObserver), ('shlnn', SHLNNObserver)):
        default = observer_section(cfg_with(), name)
        obs = cls(default, DT)
        assert 'mismatch' not in obs.weights_info
        with pytest.raises(ValueError, match='observer_poles'):
            cls(dict(default, observer_poles=OTHER_POLES), DT)


# -- weights: zero -------------------------------------------------------------------------
def luenberger(poles, y, x0, dt):
    """Eq. (10) with g_hat = 0, per channel: x_pos += dt (x_rate + 2 w e), x_rate += dt (w^2 e),
    e = y - x_pos (psi wrapped)."""
    x = np.array(x0, dtype=float)
    out = []
    for yk in y:
        e = [float(yk[i] - x[2 * i]) for i in range(6)]
        e[5] = math.atan2(math.sin(e[5]), math.cos(e[5]))
        new = x.copy()
        for i, omega in enumerate(poles):
            new[2 * i] = x[2 * i] + dt * (x[2 * i + 1] + (2.0 * omega) * e[i])
            new[2 * i + 1] = x[2 * i + 1] + dt * (0.0 + (omega * omega) * e[i])
        x = new
        out.append(x.copy())
    return np.array(out)


def measurements(steps, seed=5):
    rng = np.random.default_rng(seed)
    t = np.arange(steps) * DT
    path = np.column_stack([np.sin(t), 0.5 * t, 2.0 * t ** 2, 0.1 * np.sin(3 * t),
                            0.05 * np.cos(2 * t), 3.0 + 0.2 * t])     # psi near +pi: wraps
    y = path + rng.normal(0.0, 0.05, path.shape)
    y[:, 5] = np.arctan2(np.sin(y[:, 5]), np.cos(y[:, 5]))     # measured psi in [-pi, pi]
    return y


def test_zero_weights_are_the_luenberger_observer():
    obs = MLNNObserver(section(weights='zero', hidden_sizes=[10, 15, 20, 15],
                               model_prior='none', adapt=False), DT)
    assert obs.weights_info == {'source': 'zero'}
    assert obs.network.sizes == [10, 10, 15, 20, 15, 6]
    assert all(not np.any(a) for a in obs.network.arrays())
    assert np.array_equal(obs.input_mean, np.zeros(10))
    assert np.array_equal(obs.input_scale, np.ones(10))
    y = measurements(400)
    u = hover_control(cfg_with())
    obs.reset(y[0], u)
    got = []
    for yk in y:
        got.append(obs.step(yk, u, DT))
        assert np.array_equal(obs.last_network_output, np.zeros(6))     # g_hat = 0
    x0 = np.zeros(12)
    x0[[0, 2, 4, 6, 8, 10]] = y[0]
    expected = luenberger(POLES, y, x0, DT)
    assert np.max(np.abs(np.array(got) - expected)) <= 1e-12
    assert np.all(np.isfinite(got))


@pytest.mark.parametrize('name, cls', [('mlnn', MLNNObserver), ('shlnn', SHLNNObserver)])
@pytest.mark.parametrize('prior', ['nominal', 'none'])
def test_zero_weights_step_finite_and_learn_with_adapt(name, cls, prior):
    obs = cls(observer_section(cfg_with(), name, weights='zero', model_prior=prior,
                               adapt=True, rate_scale=0.01), DT)
    y = measurements(300, seed=7)
    u = hover_control(cfg_with())
    obs.reset(y[0], u)
    for yk in y:
        assert np.all(np.isfinite(obs.step(yk, u, DT)))
    assert obs.network.is_finite() and obs.counts['nan_resets'] == 0
    assert any(np.any(a) for a in obs.network.arrays())                 # it learnt
    diagnostics = obs.diagnostics()
    assert all(math.isfinite(v) for v in diagnostics.values())


def test_zero_weights_with_the_nominal_prior_add_only_f_nom():
    obs = MLNNObserver(section(weights='zero', adapt=False), DT)
    y = measurements(50)
    u = hover_control(cfg_with())
    obs.reset(y[0], u)
    for yk in y:
        assert np.all(np.isfinite(obs.step(yk, u, DT)))
        assert np.array_equal(obs.last_network_output, np.zeros(6))
