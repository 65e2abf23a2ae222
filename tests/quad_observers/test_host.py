"""Hosting an observer core (quad_observers.host.ObserverHost) without ROS: the reset at the
first step, u_{k-1}, the non-finite guard, the core's events, copies of the inputs, the
truth oracle (docs/protocol.md "One step k", "Faults")."""
from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from quad_observers.base import Observer
from quad_observers.host import ObserverHost
from quad_observers.truth import TruthOracle

KINDS = ('timeout', 'fallback', 'nan', 'bad_input', 'observer')
HOVER = np.array([14.7, 0.0, 0.0, 0.0])
DT = 0.005


class Recorder(Observer):
    """Holds the measurement; records every call; returns `bad` at the steps in self.bad."""

    def __init__(self, config=None, dt=DT):
        super().__init__(config or {}, dt)
        self.calls = []
        self.bad = {}
        self.mutate = False
        self.n = 0

    def _reset(self, y0, u0):
        self.calls.append(('reset', self.start_step, y0.copy(), u0.copy()))
        if self.mutate:
            y0[:] = -1.0
            u0[:] = -1.0

    def _step(self, y, u_prev, dt):
        self.n += 1
        self.calls.append(('step', y.copy(), u_prev.copy(), dt))
        if self.mutate:
            y[:] = -2.0
            u_prev[:] = -2.0
        if self.n in self.bad:
            return self.bad[self.n]
        out = np.zeros(12)
        out[0::2] = y if not self.mutate else self.calls[-1][1]
        return out


def y_of(k):
    return np.arange(6, dtype=float) + k


def u_of(k):
    return np.array([15.0, 0.1, 0.2, 0.3]) + k


@pytest.fixture
def core():
    return Recorder()


@pytest.fixture
def host(core):
    return ObserverHost(core, HOVER, DT, KINDS)


def test_reset_from_the_first_step_then_stepped_once(host, core):
    result = host.step(0, y_of(0), host.control_for(0, None))
    assert [c[0] for c in core.calls] == ['reset', 'step']
    _, start_step, y0, u0, *_ = core.calls[0]
    assert start_step == 0 and np.array_equal(y0, y_of(0)) and np.array_equal(u0, HOVER)
    assert result.done and result.events == [] and result.guard == []
    assert np.array_equal(result.estimate[0::2], y_of(0))
    host.step(1, y_of(1), host.control_for(1, u_of(0)))
    assert [c[0] for c in core.calls] == ['reset', 'step', 'step']       # no second reset
    assert np.array_equal(core.calls[-1][2], u_of(0)) and core.calls[-1][3] == DT


def test_joining_resets_at_k0_with_the_last_u_heard(host, core):
    assert host.control_for(7, None, last_u=u_of(3)) is not None
    u = host.control_for(7, None, last_u=u_of(3))
    assert np.array_equal(u, u_of(3))                 # u_{k0-1} not heard: the last one
    assert np.array_equal(host.control_for(7, None), HOVER)      # nothing heard: hover
    assert np.array_equal(host.control_for(7, u_of(6), u_of(3)), u_of(6))
    host.step(7, y_of(7), u)
    assert core.calls[0][0] == 'reset' and core.calls[0][1] == 7 == core.start_step
    # once it has published, a missing u_{k-1} is waited for
    assert host.control_for(8, None, last_u=u_of(3)) is None
    assert np.array_equal(host.control_for(0, u_of(9)), HOVER)   # u_{-1} is always hover


@pytest.mark.parametrize('bad', [np.full(12, math.nan), np.r_[np.zeros(11), math.inf],
                                 np.zeros(11), np.zeros((12, 1))],
                         ids=['nan', 'inf', 'short', 'shape'])
def test_a_non_finite_or_mis_sized_estimate_is_a_nan_event_not_published(host, core, bad):
    core.bad = {2: bad}
    host.step(0, y_of(0), HOVER)
    result = host.step(1, y_of(1), u_of(0))
    assert result.estimate is None and result.done
    assert result.guard == [('nan', f'step 1: the observer returned a non-finite or mis-sized '
                                    f'estimate {np.asarray(bad, dtype=float).tolist()}; not '
                                    'published')]
    assert result.reports() == result.guard
    assert host.steps == 1
    assert host.step(2, y_of(2), u_of(1)).estimate is not None


def test_a_first_step_that_was_not_published_resets_again(host, core):
    core.bad = {1: np.full(12, math.nan)}
    assert host.step(3, y_of(3), u_of(2)).estimate is None
    host.step(4, y_of(4), u_of(3))
    assert [(c[0], c[1]) for c in core.calls if c[0] == 'reset'] == [('reset', 3), ('reset', 4)]


def test_the_core_events_map_to_kinds_diagnostics_knows(host, core):
    host.step(0, y_of(0), HOVER)
    core.report('nan', 'weights restored')
    core.report('hello', 'a user event')
    core.bad = {2: np.full(12, math.nan)}
    result = host.step(5, y_of(5), u_of(4))
    assert result.events == [('nan', 'weights restored'), ('observer', 'hello: a user event')]
    assert result.reports() == [
        ('nan', 'step 5: weights restored'), ('observer', 'step 5: hello: a user event'),
        ('nan', 'step 5: the observer returned a non-finite or mis-sized estimate '
                f'{[math.nan] * 12}; not published')]
    assert host.step(6, y_of(6), u_of(5)).events == []       # drained


def test_a_class_without_the_event_hook_has_none():
    class Bare:
        def reset(self, y0, u0):
            pass

        def step(self, y, u_prev, dt):
            return [0.0] * 12                                # a list is fine too

    result = ObserverHost(Bare(), HOVER, DT, KINDS).step(0, y_of(0), HOVER)
    assert result.events == [] and result.estimate.dtype == float and result.estimate.shape == (12,)


def test_the_core_gets_copies_of_the_inputs(host, core):
    core.mutate = True
    y, u = y_of(0), HOVER.copy()
    result = host.step(0, y, u)
    assert np.array_equal(y, y_of(0)) and np.array_equal(u, HOVER)           # untouched
    assert np.array_equal(host.hover, HOVER)
    reset, step = core.calls
    # reset() wrote -1 into its inputs: step() got copies of its own
    assert np.array_equal(step[1], y_of(0)) and np.array_equal(step[2], HOVER)
    assert np.array_equal(result.estimate[0::2], y_of(0))
    assert host.control_for(0, None) is not HOVER                # the host's own hover


def test_bad_input_is_reported_and_the_step_not_consumed(host, core):
    core.report('hello', 'queued')
    result = host.step(0, np.r_[y_of(0)[:5], math.nan], HOVER)
    assert not result.done and result.estimate is None
    assert result.reports() == [('bad_input', 'step 0: y0 must be finite, got '
                                 '[0.0, 1.0, 2.0, 3.0, 4.0, nan]')]
    assert host.steps == 0
    result = host.step(0, y_of(0), np.zeros(3))
    assert result.guard == [('bad_input', 'step 0: u0 must have shape (4,), got (3,)')]
    result = host.step(0, y_of(0), HOVER)                         # the events were kept
    assert result.done and result.events == [('observer', 'hello: queued')]


def test_the_truth_oracle_is_fed_the_true_state():
    oracle = TruthOracle({}, DT)
    host = ObserverHost(oracle, HOVER, DT, KINDS)
    assert host.uses_truth
    state = np.linspace(-1.0, 1.0, 12)
    result = host.truth(4, state)
    assert np.array_equal(result.estimate, state) and result.estimate is not state
    assert result.k == 4 and result.reports() == []
    result = host.truth(5, np.r_[state[:11], math.nan])
    assert result.estimate is None and not result.done
    assert result.guard[0][0] == 'bad_input' and result.guard[0][1].startswith(
        'step 5: truth state must be finite')


def test_diagnostics_keeps_finite_values_and_never_raises(host, core):
    core.diagnostics = lambda: {'a': 1, 'b': math.nan, 'c': np.float64(2.5)}
    assert host.diagnostics(200) == {'step': 200, 'a': 1.0, 'c': 2.5}

    def broken():
        raise RuntimeError('boom')

    core.diagnostics = broken
    assert host.diagnostics(400) == {'step': 400, 'diagnostics_error': 'boom'}


def test_the_host_imports_no_ros():
    code = ('import sys, quad_observers.host; '
            'print(sorted(m for m in sys.modules if "rclpy" in m or m.endswith("_msgs")))')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == '[]'


# -- realtime gaps (ObserverHost.step's gap; the cores in tests/quad_observers/test_gaps.py) --
def test_a_gap_is_one_step_of_dt_times_the_gap(host, core):
    host = ObserverHost(core, HOVER, DT, KINDS, max_gap_steps=5)
    host.step(0, y_of(0), HOVER, gap=7)                     # the first step: reset, dt
    assert [c[0] for c in core.calls] == ['reset', 'step'] and core.calls[-1][3] == DT
    host.step(1, y_of(1), u_of(0), gap=1)
    assert core.calls[-1][3] == DT                          # exactly the constructor's dt
    result = host.step(4, y_of(4), u_of(3), gap=3)
    assert core.calls[-1][3] == 3 * DT and result.reports() == []
    result = host.step(9, y_of(9), u_of(8), gap=5)          # max_gap_steps: still one step
    assert [c[0] for c in core.calls] == ['reset', 'step', 'step', 'step', 'step']
    assert core.calls[-1][3] == 5 * DT and result.reports() == [] and host.steps == 4


def test_a_gap_beyond_max_gap_steps_resets_from_y_and_is_a_late_event(core):
    host = ObserverHost(core, HOVER, DT, KINDS + ('late',), max_gap_steps=5)
    host.step(0, y_of(0), HOVER)
    result = host.step(6, y_of(6), u_of(5), gap=6)
    assert [c[0] for c in core.calls] == ['reset', 'step', 'reset', 'step']
    assert core.calls[2][1] == 6 == core.start_step
    assert np.array_equal(core.calls[2][2], y_of(6)) and np.array_equal(core.calls[2][3], u_of(5))
    assert core.calls[-1][3] == DT and np.array_equal(result.estimate[0::2], y_of(6))
    assert result.done and result.reports() == [(
        'late', 'step 6: 5 steps skipped (a gap of 6 steps, more than '
                'run.realtime.max_gap_steps = 5): the core was reset from y_k')]
    # a bad input at such a step: no reset, no late event, start_step as it was
    result = host.step(20, np.r_[y_of(20)[:5], math.nan], u_of(19), gap=14)
    assert not result.done and [kind for kind, _ in result.reports()] == ['bad_input']
    assert core.start_step == 6 and len(core.calls) == 4


def test_a_late_reset_keeps_the_nan_guard(core):
    core.bad = {2: np.full(12, math.nan)}
    host = ObserverHost(core, HOVER, DT, KINDS + ('late',), max_gap_steps=2)
    host.step(0, y_of(0), HOVER)
    result = host.step(3, y_of(3), u_of(2), gap=3)
    assert result.estimate is None and result.done
    assert [kind for kind, _ in result.reports()] == ['late', 'nan']


@pytest.mark.parametrize('gap', [0, -1, 1.5, True, None])
def test_a_bad_gap_is_refused(host, gap):
    with pytest.raises(ValueError, match='gap must be an integer >= 1'):
        host.step(0, y_of(0), HOVER, gap=gap)
    assert host.step(0, y_of(0), HOVER, gap=np.int64(1)).done      # any integer type


@pytest.mark.parametrize('value', [0, -3, 2.0, True, None])
def test_max_gap_steps_must_be_a_positive_integer(core, value):
    with pytest.raises(ValueError, match='max_gap_steps'):
        ObserverHost(core, HOVER, DT, KINDS, max_gap_steps=value)
    assert ObserverHost(core, HOVER, DT).max_gap_steps == 20       # the config's default


def test_a_gap_advances_start_step_by_the_steps_skipped(host, core):
    """start_step + the core's steps since reset stays the graph step (a core that counts
    its steps: the EKF's noise hold phase)."""
    host.step(10, y_of(10), u_of(9))
    host.step(11, y_of(11), u_of(10))
    assert core.start_step == 10
    host.step(14, y_of(14), u_of(13), gap=3)
    assert core.start_step == 12 == 14 - 2                  # 2 steps since reset, at step 14
    result = host.step(17, np.r_[y_of(17)[:5], math.nan], u_of(16), gap=3)
    assert not result.done and core.start_step == 12        # not consumed: as it was
    host.step(17, y_of(17), u_of(16), gap=3)
    assert core.start_step == 14 == 17 - 3
    host.step(18, y_of(18), u_of(17))
    assert core.start_step == 14                            # lockstep: never touched
