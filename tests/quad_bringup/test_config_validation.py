"""Every configuration error is a clear ConfigError at resolve time (what `quad fly` turns
into exit code 2), never a node dying at start-up: unknown keys, wrong types, out-of-range
gains, rates that do not divide the delay or the noise hold."""
from __future__ import annotations

import pytest

from quad_bringup.config import ConfigError, resolve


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
