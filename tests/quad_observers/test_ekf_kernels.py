"""The EKF's compiled step (quad_observers.ekf_kernels) against the dense textbook formulas
it writes out with the structure of F, H and R: the prediction F P F^T + Q dt, the update
with the Joseph form, the 6 x 6 solve; the singular-S path of the numerical guard; a live
change reaching the kernel. The filter on flights: tests/integration/test_ekf_flight.py.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from coreconfig import configure, hover_control, observer_section

from quad_observers.ekf import ExtendedKalmanFilter, nominal_step, nominal_step_jacobian
from quad_observers.ekf_kernels import (FILTER_SIZE, NOISE_SETTINGS_SIZE, NOISE_SIZE,
                                        STEP_SINGULAR, ekf_step, new_workspace, predict,
                                        solve_augmented, update, workspace_views)
from quad_observers.registry import default_config as observer_defaults
from quad_observers.base import reconfigure
from quad_plant.dynamics import model_vector
from quad_plant.mixing import gyro_speed, mix, unmix
from quad_plant.params import default_config as plant_defaults
from quad_plant.params import vehicle_params

DT = 0.005
CFG = configure(plant_defaults(), observer_defaults())
P_MODEL = vehicle_params(CFG['vehicle'])
MODEL = model_vector(P_MODEL)


def random_filter_state(rng):
    """x (18,), a symmetric positive definite P (18, 18) and controls U near hover."""
    x = rng.uniform(-1.0, 1.0, FILTER_SIZE)
    x[[6, 8]] = rng.uniform(-0.5, 0.5, 2)
    x[10] = rng.uniform(-3.0, 3.0)
    root = rng.normal(size=(FILTER_SIZE, FILTER_SIZE)) * 0.1
    P = root @ root.T + np.diag(rng.uniform(1e-4, 1e-2, FILTER_SIZE))
    U = mix(P_MODEL.hover_rotor_speed * rng.uniform(0.9, 1.1, 4), P_MODEL)
    return x, P, U


def measurement_matrix() -> np.ndarray:
    H = np.zeros((NOISE_SIZE, FILTER_SIZE))
    for i in range(NOISE_SIZE):
        H[i, 2 * i] = 1.0
        H[i, 12 + i] = 1.0
    return H


@pytest.mark.parametrize('seed', range(5))
def test_predict_is_dense_F_P_F_transpose_plus_Q_dt(seed):
    rng = np.random.default_rng(seed)
    x, P, U = random_filter_state(rng)
    q_rows = rng.uniform(1e-6, 1.0, 12)
    gyro = gyro_speed(unmix(U, P_MODEL))
    F = np.eye(FILTER_SIZE)
    F[:12, :12] = nominal_step_jacobian(x[:12], U, gyro, P_MODEL, DT)
    expected_P = F @ P @ F.T + np.diag(np.concatenate([q_rows * DT, np.zeros(NOISE_SIZE)]))
    got_x, got_P = x.copy(), P.copy()
    transition, square, *_ = workspace_views(new_workspace())
    predict(got_x, got_P, np.array(U, dtype=float), DT, MODEL, q_rows, transition, square)
    assert np.array_equal(got_x[:12], nominal_step(x[:12], U, gyro, P_MODEL, DT))
    assert np.array_equal(got_x[12:], x[12:])                      # the noise is held
    np.testing.assert_allclose(got_P, expected_P, rtol=0, atol=1e-14 * np.abs(expected_P).max())


@pytest.mark.parametrize('seed', range(5))
def test_update_is_the_textbook_joseph_form(seed):
    rng = np.random.default_rng(100 + seed)
    x, P, _ = random_filter_state(rng)
    R_diagonal = rng.uniform(1e-6, 1e-3, NOISE_SIZE)
    H, R = measurement_matrix(), np.diag(R_diagonal)
    y = H @ x + rng.normal(size=NOISE_SIZE) * 0.05
    y[5] += 2 * math.pi                                      # psi a turn away: wrapped
    e = y - H @ x
    e[5] = math.atan2(math.sin(e[5]), math.cos(e[5]))
    S = H @ P @ H.T + R
    K = np.linalg.solve(S, H @ P).T                          # P H^T S^-1 (P symmetric)
    I_KH = np.eye(FILTER_SIZE) - K @ H
    joseph = I_KH @ P @ I_KH.T + K @ R @ K.T
    expected_P = 0.5 * (joseph + joseph.T)
    expected_nis = e @ np.linalg.solve(S, e)

    got_x, got_P = x.copy(), P.copy()
    _, square, augmented, hp, innovation, row = workspace_views(new_workspace())
    solved, nis = update(got_x, got_P, y, R_diagonal, square, augmented, hp, innovation, row)
    assert solved
    np.testing.assert_allclose(got_x, x + K @ e, rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(got_P, expected_P, rtol=0, atol=1e-12 * np.abs(P).max())
    assert np.array_equal(got_P, got_P.T)
    assert nis == pytest.approx(expected_nis, rel=1e-10)


def test_solve_augmented_matches_numpy_and_pivots():
    rng = np.random.default_rng(7)
    for trial in range(50):
        A = rng.normal(size=(6, 6))
        if trial % 2:
            A[0, 0] = 0.0                                    # needs a row exchange
        B = rng.normal(size=(6, 19))
        augmented = np.hstack([A, B])
        assert solve_augmented(augmented)
        np.testing.assert_allclose(augmented[:, 6:], np.linalg.solve(A, B), rtol=1e-9,
                                   atol=1e-9)


@pytest.mark.parametrize('bad', ['zero row', 'rank 5', 'nan'])
def test_solve_augmented_reports_a_singular_or_non_finite_matrix(bad):
    A = np.random.default_rng(8).normal(size=(6, 6))
    if bad == 'zero row':
        A[3] = 0.0
    elif bad == 'rank 5':
        A[:, 5] = 0.0
    else:
        A[:, 0] = math.nan
    assert not solve_augmented(np.hstack([A, np.ones((6, 19))]))


def test_singular_S_restores_the_snapshot_as_before():
    """ekf_step with S = 0 (P = 0, R = 0): STEP_SINGULAR, x and P the snapshot's."""
    x, P = np.zeros(FILTER_SIZE), np.zeros((FILTER_SIZE, FILTER_SIZE))
    good_x, good_P = np.arange(FILTER_SIZE, dtype=float), np.eye(FILTER_SIZE)
    nis, outcome = ekf_step(x, P, good_x, good_P, np.ones(6), np.ones(4), DT, True, 1, 0, 0,
                            MODEL, np.zeros(NOISE_SETTINGS_SIZE), new_workspace())
    assert outcome == STEP_SINGULAR and math.isnan(nis)
    assert np.array_equal(x, good_x) and np.array_equal(P, good_P)


def test_singular_S_in_the_filter_gives_the_nan_event_and_the_filter_carries_on():
    ekf = ExtendedKalmanFilter(observer_section(CFG, 'ekf'), DT)
    ekf.start_step = 1                                      # no renewal at the first step
    hover = hover_control(CFG)
    y = np.array([0.1, -0.2, 1.0, 0.01, -0.02, 0.3])
    ekf.reset(y, hover)
    good_x, good_P = ekf.x.copy(), ekf.P.copy()
    ekf.P[:] = 0.0
    ekf.P[0, 0] = -ekf.R[0, 0]                               # S's first row and column 0
    estimate = ekf.step(y, hover, DT)
    events = ekf.drain_events()
    assert [kind for kind, _ in events] == ['nan'] and 'linear algebra failed' in events[0][1]
    assert np.array_equal(estimate, good_x[:12])
    assert np.array_equal(ekf.x, good_x) and np.array_equal(ekf.P, good_P)
    assert ekf.diagnostics()['nan_restores'] == 1.0 and math.isnan(ekf.diagnostics()['nis'])
    after = ekf.step(y, hover, DT)
    assert np.all(np.isfinite(after)) and ekf.drain_events() == []
    assert math.isfinite(ekf.diagnostics()['nis'])


def test_a_live_change_reaches_the_kernel():
    """Reconfigured, then flown: the floats of a filter built with the new values."""
    change = {'process_noise_accel': [2.0, 2.0, 1.0, 0.2, 0.2, 0.02],
              'process_noise_pos': [1e-6] * 6, 'extra_measurement_variance': 1e-7}
    changed = ExtendedKalmanFilter(observer_section(CFG, 'ekf'), DT)
    reconfigure(changed, change)
    fresh = ExtendedKalmanFilter(observer_section(CFG, 'ekf', **change), DT)
    unchanged = ExtendedKalmanFilter(observer_section(CFG, 'ekf'), DT)
    hover = hover_control(CFG)
    rng = np.random.default_rng(4)
    y0 = np.array([0.1, -0.2, 1.0, 0.01, -0.02, 0.3])
    for ekf in (changed, fresh, unchanged):
        ekf.reset(y0, hover)
    for _ in range(60):
        y = y0 + 0.01 * rng.standard_normal(6)
        a, b, c = (ekf.step(y, hover, DT) for ekf in (changed, fresh, unchanged))
        assert np.array_equal(a, b)
    assert np.array_equal(changed.P, fresh.P) and not np.array_equal(a, c)


def test_the_step_reuses_its_arrays():
    """x and P are updated in place (the kernel's preallocated arrays); the estimate
    returned is a fresh array."""
    ekf = ExtendedKalmanFilter(observer_section(CFG, 'ekf'), DT)
    hover = hover_control(CFG)
    ekf.reset(np.zeros(6), hover)
    x, P = ekf.x, ekf.P
    first = ekf.step(np.zeros(6), hover, DT)
    second = ekf.step(np.full(6, 0.01), hover, DT)
    assert ekf.x is x and ekf.P is P
    assert not np.shares_memory(first, x) and not np.array_equal(first, second)
