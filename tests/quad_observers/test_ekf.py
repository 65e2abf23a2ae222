"""Tests of the extended Kalman filter observer (quad_observers.ekf), no ROS, on the cores' own
defaults (quad_plant's and quad_observers' default_config): the model and its Jacobian, the
psi innovation, configuration errors. The filter on a recorded in-process flight (accuracy,
NIS, hold phase, the numerical guard): tests/integration/test_ekf_flight.py.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from coreconfig import configure, hover_control, observer_section

from quad_observers.ekf import ExtendedKalmanFilter, nominal_step, nominal_step_jacobian
from quad_observers.registry import default_config as observer_defaults
from quad_plant.dynamics import state_derivative
from quad_plant.mixing import gyro_speed, mix, unmix
from quad_plant.params import default_config as plant_defaults
from quad_plant.params import vehicle_params

RATE_HZ = 200.0
DT = 1.0 / RATE_HZ


def core_config() -> dict:
    """The plant's and the observers' defaults, case A, seed 1, at RATE_HZ."""
    return configure(plant_defaults(), observer_defaults(), case='A', seed=1, rate_hz=RATE_HZ)


def ekf_config(cfg: dict, **overrides) -> dict:
    """The `ekf` section as the host builds it (vehicle, rate_hz, sensor added), overridden."""
    return observer_section(cfg, 'ekf', **overrides)


# --------------------------------------------------------------------------------------
# Model and Jacobian
# --------------------------------------------------------------------------------------
def random_states(count: int, seed: int = 3):
    rng = np.random.default_rng(seed)
    p = vehicle_params(core_config()['vehicle'])
    for _ in range(count):
        x = rng.uniform(-2.0, 2.0, 12)
        x[[6, 8]] = rng.uniform(-0.6, 0.6, 2)
        x[10] = rng.uniform(-3.0, 3.0)
        rotor = p.hover_rotor_speed * rng.uniform(0.8, 1.2, 4)
        U = mix(rotor, p)
        yield x, U, gyro_speed(unmix(U, p)), p


def test_nominal_step_is_euler_step_of_eq3():
    for x, U, gyro, p in random_states(5):
        expected = x + DT * state_derivative(x, U, gyro, p)
        np.testing.assert_allclose(nominal_step(x, U, gyro, p, DT), expected, rtol=0, atol=1e-14)


def test_jacobian_matches_central_finite_differences():
    h = 1e-6
    for x, U, gyro, p in random_states(20):
        analytic = nominal_step_jacobian(x, U, gyro, p, DT)
        numeric = np.empty((12, 12))
        for j in range(12):
            step = np.zeros(12)
            step[j] = h
            numeric[:, j] = (nominal_step(x + step, U, gyro, p, DT)
                             - nominal_step(x - step, U, gyro, p, DT)) / (2.0 * h)
        # 1e-6 relative, with an absolute floor far below the smallest non-zero entry
        # (dt Jr Omega / Ix ~ 1e-4) for the entries that are exactly zero.
        np.testing.assert_allclose(analytic, numeric, rtol=1e-6, atol=1e-9)
        assert np.count_nonzero(np.abs(analytic - np.eye(12)) > 1e-12) >= 12


def test_psi_innovation_is_wrapped():
    """A psi measurement that crossed +-pi (the same heading, 0.01 rad further) moves the
    estimate by about 0.01 rad, not by 2 pi."""
    cfg = core_config()
    hover = hover_control(cfg)
    ekf = ExtendedKalmanFilter(ekf_config(cfg), DT)
    y = np.array([0.0, 0.0, 0.0, 0.0, 0.0, math.pi - 0.005])
    ekf.reset(y, hover)
    ekf.step(y, hover, DT)
    y[5] = -math.pi + 0.005
    estimate = ekf.step(y, hover, DT)
    assert abs(estimate[10] - (math.pi - 0.005)) < 0.02, estimate[10]    # no 2 pi jump
    assert abs(estimate[11]) < 5.0, estimate[11]                          # nor a rate spike


# --------------------------------------------------------------------------------------
# Configuration
# --------------------------------------------------------------------------------------
BAD_VALUES = [
    ('process_noise_accel', [1.0] * 5),
    ('process_noise_accel', [1.0, 1.0, 1.0, 1.0, 1.0, -1.0]),
    ('process_noise_pos', [math.nan] * 6),
    ('process_noise_pos', 'small'),
    ('initial_std_pos', [0.0] * 6),
    ('initial_std_rate', [1.0] * 7),
    ('extra_measurement_variance', 0.0),
    ('extra_measurement_variance', 'tiny'),
    ('noise_model', 'pink'),
    ('rate_hz', -200.0),
]


@pytest.mark.parametrize('key, value', BAD_VALUES)
def test_bad_config_raises_value_error_naming_the_key(key, value):
    config = ekf_config(core_config(), **{key: value})
    with pytest.raises(ValueError, match=key):
        ExtendedKalmanFilter(config, DT)


@pytest.mark.parametrize('key, value', [('variance', [0.01] * 5), ('hold_s', 0.0123),
                                        ('enabled', 'yes')])
def test_bad_sensor_section_raises_value_error_naming_the_key(key, value):
    config = ekf_config(core_config())
    config['sensor'] = dict(config['sensor'], **{key: value})
    with pytest.raises(ValueError, match=f'sensor.{key}'):
        ExtendedKalmanFilter(config, DT)


def test_missing_key_is_named():
    config = ekf_config(core_config())
    del config['process_noise_accel']
    with pytest.raises(ValueError, match='process_noise_accel is missing'):
        ExtendedKalmanFilter(config, DT)
