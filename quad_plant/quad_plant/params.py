"""Vehicle parameters (Table 1, Table 2), the per-source random streams, and the plant's
default configuration (`default_config`)."""
from __future__ import annotations

import zlib
from dataclasses import dataclass
from importlib import resources

import numpy as np

#: The parameter cases of Table 2, in order: the keys of `vehicle.cases` in
#: config/defaults.yaml (`default_config`); the studies fly each of them.
CASES = ('A', 'B', 'C')


@dataclass(frozen=True)
class VehicleParams:
    """Physical parameters of the quadrotor of eq. (1)."""

    mass: float            # m (kg)
    Ix: float              # (kg m^2)
    Iy: float
    Iz: float
    b: float               # thrust coefficient (N s^2)
    d: float               # drag (yaw torque) coefficient (N m s^2)
    arm_length: float      # l (m)
    rotor_inertia: float   # Jr, the paper's I_r (kg m^2)
    gravity: float         # g (m/s^2)
    rotor_speed_min: float  # rad/s
    rotor_speed_max: float  # rad/s

    @property
    def hover_rotor_speed(self) -> float:
        """Rotor speed at which 4 b Omega^2 = m g."""
        return float(np.sqrt(self.mass * self.gravity / (4.0 * self.b)))


def vehicle_params(vehicle_config: dict, case: str | None = None) -> VehicleParams:
    """Parameters of `case` (default: the configured nominal case) from the `vehicle` section."""
    case = vehicle_config['nominal_case'] if case is None else case
    cases = vehicle_config['cases']
    if case not in cases:
        raise ValueError(f"unknown parameter case {case!r}; configured cases: {sorted(cases)}")
    c = cases[case]
    params = VehicleParams(
        mass=float(c['mass']), Ix=float(c['Ix']), Iy=float(c['Iy']), Iz=float(c['Iz']),
        b=float(c['b']), d=float(c['d']),
        arm_length=float(vehicle_config['arm_length']),
        rotor_inertia=float(vehicle_config['rotor_inertia']),
        gravity=float(vehicle_config['gravity']),
        rotor_speed_min=float(vehicle_config['rotor_speed_min']),
        rotor_speed_max=float(vehicle_config['rotor_speed_max']),
    )
    positive = ('mass', 'Ix', 'Iy', 'Iz', 'b', 'd', 'arm_length', 'gravity', 'rotor_speed_max')
    for name in positive:
        value = getattr(params, name)
        if not np.isfinite(value) or value <= 0:
            raise ValueError(f"vehicle case {case}: {name} must be a positive number, got {value!r}")
    if not 0 <= params.rotor_speed_min < params.rotor_speed_max:
        raise ValueError('vehicle: need 0 <= rotor_speed_min < rotor_speed_max')
    return params


def initial_rotor_speeds(config: dict) -> np.ndarray:
    """u_{-1} of the step protocol: hover of the nominal model, the same for every node."""
    return np.full(4, vehicle_params(config['vehicle']).hover_rotor_speed)


def random_stream(seed: int, source: str) -> np.random.Generator:
    """An independent generator per named random source (initial state, noise, wind, ...).

    The stream depends only on (seed, source name), so adding a source never changes the
    numbers another source draws.
    """
    key = zlib.crc32(source.encode('utf-8'))
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(key,)))


def package_defaults(package: str) -> dict:
    """{section: params} of `package`'s default configuration, its package data file
    `config/defaults.yaml` (ROS 2 parameter-file format), read anew on every call."""
    import yaml
    text = (resources.files(package) / 'config' / 'defaults.yaml').read_text()
    return {str(section): body['ros__parameters'] for section, body in yaml.safe_load(text).items()}


def default_config() -> dict:
    """The plant's defaults, sections `vehicle` (Tables 1-2, shared by every node) and
    `plant` (quad_plant/config/defaults.yaml). quad_bringup.config assembles the run
    configuration from these and the other cores' defaults; a plant also needs the `run`
    keys `case`, `seed` and `rate_hz`."""
    return package_defaults('quad_plant')
