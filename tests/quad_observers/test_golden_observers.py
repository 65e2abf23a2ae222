"""The observer cores against the golden open-loop data (docs/testing.md "Numerics: golden
data", issue 12): each core is stepped through ObserverHost exactly as
tests/data/golden/make_golden.py did, on the recorded y_k and u_{k-1}, and every step's raw
estimate is compared with the one the implementation before the faster kernels gave.

The tolerance is the issue's: |difference| <= 1e-12 max(1, |golden|) at every step and
component (the kernels are meant to be bit-identical; the test also records whether they are).
"""
from __future__ import annotations

import numpy as np
import pytest
from goldenutil import CASES, assert_matches_golden, load_case

from quad_observers.host import ObserverHost
from quad_observers.registry import load_class, observer_config
from quad_plant.mixing import mix
from quad_plant.params import initial_rotor_speeds, vehicle_params

OBSERVERS = ('mlnn', 'shlnn', 'ekf', 'smo')


def replay(cfg: dict, name: str, y: np.ndarray, u_prev: np.ndarray) -> np.ndarray:
    """The core `name` stepped open loop on y_k, u_{k-1} (as make_golden.py did)."""
    dt = 1.0 / float(cfg['run']['rate_hz'])
    hover = mix(initial_rotor_speeds(cfg), vehicle_params(cfg['vehicle']))
    host = ObserverHost(load_class(name)(observer_config(cfg, name), dt), hover, dt)
    estimates = []
    for k in range(len(y)):
        result = host.step(k, y[k], u_prev[k])
        assert result.estimate is not None, (name, k, result.guard)
        estimates.append(result.estimate)
    return np.array(estimates)


@pytest.mark.parametrize('case', CASES)
@pytest.mark.parametrize('name', OBSERVERS)
def test_core_reproduces_the_golden_estimates_step_by_step(case, name, record_property):
    cfg, golden = load_case(case)
    got = replay(cfg, name, golden['observer_y'], golden['observer_u_prev'])
    assert_matches_golden(f'case {case} {name}', {f'observer_{name}': got}, golden,
                          record_property)


def test_commanded_gyro_speed_is_gyro_speed_of_unmix_bit_for_bit():
    """The observers' inlined Omega(U), the kernel quad_plant.mixing.commanded_gyro_speed."""
    from quad_plant.dynamics import model_vector
    from quad_plant.mixing import commanded_gyro_speed, gyro_speed, unmix
    cfg, _ = load_case('A')
    p = vehicle_params(cfg['vehicle'])
    hover = mix(initial_rotor_speeds(cfg), p)
    rng = np.random.default_rng(12)
    model = model_vector(p)
    # around hover, and far enough out that rotors saturate at both limits
    for scale in (0.01, 0.3, 3.0, 100.0):
        for _ in range(500):
            U = hover * (1.0 + scale * rng.normal(size=4)) + scale * rng.normal(size=4)
            assert commanded_gyro_speed(*U.tolist(), model) == gyro_speed(unmix(U, p))


def test_check_vector_still_rejects_only_non_finite_values():
    from quad_observers.base import ObserverInputError, check_vector
    big = np.full(6, 1e308)                      # finite, but its sum overflows
    assert check_vector('y', big, 6) is big
    for bad in (np.inf, -np.inf, np.nan):
        value = np.zeros(6)
        value[3] = bad
        with pytest.raises(ObserverInputError, match='y must be finite'):
            check_vector('y', value, 6)
    with pytest.raises(ObserverInputError, match=r'must have shape \(4,\)'):
        check_vector('u_prev', np.zeros(3), 4)
