"""Extended Kalman filter on the nominal model, with the sensor's held noise as states.

State (18): z = [x (12, eq. 2 order), n (6)], n the sensor noise currently held on the
measured outputs (x, y, z, phi, theta, psi).

Process model (forward Euler of eq. 3 at the graph step, as in smo.py):
    x_{k+1} = x_k + dt f_nom(x_k, u_k) + w_k,       w_k ~ N(0, diag(q) dt)
    n_{k+1} = n_k                                     within a hold
f_nom: velocities on the position/angle rows, `quad_plant.dynamics.accelerations` with the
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
S = H P H^T + R, gain K = P H^T S^-1 by a linear solve, Joseph-form covariance
P = (I - KH) P (I - KH)^T + K R K^T, then P = (P + P^T) / 2.

Reset(y0, u0): positions and angles from y0, rates 0, n_hat = 0; P0 diagonal with
initial_std_pos^2, initial_std_rate^2 and P_nn = diag(sensor.variance) (or 0, see above).
The prior mean is y0 itself, so the first update uses y0 twice; with initial_std_pos well
above the sensor's standard deviation this costs little.

Numerical guard: if a step produces a non-finite x or P (or a singular S), x and P are
restored to the last good snapshot (that of the previous step), a 'nan' event is reported,
and that snapshot's finite estimate is returned. diagnostics(): traces of the position and
angle covariance, the last and the mean NIS (E = 6 for a consistent filter), restores.

Cost: about 70-80 us per step (18 x 18 numpy products, one 6 x 6 solve).
"""
from __future__ import annotations

import math

import numpy as np

from quad_plant.angles import wrap_angle_error
from quad_plant.dynamics import MEASURED_INDICES, STATE_SIZE, accelerations
from quad_plant.mixing import gyro_speed, unmix
from quad_plant.noise import hold_steps_for
from quad_plant.params import VehicleParams, vehicle_params

from .base import Observer, config_numbers

NOISE_SIZE = 6
FILTER_SIZE = STATE_SIZE + NOISE_SIZE
PSI_CHANNEL = 5                    # index of psi among the measured outputs
NOISE_MODELS = ('held', 'white')

# -- the discrete nominal model ---------------------------------------------------------
def nominal_step(x, U, gyro: float, p: VehicleParams, dt: float) -> np.ndarray:
    """x + dt f_nom(x, U): one forward-Euler step of eq. (3) without disturbances."""
    acc = accelerations(x, U[0], U[1], U[2], U[3], gyro, p)
    f = np.empty(STATE_SIZE)
    f[0::2] = x[1::2]
    f[1::2] = acc
    return np.asarray(x, dtype=float) + dt * f


def nominal_jacobian(x, U, gyro: float, p: VehicleParams) -> np.ndarray:
    """df_nom/dx (12, 12), analytic (U and gyro do not depend on x)."""
    phi, theta, psi = x[6], x[8], x[10]
    phid, thetad, psid = x[7], x[9], x[11]
    cphi, sphi = math.cos(phi), math.sin(phi)
    cth, sth = math.cos(theta), math.sin(theta)
    cpsi, spsi = math.cos(psi), math.sin(psi)
    thrust = U[0] / p.mass
    Ix, Iy, Iz, Jr = p.Ix, p.Iy, p.Iz, p.rotor_inertia
    A = np.zeros((STATE_SIZE, STATE_SIZE))
    for i in range(6):
        A[2 * i, 2 * i + 1] = 1.0
    # xdd = (cphi sth cpsi + sphi spsi) T
    A[1, 6] = (-sphi * sth * cpsi + cphi * spsi) * thrust
    A[1, 8] = cphi * cth * cpsi * thrust
    A[1, 10] = (-cphi * sth * spsi + sphi * cpsi) * thrust
    # ydd = (cphi sth spsi - sphi cpsi) T
    A[3, 6] = (-sphi * sth * spsi - cphi * cpsi) * thrust
    A[3, 8] = cphi * cth * spsi * thrust
    A[3, 10] = (cphi * sth * cpsi + sphi * spsi) * thrust
    # zdd = -g + cphi cth T
    A[5, 6] = -sphi * cth * thrust
    A[5, 8] = -cphi * sth * thrust
    # phidd = thetad psid (Iy - Iz)/Ix - Jr/Ix thetad gyro + l U2/Ix
    A[7, 9] = psid * (Iy - Iz) / Ix - Jr / Ix * gyro
    A[7, 11] = thetad * (Iy - Iz) / Ix
    # thetadd = phid psid (Iz - Ix)/Iy - Jr/Iy phid gyro + l U3/Iy
    A[9, 7] = psid * (Iz - Ix) / Iy - Jr / Iy * gyro
    A[9, 11] = phid * (Iz - Ix) / Iy
    # psidd = phid thetad (Ix - Iy)/Iz + U4/Iz
    A[11, 7] = thetad * (Ix - Iy) / Iz
    A[11, 9] = phid * (Ix - Iy) / Iz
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
        extra = config_numbers(config, 'extra_measurement_variance', positive=True)
        white = sensor_variance if (sensor_enabled and not held) else np.zeros(NOISE_SIZE)
        self.R = np.diag(white + extra)
        self.q_rows = np.empty(STATE_SIZE)        # per-row spectral density of Q
        self.q_rows[0::2] = np.array(config_numbers(config, 'process_noise_pos', 6, nonnegative=True))
        self.q_rows[1::2] = np.array(config_numbers(config, 'process_noise_accel', 6, nonnegative=True))
        self.initial_variance = np.empty(STATE_SIZE)
        self.initial_variance[0::2] = np.array(config_numbers(config, 'initial_std_pos', 6, positive=True)) ** 2
        self.initial_variance[1::2] = np.array(config_numbers(config, 'initial_std_rate', 6, positive=True)) ** 2

        self._measured = list(MEASURED_INDICES)
        self._noise = slice(STATE_SIZE, FILTER_SIZE)
        self.H = np.zeros((NOISE_SIZE, FILTER_SIZE))
        self.H[np.arange(6), self._measured] = 1.0
        self.H[np.arange(6), STATE_SIZE + np.arange(6)] = 1.0
        self._identity = np.eye(FILTER_SIZE)
        self.x = np.zeros(FILTER_SIZE)
        self.P = np.zeros((FILTER_SIZE, FILTER_SIZE))
        self._good = (self.x.copy(), self.P.copy())
        self._steps = 0
        self._last_nis = math.nan
        self._nis_sum = 0.0
        self._nan_restores = 0

    # -- Observer interface ----------------------------------------------------------------
    def _reset(self, y0, u0):
        self.x = np.zeros(FILTER_SIZE)
        self.x[self._measured] = y0
        self.P = np.diag(np.concatenate([self.initial_variance, self.noise_state_variance]))
        self._good = (self.x.copy(), self.P.copy())
        self._steps = 0
        self._last_nis = math.nan
        self._nis_sum = 0.0
        self._nan_restores = 0

    def _step(self, y, u_prev, dt):
        k = self.start_step + self._steps
        try:
            with np.errstate(invalid='ignore', over='ignore', divide='ignore'):  # checked below
                if self._steps > 0:
                    self._predict(u_prev, dt)
                if self.hold_steps is not None and k % self.hold_steps == 0:
                    self._renew_noise()
                nis = self._update(y)
        except np.linalg.LinAlgError as exc:
            nis, problem = math.nan, f'linear algebra failed ({exc})'
        else:
            problem = None if (np.all(np.isfinite(self.x)) and np.all(np.isfinite(self.P))
                               and math.isfinite(nis)) else 'state or covariance not finite'
        self._steps += 1
        if problem is not None:
            self.x, self.P = self._good[0].copy(), self._good[1].copy()
            self._nan_restores += 1
            self.report('nan', f'step {k}: {problem}; restored the last good estimate and '
                               f'covariance')
        else:
            self._good = (self.x.copy(), self.P.copy())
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

    # -- filter steps --------------------------------------------------------------------
    def _predict(self, u, dt):
        """x_{k|k-1}, P_{k|k-1} from x_{k-1|k-1}, P_{k-1|k-1} and u_{k-1}; n is held."""
        x = self.x[:STATE_SIZE]
        gyro = gyro_speed(unmix(u, self.model))
        F = self._identity.copy()
        F[:STATE_SIZE, :STATE_SIZE] += dt * nominal_jacobian(x, u, gyro, self.model)
        self.x[:STATE_SIZE] = nominal_step(x, u, gyro, self.model, dt)
        P = F @ self.P @ F.T
        P[np.arange(STATE_SIZE), np.arange(STATE_SIZE)] += self.q_rows * dt
        self.P = P

    def _renew_noise(self):
        """A fresh held noise value is drawn at this step: forget the old one."""
        self.x[self._noise] = 0.0
        self.P[self._noise, :] = 0.0
        self.P[:, self._noise] = 0.0
        self.P[self._noise, self._noise] = np.diag(self.noise_state_variance)

    def _update(self, y) -> float:
        """Incorporate y_k; returns the normalised innovation squared e^T S^-1 e."""
        innovation = y - self.H @ self.x
        innovation[PSI_CHANNEL] = wrap_angle_error(innovation[PSI_CHANNEL])
        PHt = self.P @ self.H.T
        S = self.H @ PHt + self.R
        solved = np.linalg.solve(S, np.column_stack([PHt.T, innovation]))
        K = solved[:, :FILTER_SIZE].T
        self.x = self.x + K @ innovation
        I_KH = self._identity - K @ self.H
        P = I_KH @ self.P @ I_KH.T + K @ self.R @ K.T
        self.P = 0.5 * (P + P.T)
        return float(innovation @ solved[:, FILTER_SIZE])
