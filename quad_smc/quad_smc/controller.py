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
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quad_plant.angles import wrap_angle_error
from quad_plant.mixing import gyro_speed, mix, unmix
from quad_plant.params import VehicleParams, package_defaults, vehicle_params

from .reference import Reference

CHANNELS = ('x', 'y', 'z', 'phi', 'theta', 'psi')


def controller_model(config: dict) -> VehicleParams:
    """Vehicle parameters the control law uses (`controller.model`): nominal or the plant's case."""
    case = config['run']['case'] if config['controller']['model'] == 'case' else None
    return vehicle_params(config['vehicle'], case)


def default_config() -> dict:
    """The controller's defaults, section `controller` (Table 3 gains, the reference of
    Section IV; quad_smc/config/defaults.yaml). quad_bringup.config assembles the run
    configuration from these and the other cores' defaults."""
    return package_defaults('quad_smc')


def sat(s: float, p: float) -> float:
    """Boundary-layer saturation of eq. (34)."""
    v = s / p
    return 1.0 if v >= 1.0 else (-1.0 if v <= -1.0 else v)


@dataclass
class ControlOutput:
    U: np.ndarray           # realised U1..U4 = mix(rotor_cmd) (4,)
    rotor_cmd: np.ndarray   # commanded rotor speeds, clipped to limits (4,)
    reference: np.ndarray   # desired state, eq. (2) order, incl. phi_d, theta_d (12,)


class FilteredDifferentiator:
    """First-order filtered derivative: v = wc (u - u_f), u_f' = v (exact ZOH update)."""

    def __init__(self, cutoff_hz: float, dt: float):
        self.wc = 2.0 * math.pi * cutoff_hz
        self.alpha = 1.0 - math.exp(-self.wc * dt)
        self.filtered = None

    def reset(self):
        self.filtered = None

    def __call__(self, u: float) -> float:
        if self.filtered is None:
            self.filtered = u
        derivative = self.wc * (u - self.filtered)
        self.filtered += self.alpha * (u - self.filtered)
        return derivative


class SlidingModeController:
    def __init__(self, config: dict, model: VehicleParams, dt: float):
        self.model = model
        self.dt = float(dt)
        self.kp = self._gains(config, 'kp')
        self.kd = self._gains(config, 'kd')
        self.ks = self._gains(config, 'ks')
        self.boundary = self._gains(config, 'boundary_layer')
        if any(p <= 0 for p in self.boundary):
            raise ValueError('controller.boundary_layer must be positive')
        self.max_tilt = float(config['max_tilt_rad'])
        self.yaw_torque_over_l = bool(config['yaw_torque_over_l'])
        self.reference = Reference(config['reference'])
        cutoff = float(config['attitude_ref_filter_hz'])
        self._diff = [FilteredDifferentiator(cutoff, dt) for _ in range(4)]
        self.reset()

    @staticmethod
    def _gains(config, key):
        values = [float(v) for v in config[key]]
        if len(values) != 6 or not all(math.isfinite(v) and v >= 0 for v in values):
            raise ValueError(f'controller.{key} must be 6 non-negative numbers (x, y, z, phi, '
                             f'theta, psi), got {config[key]!r}')
        return values

    def reset(self):
        self.integral = [0.0] * 6          # int e_k of eq. (30)
        for d in self._diff:
            d.reset()
        self.last_rotor_cmd = np.full(4, self.model.hover_rotor_speed)

    def step(self, t: float, x_hat) -> ControlOutput:
        """u_k from the estimate of t_k. Updates the integrators (one Euler step)."""
        m, g = self.model.mass, self.model.gravity
        p = self.model
        x = [float(v) for v in x_hat]
        ref = self.reference.at(t)
        kp, kd, ks, pb = self.kp, self.kd, self.ks, self.boundary

        def surface(i, e, edot):
            self.integral[i] += e * self.dt
            return edot + kd[i] * e + kp[i] * self.integral[i]

        # Altitude (k = 5).
        e5 = ref.position[2] - x[4]
        ed5 = ref.velocity[2] - x[5]
        s5 = surface(2, e5, ed5)
        tilt_cos = max(math.cos(x[6]) * math.cos(x[8]), math.cos(self.max_tilt) ** 2)
        U1 = m / tilt_cos * (g + ref.acceleration[2] + kd[2] * ed5 + kp[2] * e5
                             + ks[2] * sat(s5, pb[2]))
        U1 = max(U1, 0.0)

        # X-Y outer loop (k = 1, 3) -> desired roll and pitch.
        accel = []
        for i, (pi_, vi) in enumerate(((0, 1), (2, 3))):
            e = ref.position[i] - x[pi_]
            ed = ref.velocity[i] - x[vi]
            s = surface(i, e, ed)
            accel.append(ref.acceleration[i] + kd[i] * ed + kp[i] * e + ks[i] * sat(s, pb[i]))
        psi_d = ref.yaw
        if U1 > 1e-9:
            ux, uy = m * accel[0] / U1, m * accel[1] / U1
        else:
            ux = uy = 0.0
        # Total tilt = asin(|(ux, uy)|): scaling the horizontal command to sin(max_tilt)
        # bounds the combined tilt, not each angle separately.
        lim = math.sin(self.max_tilt)
        norm = math.hypot(ux, uy)
        if norm > lim:
            ux, uy = ux * lim / norm, uy * lim / norm
        phi_d = math.asin(ux * math.sin(psi_d) - uy * math.cos(psi_d))
        arg = (ux * math.cos(psi_d) + uy * math.sin(psi_d)) / math.cos(phi_d)
        theta_d = math.asin(max(-1.0, min(1.0, arg)))
        phid_d = self._diff[0](phi_d)
        phidd_d = self._diff[1](phid_d)
        thetad_d = self._diff[2](theta_d)
        thetadd_d = self._diff[3](thetad_d)

        gyro = gyro_speed(self.last_rotor_cmd)
        Ix, Iy, Iz, Jr, l = p.Ix, p.Iy, p.Iz, p.rotor_inertia, p.arm_length

        def attitude(i, angle_d, rate_d, accel_d, angle, rate, wrap_error=False):
            e = angle_d - angle
            if wrap_error:
                e = wrap_angle_error(e)
            ed = rate_d - rate
            s = surface(i, e, ed)
            return accel_d + kd[i] * ed + ks[i] * sat(s, pb[i]) + kp[i] * e

        U2 = Ix / l * (-x[9] * x[11] * (Iy - Iz) / Ix + Jr / Ix * x[9] * gyro
                       + attitude(3, phi_d, phid_d, phidd_d, x[6], x[7]))
        U3 = Iy / l * (-x[7] * x[11] * (Iz - Ix) / Iy + Jr / Iy * x[7] * gyro
                       + attitude(4, theta_d, thetad_d, thetadd_d, x[8], x[9]))
        U4 = Iz * (-x[7] * x[9] * (Ix - Iy) / Iz
                   + attitude(5, psi_d, ref.yaw_rate, ref.yaw_acceleration, x[10], x[11], True))
        if self.yaw_torque_over_l:
            U4 /= l

        rotor_cmd = unmix((U1, U2, U3, U4), p)
        self.last_rotor_cmd = rotor_cmd
        reference = np.array([ref.position[0], ref.velocity[0], ref.position[1], ref.velocity[1],
                              ref.position[2], ref.velocity[2], phi_d, phid_d, theta_d, thetad_d,
                              psi_d, ref.yaw_rate])
        return ControlOutput(U=mix(rotor_cmd, p), rotor_cmd=rotor_cmd, reference=reference)
