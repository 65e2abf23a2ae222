"""Configurations for the cores' unit tests (tests/quad_plant, tests/quad_smc,
tests/quad_observers) without quad_bringup: the cores' own defaults
(`quad_plant.params.default_config`, `quad_smc.controller.default_config`,
`quad_observers.registry.default_config`: the very sections quad_bringup.config assembles
into a run's configuration) plus the `run` keys a core reads, which quad_bringup owns.

A test passes in the defaults of its core and of those below it. Imports quad_plant, which
is below every core (quad_observers only inside observer_section, for the observer tests).
"""
from __future__ import annotations

import copy

import numpy as np
import yaml

from quad_plant.mixing import mix
from quad_plant.params import initial_rotor_speeds, vehicle_params

#: The `run` keys the cores read (the plant: case, seed, rate_hz; the controller: case;
#: observers: rate_hz, seed). The unit tests fly case A, seed 1, at 200 Hz.
RUN = {'case': 'A', 'seed': 1, 'rate_hz': 200.0}


def configure(*defaults: dict, sets=(), **run) -> dict:
    """{'run': RUN, **defaults...}, then the `run` keys given (None: left as is), then `sets`:
    'SECTION.KEY[.SUBKEY...]=VALUE' with VALUE parsed as YAML, as `quad fly --set` does. Only
    keys that exist can be set: a misspelt one is a KeyError, not a new key."""
    cfg = {'run': dict(RUN)}
    for sections in defaults:
        cfg.update(copy.deepcopy(sections))
    for key, value in run.items():
        if value is not None:
            _set(cfg, ['run', key], value)
    for assignment in sets:
        key, _, text = assignment.partition('=')
        _set(cfg, key.strip().split('.'), yaml.safe_load(text))
    return cfg


def _set(cfg: dict, path: list[str], value) -> None:
    *parents, last = path
    node = cfg
    for part in parents:
        node = node[part]
    if last not in node:
        raise KeyError(f"no configuration key {'.'.join(path)!r}")
    node[last] = value


def hover_control(cfg: dict) -> np.ndarray:
    """u_{-1} of the step protocol as controls U1..U4: the nominal model's hover."""
    return mix(initial_rotor_speeds(cfg), vehicle_params(cfg['vehicle']))


def observer_section(cfg: dict, name: str, **changes) -> dict:
    """Observer `name`'s configuration as its host builds it (its section plus `vehicle`,
    `rate_hz`, `sensor`, `name`, `seed`: quad_observers.registry.observer_config), changed."""
    from quad_observers.registry import observer_config
    own = observer_config(cfg, name)
    own.update(changes)
    return own
