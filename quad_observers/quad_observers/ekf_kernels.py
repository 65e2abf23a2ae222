"""The compiled step of the extended Kalman filter (quad_observers.ekf; issue 23).

`ekf_step` is the filter's whole step in one kernel (quad_msgs_py.jit): predict, renew the
held-noise states, update, NIS, the finiteness check and the last-good snapshot, on the
filter's preallocated float64 arrays (x (18,), P (18, 18) and the work buffers of
`new_workspace`), with explicit loops in a fixed order (no BLAS, no numpy products).
`nominal_euler_step` and `nominal_jacobian_values` are the nominal model (eq. 3) it uses,
also behind ekf.py's public helpers; `solve_augmented` the 6 x 6 solve.

The structure it exploits, all exact algebra:
- F = I + dt df_nom/dx: the identity plus 20 off-diagonal entries (TRANSITION_ROWS,
  TRANSITION_COLUMNS: dt at (2i, 2i + 1), dt times the 14 JACOBIAN_ENTRIES), so F P and
  (F P) F^T add those entries' multiples of rows / columns to a copy.
- H has two unit entries per row (the measured state 2i and its noise state 12 + i), so
  H x, P H^T, H P H^T and H P are sums of two entries.
- the Joseph form, with R diagonal and M = (I - KH) P = P - K (H P):
      (I - KH) P (I - KH)^T + K R K^T = M - (M H^T) K^T + K R K^T = M + (K R - M H^T) K^T
  then P = (P + P^T) / 2.
- S is solved for K^T and S^-1 e together, as one augmented system [S | (P H^T)^T | e].
The numbers are the same compiled and uncompiled (NUMBA_DISABLE_JIT=1), bit for bit.
"""
from __future__ import annotations

import math

import numpy as np

from quad_msgs_py.jit import kernel
from quad_plant.angles import wrap_angle_value
from quad_plant.dynamics import (IX, IY, IZ, MASS, ROTOR_INERTIA, STATE_SIZE, accelerations_of,
                                 warm_model)
from quad_plant.mixing import commanded_gyro_speed

NOISE_SIZE = 6
FILTER_SIZE = STATE_SIZE + NOISE_SIZE
PSI_CHANNEL = 5                    # index of psi among the measured outputs

#: The entries of df_nom/dx that depend on the state (the others: 1 at (2i, 2i + 1), else 0).
JACOBIAN_ENTRIES = ((1, 6), (1, 8), (1, 10), (3, 6), (3, 8), (3, 10), (5, 6), (5, 8),
                    (7, 9), (7, 11), (9, 7), (9, 11), (11, 7), (11, 9))
#: The off-diagonal entries of F = I + dt df_nom/dx: (2i, 2i + 1) (value dt), then
#: JACOBIAN_ENTRIES (dt times `nominal_jacobian_values`); F's diagonal is 1. (Arrays: the
#: kernels index them in loops, which a tuple makes slow.)
TRANSITION_ROWS = np.array((0, 2, 4, 6, 8, 10) + tuple(row for row, _ in JACOBIAN_ENTRIES))
TRANSITION_COLUMNS = np.array((1, 3, 5, 7, 9, 11) + tuple(col for _, col in JACOBIAN_ENTRIES))
TRANSITION_ROWS.setflags(write=False)
TRANSITION_COLUMNS.setflags(write=False)
TRANSITION_ENTRIES = len(TRANSITION_ROWS)

#: ekf_step's outcomes: the estimate accepted, or restored from the last good snapshot.
STEP_OK, STEP_SINGULAR, STEP_NOT_FINITE = 0, 1, 2


# -- the nominal model (eq. 3) --------------------------------------------------------------
@kernel
def nominal_euler_step(x, U1, U2, U3, U4, gyro, model, dt):
    """x[:12] <- x + dt f_nom(x, U), in place: one forward-Euler step of eq. (3) without
    disturbances (f_nom: the rates, then the accelerations of eq. (1))."""
    acc = accelerations_of(x[6], x[7], x[8], x[9], x[10], x[11], U1, U2, U3, U4, gyro, model)
    for i in range(6):
        x[2 * i] = x[2 * i] + dt * x[2 * i + 1]
        x[2 * i + 1] = x[2 * i + 1] + dt * acc[i]


@kernel
def nominal_jacobian_values(x, U1, gyro, model):
    """The values of JACOBIAN_ENTRIES of df_nom/dx at x (U and gyro do not depend on x)."""
    phi, theta, psi = x[6], x[8], x[10]
    phid, thetad, psid = x[7], x[9], x[11]
    cphi, sphi = math.cos(phi), math.sin(phi)
    cth, sth = math.cos(theta), math.sin(theta)
    cpsi, spsi = math.cos(psi), math.sin(psi)
    thrust = U1 / model[MASS]
    Ix, Iy, Iz, Jr = model[IX], model[IY], model[IZ], model[ROTOR_INERTIA]
    return (
        # xdd = (cphi sth cpsi + sphi spsi) T
        (-sphi * sth * cpsi + cphi * spsi) * thrust,
        cphi * cth * cpsi * thrust,
        (-cphi * sth * spsi + sphi * cpsi) * thrust,
        # ydd = (cphi sth spsi - sphi cpsi) T
        (-sphi * sth * spsi - cphi * cpsi) * thrust,
        cphi * cth * spsi * thrust,
        (cphi * sth * cpsi + sphi * spsi) * thrust,
        # zdd = -g + cphi cth T
        -sphi * cth * thrust,
        -cphi * sth * thrust,
        # phidd = thetad psid (Iy - Iz)/Ix - Jr/Ix thetad gyro + l U2/Ix
        psid * (Iy - Iz) / Ix - Jr / Ix * gyro,
        thetad * (Iy - Iz) / Ix,
        # thetadd = phid psid (Iz - Ix)/Iy - Jr/Iy phid gyro + l U3/Iy
        psid * (Iz - Ix) / Iy - Jr / Iy * gyro,
        phid * (Iz - Ix) / Iy,
        # psidd = phid thetad (Ix - Iy)/Iz + U4/Iz
        thetad * (Ix - Iy) / Iz,
        phid * (Ix - Iy) / Iz,
    )


# -- the 6 x 6 solve --------------------------------------------------------------------------
@kernel
def solve_augmented(augmented):
    """[A | B] <- [. | A^-1 B] in place (A square, the first rows-many columns) by Gaussian
    elimination with partial pivoting on the augmented rows, then back substitution (the
    operations of an LU factorisation and its two triangular solves, every column of B side
    by side); False if a pivot is zero or not a number (A singular or not finite)."""
    n, columns = augmented.shape[0], augmented.shape[1]
    for k in range(n):
        pivot_row, largest = k, abs(augmented[k, k])
        for i in range(k + 1, n):
            if abs(augmented[i, k]) > largest:
                pivot_row, largest = i, abs(augmented[i, k])
        if not largest > 0.0:
            return False
        if pivot_row != k:
            for j in range(k, columns):
                augmented[k, j], augmented[pivot_row, j] = augmented[pivot_row, j], augmented[k, j]
        for i in range(k + 1, n):
            factor = augmented[i, k] / augmented[k, k]
            for j in range(k + 1, columns):
                augmented[i, j] -= factor * augmented[k, j]
    for i in range(n - 1, -1, -1):
        for j in range(i + 1, n):
            factor = augmented[i, j]
            for c in range(n, columns):
                augmented[i, c] -= factor * augmented[j, c]
        diagonal = augmented[i, i]
        for c in range(n, columns):
            augmented[i, c] /= diagonal
    return True


# -- the filter step ---------------------------------------------------------------------------
#: The filter's noise settings as ekf_step takes them, one vector: Q's spectral densities
#: per state row (12), R's diagonal (6), the variance of a renewed noise state (6).
_R_START, NOISE_SETTINGS_SIZE = STATE_SIZE, STATE_SIZE + 2 * NOISE_SIZE
_RENEWAL_START = _R_START + NOISE_SIZE

#: The work buffers, one float64 array (`workspace_views`): the off-diagonal entries of F
#: (20), an 18 x 18 matrix, the augmented system [S | (P H^T)^T | e] (6 x 25), H P (6 x 18),
#: the innovation (6), a row of K R - M H^T (6).
_TRANSITION_END = TRANSITION_ENTRIES
_SQUARE_END = _TRANSITION_END + FILTER_SIZE * FILTER_SIZE
_AUGMENTED_END = _SQUARE_END + NOISE_SIZE * (NOISE_SIZE + FILTER_SIZE + 1)
_HP_END = _AUGMENTED_END + NOISE_SIZE * FILTER_SIZE
_INNOVATION_END = _HP_END + NOISE_SIZE
WORKSPACE_SIZE = _INNOVATION_END + NOISE_SIZE


def new_workspace() -> np.ndarray:
    """ekf_step's work buffers (`workspace_views`)."""
    return np.zeros(WORKSPACE_SIZE)


@kernel
def workspace_views(workspace):
    """(transition, square, augmented, hp, innovation, row): views of `workspace`."""
    n, m = FILTER_SIZE, NOISE_SIZE
    transition = workspace[0:_TRANSITION_END]
    square = workspace[_TRANSITION_END:_SQUARE_END].reshape((n, n))
    augmented = workspace[_SQUARE_END:_AUGMENTED_END].reshape((m, m + n + 1))
    hp = workspace[_AUGMENTED_END:_HP_END].reshape((m, n))
    innovation = workspace[_HP_END:_INNOVATION_END]
    row = workspace[_INNOVATION_END:WORKSPACE_SIZE]
    return transition, square, augmented, hp, innovation, row


@kernel
def predict(x, P, u, dt, model, q_rows, transition, square):
    """x_{k|k-1}, P_{k|k-1} = F P F^T + Q dt from x_{k-1|k-1}, P_{k-1|k-1} and u_{k-1}, in
    place; the noise states are held. `square` holds F P."""
    U1, U2, U3, U4 = u[0], u[1], u[2], u[3]
    gyro = commanded_gyro_speed(U1, U2, U3, U4, model)      # gyro_speed(unmix(u))
    jacobian = nominal_jacobian_values(x, U1, gyro, model)
    for e in range(6):
        transition[e] = dt
    for e in range(len(JACOBIAN_ENTRIES)):
        transition[6 + e] = dt * jacobian[e]
    nominal_euler_step(x, U1, U2, U3, U4, gyro, model, dt)
    n = FILTER_SIZE
    for r in range(n):                                      # F P
        for j in range(n):
            square[r, j] = P[r, j]
    for e in range(TRANSITION_ENTRIES):
        row, column, value = TRANSITION_ROWS[e], TRANSITION_COLUMNS[e], transition[e]
        for j in range(n):
            square[row, j] += value * P[column, j]
    for i in range(n):                                      # (F P) F^T
        for j in range(n):
            P[i, j] = square[i, j]
        for e in range(TRANSITION_ENTRIES):
            P[i, TRANSITION_ROWS[e]] += transition[e] * square[i, TRANSITION_COLUMNS[e]]
    for i in range(STATE_SIZE):                             # + Q dt
        P[i, i] += q_rows[i] * dt


@kernel
def renew_noise(x, P, renewal_variance):
    """A fresh held noise value is drawn at this step: n_hat = 0, P_nn = diag(variance),
    P_xn = 0 (in place)."""
    for a in range(STATE_SIZE, FILTER_SIZE):
        x[a] = 0.0
        for b in range(FILTER_SIZE):
            P[a, b] = 0.0
            P[b, a] = 0.0
        P[a, a] = renewal_variance[a - STATE_SIZE]


@kernel
def update(x, P, y, R_diagonal, square, augmented, hp, innovation, row):
    """Incorporate y_k (in place): innovation e = y - H x (psi wrapped), S = H P H^T + R,
    K = P H^T S^-1 (augmented = [S | (P H^T)^T | e] solved: [. | K^T | S^-1 e]), x += K e,
    the Joseph form (module docstring; `row` holds a row of K R - M H^T); returns (True,
    the NIS e^T S^-1 e), or (False, NaN) if a pivot of S is zero or not a number."""
    n, m = FILTER_SIZE, NOISE_SIZE
    gain, solved = m, m + n                                 # augmented's K^T and S^-1 e columns
    for i in range(m):                                      # y - H x
        innovation[i] = y[i] - (x[2 * i] + x[STATE_SIZE + i])
    innovation[PSI_CHANNEL] = wrap_angle_value(innovation[PSI_CHANNEL])
    for r in range(n):                                      # (P H^T)^T
        for i in range(m):
            augmented[i, gain + r] = P[r, 2 * i] + P[r, STATE_SIZE + i]
    for i in range(m):                                      # S = H (P H^T) + R
        for j in range(m):
            augmented[i, j] = augmented[j, gain + 2 * i] + augmented[j, gain + STATE_SIZE + i]
        augmented[i, i] += R_diagonal[i]
        augmented[i, solved] = innovation[i]
    if not solve_augmented(augmented):
        return False, math.nan
    for r in range(n):                                      # x += K e
        correction = 0.0
        for i in range(m):
            correction += augmented[i, gain + r] * innovation[i]
        x[r] = x[r] + correction
    for i in range(m):                                      # H P
        for j in range(n):
            hp[i, j] = P[2 * i, j] + P[STATE_SIZE + i, j]
    for r in range(n):                                      # M = P - K (H P)
        for j in range(n):
            total = P[r, j]
            for i in range(m):
                total -= augmented[i, gain + r] * hp[i, j]
            square[r, j] = total
    for r in range(n):                                      # M + (K R - M H^T) K^T
        for i in range(m):
            row[i] = (augmented[i, gain + r] * R_diagonal[i]
                      - (square[r, 2 * i] + square[r, STATE_SIZE + i]))
        for s in range(n):
            total = square[r, s]
            for i in range(m):
                total += row[i] * augmented[i, gain + s]
            square[r, s] = total
    for r in range(n):                                      # (P + P^T) / 2
        for s in range(n):
            P[r, s] = 0.5 * (square[r, s] + square[s, r])
    nis = 0.0
    for i in range(m):
        nis += innovation[i] * augmented[i, solved]
    return True, nis


@kernel
def all_finite(x, P, value):
    """Every element of x (1-d), P (2-d) and value finite."""
    finite = math.isfinite(value)
    for a in range(x.shape[0]):
        finite &= math.isfinite(x[a])
    for a in range(P.shape[0]):
        for b in range(P.shape[1]):
            finite &= math.isfinite(P[a, b])
    return finite


@kernel
def copy_state(to_x, to_P, x, P):
    """to_x, to_P <- x, P (1-d, 2-d of the same shapes)."""
    for a in range(x.shape[0]):
        to_x[a] = x[a]
    for a in range(P.shape[0]):
        for b in range(P.shape[1]):
            to_P[a, b] = P[a, b]


@kernel
def ekf_step(x, P, good_x, good_P, y, u, dt, first_step, k, previous_k, hold_steps, model,
             noise_settings, workspace):
    """One filter step at graph step k (ekf.py's docstring): predict with u_{k-1} (not at
    the first step after reset), renew the noise states if a hold boundary lies in
    (previous_k, k] (hold_steps 0: never), update with y_k. Returns (NIS, STEP_OK) and
    keeps x, P as the last good snapshot (good_x, good_P); or, if S is singular or x, P or
    the NIS not finite, restores x, P from the snapshot and returns (NaN, STEP_SINGULAR or
    STEP_NOT_FINITE). noise_settings: NOISE_SETTINGS_SIZE (above); workspace: `new_workspace`."""
    transition, square, augmented, hp, innovation, row = workspace_views(workspace)
    if not first_step:
        predict(x, P, u, dt, model, noise_settings[:_R_START], transition, square)
    # k % hold_steps == 0 stepping every step; over skipped steps (realtime), a renewal that
    # was skipped is not lost
    if hold_steps > 0 and (k % hold_steps == 0 if first_step or k == previous_k + 1
                           else k // hold_steps > previous_k // hold_steps):
        renew_noise(x, P, noise_settings[_RENEWAL_START:])
    solved, nis = update(x, P, y, noise_settings[_R_START:_RENEWAL_START], square, augmented,
                         hp, innovation, row)
    if solved and all_finite(x, P, nis):
        copy_state(good_x, good_P, x, P)
        return nis, STEP_OK
    copy_state(x, P, good_x, good_P)
    return math.nan, STEP_NOT_FINITE if solved else STEP_SINGULAR


def warm_kernels() -> None:
    """Compile (or load) this module's kernels for the argument types the filter uses."""
    model = warm_model()
    x, P = np.zeros(FILTER_SIZE), np.eye(FILTER_SIZE)
    nominal_euler_step(np.zeros(STATE_SIZE), 1.0, 0.0, 0.0, 0.0, 0.0, model, 0.005)
    nominal_jacobian_values(np.zeros(STATE_SIZE), 1.0, 0.0, model)
    ekf_step(x, P, x.copy(), P.copy(), np.zeros(NOISE_SIZE), np.ones(4), 0.005, True, 0, -1,
             20, model, np.ones(NOISE_SETTINGS_SIZE), new_workspace())
