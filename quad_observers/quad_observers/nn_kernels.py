"""The neural Luenberger observers' step as one compiled kernel (quad_msgs_py.jit, issue 23).

`observer_step` is the whole per-step computation of
:class:`quad_observers.nn_observer.NeuralLuenbergerObserver` (the equations are in that
module's docstring): the output error e_y, the network input z_0 of the input set and its
normalisation, the forward pass (eq. 7), the max_output clamp, the optional nominal prior,
eq. (10), and when adapting the back-propagation of eq. (14)-(15), the learning law eq. (16)
with the e-modification and the projection of each layer onto its drift ball. The Python
class keeps the rare paths (recovery from a non-finite step, events, counters).

Layout: the weights are one flat vector theta = [W_1, ..., W_L, b_1, ..., b_L], W_i row-major
of shape (sizes[i], sizes[i - 1]), updated in place; `sizes` = [n_0, n_1, ..., n_L] (int64)
describes it. `weights` holds three such vectors as rows: theta, the initial weights (the
drift balls' centres) and the last good snapshot. `work` is the step's output and scratch
(`work_views`): the new estimate, the raw network input, `values` = [z_0, z_1, ..., z_{L-1},
g] (each layer's input and the network's output), the gradient (theta's layout, its bias
part holding the deltas dJ/db_i = delta_i) and the layer norms. `settings` packs the live
gains (`pack_settings`, the indices below). Few arrays: numba's call costs per array.

Sums and products are explicit loops in a fixed order (no BLAS): the matrix-vector products
in index order, the squared norms in four interleaved partial sums (`sum_of_squares`), so
the numbers are the same on every CPU and uncompiled; they differ from numpy's (BLAS,
pairwise) sums in the last bits only.
"""
from __future__ import annotations

import math

import numpy as np

from quad_msgs_py.jit import kernel
from quad_plant.angles import wrap_angle_value
from quad_plant.dynamics import accelerations_of
from quad_plant.mixing import commanded_gyro_speed

#: The network input sets (nn_observer.INPUT_SETS): [U, e_y], [x_hat, U], [U].
INPUT_PAPER, INPUT_STATE, INPUT_CONTROLS = range(3)
#: The model priors (nn_observer.MODEL_PRIORS): none, f_nom(x_hat, u).
PRIOR_NONE, PRIOR_NOMINAL = range(2)

#: Indices of the settings vector: adapt (1 or 0), beta, eta, K_M, xi_M, whether the hidden
#: biases' rates use |b_L| (1 or 0); then 6 values each of F_M's 2 omega_i (F1) and
#: omega_i^2 (F2), max_output, the 36 of S^T (row-major) and the drift radius of each layer.
(ADAPT, LEARNING_RATE_HIDDEN, LEARNING_RATE_OUTPUT, E_MODIFICATION, XI,
 BIAS_OUTPUT_NORM) = range(6)
F1, F2, MAX_OUTPUT, SENSITIVITY_T, RADIUS = 6, 12, 18, 24, 60


def pack_settings(adapt, beta, eta, e_modification, xi, bias_output_norm, f1, f2, max_output,
                  sensitivity, radius) -> np.ndarray:
    """The settings vector of `observer_step` (indices above); sensitivity is S (6x6)."""
    return np.concatenate([
        [float(adapt), beta, eta, e_modification, xi, float(bias_output_norm)],
        f1, f2, max_output, np.asarray(sensitivity, dtype=float).T.ravel(), radius])


@kernel
def work_size(sizes, n_theta):
    """The length of the work vector (`work_views`) for the layer sizes and len(theta)."""
    n_values = 0
    for n in sizes:
        n_values += n
    return 12 + sizes[0] + n_values + n_theta + len(sizes)


@kernel
def work_views(work, sizes, n_theta):
    """The parts of the work vector: the new estimate (12), the raw network input (n_0),
    values (z_0, ..., z_{L-1}, g), the gradient (len(theta)) and the layer norms (L + 1)."""
    n_values = 0
    for n in sizes:
        n_values += n
    raw = 12 + sizes[0]
    gradient = raw + n_values
    norms = gradient + n_theta
    return work[:12], work[12:raw], work[raw:gradient], work[gradient:norms], work[norms:]


@kernel
def weight_count(sizes):
    """The number of weights of W_1 .. W_L (the offset of b_1 in theta)."""
    count = 0
    for i in range(1, len(sizes)):
        count += sizes[i - 1] * sizes[i]
    return count


@kernel
def layer_arrays(theta, sizes, i):
    """Flat views of W_i (sizes[i] rows of sizes[i - 1], row-major) and b_i in theta (or in
    a vector of its layout: the gradient, the initial weights)."""
    weight, bias = 0, weight_count(sizes)
    for j in range(1, i):
        weight += sizes[j - 1] * sizes[j]
        bias += sizes[j]
    n_in, n_out = sizes[i - 1], sizes[i]
    return theta[weight:weight + n_out * n_in], theta[bias:bias + n_out]


@kernel
def layer_values(values, sizes, i):
    """A view of z_i in values (z_L: the network's output)."""
    start = 0
    for j in range(i):
        start += sizes[j]
    return values[start:start + sizes[i]]


@kernel
def sum_of_squares(a):
    """sum_k a_k^2 in a fixed order: four interleaved partial sums (k mod 4: four additions
    in flight), added pairwise, then the tail."""
    n = len(a) - len(a) % 4
    s0 = s1 = s2 = s3 = 0.0
    for k in range(0, n, 4):
        s0 += a[k] * a[k]
        s1 += a[k + 1] * a[k + 1]
        s2 += a[k + 2] * a[k + 2]
        s3 += a[k + 3] * a[k + 3]
    s = (s0 + s1) + (s2 + s3)
    for k in range(n, len(a)):
        s += a[k] * a[k]
    return s


@kernel
def squared_distance(a, b):
    """sum_k (a_k - b_k)^2 in sum_of_squares' order."""
    n = len(a) - len(a) % 4
    s0 = s1 = s2 = s3 = 0.0
    for k in range(0, n, 4):
        d0, d1, d2, d3 = a[k] - b[k], a[k + 1] - b[k + 1], a[k + 2] - b[k + 2], a[k + 3] - b[k + 3]
        s0 += d0 * d0
        s1 += d1 * d1
        s2 += d2 * d2
        s3 += d3 * d3
    s = (s0 + s1) + (s2 + s3)
    for k in range(n, len(a)):
        d = a[k] - b[k]
        s += d * d
    return s


@kernel
def forward(theta, sizes, values):
    """Eq. (7): z_i = sigma(W_i z_{i-1} + b_i) (i < L), g = W_L z_{L-1} + b_L, from z_0 =
    values[:n_0] into the rest of `values`. sigma is nn.sigmoid's two-sided form
    exp(min(a, 0)) / (1 + exp(-|a|)) (no overflow; a NaN stays NaN)."""
    L = len(sizes) - 1
    for i in range(1, L + 1):
        W, b = layer_arrays(theta, sizes, i)
        z_in, z_out = layer_values(values, sizes, i - 1), layer_values(values, sizes, i)
        n_in = len(z_in)
        for r in range(len(z_out)):
            W_r = W[r * n_in:(r + 1) * n_in]
            a = 0.0
            for c in range(n_in):
                a += W_r[c] * z_in[c]
            a += b[r]
            if i < L:                                # exp(min(a, 0)) is 1 or exp(-|a|)
                t = math.exp(-abs(a))
                a = (1.0 if a >= 0.0 else t) / (t + 1.0)
            z_out[r] = a


@kernel
def backpropagate(theta, sizes, values, settings, e_y, gradient):
    """dJ/dW_i and dJ/db_i of eq. (14)-(15) for the activations of the last `forward`, with
    dJ/dg_hat = S^T e_y (the static sensitivity, eq. 15), into `gradient`."""
    L = len(sizes) - 1
    delta = layer_arrays(gradient, sizes, L)[1]      # delta_L = dJ/db_L = dJ/dg_hat
    for r in range(6):                               # eq. (15)
        s = 0.0
        for c in range(6):
            s += settings[SENSITIVITY_T + 6 * r + c] * e_y[c]
        delta[r] = s
    for i in range(L, 0, -1):
        W = layer_arrays(theta, sizes, i)[0]
        dW, delta = layer_arrays(gradient, sizes, i)
        z_in = layer_values(values, sizes, i - 1)
        n_in = len(z_in)
        for r in range(len(delta)):                  # dJ/dW_i = delta_i z_{i-1}^T
            dW_r, d = dW[r * n_in:(r + 1) * n_in], delta[r]
            for c in range(n_in):
                dW_r[c] = d * z_in[c]
        if i > 1:
            # eq. (14): delta_{i-1} = (delta_i W_i) z_{i-1} (1 - z_{i-1}), sigma' = z (1 - z);
            # delta_i W_i summed over the rows r in order, all columns at once
            below = layer_arrays(gradient, sizes, i - 1)[1]
            for c in range(n_in):
                below[c] = 0.0
            for r in range(len(delta)):
                W_r, d = W[r * n_in:(r + 1) * n_in], delta[r]
                for c in range(n_in):
                    below[c] += d * W_r[c]
            for c in range(n_in):
                z = z_in[c]
                below[c] = below[c] * z * (1.0 - z)


@kernel
def adapt(theta, initial, sizes, gradient, settings, error_norm, dt, layer_norms):
    """Eq. (16) for every layer, Euler over dt, with the e-modification leak K |e_y| theta:

        W_i += dt (-beta / prod_{j=i+1}^{L-1} (|W_j|_F + xi) dJ/dW_i - K |e_y| W_i)  (i < L)
        b_i += dt (-beta |b_L| / prod_{j=i+1}^{L} (|W_j|_F + xi) dJ/db_i - K |e_y| b_i)
        W_L, b_L: the rate eta

    (|b_L| is 1 unless bias_factor_output_norm; the norms and |b_L| are those before the
    update), then each layer back onto its drift ball |[W_i b_i] - [W_i0 b_i0]|_F <=
    radius_i (along the drift). From the output layer down, so that each layer's norm is
    taken (into layer_norms, L + 1) before its update and the layers below, which need it.
    Returns (the number of layers projected, whether every layer's drift is finite, which
    proves every weight finite)."""
    L = len(sizes) - 1
    beta, eta = settings[LEARNING_RATE_HIDDEN], settings[LEARNING_RATE_OUTPUT]
    leak = settings[E_MODIFICATION] * error_norm
    output_bias_norm = 1.0
    if settings[BIAS_OUTPUT_NORM] != 0.0:
        output_bias_norm = math.sqrt(sum_of_squares(layer_arrays(theta, sizes, L)[1]))
    projections = 0
    finite = True
    for i in range(L, 0, -1):
        if i == L:
            rate_W = rate_b = eta
        else:
            product = 1.0                            # left to right, as math.prod
            for j in range(i + 1, L):
                product *= layer_norms[j]
            rate_W = beta / product
            rate_b = beta * output_bias_norm / (product * layer_norms[L])
        W, b = layer_arrays(theta, sizes, i)
        dW, db = layer_arrays(gradient, sizes, i)
        W0, b0 = layer_arrays(initial, sizes, i)
        if i > 1:                                    # (no rate uses |W_1|)
            layer_norms[i] = math.sqrt(sum_of_squares(W)) + settings[XI]
        for k in range(len(W)):
            W[k] = W[k] + (-rate_W * dW[k] - W[k] * leak) * dt
        for k in range(len(b)):
            b[k] = b[k] + (-rate_b * db[k] - b[k] * leak) * dt
        drift = math.sqrt(squared_distance(W, W0) + squared_distance(b, b0))
        finite = finite and math.isfinite(drift)
        radius = settings[RADIUS + i - 1]
        if drift > radius:
            shrink = radius / drift
            for k in range(len(W)):
                W[k] = W0[k] + shrink * (W[k] - W0[k])
            for k in range(len(b)):
                b[k] = b0[k] + shrink * (b[k] - b0[k])
            projections += 1
    return projections, finite


@kernel
def all_finite(values):
    """No value is inf or NaN."""
    for v in values:
        if not math.isfinite(v):
            return False
    return True


@kernel
def observer_step(x, y, u, dt, weights, sizes, input_set, prior, normalisation, settings,
                  model, work):
    """One step of the observer from the estimate x (12) on y (6) and u_{k-1} (4): the new
    estimate, the raw network input and the network's values into `work` (`work_views`),
    theta = weights[0] adapted in place if settings[ADAPT]; normalisation: the rows mean and
    scale of the raw input. When the step is finite, the new estimate is copied into x and
    theta into weights[2] (the last good snapshot); otherwise x and the snapshot stay.

    Returns (finite, clamped, projections, |e_y|): finite False if g_hat, the new estimate
    or a weight is not finite (the caller restores the snapshot); clamped 1 if any channel
    of g_hat was clamped to max_output; the number of layers projected."""
    theta, initial, snapshot = weights[0], weights[1], weights[2]
    x_new, raw_input, values, gradient, layer_norms = work_views(work, sizes, len(theta))
    e_y = (y[0] - x[0], y[1] - x[2], y[2] - x[4], y[3] - x[6], y[4] - x[8],
           wrap_angle_value(y[5] - x[10]))            # e_y = y - C_M x_hat, psi wrapped
    s = 0.0
    for e in e_y:
        s += e * e
    error_norm = math.sqrt(s)
    if input_set == INPUT_PAPER:                     # [U1..U4, e_y]
        for k in range(4):
            raw_input[k] = u[k]
        for k in range(6):
            raw_input[4 + k] = e_y[k]
    elif input_set == INPUT_STATE:                   # [x_hat, U1..U4]
        for k in range(12):
            raw_input[k] = x[k]
        for k in range(4):
            raw_input[12 + k] = u[k]
    else:                                            # [U1..U4]
        for k in range(4):
            raw_input[k] = u[k]
    for k in range(len(raw_input)):
        values[k] = (raw_input[k] - normalisation[0, k]) / normalisation[1, k]
    forward(theta, sizes, values)
    if prior == PRIOR_NOMINAL:                       # + f_nom(x_hat, u)
        nominal = accelerations_of(x[6], x[7], x[8], x[9], x[10], x[11], u[0], u[1], u[2],
                                   u[3], commanded_gyro_speed(u[0], u[1], u[2], u[3], model),
                                   model)
    else:
        nominal = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    output = len(values) - 6
    clamped = 0
    finite = True
    for i in range(6):
        g = values[output + i]
        bound = settings[MAX_OUTPUT + i]
        if not -bound <= g <= bound:                 # clamped per channel (NaN stays NaN)
            clamped = 1
            finite = finite and math.isfinite(g)
            g = -bound if g < -bound else (bound if g > bound else g)
        if prior == PRIOR_NOMINAL:
            g = g + nominal[i]
        # eq. (10): x_hat + dt (A_M x_hat + B_M g_hat + F_M e_y); on channel i the position
        # row gets the rate and 2 omega_i e_i, the rate row g_hat_i and omega_i^2 e_i
        position, rate, e = x[2 * i], x[2 * i + 1], e_y[i]
        x_new[2 * i] = position + dt * (rate + settings[F1 + i] * e)
        x_new[2 * i + 1] = rate + dt * (g + settings[F2 + i] * e)
    projections = 0
    if finite:
        weights_finite = False
        if settings[ADAPT] != 0.0:
            backpropagate(theta, sizes, values, settings, e_y, gradient)
            projections, weights_finite = adapt(theta, initial, sizes, gradient, settings,
                                                error_norm, dt, layer_norms)
        finite = all_finite(x_new) and (weights_finite or all_finite(theta))
    if finite:
        for k in range(12):
            x[k] = x_new[k]
        for k in range(len(theta)):
            snapshot[k] = theta[k]
    return finite, clamped, projections, error_norm


def warm_kernels() -> None:
    """Compile (or load) the kernels the observers call, for the argument types they pass."""
    sizes = np.array([4, 3, 6], dtype=np.int64)
    weights = np.full((3, 4 * 3 + 3 * 6 + 3 + 6), 0.1)
    work = np.zeros(work_size(sizes, weights.shape[1]))
    work_views(work, sizes, weights.shape[1])
    settings = pack_settings(True, 1.0, 1.0, 0.1, 0.1, True, np.ones(6), np.ones(6),
                             np.ones(6), np.eye(6), np.ones(2))
    observer_step(np.zeros(12), np.zeros(6), np.ones(4), 0.005, weights, sizes, INPUT_CONTROLS,
                  PRIOR_NOMINAL, np.vstack([np.zeros(4), np.ones(4)]), settings, np.ones(13),
                  work)
