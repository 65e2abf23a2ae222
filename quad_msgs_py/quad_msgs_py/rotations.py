"""The rotation math of the message conversions, compiled (issue 23, docs/performance.md).

ZYX Euler angles with R = Rz(psi) Ry(theta) Rx(phi) mapping body to world; quaternions
(x, y, z, w). These are the arithmetic of quad_msgs_py.convert's value helpers, the very
operations in the same order, as kernels (quad_msgs_py.jit): every node's codecs
(quad_msgs_py.wire), the scorer's bulk decoder and the in-process engine's lean path
(quad_msgs_py.round_trip) run them, so they all compute the same numbers. No validation
here: convert checks the inputs first and raises MessageError; these only compute.

Bit for bit the Python they replace: math.sin, cos, atan2 are libm's compiled as in
CPython; math.hypot is not (compiled it is libm's hypot, which differs from CPython's in
the last bit for about 1 input in 200), so `python_hypot` computes CPython 3.11's.
`quaternion_norm2`, `rotation_of_quaternion`, `euler_rates` and `world_velocity` also take
numpy float64 arrays (elementwise, the same IEEE operations): the bulk decoder's path.
"""
from __future__ import annotations

import math

from .jit import kernel

__all__ = ['python_hypot', 'quaternion_of_euler', 'quaternion_norm2', 'rotation_of_quaternion',
           'euler_of_rotation', 'euler_rates', 'world_velocity', 'odometry_fields',
           'state_of_odometry_fields', 'euler_of_quaternion', 'odometry_round_trip',
           'measurement_round_trip']

PI = math.pi


@kernel
def python_hypot(x, y):
    """math.hypot(x, y) as CPython 3.11 computes it, bit for bit (its vector_norm of two
    values: scaled by a power of two, Dekker-split squares summed with their rounding
    errors, a square root with one differential correction). Compiled, math.hypot is libm's
    hypot, which differs in the last bit for about 1 input in 200."""
    ax, ay = abs(x), abs(y)
    if math.isinf(ax) or math.isinf(ay):
        return math.inf
    if math.isnan(ax) or math.isnan(ay):
        return math.nan
    biggest = ax if ax > ay else ay
    if biggest == 0.0:
        return biggest
    _, exponent = math.frexp(biggest)
    csum, frac1, frac2, frac3 = 1.0, 0.0, 0.0, 0.0
    if exponent < -1023:                      # subnormal: ldexp(1, -exponent) overflows
        for v in (ax, ay):
            v = v / biggest
            v = v * v
            total = csum + v
            frac1 += (csum - total) + v
            csum = total
        return biggest * math.sqrt(csum - 1.0 + frac1)
    scale = math.ldexp(1.0, -exponent)
    for v in (ax, ay):
        v *= scale
        t = v * 134217729.0                   # 2 ** 27 + 1: v = hi + lo, each of 26 bits
        hi = t - (t - v)
        lo = v - hi
        v = hi * hi
        total = csum + v
        frac1 += (csum - total) + v
        csum = total
        v = 2.0 * hi * lo
        total = csum + v
        frac2 += (csum - total) + v
        csum = total
        frac3 += lo * lo
    h = math.sqrt(csum - 1.0 + (frac1 + frac2 + frac3))
    t = h * 134217729.0
    hi = t - (t - h)
    lo = h - hi
    v = -hi * hi
    total = csum + v
    frac1 += (csum - total) + v
    csum = total
    v = -2.0 * hi * lo
    total = csum + v
    frac2 += (csum - total) + v
    csum = total
    v = -lo * lo
    total = csum + v
    frac3 += (csum - total) + v
    csum = total
    v = csum - 1.0 + (frac1 + frac2 + frac3)
    return (h + v / (2.0 * h)) / scale


@kernel
def quaternion_of_euler(phi, theta, psi):
    """Unit quaternion (x, y, z, w) of ZYX Euler angles."""
    hr, hp, hy = 0.5 * phi, 0.5 * theta, 0.5 * psi
    cr, sr = math.cos(hr), math.sin(hr)
    cp, sp = math.cos(hp), math.sin(hp)
    cy, sy = math.cos(hy), math.sin(hy)
    return (sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy)


@kernel
def quaternion_norm2(x, y, z, w):
    """|q|^2 (floats or arrays)."""
    return x * x + y * y + z * z + w * w


@kernel
def rotation_of_quaternion(x, y, z, w, n2):
    """Rotation matrix entries (row-major 9-tuple) of a quaternion of squared norm n2 > 0
    (floats or arrays)."""
    s = 2.0 / n2
    xx, yy, zz = s * x * x, s * y * y, s * z * z
    xy, xz, yz = s * x * y, s * x * z, s * y * z
    wx, wy, wz = s * w * x, s * w * y, s * w * z
    return (1.0 - yy - zz, xy - wz, xz + wy,
            xy + wz, 1.0 - xx - zz, yz - wx,
            xz - wy, yz + wx, 1.0 - xx - yy)


@kernel
def euler_of_rotation(r00, r10, r20, r21, r22):
    """(phi, theta, psi) of the rotation entries given: phi, psi in (-pi, pi] (-pi gives pi),
    theta in [-pi/2, pi/2]."""
    phi = math.atan2(r21, r22)
    theta = math.atan2(-r20, python_hypot(r00, r10))
    psi = math.atan2(r10, r00)
    if phi == -PI:
        phi = PI
    if psi == -PI:
        psi = PI
    return phi, theta, psi


@kernel
def euler_rates(cf, sf, ct, st, p, q, r):
    """(phidot, thetadot, psidot) of body rates p, q, r at cos/sin of phi and theta;
    ct away from 0 (checked by the caller). Floats or arrays."""
    a = (q * sf + r * cf) / ct
    return p + a * st, q * cf - r * sf, a


@kernel
def world_velocity(r00, r01, r02, r10, r11, r12, r20, r21, r22, u, v, w):
    """R (u, v, w): the world velocity of a body velocity (floats or arrays)."""
    return (r00 * u + r01 * v + r02 * w,
            r10 * u + r11 * v + r12 * w,
            r20 * u + r21 * v + r22 * w)


@kernel
def odometry_fields(x, vx, y, vy, z, vz, phi, dphi, theta, dtheta, psi, dpsi):
    """The 13 Odometry fields (position xyz, quaternion xyzw, twist linear xyz, twist angular
    xyz) of a finite state: quad_msgs_py.convert._odometry_values explains the choices.
    (The quaternion of finite angles has norm 1 to rounding, so its norm needs no check.)"""
    qx, qy, qz, qw = quaternion_of_euler(phi, theta, psi)
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rotation_of_quaternion(
        qx, qy, qz, qw, quaternion_norm2(qx, qy, qz, qw))
    if math.cos(theta) > 1e-3:
        phi, theta, _ = euler_of_rotation(r00, r10, r20, r21, r22)
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    return (x, y, z, qx, qy, qz, qw,
            # R^T v_world: rows of R^T are the columns of R
            r00 * vx + r10 * vy + r20 * vz,
            r01 * vx + r11 * vy + r21 * vz,
            r02 * vx + r12 * vy + r22 * vz,
            dphi - dpsi * st,
            dtheta * cf + dpsi * ct * sf,
            dpsi * ct * cf - dtheta * sf)


@kernel
def euler_of_quaternion(qx, qy, qz, qw, n2):
    """(phi, theta, psi) of a quaternion of squared norm n2 > 0 (checked by the caller)."""
    r00, _, _, r10, _, _, r20, r21, r22 = rotation_of_quaternion(qx, qy, qz, qw, n2)
    return euler_of_rotation(r00, r10, r20, r21, r22)


@kernel
def state_of_odometry_fields(x, y, z, qx, qy, qz, qw, u, v, w, pr, qr, rr, n2, gimbal_eps):
    """(cos theta, the paper-order state (12-tuple)) of the 13 Odometry fields, the
    quaternion's squared norm n2 > 0 checked by the caller. At the gimbal singularity
    (|cos theta| < gimbal_eps) the state is zeros: the caller raises."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rotation_of_quaternion(qx, qy, qz, qw, n2)
    phi, theta, psi = euler_of_rotation(r00, r10, r20, r21, r22)
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    if -gimbal_eps < ct < gimbal_eps:
        return ct, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    dphi, dtheta, dpsi = euler_rates(cf, sf, ct, st, pr, qr, rr)
    vx, vy, vz = world_velocity(r00, r01, r02, r10, r11, r12, r20, r21, r22, u, v, w)
    return ct, (x, vx, y, vy, z, vz, phi, dphi, theta, dtheta, psi, dpsi)


@kernel
def odometry_round_trip(x, out, gimbal_eps):
    """The state a receiver decodes from the Odometry of the finite state x (12,), into out
    (12,): state_of_odometry_fields(odometry_fields(x)), the codecs' own arithmetic with the
    bytes left out (quad_msgs_py.round_trip). False, out unset, where a decoder would refuse
    (a field overflowed to inf, the gimbal singularity): the caller then takes the codecs'
    checked path, which raises their error."""
    fields = odometry_fields(x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8], x[9],
                            x[10], x[11])
    total = 0.0
    for value in fields:
        total += value
    if not math.isfinite(total):
        return False
    n2 = quaternion_norm2(fields[3], fields[4], fields[5], fields[6])
    if not (math.isfinite(n2) and n2 >= 1e-20):
        return False
    ct, state = state_of_odometry_fields(*fields, n2, gimbal_eps)
    if -gimbal_eps < ct < gimbal_eps:
        return False
    for i in range(12):
        out[i] = state[i]
    return True


@kernel
def measurement_round_trip(y, out):
    """The measurement y (6,) as the observers decode it, into out (6,): the Euler angles
    through the quaternion. False, out unset, where the decoder would refuse."""
    qx, qy, qz, qw = quaternion_of_euler(y[3], y[4], y[5])
    n2 = quaternion_norm2(qx, qy, qz, qw)
    if not (math.isfinite(n2) and n2 >= 1e-20):
        return False
    phi, theta, psi = euler_of_quaternion(qx, qy, qz, qw, n2)
    out[0], out[1], out[2], out[3], out[4], out[5] = y[0], y[1], y[2], phi, theta, psi
    return True


def warm_kernels() -> None:
    """Compile (or load) this module's kernels for the argument types the codecs use."""
    import numpy as np
    state = odometry_fields(1.0, 0.1, 2.0, 0.2, 3.0, 0.3, 0.1, 0.01, 0.2, 0.02, 0.3, 0.03)
    state_of_odometry_fields(*state, 1.0, 1e-9)
    euler_of_quaternion(0.0, 0.0, 0.0, 1.0, 1.0)
    quaternion_of_euler(0.1, 0.2, 0.3)                 # (called from Python too)
    euler_of_rotation(1.0, 0.0, 0.0, 0.0, 1.0)
    quaternion_norm2(0.0, 0.0, 0.0, 1.0)
    rotation_of_quaternion(0.0, 0.0, 0.0, 1.0, 1.0)
    python_hypot(3.0, 4.0)
    odometry_round_trip(np.zeros(12), np.zeros(12), 1e-9)
    measurement_round_trip(np.zeros(6), np.zeros(6))
    column = np.ones(3)
    r = rotation_of_quaternion(column, column, column, column, quaternion_norm2(
        column, column, column, column))
    euler_rates(column, column, column, column, column, column, column)
    world_velocity(*r, column, column, column)
