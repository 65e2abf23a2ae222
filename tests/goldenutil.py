"""The golden open-loop data of the numerics (tests/data/golden, docs/testing.md "Numerics:
golden data") and the one comparison the golden tests make: every step within TOLERANCE of
the frozen implementation's output, relative to max(1, |value|), and whether it is
bit-identical (recorded in the test's user properties; run with -s to see it printed)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

GOLDEN = Path(__file__).resolve().parent / 'data' / 'golden'
CASES = ('A', 'B')
TOLERANCE = 1e-9          # issue 23: the compiled kernels agree to 1e-9 relative


def load_case(case: str) -> tuple[dict, dict]:
    """(the resolved configuration, {key: array}) of golden case `case`."""
    cfg = json.loads((GOLDEN / f'case_{case}.config.json').read_text())
    with np.load(GOLDEN / f'case_{case}.npz') as data:
        arrays = {key: data[key] for key in data.files}
    return cfg, arrays


def assert_matches_golden(label: str, outputs: dict, golden: dict, record_property) -> None:
    """outputs[key] against golden[key] for every key of outputs, step by step."""
    report = {}
    for key, got in outputs.items():
        expected = golden[key]
        assert got.shape == expected.shape, key
        assert np.all(np.isfinite(got)), key
        difference = np.abs(got - expected)
        scaled = float(np.max(difference / np.maximum(1.0, np.abs(expected))))
        exact = bool(np.array_equal(got, expected))
        report[key] = (exact, scaled, difference)
        record_property(f'{key}_bit_identical', exact)
        record_property(f'{key}_max_scaled_difference', scaled)
    print(f'\n{label} vs golden (bit-identical, max scaled difference):')
    for key, (exact, scaled, _) in report.items():
        print(f'  {key:24s} {exact!s:5s} {scaled:.3g}')
    for key, (exact, scaled, difference) in report.items():
        if scaled > TOLERANCE:
            step = int(np.argwhere(difference / np.maximum(1.0, np.abs(golden[key]))
                                   > TOLERANCE)[0][0])
            raise AssertionError(f'{label} {key}: first off at step {step}; max scaled '
                                 f'difference {scaled:.3g} > {TOLERANCE} (bit identical {exact})')


def replay_cores(case: str, steps: int) -> dict:
    """Every core (the plant, the controller, each built-in observer) replayed open loop on
    the first `steps` golden inputs of `case`, as the golden tests replay them:
    {key: array}. For the one-source test (tests/quad_plant/test_kernels_one_source.py),
    which runs it compiled and with NUMBA_DISABLE_JIT=1."""
    from quad_observers.host import ObserverHost
    from quad_observers.registry import load_class, observer_config
    from quad_plant.mixing import mix
    from quad_plant.params import initial_rotor_speeds, vehicle_params
    from quad_plant.plant import Plant
    from quad_smc.controller import SlidingModeController, controller_model

    cfg, golden = load_case(case)
    rate = float(cfg['run']['rate_hz'])
    dt = 1.0 / rate
    out = {}
    plant = Plant(cfg)
    samples = [plant.reset(initial_rotor_speeds(cfg))]
    samples += [plant.step(cmd) for cmd in golden['plant_rotor_cmd'][:steps - 1]]
    for key in ('state', 'measurement', 'wind', 'rotor_speeds', 'thrusts'):
        out[f'plant_{key}'] = np.array([getattr(s, key) for s in samples])
    controller = SlidingModeController(cfg['controller'], controller_model(cfg), dt)
    outs = [controller.step(k / rate, x) for k, x in enumerate(golden['controller_estimate'][:steps])]
    for key in ('U', 'rotor_cmd', 'reference'):
        out[f'controller_{key}'] = np.array([getattr(o, key) for o in outs])
    hover = mix(initial_rotor_speeds(cfg), vehicle_params(cfg['vehicle']))
    for name in ('mlnn', 'shlnn', 'ekf', 'smo'):
        host = ObserverHost(load_class(name)(observer_config(cfg, name), dt), hover, dt)
        out[f'observer_{name}'] = np.array([
            host.step(k, golden['observer_y'][k], golden['observer_u_prev'][k]).estimate
            for k in range(steps)])
    return out


if __name__ == '__main__':          # python goldenutil.py CASE STEPS OUT.npz
    import sys
    np.savez(sys.argv[3], **replay_cores(sys.argv[1], int(sys.argv[2])))
