"""The same core classes as the graph, stepped in one process in the graph's order.

Order of one step k (SPEC "One step"): plant sample k -> every observer steps with y_k and
u_{k-1} -> controller computes u_k from the feedback observer's estimate -> plant applies
rotor_cmd_k and integrates to k+1.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from quad_observers.registry import load_class, observer_config
from quad_plant.mixing import mix
from quad_plant.params import initial_rotor_speeds, vehicle_params
from quad_plant.plant import Plant, steps_for
from quad_msgs_py.graph import active_observers
from quad_smc.controller import SlidingModeController, controller_model


@dataclass
class FlightRecord:
    t: np.ndarray
    truth: np.ndarray                     # (N, 12)
    measurement: np.ndarray               # (N, 6)
    wind: np.ndarray                      # (N, 3)
    rotor_speeds: np.ndarray              # (N, 4) applied
    rotor_cmd: np.ndarray                 # (N, 4)
    control: np.ndarray                   # (N, 4)
    reference: np.ndarray                 # (N, 12)
    estimates: dict = field(default_factory=dict)   # name -> (N, 12)
    outcome: str = 'completed'
    reason: str = ''


def fly(cfg: dict) -> FlightRecord:
    run = cfg['run']
    rate = float(run['rate_hz'])
    dt = 1.0 / rate
    n_steps = steps_for(run['duration_s'], rate, 'run.duration_s')
    plant = Plant(cfg)
    controller = SlidingModeController(cfg['controller'], controller_model(cfg), dt)
    names = active_observers(cfg)
    observers = {name: load_class(name)(observer_config(cfg, name), dt) for name in names}
    feedback = cfg['controller']['feedback']

    rotor_prev = initial_rotor_speeds(cfg)
    u_prev = mix(rotor_prev, vehicle_params(cfg['vehicle']))
    sample = plant.reset(rotor_prev)
    rec = {key: [] for key in ('truth', 'measurement', 'wind', 'rotor_speeds', 'rotor_cmd',
                               'control', 'reference')}
    est = {name: [] for name in names}
    outcome, reason = 'completed', ''
    for k in range(n_steps):
        estimates = {}
        for name, obs in observers.items():
            if k == 0 and not obs.uses_truth:
                obs.reset(sample.measurement, u_prev)
            if obs.uses_truth:
                estimates[name] = obs.estimate_from_truth(sample.state)
            else:
                estimates[name] = obs.step(sample.measurement, u_prev, dt)
        out = controller.step(k * dt, estimates[feedback])
        for key, value in (('truth', sample.state), ('measurement', sample.measurement),
                           ('wind', sample.wind), ('rotor_speeds', sample.rotor_speeds),
                           ('rotor_cmd', out.rotor_cmd), ('control', out.U),
                           ('reference', out.reference)):
            rec[key].append(value)
        for name in names:
            est[name].append(estimates[name])
        if k == n_steps - 1:
            break
        sample = plant.step(out.rotor_cmd)
        u_prev = out.U
        if sample.violation:
            outcome, reason = 'diverged', sample.violation
            break
    n = len(rec['truth'])
    return FlightRecord(t=np.arange(n) * dt, **{k: np.array(v) for k, v in rec.items()},
                        estimates={k: np.array(v) for k, v in est.items()},
                        outcome=outcome, reason=reason)
