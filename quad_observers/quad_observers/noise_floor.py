"""The analytic noise floor of a Luenberger observer on the plant's held measurement noise
(issue 24): what a perfect-model observer with the configured gains cannot do better than.

A perfect-model observer (the model, and so g_hat, exact) of one channel, Euler-stepped at
dt as the observers are (quad_observers.nn_kernels.observer_step, quad_observers.smo), has
the error e = x - x_hat = (position error, rate error) recursion

    e_k = G e_{k-1} - b n_k,    G = [[1 - dt f1, dt], [-dt f2, 1]],   b = dt [f1, f2]

driven by the measurement noise n_k alone (f1 = 2 omega, f2 = omega^2 for the double pole
of nn_observer.luenberger_gain; the SMO's linear part l1, l2). Timing: step k updates the
estimate of step k-1 with y_k (e_y = y_k - C x_hat_{k-1}) and publishes the result stamped
t_k, which the scorer pairs with the truth sample of t_k (engine/inprocess.py records both
at step k; evaluate/score.py pairs estimates and truth by stamp): e_k above is the error
that is scored, the estimate after its update with y_k.

The noise (quad_plant.noise.HeldNoise) is drawn at k % hold_steps == 0 and held for
hold_steps steps, independent between holds. Over one hold block j (steps jH .. jH + H - 1,
value v_j) the error at the end of the block is s_{j+1} = G^H s_j - S_H b v_j with
S_m = sum_{i<m} G^i, so the block-end covariance P (unit variance) solves the discrete
Lyapunov equation P = G^H P G^H' + (S_H b)(S_H b)' (scipy.linalg.solve_discrete_lyapunov),
and within the block, at phase m = k % H, cov(e_k) = G^(m+1) P G^(m+1)' + (S_(m+1) b)(S_(m+1) b)'
(v_j is independent of s_j). The scored MSE over a long flight is the average over the H
phases: `held_noise_floor`, a fraction of the noise variance sigma^2 (exact, no simulation).
(The average over a whole period would be the same for the estimate before its update,
P_0 = P_H; the per-phase profile, `held_noise_profile`, is not.)

ROS-free (numpy, scipy); `observer_floors` reads a run configuration.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.linalg import solve_discrete_lyapunov

#: The measured states, the order of the floors (quad_plant.dynamics.MEASURED_NAMES).
STATES = ('x', 'y', 'z', 'phi', 'theta', 'psi')


def _error_system(f1: float, f2: float, dt: float):
    f1, f2, dt = float(f1), float(f2), float(dt)
    for name, value in (('f1', f1), ('f2', f2)):
        if not (math.isfinite(value) and value >= 0):
            raise ValueError(f'{name} must be finite and >= 0, got {value!r}')
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f'dt must be finite and > 0, got {dt!r}')
    G = np.array([[1.0 - dt * f1, dt], [-dt * f2, 1.0]])
    radius = max(abs(np.linalg.eigvals(G)))
    if not radius < 1.0:
        raise ValueError(f'f1 = {f1:g}, f2 = {f2:g} at dt = {dt:g}: the Euler error recursion '
                         f'has spectral radius {radius:.6g} >= 1, no steady state')
    return G, dt * np.array([f1, f2])


def held_noise_profile(f1: float, f2: float, dt: float, hold_steps: int) -> np.ndarray:
    """The steady-state variance of the position-estimate error (a fraction of sigma^2) at
    each phase m = k % hold_steps of the hold (m = 0: the step that draws a new value), of
    the estimate published at step k (module docstring); shape (hold_steps,). ValueError
    for negative or non-finite gains, dt <= 0, hold_steps < 1 or an unstable recursion."""
    if isinstance(hold_steps, bool) or int(hold_steps) != hold_steps or hold_steps < 1:
        raise ValueError(f'hold_steps must be an integer >= 1, got {hold_steps!r}')
    H = int(hold_steps)
    G, b = _error_system(f1, f2, dt)
    powers, sums = [np.eye(2)], [np.zeros(2)]          # G^m and S_m b, m = 0 .. H
    for _ in range(H):
        sums.append(sums[-1] + powers[-1] @ b)
        powers.append(G @ powers[-1])
    P = solve_discrete_lyapunov(powers[H], np.outer(sums[H], sums[H]))
    return np.array([(powers[m] @ P @ powers[m].T)[0, 0] + sums[m][0] ** 2
                     for m in range(1, H + 1)])


def held_noise_floor(f1: float, f2: float, dt: float, hold_steps: int) -> float:
    """The steady-state MSE of the position estimate of a perfect-model observer with gains
    f1 (position row), f2 (rate row), Euler-stepped at dt, on measurement noise of unit
    variance held for hold_steps steps (independent between holds), averaged over the phase
    within a hold: what the scorer measures over a long flight, as a fraction of sigma^2
    (exact: the periodic steady state of the module docstring)."""
    return float(np.mean(held_noise_profile(f1, f2, dt, hold_steps)))


def luenberger_floor(omega: float, dt: float, hold_steps: int) -> float:
    """held_noise_floor of the double pole at omega (f1 = 2 omega, f2 = omega^2: the NN
    observers' F_M, nn_observer.luenberger_gain)."""
    omega = float(omega)
    return held_noise_floor(2.0 * omega, omega * omega, dt, hold_steps)


def _linear_gains(cfg: dict, name: str):
    """(f1, f2) per channel of observer `name`'s linear part, or None (not a Luenberger-type
    observer: the EKF, the truth oracle, a user class)."""
    from .nn_observer import NeuralLuenbergerObserver
    from .registry import load_class
    from .smo import SlidingModeObserver
    spec = (cfg.get('run', {}).get('observer_classes') or {}).get(name, name)
    try:
        cls = load_class(spec)
    except ValueError:
        return None
    section = cfg[name]
    if issubclass(cls, NeuralLuenbergerObserver):
        poles = [float(w) for w in section['observer_poles']]
        return [2.0 * w for w in poles], [w * w for w in poles]
    if issubclass(cls, SlidingModeObserver):
        return [float(v) for v in section['l1']], [float(v) for v in section['l2']]
    return None


def observer_floors(cfg: dict, name: str) -> dict | None:
    """{state: MSE floor} of observer `name` of the run configuration `cfg` (absolute: the
    fraction held_noise_floor times the plant's noise variance of the channel, 0 with the
    noise disabled), at cfg's rate and noise hold: the neural observers (MLNN, SHLNN and
    their instances) from observer_poles; the SMO from l1, l2, its linear part only (the
    switching terms k1, k2 are left out, so its floor is that of the same observer without
    them, not a bound of the SMO); None for any other observer. A channel whose gains have
    no steady state (an unstable Euler recursion, f2 = 0) gets None."""
    from quad_plant.noise import hold_steps_for
    gains = _linear_gains(cfg, name)
    if gains is None:
        return None
    rate = float(cfg['run']['rate_hz'])
    noise = cfg['plant']['noise']
    hold = hold_steps_for(noise['hold_s'], rate)
    variance = [float(v) for v in noise['variance']] if noise.get('enabled', True) \
        else [0.0] * len(STATES)
    floors = {}
    for state, f1, f2, var in zip(STATES, *gains, variance):
        try:
            floors[state] = held_noise_floor(f1, f2, 1.0 / rate, hold) * var
        except ValueError:
            floors[state] = None
    return floors
