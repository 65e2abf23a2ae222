"""Sliding mode controller of eq. (30)-(36) with the x-y outer loop.

Channels k = 1, 3, 5, 7, 9, 11 (x, y, z, phi, theta, psi), gains of Table 3:
    e_k = x_kd - xhat_k, edot_k = xdot_kd - xhat_{k+1}                      eq. (31)
    s_k = edot_k + kd_k e_k + kp_k int e_k                                  eq. (30), (35)
    sat(s/p) with boundary layer p_k                                        eq. (34)
    U1 = m / (cos phi cos theta) (g + zdd_d + kd5 edot5 + kp5 e5 + ks5 sat(s5))   eq. (36)
    U2 = Ix/l (-thetadot psidot (Iy-Iz)/Ix + Jr/Ix thetadot Omega + phidd_d
               + kd7 edot7 + ks7 sat(s7) + kp7 e7)
    U3 = Iy/l (-phidot psidot (Iz-Ix)/Iy + Jr/Iy phidot Omega + thetadd_d + ...)
    U4 = Iz (-phidot thetadot (Ix-Iy)/Iz + psidd_d + ...)   (eq. 36 divides by l too; the
         plant's psi'' = U4/Iz does not: `yaw_torque_over_l` restores the literal form)
X-Y loop (not written out in the paper): commanded accelerations a_x, a_y from the x, y
surfaces become desired roll and pitch,
    phi_d = asin(ux sin psi_d - uy cos psi_d),
    theta_d = asin((ux cos psi_d + uy sin psi_d) / cos phi_d),   ux = m a_x / U1, uy = m a_y / U1,
with the combined tilt clipped to max_tilt_rad; their derivatives come from filtered differentiators.
Omega (gyroscopic) comes from the controller's own previous rotor command.

Compiled (issue 23, quad_msgs_py.jit): a step is one call of the kernel `control_step` (the
whole law above, the integrators, the four filtered differentiators of the desired roll and
pitch, unmix and mix) on the controller's memory (MEMORY_*); the class keeps the gains,
evaluates the reference (quad_smc.reference) and returns the output's arrays.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quad_msgs_py.jit import kernel
from quad_msgs_py.parameters import apply_live_settings
from quad_msgs_py.rotations import python_hypot
from quad_plant.angles import wrap_angle_value
from quad_plant.dynamics import ARM, GRAVITY, IX, IY, IZ, MASS, ROTOR_INERTIA, model_vector
from quad_plant.mixing import mix_of, unmix_of
from quad_plant.params import VehicleParams, package_defaults, vehicle_params

from .reference import Reference, reference_values

CHANNELS = ('x', 'y', 'z', 'phi', 'theta', 'psi')

#: The control law's numbers as `control_step` takes them (one float64 vector, from
#: `_live_settings`): the gains per channel (CHANNELS order) from KP, KD, KS, BOUNDARY on,
#: cos(max_tilt)^2, sin(max_tilt), the differentiators' cutoff (rad/s), yaw_torque_over_l.
KP, KD, KS, BOUNDARY = 0, 6, 12, 18
MIN_TILT_COS, SIN_MAX_TILT, FILTER_WC, YAW_TORQUE_OVER_L = 24, 25, 26, 27
LAW_SIZE = 28

#: The controller's memory as `control_step` keeps it: int e of each channel (eq. 30), the
#: filtered values of the four differentiators (phi_d, phid_d, theta_d, thetad_d), whether
#: they have started (0 after a reset: the first input starts each filter), the previous
#: rotor command.
MEMORY_INTEGRAL, MEMORY_FILTERED, MEMORY_FILTERS_STARTED, MEMORY_ROTOR_CMD = 0, 6, 10, 11
MEMORY_SIZE = 15

#: A step's outputs as `control_step` writes them: U, the rotor command, the reference.
U_OUT, ROTOR_CMD_OUT, REFERENCE_OUT = slice(0, 4), slice(4, 8), slice(8, 20)
OUT_SIZE = 20


def controller_model(config: dict) -> VehicleParams:
    """Vehicle parameters the control law uses (`controller.model`): nominal or the plant's case."""
    case = config['run']['case'] if config['controller']['model'] == 'case' else None
    return vehicle_params(config['vehicle'], case)


def default_config() -> dict:
    """The controller's defaults, section `controller` (Table 3 gains, the reference of
    Section IV; quad_smc/config/defaults.yaml). quad_bringup.config assembles the run
    configuration from these and the other cores' defaults."""
    return package_defaults('quad_smc')


@dataclass
class ControlOutput:
    U: np.ndarray           # realised U1..U4 = mix(rotor_cmd) (4,)
    rotor_cmd: np.ndarray   # commanded rotor speeds, clipped to limits (4,)
    reference: np.ndarray   # desired state, eq. (2) order, incl. phi_d, theta_d (12,)


@kernel
def sat(s, p):
    """Boundary-layer saturation of eq. (34)."""
    v = s / p
    return 1.0 if v >= 1.0 else (-1.0 if v <= -1.0 else v)


@kernel
def filtered_derivative(memory, index, u, started, alpha, wc):
    """First-order filtered derivative of u: v = wc (u - u_f), u_f' = v (exact ZOH update
    over the step, alpha = 1 - exp(-wc dt)); u_f is memory[index], started with the first
    u (`started` False)."""
    if not started:
        memory[index] = u
    derivative = wc * (u - memory[index])
    memory[index] += alpha * (u - memory[index])
    return derivative


@kernel
def control_step(x, reference, dt, law, model, memory, out):
    """u_k from the estimate x (12,) and the reference (its 12 numbers, quad_smc.reference
    REFERENCE_NAMES) over the step dt: updates memory, writes the outputs to out (U_OUT,
    ROTOR_CMD_OUT, REFERENCE_OUT)."""
    (x_d, y_d, z_d, xdot_d, ydot_d, zdot_d, xdd_d, ydd_d, zdd_d,
     psi_d, psid_d, psidd_d) = reference
    m, g = model[MASS], model[GRAVITY]
    Ix, Iy, Iz, l = model[IX], model[IY], model[IZ], model[ARM]
    kp, kd, ks = law[KP:KP + 6], law[KD:KD + 6], law[KS:KS + 6]
    pb = law[BOUNDARY:BOUNDARY + 6]
    integral = memory[MEMORY_INTEGRAL:MEMORY_INTEGRAL + 6]          # (views)

    # Each channel i: e, edot of eq. (31); int e (one Euler step) and the surface
    # s = edot + kd e + kp int e of eq. (30), (35); sat(s / p) of eq. (34).
    # Altitude (k = 5).
    e5 = z_d - x[4]
    ed5 = zdot_d - x[5]
    integral[2] += e5 * dt
    s5 = ed5 + kd[2] * e5 + kp[2] * integral[2]
    tilt_cos = math.cos(x[6]) * math.cos(x[8])
    if law[MIN_TILT_COS] > tilt_cos:                   # max(tilt_cos, cos(max_tilt)^2)
        tilt_cos = law[MIN_TILT_COS]
    U1 = m / tilt_cos * (g + zdd_d + kd[2] * ed5 + kp[2] * e5 + ks[2] * sat(s5, pb[2]))
    if 0.0 > U1:                                       # max(U1, 0)
        U1 = 0.0

    # X-Y outer loop (k = 1, 3) -> desired roll and pitch.
    e1 = x_d - x[0]
    ed1 = xdot_d - x[1]
    integral[0] += e1 * dt
    s1 = ed1 + kd[0] * e1 + kp[0] * integral[0]
    accel_x = xdd_d + kd[0] * ed1 + kp[0] * e1 + ks[0] * sat(s1, pb[0])
    e3 = y_d - x[2]
    ed3 = ydot_d - x[3]
    integral[1] += e3 * dt
    s3 = ed3 + kd[1] * e3 + kp[1] * integral[1]
    accel_y = ydd_d + kd[1] * ed3 + kp[1] * e3 + ks[1] * sat(s3, pb[1])
    if U1 > 1e-9:
        ux, uy = m * accel_x / U1, m * accel_y / U1
    else:
        ux = uy = 0.0
    # Total tilt = asin(|(ux, uy)|): scaling the horizontal command to sin(max_tilt)
    # bounds the combined tilt, not each angle separately.
    lim = law[SIN_MAX_TILT]
    norm = python_hypot(ux, uy)
    if norm > lim:
        ux, uy = ux * lim / norm, uy * lim / norm
    sin_psi_d, cos_psi_d = math.sin(psi_d), math.cos(psi_d)
    phi_d = math.asin(ux * sin_psi_d - uy * cos_psi_d)
    arg = (ux * cos_psi_d + uy * sin_psi_d) / math.cos(phi_d)
    # max(-1, min(1, arg)), NaN included (min(1, NaN) is 1).
    arg = arg if arg < 1.0 else 1.0
    theta_d = math.asin(arg if arg > -1.0 else -1.0)
    # The derivatives of the desired angles; the filters advance by the step's dt.
    wc = law[FILTER_WC]
    alpha = 1.0 - math.exp(-wc * dt)
    started = memory[MEMORY_FILTERS_STARTED] != 0.0
    phid_d = filtered_derivative(memory, MEMORY_FILTERED + 0, phi_d, started, alpha, wc)
    phidd_d = filtered_derivative(memory, MEMORY_FILTERED + 1, phid_d, started, alpha, wc)
    thetad_d = filtered_derivative(memory, MEMORY_FILTERED + 2, theta_d, started, alpha, wc)
    thetadd_d = filtered_derivative(memory, MEMORY_FILTERED + 3, thetad_d, started, alpha, wc)
    memory[MEMORY_FILTERS_STARTED] = 1.0

    # Attitude (k = 7, 9, 11): eq. (36) with the desired angle accelerations plus
    # kd edot + ks sat(s) + kp e of each channel; Omega of the previous rotor command.
    r = MEMORY_ROTOR_CMD
    gyro = memory[r] - memory[r + 1] + memory[r + 2] - memory[r + 3]      # gyro_speed
    Jr = model[ROTOR_INERTIA]
    e7 = phi_d - x[6]
    ed7 = phid_d - x[7]
    integral[3] += e7 * dt
    s7 = ed7 + kd[3] * e7 + kp[3] * integral[3]
    U2 = Ix / l * (-x[9] * x[11] * (Iy - Iz) / Ix + Jr / Ix * x[9] * gyro
                   + (phidd_d + kd[3] * ed7 + ks[3] * sat(s7, pb[3]) + kp[3] * e7))
    e9 = theta_d - x[8]
    ed9 = thetad_d - x[9]
    integral[4] += e9 * dt
    s9 = ed9 + kd[4] * e9 + kp[4] * integral[4]
    U3 = Iy / l * (-x[7] * x[11] * (Iz - Ix) / Iy + Jr / Iy * x[7] * gyro
                   + (thetadd_d + kd[4] * ed9 + ks[4] * sat(s9, pb[4]) + kp[4] * e9))
    e11 = wrap_angle_value(psi_d - x[10])
    ed11 = psid_d - x[11]
    integral[5] += e11 * dt
    s11 = ed11 + kd[5] * e11 + kp[5] * integral[5]
    U4 = Iz * (-x[7] * x[9] * (Ix - Iy) / Iz
               + (psidd_d + kd[5] * ed11 + ks[5] * sat(s11, pb[5]) + kp[5] * e11))
    if law[YAW_TORQUE_OVER_L] != 0.0:
        U4 /= l

    # unmix, Omega^2 clipped to the rotor speed limits, and the realised U = mix(rotor_cmd)
    o1, o2, o3, o4 = unmix_of(U1, U2, U3, U4, model)
    memory[r], memory[r + 1], memory[r + 2], memory[r + 3] = o1, o2, o3, o4
    out[0], out[1], out[2], out[3] = mix_of(o1, o2, o3, o4, model)
    out[4], out[5], out[6], out[7] = o1, o2, o3, o4
    out[8], out[9], out[10], out[11], out[12], out[13] = x_d, xdot_d, y_d, ydot_d, z_d, zdot_d
    out[14], out[15], out[16], out[17] = phi_d, phid_d, theta_d, thetad_d
    out[18], out[19] = psi_d, psid_d


class SlidingModeController:
    #: Gains that change in flight (`quad set controller.kp=...`, docs/configuration.md "ROS
    #: parameters"): taken between two steps, the integrators and filters keep their state.
    live_keys = ('kp', 'kd', 'ks', 'boundary_layer', 'max_tilt_rad')

    def __init__(self, config: dict, model: VehicleParams, dt: float):
        self.model = model
        self._model = model_vector(model)
        self.dt = float(dt)
        self.config = dict(config)
        self.__dict__.update(self._live_settings(config))
        self.yaw_torque_over_l = bool(config['yaw_torque_over_l'])
        self.reference = Reference(config['reference'])
        self._memory = np.zeros(MEMORY_SIZE)
        self._out = np.zeros(OUT_SIZE)
        self.reset()

    def reconfigure(self, changes: dict) -> None:
        """New gains between two steps (live_keys); ValueError and nothing changes."""
        apply_live_settings(self, self.live_keys, self._live_settings, changes, 'controller')

    @classmethod
    def _live_settings(cls, config: dict) -> dict:
        boundary = cls._gains(config, 'boundary_layer')
        if any(p <= 0 for p in boundary):
            raise ValueError('controller.boundary_layer must be positive')
        max_tilt = config['max_tilt_rad']
        if isinstance(max_tilt, bool) or not isinstance(max_tilt, (int, float)) \
                or not 0.0 < float(max_tilt) < math.pi / 2:
            raise ValueError(f'controller.max_tilt_rad must be a number in (0, pi/2), got '
                             f'{max_tilt!r}')
        max_tilt = float(max_tilt)
        settings = {'kp': cls._gains(config, 'kp'), 'kd': cls._gains(config, 'kd'),
                    'ks': cls._gains(config, 'ks'), 'boundary': boundary, 'max_tilt': max_tilt,
                    # constants of the control law
                    '_min_tilt_cos': math.cos(max_tilt) ** 2,
                    '_sin_max_tilt': math.sin(max_tilt)}
        law = np.zeros(LAW_SIZE)
        for start, key in ((KP, 'kp'), (KD, 'kd'), (KS, 'ks'), (BOUNDARY, 'boundary')):
            law[start:start + 6] = settings[key]
        law[MIN_TILT_COS] = settings['_min_tilt_cos']
        law[SIN_MAX_TILT] = settings['_sin_max_tilt']
        law[FILTER_WC] = 2.0 * math.pi * float(config['attitude_ref_filter_hz'])
        law[YAW_TORQUE_OVER_L] = bool(config['yaw_torque_over_l'])
        settings['_law'] = law
        return settings

    @staticmethod
    def _gains(config, key):
        values = [float(v) for v in config[key]]
        if len(values) != 6 or not all(math.isfinite(v) and v >= 0 for v in values):
            raise ValueError(f'controller.{key} must be 6 non-negative numbers (x, y, z, phi, '
                             f'theta, psi), got {config[key]!r}')
        return values

    def reset(self):
        """Integrators at zero, the differentiators to start anew, the previous rotor
        command at hover."""
        self._memory[:] = 0.0
        self.last_rotor_cmd = np.full(4, self.model.hover_rotor_speed)

    @property
    def integral(self) -> list:
        """int e_k of eq. (30) per channel (CHANNELS order), a copy."""
        return self._memory[MEMORY_INTEGRAL:MEMORY_INTEGRAL + 6].tolist()

    @property
    def last_rotor_cmd(self) -> np.ndarray:
        """The previous rotor command (a copy); Omega of eq. (1) for U2, U3 comes from it."""
        return self._memory[MEMORY_ROTOR_CMD:MEMORY_ROTOR_CMD + 4].copy()

    @last_rotor_cmd.setter
    def last_rotor_cmd(self, rotor_cmd) -> None:
        self._memory[MEMORY_ROTOR_CMD:MEMORY_ROTOR_CMD + 4] = rotor_cmd

    def step(self, t: float, x_hat, dt: float | None = None) -> ControlOutput:
        """u_k from the estimate of t_k. Updates the integrators (one Euler step) and the
        reference filters over dt: the configured step (None), or the time since the last
        step computed when steps were skipped (realtime, docs/protocol.md "Realtime")."""
        x = np.ascontiguousarray(x_hat, dtype=np.float64)
        if x.shape != (12,):
            raise ValueError(f'x_hat must be a state of 12 numbers, got shape {x.shape}')
        reference = self.reference
        values = (reference.values(t) if type(reference) is Reference
                  else reference_values(reference.at(t)))
        control_step(x, values, self.dt if dt is None else float(dt), self._law, self._model,
                     self._memory, self._out)
        # One copy of the kernel's output, the output's arrays parts of it.
        out = self._out.copy()
        return ControlOutput(out[U_OUT], out[ROTOR_CMD_OUT], out[REFERENCE_OUT])


def warm_kernels() -> None:
    """Compile (or load) this module's kernels for the argument types the controller uses."""
    from quad_plant.params import default_config as vehicle_defaults
    cfg = {'run': {'case': 'A'}, **vehicle_defaults(), **default_config()}
    controller = SlidingModeController(cfg['controller'], controller_model(cfg), 0.005)
    controller.step(0.0, np.zeros(12))
    controller.step(0.01, np.zeros(12), 0.01)
    sat(0.5, 1.0)
