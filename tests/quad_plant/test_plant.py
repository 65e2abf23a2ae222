"""Tests of the simulated vehicle (quad_plant: params, mixing, dynamics, plant, noise), on
quad_plant's own defaults (quad_plant.params.default_config). The configuration checks that
protect it (quad_bringup.config.resolve): tests/quad_bringup/test_config_validation.py.

Expected values are derived here from the physics (eq. 1-3 of Akhtar et al. 2024, the
Bouabdallah mixing of paper-decisions.md "Plant") and from the configured numbers, never
from running the code under test. State order, eq. (2):
    [x, xd, y, yd, z, zd, phi, phid, theta, thetad, psi, psid]
      0   1  2   3  4   5   6    7     8      9      10   11
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from coreconfig import configure

from quad_plant.dynamics import MEASURED_INDICES, accelerations
from quad_plant.mixing import gyro_speed, mix, mixing_matrix, unmix
from quad_plant.params import VehicleParams, default_config, random_stream, vehicle_params
from quad_plant.plant import Plant

RATE_HZ = 200.0
DT = 1.0 / RATE_HZ

# Hover speeds quoted in paper-decisions.md (m g = 4 b Omega^2, Table 2 columns).
QUOTED_HOVER = {'A': 226.0, 'B': 345.0, 'C': 376.0}


def quiet_config(*sets: str) -> dict:
    """The plant's defaults without wind and noise, starting at x = y = 0; then `sets`."""
    return configure(default_config(), rate_hz=RATE_HZ,
                     sets=['plant.wind.enabled=false', 'plant.noise.enabled=false',
                           'plant.initial.xy_halfwidth_m=0', *sets])


def case_numbers(cfg: dict, case: str) -> dict:
    """The raw configured numbers of a case (not through VehicleParams)."""
    c = dict(cfg['vehicle']['cases'][case])
    c.update(l=cfg['vehicle']['arm_length'], Jr=cfg['vehicle']['rotor_inertia'],
             g=cfg['vehicle']['gravity'])
    return c


def hover_speed(c: dict) -> float:
    return math.sqrt(c['mass'] * c['g'] / (4.0 * c['b']))


def fly_open_loop(plant: Plant, commands) -> list:
    """Samples 1..N for the rotor commands applied at steps 0..N-1."""
    return [plant.step(cmd) for cmd in commands]


# --------------------------------------------------------------------------------------
# Hover equilibrium
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize('case', ['A', 'B', 'C'])
def test_hover_rotor_speed_per_case(case):
    cfg = quiet_config()
    c = case_numbers(cfg, case)
    expected = hover_speed(c)
    # The notes' rounded values (226, 345, 376 rad/s): 225.7, 345.1, 375.5.
    assert abs(expected - QUOTED_HOVER[case]) < 1.0
    p = vehicle_params(cfg['vehicle'], case)
    assert p.hover_rotor_speed == pytest.approx(expected, rel=1e-12)
    # The hover speed is inside the configured limits (B and C must not be grounded).
    assert p.rotor_speed_min < expected < p.rotor_speed_max
    # Four rotors at hover produce exactly the weight.
    assert mix(np.full(4, expected), p)[0] == pytest.approx(c['mass'] * c['g'], rel=1e-12)


@pytest.mark.parametrize('case', ['A', 'B', 'C'])
def test_hover_equilibrium_holds_for_two_seconds(case):
    cfg = quiet_config('plant.initial.z_m=1.0')
    omega = hover_speed(case_numbers(cfg, case))
    plant = Plant(cfg, case=case)
    first = plant.reset(np.full(4, omega))
    expected = np.zeros(12)
    expected[4] = 1.0
    np.testing.assert_array_equal(first.state, expected)
    samples = fly_open_loop(plant, [np.full(4, omega)] * int(2.0 / DT))
    states = np.array([s.state for s in samples])
    # Exact equilibrium: only floating-point rounding of -g + 4 b Omega^2 / m remains
    # (|zdd| ~ 1e-15 m/s^2 -> ~1e-15 m over 2 s). Tolerances: 1e-9 m, 1e-9 m/s, 1e-12 rad.
    assert np.max(np.abs(states[:, 4] - 1.0)) < 1e-9
    assert np.max(np.abs(states[:, 5])) < 1e-9
    assert np.max(np.abs(states[:, [0, 1, 2, 3]])) < 1e-9
    assert np.max(np.abs(states[:, 6:])) < 1e-12
    assert all(s.violation is None for s in samples)
    np.testing.assert_allclose(samples[-1].rotor_speeds, omega, rtol=1e-12)


# --------------------------------------------------------------------------------------
# Free fall and ground contact
# --------------------------------------------------------------------------------------
def test_free_fall_then_rest_on_ground():
    cfg = quiet_config('plant.initial.z_m=10.0')
    g = cfg['vehicle']['gravity']
    plant = Plant(cfg)
    plant.reset(np.zeros(4))
    n = int(3.0 / DT)
    samples = fly_open_loop(plant, [np.zeros(4)] * n)
    t = DT * np.arange(1, n + 1)
    z = np.array([s.state[4] for s in samples])
    zd = np.array([s.state[5] for s in samples])
    t_ground = math.sqrt(2 * 10.0 / g)            # 1.428 s
    falling = t < t_ground - 0.01
    # Constant acceleration: RK4 is exact for a quadratic, so only rounding remains.
    np.testing.assert_allclose(z[falling], 10.0 - 0.5 * g * t[falling] ** 2, atol=1e-9)
    np.testing.assert_allclose(zd[falling], -g * t[falling], atol=1e-9)
    # Contact: never below the ground, and at rest from the first step after impact on.
    assert z.min() >= 0.0
    landed = t > t_ground + 2 * DT
    assert np.all(z[landed] == 0.0)
    assert np.all(zd[landed] == 0.0)
    # No sliding and no spurious rotation: x, y, attitude untouched.
    states = np.array([s.state for s in samples])
    assert np.max(np.abs(states[:, [0, 1, 2, 3, 6, 7, 8, 9, 10, 11]])) == 0.0


# --------------------------------------------------------------------------------------
# Mixing
# --------------------------------------------------------------------------------------
# Expected signs of (U2, U3, U4) when rotor i alone runs faster than hover, from
# U2 = b (O4^2 - O2^2), U3 = b (O3^2 - O1^2), U4 = d (O2^2 + O4^2 - O1^2 - O3^2).
RAISED_ROTOR_SIGNS = {0: (0, -1, -1), 1: (-1, 0, +1), 2: (0, +1, -1), 3: (+1, 0, +1)}


@pytest.mark.parametrize('rotor', [0, 1, 2, 3])
def test_single_rotor_raised_signs_of_U_and_angular_accelerations(rotor):
    cfg = quiet_config('plant.initial.z_m=5.0', 'plant.actuator.delay_s=0.0',
                       'plant.actuator.time_constant_s=0.0')
    c = case_numbers(cfg, 'A')
    hover = hover_speed(c)
    omega = np.full(4, hover)
    omega[rotor] *= 1.1
    p = vehicle_params(cfg['vehicle'], 'A')
    U = mix(omega, p)
    q = omega ** 2
    expected_U = np.array([c['b'] * q.sum(), c['b'] * (q[3] - q[1]), c['b'] * (q[2] - q[0]),
                           c['d'] * (q[1] + q[3] - q[0] - q[2])])
    np.testing.assert_allclose(U, expected_U, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(mixing_matrix(p) @ q, U, rtol=1e-12, atol=1e-15)
    assert U[0] > c['mass'] * c['g']
    signs = tuple(int(np.sign(round(u / abs(U).max(), 12))) for u in U[1:])
    assert signs == RAISED_ROTOR_SIGNS[rotor]

    # Plant torques l U2 / Ix, l U3 / Iy, U4 / Iz (dynamics, at zero body rates: exact).
    x = np.zeros(12)
    acc = accelerations(x, *U, gyro_speed(omega), p)
    expected_acc = (c['l'] * U[1] / c['Ix'], c['l'] * U[2] / c['Iy'], U[3] / c['Iz'])
    np.testing.assert_allclose(acc[3:], expected_acc, rtol=1e-12, atol=1e-12)

    # The plant integrates the same: after one 5 ms step the rates are ~ alpha * dt (the
    # gyroscopic and Euler terms enter at second order in dt: relative 1e-3 is ample).
    plant = Plant(cfg)
    plant.reset(np.full(4, hover))
    s = plant.step(omega)
    rates = s.state[[7, 9, 11]]
    scale = max(abs(a) for a in expected_acc) * DT
    for rate, a, sign in zip(rates, expected_acc, RAISED_ROTOR_SIGNS[rotor]):
        if sign == 0:
            assert abs(rate) < 1e-3 * scale
        else:
            assert np.sign(rate) == sign
            assert rate == pytest.approx(a * DT, rel=1e-3)


def test_gyro_speed_definition():
    assert gyro_speed([1.0, 2.0, 4.0, 8.0]) == 1.0 - 2.0 + 4.0 - 8.0


def test_mix_unmix_round_trip_inside_limits():
    cfg = quiet_config()
    p = vehicle_params(cfg['vehicle'], 'A')
    rng = np.random.default_rng(12345)
    lo, hi = p.rotor_speed_min, p.rotor_speed_max
    scale = np.array([p.b, p.b, p.b, p.d]) * hi ** 2
    for _ in range(200):
        omega = rng.uniform(lo + 1.0, hi - 1.0, size=4)
        U = mix(omega, p)
        np.testing.assert_allclose(mix(unmix(U, p), p), U, rtol=1e-9, atol=1e-12 * scale.max())
        np.testing.assert_allclose(unmix(U, p), omega, rtol=1e-9)
    # Hover and a typical attitude command.
    U = np.array([p.mass * p.gravity, 0.05, -0.03, 0.01])
    np.testing.assert_allclose(mix(unmix(U, p), p), U, rtol=1e-9)


def test_unmix_clips_to_rotor_speed_limits():
    cfg = quiet_config('vehicle.rotor_speed_min=50.0', 'vehicle.rotor_speed_max=500.0')
    p = vehicle_params(cfg['vehicle'], 'A')
    # Far too much thrust: every rotor at the maximum.
    np.testing.assert_allclose(unmix([1e3, 0, 0, 0], p), 500.0, rtol=1e-12)
    # No (or negative) thrust: every rotor at the minimum, never NaN from sqrt(< 0).
    np.testing.assert_allclose(unmix([0.0, 0, 0, 0], p), 50.0, rtol=1e-12)
    np.testing.assert_allclose(unmix([-5.0, 0, 0, 0], p), 50.0, rtol=1e-12)
    # One rotor out of range: only that one is clipped, the others keep their inverse.
    U = mix([100.0, 200.0, 300.0, 700.0], p)
    np.testing.assert_allclose(unmix(U, p), [100.0, 200.0, 300.0, 500.0], rtol=1e-9)
    U = mix([10.0, 200.0, 300.0, 400.0], p)
    np.testing.assert_allclose(unmix(U, p), [50.0, 200.0, 300.0, 400.0], rtol=1e-9)
    # A huge yaw command drives the opposite pair to the minimum.
    out = unmix([p.mass * p.gravity, 0.0, 0.0, 10.0], p)
    np.testing.assert_allclose(out[[0, 2]], 50.0)
    np.testing.assert_allclose(out[[1, 3]], 500.0)


# --------------------------------------------------------------------------------------
# Actuator: whole-step transport delay, then first-order lag
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize('delay_s, tau_s', [(0.025, 0.02), (0.05, 0.04)])
def test_actuator_delay_then_first_order_lag(delay_s, tau_s):
    cfg = quiet_config('plant.initial.z_m=5.0', f'plant.actuator.delay_s={delay_s}',
                       f'plant.actuator.time_constant_s={tau_s}')
    c0 = hover_speed(case_numbers(cfg, 'A'))
    delta = 40.0
    plant = Plant(cfg)
    plant.reset(np.full(4, c0))
    n = 60
    samples = fly_open_loop(plant, [np.full(4, c0 + delta)] * n)   # step at t_0 = 0
    omega = np.array([c0] + [s.rotor_speeds[0] for s in samples])  # sample k = 0..n
    for s in samples:
        assert np.all(s.rotor_speeds == s.rotor_speeds[0])          # all four alike
    D = int(round(delay_s * RATE_HZ))
    # Pure delay: no change at all up to and including sample D; moving at D + 1.
    assert np.all(omega[:D + 1] == c0)
    assert omega[D + 1] > c0
    # Then c0 + delta (1 - exp(-(t - T) / tau)). RK4 on the linear lag with h / tau
    # = 0.0625..0.125 errs ~1e-7 relative; tolerance 1e-5 of the step.
    k = np.arange(D + 1, n + 1)
    expected = c0 + delta * (1.0 - np.exp(-(k - D) * DT / tau_s))
    np.testing.assert_allclose(omega[D + 1:], expected, atol=1e-5 * delta)
    k_tau = D + int(round(tau_s * RATE_HZ))
    assert (omega[k_tau] - c0) / delta == pytest.approx(1.0 - math.exp(-1.0), abs=1e-5)


def test_actuator_without_delay_and_lag_applies_at_once():
    cfg = quiet_config('plant.initial.z_m=5.0', 'plant.actuator.delay_s=0.0',
                       'plant.actuator.time_constant_s=0.0')
    c = case_numbers(cfg, 'A')
    c0 = hover_speed(c)
    c1 = c0 + 40.0
    plant = Plant(cfg)
    plant.reset(np.full(4, c0))
    s = plant.step(np.full(4, c1))
    np.testing.assert_array_equal(s.rotor_speeds, np.full(4, c1))
    # The new thrust acts over the whole first step: zd = (4 b c1^2 / m - g) dt exactly
    # (constant acceleration; RK4 exact).
    a = 4 * c['b'] * c1 ** 2 / c['mass'] - c['g']
    assert s.state[5] == pytest.approx(a * DT, rel=1e-12)
    assert s.state[4] == pytest.approx(5.0 + 0.5 * a * DT ** 2, rel=1e-12)


# --------------------------------------------------------------------------------------
# Gyroscopic and Euler terms of eq. (3) rows 8 and 10
# --------------------------------------------------------------------------------------
# Distinct inertias so every product term is visible (case A has Ix = Iy).
P_TEST = VehicleParams(mass=0.65, Ix=7.0e-3, Iy=8.0e-3, Iz=1.3e-2, b=3.13e-5, d=7.5e-7,
                       arm_length=0.26, rotor_inertia=6e-5, gravity=9.81,
                       rotor_speed_min=0.0, rotor_speed_max=600.0)


def _state(phid=0.0, thetad=0.0, psi=0.0, psid=0.0) -> np.ndarray:
    x = np.zeros(12)
    x[7], x[9], x[10], x[11] = phid, thetad, psi, psid
    return x


def test_gyroscopic_terms_rows_8_and_10():
    p = P_TEST
    Ix, Iy, Iz, Jr = p.Ix, p.Iy, p.Iz, p.rotor_inertia
    phid, thetad, psid, gyro = 0.4, -0.3, 0.7, 120.0
    x = _state(phid, thetad, 0.0, psid)
    _, _, _, phidd, thetadd, psidd = accelerations(x, 0.0, 0.0, 0.0, 0.0, gyro, p)
    # Eq. (1) as printed: phi'' = thetad psid (Iy-Iz)/Ix - Jr/Ix thetad Omega + l U2/Ix,
    # theta'' = phid psid (Iz-Ix)/Iy - Jr/Iy phid Omega + l U3/Iy, psi'' = phid thetad (Ix-Iy)/Iz.
    assert phidd == pytest.approx(thetad * psid * (Iy - Iz) / Ix - Jr / Ix * thetad * gyro,
                                  rel=1e-12)
    assert thetadd == pytest.approx(phid * psid * (Iz - Ix) / Iy - Jr / Iy * phid * gyro,
                                    rel=1e-12)
    assert psidd == pytest.approx(phid * thetad * (Ix - Iy) / Iz, rel=1e-12)

    # Sign of the gyroscopic contribution alone: -Jr/I * rate * Omega.
    base = accelerations(x, 0.0, 0.0, 0.0, 0.0, 0.0, p)
    with_gyro = accelerations(x, 0.0, 0.0, 0.0, 0.0, gyro, p)
    assert with_gyro[3] - base[3] == pytest.approx(-Jr / Ix * thetad * gyro, rel=1e-9)
    assert with_gyro[4] - base[4] == pytest.approx(-Jr / Iy * phid * gyro, rel=1e-9)
    assert (with_gyro[3] - base[3]) > 0          # thetad < 0, Omega > 0
    assert (with_gyro[4] - base[4]) < 0          # phid > 0, Omega > 0
    assert with_gyro[5] == base[5]               # yaw has no gyroscopic term


def test_row_8_uses_thetadot_times_psidot_not_psi():
    """Eq. (3) prints x10*x11 (thetadot*psi); eq. (1) shows thetadot*psidot = x10*x12."""
    p = P_TEST
    thetad = 0.5
    a = accelerations(_state(thetad=thetad, psi=0.0, psid=0.0), 0, 0, 0, 0, 0.0, p)[3]
    b = accelerations(_state(thetad=thetad, psi=1.3, psid=0.0), 0, 0, 0, 0, 0.0, p)[3]
    c = accelerations(_state(thetad=thetad, psi=0.0, psid=0.8), 0, 0, 0, 0, 0.0, p)[3]
    assert a == 0.0
    assert b == 0.0                      # psi (x11) does not enter row 8
    assert c == pytest.approx(thetad * 0.8 * (p.Iy - p.Iz) / p.Ix, rel=1e-12)
    # Row 10 likewise: phid * psid, not psi.
    assert accelerations(_state(phid=0.5, psi=1.3), 0, 0, 0, 0, 0.0, p)[4] == 0.0


# --------------------------------------------------------------------------------------
# Wind injection
# --------------------------------------------------------------------------------------
def _hover_pair(injection: str, gain: float, n: int):
    """Open-loop hover at z = 10 with and without wind; the same seed."""
    sets = ['plant.initial.z_m=10.0', f'plant.wind.injection={injection}',
            f'plant.wind.gain={gain}']
    out = []
    for enabled in ('true', 'false'):
        cfg = quiet_config(*sets, f'plant.wind.enabled={enabled}')
        omega = hover_speed(case_numbers(cfg, 'A'))
        plant = Plant(cfg)
        samples = [plant.reset(np.full(4, omega))]
        samples += fly_open_loop(plant, [np.full(4, omega)] * n)
        out.append(samples)
    return out


def test_wind_acceleration_injection_adds_gain_times_wind():
    gain, n = 0.7, 400
    windy, calm = _hover_pair('acceleration', gain, n)
    w = np.array([s.wind for s in windy])
    assert np.all(np.abs(w[:-1]).max(axis=0) > 0.05)          # gusts in every axis
    assert np.all(np.array([s.wind for s in calm]) == 0.0)
    vel = lambda ss: np.array([s.state[[1, 3, 5]] for s in ss])
    # Mean acceleration over step k: (v_{k+1} - v_k) / dt. The gust w_k (sample k) is
    # held over [t_k, t_k+1]; attitude stays level in both, so the difference is k_w w_k.
    acc_windy = np.diff(vel(windy), axis=0) / DT
    acc_calm = np.diff(vel(calm), axis=0) / DT
    np.testing.assert_allclose(acc_windy - acc_calm, gain * w[:-1], atol=1e-9)
    # Wind does not touch the attitude (translational injection only).
    assert np.max(np.abs([s.state[6:] for s in windy])) == 0.0


def test_wind_drag_injection_uses_relative_velocity():
    gain, n = 0.7, 400
    windy, _ = _hover_pair('drag', gain, n)
    w = np.array([s.wind for s in windy])
    v = np.array([s.state[[1, 3, 5]] for s in windy])
    # v' = k (w - v) with w held over the step: v_{k+1} = w_k + (v_k - w_k) e^{-k dt}
    # (level hover: thrust has no horizontal part and cancels gravity).
    expected = w[:-1] + (v[:-1] - w[:-1]) * math.exp(-gain * DT)
    np.testing.assert_allclose(v[1:], expected, atol=1e-9)
    # ... which differs from the acceleration form once the vehicle moves.
    assert np.max(np.abs(v[1:] - (v[:-1] + gain * w[:-1] * DT))) > 1e-4


# --------------------------------------------------------------------------------------
# Measurement noise
# --------------------------------------------------------------------------------------
def _noise_record(seed: int, n: int, wind: bool, *sets: str):
    cfg = quiet_config('plant.noise.enabled=true', f'plant.wind.enabled={str(wind).lower()}',
                       'plant.initial.z_m=1.0', 'plant.initial.xy_halfwidth_m=0.5', *sets)
    omega = hover_speed(case_numbers(cfg, 'A'))
    plant = Plant(cfg, seed=seed)
    samples = [plant.reset(np.full(4, omega))]
    samples += fly_open_loop(plant, [np.full(4, omega)] * (n - 1))
    y = np.array([s.measurement for s in samples])
    x = np.array([s.state for s in samples])
    return y, x, cfg


# Seeds of the variance test: three 100 s flights (the paper's length), 3000 holds per
# channel. Seed 1 alone has the phi channel at s2 = 0.01181, +4.05 SE for 1000 holds: a rare
# but legitimate draw (numpy's stream itself gives it), too close to a 4 SE band to test on.
NOISE_SEEDS = (1, 2, 3)


def test_measurement_noise_variance_and_hold():
    n = 20000                                      # 100 s at 200 Hz = 1000 holds of 0.1 s
    held_all = []
    for seed in NOISE_SEEDS:
        # One RK4 substep: the noise does not depend on the integration, and it halves the cost.
        y, x, cfg = _noise_record(seed, n, False, 'plant.substeps=1')
        e = y - x[:, list(MEASURED_INDICES)]
        hold = int(round(cfg['plant']['noise']['hold_s'] * RATE_HZ))
        assert hold == 20
        # Constant within each hold (up to the rounding of (x + n) - x), new at each epoch.
        epochs = e.reshape(-1, hold, 6)
        assert np.max(np.abs(epochs - epochs[:, :1, :])) < 1e-12
        held = epochs[:, 0, :]                      # (1000, 6) independent draws
        assert np.all(np.abs(np.diff(held, axis=0)) > 0)
        held_all.append(held)
    held = np.vstack(held_all)
    m = held.shape[0]                               # 3000 holds per channel
    var = np.asarray(cfg['plant']['noise']['variance'], float)
    assert np.allclose(var, 0.01)
    # Known zero mean: s2 = mean(e^2), SE = var sqrt(2/m) = 2.6e-4; band 4 SE = +-1.03e-3.
    # Measured (seeds 1-3): 0.01062 0.00955 0.00960 0.01036 0.01021 0.01022 (max 2.4 SE).
    s2 = np.mean(held ** 2, axis=0)
    assert np.all(np.abs(s2 - var) < 4 * var * math.sqrt(2.0 / m)), s2
    pooled = np.mean(held ** 2)                    # 18000 draws: 4 SE = +-4.2e-4
    assert abs(pooled - 0.01) < 4 * 0.01 * math.sqrt(2.0 / held.size)
    # Zero mean: SE = 0.1 / sqrt(3000) = 1.8e-3.
    assert np.all(np.abs(held.mean(axis=0)) < 4 * np.sqrt(var / m))
    # Independent holds: lag-1 correlation within 4 / sqrt(m).
    for j in range(6):
        r = np.corrcoef(held[:-1, j], held[1:, j])[0, 1]
        assert abs(r) < 4 / math.sqrt(m)


def test_noise_seeds_and_independent_streams():
    n = 400
    y1, x1, cfg = _noise_record(seed=1, n=n, wind=False)
    y1b, x1b, _ = _noise_record(seed=1, n=n, wind=False)
    y2, x2, _ = _noise_record(seed=2, n=n, wind=False)
    yw, xw, _ = _noise_record(seed=1, n=n, wind=True)
    idx = list(MEASURED_INDICES)
    np.testing.assert_array_equal(y1, y1b)           # same seed: the same numbers
    np.testing.assert_array_equal(x1, x1b)
    e1, e2, ew = y1 - x1[:, idx], y2 - x2[:, idx], yw - xw[:, idx]
    assert np.all(e1[0] != e2[0])                    # another seed: other numbers
    # Enabling wind (another random source) changes the flight but not the noise stream
    # nor the initial position (its own stream).
    assert np.max(np.abs(xw - x1)) > 1e-4
    np.testing.assert_allclose(ew, e1, atol=1e-12)
    np.testing.assert_array_equal(xw[0], x1[0])
    # The first held value is the first draw of the 'noise' stream of the seed, scaled by
    # sqrt(variance) (noise.py, params.random_stream): one stream per named source.
    first = 0.1 * random_stream(1, 'noise').standard_normal(6)
    np.testing.assert_allclose(e1[0], first, atol=1e-12)


# --------------------------------------------------------------------------------------
# Envelope and command validation
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize('axis', ['roll', 'pitch'])
def test_forced_tilt_beyond_envelope_is_reported(axis):
    limit = 0.3
    cfg = quiet_config('plant.initial.z_m=5.0', f'plant.envelope.max_tilt_rad={limit}')
    hover = hover_speed(case_numbers(cfg, 'A'))
    cmd = np.full(4, hover)
    if axis == 'roll':
        cmd[3], cmd[1] = hover + 30.0, hover - 30.0
    else:
        cmd[2], cmd[0] = hover + 30.0, hover - 30.0
    plant = Plant(cfg)
    plant.reset(np.full(4, hover))
    violation, tilts = None, []
    for _ in range(400):
        s = plant.step(cmd)
        tilts.append(math.acos(math.cos(s.state[6]) * math.cos(s.state[8])))
        if s.violation:
            violation = s.violation
            break
    assert violation is not None, 'no envelope violation reported'
    assert 'tilt' in violation and 'max_tilt_rad' in violation
    # Reported at the first sample beyond the limit, not before.
    assert tilts[-1] > limit
    assert all(tl <= limit for tl in tilts[:-1])


@pytest.mark.parametrize('bad', [[np.nan, 200, 200, 200], [200, np.inf, 200, 200],
                                 [200, 200, -np.inf, 200], [200, 200, 200]])
def test_non_finite_or_malformed_command_raises(bad):
    plant = Plant(quiet_config())
    plant.reset(np.full(4, 220.0))
    with pytest.raises(ValueError):
        plant.step(bad)
