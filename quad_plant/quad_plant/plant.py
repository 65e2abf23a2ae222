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

Compiled (issue 23, quad_msgs_py.jit): a step is one call of the kernel `plant_step`: the
command's clip and delay, the RK4 substeps with the ground contact, the next step's gust
(quad_plant.wind.gust_step, on normals the gust draws ahead in blocks), the envelope check
and the sample's numbers. Python keeps the input checks, the held noise's draws (one per
hold epoch, from its own Generator), the violation messages and the returned arrays. Every
operation is that of the plant before the kernels, in the same order
(tests/quad_plant/test_golden_plant.py replays the golden data of the numpy-era plant).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quad_msgs_py.jit import kernel

from .dynamics import ROTOR_MAX, ROTOR_MIN, THRUST_B, accelerations_of, model_vector
from .mixing import mix_of
from .noise import HeldGaussianNoise, hold_steps_for
from .params import VehicleParams, random_stream, vehicle_params
from .wind import FILTER_STATE_SIZE, KT, DrydenGust, gust_step, low_altitude_turbulence

#: The plant's settings as the kernels take them: one float64 vector, these its indices
#: (SUBSTEPS, WIND_DRAG, WIND_ON, NOISE_ON hold whole numbers and flags as floats).
(SUBSTEPS, SUBSTEP_S, TIME_CONSTANT, WIND_GAIN, WIND_DRAG, WIND_ON, NOISE_ON, MAX_TILT,
 MAX_DISTANCE, MAX_SPEED) = range(10)
SETTINGS_SIZE = 10

#: The numbers of a sample as `plant_step` writes them (slices of one float64 vector) and
#: the envelope quantity that was exceeded (VIOLATION_VALUE).
STATE_OUT, MEASUREMENT_OUT, WIND_OUT = slice(0, 12), slice(12, 18), slice(18, 21)
ROTOR_SPEEDS_OUT, THRUSTS_OUT = slice(21, 25), slice(25, 29)
VIOLATION_VALUE = 29
SAMPLE_SIZE = 30

#: What `plant_step` returns: 0 inside the envelope, else which bound the state left.
INSIDE, NOT_FINITE, TILT, DISTANCE, SPEED = range(5)

#: Steps of gust normals drawn from the wind's Generator in one call.
GUST_PREFETCH_STEPS = 256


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
    """Transport delay of whole steps; the lag is integrated with the rigid body.

    The commands in flight are the rows of `queue` (D, 4), a ring: `advance()` names the
    row of the command pushed D steps ago, which the next command replaces (the kernel
    `delay_command`, also the plant's)."""

    def __init__(self, delay_steps: int, initial_cmd):
        if delay_steps < 0:
            raise ValueError('actuator delay must be >= 0')
        self.delay_steps = delay_steps
        self.queue = np.tile(np.array(initial_cmd, float), (delay_steps, 1))
        self._slot = 0

    def push(self, cmd) -> np.ndarray:
        """Accept the command of step k; return the one acting over step k (that of k - D)."""
        c1, c2, c3, c4 = np.array(cmd, float).tolist()
        return np.array(delay_command(self.queue, self.advance(), c1, c2, c3, c4))

    def advance(self) -> int:
        """The row of `queue` the command of this step goes to (0 without a delay)."""
        slot = self._slot
        self._slot = slot + 1 if slot + 1 < self.delay_steps else 0
        return slot


def _all_finite(values) -> bool:
    """True if every value is finite. A finite sum proves it (NaN and inf propagate through
    a sum); only a non-finite sum, which finite values can also give by overflow, needs the
    value-by-value check."""
    return math.isfinite(sum(values)) or all(math.isfinite(v) for v in values)


# -- kernels ------------------------------------------------------------------------------
@kernel
def clip_command(c1, c2, c3, c4, model):
    """The command clipped to the rotor speed limits, as np.clip (max with the lower limit,
    then min with the upper one; a tie gives the limit)."""
    lo, hi = model[ROTOR_MIN], model[ROTOR_MAX]
    c1, c2, c3, c4 = (c1 if c1 > lo else lo, c2 if c2 > lo else lo,
                      c3 if c3 > lo else lo, c4 if c4 > lo else lo)
    return (c1 if c1 < hi else hi, c2 if c2 < hi else hi,
            c3 if c3 < hi else hi, c4 if c4 < hi else hi)


@kernel
def delay_command(queue, slot, c1, c2, c3, c4):
    """The transport delay (Actuator): the command in row `slot` of queue, replaced by
    (c1, c2, c3, c4); without a delay (no rows) the command itself."""
    if queue.shape[0] == 0:
        return c1, c2, c3, c4
    acting = (queue[slot, 0], queue[slot, 1], queue[slot, 2], queue[slot, 3])
    queue[slot, 0], queue[slot, 1], queue[slot, 2], queue[slot, 3] = c1, c2, c3, c4
    return acting


@kernel
def augmented_rates(vx, vy, vz, phi, phid, theta, thetad, psi, psid, o1, o2, o3, o4,
                    c1, c2, c3, c4, wind, settings, model):
    """The entries of ds/dt that are not a velocity of the point (augmented state
    s = [x (12), applied rotor speeds o1..o4], command c1..c4): the accelerations of eq. (1)
    with the rotor mixing and the gust (wind (3,), the gust of the step), then the
    first-order lag of each rotor.

    Returns (xdd, ydd, zdd, phidd, thetadd, psidd, od1, od2, od3, od4).
    """
    # Rotor mixing (mixing.py): U1..U4 and the gyroscopic rotor speed Omega.
    U1, U2, U3, U4 = mix_of(o1, o2, o3, o4, model)
    gyro = o1 - o2 + o3 - o4
    xdd, ydd, zdd, phidd, thetadd, psidd = accelerations_of(   # eq. (1)
        phi, phid, theta, thetad, psi, psid, U1, U2, U3, U4, gyro, model)
    # The gust: k_w v_wind, or the drag k_w (v_wind - v).
    kw = settings[WIND_GAIN]
    if settings[WIND_DRAG] != 0.0:
        xdd += kw * (wind[0] - vx)
        ydd += kw * (wind[1] - vy)
        zdd += kw * (wind[2] - vz)
    else:
        xdd += kw * wind[0]
        ydd += kw * wind[1]
        zdd += kw * wind[2]
    # Actuator lag 1 / (beta s + 1) of each rotor.
    tau = settings[TIME_CONSTANT]
    if tau > 0:
        od1, od2, od3, od4 = (c1 - o1) / tau, (c2 - o2) / tau, (c3 - o3) / tau, (c4 - o4) / tau
    else:
        od1 = od2 = od3 = od4 = 0.0
    return xdd, ydd, zdd, phidd, thetadd, psidd, od1, od2, od3, od4


@kernel
def rk4_substep(s, c1, c2, c3, c4, h, wind, settings, model):
    """One classical RK4 step of length h of the augmented state s (16,), in place.

    Written out per state entry: stage i evaluates the rates at the point
    s + c_i k_{i-1} (c = h/2, h/2, h), where the rate of a position or angle is the
    point's velocity (eq. 3) and the other rates come from `augmented_rates`; the result is
    s + h/6 (k1 + 2 k2 + 2 k3 + k4), each sum in that order.
    """
    x, vx, y, vy, z, vz = s[0], s[1], s[2], s[3], s[4], s[5]
    phi, phid, theta, thetad, psi, psid = s[6], s[7], s[8], s[9], s[10], s[11]
    o1, o2, o3, o4 = s[12], s[13], s[14], s[15]
    if settings[TIME_CONSTANT] == 0:
        o1, o2, o3, o4 = c1, c2, c3, c4           # no lag: the rotors are at the command
    half_h = 0.5 * h
    # Stage 1, at s.
    (xdd1, ydd1, zdd1, phidd1, thetadd1, psidd1, od1_1, od2_1, od3_1, od4_1) = augmented_rates(
        vx, vy, vz, phi, phid, theta, thetad, psi, psid, o1, o2, o3, o4,
        c1, c2, c3, c4, wind, settings, model)
    # Stage 2, at s + h/2 k1.
    vx2, vy2, vz2 = vx + half_h * xdd1, vy + half_h * ydd1, vz + half_h * zdd1
    phi2, phid2 = phi + half_h * phid, phid + half_h * phidd1
    theta2, thetad2 = theta + half_h * thetad, thetad + half_h * thetadd1
    psi2, psid2 = psi + half_h * psid, psid + half_h * psidd1
    (xdd2, ydd2, zdd2, phidd2, thetadd2, psidd2, od1_2, od2_2, od3_2, od4_2) = augmented_rates(
        vx2, vy2, vz2, phi2, phid2, theta2, thetad2, psi2, psid2,
        o1 + half_h * od1_1, o2 + half_h * od2_1, o3 + half_h * od3_1, o4 + half_h * od4_1,
        c1, c2, c3, c4, wind, settings, model)
    # Stage 3, at s + h/2 k2.
    vx3, vy3, vz3 = vx + half_h * xdd2, vy + half_h * ydd2, vz + half_h * zdd2
    phi3, phid3 = phi + half_h * phid2, phid + half_h * phidd2
    theta3, thetad3 = theta + half_h * thetad2, thetad + half_h * thetadd2
    psi3, psid3 = psi + half_h * psid2, psid + half_h * psidd2
    (xdd3, ydd3, zdd3, phidd3, thetadd3, psidd3, od1_3, od2_3, od3_3, od4_3) = augmented_rates(
        vx3, vy3, vz3, phi3, phid3, theta3, thetad3, psi3, psid3,
        o1 + half_h * od1_2, o2 + half_h * od2_2, o3 + half_h * od3_2, o4 + half_h * od4_2,
        c1, c2, c3, c4, wind, settings, model)
    # Stage 4, at s + h k3.
    vx4, vy4, vz4 = vx + h * xdd3, vy + h * ydd3, vz + h * zdd3
    phi4, phid4 = phi + h * phid3, phid + h * phidd3
    theta4, thetad4 = theta + h * thetad3, thetad + h * thetadd3
    psi4, psid4 = psi + h * psid3, psid + h * psidd3
    (xdd4, ydd4, zdd4, phidd4, thetadd4, psidd4, od1_4, od2_4, od3_4, od4_4) = augmented_rates(
        vx4, vy4, vz4, phi4, phid4, theta4, thetad4, psi4, psid4,
        o1 + h * od1_3, o2 + h * od2_3, o3 + h * od3_3, o4 + h * od4_3,
        c1, c2, c3, c4, wind, settings, model)
    h6 = h / 6.0
    s[0] = x + h6 * (vx + 2.0 * vx2 + 2.0 * vx3 + vx4)
    s[1] = vx + h6 * (xdd1 + 2.0 * xdd2 + 2.0 * xdd3 + xdd4)
    s[2] = y + h6 * (vy + 2.0 * vy2 + 2.0 * vy3 + vy4)
    s[3] = vy + h6 * (ydd1 + 2.0 * ydd2 + 2.0 * ydd3 + ydd4)
    s[4] = z + h6 * (vz + 2.0 * vz2 + 2.0 * vz3 + vz4)
    s[5] = vz + h6 * (zdd1 + 2.0 * zdd2 + 2.0 * zdd3 + zdd4)
    s[6] = phi + h6 * (phid + 2.0 * phid2 + 2.0 * phid3 + phid4)
    s[7] = phid + h6 * (phidd1 + 2.0 * phidd2 + 2.0 * phidd3 + phidd4)
    s[8] = theta + h6 * (thetad + 2.0 * thetad2 + 2.0 * thetad3 + thetad4)
    s[9] = thetad + h6 * (thetadd1 + 2.0 * thetadd2 + 2.0 * thetadd3 + thetadd4)
    s[10] = psi + h6 * (psid + 2.0 * psid2 + 2.0 * psid3 + psid4)
    s[11] = psid + h6 * (psidd1 + 2.0 * psidd2 + 2.0 * psidd3 + psidd4)
    s[12] = o1 + h6 * (od1_1 + 2.0 * od1_2 + 2.0 * od1_3 + od1_4)
    s[13] = o2 + h6 * (od2_1 + 2.0 * od2_2 + 2.0 * od2_3 + od2_4)
    s[14] = o3 + h6 * (od3_1 + 2.0 * od3_2 + 2.0 * od3_3 + od3_4)
    s[15] = o4 + h6 * (od4_1 + 2.0 * od4_2 + 2.0 * od4_3 + od4_4)


@kernel
def ground_contact(s):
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


@kernel
def envelope_violation(s, settings, out):
    """Which bound of the envelope the state s (16,) is outside (INSIDE, NOT_FINITE, TILT,
    DISTANCE, SPEED, checked in this order); the tilt, distance or speed that exceeds its
    bound goes to out[VIOLATION_VALUE]."""
    for value in s:
        if not math.isfinite(value):
            return NOT_FINITE
    cos_tilt = math.cos(s[6]) * math.cos(s[8])
    tilt = math.acos(-1.0 if cos_tilt < -1.0 else (1.0 if cos_tilt > 1.0 else cos_tilt))
    if tilt > settings[MAX_TILT]:
        out[VIOLATION_VALUE] = tilt
        return TILT
    distance = math.sqrt(s[0] * s[0] + s[2] * s[2] + s[4] * s[4])
    if distance > settings[MAX_DISTANCE]:
        out[VIOLATION_VALUE] = distance
        return DISTANCE
    speed = math.sqrt(s[1] * s[1] + s[3] * s[3] + s[5] * s[5])
    if speed > settings[MAX_SPEED]:
        out[VIOLATION_VALUE] = speed
        return SPEED
    return INSIDE


@kernel
def write_sample(s, wind, noise, settings, model, out):
    """The numbers of the sample of the state s (16,) into out (SAMPLE_SIZE,): the state,
    y = C x (+ noise (6,) when NOISE_ON), the wind, the rotor speeds, their thrusts."""
    for i in range(12):
        out[i] = s[i]
    # y = C x + noise, eq. (8): the measured entries are (x, y, z, phi, theta, psi).
    for j in range(6):
        out[12 + j] = s[2 * j] + noise[j] if settings[NOISE_ON] != 0.0 else s[2 * j]
    for j in range(3):
        out[18 + j] = wind[j]
    b = model[THRUST_B]
    for i in range(4):
        o = s[12 + i]
        out[21 + i] = o
        out[25 + i] = b * (o * o)


@kernel
def plant_step(s, c1, c2, c3, c4, delay_queue, delay_slot, wind, gust_normals, gust_offset,
               gust_state, gust_constants, noise, settings, model, out):
    """Step k -> k + 1 of the plant, in place: the command (c1..c4, finite) clipped and
    delayed (`delay_command`), the RK4 substeps with the ground contact over the gust of
    step k (wind), then the gust of k + 1 into wind (`gust_step`, when WIND_ON) and the
    sample of k + 1 into out with the noise of k + 1. Returns `envelope_violation`."""
    c1, c2, c3, c4 = clip_command(c1, c2, c3, c4, model)
    c1, c2, c3, c4 = delay_command(delay_queue, delay_slot, c1, c2, c3, c4)
    h = settings[SUBSTEP_S]
    for _ in range(int(settings[SUBSTEPS])):
        rk4_substep(s, c1, c2, c3, c4, h, wind, settings, model)
        ground_contact(s)
    if settings[WIND_ON] != 0.0:
        gust_step(gust_normals, gust_offset, gust_state, gust_constants, wind)
    violation = envelope_violation(s, settings, out)
    write_sample(s, wind, noise, settings, model, out)
    return violation


class Plant:
    def __init__(self, config: dict, case: str | None = None, seed: int | None = None):
        run = config['run']
        plant_cfg = config['plant']
        self.case = run['case'] if case is None else case
        self.seed = int(run['seed'] if seed is None else seed)
        self.params: VehicleParams = vehicle_params(config['vehicle'], self.case)
        self._model = model_vector(self.params)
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
                                   azimuth_rad=math.radians(float(wind['azimuth_deg'])),
                                   prefetch_steps=GUST_PREFETCH_STEPS)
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
        settings = np.zeros(SETTINGS_SIZE)
        settings[SUBSTEPS] = self.substeps
        settings[SUBSTEP_S] = self.dt / self.substeps
        settings[TIME_CONSTANT] = self.time_constant
        settings[WIND_GAIN] = self.wind_gain
        settings[WIND_DRAG] = self.wind_injection == 'drag'
        settings[WIND_ON] = self.wind_enabled
        settings[NOISE_ON] = self.noise_enabled
        settings[MAX_TILT] = float(self.envelope['max_tilt_rad'])
        settings[MAX_DISTANCE] = float(self.envelope['max_distance_m'])
        settings[MAX_SPEED] = float(self.envelope['max_speed_mps'])
        self._settings = settings
        # gust_step's arguments without wind (WIND_ON is 0: never read).
        self._no_gust = (np.zeros(3), 0, np.zeros(FILTER_STATE_SIZE), np.zeros(17))
        self.k = 0
        self._state = np.zeros(16)
        self._wind = np.zeros(3)
        self._noise_values = np.zeros(6)
        self._out = np.zeros(SAMPLE_SIZE)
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
        cmd = clip_command(*self._command_values(initial_rotor_cmd), self._model)
        self._state = np.array([x0, 0.0, y0, 0.0, z0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, *cmd])
        self.actuator = Actuator(self.delay_steps, cmd)
        self.k = 0
        self._wind = np.zeros(3)
        self._draw_wind()
        self._noise_values = self.noise.sample(0) if self.noise is not None else np.zeros(6)
        write_sample(self._state, self._wind, self._noise_values, self._settings, self._model,
                     self._out)
        return self._sample(None)

    def step(self, rotor_cmd) -> PlantSample:
        """Apply rotor_cmd_k over [t_k, t_{k+1}] and return the sample of step k+1."""
        c1, c2, c3, c4 = self._command_values(rotor_cmd)
        k = self.k + 1
        if self.noise is not None and k % self.hold_steps == 0:
            self._noise_values = self.noise.sample(k)        # a new hold epoch
        gust = self.gust.next_step_inputs() if self.gust is not None else self._no_gust
        violation = plant_step(self._state, c1, c2, c3, c4, self.actuator.queue,
                               self.actuator.advance(), self._wind, *gust, self._noise_values,
                               self._settings, self._model, self._out)
        self.k = k
        return self._sample(self._violation_message(violation) if violation else None)

    @property
    def state(self) -> np.ndarray:
        return self._state[:12].copy()

    @property
    def rotor_speeds(self) -> np.ndarray:
        return self._state[12:].copy()

    # -- internals --------------------------------------------------------------------
    @staticmethod
    def _command_values(cmd) -> tuple:
        """The command as 4 Python floats; ValueError unless it is 4 finite numbers."""
        values = np.asarray(cmd, float)
        if values.shape != (4,):
            raise ValueError(f'rotor command must be 4 finite rotor speeds, got {values!r}')
        c1, c2, c3, c4 = values.tolist()
        if not _all_finite((c1, c2, c3, c4)):
            raise ValueError(f'rotor command must be 4 finite rotor speeds, got {values!r}')
        return c1, c2, c3, c4

    def _draw_wind(self):
        """The gust of the current step into self._wind (`plant_step` draws the next ones)."""
        if self.gust is not None:
            gust_step(*self.gust.next_step_inputs(), self._wind)

    def _rates(self, vx, vy, vz, phi, phid, theta, thetad, psi, psid, o1, o2, o3, o4, cmd):
        """`augmented_rates` at one point, with the current gust (the tests' view of it)."""
        c1, c2, c3, c4 = cmd
        return augmented_rates(vx, vy, vz, phi, phid, theta, thetad, psi, psid, o1, o2, o3, o4,
                               c1, c2, c3, c4, self._wind, self._settings, self._model)

    def _violation_message(self, violation: int) -> str:
        """The sample's `violation` text for what `plant_step` returned (not INSIDE)."""
        value = float(self._out[VIOLATION_VALUE])
        env = self.envelope
        if violation == NOT_FINITE:
            return 'state is not finite'
        if violation == TILT:
            return (f"tilt {value:.3f} rad exceeds plant.envelope.max_tilt_rad = "
                    f"{env['max_tilt_rad']}")
        if violation == DISTANCE:
            return (f"distance {value:.1f} m exceeds plant.envelope.max_distance_m = "
                    f"{env['max_distance_m']}")
        return (f"speed {value:.1f} m/s exceeds plant.envelope.max_speed_mps = "
                f"{env['max_speed_mps']}")

    def _sample(self, violation) -> PlantSample:
        # One copy of the kernel's output, the sample's arrays parts of it (no other holds it).
        out = self._out.copy()
        return PlantSample(self.k, out[STATE_OUT], out[MEASUREMENT_OUT], out[WIND_OUT],
                           out[ROTOR_SPEEDS_OUT], out[THRUSTS_OUT], violation)


def warm_kernels() -> None:
    """Compile (or load) this module's kernels for the argument types the plant uses."""
    from .params import default_config
    plant = Plant({'run': {'case': 'A', 'seed': 1, 'rate_hz': 200.0}, **default_config()})
    sample = plant.reset(np.full(4, plant.params.hover_rotor_speed))
    plant.step(sample.rotor_speeds)
    plant._rates(*[0.0] * 13, (0.0,) * 4)
    Actuator(1, np.zeros(4)).push(np.zeros(4))


__all__ = ['Plant', 'PlantSample', 'Actuator', 'steps_for']
