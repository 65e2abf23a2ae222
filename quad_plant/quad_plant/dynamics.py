"""The nonlinear quadrotor model of eq. (1)-(3), in the state order of eq. (2).

    x = [x, xdot, y, ydot, z, zdot, phi, phidot, theta, thetadot, psi, psidot]
          0   1    2   3    4   5     6     7      8       9       10    11

Torque scaling (paper-decisions): the roll/pitch torques are l*U2, l*U3 (matching the /l of
control law (36)); the yaw torque is U4 (eq. 1: psi'' = ... + U4/Iz). Eq. (3) row 8 prints
x10*x11; eq. (1) shows it is thetadot*psidot = x10*x12, which is used here.
Written with scalar math: it runs 8-16 times per 5 ms step and numpy's per-call overhead
dominates for 12 elements. `accelerations_of` is the compiled kernel (quad_msgs_py.jit) the
observers' and the controller's kernels call; `accelerations` is it for Python callers.
"""
from __future__ import annotations

import functools
import math

import numpy as np

from quad_msgs_py.jit import kernel

from .params import VehicleParams

STATE_SIZE = 12
POSITION_INDICES = (0, 2, 4)
VELOCITY_INDICES = (1, 3, 5)
ANGLE_INDICES = (6, 8, 10)
MEASURED_INDICES = (0, 2, 4, 6, 8, 10)    # y = C x, eq. (8)
RATE_INDICES = (1, 3, 5, 7, 9, 11)
STATE_NAMES = ('x', 'xdot', 'y', 'ydot', 'z', 'zdot',
               'phi', 'phidot', 'theta', 'thetadot', 'psi', 'psidot')
MEASURED_NAMES = ('x', 'y', 'z', 'phi', 'theta', 'psi')


#: The vehicle parameters as the kernels take them: one float64 vector (`model_vector`),
#: these its indices. ROTOR_MIN_SQ, ROTOR_MAX_SQ: the squared rotor speed limits.
(MASS, GRAVITY, IX, IY, IZ, ROTOR_INERTIA, ARM, THRUST_B, DRAG_D, ROTOR_MIN, ROTOR_MAX,
 ROTOR_MIN_SQ, ROTOR_MAX_SQ) = range(13)


@functools.lru_cache(maxsize=64)
def model_vector(p: VehicleParams) -> np.ndarray:
    """The parameters of p as the kernels take them (indices above); read only."""
    vector = np.array([p.mass, p.gravity, p.Ix, p.Iy, p.Iz, p.rotor_inertia, p.arm_length,
                       p.b, p.d, p.rotor_speed_min, p.rotor_speed_max,
                       p.rotor_speed_min ** 2, p.rotor_speed_max ** 2], dtype=np.float64)
    vector.setflags(write=False)
    return vector


@kernel
def accelerations_of(phi, phid, theta, thetad, psi, psid, U1, U2, U3, U4, gyro, model):
    """The six second derivatives (xdd, ydd, zdd, phidd, thetadd, psidd) of eq. (1), no
    wind, at the angles and rates given; model: `model_vector`."""
    m, g = model[MASS], model[GRAVITY]
    Ix, Iy, Iz, Jr, l = model[IX], model[IY], model[IZ], model[ROTOR_INERTIA], model[ARM]
    cphi, sphi = math.cos(phi), math.sin(phi)
    cth, sth = math.cos(theta), math.sin(theta)
    cpsi, spsi = math.cos(psi), math.sin(psi)
    thrust = U1 / m
    xdd = (cphi * sth * cpsi + sphi * spsi) * thrust
    ydd = (cphi * sth * spsi - sphi * cpsi) * thrust
    zdd = -g + cphi * cth * thrust
    phidd = thetad * psid * (Iy - Iz) / Ix - Jr / Ix * thetad * gyro + l * U2 / Ix
    thetadd = phid * psid * (Iz - Ix) / Iy - Jr / Iy * phid * gyro + l * U3 / Iy
    psidd = phid * thetad * (Ix - Iy) / Iz + U4 / Iz
    return xdd, ydd, zdd, phidd, thetadd, psidd


def accelerations(x, U1, U2, U3, U4, gyro, p: VehicleParams):
    """The six second derivatives (xdd, ydd, zdd, phidd, thetadd, psidd) of eq. (1), no wind
    (`accelerations_of` at the state x, a sequence of 12)."""
    return accelerations_of(float(x[6]), float(x[7]), float(x[8]), float(x[9]), float(x[10]),
                            float(x[11]), float(U1), float(U2), float(U3), float(U4),
                            float(gyro), model_vector(p))


def state_derivative(x, U, gyro, p: VehicleParams, disturbance=(0.0, 0.0, 0.0)) -> np.ndarray:
    """dx/dt of eq. (3) with an additive translational disturbance acceleration (world frame)."""
    xdd, ydd, zdd, phidd, thetadd, psidd = accelerations(x, U[0], U[1], U[2], U[3], gyro, p)
    return np.array([x[1], xdd + disturbance[0], x[3], ydd + disturbance[1],
                     x[5], zdd + disturbance[2], x[7], phidd, x[9], thetadd, x[11], psidd])


def warm_model() -> np.ndarray:
    """A model vector of the type model_vector gives (read-only: numba compiles a
    read-only array apart from a writable one), for the kernels' warm_kernels()."""
    model = np.ones(13)
    model.setflags(write=False)
    return model


def warm_kernels() -> None:
    """Compile (or load) this module's kernel for the argument types the cores use."""
    accelerations_of(0.1, 0.0, 0.1, 0.0, 0.1, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, warm_model())
