"""Neural-network Luenberger observers: MLNN (the paper's, eq. 10-18) and SHLNN (ref. [36]).

Observer, eq. (10), Euler-integrated at the graph step (one update per measurement):

    x_hat' = A_M x_hat + B_M g_hat + F_M (y - C_M x_hat)
    g_hat  = W_L sigma(... sigma(W_1 z_0 + b_1) ...) + b_L         (+ f_nom(x_hat, u) if
                                                                      model_prior = nominal)

A_M = blockdiag([[0, 1], [0, 0]]) x 6 (position -> rate), B_M the 12x6 selection of the rate
rows 2, 4, ..., 12, C_M the 6x12 selection of rows 1, 3, ..., 11 (eq. 8). F_M (12x6) places a
double pole at -omega_i on each channel (f1 = 2 omega, f2 = omega^2), so G_M = A_M - F_M C_M
is Hurwitz. The network input z_0 (normalised with the weights file's mean and spread) is
the Section IV.A set [U1..U4, e_y] (`input_set: paper`) or eq. (6)'s [x_hat, U]
(`input_set: state`).

Online modified back-propagation, eq. (14)-(18), with the measurable output error e_y for
e_M (paper-decisions): dJ/dg_hat = (C_M G_M^-1 B_M)^T e_y (static sensitivity, eq. 15), then
back-propagation through the layers, and

    W_i' = -beta_i  / prod_{j=i+1}^{L-1} (|W_j|_F + xi) dJ/dW_i - K |e_y| W_i     (i < L)
    W_L' = -eta_L dJ/dW_L - K |e_y| W_L
    b_i' = -gamma_i |b_L| / prod_{j=i+1}^{L} (|W_j|_F + xi) dJ/db_i - K |e_y| b_i (i < L)
    b_L' = -gamma_L dJ/db_L - K |e_y| b_L                                          # eq. (16)

Table 3's delta = 248 -> beta_i = gamma_i, eta = 300 -> eta_L = gamma_L, K = 0.008 -> K_M;
`rate_scale` multiplies every learning rate (their time scaling is not given in the paper).

Safeguards (the paper's gains violate its own stability conditions (a), (b)): each layer
is projected back onto the ball |[W_i b_i] - [W_i0 b_i0]|_F <= max_weight_drift *
max(|[W_i0 b_i0]|_F, 1) around its loaded value, g_hat is clamped per channel to
`max_output`; both counted in diagnostics(). A non-finite g_hat, estimate or weight after a
step restores the last good weights bit for bit, reports a 'nan' event and publishes the
estimate propagated without the network.
"""
from __future__ import annotations

import math

import numpy as np

from quad_plant.angles import wrap_angle_error
from quad_plant.dynamics import MEASURED_INDICES, RATE_INDICES, accelerations
from quad_plant.mixing import gyro_speed, unmix
from quad_plant.params import random_stream, vehicle_params

from .base import Observer, config_numbers
from .nn import Network
from .weights import load_network

INPUT_SETS = {
    'paper': ('U1', 'U2', 'U3', 'U4', 'e_x', 'e_y', 'e_z', 'e_phi', 'e_theta', 'e_psi'),
    'state': ('x', 'xdot', 'y', 'ydot', 'z', 'zdot', 'phi', 'phidot', 'theta', 'thetadot',
              'psi', 'psidot', 'U1', 'U2', 'U3', 'U4'),
    'controls': ('U1', 'U2', 'U3', 'U4'),
}
MODEL_PRIORS = ('none', 'nominal')
OUTPUT_NAMES = ('xddot', 'yddot', 'zddot', 'phiddot', 'thetaddot', 'psiddot')


def luenberger_gain(poles) -> np.ndarray:
    """F_M (12x6): a double pole at -omega on each (position, rate) channel."""
    F = np.zeros((12, 6))
    for i, omega in enumerate(poles):
        F[2 * i, i] = 2.0 * omega
        F[2 * i + 1, i] = omega * omega
    return F


def structure_matrices(poles):
    """A_M, B_M, C_M, F_M and the static sensitivity S = C_M G_M^-1 B_M (6x6) of eq. (15)."""
    A = np.zeros((12, 12))
    for i in range(6):
        A[2 * i, 2 * i + 1] = 1.0
    B = np.zeros((12, 6))
    B[list(RATE_INDICES), range(6)] = 1.0
    C = np.zeros((6, 12))
    C[range(6), list(MEASURED_INDICES)] = 1.0
    F = luenberger_gain(poles)
    G = A - F @ C
    if not np.all(np.linalg.eigvals(G).real < 0):
        raise ValueError('observer_poles must be positive: G_M = A_M - F_M C_M is not Hurwitz')
    S = C @ np.linalg.solve(G, B)
    return A, B, C, F, S


def output_error(y, x_hat) -> np.ndarray:
    """e_y = y - C x_hat, psi wrapped to [-pi, pi] (atan2)."""
    e = y - x_hat[list(MEASURED_INDICES)]
    e[5] = wrap_angle_error(e[5])
    return e


def network_input(input_set: str, x_hat, u, e_y) -> np.ndarray:
    """The raw (unnormalised) network input z_0 of the configured input set."""
    if input_set == 'paper':
        return np.concatenate([u, e_y])
    if input_set == 'controls':
        return np.array(u, dtype=float)
    return np.concatenate([x_hat, u])


def nominal_accelerations(x_hat, u, model) -> np.ndarray:
    return np.array(accelerations(x_hat, u[0], u[1], u[2], u[3],
                                  gyro_speed(unmix(u, model)), model))


class NeuralLuenbergerObserver(Observer):
    """Eq. (10) with a network of `hidden_sizes`; MLNN and SHLNN differ only in configuration."""

    #: Name of the network entry in a weights file: '<kind>/<input_set>/<model_prior>'.
    kind = 'mlnn'

    def __init__(self, config: dict, dt: float, trained=None):
        """`trained` (offline training only): (Network, input_mean, input_scale) to use
        instead of the configured weights."""
        super().__init__(config, dt)
        name = config.get('name', self.kind)
        self.input_set = config['input_set']
        if self.input_set not in INPUT_SETS:
            raise ValueError(f'{name}.input_set must be one of {sorted(INPUT_SETS)}, '
                             f'got {self.input_set!r}')
        self.model_prior = config['model_prior']
        if self.model_prior not in MODEL_PRIORS:
            raise ValueError(f'{name}.model_prior must be one of {MODEL_PRIORS}, '
                             f'got {self.model_prior!r}')
        hidden = config['hidden_sizes']
        if not isinstance(hidden, list) or not hidden or not all(
                isinstance(h, int) and not isinstance(h, bool) and h > 0 for h in hidden):
            raise ValueError(f'{name}.hidden_sizes must be a non-empty list of positive '
                             f'integers, got {hidden!r}')
        self.poles = config_numbers(config, 'observer_poles', 6, positive=True)
        self.A, self.B, self.C, self.F, self.S = structure_matrices(self.poles)
        self.adapt = bool(config['adapt'])
        scale = config_numbers(config, 'rate_scale', nonnegative=True)
        self.beta = scale * config_numbers(config, 'learning_rate_hidden', nonnegative=True)
        self.eta = scale * config_numbers(config, 'learning_rate_output', nonnegative=True)
        self.k_e = config_numbers(config, 'e_modification', nonnegative=True)
        self.xi = config_numbers(config, 'xi', positive=True)
        self.bias_uses_output_norm = bool(config['bias_factor_output_norm'])
        self.max_drift = config_numbers(config, 'max_weight_drift', positive=True)
        self.max_output = np.array(config_numbers(config, 'max_output', 6, positive=True))
        self.model = vehicle_params(config['vehicle'])
        sizes = [len(INPUT_SETS[self.input_set])] + list(hidden) + [6]
        self.entry = f'{self.kind}/{self.input_set}/{self.model_prior}'
        source = config['weights']
        if trained is not None:
            network, self.input_mean, self.input_scale = trained
            self.network = network.copy()
            self.weights_info = {'source': 'training'}
        elif source == 'none':                   # "small random numbers" (Section IV.A)
            self.network = Network.random(sizes, random_stream(int(config.get('seed', 0)),
                                                               f'{name}-weights'), scale=0.1)
            self.input_mean = np.zeros(sizes[0])
            self.input_scale = np.ones(sizes[0])
            self.weights_info = {'source': 'none'}
        else:
            loaded = load_network(source, self.entry, config.get('weights_sha256') or None)
            if loaded.network.sizes != sizes:
                raise ValueError(
                    f'{name}: weights entry {self.entry!r} of {loaded.path} has layer sizes '
                    f'{loaded.network.sizes}, the configuration asks for {sizes}; retrain '
                    f'with `quad train` or set {name}.weights: none')
            self.network = loaded.network
            self.input_mean, self.input_scale = loaded.input_mean, loaded.input_scale
            self.weights_info = {'source': str(loaded.path), 'sha256': loaded.sha256}
        self.initial = self.network.copy()
        self.radius = [self.max_drift * max(1.0, _layer_norm(layer.W, layer.b))
                       for layer in self.initial.layers]
        self.good = self.network.copy()
        self.x = np.zeros(12)
        self.counts = {'projections': 0, 'output_clamps': 0, 'nan_resets': 0}
        self.last_error_norm = 0.0

    # -- the observer interface --------------------------------------------------------------
    def _reset(self, y0, u0):
        self.x = np.zeros(12)
        self.x[list(MEASURED_INDICES)] = y0

    def _step(self, y, u_prev, dt):
        with np.errstate(all='ignore'):          # non-finite values are caught below
            return self._guarded_step(y, u_prev, dt)

    def _guarded_step(self, y, u_prev, dt):
        x = self.x
        e_y = output_error(y, x)
        self.last_error_norm = float(np.linalg.norm(e_y))
        self.last_raw_input = network_input(self.input_set, x, u_prev, e_y)
        z0 = (self.last_raw_input - self.input_mean) / self.input_scale
        g_net, activations = self.network.forward(z0)
        g_hat = self._clamped(g_net)
        if self.model_prior == 'nominal':
            g_hat = g_hat + nominal_accelerations(x, u_prev, self.model)
        x_new = x + dt * (self.A @ x + self.B @ g_hat + self.F @ e_y)     # eq. (10)
        if self.adapt and np.all(np.isfinite(g_net)):
            self._adapt(activations, e_y, dt)
        if not (np.all(np.isfinite(x_new)) and np.all(np.isfinite(g_net))
                and self.network.is_finite()):
            return self._recover(y, u_prev, dt)
        self.x = x_new
        self.good = self.network.copy()
        return x_new.copy()

    def diagnostics(self) -> dict:
        values = dict(self.counts)
        values['output_error_norm'] = self.last_error_norm
        for i, layer in enumerate(self.network.layers, start=1):
            values[f'weight_norm_{i}'] = float(np.linalg.norm(layer.W))
            values[f'drift_{i}'] = float(_layer_norm(layer.W - self.initial.layers[i - 1].W,
                                                     layer.b - self.initial.layers[i - 1].b))
        return values

    # -- pieces, public for tests and offline training ----------------------------------------
    def output_gradient(self, e_y) -> np.ndarray:
        """dJ/dg_hat = e_y^T C_M G_M^-1 B_M, eq. (15)."""
        return self.S.T @ e_y

    def gradients(self, activations, e_y):
        """Plain back-propagated dJ/dW_i, dJ/db_i of eq. (14)-(15) (before the scaling of (16))."""
        return self.network.backward(activations, self.output_gradient(e_y))

    def _adapt(self, activations, e_y, dt):
        layers = self.network.layers
        L = len(layers)
        grads = self.gradients(activations, e_y)
        norms = [float(np.linalg.norm(layer.W)) + self.xi for layer in layers]
        leak = self.k_e * float(np.linalg.norm(e_y))                # e-modification K |e|
        output_bias_norm = float(np.linalg.norm(layers[-1].b)) if self.bias_uses_output_norm \
            else 1.0
        for i, (layer, (dW, db)) in enumerate(zip(layers, grads)):
            if i == L - 1:                                           # output layer
                rate_W = rate_b = self.eta
            else:
                rate_W = self.beta / math.prod(norms[i + 1:L - 1])
                rate_b = self.beta * output_bias_norm / math.prod(norms[i + 1:L])
            layer.W = layer.W + dt * (-rate_W * dW - leak * layer.W)
            layer.b = layer.b + dt * (-rate_b * db - leak * layer.b)
            self._project(i, layer)

    def _project(self, i, layer):
        start = self.initial.layers[i]
        dW, db = layer.W - start.W, layer.b - start.b
        drift = _layer_norm(dW, db)
        if drift > self.radius[i]:
            shrink = self.radius[i] / drift
            layer.W = start.W + shrink * dW
            layer.b = start.b + shrink * db
            self.counts['projections'] += 1

    def _clamped(self, g):
        clipped = np.clip(g, -self.max_output, self.max_output)
        if np.any(clipped != g):
            self.counts['output_clamps'] += 1
        return clipped

    def _recover(self, y, u_prev, dt):
        """Last good weights back; the estimate propagated by the Luenberger part alone."""
        self.network = self.good.copy()
        self.counts['nan_resets'] += 1
        x = self.x if np.all(np.isfinite(self.x)) else self._from_measurement(y)
        e_y = output_error(y, x)
        g_hat = nominal_accelerations(x, u_prev, self.model) if self.model_prior == 'nominal' \
            else np.zeros(6)
        self.x = x + dt * (self.A @ x + self.B @ g_hat + self.F @ e_y)
        if not np.all(np.isfinite(self.x)):
            self.x = self._from_measurement(y)
        self.report('nan', f'non-finite network output, weight or estimate: weights restored '
                           f'to the last good snapshot (reset {self.counts["nan_resets"]})')
        return self.x.copy()

    def _from_measurement(self, y):
        x = np.where(np.isfinite(self.x), self.x, 0.0)
        x[list(MEASURED_INDICES)] = y
        return x


def _layer_norm(W, b) -> float:
    return math.sqrt(float(np.sum(W * W)) + float(np.sum(b * b)))


class MLNNObserver(NeuralLuenbergerObserver):
    """The proposed multi-layer network observer (4 hidden layers 10-15-20-15 by default)."""
    kind = 'mlnn'


class SHLNNObserver(NeuralLuenbergerObserver):
    """The single-hidden-layer baseline (Abdollahi, Talebi & Patel 2006), same structure."""
    kind = 'shlnn'
