"""Extended Kalman filter on the nominal model, with the sensor's held noise as states.

State (18): z = [x (12, eq. 2 order), n (6)], n the sensor noise currently held on the
measured outputs (x, y, z, phi, theta, psi).

Process model (forward Euler of eq. 3 at the graph step, as in smo.py):
    x_{k+1} = x_k + dt f_nom(x_k, u_k) + w_k,       w_k ~ N(0, diag(q) dt)
    n_{k+1} = n_k                                     within a hold
f_nom: velocities on the position/angle rows, `quad_plant.dynamics.accelerations_of` with the
nominal vehicle parameters on the rate rows, gyroscopic Omega of the commanded rotor speeds
(gyro_speed(unmix(u))). Its Jacobian F = I + dt df_nom/dx is derived analytically
(`nominal_jacobian`; tests compare it with central finite differences). Q is diagonal:
`process_noise_pos` on the position/angle rows, `process_noise_accel` on the rate rows
(unknown accelerations: gusts, actuator lag and delay, parameter mismatch), both spectral
densities q (per-step variance q dt, so the tuning does not depend on the rate); defaults
and how they were picked: the `ekf` section of quad_observers/config/defaults.yaml.

Measurement model (quad_plant.noise / plant.py):
    y_k = C x_k + n_k + v_k,        v_k ~ N(0, extra_measurement_variance I)
The plant draws a fresh Gaussian value at every graph step k with k % hold_steps == 0
(hold_steps = sensor.hold_s * rate_hz) and holds it. At each such k, before y_k is used, n
is renewed: n_hat = 0, P_nn = diag(sensor.variance), P_xn = 0 (an independent draw). Within
a hold y_k - y_{k-1} is then (nearly) exact information about the motion, which a filter
that treats the noise as white per step cannot use. `noise_model`:
    held   the above (default);
    white  no noise states (P_nn = 0); R = diag(sensor.variance) + extra each step, the
           classic EKF that ignores the hold (a comparison baseline, overconfident by about
           hold_steps).
With sensor.enabled false the noise states stay at zero with zero variance and R is the
extra variance alone (exact outputs; the extra variance keeps S invertible).
The graph step index is k = self.start_step + steps since reset.

Timing convention (differs from smo.py): step(y_k, u_{k-1}) first predicts x_{k|k-1} from
x_{k-1|k-1} with u_{k-1} (skipped at the first step after reset, whose prior is the reset
state), then updates with y_k and returns the a posteriori estimate x_{k|k}, the estimate of
the state at t_k given y_0..y_k. (SMO returns the Euler step from t_k to t_{k+1}.)
Update: innovation e = y - (C x + n) with the psi component wrapped by atan2,
S = H P H^T + R, gain K = P H^T S^-1 by a linear solve (Gaussian elimination with partial
pivoting), Joseph-form covariance
P = (I - KH) P (I - KH)^T + K R K^T, then P = (P + P^T) / 2.

Reset(y0, u0): positions and angles from y0, rates 0, n_hat = 0; P0 diagonal with
initial_std_pos^2, initial_std_rate^2 and P_nn = diag(sensor.variance) (or 0, see above).
The prior mean is y0 itself, so the first update uses y0 twice; with initial_std_pos well
above the sensor's standard deviation this costs little.

Numerical guard: if a step produces a non-finite x or P (or S is singular or not finite),
x and P are restored to the last good snapshot (that of the previous step), a 'nan' event
is reported, and that snapshot's finite estimate is returned. diagnostics(): traces of the
position and angle covariance, the last and the mean NIS (E = 6 for a consistent filter),
restores.

Compiled (issue 23): the whole step is one kernel, `ekf_kernels.ekf_step`, on the filter's
preallocated arrays (x, P, the last good snapshot, work buffers), with explicit loops that
use the structure of F, H and R (exact algebra; its docstring). The model helpers here
(`nominal_step`, `nominal_jacobian`) call the same kernels the step does. The estimates
agree with the earlier numpy formulation to about 2e-11 relative on the golden data, not
bit for bit (that one's products and solve were BLAS's and LAPACK's, in their own order).
"""
from __future__ import annotations

import math

import numpy as np

from quad_plant.dynamics import MEASURED_INDICES, STATE_SIZE, model_vector
from quad_plant.noise import hold_steps_for
from quad_plant.params import VehicleParams, vehicle_params

from .base import Observer, config_numbers
from .ekf_kernels import (FILTER_SIZE, JACOBIAN_ENTRIES, NOISE_SIZE, STEP_NOT_FINITE, STEP_OK,
                          STEP_SINGULAR, ekf_step, new_workspace, nominal_euler_step,
                          nominal_jacobian_values, warm_kernels)
from .search import CHANNEL_GROUPS, SearchParam

NOISE_MODELS = ('held', 'white')
#: Why ekf_step restored the last good estimate, by its outcome.
STEP_PROBLEMS = {STEP_SINGULAR: 'linear algebra failed (innovation covariance singular or not '
                                'finite)',
                 STEP_NOT_FINITE: 'state or covariance not finite'}


# -- the discrete nominal model ---------------------------------------------------------
def nominal_step(x, U, gyro: float, p: VehicleParams, dt: float) -> np.ndarray:
    """x + dt f_nom(x, U): one forward-Euler step of eq. (3) without disturbances."""
    stepped = np.array(x, dtype=np.float64)
    nominal_euler_step(stepped, float(U[0]), float(U[1]), float(U[2]), float(U[3]),
                       float(gyro), model_vector(p), float(dt))
    return stepped


def nominal_jacobian(x, U, gyro: float, p: VehicleParams) -> np.ndarray:
    """df_nom/dx (12, 12), analytic (U and gyro do not depend on x)."""
    A = np.zeros((STATE_SIZE, STATE_SIZE))
    for i in range(6):
        A[2 * i, 2 * i + 1] = 1.0
    values = nominal_jacobian_values(np.array(x, dtype=np.float64), float(U[0]), float(gyro),
                                     model_vector(p))
    for (row, col), value in zip(JACOBIAN_ENTRIES, values):
        A[row, col] = value
    return A


def nominal_step_jacobian(x, U, gyro: float, p: VehicleParams, dt: float) -> np.ndarray:
    """d nominal_step / dx = I + dt df_nom/dx."""
    return np.eye(STATE_SIZE) + dt * nominal_jacobian(x, U, gyro, p)


# -- configuration --------------------------------------------------------------------------
def _sensor(config: dict, rate_hz: float) -> tuple[bool, np.ndarray, int | None]:
    """(enabled, variance (6,), hold_steps or None) from the plant's noise section."""
    sensor = config.get('sensor')
    if not isinstance(sensor, dict):
        raise ValueError(f'ekf.sensor must be the plant noise section (enabled, variance, '
                         f'hold_s), got {sensor!r}')
    enabled = sensor.get('enabled')
    if not isinstance(enabled, bool):
        raise ValueError(f'ekf.sensor.enabled must be true or false, got {enabled!r}')
    try:
        variance = np.array([float(v) for v in sensor.get('variance')])
    except (TypeError, ValueError):
        variance = None
    if variance is None or variance.shape != (6,) or not np.all(np.isfinite(variance)) \
            or np.any(variance < 0):
        raise ValueError(f'ekf.sensor.variance must be 6 non-negative numbers, '
                         f'got {sensor.get("variance")!r}')
    if not enabled:
        return False, np.zeros(6), None
    try:
        hold_steps = hold_steps_for(sensor.get('hold_s'), rate_hz)
    except (TypeError, ValueError) as exc:
        raise ValueError(f'ekf.sensor.hold_s: {exc}') from None
    return True, variance, hold_steps


def _rate(config: dict) -> float:
    value = config.get('rate_hz')
    try:
        rate = float(value)
    except (TypeError, ValueError):
        rate = math.nan
    if not (math.isfinite(rate) and rate > 0):
        raise ValueError(f'ekf.rate_hz must be a positive number, got {value!r}')
    return rate


class ExtendedKalmanFilter(Observer):
    #: `quad tune ekf` (docs/tuning.md): 5 dimensions, the process noise on the accelerations
    #: (x and y alike: the horizontal gusts; z: thrust lag and mass; phi and theta alike;
    #: psi) and one for every position/angle row.
    #: In flight: the process and measurement noise (P0 at the next reset); the noise model
    #: is read-only.
    live_keys = ('process_noise_accel', 'process_noise_pos', 'extra_measurement_variance',
                 'initial_std_pos', 'initial_std_rate')
    search_space = [SearchParam('process_noise_accel', 1e-4, 100.0, log=True, shape=6,
                                groups=CHANNEL_GROUPS),
                    SearchParam('process_noise_pos', 1e-12, 1e-2, log=True, shape=6,
                                groups={'all': (0, 1, 2, 3, 4, 5)})]

    def __init__(self, config: dict, dt: float):
        super().__init__(config, dt)
        self.model = vehicle_params(config['vehicle'])
        self.noise_model = config.get('noise_model')
        if self.noise_model not in NOISE_MODELS:
            raise ValueError(f'ekf.noise_model must be one of {list(NOISE_MODELS)}, '
                             f'got {self.noise_model!r}')
        sensor_enabled, sensor_variance, hold_steps = _sensor(config, _rate(config))
        held = sensor_enabled and self.noise_model == 'held'
        #: Steps per noise hold, or None when no noise states are renewed.
        self.hold_steps = hold_steps if held else None
        #: Variance of a fresh held noise value (the noise states' prior).
        self.noise_state_variance = sensor_variance if held else np.zeros(NOISE_SIZE)
        #: the sensor's white variance in R (no noise states), else zeros
        self._white = sensor_variance if (sensor_enabled and not held) else np.zeros(NOISE_SIZE)
        self.__dict__.update(self._live_settings(config))

        self._measured = list(MEASURED_INDICES)
        self._model = model_vector(self.model)
        #: 0: the noise states are never renewed (ekf_step's hold_steps)
        self._renewal_steps = self.hold_steps or 0
        # the kernel's arrays, updated in place: the estimate, the last good snapshot, work
        self.x = np.zeros(FILTER_SIZE)
        self.P = np.zeros((FILTER_SIZE, FILTER_SIZE))
        self._good_x = np.zeros(FILTER_SIZE)
        self._good_P = np.zeros((FILTER_SIZE, FILTER_SIZE))
        self._workspace = new_workspace()
        warm_kernels()                    # the compiled step loaded now, not in the first step
        self._steps = 0
        self._prev_k = -1                 # the graph step of the previous step
        self._last_nis = math.nan
        self._nis_sum = 0.0
        self._nan_restores = 0

    def _live_settings(self, config: dict) -> dict:
        """Q's spectral densities, R and P0 from the configuration (validated); a live change
        takes effect at the next prediction (Q dt is rebuilt) and update (R), P0 at the next
        reset."""
        extra = config_numbers(config, 'extra_measurement_variance', positive=True)
        R = np.diag(self._white + extra)
        q_rows = np.empty(STATE_SIZE)        # per-row spectral density of Q
        q_rows[0::2] = np.array(config_numbers(config, 'process_noise_pos', 6, nonnegative=True))
        q_rows[1::2] = np.array(config_numbers(config, 'process_noise_accel', 6, nonnegative=True))
        initial_variance = np.empty(STATE_SIZE)
        initial_variance[0::2] = np.array(config_numbers(config, 'initial_std_pos', 6, positive=True)) ** 2
        initial_variance[1::2] = np.array(config_numbers(config, 'initial_std_rate', 6, positive=True)) ** 2
        # ekf_step's: q, diag(R) (R is diagonal), the renewed noise states' variance
        noise_settings = np.concatenate([q_rows, np.diag(R), self.noise_state_variance])
        return {'R': R, 'q_rows': q_rows, 'initial_variance': initial_variance,
                '_noise_settings': noise_settings,
                '_R_diagonal': noise_settings[STATE_SIZE:STATE_SIZE + NOISE_SIZE]}

    # -- Observer interface ----------------------------------------------------------------
    def _reset(self, y0, u0):
        self.x[:] = 0.0
        self.x[self._measured] = y0
        self.P[:] = np.diag(np.concatenate([self.initial_variance, self.noise_state_variance]))
        self._good_x[:] = self.x
        self._good_P[:] = self.P
        self._steps = 0
        self._prev_k = -1                 # the graph step of the previous step
        self._last_nis = math.nan
        self._nis_sum = 0.0
        self._nan_restores = 0

    def _step(self, y, u_prev, dt):
        """Predict (not at the first step), renew the noise states, update: ekf_step."""
        k = self.start_step + self._steps
        nis, outcome = ekf_step(self.x, self.P, self._good_x, self._good_P, y, u_prev, dt,
                                self._steps == 0, k, self._prev_k, self._renewal_steps,
                                self._model, self._noise_settings, self._workspace)
        self._steps += 1
        self._prev_k = k
        if outcome != STEP_OK:
            self._nan_restores += 1
            self.report('nan', f'step {k}: {STEP_PROBLEMS[outcome]}; restored the last good '
                               f'estimate and covariance')
        else:
            self._last_nis = nis
            self._nis_sum += nis
        return self.x[:STATE_SIZE].copy()

    def diagnostics(self) -> dict:
        good_steps = self._steps - self._nan_restores
        P = self.P
        return {
            'position_variance_trace': float(P[0, 0] + P[2, 2] + P[4, 4]),
            'angle_variance_trace': float(P[6, 6] + P[8, 8] + P[10, 10]),
            'nis': float(self._last_nis),
            'nis_mean': float(self._nis_sum / good_steps) if good_steps > 0 else math.nan,
            'nan_restores': float(self._nan_restores),
        }
