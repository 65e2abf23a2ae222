"""The plant against its golden open-loop data (tests/data/golden, issue 12).

tests/data/golden/make_golden.py froze the plant as it was before the faster kernels of
issue 12: for each case it stored the rotor command applied at each step and every sample
the plant returned (row 0 = the reset sample). Here the plant is rebuilt from the stored
configuration and replayed open loop on those commands; every step's outputs must agree
within 1e-12 (relative to max(1, |value|)), and whether they are bit-identical is printed
(run with -s to see it) and recorded in the test's user properties.
"""
from __future__ import annotations

import copy

import numpy as np
import pytest
from goldenutil import CASES, assert_matches_golden, load_case

from quad_plant.params import initial_rotor_speeds
from quad_plant.plant import Plant

KEYS = ('state', 'measurement', 'wind', 'rotor_speeds', 'thrusts')


def replay(cfg: dict, rotor_cmd: np.ndarray) -> dict:
    """The plant open loop on the stored commands: {key: (n, ...) array of the samples}."""
    plant = Plant(cfg)
    samples = [plant.reset(initial_rotor_speeds(cfg))]
    for k in range(len(rotor_cmd) - 1):
        sample = plant.step(rotor_cmd[k])
        assert sample.k == k + 1
        assert sample.violation is None, f'step {k + 1}: {sample.violation}'
        samples.append(sample)
    for sample in samples:
        assert sample.state.shape == (12,) and sample.measurement.shape == (6,)
        assert sample.wind.shape == (3,)
        assert sample.rotor_speeds.shape == (4,) and sample.thrusts.shape == (4,)
        for key in KEYS:
            assert getattr(sample, key).dtype == np.float64
    return {key: np.array([getattr(s, key) for s in samples]) for key in KEYS}


@pytest.mark.parametrize('case', CASES)
def test_plant_matches_golden(case, record_property):
    cfg, golden = load_case(case)
    out = replay(cfg, golden['plant_rotor_cmd'])
    assert_matches_golden(f'case {case} plant', {f'plant_{k}': out[k] for k in KEYS}, golden,
                          record_property)


# --------------------------------------------------------------------------------------
# The scalar kernels against the formulas they replace, bit for bit, off the golden path
# --------------------------------------------------------------------------------------
def reference_unmix(U, p):
    """quad_plant.mixing.unmix as it was written with numpy (before issue 12)."""
    U1, U2, U3, U4 = (float(u) for u in U)
    quarter = U1 / (4.0 * p.b)
    yaw = U4 / (4.0 * p.d)
    s = np.array([quarter - U3 / (2.0 * p.b) - yaw, quarter - U2 / (2.0 * p.b) + yaw,
                  quarter + U3 / (2.0 * p.b) - yaw, quarter + U2 / (2.0 * p.b) + yaw])
    return np.sqrt(np.clip(s, p.rotor_speed_min ** 2, p.rotor_speed_max ** 2))


def test_scalar_mixing_matches_numpy_bit_for_bit():
    from quad_plant.mixing import mix, mix_values, unmix, unmix_values
    from quad_plant.params import vehicle_params
    cfg, _ = load_case('A')
    rng = np.random.default_rng(12)
    for case in ('A', 'B', 'C'):
        p = vehicle_params(cfg['vehicle'], case)
        hover = mix(np.full(4, p.hover_rotor_speed), p)
        for _ in range(2000):
            U = hover * rng.uniform(-3.0, 3.0, 4) + rng.normal(0.0, 1.0, 4)
            expected = reference_unmix(U, p)
            np.testing.assert_array_equal(unmix(U, p), expected)
            np.testing.assert_array_equal(np.array(unmix_values(*U.tolist(), p)), expected)
            omega = rng.uniform(0.0, p.rotor_speed_max, 4)
            np.testing.assert_array_equal(np.array(mix_values(*omega.tolist(), p)), mix(omega, p))
        for special in ([np.nan, 0.0, 0.0, 0.0], [np.inf, 0.0, 0.0, 0.0],
                        [-np.inf, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0], [-0.0, -0.0, 0.0, 0.0]):
            np.testing.assert_array_equal(unmix(special, p), reference_unmix(special, p))


@pytest.mark.parametrize('injection', ['acceleration', 'drag'])
@pytest.mark.parametrize('time_constant', [0.02, 0.0])
def test_plant_rates_match_eq1_bit_for_bit(injection, time_constant):
    """Plant._rates (eq. (1) written out with precomputed parameter combinations, the gust,
    the lag) against quad_plant.dynamics.accelerations + mixing.mix on random points."""
    from quad_plant.dynamics import accelerations
    from quad_plant.mixing import gyro_speed, mix
    cfg, _ = load_case('A')
    cfg = copy.deepcopy(cfg)
    cfg['plant']['wind']['injection'] = injection
    cfg['plant']['actuator']['time_constant_s'] = time_constant
    plant = Plant(cfg)
    plant.reset(initial_rotor_speeds(cfg))
    p = plant.params
    kw = plant.wind_gain
    rng = np.random.default_rng(3)
    for _ in range(2000):
        x = rng.normal(0.0, 1.0, 12)
        omega = rng.uniform(p.rotor_speed_min, p.rotor_speed_max, 4)
        cmd = tuple(rng.uniform(p.rotor_speed_min, p.rotor_speed_max, 4).tolist())
        plant._draw_wind()
        wx, wy, wz = plant._wind
        got = plant._rates(*x[[1, 3, 5]].tolist(), *x[6:].tolist(), *omega.tolist(), cmd)
        xdd, ydd, zdd, phidd, thetadd, psidd = accelerations(x.tolist(), *mix(omega, p).tolist(),
                                                             gyro_speed(omega), p)
        if injection == 'acceleration':
            xdd, ydd, zdd = xdd + kw * wx, ydd + kw * wy, zdd + kw * wz
        else:
            xdd, ydd, zdd = xdd + kw * (wx - x[1]), ydd + kw * (wy - x[3]), zdd + kw * (wz - x[5])
        if time_constant > 0:
            lag = [(c - o) / time_constant for c, o in zip(cmd, omega.tolist())]
        else:
            lag = [0.0] * 4
        assert got == (xdd, ydd, zdd, phidd, thetadd, psidd, *lag)
