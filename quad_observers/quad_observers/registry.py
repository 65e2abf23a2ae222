"""Observer names -> classes (users add their own with `MODULE:CLASS`, see README.md "Your own observer"), and the
built-in observers' default configuration (`default_config`)."""
from __future__ import annotations

import importlib

from quad_plant.params import package_defaults

from .base import Observer

BUILTIN = {
    'mlnn': 'quad_observers.nn_observer:MLNNObserver',
    'shlnn': 'quad_observers.nn_observer:SHLNNObserver',
    'ekf': 'quad_observers.ekf:ExtendedKalmanFilter',
    'smo': 'quad_observers.smo:SlidingModeObserver',
    'truth': 'quad_observers.truth:TruthOracle',
}


def load_class(spec: str) -> type:
    """A built-in name or 'package.module:ClassName'."""
    target = BUILTIN.get(spec, spec)
    if ':' not in target:
        raise ValueError(f'unknown observer {spec!r}: built-in observers are '
                         f'{sorted(BUILTIN)}; a user class is given as MODULE:CLASS')
    module_name, _, class_name = target.partition(':')
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ValueError(f'observer {spec!r}: cannot import module {module_name!r}: {exc}') from exc
    cls = getattr(module, class_name, None)
    if cls is None:
        raise ValueError(f'observer {spec!r}: module {module_name!r} has no {class_name!r}')
    for method in ('reset', 'step'):
        if not callable(getattr(cls, method, None)):
            raise ValueError(f'observer {spec!r}: class {class_name} lacks {method}()')
    return cls


def observer_config(config: dict, name: str) -> dict:
    """The observer's own section plus what every observer gets: `vehicle` (the nominal
    model's parameters), `rate_hz`, and `sensor` (the sensor datasheet: the plant's
    measurement-noise section, variance and hold time, which a filter may model)."""
    own = dict(config.get(name, {}))
    own['vehicle'] = config['vehicle']
    own['rate_hz'] = config['run']['rate_hz']
    own['sensor'] = dict(config['plant']['noise'])
    own['name'] = name
    own['seed'] = config['run']['seed']
    return own


def default_config() -> dict:
    """The built-in observers' defaults, one section each: `smo`, `mlnn`, `shlnn`, `ekf`
    (quad_observers/config/defaults.yaml). quad_bringup.config assembles the run
    configuration from these and the other cores' defaults; an observer also gets the
    `vehicle`, `run` and `plant.noise` keys `observer_config` adds."""
    return package_defaults('quad_observers')


__all__ = ['BUILTIN', 'Observer', 'default_config', 'load_class', 'observer_config']
