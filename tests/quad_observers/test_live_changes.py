"""Live changes of an observer's or the controller's gains (the reconfigure hook,
quad_observers.base; docs/configuration.md "ROS parameters"): validated as the
configuration is, all or nothing, and afterwards the core is the one the new configuration
builds (what depends on a value recomputed: an MLNN pole change changes G_M and S)."""
import numpy as np
import pytest

from coreconfig import configure, hover_control, observer_section
from quad_msgs_py.parameters import LiveChangeRefused
from quad_observers.base import Observer, live_keys_of, reconfigure
from quad_observers.nn_observer import structure_matrices
from quad_observers.registry import default_config as observer_defaults, load_class
from quad_plant.params import default_config as plant_defaults
from quad_smc.controller import SlidingModeController, controller_model, default_config as smc_defaults

DT = 0.005
CFG = configure(plant_defaults(), smc_defaults(), observer_defaults())

#: (observer, a live change, the attributes it must set as a fresh core of the new config)
CHANGES = [
    ('smo', {'k2': [0.7, 0.7, 0.7, 0.4, 0.4, 0.4], 'l1': [9.0] * 6}, ('k2', 'l1', 'l2', 'eps')),
    ('mlnn', {'observer_poles': [6.0, 6.0, 6.0, 2.5, 2.5, 2.5], 'rate_scale': 0.002},
     ('poles', 'F', 'S', '_f1', '_f2', '_S_T', 'beta', 'eta', 'radius')),
    ('shlnn', {'max_weight_drift': 2.0, 'max_output': [10.0] * 6},
     ('radius', 'max_output', '_max_output')),
    ('ekf', {'process_noise_accel': [2.0, 2.0, 1.0, 0.2, 0.2, 0.02],
             'extra_measurement_variance': 1e-9}, ('q_rows', 'R', '_R_diagonal')),
]


def _core(name, **changes):
    return load_class(name)(observer_section(CFG, name, **changes), DT)


def _fly(core, steps, y0):
    core.reset(y0, hover_control(CFG))
    rng = np.random.default_rng(3)
    out = []
    for _ in range(steps):
        out.append(core.step(y0 + 0.01 * rng.standard_normal(6), hover_control(CFG), DT))
    return np.array(out)


@pytest.mark.parametrize('name, change, attributes', CHANGES)
def test_a_live_change_gives_the_core_of_the_new_configuration(name, change, attributes):
    core = _core(name)
    y0 = np.array([0.1, -0.2, 0.05, 0.01, -0.02, 0.03])
    _fly(core, 50, y0)
    state = np.array(core.x, dtype=float).copy()
    reconfigure(core, change)
    # (a fresh neural observer at other poles would refuse the shipped weights, trained at
    # the default poles: a live change is not checked, issue 24)
    accept = {'weights_mismatch': 'accept'} if name in ('mlnn', 'shlnn') else {}
    fresh = _core(name, **change, **accept)
    for attribute in attributes:
        np.testing.assert_array_equal(np.asarray(getattr(core, attribute), dtype=float),
                                      np.asarray(getattr(fresh, attribute), dtype=float),
                                      err_msg=attribute)
    np.testing.assert_array_equal(np.array(core.x, dtype=float), state)   # the state stays
    assert {k: core.config[k] for k in change} == change
    core.step(y0, hover_control(CFG), DT)                                 # and it steps on


def test_a_pole_change_recomputes_g_m_and_its_inverse():
    core = _core('mlnn')
    poles = [8.0, 8.0, 8.0, 4.0, 4.0, 4.0]
    reconfigure(core, {'observer_poles': poles})
    A, B, C, F, S = structure_matrices(poles)
    np.testing.assert_array_equal(core.S, C @ np.linalg.solve(A - F @ C, B))   # eq. (15)
    np.testing.assert_array_equal(core.F, F)


@pytest.mark.parametrize('name, change, words', [
    ('smo', {'k2': [-1.0] * 6}, 'non-negative'),
    ('smo', {'k2': [0.5] * 5}, '6 numbers'),
    ('smo', {'boundary_layer': [0.0] * 6}, 'positive'),
    ('mlnn', {'observer_poles': [1.0, 1.0, 1.0, 1.0, 1.0, -1.0]}, 'positive'),
    ('mlnn', {'hidden_sizes': [5]}, 'cannot change in flight'),
    ('mlnn', {'weights': 'none'}, 'cannot change in flight'),
    ('ekf', {'noise_model': 'white'}, 'cannot change in flight'),
    ('ekf', {'process_noise_pos': [float('nan')] * 6}, 'finite'),
])
def test_a_bad_live_change_is_refused_and_changes_nothing(name, change, words):
    core = _core(name)
    y0 = np.zeros(6)
    before = _fly(_core(name), 20, y0)
    with pytest.raises(LiveChangeRefused if 'flight' in words else ValueError, match=words):
        reconfigure(core, change)
    np.testing.assert_array_equal(_fly(core, 20, y0), before)   # the same core as before
    assert all(core.config[k] == CFG[name][k] for k in change)


def test_live_keys_and_the_hookless_class():
    assert live_keys_of(load_class('smo')) == ('l1', 'l2', 'k1', 'k2', 'boundary_layer')
    assert 'hidden_sizes' not in live_keys_of(load_class('mlnn'))

    class Plain(Observer):                      # derives the hook, lists no live keys
        def _reset(self, y0, u0):
            pass

    class Foreign:                              # no hook at all
        def reset(self, y0, u0):
            pass

        def step(self, y, u, dt):
            return np.zeros(12)
    assert live_keys_of(Plain) == () and live_keys_of(Foreign) == ()
    with pytest.raises(LiveChangeRefused, match='takes no live changes'):
        reconfigure(Plain({'name': 'plain', 'tau': 1.0}, DT), {'tau': 2.0})
    with pytest.raises(LiveChangeRefused, match='has no reconfigure hook'):
        reconfigure(Foreign(), {'tau': 2.0})


def test_controller_gains_change_in_flight_and_bad_ones_are_refused():
    ctrl = CFG['controller']
    core = SlidingModeController(ctrl, controller_model(CFG), DT)
    x = np.zeros(12)
    for k in range(30):
        core.step(k * DT, x)
    integral = list(core.integral)
    core.reconfigure({'kp': [0.02, 0.004, 5.0, 0.03, 0.03, 0.0002], 'max_tilt_rad': 0.25})
    fresh = SlidingModeController({**ctrl, 'kp': [0.02, 0.004, 5.0, 0.03, 0.03, 0.0002],
                                   'max_tilt_rad': 0.25}, controller_model(CFG), DT)
    for attribute in ('kp', 'kd', 'ks', 'boundary', 'max_tilt', '_min_tilt_cos', '_sin_max_tilt'):
        assert getattr(core, attribute) == getattr(fresh, attribute), attribute
    assert core.integral == integral                        # the integrators keep their state
    for bad, words in (({'ks': [1.0] * 5}, '6 non-negative'), ({'max_tilt_rad': 2.0}, 'pi/2'),
                       ({'reference': {}}, 'cannot change in flight'),
                       ({'boundary_layer': [0.0] * 6}, 'positive')):
        with pytest.raises(ValueError, match=words):
            core.reconfigure(bad)
    assert core.kp == fresh.kp and core.max_tilt == 0.25
