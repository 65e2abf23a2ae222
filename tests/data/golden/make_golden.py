"""Make the golden open-loop data of the numerics (docs/testing.md "Numerics: golden data").

Run once with the implementation the golden data is to freeze (it was run on commit
49d7b57, before issue 12's faster kernels):

    ros2_ws/run python tests/data/golden/make_golden.py

For each case (A for 5 s and B for 3 s, seed 7, the default graph: four observers, MLNN
feeding) it flies the in-process engine, then replays each core open loop on that flight's
inputs and stores the inputs and the cores' raw outputs, step by step:
- plant: the rotor command applied at each step -> each sample's state, measurement, wind,
  rotor speeds and thrusts;
- controller: the estimate it was fed at each step -> U, rotor_cmd, reference;
- each observer: y_k and u_{k-1} -> its raw estimate (before the message round trip).
The resolved configuration goes with it, so the test rebuilds the same cores.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from quad_bringup.config import resolve
from quad_bringup.engine.inprocess import fly
from quad_observers.host import ObserverHost
from quad_observers.registry import load_class, observer_config
from quad_plant.mixing import mix
from quad_plant.params import initial_rotor_speeds, vehicle_params
from quad_plant.plant import Plant
from quad_smc.controller import SlidingModeController, controller_model

HERE = Path(__file__).resolve().parent
CASES = {'A': 5.0, 'B': 3.0}
SEED = 7


def golden(case: str, duration_s: float) -> tuple[dict, dict]:
    cfg = resolve(None, [], case=case, seed=SEED, duration_s=duration_s)
    record = fly(cfg)
    rate = float(cfg['run']['rate_hz'])
    dt = 1.0 / rate
    n = len(record.t)
    out = {}
    # plant, open loop on the commands applied
    plant = Plant(cfg)
    samples = [plant.reset(initial_rotor_speeds(cfg))]
    for k in range(n - 1):
        samples.append(plant.step(record.rotor_cmd[k]))
    for key in ('state', 'measurement', 'wind', 'rotor_speeds', 'thrusts'):
        out[f'plant_{key}'] = np.array([getattr(s, key) for s in samples])
    out['plant_rotor_cmd'] = record.rotor_cmd
    # controller, open loop on the feedback estimates (MLNN, no fallback in these flights)
    feedback = cfg['controller']['feedback']
    if any(kind == 'fallback' for _, _, kind, _ in record.events):
        raise RuntimeError('the golden flight must not fall back')
    controller = SlidingModeController(cfg['controller'], controller_model(cfg), dt)
    outs = [controller.step(k / rate, record.estimates[feedback][k]) for k in range(n)]
    out['controller_estimate'] = record.estimates[feedback]
    out['controller_U'] = np.array([o.U for o in outs])
    out['controller_rotor_cmd'] = np.array([o.rotor_cmd for o in outs])
    out['controller_reference'] = np.array([o.reference for o in outs])
    # observers, open loop on y_k and u_{k-1}
    hover = mix(initial_rotor_speeds(cfg), vehicle_params(cfg['vehicle']))
    out['observer_y'] = record.measurement
    out['observer_u_prev'] = np.vstack([hover, record.control[:-1]])
    for name in cfg['run']['observers']:
        host = ObserverHost(load_class(name)(observer_config(cfg, name), dt), hover, dt)
        est = []
        for k in range(n):
            result = host.step(k, record.measurement[k], out['observer_u_prev'][k])
            est.append(result.estimate)
        out[f'observer_{name}'] = np.array(est)
    return cfg, out


def main():
    for case, duration in CASES.items():
        cfg, arrays = golden(case, duration)
        np.savez_compressed(HERE / f'case_{case}.npz', **arrays)
        (HERE / f'case_{case}.config.json').write_text(json.dumps(cfg, indent=1, sort_keys=True))
        print(case, {k: v.shape for k, v in arrays.items()})


if __name__ == '__main__':
    main()
