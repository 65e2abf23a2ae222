"""The plant as a compiled kernel (issue 23, quad_plant.plant.plant_step): what the class
around the kernel must keep — the envelope's messages, nothing changed by a rejected
command, the gust's random stream with its normals drawn ahead, the sample's arrays the
caller's own, the actuator's delay, one compiled specialization whatever the command's
type. (The numbers themselves: test_golden_plant.py.)"""
from __future__ import annotations

import numpy as np
import pytest

from coreconfig import configure

from quad_msgs_py import jit
from quad_plant.params import default_config
from quad_plant.plant import Actuator, Plant, plant_step
from quad_plant.wind import DrydenGust, low_altitude_turbulence


def config(*sets: str) -> dict:
    return configure(default_config(), sets=list(sets))


def hover(plant: Plant) -> np.ndarray:
    return np.full(4, plant.params.hover_rotor_speed)


def fly(plant: Plant, command, steps: int):
    for _ in range(steps):
        sample = plant.step(command)
        if sample.violation:
            return sample
    return sample


def test_each_envelope_bound_has_its_message():
    quiet = ('plant.wind.enabled=false', 'plant.noise.enabled=false',
             'plant.initial.xy_halfwidth_m=0')
    plant = Plant(config(*quiet, 'plant.initial.z_m=5.0', 'plant.envelope.max_distance_m=5.05'))
    plant.reset(hover(plant))
    sample = fly(plant, hover(plant) * 1.2, 400)
    assert sample.violation == 'distance 5.1 m exceeds plant.envelope.max_distance_m = 5.05'
    plant = Plant(config(*quiet, 'plant.initial.z_m=50.0', 'plant.envelope.max_speed_mps=2'))
    plant.reset(np.zeros(4))
    sample = fly(plant, np.zeros(4), 400)
    assert sample.violation == 'speed 2.0 m/s exceeds plant.envelope.max_speed_mps = 2'
    assert 2.0 < np.linalg.norm(sample.state[[1, 3, 5]]) < 2.05
    plant = Plant(config(*quiet, 'plant.initial.z_m=5.0'))
    plant.reset(hover(plant))
    plant._state[1] = np.inf                     # (no command makes it: the check itself)
    assert plant.step(hover(plant)).violation == 'state is not finite'


@pytest.mark.parametrize('bad', [[np.nan, 200, 200, 200], [200, 200, 200], [[1, 2], [3, 4]]])
def test_a_rejected_command_changes_nothing(bad):
    """Wind and noise on: a step refused for its command takes no gust normals, no noise
    and no step; the flight goes on as if it had not been tried."""
    tried, clean = Plant(config()), Plant(config())
    for plant in (tried, clean):
        plant.reset(hover(plant))
    rng = np.random.default_rng(4)
    commands = hover(clean) + rng.normal(0.0, 5.0, (60, 4))
    for k, command in enumerate(commands):
        if k in (3, 19, 20):
            with pytest.raises(ValueError, match='rotor command must be 4 finite rotor speeds'):
                tried.step(bad)
        a, b = tried.step(command), clean.step(command)
        assert a.k == b.k == k + 1
        for key in ('state', 'measurement', 'wind', 'rotor_speeds', 'thrusts'):
            assert np.array_equal(getattr(a, key), getattr(b, key)), (k, key)


def make_gust(prefetch_steps: int) -> DrydenGust:
    return DrydenGust(low_altitude_turbulence(10.0, 7.7), 7.7, 0.005,
                      np.random.default_rng(11), azimuth_rad=0.4, prefetch_steps=prefetch_steps)


def test_normals_drawn_ahead_are_the_same_stream():
    """Steps, batches and resets in any interleaving: the gust with its normals drawn ahead
    in blocks gives the numbers of the one that draws them as it goes."""
    values = []
    for gust in (make_gust(0), make_gust(7)):
        parts = [np.array([gust.step() for _ in range(5)]), gust.sample(3)]
        gust.reset()
        parts += [gust.sample(10), np.array([gust.step_values()]), gust.sample(0)]
        gust.reset()
        parts += [np.array([gust.step() for _ in range(30)]), gust.sample(25)]
        values.append(np.concatenate(parts))
    assert values[0].shape == (74, 3) and np.array_equal(values[0], values[1])


def test_a_sample_is_the_callers_own():
    plant = Plant(config())
    first = plant.reset(hover(plant))
    state, rotor_speeds = plant.state, plant.rotor_speeds
    for array in (first.state, first.measurement, first.wind, first.rotor_speeds, first.thrusts):
        array[:] = -1.0
    assert np.array_equal(plant.state, state) and np.array_equal(plant.rotor_speeds, rotor_speeds)
    plant.state[:] = 7.0
    second = plant.step(hover(plant))
    assert np.all(second.state != -1.0) and np.all(second.thrusts > 0)
    assert not np.shares_memory(second.state, plant.step(hover(plant)).state)


def test_actuator_push_delays_by_whole_steps():
    actuator = Actuator(3, [1.0, 2.0, 3.0, 4.0])
    pushed = [np.full(4, 10.0 + k) for k in range(6)]
    acting = [actuator.push(cmd) for cmd in pushed]
    for k in range(3):
        assert np.array_equal(acting[k], [1.0, 2.0, 3.0, 4.0])
    for k in range(3, 6):
        assert np.array_equal(acting[k], pushed[k - 3])
    assert np.array_equal(Actuator(0, np.zeros(4)).push([5, 6, 7, 8]), [5.0, 6.0, 7.0, 8.0])


@pytest.mark.skipif(jit.DISABLED, reason='NUMBA_DISABLE_JIT: no compiled specializations')
def test_one_compiled_specialization_whatever_the_command_type():
    for sets in ((), ('plant.wind.enabled=false', 'plant.noise.enabled=false',
                      'plant.actuator.delay_s=0.0')):
        plant = Plant(config(*sets))
        plant.reset([226, 226, 226, 226])
        for command in ([226, 226, 226, 226], np.full(4, 226, dtype=np.int32),
                        np.full((4, 2), 226.0)[:, 0], (226.0, 226.0, 226.0, 226.0)):
            plant.step(command)
    assert len(plant_step.signatures) == 1, plant_step.signatures
