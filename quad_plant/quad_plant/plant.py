"""The simulated vehicle: eq. (3) + actuator (lag and delay) + gusts + sensor noise + ground.

`Plant` is ROS-free; the plant node and the in-process engine both drive it:

    plant = Plant(config, case='A', seed=1)
    sample = plant.reset(initial_rotor_cmd)      # step 0
    sample = plant.step(rotor_cmd_k)             # applies cmd_k over [t_k, t_k+1], returns k+1

Integration: fixed-step RK4 with `substeps` per graph step on the augmented state
[x (12), applied rotor speeds (4)]; the actuator e^{-Ts}/(beta s + 1) is a whole-step
transport delay of the commanded rotor speeds followed by a first-order lag per rotor.
Wind: the Dryden gust of step k is held over [t_k, t_k+1] and enters as a translational
disturbance acceleration k_w * v_wind (or drag k_w * (v_wind - v)).
Numerics (issue 12): the step runs on Python floats with `math` (numpy's per-call overhead
dominates for 16 numbers); arrays are made only for the returned sample. Every operation is
the one of the straightforward form in the same order, so the results are bit-identical to
it (tests/quad_plant/test_golden_plant.py replays the golden data of the numpy-era plant).
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from math import cos, sin

import numpy as np

from .noise import HeldGaussianNoise, hold_steps_for
from .params import VehicleParams, random_stream, vehicle_params
from .wind import KT, DrydenGust, low_altitude_turbulence


@dataclass
class PlantSample:
    """Everything the plant publishes for step k (all arrays are copies)."""

    k: int
    state: np.ndarray          # true x_k, eq. (2) order (12,)
    measurement: np.ndarray    # y_k = C x_k + noise (6,)
    wind: np.ndarray           # gust velocity, world ENU (3,)
    rotor_speeds: np.ndarray   # applied (after lag and delay) at t_k (4,)
    thrusts: np.ndarray        # b Omega_i^2 (4,)
    violation: str | None      # why the flight left the envelope, or None


def steps_for(duration_s: float, rate_hz: float, what: str) -> int:
    """A duration as a whole number of steps; rejects one that is not (within 1e-9)."""
    n = duration_s * rate_hz
    steps = int(round(n))
    if abs(n - steps) > 1e-9 * max(1.0, abs(n)):
        raise ValueError(f'{what} = {duration_s} s is not a whole number of steps at '
                         f'{rate_hz} Hz (it is {n:.6g} steps)')
    return steps


class Actuator:
    """Transport delay of whole steps; the lag is integrated with the rigid body."""

    def __init__(self, delay_steps: int, initial_cmd):
        if delay_steps < 0:
            raise ValueError('actuator delay must be >= 0')
        self.delay_steps = delay_steps
        # The queue holds private copies as (nested) lists of Python floats: the plant's hot
        # path (`delay`) reads them without numpy, `push` returns them as arrays.
        self._queue = deque([np.array(initial_cmd, float).tolist()] * delay_steps)

    def push(self, cmd) -> np.ndarray:
        """Accept the command of step k; return the one acting over step k (that of k - D)."""
        return np.array(self.delay(np.array(cmd, float).tolist()), float)

    def delay(self, values):
        """As `push`, for a command the caller already holds as its own list or tuple of floats
        (not copied, not converted): returns the one pushed D steps earlier."""
        if self.delay_steps == 0:
            return values
        self._queue.append(values)
        return self._queue.popleft()


def _all_finite(values) -> bool:
    """True if every value is finite. A finite sum proves it (NaN and inf propagate through
    a sum); only a non-finite sum, which finite values can also give by overflow, needs the
    value-by-value check."""
    return math.isfinite(sum(values)) or all(math.isfinite(v) for v in values)


class Plant:
    def __init__(self, config: dict, case: str | None = None, seed: int | None = None):
        run = config['run']
        plant_cfg = config['plant']
        self.case = run['case'] if case is None else case
        self.seed = int(run['seed'] if seed is None else seed)
        self.params: VehicleParams = vehicle_params(config['vehicle'], self.case)
        p = self.params
        # Parameter combinations of eq. (1) for `_rates` (b, d of the rotor mixing first).
        self._model = (p.b, p.d, p.mass, p.gravity, p.Ix, p.Iy, p.Iz, p.arm_length,
                       p.Iy - p.Iz, p.Iz - p.Ix, p.Ix - p.Iy,
                       p.rotor_inertia / p.Ix, p.rotor_inertia / p.Iy)
        self._rotor_min = self.params.rotor_speed_min
        self._rotor_max = self.params.rotor_speed_max
        self.rate_hz = float(run['rate_hz'])
        if not self.rate_hz > 0:
            raise ValueError(f'run.rate_hz must be positive, got {self.rate_hz}')
        self.dt = 1.0 / self.rate_hz
        self.substeps = int(plant_cfg['substeps'])
        if self.substeps < 1:
            raise ValueError('plant.substeps must be >= 1')
        self._substep = self.dt / self.substeps
        act = plant_cfg['actuator']
        self.time_constant = float(act['time_constant_s'])
        if self.time_constant < 0:
            raise ValueError('plant.actuator.time_constant_s must be >= 0')
        self.delay_steps = steps_for(float(act['delay_s']), self.rate_hz, 'plant.actuator.delay_s')

        wind = plant_cfg['wind']
        self.wind_enabled = bool(wind['enabled'])
        self.wind_gain = float(wind['gain'])
        if not (math.isfinite(self.wind_gain) and self.wind_gain >= 0):
            raise ValueError(f"plant.wind.gain must be a finite number >= 0, got {wind['gain']!r}")
        self.wind_injection = wind['injection']
        if self.wind_injection not in ('acceleration', 'drag'):
            raise ValueError("plant.wind.injection must be 'acceleration' or 'drag'")
        self._wind_drag = self.wind_injection == 'drag'
        w20 = float(wind['w20_kt']) * KT
        airspeed = float(wind['airspeed_mps']) or w20
        self._gust_args = None
        if self.wind_enabled:
            self._gust_args = dict(params=low_altitude_turbulence(float(wind['altitude_m']), w20),
                                   airspeed_mps=airspeed, dt=self.dt,
                                   azimuth_rad=math.radians(float(wind['azimuth_deg'])))
        self.gust = None

        noise = plant_cfg['noise']
        self.noise_enabled = bool(noise['enabled'])
        self.noise_variance = np.asarray(noise['variance'], float)
        if self.noise_variance.shape != (6,) or np.any(self.noise_variance < 0):
            raise ValueError('plant.noise.variance must be 6 non-negative numbers')
        self.hold_steps = hold_steps_for(float(noise['hold_s']), self.rate_hz) \
            if self.noise_enabled else None
        self.noise = None
        self.initial_cfg = plant_cfg['initial']
        self.envelope = plant_cfg['envelope']
        for key in ('max_tilt_rad', 'max_distance_m', 'max_speed_mps'):
            value = float(self.envelope[key])
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f'plant.envelope.{key} must be a positive number, got '
                                 f'{self.envelope[key]!r}')
        self._max_tilt = float(self.envelope['max_tilt_rad'])
        self._max_distance = float(self.envelope['max_distance_m'])
        self._max_speed = float(self.envelope['max_speed_mps'])
        self.k = 0
        self._state = [0.0] * 16
        self._wind = (0.0, 0.0, 0.0)
        self._wind_acceleration = (0.0, 0.0, 0.0)
        self.actuator = None

    # -- public API -------------------------------------------------------------------
    def reset(self, initial_rotor_cmd) -> PlantSample:
        """Step 0: random x0, y0 (seeded), z0 on the ground, at rest, rotors at the command."""
        # Every source restarts its own stream: reset() twice gives the same flight.
        rng = random_stream(self.seed, 'initial')
        self.gust = (DrydenGust(rng=random_stream(self.seed, 'wind'), **self._gust_args)
                     if self._gust_args else None)
        self.noise = (HeldGaussianNoise(self.noise_variance, self.hold_steps,
                                        random_stream(self.seed, 'noise'))
                      if self.noise_enabled else None)
        h = float(self.initial_cfg['xy_halfwidth_m'])
        x0, y0 = rng.uniform(-h, h, size=2) if h > 0 else (0.0, 0.0)
        z0 = float(self.initial_cfg['z_m'])
        if z0 < 0:
            raise ValueError('plant.initial.z_m must be >= 0 (the ground is at z = 0)')
        cmd = self._clip(initial_rotor_cmd)
        self._state = [float(x0), 0.0, float(y0), 0.0, z0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                       *cmd]
        self.actuator = Actuator(self.delay_steps, cmd)
        self.k = 0
        self._draw_wind()
        return self._sample(None)

    def step(self, rotor_cmd) -> PlantSample:
        """Apply rotor_cmd_k over [t_k, t_{k+1}] and return the sample of step k+1."""
        cmd = self.actuator.delay(self._clip(rotor_cmd))
        h = self._substep
        s = self._state
        for _ in range(self.substeps):
            s = self._rk4(s, cmd, h)
            self._ground_contact(s)
        self._state = s
        self.k += 1
        self._draw_wind()
        violation = self._check_envelope(s)
        return self._sample(violation)

    @property
    def state(self) -> np.ndarray:
        return np.array(self._state[:12])

    @property
    def rotor_speeds(self) -> np.ndarray:
        return np.array(self._state[12:])

    # -- internals --------------------------------------------------------------------
    def _clip(self, cmd) -> tuple:
        """The command as 4 Python floats clipped to the rotor speed limits, as np.clip
        (max with the lower limit, then min with the upper one; a tie gives the limit)."""
        values = np.asarray(cmd, float)
        if values.shape != (4,):
            raise ValueError(f'rotor command must be 4 finite rotor speeds, got {values!r}')
        c1, c2, c3, c4 = values.tolist()
        if not _all_finite((c1, c2, c3, c4)):
            raise ValueError(f'rotor command must be 4 finite rotor speeds, got {values!r}')
        lo, hi = self._rotor_min, self._rotor_max
        c1, c2, c3, c4 = (c1 if c1 > lo else lo, c2 if c2 > lo else lo,
                          c3 if c3 > lo else lo, c4 if c4 > lo else lo)
        return (c1 if c1 < hi else hi, c2 if c2 < hi else hi,
                c3 if c3 < hi else hi, c4 if c4 < hi else hi)

    def _draw_wind(self):
        self._wind = self.gust.step_values() if self.gust is not None else (0.0, 0.0, 0.0)
        # The acceleration injection k_w * v_wind is constant over the step.
        kw = self.wind_gain
        wx, wy, wz = self._wind
        self._wind_acceleration = (kw * wx, kw * wy, kw * wz)

    def _rates(self, vx, vy, vz, phi, phid, theta, thetad, psi, psid, o1, o2, o3, o4, cmd):
        """The entries of ds/dt that are not a velocity of the point (augmented state
        s = [x (12), applied rotor speeds o1..o4]): the accelerations of eq. (1) with the
        rotor mixing and the gust, then the first-order lag of each rotor.

        Returns (xdd, ydd, zdd, phidd, thetadd, psidd, od1, od2, od3, od4). Eq. (1) is
        written out here as in `quad_plant.dynamics.accelerations`, with the combinations of
        parameters alone precomputed; every product with a state value is evaluated in the
        same order, so both give the same bits (tests/quad_plant/test_golden_plant.py).
        """
        (b, d, m, g, Ix, Iy, Iz, l, Iy_minus_Iz, Iz_minus_Ix, Ix_minus_Iy,
         Jr_over_Ix, Jr_over_Iy) = self._model
        # Rotor mixing (mixing.py): U1..U4 and the gyroscopic rotor speed Omega.
        q1, q2, q3, q4 = o1 * o1, o2 * o2, o3 * o3, o4 * o4
        U1 = b * (q1 + q2 + q3 + q4)
        U2 = b * (q4 - q2)
        U3 = b * (q3 - q1)
        U4 = d * (q2 + q4 - q1 - q3)
        gyro = o1 - o2 + o3 - o4
        # Eq. (1).
        cphi, sphi = cos(phi), sin(phi)
        cth, sth = cos(theta), sin(theta)
        cpsi, spsi = cos(psi), sin(psi)
        thrust = U1 / m
        cphi_sth = cphi * sth
        xdd = (cphi_sth * cpsi + sphi * spsi) * thrust
        ydd = (cphi_sth * spsi - sphi * cpsi) * thrust
        zdd = -g + cphi * cth * thrust
        phidd = thetad * psid * Iy_minus_Iz / Ix - Jr_over_Ix * thetad * gyro + l * U2 / Ix
        thetadd = phid * psid * Iz_minus_Ix / Iy - Jr_over_Iy * phid * gyro + l * U3 / Iy
        psidd = phid * thetad * Ix_minus_Iy / Iz + U4 / Iz
        # The gust: k_w v_wind, or the drag k_w (v_wind - v).
        if self._wind_drag:
            kw = self.wind_gain
            wx, wy, wz = self._wind
            xdd += kw * (wx - vx)
            ydd += kw * (wy - vy)
            zdd += kw * (wz - vz)
        else:
            ax, ay, az = self._wind_acceleration
            xdd += ax
            ydd += ay
            zdd += az
        # Actuator lag 1 / (beta s + 1) of each rotor.
        tau = self.time_constant
        if tau > 0:
            c1, c2, c3, c4 = cmd
            od1, od2, od3, od4 = (c1 - o1) / tau, (c2 - o2) / tau, (c3 - o3) / tau, (c4 - o4) / tau
        else:
            od1 = od2 = od3 = od4 = 0.0
        return xdd, ydd, zdd, phidd, thetadd, psidd, od1, od2, od3, od4

    def _rk4(self, s, cmd, h):
        """One classical RK4 step of length h of the augmented state s; returns a new list.

        Written out per state entry: stage i evaluates the rates at the point
        s + c_i k_{i-1} (c = h/2, h/2, h), where the rate of a position or angle is the
        point's velocity (eq. 3) and the other rates come from `_rates`; the result is
        s + h/6 (k1 + 2 k2 + 2 k3 + k4), each sum in that order.
        """
        x, vx, y, vy, z, vz, phi, phid, theta, thetad, psi, psid, o1, o2, o3, o4 = s
        if self.time_constant == 0:
            o1, o2, o3, o4 = cmd           # no lag: the rotors are at the command
        rates = self._rates
        half_h = 0.5 * h
        # Stage 1, at s.
        (xdd1, ydd1, zdd1, phidd1, thetadd1, psidd1, od1_1, od2_1, od3_1, od4_1) = rates(
            vx, vy, vz, phi, phid, theta, thetad, psi, psid, o1, o2, o3, o4, cmd)
        # Stage 2, at s + h/2 k1.
        vx2, vy2, vz2 = vx + half_h * xdd1, vy + half_h * ydd1, vz + half_h * zdd1
        phi2, phid2 = phi + half_h * phid, phid + half_h * phidd1
        theta2, thetad2 = theta + half_h * thetad, thetad + half_h * thetadd1
        psi2, psid2 = psi + half_h * psid, psid + half_h * psidd1
        (xdd2, ydd2, zdd2, phidd2, thetadd2, psidd2, od1_2, od2_2, od3_2, od4_2) = rates(
            vx2, vy2, vz2, phi2, phid2, theta2, thetad2, psi2, psid2,
            o1 + half_h * od1_1, o2 + half_h * od2_1, o3 + half_h * od3_1, o4 + half_h * od4_1,
            cmd)
        # Stage 3, at s + h/2 k2.
        vx3, vy3, vz3 = vx + half_h * xdd2, vy + half_h * ydd2, vz + half_h * zdd2
        phi3, phid3 = phi + half_h * phid2, phid + half_h * phidd2
        theta3, thetad3 = theta + half_h * thetad2, thetad + half_h * thetadd2
        psi3, psid3 = psi + half_h * psid2, psid + half_h * psidd2
        (xdd3, ydd3, zdd3, phidd3, thetadd3, psidd3, od1_3, od2_3, od3_3, od4_3) = rates(
            vx3, vy3, vz3, phi3, phid3, theta3, thetad3, psi3, psid3,
            o1 + half_h * od1_2, o2 + half_h * od2_2, o3 + half_h * od3_2, o4 + half_h * od4_2,
            cmd)
        # Stage 4, at s + h k3.
        vx4, vy4, vz4 = vx + h * xdd3, vy + h * ydd3, vz + h * zdd3
        phi4, phid4 = phi + h * phid3, phid + h * phidd3
        theta4, thetad4 = theta + h * thetad3, thetad + h * thetadd3
        psi4, psid4 = psi + h * psid3, psid + h * psidd3
        (xdd4, ydd4, zdd4, phidd4, thetadd4, psidd4, od1_4, od2_4, od3_4, od4_4) = rates(
            vx4, vy4, vz4, phi4, phid4, theta4, thetad4, psi4, psid4,
            o1 + h * od1_3, o2 + h * od2_3, o3 + h * od3_3, o4 + h * od4_3,
            cmd)
        h6 = h / 6.0
        return [x + h6 * (vx + 2.0 * vx2 + 2.0 * vx3 + vx4),
                vx + h6 * (xdd1 + 2.0 * xdd2 + 2.0 * xdd3 + xdd4),
                y + h6 * (vy + 2.0 * vy2 + 2.0 * vy3 + vy4),
                vy + h6 * (ydd1 + 2.0 * ydd2 + 2.0 * ydd3 + ydd4),
                z + h6 * (vz + 2.0 * vz2 + 2.0 * vz3 + vz4),
                vz + h6 * (zdd1 + 2.0 * zdd2 + 2.0 * zdd3 + zdd4),
                phi + h6 * (phid + 2.0 * phid2 + 2.0 * phid3 + phid4),
                phid + h6 * (phidd1 + 2.0 * phidd2 + 2.0 * phidd3 + phidd4),
                theta + h6 * (thetad + 2.0 * thetad2 + 2.0 * thetad3 + thetad4),
                thetad + h6 * (thetadd1 + 2.0 * thetadd2 + 2.0 * thetadd3 + thetadd4),
                psi + h6 * (psid + 2.0 * psid2 + 2.0 * psid3 + psid4),
                psid + h6 * (psidd1 + 2.0 * psidd2 + 2.0 * psidd3 + psidd4),
                o1 + h6 * (od1_1 + 2.0 * od1_2 + 2.0 * od1_3 + od1_4),
                o2 + h6 * (od2_1 + 2.0 * od2_2 + 2.0 * od2_3 + od2_4),
                o3 + h6 * (od3_1 + 2.0 * od3_2 + 2.0 * od3_3 + od3_4),
                o4 + h6 * (od4_1 + 2.0 * od4_2 + 2.0 * od4_3 + od4_4)]

    @staticmethod
    def _ground_contact(s):
        """The ground at z = 0 holds the vehicle: no falling through; resting on its landing
        gear means no sliding and no tipping (the gear's reaction torques keep it level and
        stop its rotation until the thrust lifts it off)."""
        if s[4] < 0.0:
            s[4] = 0.0
            if s[5] < 0.0:
                s[5] = 0.0
            s[1] = 0.0
            s[3] = 0.0
            s[6] = s[8] = 0.0                     # level: phi, theta
            s[7] = s[9] = s[11] = 0.0             # no rotation

    def _check_envelope(self, s) -> str | None:
        if not _all_finite(s):
            return 'state is not finite'
        env = self.envelope
        cos_tilt = math.cos(s[6]) * math.cos(s[8])
        tilt = math.acos(-1.0 if cos_tilt < -1.0 else (1.0 if cos_tilt > 1.0 else cos_tilt))
        if tilt > self._max_tilt:
            return f"tilt {tilt:.3f} rad exceeds plant.envelope.max_tilt_rad = {env['max_tilt_rad']}"
        distance = math.sqrt(s[0] ** 2 + s[2] ** 2 + s[4] ** 2)
        if distance > self._max_distance:
            return (f"distance {distance:.1f} m exceeds plant.envelope.max_distance_m = "
                    f"{env['max_distance_m']}")
        speed = math.sqrt(s[1] ** 2 + s[3] ** 2 + s[5] ** 2)
        if speed > self._max_speed:
            return f"speed {speed:.1f} m/s exceeds plant.envelope.max_speed_mps = {env['max_speed_mps']}"
        return None

    def _sample(self, violation) -> PlantSample:
        s = self._state
        x, _, y, _, z, _, phi, _, theta, _, psi, _, o1, o2, o3, o4 = s
        if self.noise is not None:
            # y = C x + noise, eq. (8): the measured entries are (x, y, z, phi, theta, psi).
            n1, n2, n3, n4, n5, n6 = self.noise.sample_values(self.k)
            measurement = [x + n1, y + n2, z + n3, phi + n4, theta + n5, psi + n6]
        else:
            measurement = [x, y, z, phi, theta, psi]
        b = self.params.b
        return PlantSample(self.k, np.array(s[:12]), np.array(measurement), np.array(self._wind),
                           np.array(s[12:]),
                           np.array([b * (o1 * o1), b * (o2 * o2), b * (o3 * o3), b * (o4 * o4)]),
                           violation)


__all__ = ['Plant', 'PlantSample', 'Actuator', 'steps_for']
