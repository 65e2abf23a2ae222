"""The extended Kalman filter observer (quad_observers.ekf) on a recorded in-process flight.

The flight tests replay one recorded in-process flight (case A, seed 1, SMO feedback) offline:
at step k the filter gets y_k and u_{k-1} (u_{-1} = nominal hover), as in the graph. Errors
are against the recorded truth; the measured outputs are x, y, z, phi, theta, psi
(state indices 0, 2, 4, 6, 8, 10). Expected values come from the physics or from the
recorded flight, never from the filter under test. The filter's unit tests (model,
Jacobian, configuration): tests/quad_observers/test_ekf.py.
"""
from __future__ import annotations

import math
import time

import numpy as np
import pytest

from coreconfig import hover_control, observer_section

from quad_bringup.config import resolve
from quad_bringup.engine.inprocess import fly
from quad_observers.ekf import ExtendedKalmanFilter
from quad_plant.dynamics import MEASURED_INDICES, MEASURED_NAMES, RATE_INDICES

RATE_HZ = 200.0
DT = 1.0 / RATE_HZ
FLIGHT_S = 60.0
ANGLE_CHANNELS = (3, 4, 5)          # phi, theta, psi among the measured outputs
MEASUREMENT_DIMENSION = 6           # E[NIS] of a consistent filter


def flight_config(*sets: str) -> dict:
    return resolve(sets=list(sets), case='A', seed=1, duration_s=FLIGHT_S)


def ekf_config(cfg: dict, **overrides) -> dict:
    """The `ekf` section as the host builds it (vehicle, rate_hz, sensor added), overridden."""
    return observer_section(cfg, 'ekf', **overrides)


def replay(observer, record, hover, first: int = 0, last: int | None = None):
    """Estimates (N, 12), NIS per step and mean seconds per step over steps first..last-1.

    The observer joins at graph step `first` (start_step), as a node joining a running graph.
    """
    last = len(record.measurement) if last is None else last
    observer.start_step = first
    estimates, nis = [], []
    start = time.perf_counter()
    for k in range(first, last):
        u_prev = hover if k == 0 else record.control[k - 1]
        if k == first:
            observer.reset(record.measurement[k], u_prev)
        estimates.append(observer.step(record.measurement[k], u_prev, DT))
        nis.append(observer.diagnostics()['nis'])
    seconds_per_step = (time.perf_counter() - start) / (last - first)
    return np.array(estimates), np.array(nis), seconds_per_step


def output_mse(estimates, truth) -> np.ndarray:
    """MSE (6,) of the estimated measured outputs x, y, z, phi, theta, psi."""
    return np.mean((estimates[:, list(MEASURED_INDICES)] - truth[:, list(MEASURED_INDICES)]) ** 2,
                   axis=0)


@pytest.fixture(scope='module')
def flight():
    cfg = flight_config()
    record = fly(cfg)
    assert record.outcome == 'completed', record.reason
    return cfg, record


@pytest.fixture(scope='module')
def held_replay(flight):
    cfg, record = flight
    return replay(ExtendedKalmanFilter(ekf_config(cfg), DT), record, hover_control(cfg))


# --------------------------------------------------------------------------------------
# Flight: accuracy, hold honesty
# --------------------------------------------------------------------------------------
def test_beats_the_raw_measurement_on_every_output(flight, held_replay):
    cfg, record = flight
    estimates, _, seconds_per_step = held_replay
    assert np.all(np.isfinite(estimates))
    ekf_mse = output_mse(estimates, record.truth)
    measurement_mse = np.mean((record.measurement - record.truth[:, list(MEASURED_INDICES)]) ** 2,
                              axis=0)
    rate_rmse = np.sqrt(np.mean((estimates[:, list(RATE_INDICES)]
                                 - record.truth[:, list(RATE_INDICES)]) ** 2, axis=0))
    smo_rate_rmse = np.sqrt(np.mean((record.estimates['smo'][:, list(RATE_INDICES)]
                                     - record.truth[:, list(RATE_INDICES)]) ** 2, axis=0))
    print(f'\nEKF per step {seconds_per_step * 1e6:.0f} us')
    for i, name in enumerate(MEASURED_NAMES):
        print(f'{name:>6}: MSE ekf {ekf_mse[i]:.3e} measurement {measurement_mse[i]:.3e}; '
              f'rate RMSE ekf {rate_rmse[i]:.4f} smo {smo_rate_rmse[i]:.4f}')
    assert np.all(ekf_mse < measurement_mse), (ekf_mse, measurement_mse)
    assert np.all(np.isfinite(rate_rmse))


def test_mean_nis_within_band_of_its_expected_value(held_replay):
    _, nis, _ = held_replay
    assert np.all(np.isfinite(nis))
    mean_nis = float(np.mean(nis))
    print(f'\nmean NIS {mean_nis:.2f} (expected {MEASUREMENT_DIMENSION})')
    assert 0.3 * MEASUREMENT_DIMENSION <= mean_nis <= 3.0 * MEASUREMENT_DIMENSION, mean_nis


def test_held_noise_model_beats_white_noise_model_on_angles(flight, held_replay):
    cfg, record = flight
    held_mse = output_mse(held_replay[0], record.truth)
    white, white_nis, _ = replay(ExtendedKalmanFilter(ekf_config(cfg, noise_model='white'), DT),
                                 record, hover_control(cfg))
    white_mse = output_mse(white, record.truth)
    print(f'\nMSE held {held_mse} white {white_mse}; mean NIS white {np.mean(white_nis):.2f}')
    for i in ANGLE_CHANNELS:
        assert held_mse[i] <= white_mse[i], (MEASURED_NAMES[i], held_mse[i], white_mse[i])


def test_noise_hold_phase_comes_from_start_step(flight):
    """Joining at graph step 1000: renewing n at the plant's epochs (start_step = 1000)
    beats renewing it 10 steps out of phase (the filter told it joined at 1010)."""
    cfg, record = flight
    first, last = 1000, 5000
    truth = record.truth[first:last]
    in_phase = replay(ExtendedKalmanFilter(ekf_config(cfg), DT), record, hover_control(cfg),
                      first, last)[0]

    class OutOfPhase(ExtendedKalmanFilter):
        def _reset(self, y0, u0):
            super()._reset(y0, u0)
            self.start_step += 10

    out_of_phase = replay(OutOfPhase(ekf_config(cfg), DT), record, hover_control(cfg),
                          first, last)[0]
    in_phase_mse = output_mse(in_phase, truth)
    out_of_phase_mse = output_mse(out_of_phase, truth)
    print(f'\nMSE in phase {in_phase_mse}\n   out of phase {out_of_phase_mse}')
    assert np.all(in_phase_mse < out_of_phase_mse)


def test_noise_free_sensor_tracks_closely():
    cfg = resolve(sets=['plant.noise.enabled=false'], case='A', seed=1, duration_s=10.0)
    record = fly(cfg)
    estimates, _, _ = replay(ExtendedKalmanFilter(ekf_config(cfg), DT), record, hover_control(cfg))
    assert np.all(output_mse(estimates, record.truth) < 1e-8)


def test_runs_are_bit_identical(flight, held_replay):
    cfg, record = flight
    again = replay(ExtendedKalmanFilter(ekf_config(cfg), DT), record, hover_control(cfg))
    assert np.array_equal(held_replay[0], again[0])
    assert np.array_equal(held_replay[1], again[1])


# --------------------------------------------------------------------------------------
# Numerical guard
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize('corrupt', [
    lambda ekf: ekf.P.__setitem__((0, 0), math.nan),
    lambda ekf: ekf.x.__setitem__(1, math.nan),
    lambda ekf: ekf.P.__setitem__((7, 7), math.inf),
], ids=['P00', 'xdot', 'P_phidot'])
def test_non_finite_internal_state_restores_last_good_snapshot(flight, corrupt):
    cfg, record = flight
    hover = hover_control(cfg)
    ekf = ExtendedKalmanFilter(ekf_config(cfg), DT)
    ekf.reset(record.measurement[0], hover)
    for k in range(50):
        last_good = ekf.step(record.measurement[k], hover if k == 0 else record.control[k - 1], DT)
    assert ekf.drain_events() == []
    good_x, good_P = ekf.x.copy(), ekf.P.copy()
    corrupt(ekf)
    estimate = ekf.step(record.measurement[50], record.control[49], DT)
    assert np.all(np.isfinite(estimate))
    assert np.array_equal(estimate, last_good)
    assert np.array_equal(ekf.x, good_x) and np.array_equal(ekf.P, good_P)
    events = ekf.drain_events()
    assert [kind for kind, _ in events] == ['nan'], events
    assert ekf.diagnostics()['nan_restores'] == 1.0
    # The filter carries on from the snapshot.
    after = ekf.step(record.measurement[51], record.control[50], DT)
    assert np.all(np.isfinite(after)) and ekf.drain_events() == []
    measured = list(MEASURED_INDICES)
    assert np.max(np.abs(after[measured] - record.truth[51, measured])) < 0.5
