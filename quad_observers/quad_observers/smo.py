"""Sliding mode observer (paper ref. [14]) on the six (position, rate) pairs, nominal model.

For each measured channel i (x, y, z, phi, theta, psi) with e_i = y_i - xhat_pos_i:
    xhat_pos' = xhat_rate + l1 e + k1 |e|^(1/2) sat(e / eps)
    xhat_rate' = f_nom,i(xhat, u) + l2 e + k2 sat(e / eps)
With l1 = l2 = 0 this is the super-twisting observer of Davila, Fridman & Levant (2005)
(k1 = lambda = 1.5 sqrt(f+), k2 = alpha = 1.1 f+, f+ the bound of the unknown acceleration),
with eps -> 0 the sign function; the linear terms l1, l2 add a Luenberger part.
f_nom are the accelerations of eq. (1) with the nominal (case A) parameters and the
gyroscopic Omega of the commanded rotor speeds (unmix of the commanded U).
Integrated with forward Euler at the graph step (one update per measurement).

Compiled (issue 23, quad_msgs_py.jit): the update is the kernel `smo_step`; the class keeps
the gains (`_gains`, rows GAIN_ROWS) and the estimate.
"""
from __future__ import annotations

import math

import numpy as np

from quad_msgs_py.jit import kernel
from quad_plant.angles import wrap_angle_value
from quad_plant.dynamics import accelerations_of, model_vector, warm_model
from quad_plant.mixing import commanded_gyro_speed
from quad_plant.params import vehicle_params

from .base import Observer, config_numbers
from .search import CHANNEL_GROUPS, SearchParam

#: The rows of the gains as `smo_step` takes them ((5, 6), a column per channel).
GAIN_ROWS = ('l1', 'l2', 'k1', 'k2', 'eps')


@kernel
def smo_step(x, y, u, dt, gains, model):
    """One forward-Euler step over dt of the estimate x (12,), in place, from the
    measurement y (6,) and the control u (U1..U4) of the previous step; gains (5, 6):
    l1, l2, k1, k2, eps per channel; model: quad_plant.dynamics.model_vector."""
    U1, U2, U3, U4 = u[0], u[1], u[2], u[3]
    gyro = commanded_gyro_speed(U1, U2, U3, U4, model)      # gyro_speed(unmix(u_prev))
    acc = accelerations_of(x[6], x[7], x[8], x[9], x[10], x[11], U1, U2, U3, U4, gyro, model)
    for i in range(6):
        position, rate = x[2 * i], x[2 * i + 1]
        e = y[i] - position
        if i == 5:                               # psi: wrap the output error
            e = wrap_angle_value(e)
        v = e / gains[4, i]
        s = 1.0 if v >= 1.0 else (-1.0 if v <= -1.0 else v)
        x[2 * i] = position + dt * (rate + gains[0, i] * e + gains[2, i] * math.sqrt(abs(e)) * s)
        x[2 * i + 1] = rate + dt * (acc[i] + gains[1, i] * e + gains[3, i] * s)


class SlidingModeObserver(Observer):
    #: `quad tune smo` (docs/tuning.md): 16 dimensions, the linear gains and the sliding gains
    #: per group of channels (search.CHANNEL_GROUPS: x-y, z, phi-theta, psi); the boundary
    #: layer stays as configured.
    search_space = [SearchParam('l1', 0.1, 100.0, log=True, shape=6, groups=CHANNEL_GROUPS),
                    SearchParam('l2', 0.1, 1000.0, log=True, shape=6, groups=CHANNEL_GROUPS),
                    SearchParam('k1', 0.01, 10.0, log=True, shape=6, groups=CHANNEL_GROUPS),
                    SearchParam('k2', 0.01, 50.0, log=True, shape=6, groups=CHANNEL_GROUPS)]

    #: Every gain changes in flight (`quad set smo.k2=...`).
    live_keys = ('l1', 'l2', 'k1', 'k2', 'boundary_layer')

    def __init__(self, config: dict, dt: float):
        super().__init__(config, dt)
        self.model = vehicle_params(config['vehicle'])
        self._model = model_vector(self.model)
        self.__dict__.update(self._live_settings(config))
        self.x = np.zeros(12)

    @staticmethod
    def _live_settings(config: dict) -> dict:
        settings = {'l1': config_numbers(config, 'l1', 6, nonnegative=True),
                    'l2': config_numbers(config, 'l2', 6, nonnegative=True),
                    'k1': config_numbers(config, 'k1', 6, nonnegative=True),
                    'k2': config_numbers(config, 'k2', 6, nonnegative=True),
                    'eps': config_numbers(config, 'boundary_layer', 6, positive=True)}
        settings['_gains'] = np.array([settings[row] for row in GAIN_ROWS])
        return settings

    def _reset(self, y0, u0):
        self.x = np.zeros(12)
        self.x[0::2] = y0

    def _step(self, y, u_prev, dt):
        smo_step(self.x, y, u_prev, dt, self._gains, self._model)
        return self.x.copy()


def warm_kernels() -> None:
    """Compile (or load) this module's kernel for the argument types the observer uses."""
    smo_step(np.zeros(12), np.zeros(6), np.ones(4), 0.005, np.ones((5, 6)), warm_model())
