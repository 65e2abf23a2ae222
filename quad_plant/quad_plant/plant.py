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
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from .dynamics import MEASURED_INDICES, accelerations
from .mixing import rotor_thrusts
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
        self._queue = deque([np.array(initial_cmd, float)] * delay_steps)

    def push(self, cmd) -> np.ndarray:
        """Accept the command of step k; return the one acting over step k (that of k - D)."""
        if self.delay_steps == 0:
            return np.array(cmd, float)
        self._queue.append(np.array(cmd, float))
        return self._queue.popleft()


class Plant:
    def __init__(self, config: dict, case: str | None = None, seed: int | None = None):
        run = config['run']
        plant_cfg = config['plant']
        self.case = run['case'] if case is None else case
        self.seed = int(run['seed'] if seed is None else seed)
        self.params: VehicleParams = vehicle_params(config['vehicle'], self.case)
        self.rate_hz = float(run['rate_hz'])
        if not self.rate_hz > 0:
            raise ValueError(f'run.rate_hz must be positive, got {self.rate_hz}')
        self.dt = 1.0 / self.rate_hz
        self.substeps = int(plant_cfg['substeps'])
        if self.substeps < 1:
            raise ValueError('plant.substeps must be >= 1')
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
        self.k = 0
        self._state = [0.0] * 16
        self._wind = (0.0, 0.0, 0.0)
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
                       *map(float, cmd)]
        self.actuator = Actuator(self.delay_steps, cmd)
        self.k = 0
        self._draw_wind()
        return self._sample(None)

    def step(self, rotor_cmd) -> PlantSample:
        """Apply rotor_cmd_k over [t_k, t_{k+1}] and return the sample of step k+1."""
        cmd = self.actuator.push(self._clip(rotor_cmd))
        h = self.dt / self.substeps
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
    def _clip(self, cmd) -> np.ndarray:
        cmd = np.asarray(cmd, float)
        if cmd.shape != (4,) or not np.all(np.isfinite(cmd)):
            raise ValueError(f'rotor command must be 4 finite rotor speeds, got {cmd!r}')
        return np.clip(cmd, self.params.rotor_speed_min, self.params.rotor_speed_max)

    def _draw_wind(self):
        self._wind = tuple(self.gust.step()) if self.gust is not None else (0.0, 0.0, 0.0)

    def _derivative(self, s, cmd):
        p = self.params
        o1, o2, o3, o4 = s[12], s[13], s[14], s[15]
        q1, q2, q3, q4 = o1 * o1, o2 * o2, o3 * o3, o4 * o4
        U1 = p.b * (q1 + q2 + q3 + q4)
        U2 = p.b * (q4 - q2)
        U3 = p.b * (q3 - q1)
        U4 = p.d * (q2 + q4 - q1 - q3)
        xdd, ydd, zdd, phidd, thetadd, psidd = accelerations(
            s, U1, U2, U3, U4, o1 - o2 + o3 - o4, p)
        kw = self.wind_gain
        wx, wy, wz = self._wind
        if self.wind_injection == 'acceleration':
            xdd += kw * wx
            ydd += kw * wy
            zdd += kw * wz
        else:
            xdd += kw * (wx - s[1])
            ydd += kw * (wy - s[3])
            zdd += kw * (wz - s[5])
        tau = self.time_constant
        if tau > 0:
            do = [(cmd[i] - s[12 + i]) / tau for i in range(4)]
        else:
            do = [0.0, 0.0, 0.0, 0.0]
        return [s[1], xdd, s[3], ydd, s[5], zdd, s[7], phidd, s[9], thetadd, s[11], psidd, *do]

    def _rk4(self, s, cmd, h):
        if self.time_constant == 0:
            s = s[:12] + [float(c) for c in cmd]
        f = self._derivative
        k1 = f(s, cmd)
        k2 = f([a + 0.5 * h * b for a, b in zip(s, k1)], cmd)
        k3 = f([a + 0.5 * h * b for a, b in zip(s, k2)], cmd)
        k4 = f([a + h * b for a, b in zip(s, k3)], cmd)
        h6 = h / 6.0
        return [a + h6 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
                for a, b1, b2, b3, b4 in zip(s, k1, k2, k3, k4)]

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
        if not all(math.isfinite(v) for v in s):
            return 'state is not finite'
        env = self.envelope
        tilt = math.acos(max(-1.0, min(1.0, math.cos(s[6]) * math.cos(s[8]))))
        if tilt > float(env['max_tilt_rad']):
            return f"tilt {tilt:.3f} rad exceeds plant.envelope.max_tilt_rad = {env['max_tilt_rad']}"
        distance = math.sqrt(s[0] ** 2 + s[2] ** 2 + s[4] ** 2)
        if distance > float(env['max_distance_m']):
            return (f"distance {distance:.1f} m exceeds plant.envelope.max_distance_m = "
                    f"{env['max_distance_m']}")
        speed = math.sqrt(s[1] ** 2 + s[3] ** 2 + s[5] ** 2)
        if speed > float(env['max_speed_mps']):
            return f"speed {speed:.1f} m/s exceeds plant.envelope.max_speed_mps = {env['max_speed_mps']}"
        return None

    def _sample(self, violation) -> PlantSample:
        state = np.array(self._state[:12])
        y = state[list(MEASURED_INDICES)]
        if self.noise is not None:
            y = y + self.noise.sample(self.k)
        omega = np.array(self._state[12:])
        return PlantSample(k=self.k, state=state, measurement=y, wind=np.array(self._wind),
                           rotor_speeds=omega, thrusts=rotor_thrusts(omega, self.params),
                           violation=violation)


__all__ = ['Plant', 'PlantSample', 'Actuator', 'steps_for']
