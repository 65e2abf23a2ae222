"""Realtime gaps without ROS: an observer node that fell behind steps its core once over the
steps it skipped (quad_observers.host.ObserverHost.step's `gap`: dt * gap up to
run.realtime.max_gap_steps, a reset from y_k beyond) and picks its inputs by the realtime
rule (quad_observers.host.LatestInputs: the newest control stamped at or before t_{j-1},
hover if none; the gap; the stale steps). docs/protocol.md "Realtime".

The built-in cores are replayed open loop on the golden flights (tests/data/golden: case A
5 s, case B 3 s, 200 Hz) at every step, every 2nd and every 3rd step, against the flights'
true states. Measured when this test was written, RMSE of the position (x, y, z) and angle
(phi, theta, psi) estimates over the steps taken, m / rad:

    case  core    every step       every 2nd        every 3rd
    A     smo     0.0737 / 0.0679  0.0747 / 0.0686  0.0754 / 0.0689
    A     mlnn    0.0750 / 0.0853  0.0761 / 0.0840  0.0773 / 0.0830
    A     shlnn   0.0745 / 0.0745  0.0759 / 0.0730  0.0774 / 0.0724
    A     ekf     0.0169 / 0.0307  0.0169 / 0.0308  0.1785 / 0.2358
    B     smo     0.1708 / 0.3882  0.1713 / 0.3884  0.1717 / 0.3867
    B     mlnn    0.0888 / 0.0542  0.0897 / 0.0551  0.0914 / 0.0552
    B     shlnn   0.0904 / 0.0702  0.0913 / 0.0709  0.0930 / 0.0710
    B     ekf     0.0214 / 0.0398  0.0214 / 0.0398  0.1604 / 0.1642

Every core stays within 1.04x of its full-rate error where it works: the bound is 1.2x.
The EKF renews its held-noise states at the graph steps k with k % hold_steps == 0
(sensor.hold_s = 0.1 s: every 20 steps), k = start_step + its steps since reset (ekf.py);
the host advances start_step by the steps skipped, so k stays the graph step, but a skipped
step that was a renewal step is never renewed: every 3rd step skips two of every three
renewals, and one skipped renewal step degrades it for the rest of the flight (measured,
position RMSE from 0.1 s after the skipped step: step 100 skipped 0.067 m (A), 0.086 m (B);
step 101 skipped 0.0084 m, 0.0104 m). With such a renewal (tried on a patched copy) every
3rd step gave 0.0172 / 0.0308 (A), 0.0218 / 0.0399 (B), and step 100 skipped 0.0084 m,
0.0105 m.
Those are expected failures (strict) until ekf.py renews when a hold boundary lies in
(k_prev, k]; its estimates are still checked finite and bounded (0.5 m, 0.5 rad).
"""
from __future__ import annotations

import functools
import math
import types

import numpy as np
import pytest
from goldenutil import CASES, TOLERANCE, load_case

from quad_observers.host import LatestInputs, ObserverHost
from quad_observers.registry import load_class, observer_config
from quad_plant.mixing import mix
from quad_plant.params import initial_rotor_speeds, vehicle_params

OBSERVERS = ('smo', 'mlnn', 'shlnn', 'ekf')
KINDS = ('late', 'nan', 'bad_input', 'observer', 'duplicate')
POSITIONS, ANGLES = [0, 2, 4], [6, 8, 10]
RATIO = 1.2                 # gap RMSE / full-rate RMSE (measured <= 1.04 for smo, mlnn, shlnn)
SANE_RMSE = 0.5             # m, rad: every core with gaps (measured <= 0.25)


def make_host(cfg, name, max_gap_steps=20):
    dt = 1.0 / float(cfg['run']['rate_hz'])
    hover = mix(initial_rotor_speeds(cfg), vehicle_params(cfg['vehicle']))
    return ObserverHost(load_class(name)(observer_config(cfg, name), dt), hover, dt, KINDS,
                        max_gap_steps=max_gap_steps)


@functools.lru_cache(maxsize=None)
def replay(case: str, name: str, every: int):
    """(steps taken, estimates, true states) of `name` stepped at every `every`th step of the
    golden flight with gap = every, on y_k and u_{k-1}."""
    cfg, golden = load_case(case)
    y, u_prev = golden['observer_y'], golden['observer_u_prev']
    host = make_host(cfg, name)
    steps, estimates = [], []
    for k in range(0, len(y), every):
        result = host.step(k, y[k], u_prev[k], gap=1 if k == 0 else every)
        assert result.done and result.reports() == [], (name, k, result.reports())
        steps.append(k)
        estimates.append(result.estimate)
    steps = np.array(steps)
    return steps, np.array(estimates), golden['plant_state'][steps]


def rmse(case, name, every):
    _, estimates, truth = replay(case, name, every)
    error = estimates - truth
    return (math.sqrt(np.mean(error[:, POSITIONS] ** 2)),
            math.sqrt(np.mean(error[:, ANGLES] ** 2)))


@pytest.mark.parametrize('every', [2, 3])
@pytest.mark.parametrize('case', CASES)
@pytest.mark.parametrize('name', OBSERVERS)
def test_with_gaps_the_estimates_stay_finite_and_bounded(name, case, every):
    steps, estimates, _ = replay(case, name, every)
    n = len(load_case(case)[1]['observer_y'])
    assert np.array_equal(steps, np.arange(0, n, every)) and np.all(np.isfinite(estimates))
    position, angle = rmse(case, name, every)
    assert position < SANE_RMSE and angle < SANE_RMSE, (position, angle)


@pytest.mark.parametrize('name, every', [
    *[(name, every) for name in ('smo', 'mlnn', 'shlnn') for every in (2, 3)],
    ('ekf', 2), ('ekf', 3)])
@pytest.mark.parametrize('case', CASES)
def test_with_gaps_the_error_stays_comparable_to_the_full_rate_one(name, case, every):
    full_position, full_angle = rmse(case, name, 1)
    position, angle = rmse(case, name, every)
    assert position <= RATIO * full_position, (position, full_position)
    assert angle <= RATIO * full_angle, (angle, full_angle)


def skipping(case: str, skipped: int):
    """The EKF's position RMSE from 0.1 s after step `skipped`, which it skipped."""
    cfg, golden = load_case(case)
    y, u_prev = golden['observer_y'], golden['observer_u_prev']
    host = make_host(cfg, 'ekf')
    steps, estimates, last = [], [], None
    for k in range(len(y)):
        if k != skipped:
            result = host.step(k, y[k], u_prev[k], gap=1 if last is None else k - last)
            steps.append(k)
            estimates.append(result.estimate)
            last = k
    steps = np.array(steps)
    error = (np.array(estimates) - golden['plant_state'][steps])[steps >= skipped + 20]
    return math.sqrt(np.mean(error[:, POSITIONS] ** 2))


@pytest.mark.parametrize('case', CASES)
def test_the_ekf_keeps_its_noise_hold_phase_over_a_skipped_step(case):
    """start_step + the EKF's steps stays the graph step (measured: 0.0084 m (A), 0.0104 m
    (B) from 0.1 s after step 101 skipped; 0.0169 m, 0.0214 m over the whole flight)."""
    full = rmse(case, 'ekf', 1)[0]
    assert skipping(case, 101) <= RATIO * full


@pytest.mark.parametrize('case', CASES)
def test_the_ekf_renews_its_noise_states_over_a_skipped_renewal_step(case):
    """Step 100 (a hold boundary) skipped: the renewal happens at the next step taken (before
    ekf.py renewed over gaps, measured 0.067 m (A), 0.086 m (B) after it, 8x the full rate)."""
    full = rmse(case, 'ekf', 1)[0]
    assert skipping(case, 100) <= RATIO * full


@pytest.mark.parametrize('name', OBSERVERS)
def test_gap_one_gives_the_lockstep_floats(name):
    """gap=1 (explicit, and whatever max_gap_steps) is the lockstep call bit for bit (and
    the lockstep call the golden data, within the golden tolerance)."""
    cfg, golden = load_case('A')
    y, u_prev = golden['observer_y'][:400], golden['observer_u_prev'][:400]
    plain, explicit = make_host(cfg, name), make_host(cfg, name, max_gap_steps=1)
    for k in range(len(y)):
        a = plain.step(k, y[k], u_prev[k])
        b = explicit.step(k, y[k], u_prev[k], gap=1)
        assert np.array_equal(a.estimate, b.estimate) and a.reports() == b.reports() == []
        expected = golden[f'observer_{name}'][k]          # the golden tests' tolerance
        assert np.all(np.abs(a.estimate - expected)
                      <= TOLERANCE * np.maximum(1.0, np.abs(expected))), (name, k)


@pytest.mark.parametrize('name', OBSERVERS)
def test_a_gap_beyond_max_gap_steps_resets_the_core_from_y(name):
    cfg, golden = load_case('A')
    y, u_prev = golden['observer_y'], golden['observer_u_prev']
    host = make_host(cfg, name)
    for k in range(300):
        host.step(k, y[k], u_prev[k])
    k = 299 + 20                                    # a gap of max_gap_steps: one long step
    result = host.step(k, y[k], u_prev[k], gap=20)
    assert result.reports() == [] and np.all(np.isfinite(result.estimate))
    k += 21                                         # beyond: reset from y_k
    result = host.step(k, y[k], u_prev[k], gap=21)
    assert result.done and result.reports() == [(
        'late', f'step {k}: 20 steps skipped (a gap of 21 steps, more than '
                'run.realtime.max_gap_steps = 20): the core was reset from y_k')]
    assert np.all(np.isfinite(result.estimate))
    # measured: the positions and angles are y_k exactly (zero rates, zero output error)
    assert np.max(np.abs(result.estimate[0::2] - y[k])) <= 1e-6
    assert host.core.start_step == k
    for j in range(k + 1, k + 200):                 # and it goes on from there
        result = host.step(j, y[j], u_prev[j])
        assert result.reports() == [] and np.all(np.isfinite(result.estimate))


# -- LatestInputs: the realtime input rule ------------------------------------------------
HOVER = np.array([14.7, 0.0, 0.0, 0.0])


def u_of(i):
    return np.array([15.0, 0.1, 0.2, 0.3]) + i


def test_no_control_heard_or_step_zero_gives_hover():
    inputs = LatestInputs(HOVER)
    assert np.array_equal(inputs.control_for(0), HOVER)
    assert np.array_equal(inputs.control_for(5), HOVER)            # none heard
    inputs.put_control(0, u_of(0))
    assert np.array_equal(inputs.control_for(0), HOVER)            # u_{-1} is hover
    assert np.array_equal(inputs.control_for(1), u_of(0))
    inputs.put_control(-1, u_of(-1))                               # (a stamp before t_0)
    assert np.array_equal(inputs.control_for(0), HOVER)
    assert inputs.control_for(5) is not inputs.controls[0]         # a copy
    assert np.array_equal(inputs.hover, HOVER) and inputs.control_for(0) is not inputs.hover


def test_the_newest_control_stamped_at_or_before_the_previous_step():
    inputs = LatestInputs(HOVER)
    for i in (3, 1, 7, 2):                                         # out of order
        assert inputs.put_control(i, u_of(i))
    assert np.array_equal(inputs.control_for(2), u_of(1))
    assert np.array_equal(inputs.control_for(3), u_of(2))          # 2 came after 7
    assert np.array_equal(inputs.control_for(4), u_of(3))          # u_3 = u_{j-1}
    assert np.array_equal(inputs.control_for(7), u_of(3))          # held, as the plant does
    assert np.array_equal(inputs.control_for(8), u_of(7))          # never a newer one than j-1
    assert not inputs.put_control(3, u_of(30))                     # the first wins
    assert np.array_equal(inputs.control_for(4), u_of(3))


def test_gap_and_stale_steps():
    inputs = LatestInputs(HOVER)
    assert inputs.gap(4) == 1 and inputs.last_step is None         # the first step: 1
    inputs.taken(4)
    assert inputs.stale_steps == 0 and inputs.last_step == 4
    assert inputs.gap(5) == 1
    inputs.taken(5)
    assert inputs.gap(8) == 3                                      # 6 and 7 skipped
    inputs.taken(8)
    assert inputs.stale_steps == 2
    assert inputs.gap(8) is None and inputs.gap(6) is None         # not stepped
    assert inputs.old_inputs == 2 and inputs.stale_steps == 2
    assert inputs.gap(40) == 32                                    # (the host resets beyond
    inputs.taken(40)                                               #  max_gap_steps)
    assert inputs.stale_steps == 2 + 31 and inputs.last_step == 40


def test_controls_older_than_the_one_used_are_forgotten():
    inputs = LatestInputs(HOVER, capacity=4)
    for i in range(10):
        inputs.put_control(i, u_of(i))
    assert sorted(inputs.controls) == [6, 7, 8, 9]                 # capacity: oldest dropped
    assert np.array_equal(inputs.control_for(9), u_of(8))
    inputs.taken(9)
    assert sorted(inputs.controls) == [8, 9]                       # u_8 may be used again
    assert inputs.put_control(5, u_of(5)) and 5 not in inputs.controls   # too old: dropped
    assert np.array_equal(inputs.control_for(10), u_of(9))
    assert np.array_equal(inputs.control_for(12), u_of(9))
    with pytest.raises(ValueError, match='capacity'):
        LatestInputs(HOVER, capacity=0)


# -- the node's realtime flow, without ROS ------------------------------------------------
class Holding:
    """Holds the measurement; records (y, u_prev, dt) and resets."""

    def __init__(self):
        self.calls = []

    def reset(self, y0, u0):
        self.calls.append(('reset', y0.copy(), u0.copy()))

    def step(self, y, u_prev, dt):
        self.calls.append(('step', y.copy(), u_prev.copy(), dt))
        x = np.zeros(12)
        x[0::2] = y
        return x


def realtime_node(core, rate_hz=200.0):
    """An object with ObserverNode's (and QuadNode's) realtime methods and the state they
    use, as ObserverNode.__init__ builds it in realtime, with recording publishers."""
    from quad_msgs_py.faults import FaultState
    from quad_msgs_py.quadnode import QuadNode
    from quad_observers.node import ObserverNode

    class Node:
        step_of = QuadNode.step_of
        stamp_of_msg = QuadNode.stamp_of_msg
        decode = QuadNode.decode
        on_measurement = ObserverNode.on_measurement
        on_control = ObserverNode.on_control
        on_truth = ObserverNode.on_truth
        step_now = ObserverNode.step_now
        publish = ObserverNode.publish
        on_joined = ObserverNode.on_joined
        health_due = QuadNode.health_due
        fault_step = QuadNode.fault_step

        def event(self, kind, detail, stamp_ns=None):
            self.events.append((kind, detail, stamp_ns))

        def health(self, stamp_ns, values):
            self.healths.append((stamp_ns, values))

    node = Node()
    node.observer_name = 'obs'
    node.rate_hz = rate_hz
    node.realtime = True
    node.joining = False
    node.heard = set()
    node.host = ObserverHost(core, HOVER, 1.0 / rate_hz, KINDS, max_gap_steps=20)
    node.latest = LatestInputs(node.host.hover)
    node.pending = None
    node._next_health_step = None
    node._health_phase = 0                              # (the whole second, as in lockstep)
    node.next_step = None
    node.last_y = node.last_u = None
    node._last_stamp_ns = 0
    node.faults = FaultState([], rate_hz)               # (none injected)
    node.events, node.healths, node.estimates = [], [], []
    node.pub_estimate = types.SimpleNamespace(publish=node.estimates.append)
    return node


def test_a_realtime_observer_node_steps_each_newest_measurement_at_once():
    """ObserverNode's realtime path: no waiting for u_{j-1}, LatestInputs' control and gap,
    the estimate stamped t_j, stale steps counted and in the health of the first step at or
    after each whole second; an old measurement is not stepped."""
    from quad_msgs_py import convert as C
    from quad_msgs_py import wire as W
    core = Holding()
    node = realtime_node(core)
    rate = 200.0

    def y_of(j):                                         # small angles (sent as a quaternion)
        return np.r_[np.arange(3.0) + j, 1e-3 * (np.arange(3.0) + j)]

    def measurement(j):
        node.on_measurement(W.encode_measurement(y_of(j), C.stamp_ns(j, rate), np.ones(6)))

    def control(i):
        node.on_control(W.encode_control(u_of(i), C.stamp_ns(i, rate)))

    measurement(0)                                       # step 0: reset, hover
    assert [c[0] for c in core.calls] == ['reset', 'step']
    assert np.array_equal(core.calls[1][2], HOVER) and core.calls[1][3] == 1.0 / rate
    measurement(1)                                       # u_0 not heard yet: hover, no wait
    assert np.array_equal(core.calls[-1][2], HOVER) and core.calls[-1][3] == 1.0 / rate
    control(1)
    control(0)                                           # late and out of order
    measurement(4)                                       # 2, 3 skipped: one step of 3 dt
    assert np.array_equal(core.calls[-1][2], u_of(1)) and core.calls[-1][3] == 3 / rate
    measurement(3)                                       # older than the last step: ignored
    measurement(4)                                       # a second y_4: a duplicate
    assert len(core.calls) == 4 and node.latest.old_inputs == 2
    assert node.events == [('duplicate', f'second measurement stamped '
                            f'{C.stamp_ns(4, rate)} ns ignored', C.stamp_ns(4, rate))]
    control(4)
    measurement(5)
    assert core.calls[-1][3] == 1.0 / rate and np.array_equal(core.calls[-1][2], u_of(4))
    measurement(150)                # more than max_gap_steps (20) since step 5: reset from y_150
    assert [c[0] for c in core.calls[-2:]] == ['reset', 'step'] and core.calls[-1][3] == 1 / rate
    assert np.allclose(core.calls[-2][1], y_of(150), rtol=0, atol=1e-12)
    assert node.events[-1] == ('late', 'step 150: 144 steps skipped (a gap of 145 steps, more '
                               'than run.realtime.max_gap_steps = 20): the core was reset from '
                               'y_k', C.stamp_ns(150, rate))
    measurement(160)
    measurement(180)                                     # a gap of max_gap_steps: one step
    assert [c[0] for c in core.calls[-2:]] == ['step', 'step']
    assert core.calls[-2][3] == 10 / rate and core.calls[-1][3] == 20 / rate
    measurement(199)
    assert len(node.healths) == 1                        # (step 0's)
    measurement(203)                                     # step 200 skipped: the health at 203
    assert core.calls[-1][0] == 'step' and core.calls[-1][3] == 4 / rate
    taken = (0, 1, 4, 5, 150, 160, 180, 199, 203)
    assert [C.raw_stamp_ns(e) for e in node.estimates] == [C.stamp_ns(j, rate) for j in taken]
    assert all(np.allclose(W.decode_odometry(e)[0::2], y_of(j), rtol=0, atol=1e-12)
               for e, j in zip(node.estimates, taken))
    stale = 2 + 144 + 9 + 19 + 18 + 3
    assert node.latest.stale_steps == stale
    assert [(s, v['step'], v['stale_steps'], v['old_inputs']) for s, v in node.healths] == [
        (C.stamp_ns(0, rate), 0, 0, 0), (C.stamp_ns(203, rate), 203, stale, 2)]
    assert len(node.events) == 2


def test_a_realtime_truth_oracle_counts_its_gaps():
    from quad_msgs_py import convert as C
    from quad_msgs_py import wire as W
    from quad_observers.truth import TruthOracle
    node = realtime_node(TruthOracle({}, 1.0 / 200))
    for j in (0, 1, 2, 6, 5, 250):
        node.on_truth(W.encode_odometry(np.full(12, float(j)), C.stamp_ns(j, 200.0)))
    assert [C.raw_stamp_ns(e) for e in node.estimates] == [
        C.stamp_ns(j, 200.0) for j in (0, 1, 2, 6, 250)]
    assert node.latest.stale_steps == 3 + 243 and node.latest.old_inputs == 1
    assert [v['step'] for _, v in node.healths] == [0, 250]
    assert node.healths[-1][1]['stale_steps'] == 246 and node.events == []


def test_a_realtime_observer_joining_starts_at_k0_with_the_newest_measurement():
    from quad_msgs_py import convert as C
    from quad_msgs_py import sync as M
    from quad_msgs_py import wire as W
    core = Holding()
    node = realtime_node(core)
    node.joining = True

    def measurement(j):
        node.on_measurement(W.encode_measurement(np.r_[np.arange(3.0) + j, np.zeros(3)],
                                                 C.stamp_ns(j, 200.0), np.ones(6)))

    node.on_control(W.encode_control(u_of(48), C.stamp_ns(48, 200.0)))
    measurement(49)
    measurement(50)                                      # k0 not known yet: held back
    assert core.calls == [] and node.pending is not None
    node.on_joined({'name': 'obs', 'action': M.JOINED, 'step': 50})
    assert [c[0] for c in core.calls] == ['reset', 'step'] and core.start_step == 50
    assert np.array_equal(core.calls[0][2], u_of(48))    # the newest u stamped <= t_49
    measurement(52)
    assert core.calls[-1][3] == 2 / 200.0 and node.latest.stale_steps == 1
    assert [C.raw_stamp_ns(e) for e in node.estimates] == [C.stamp_ns(50, 200.0),
                                                           C.stamp_ns(52, 200.0)]
    assert node.healths == []                            # the first at step 200


def test_a_realtime_observer_joining_ignores_measurements_before_k0():
    from quad_msgs_py import convert as C
    from quad_msgs_py import sync as M
    from quad_msgs_py import wire as W
    core = Holding()
    node = realtime_node(core)
    node.joining = True
    node.on_measurement(W.encode_measurement(np.zeros(6), C.stamp_ns(40, 200.0), np.ones(6)))
    node.on_joined({'name': 'obs', 'action': M.JOINED, 'step': 45})
    assert core.calls == []
    node.on_measurement(W.encode_measurement(np.zeros(6), C.stamp_ns(44, 200.0), np.ones(6)))
    assert core.calls == []
    node.on_measurement(W.encode_measurement(np.zeros(6), C.stamp_ns(46, 200.0), np.ones(6)))
    assert [c[0] for c in core.calls] == ['reset', 'step'] and core.start_step == 46
    assert np.array_equal(core.calls[0][2], HOVER) and node.latest.stale_steps == 0
