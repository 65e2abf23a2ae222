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

The step is one compiled kernel, :func:`quad_observers.nn_kernels.observer_step`; this
module keeps the configuration, the weights' layout and the rare paths.

Weights (`weights`): a file made by `quad train` (`shipped` or a path), whose entry must
have been trained at this configuration (its provenance, quad_observers.weights: the
observer poles, hidden sizes, input set, prior and nominal vehicle; a mismatch is refused
unless `weights_mismatch: accept`); `none`, small random weights; `zero`, every weight and
bias zero (g_hat = 0, or f_nom(x_hat, u) with the nominal prior: the Luenberger observer
with the nominal model, which adapts from there if `adapt`).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from quad_plant.angles import wrap_angle_error
from quad_plant.dynamics import MEASURED_INDICES, RATE_INDICES, accelerations, model_vector
from quad_plant.mixing import gyro_speed, unmix
from quad_plant.params import random_stream, vehicle_params

from . import nn_kernels
from .base import Observer, config_numbers
from .nn import Layer, Network
from .nn_kernels import observer_step
from .search import CHANNEL_GROUPS, SearchParam
from .weights import (NO_FILE, NONE, ZERO, load_network, provenance, provenance_differences)

INPUT_SETS = {
    'paper': ('U1', 'U2', 'U3', 'U4', 'e_x', 'e_y', 'e_z', 'e_phi', 'e_theta', 'e_psi'),
    'state': ('x', 'xdot', 'y', 'ydot', 'z', 'zdot', 'phi', 'phidot', 'theta', 'thetadot',
              'psi', 'psidot', 'U1', 'U2', 'U3', 'U4'),
    'controls': ('U1', 'U2', 'U3', 'U4'),
}
MODEL_PRIORS = ('none', 'nominal')
_INPUT_SET_CODES = {'paper': nn_kernels.INPUT_PAPER, 'state': nn_kernels.INPUT_STATE,
                    'controls': nn_kernels.INPUT_CONTROLS}
_PRIOR_CODES = {'none': nn_kernels.PRIOR_NONE, 'nominal': nn_kernels.PRIOR_NOMINAL}
_QUIET = np.errstate(all='ignore')
#: `weights_mismatch`: what the observer does with a weights entry trained at other settings.
WEIGHTS_MISMATCH = ('refuse', 'accept')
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


def configured_provenance(config: dict, input_set: str, model_prior: str, training_seeds=(),
                          validation_seeds=()) -> dict:
    """The weights-entry provenance (quad_observers.weights.provenance) an observer section
    `config` (with its `vehicle`) asks for, with `input_set` and `model_prior`: what
    `quad train` records for a variant trained at this configuration, and what the observer
    compares a loaded entry's with."""
    poles = config_numbers(config, 'observer_poles', 6, positive=True)
    vehicle = (dataclasses.asdict(vehicle_params(config['vehicle']))
               if model_prior == 'nominal' else None)
    return provenance(poles, input_set, model_prior, config['hidden_sizes'], vehicle,
                      training_seeds, validation_seeds)


def _set_list(values) -> str:
    return '[' + ','.join(repr(v) for v in values) + ']'


class NeuralLuenbergerObserver(Observer):
    """Eq. (10) with a network of `hidden_sizes`; MLNN and SHLNN differ only in configuration.

    Weights from a file: at construction the entry's provenance (the settings it was trained
    at) is compared with this configuration, exactly (the poles as floats); a difference is
    a ValueError naming each one, or with `weights_mismatch: accept` it is loaded anyway and
    the differences are kept in weights_info['mismatch'] and reported as one event (on
    /diagnostics at the first step). Live changes (`quad set`, live_keys: observer_poles
    among them) are not checked: the check is at construction only.

    The step is one call of the compiled kernel nn_kernels.observer_step (issue 23), which
    updates the estimate self.x and the weights in place: the weights live in one flat vector
    theta = [W_1, ..., W_L, b_1, ..., b_L] that the layers' W and b are views of, beside the
    initial weights and the last good snapshot; the work buffers are preallocated. A layer
    whose W or b was rebound (or a new network of the same layout) is packed anew before the
    next step.
    """

    #: Name of the network entry in a weights file: '<kind>/<input_set>/<model_prior>'.
    kind = 'mlnn'

    #: The own-section keys a weights entry records and the observer compares at
    #: construction (its provenance, with the `vehicle` section's nominal model for the
    #: nominal prior): weights trained at other values are refused unless weights_mismatch
    #: is accept.
    weights_depend_on = ('observer_poles', 'hidden_sizes', 'input_set', 'model_prior')

    #: `quad tune mlnn` / `quad tune shlnn` (docs/tuning.md): 7 dimensions, the observer poles
    #: F_M per group of channels (search.CHANNEL_GROUPS: x-y, z, phi-theta, psi), the
    #: learning-rate scale, the e-modification K_M (searched beside rate_scale, not scaled by
    #: it: docs/tuning.md) and the weight-drift safeguard.
    #: In flight (`quad set mlnn.observer_poles=...`): the gains, learning laws and
    #: safeguards; the network's structure, inputs and weights are read-only.
    live_keys = ('observer_poles', 'adapt', 'learning_rate_hidden', 'learning_rate_output',
                 'rate_scale', 'e_modification', 'xi', 'bias_factor_output_norm',
                 'max_weight_drift', 'max_output')
    search_space = [SearchParam('observer_poles', 0.5, 30.0, log=True, shape=6,
                                groups=CHANNEL_GROUPS),
                    SearchParam('rate_scale', 1e-5, 0.1, log=True),
                    SearchParam('e_modification', 1e-4, 10.0, log=True),
                    SearchParam('max_weight_drift', 0.05, 20.0, log=True)]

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
        self.model = vehicle_params(config['vehicle'])
        sizes = [len(INPUT_SETS[self.input_set])] + list(hidden) + [6]
        self.entry = f'{self.kind}/{self.input_set}/{self.model_prior}'
        source = config['weights']
        mismatch = config.get('weights_mismatch', 'refuse')
        if mismatch not in WEIGHTS_MISMATCH:
            raise ValueError(f'{name}.weights_mismatch must be one of {WEIGHTS_MISMATCH} '
                             f'(refuse: a weights entry trained at other settings is refused; '
                             f'accept: it is loaded and the differences recorded), got '
                             f'{mismatch!r}')
        if trained is not None:
            network, self.input_mean, self.input_scale = trained
            self.network = network.copy()
            self.weights_info = {'source': 'training'}
        elif source == NONE:                     # "small random numbers" (Section IV.A)
            self.network = Network.random(sizes, random_stream(int(config.get('seed', 0)),
                                                               f'{name}-weights'), scale=0.1)
            self.input_mean = np.zeros(sizes[0])
            self.input_scale = np.ones(sizes[0])
            self.weights_info = {'source': 'none'}
        elif source == ZERO:                     # the Luenberger observer (+ f_nom), adapting
            self.network = Network([Layer(np.zeros((n_out, n_in)), np.zeros(n_out))
                                    for n_in, n_out in zip(sizes[:-1], sizes[1:])])
            self.input_mean = np.zeros(sizes[0])
            self.input_scale = np.ones(sizes[0])
            self.weights_info = {'source': ZERO}
        else:
            accept = mismatch == 'accept'
            loaded = load_network(source, self.entry, config.get('weights_sha256') or None,
                                  allow_format_1=accept, name=name)
            differences = self._provenance_check(config, loaded, sizes, accept)
            self.network = loaded.network
            self.input_mean, self.input_scale = loaded.input_mean, loaded.input_scale
            self.weights_info = {'source': str(loaded.path), 'sha256': loaded.sha256}
            if differences:
                self.weights_info['mismatch'] = differences
                self.report('weights_mismatch', (
                    f'weights entry {self.entry!r} of {loaded.path} accepted '
                    f'({name}.weights_mismatch: accept) though it was trained at '
                    + '; '.join(differences)))
        network_sizes = self.network.sizes
        if network_sizes[0] != sizes[0] or network_sizes[-1] != 6:
            raise ValueError(f'{name}: a network of layer sizes {network_sizes} for the input '
                             f'set {self.input_set!r} ({sizes[0]} inputs) and 6 outputs')
        self.initial = self.network.copy()
        self.__dict__.update(self._live_settings(config))
        self.x = np.zeros(12)
        self.counts = {'projections': 0, 'output_clamps': 0, 'nan_resets': 0}
        self.last_error_norm = 0.0
        # the step kernel's arrays (nn_kernels module docstring): the rows theta, initial
        # weights and last good snapshot; the layer sizes; the output and scratch vector
        initial_theta, self._shapes = _flatten(self.initial)
        self._weights = np.array([initial_theta, initial_theta, initial_theta])
        self._theta, self._snapshot = self._weights[0], self._weights[2]
        self._sizes = np.array(network_sizes, dtype=np.int64)
        self._work = np.zeros(nn_kernels.work_size(self._sizes, len(initial_theta)))
        _, self._raw_input, values, _, _ = nn_kernels.work_views(self._work, self._sizes,
                                                                 len(initial_theta))
        self._output = values[-6:]
        self._normalisation = np.array([self.input_mean, self.input_scale], dtype=float)
        self._model = np.array(model_vector(self.model))   # writable: numba takes it faster
        self._input_set_code = _INPUT_SET_CODES[self.input_set]
        self._prior_code = _PRIOR_CODES[self.model_prior]
        self._pack(self.network)
        self._bind_kernel()

    @classmethod
    def weights_differences(cls, config: dict) -> list[str]:
        """Where the weights the observer section `config` (with its `vehicle`, as
        registry.observer_config gives it) names were trained at other settings than it
        asks for: provenance_differences' texts, [] when they match or no file is named
        (`none`, `zero`). What `quad tune` checks before a trial reuses them."""
        if config.get('weights') in NO_FILE:
            return []
        entry = f'{cls.kind}/{config["input_set"]}/{config["model_prior"]}'
        loaded = load_network(config['weights'], entry, allow_format_1=True)
        return provenance_differences(
            loaded.entry.get('provenance'),
            configured_provenance(config, config['input_set'], config['model_prior']))

    def _provenance_check(self, config: dict, loaded, sizes, accept: bool) -> list[str]:
        """The differences between the loaded entry's provenance and this configuration
        (quad_observers.weights.provenance_differences); a ValueError naming them all unless
        `accept`, and always for a network of other layer sizes (it cannot run here)."""
        name = config.get('name', self.kind)
        configured = configured_provenance(config, self.input_set, self.model_prior)
        differences = provenance_differences(loaded.entry.get('provenance'), configured)
        wrong_sizes = loaded.network.sizes != sizes
        if not wrong_sizes and (accept or not differences):
            return differences
        problems = []
        if wrong_sizes:
            problems.append(f'has layer sizes {loaded.network.sizes}, the configuration asks '
                            f'for {sizes}')
        if differences:
            problems.append('was trained at ' + '; '.join(differences))
        sets = ''
        recorded = loaded.entry.get('provenance')
        recorded = recorded if isinstance(recorded, dict) else {}
        for key in ('observer_poles', 'hidden_sizes'):
            if recorded.get(key) != configured[key]:
                sets += f' --set {self.kind}.{key}={_set_list(configured[key])}'
        hint = (f'retrain with `ros2_ws/run quad train{sets} --out FILE` (this '
                f'configuration\'s vehicle and {self.kind} section) and set {name}.weights: '
                f'FILE')
        hint += (f', or set {name}.weights: none or zero' if wrong_sizes else
                 f', or set {name}.weights_mismatch: accept')
        raise ValueError(f'{name}: weights entry {self.entry!r} of {loaded.path} '
                         + '; it '.join(problems) + f'; {hint}')

    def _live_settings(self, config: dict) -> dict:
        """The observer's gains from its configuration, validated: F_M and what depends on
        it (G_M = A_M - F_M C_M must be Hurwitz; S = C_M G_M^-1 B_M of eq. (15)), the
        learning rates of eq. (16)-(18), K_M, xi_M and the safeguards. A live change of
        observer_poles recomputes G_M and its inverse here (the weights stay)."""
        poles = config_numbers(config, 'observer_poles', 6, positive=True)
        A, B, C, F, S = structure_matrices(poles)
        scale = config_numbers(config, 'rate_scale', nonnegative=True)
        max_drift = config_numbers(config, 'max_weight_drift', positive=True)
        max_output = np.array(config_numbers(config, 'max_output', 6, positive=True))
        values = {
            'poles': poles, 'A': A, 'B': B, 'C': C, 'F': F, 'S': S,
            'adapt': bool(config['adapt']),
            'beta': scale * config_numbers(config, 'learning_rate_hidden', nonnegative=True),
            'eta': scale * config_numbers(config, 'learning_rate_output', nonnegative=True),
            'k_e': config_numbers(config, 'e_modification', nonnegative=True),
            'xi': config_numbers(config, 'xi', positive=True),
            'bias_uses_output_norm': bool(config['bias_factor_output_norm']),
            'max_drift': max_drift,
            'max_output': max_output,
            'radius': [max_drift * max(1.0, _layer_norm(layer.W, layer.b))
                       for layer in self.initial.layers],
        }
        # the step kernel's settings vector, and views of its parts
        settings = nn_kernels.pack_settings(
            values['adapt'], values['beta'], values['eta'], values['k_e'], values['xi'],
            values['bias_uses_output_norm'], [F[2 * i, i] for i in range(6)],
            [F[2 * i + 1, i] for i in range(6)], max_output, S, values['radius'])
        values.update({
            '_settings': settings,
            '_f1': settings[nn_kernels.F1:nn_kernels.F1 + 6],          # F_M: 2 omega_i
            '_f2': settings[nn_kernels.F2:nn_kernels.F2 + 6],          # F_M: omega_i^2
            '_max_output': settings[nn_kernels.MAX_OUTPUT:nn_kernels.MAX_OUTPUT + 6],
            '_S_T': settings[nn_kernels.SENSITIVITY_T:
                             nn_kernels.SENSITIVITY_T + 36].reshape(6, 6),     # S^T
        })
        return values

    # -- the last good weights ---------------------------------------------------------------
    @property
    def good(self) -> Network:
        """The last good weights (a copy): what a non-finite step restores."""
        return _unflatten(self._snapshot, self._shapes)

    @good.setter
    def good(self, network: Network) -> None:
        np.copyto(self._snapshot, self._flat_weights(network))

    @property
    def last_network_output(self) -> np.ndarray:
        """The network's part of g_hat in the last step (a copy; read only, for analysis:
        quad_bringup.evaluate.learning): its output after the max_output clamp, to which
        model_prior nominal adds f_nom(x_hat, u). Zeros before the first step and after a
        non-finite step, whose estimate is propagated without the network."""
        return np.clip(self._output, -self.max_output, self.max_output)

    @property
    def last_raw_input(self) -> np.ndarray:
        """The unnormalised network input z_0 of the last step (a copy; offline training
        collects it: quad_bringup.engine.train)."""
        return self._raw_input.copy()

    # -- the observer interface --------------------------------------------------------------
    def _reset(self, y0, u0):
        self.x = np.zeros(12)
        self.x[list(MEASURED_INDICES)] = y0

    def _step(self, y, u_prev, dt):
        if not self._is_packed():
            self._pack(self.network)
        finite, clamped, projections, self.last_error_norm = observer_step(
            self.x, y, u_prev, dt, *self._kernel_arguments)
        if clamped:
            self.counts['output_clamps'] += 1
        if projections:
            self.counts['projections'] += projections
        if not finite:
            return self._recover(y, u_prev, dt)
        return self.x.copy()                         # (the kernel updated self.x in place)

    def reconfigure(self, changes: dict) -> None:
        """Observer.reconfigure, then the step kernel bound to the new settings."""
        super().reconfigure(changes)
        self._bind_kernel()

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

    # -- the step kernel's layout --------------------------------------------------------------
    def _flat_weights(self, network: Network) -> np.ndarray:
        """[W_1, ..., W_L, b_1, ..., b_L] of `network` (a new vector) in theta's layout."""
        theta, shapes = _flatten(network)
        if shapes != self._shapes:
            raise ValueError(f'a network of the weight shapes {shapes}; the observer\'s are '
                             f'{self._shapes}')
        return theta

    def _pack(self, network: Network) -> None:
        """`network`'s weights into theta; its layers' W, b become views of theta."""
        np.copyto(self._theta, self._flat_weights(network))
        layers = network.layers
        views = _views(self._theta, self._shapes)
        for layer, W, b in zip(layers, views[:len(layers)], views[len(layers):]):
            layer.W, layer.b = W, b
        self._packed = tuple((layer.W, layer.b) for layer in layers)

    def _bind_kernel(self) -> None:
        """The step kernel's arguments after (x, y, u, dt), with the live settings (renewed
        by reconfigure)."""
        self._kernel_arguments = (self._weights, self._sizes, self._input_set_code,
                                  self._prior_code, self._normalisation, self._settings,
                                  self._model, self._work)

    def _is_packed(self) -> bool:
        """The network's layers still hold the views of theta (no W or b rebound, no other
        network or layer with other arrays)."""
        layers = self.network.layers
        if len(layers) != len(self._packed):
            return False
        for layer, (W, b) in zip(layers, self._packed):
            if layer.W is not W or layer.b is not b:
                return False
        return True

    @_QUIET
    def _recover(self, y, u_prev, dt):
        """Last good weights back; the estimate propagated by the Luenberger part alone."""
        self.network = self.good
        self._pack(self.network)
        self._output[...] = 0.0                      # the estimate is made without the network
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


def _flatten(network: Network):
    """(theta, shapes): [W_1, ..., W_L, b_1, ..., b_L] of `network` in one new vector, and
    their shapes."""
    arrays = [layer.W for layer in network.layers] + [layer.b for layer in network.layers]
    return (np.concatenate([np.asarray(a, dtype=float).ravel() for a in arrays]),
            [a.shape for a in arrays])


def _views(flat: np.ndarray, shapes) -> list:
    views, start = [], 0
    for shape in shapes:
        size = math.prod(shape)
        views.append(flat[start:start + size].reshape(shape))
        start += size
    return views


def _unflatten(theta, shapes) -> Network:
    """A Network holding a copy of theta."""
    arrays = _views(theta.copy(), shapes)
    L = len(arrays) // 2
    return Network([Layer(W, b) for W, b in zip(arrays[:L], arrays[L:])])


def _layer_norm(W, b) -> float:
    return math.sqrt(float(np.sum(W * W)) + float(np.sum(b * b)))


class MLNNObserver(NeuralLuenbergerObserver):
    """The proposed multi-layer network observer (4 hidden layers 10-15-20-15 by default)."""
    kind = 'mlnn'


class SHLNNObserver(NeuralLuenbergerObserver):
    """The single-hidden-layer baseline (Abdollahi, Talebi & Patel 2006), same structure."""
    kind = 'shlnn'
