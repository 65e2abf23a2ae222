"""The controller as a compiled kernel (issue 23, quad_smc.controller.control_step): what
the class around the kernel must keep — the reference's numbers, math.hypot's bits, the
previous rotor command as the source of Omega, reset, the output's arrays the caller's
own, one compiled specialization whatever the estimate's type. (The numbers themselves:
test_golden_controller.py; live gains and the realtime dt: test_controller.py and
tests/quad_observers/test_live_changes.py.)"""
from __future__ import annotations

import math

import numpy as np
import pytest

from coreconfig import configure

from quad_msgs_py import jit
from quad_plant.params import default_config as plant_defaults
from quad_smc.controller import (SlidingModeController, control_step, controller_model,
                                 python_hypot)
from quad_smc.controller import default_config as controller_defaults
from quad_smc.reference import Reference, ReferencePoint, reference_values

CFG = configure(plant_defaults(), controller_defaults())
DT = 0.005


def controller() -> SlidingModeController:
    return SlidingModeController(CFG['controller'], controller_model(CFG), DT)


def estimate(seed: int) -> np.ndarray:
    x = np.random.default_rng(seed).normal(0.0, 0.3, 12)
    x[4] += 2.0
    return x


def test_python_hypot_is_math_hypot_bit_for_bit():
    rng = np.random.default_rng(5)
    pairs = []
    for scale in (1e-315, 1e-300, 1e-8, 1.0, 1e8, 1e300):
        xs = rng.standard_normal(20000) * scale
        ys = xs * rng.choice([1e-12, 1e-3, 0.5, 1.0, 7.0], 20000) * rng.standard_normal(20000)
        pairs += list(zip(xs.tolist(), ys.tolist()))
    pairs += [(0.0, 0.0), (-0.0, -0.0), (3.0, -4.0), (math.inf, math.nan), (math.nan, -math.inf),
              (math.nan, 1.0), (1e308, 1e308), (5e-324, -5e-324), (0.0, -2.5)]
    for x, y in pairs:
        got, expected = python_hypot(x, y), math.hypot(x, y)
        assert got == expected or (math.isnan(got) and math.isnan(expected)), (x, y)
        assert math.copysign(1.0, got) == math.copysign(1.0, expected), (x, y)


def test_reference_values_are_the_points_numbers():
    reference = Reference(CFG['controller']['reference'])
    for t in (0.0, 0.001, 12.5, 49.999, 50.0, 70.0, 89.9, 90.0, 200.0):
        point = reference.at(t)
        values = reference.values(t)
        assert values == reference_values(point)
        assert all(type(v) is float for v in values)
        assert (point.position, point.velocity, point.acceleration) == (
            values[0:3], values[3:6], values[6:9])
        assert (point.yaw, point.yaw_rate, point.yaw_acceleration) == values[9:12]


class Hover:
    """A reference of `at` alone (as the tests' step references), here with whole numbers."""

    def at(self, t):
        return ReferencePoint((1, -2, 3), (0, 0, 0.5), (0, 0, 0), 0.25)


def test_a_reference_with_only_at_is_flown_by_its_numbers():
    custom, configured = controller(), controller()
    custom.reference = Hover()
    configured.reference = Reference({'x_m': 1.0, 'y_m': -2.0, 'climb_to_m': 3.0, 'climb_s': 1.0,
                                      'descend_to_m': 3.0, 'descend_s': 1.0,
                                      'return_xy_at_s': 100.0, 'yaw_rad': 0.25})
    for k in range(5):
        t = 1.0 + k * DT                     # the configured one holds z = 3 m from 1 s on
        a, b = custom.step(t, estimate(k)), configured.step(t, estimate(k))
        assert a.reference[[0, 2, 4, 10]].tolist() == [1.0, -2.0, 3.0, 0.25]
        assert a.reference[5] == 0.5 and b.reference[5] == 0.0


def test_omega_comes_from_the_previous_rotor_command():
    """U2, U3 carry Jr/I thetadot Omega (eq. 36), Omega of last_rotor_cmd; the setter
    changes it, step() sets it to its own command, reset() back to hover."""
    a, b = controller(), controller()
    x = np.zeros(12)
    x[[7, 9]] = 0.3, -0.2                        # phidot, thetadot
    b.last_rotor_cmd = a.last_rotor_cmd + np.array([30.0, 0.0, 0.0, 0.0])
    assert np.array_equal(b.last_rotor_cmd, a.last_rotor_cmd + [30.0, 0.0, 0.0, 0.0])
    ua, ub = a.step(0.0, x), b.step(0.0, x)
    assert ub.U[[0, 3]] == pytest.approx(ua.U[[0, 3]], rel=1e-12)   # U1, U4 have no Omega
    assert ua.U[1] != ub.U[1] and ua.U[2] != ub.U[2]
    assert np.array_equal(a.last_rotor_cmd, ua.rotor_cmd)
    for c in (a, b):
        c.step(DT, x)
        c.reset()
    assert a.integral == b.integral == [0.0] * 6
    assert np.array_equal(a.step(0.0, x).U, controller().step(0.0, x).U)
    assert np.array_equal(b.step(0.0, x).U, controller().step(0.0, x).U)


def test_the_output_is_the_callers_own():
    c = controller()
    first = c.step(0.0, estimate(2))
    rotor_cmd = first.rotor_cmd.copy()
    for array in (first.U, first.rotor_cmd, first.reference, c.last_rotor_cmd):
        array[:] = -1.0
    assert np.array_equal(c.last_rotor_cmd, rotor_cmd)
    second = c.step(DT, estimate(3))
    assert not np.shares_memory(second.rotor_cmd, c.step(2 * DT, estimate(4)).rotor_cmd)
    again = controller()
    again.step(0.0, estimate(2))
    assert np.array_equal(second.U, again.step(DT, estimate(3)).U)


def test_an_estimate_of_another_length_is_refused():
    c = controller()
    for bad in (np.zeros(11), np.zeros((12, 1)), [0.0] * 13):
        with pytest.raises(ValueError, match='x_hat must be a state of 12 numbers'):
            c.step(0.0, bad)
    assert c.integral == [0.0] * 6


@pytest.mark.skipif(jit.DISABLED, reason='NUMBA_DISABLE_JIT: no compiled specializations')
def test_one_compiled_specialization_whatever_the_estimate_type():
    c = controller()
    x = estimate(6)
    for k, x_hat in enumerate((x, x.tolist(), x.astype(np.float32), np.stack([x, x], 1)[:, 0],
                               tuple(x.tolist()))):
        c.step(k * DT, x_hat, None if k % 2 else 0.01)
    assert len(control_step.signatures) == 1, control_step.signatures
