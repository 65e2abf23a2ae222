"""Every configuration error is a clear ConfigError at resolve time (what `quad fly` turns
into exit code 2), never a node dying at start-up: unknown keys, wrong types, out-of-range
gains, rates that do not divide the delay or the noise hold."""
from __future__ import annotations

import pytest

from quad_bringup.config import ConfigError, resolve
from quad_observers.weights import file_sha256, shipped_path
from quad_plant.noise import hold_steps_for
from quad_plant.plant import Plant


@pytest.mark.parametrize('assignment, words', [
    ('plant.actuatr.delay_s=0.1', "unknown configuration key 'plant.actuatr'"),
    ('ekf.q_scale=-1', "unknown configuration key 'ekf.q_scale'"),
    ('run.duration_s=abc', 'run.duration_s: expected float'),
    ('run.rate_hz=-5', 'run.rate_hz must be a positive number'),
    ('run.rate_hz=300', 'plant.actuator.delay_s'),                  # 7.5 steps
    ('plant.noise.hold_s=0.0123', 'plant.noise.hold_s'),           # 2.46 steps
    ('run.timeout_s=0', 'run.timeout_s must be positive'),
    ('run.recorder_window_steps=-3', 'run.recorder_window_steps'),
    ('controller.kp=[-1,1,1,1,1,1]', 'controller.kp must be 6 non-negative'),
    ('controller.kp=[1,1]', 'controller.kp must be 6'),
    ('controller.ks=[.nan,1,1,1,1,1]', 'controller.ks'),
    ('controller.fallback_timeout_s=-1', 'controller.fallback_timeout_s'),
    ('controller.fallback_order=[Bad-Name]', 'controller.fallback_order'),
    ('controller.feedback=nosuch', 'controller.feedback'),
    ('smo.k2=[-1,1,1,1,1,1]', 'smo.k2'),
    ('plant.wind.gain=-1', 'plant.wind.gain'),
    ('plant.wind.w20_kt=-3', 'wind speed'),
    ('plant.noise.variance=[1,1]', 'plant.noise.variance'),
    ('plant.envelope.max_tilt_rad=-1', 'plant.envelope.max_tilt_rad'),
    ('plant.substeps=0', 'plant.substeps'),
    ('run.seed=-1', 'run.seed'),
])
def test_bad_values_are_configuration_errors(assignment, words):
    with pytest.raises(ConfigError, match=None) as info:
        resolve(sets=[assignment])
    assert words in str(info.value), str(info.value)


# --------------------------------------------------------------------------------------
# The plant's keys (what protects quad_plant's Plant)
# --------------------------------------------------------------------------------------
def test_delay_not_whole_number_of_steps_is_rejected():
    with pytest.raises(ConfigError, match=r'plant\.actuator\.delay_s.*whole number of steps'):
        resolve(sets=['plant.actuator.delay_s=0.0123'])          # 2.46 steps at 200 Hz
    # A whole number of steps at another rate is accepted (0.025 s at 400 Hz = 10 steps).
    cfg = resolve(sets=['run.rate_hz=400'])
    assert Plant(cfg).delay_steps == 10


def test_noise_hold_not_divided_by_rate_is_rejected():
    with pytest.raises(ConfigError, match=r'plant\.noise\.hold_s.*whole number of steps'):
        resolve(sets=['run.rate_hz=333', 'plant.actuator.delay_s=0.0'])   # 33.3 steps
    with pytest.raises(ConfigError, match=r'plant\.noise\.hold_s'):
        resolve(sets=['plant.noise.hold_s=0.0123'])
    resolve(sets=['run.rate_hz=400'])                             # 0.1 s = 40 steps: accepted
    assert hold_steps_for(0.1, 400.0) == 40
    with pytest.raises(ValueError, match='whole number of steps'):
        hold_steps_for(0.1, 333.0)


@pytest.mark.parametrize('key', ['plant.actuator.dealy_s', 'controller.reference.z_m',
                                 'plant.substep'])
def test_unknown_set_key_is_rejected_by_name(key):
    with pytest.raises(ConfigError) as info:
        resolve(sets=[f'{key}=0.01'])
    assert key in str(info.value)


def test_unknown_key_inside_existing_case_is_rejected():
    with pytest.raises(ConfigError, match='mas'):
        resolve(sets=['vehicle.cases.A.mas=2.0'])


def test_incomplete_new_case_is_a_config_error():
    with pytest.raises(ConfigError, match='Ix'):
        resolve(sets=['vehicle.cases.D.mass=1.0'])


# --------------------------------------------------------------------------------------
# The controller's and the observers' keys
# --------------------------------------------------------------------------------------
def test_controller_boundary_layer_is_checked_at_configuration_time():
    """The controller refuses a boundary layer of 0 (tests/quad_smc/test_controller.py,
    test_boundary_layer_must_be_positive); so does the configuration."""
    with pytest.raises(ValueError, match='boundary_layer'):
        resolve(sets=['plant.wind.enabled=false', 'plant.noise.enabled=false',
                      'controller.feedback=truth', 'run.truth_oracle=true', 'run.observers=[smo]',
                      'controller.boundary_layer=[1, 1, 0.0, 1, 1, 1]'])


def test_configuration_pins_the_weights_hash_and_refuses_training_seeds(tmp_path):
    cfg = resolve(sets=['run.observers=[mlnn,smo]', 'controller.feedback=mlnn'])
    assert cfg['mlnn']['weights_sha256'] == file_sha256(shipped_path())
    with pytest.raises(ConfigError, match=r'reserved: training data \[1,000,000, 2,000,000\)'):
        resolve(seed=1_000_001)
    with pytest.raises(ConfigError, match='file not found'):
        resolve(sets=['run.observers=[mlnn]', 'controller.feedback=mlnn',
                      f'mlnn.weights={tmp_path / "nope.json"}'])


@pytest.mark.parametrize('seed', [1_000_000, 1_999_999, 2_000_000, 2_999_999, 3_000_000, -1])
def test_run_seeds_refuse_the_training_and_tuning_ranges(seed):
    with pytest.raises(ConfigError, match=r'run.seed must be an integer in \[0, 1,000,000\)'):
        resolve(seed=seed)
    assert resolve(seed=999_999)['run']['seed'] == 999_999


def test_training_seeds_stay_in_their_range():
    with pytest.raises(ConfigError, match=r'training.seeds must be an integer in \[1,000,000'):
        resolve(sets=['training.seeds=[1000001, 2000001]'])
    with pytest.raises(ConfigError, match='training.small.validation_seeds'):
        resolve(sets=['training.small.validation_seeds=[5]'])


@pytest.mark.parametrize('sets, words', [
    (['mlnn.hidden_sizes=[10,15]'], 'layer sizes'),
    (['ekf.noise_model=bogus'], 'noise_model'),
    (['smo.l1=[1,2]'], 'smo.l1'),
])
def test_bad_observer_sections_are_configuration_errors(sets, words):
    with pytest.raises(ConfigError, match=words):
        resolve(sets=sets)
