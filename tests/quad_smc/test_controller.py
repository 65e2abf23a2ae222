"""Tests of the sliding mode controller (quad_smc.controller, quad_smc.reference) in closed
loop with the plant, without wind or noise, the true state fed back, on the cores' own
defaults (quad_plant's and quad_smc's default_config).

Step responses run the controller + plant directly (the order of inprocess.fly: sample k ->
controller u_k -> plant integrates to k + 1) from a hover at (0, 0, 5) m with a step
reference, because the configured reference of Section IV always starts at z = 0 and
cannot express "hover, then step". The configured reference (--set controller.reference.*)
is flown through the in-process engine: tests/integration/test_controller_flight.py.

Bounds on overshoot and settling were set from measured values (stated next to each bound)
with margin; the physics behind them is in the comments.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from coreconfig import configure

from quad_plant.dynamics import accelerations
from quad_plant.mixing import gyro_speed
from quad_plant.params import default_config as plant_defaults
from quad_plant.plant import Plant
from quad_smc.controller import SlidingModeController, controller_model, sat
from quad_smc.controller import default_config as controller_defaults
from quad_smc.reference import Reference, ReferencePoint

# No wind, no noise, the true state fed back (closed_loop feeds it itself).
TRUTH_LOOP = ['plant.wind.enabled=false', 'plant.noise.enabled=false', 'controller.feedback=truth']
HOVER_START = ['plant.initial.z_m=5.0', 'plant.initial.xy_halfwidth_m=0']
T_STEP = 1.0
IDX = {'x': 0, 'y': 2, 'z': 4, 'yaw': 10}


class StepReference:
    """Hover at `base` = (x, y, z, yaw), then a step of `size` on one axis at T_STEP."""

    def __init__(self, base, axis=None, size=0.0, t_step=T_STEP):
        self.base, self.axis, self.size, self.t_step = base, axis, size, t_step

    def at(self, t):
        x, y, z, yaw = self.base
        if self.axis and t >= self.t_step:
            x += self.size if self.axis == 'x' else 0.0
            y += self.size if self.axis == 'y' else 0.0
            z += self.size if self.axis == 'z' else 0.0
            yaw += self.size if self.axis == 'yaw' else 0.0
        return ReferencePoint((x, y, z), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), yaw)


def core_config(*sets, case=None) -> dict:
    """The plant's and the controller's defaults, TRUTH_LOOP, then `sets`."""
    return configure(plant_defaults(), controller_defaults(), sets=[*TRUTH_LOOP, *sets],
                     case=case)


def closed_loop(reference, duration_s, *sets, case=None):
    """Plant + controller on the true state; returns t, truth, U, reference (per step)."""
    cfg = core_config(*HOVER_START, *sets, case=case)
    dt = 1.0 / cfg['run']['rate_hz']
    plant = Plant(cfg)
    ctl = SlidingModeController(cfg['controller'], controller_model(cfg), dt)
    ctl.reference = reference
    sample = plant.reset(np.full(4, plant.params.hover_rotor_speed))
    X, U, R = [], [], []
    for k in range(int(round(duration_s / dt))):
        out = ctl.step(k * dt, sample.state)
        X.append(sample.state)
        U.append(out.U)
        R.append(out.reference)
        sample = plant.step(out.rotor_cmd)
        assert sample.violation is None, sample.violation
    return np.arange(len(X)) * dt, np.array(X), np.array(U), np.array(R), cfg


def step_metrics(t, signal, start, size, t_step=T_STEP):
    """Overshoot (fraction of the step), 5 % settling time and final value (fraction)."""
    after = t >= t_step
    tt, y = t[after] - t_step, (signal[after] - start) / size
    outside = np.nonzero(np.abs(y - 1.0) > 0.05)[0]
    settle = tt[outside[-1] + 1] if outside.size else 0.0
    return y.max() - 1.0, settle, y[-1]


def step_run(axis, size, duration_s=12.0, *sets, base=(0.0, 0.0, 5.0, 0.0)):
    return closed_loop(StepReference(base, axis, size), duration_s, *sets)


# --------------------------------------------------------------------------------------
# sat() and the reference
# --------------------------------------------------------------------------------------
def test_sat_boundary_layer():
    assert sat(0.0, 1.0) == 0.0
    assert sat(0.5, 1.0) == 0.5                  # linear inside the layer: s / p
    assert sat(0.1, 0.25) == pytest.approx(0.4)
    assert sat(-0.2, 0.25) == pytest.approx(-0.8)
    assert sat(1.0, 1.0) == 1.0                  # continuous at the edge
    assert sat(-0.25, 0.25) == -1.0
    assert sat(3.0, 1.0) == 1.0                  # saturated outside
    assert sat(-1e9, 1.0) == -1.0
    assert sat(0.3, 0.25) == 1.0
    for s in np.linspace(-3, 3, 61):             # odd and bounded
        assert sat(-s, 0.7) == -sat(s, 0.7)
        assert abs(sat(s, 0.7)) <= 1.0


def test_boundary_layer_must_be_positive():
    """(And at configuration time: tests/quad_bringup/test_config_validation.py.)"""
    cfg = core_config()
    cfg['controller']['boundary_layer'] = [1, 1, 0.0, 1, 1, 1]
    with pytest.raises(ValueError, match='boundary_layer'):
        SlidingModeController(cfg['controller'], controller_model(cfg), 0.005)


def test_reference_values_at_sample_times():
    """Section IV read as (z, x, y): x = y = 1 m until 50 s, z ramps 0 -> 15 m over 0-50 s,
    then 15 -> 5 m over 50-90 s while x, y are back at 0; yaw 0."""
    ref = Reference(controller_defaults()['controller']['reference'])
    expected = {  # t: (x, y, z, zdot)
        0.0: (1.0, 1.0, 0.0, 15.0 / 50.0),
        25.0: (1.0, 1.0, 7.5, 0.3),
        50.0: (0.0, 0.0, 15.0, -10.0 / 40.0),
        70.0: (0.0, 0.0, 10.0, -0.25),
        95.0: (0.0, 0.0, 5.0, 0.0),
    }
    for t, (x, y, z, zd) in expected.items():
        r = ref.at(t)
        assert r.position == pytest.approx((x, y, z), abs=1e-12), t
        assert r.velocity == pytest.approx((0.0, 0.0, zd), abs=1e-12), t
        assert r.acceleration == (0.0, 0.0, 0.0)
        assert (r.yaw, r.yaw_rate, r.yaw_acceleration) == (0.0, 0.0, 0.0)
    # The waypoint (z, x, y) = (15, 1, 1) just before 50 s.
    assert ref.at(49.999).position == pytest.approx((1.0, 1.0, 15.0), abs=1e-3)


# --------------------------------------------------------------------------------------
# Closed-loop step responses
# --------------------------------------------------------------------------------------
def test_altitude_step():
    t, X, U, _, _ = step_run('z', 1.0, 10.0)
    overshoot, settle, final = step_metrics(t, X[:, 4], 5.0, 1.0)
    # Measured: overshoot 36.3 %, 5 % settling 2.44 s, rise (10-90 %) 0.41 s. In the boundary
    # layer the loop is e'' + 9.25 e' + 25.9 e + 28.9 int(e) = 0 (Table 3: kp5 = 5.25,
    # kd5 = 3.75, ks5 = 5.5) plus 25 ms delay and 20 ms lag: lightly damped, so a large
    # overshoot is the expected behaviour of these gains, not a defect.
    assert 0.25 < overshoot < 0.45
    assert settle < 3.0
    assert final == pytest.approx(1.0, abs=1e-3)
    # A pure altitude step leaves x, y and the attitude exactly alone (symmetric rotors).
    assert np.abs(X[:, [0, 2, 6, 8, 10]]).max() < 1e-9
    # Hover before the step and after settling: U1 = m g within 1 % (measured 1e-14).
    mg = 0.65 * 9.81
    np.testing.assert_allclose(U[(t > 0.5) & (t < T_STEP), 0], mg, rtol=0.01)
    np.testing.assert_allclose(U[t > 8.0, 0], mg, rtol=0.01)


@pytest.mark.parametrize('axis', ['x', 'y'])
@pytest.mark.parametrize('yaw', [0.0, 0.7])
def test_horizontal_step(axis, yaw):
    """The x-y loop turns a_x, a_y into phi_d, theta_d through psi_d; at yaw 0.7 rad a step
    on x (y) must still move only x (y): checks the rotation against the plant's xdd, ydd."""
    t_step = 4.0 if yaw else T_STEP                 # first settle the initial yaw step
    ref = StepReference((0.0, 0.0, 5.0, yaw), axis, 1.0, t_step)
    t, X, U, R, cfg = closed_loop(ref, t_step + 11.0)
    i, j = IDX[axis], IDX['y' if axis == 'x' else 'x']
    overshoot, settle, final = step_metrics(t, X[:, i], 0.0, 1.0, t_step)
    # Measured (yaw 0 / 0.7): x overshoot 1.24 / 1.24 %, settling 3.20 / 3.18 s;
    # y overshoot 0.29 / 0.29 %, settling 3.35 / 3.37 s. The 1 m step saturates the tilt
    # command at max_tilt_rad = 0.4 (max |theta| 0.43 rad); kp_x = 0.01 leaves a slow tail
    # (x = 1.011 m 11 s after the step).
    assert overshoot < 0.05
    assert settle < 4.0
    assert final == pytest.approx(1.0, abs=0.03)
    after = t >= t_step
    assert np.abs(X[after, j]).max() < 0.02                  # measured 0.5 / 4.9 mm
    assert np.abs(X[after, 4] - 5.0).max() < 0.02            # measured 4.5 mm
    assert np.abs(X[after, 10] - yaw).max() < 0.01           # measured 1.2 / 0.2 mrad
    tilt = np.arccos(np.cos(R[:, 6]) * np.cos(R[:, 8]))
    assert tilt.max() <= cfg['controller']['max_tilt_rad'] + 1e-12


def test_yaw_step_and_no_roll_pitch_coupling():
    t, X, U, _, _ = step_run('yaw', 0.5, 6.0)
    overshoot, settle, final = step_metrics(t, X[:, 10], 0.0, 0.5)
    # Measured: overshoot 3.3e-5 (0.003 %), 5 % settling 1.50 s, rise 1.0 s. The sliding
    # surface s = e' + 2.5 e (kd11 = 2.5) is approached without overshoot.
    assert overshoot < 0.01
    assert settle < 2.0
    assert final == pytest.approx(1.0, abs=1e-3)
    # Yaw torque is the d-weighted rotor-pair difference: roll and pitch stay untouched
    # (measured exactly 0) and so do x, y; z dips by 0.49 mm.
    assert np.abs(X[:, [6, 7, 8, 9]]).max() < 1e-6
    assert np.abs(X[:, [0, 2]]).max() < 1e-6
    assert np.abs(X[:, 4] - 5.0).max() < 2e-3
    np.testing.assert_allclose(U[t > 4.0, 0], 0.65 * 9.81, rtol=0.01)


def test_yaw_torque_over_l_is_more_aggressive():
    """eq. (36) divides U4 by l too; the plant applies psi'' = U4 / Iz (eq. 1). With the
    literal /l the yaw loop gain is 1/l = 3.85 times the consistent one: the initial yaw
    torque is 3.85x (rotors saturate for a 0.5 rad step) and the yaw starts much faster.
    In the boundary layer the loop is e'' + G (kd + ks) e' + G (kp + ks kd) e = 0: poles
    -2.5, -5 for G = 1, but -1.78, -27 for G = 3.85, so the 5 % settling is *slower*
    (1.75 s vs 1.50 s): more aggressive, not better."""
    runs = {}
    for over_l in (False, True):
        runs[over_l] = step_run('yaw', 0.5, 4.0, f'controller.yaw_torque_over_l={str(over_l).lower()}')
    t = runs[False][0]
    k = lambda s: int(round((T_STEP + s) * 200))
    psi_def, psi_lit = runs[False][1][:, 10], runs[True][1][:, 10]
    # Measured at 0.1 / 0.2 s after the step: 0.0085 / 0.057 rad (default) vs 0.0278 / 0.130.
    assert psi_lit[k(0.1)] > 2.0 * psi_def[k(0.1)]
    assert psi_lit[k(0.2)] > 1.5 * psi_def[k(0.2)]
    # Peak yaw rate: 0.72 vs 1.18 rad/s; peak |U4|: 0.065 vs 0.201 N m (saturated).
    assert runs[True][1][:, 11].max() > 1.3 * runs[False][1][:, 11].max()
    assert np.abs(runs[True][2][:, 3]).max() > 2.5 * np.abs(runs[False][2][:, 3]).max()
    # Both settle; the literal one more slowly (1.745 s vs 1.495 s).
    _, settle_def, _ = step_metrics(t, psi_def, 0.0, 0.5)
    _, settle_lit, _ = step_metrics(t, psi_lit, 0.0, 0.5)
    assert settle_def < 2.0 and settle_lit < 2.5
    assert settle_lit > settle_def
    # Rotor saturation in the literal case disturbs z more (6.6 mm vs 0.49 mm).
    assert np.abs(runs[True][1][:, 4] - 5.0).max() > np.abs(runs[False][1][:, 4] - 5.0).max()


def test_yaw_torque_over_l_scales_an_unsaturated_command_by_one_over_l():
    """A 0.05 rad step saturates no rotor: the first U4 after the step differs by 1/l."""
    peaks = []
    for over_l in ('false', 'true'):
        t, X, U, _, cfg = step_run('yaw', 0.05, 1.5, f'controller.yaw_torque_over_l={over_l}')
        peaks.append(np.abs(U[:, 3]).max())
    l = cfg['vehicle']['arm_length']
    assert peaks[1] / peaks[0] == pytest.approx(1.0 / l, rel=1e-3)


# --------------------------------------------------------------------------------------
# Plant and controller agree on the torque scaling
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize('over_l', [False, True])
def test_plant_realises_the_commanded_angular_accelerations(over_l):
    """At zero body rates the plant's phi'', theta'', psi'' under the controller's U must be
    exactly the accelerations the sliding mode law asks for: kd ed + ks sat(s) + kp e
    (with /l on U2, U3 matching the plant's l U2, l U3 torques). With the literal /l on U4,
    psi'' is that demand divided by l."""
    cfg = core_config(f'controller.yaw_torque_over_l={str(over_l).lower()}')
    c = cfg['controller']
    dt = 1.0 / cfg['run']['rate_hz']
    model = controller_model(cfg)
    ctl = SlidingModeController(c, model, dt)
    ctl.reference = StepReference((0.0, 0.0, 5.0, 0.0))
    x = np.zeros(12)
    x[4], x[6], x[8], x[10] = 5.0, 0.1, -0.05, 0.2
    out = ctl.step(0.0, x)
    # Position at the reference: phi_d = theta_d = 0 and their filtered derivatives 0.
    assert out.reference[[6, 7, 8, 9]] == pytest.approx([0, 0, 0, 0], abs=1e-15)

    def demand(ch, e):  # ed = 0; integral after one step = e dt
        s = c['kd'][ch] * e + c['kp'][ch] * e * dt
        return c['ks'][ch] * sat(s, c['boundary_layer'][ch]) + c['kp'][ch] * e

    want = np.array([demand(3, -0.1), demand(4, 0.05), demand(5, -0.2)])
    acc = accelerations(x, *out.U, gyro_speed(out.rotor_cmd), model)
    np.testing.assert_allclose(acc[3:5], want[:2], rtol=1e-9)
    l = cfg['vehicle']['arm_length']
    assert acc[5] == pytest.approx(want[2] / l if over_l else want[2], rel=1e-9)
    # U1 compensates the tilt: no vertical acceleration, and no horizontal demand.
    assert acc[2] == pytest.approx(0.0, abs=1e-9)
    assert out.U[0] == pytest.approx(model.mass * model.gravity
                                     / (math.cos(0.1) * math.cos(0.05)), rel=1e-9)


@pytest.mark.parametrize('case', ['B', 'C'])
def test_hover_thrust_with_case_model(case):
    """controller.model=case: the controller knows the plant; hover U1 = m_case g."""
    t, X, U, _, cfg = closed_loop(StepReference((0.0, 0.0, 5.0, 0.0)), 4.0,
                                  'controller.model=case', case=case)
    c = cfg['vehicle']['cases'][case]
    mg = c['mass'] * cfg['vehicle']['gravity']
    np.testing.assert_allclose(U[t > 1.0, 0], mg, rtol=0.01)    # measured: exact to 1e-6
    assert np.abs(X[:, 4] - 5.0).max() < 0.01


def test_nominal_model_in_case_c_settles_below_reference():
    """paper-decisions: with the nominal (case A) m and b in the controller and case C in the
    plant, thrust b_C/b_A U1 must carry m_C g, so m_A (g + kp5 e + ks5 sat) = m_C g b_A/b_C;
    the integral in s5 drives sat -> 1: e = ((m_C g b_A / b_C) / m_A - g - ks5) / kp5."""
    t, X, U, _, cfg = closed_loop(StepReference((0.0, 0.0, 5.0, 0.0)), 12.0, case='C')
    v = cfg['vehicle']
    A, C = v['cases']['A'], v['cases']['C']
    g = v['gravity']
    kp5, ks5 = cfg['controller']['kp'][2], cfg['controller']['ks'][2]
    e_ss = ((C['mass'] * g * A['b'] / C['b']) / A['mass'] - g - ks5) / kp5     # 2.26 m
    assert e_ss == pytest.approx(2.26, abs=0.01)
    assert 5.0 - X[-1, 4] == pytest.approx(e_ss, abs=0.02)


# --------------------------------------------------------------------------------------
# Tilt limit
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize('max_tilt', [0.4, 0.25])
def test_combined_tilt_command_never_exceeds_limit(max_tilt):
    cfg = core_config(f'controller.max_tilt_rad={max_tilt}')
    dt = 1.0 / cfg['run']['rate_hz']
    model = controller_model(cfg)
    rng = np.random.default_rng(7)
    tilts = []
    for _ in range(300):
        ctl = SlidingModeController(cfg['controller'], model, dt)
        yaw_d = rng.uniform(-math.pi, math.pi)
        ctl.reference = StepReference((rng.uniform(-20, 20), rng.uniform(-20, 20),
                                       rng.uniform(0, 20), yaw_d))
        x = np.zeros(12)
        x[[0, 2, 4]] = rng.uniform(-20, 20, 3)
        x[[1, 3, 5]] = rng.uniform(-5, 5, 3)
        x[[6, 8]] = rng.uniform(-0.5, 0.5, 2)
        x[10] = rng.uniform(-math.pi, math.pi)
        for k in range(3):
            out = ctl.step(k * dt, x)
            phi_d, theta_d = out.reference[6], out.reference[8]
            tilts.append(math.acos(math.cos(phi_d) * math.cos(theta_d)))
    tilts = np.array(tilts)
    # Clipping each angle to the limit separately would allow acos(cos^2 0.4) = 0.56 rad.
    assert tilts.max() <= max_tilt + 1e-12
    assert tilts.max() > max_tilt - 1e-9            # the limit is reached (large errors)

    # In closed loop: a 10 m diagonal step (x + 10, y - 10) at yaw 0.5 rad.
    class Diagonal(StepReference):
        def at(self, t):
            r = super().at(t)
            return r if t < T_STEP else ReferencePoint((10.0, -10.0, 5.0), r.velocity,
                                                       r.acceleration, r.yaw)

    t, X, U, R, _ = closed_loop(Diagonal((0.0, 0.0, 5.0, 0.5)), 4.0,
                                f'controller.max_tilt_rad={max_tilt}')
    tilt = np.arccos(np.cos(R[:, 6]) * np.cos(R[:, 8]))
    assert tilt.max() <= max_tilt + 1e-12
    assert tilt.max() > max_tilt - 1e-6


def test_a_step_over_skipped_steps_advances_integrators_and_filters_by_the_gap():
    """Realtime skips stale steps (docs/protocol.md "Realtime"): step(t, x, dt) integrates
    over dt; dt = the configured step is exactly the default step."""
    from quad_bringup.config import default_config
    from quad_smc.controller import SlidingModeController, controller_model
    cfg = default_config()
    a, b, c = (SlidingModeController(cfg['controller'], controller_model(cfg), 0.005)
               for _ in range(3))
    x_hat = np.zeros(12)
    x_hat[[0, 2, 6]] = 0.2, -0.1, 0.05
    for k in range(4):
        ua = a.step(k * 0.005, x_hat)
        ub = b.step(k * 0.005, x_hat, 0.005)
        assert np.array_equal(ua.U, ub.U) and a.integral == b.integral
    c.step(0.0, x_hat)
    uc = c.step(0.015, x_hat, 0.015)   # steps 1, 2 skipped
    # constant errors integrate exactly over the gap; the attitude ones nearly (the desired
    # angles' filters step once, over 3 dt); z's ramp error by the rectangle rule
    assert c.integral[0:2] == pytest.approx(a.integral[0:2], rel=1e-12)
    assert c.integral[3:5] == pytest.approx(a.integral[3:5], rel=0.01)
    assert uc.U == pytest.approx(ua.U, rel=0.02, abs=1e-9)
