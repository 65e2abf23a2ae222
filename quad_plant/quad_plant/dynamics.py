"""The nonlinear quadrotor model of eq. (1)-(3), in the state order of eq. (2).

    x = [x, xdot, y, ydot, z, zdot, phi, phidot, theta, thetadot, psi, psidot]
          0   1    2   3    4   5     6     7      8       9       10    11

Torque scaling (paper-decisions): the roll/pitch torques are l*U2, l*U3 (matching the /l of
control law (36)); the yaw torque is U4 (eq. 1: psi'' = ... + U4/Iz). Eq. (3) row 8 prints
x10*x11; eq. (1) shows it is thetadot*psidot = x10*x12, which is used here.
Written with scalar math: it runs 8-16 times per 5 ms step and numpy's per-call overhead
dominates for 12 elements.
"""
from __future__ import annotations

import math

import numpy as np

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


def accelerations(x, U1, U2, U3, U4, gyro, p: VehicleParams):
    """The six second derivatives (xdd, ydd, zdd, phidd, thetadd, psidd) of eq. (1), no wind."""
    phi, theta, psi = x[6], x[8], x[10]
    phid, thetad, psid = x[7], x[9], x[11]
    cphi, sphi = math.cos(phi), math.sin(phi)
    cth, sth = math.cos(theta), math.sin(theta)
    cpsi, spsi = math.cos(psi), math.sin(psi)
    thrust = U1 / p.mass
    xdd = (cphi * sth * cpsi + sphi * spsi) * thrust
    ydd = (cphi * sth * spsi - sphi * cpsi) * thrust
    zdd = -p.gravity + cphi * cth * thrust
    Ix, Iy, Iz, Jr, l = p.Ix, p.Iy, p.Iz, p.rotor_inertia, p.arm_length
    phidd = thetad * psid * (Iy - Iz) / Ix - Jr / Ix * thetad * gyro + l * U2 / Ix
    thetadd = phid * psid * (Iz - Ix) / Iy - Jr / Iy * phid * gyro + l * U3 / Iy
    psidd = phid * thetad * (Ix - Iy) / Iz + U4 / Iz
    return xdd, ydd, zdd, phidd, thetadd, psidd


def state_derivative(x, U, gyro, p: VehicleParams, disturbance=(0.0, 0.0, 0.0)) -> np.ndarray:
    """dx/dt of eq. (3) with an additive translational disturbance acceleration (world frame)."""
    xdd, ydd, zdd, phidd, thetadd, psidd = accelerations(x, U[0], U[1], U[2], U[3], gyro, p)
    return np.array([x[1], xdd + disturbance[0], x[3], ydd + disturbance[1],
                     x[5], zdd + disturbance[2], x[7], phidd, x[9], thetadd, x[11], psidd])
