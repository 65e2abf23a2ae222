"""Observer names -> classes. Users add their own with `MODULE:CLASS` (see README)."""
from __future__ import annotations

import importlib

from .base import Observer

BUILTIN = {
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
    """The observer's own section plus what every observer gets (vehicle, rate_hz)."""
    own = dict(config.get(name, {}))
    own['vehicle'] = config['vehicle']
    own['rate_hz'] = config['run']['rate_hz']
    return own


__all__ = ['BUILTIN', 'Observer', 'load_class', 'observer_config']
