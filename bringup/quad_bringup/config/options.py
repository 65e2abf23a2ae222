"""The options of one flight, as the command line and the Python API take them
(quad_bringup.api, docs/api.md): keyword -> what it sets, and the resolved configuration of
a set of them (`configure_with`). `quad fly`'s options are these keywords (`--no-wind` is
no_wind), so the command and the API resolve the same configuration."""
from __future__ import annotations

import difflib
from pathlib import Path

import numpy as np

from . import ConfigError, resolve

#: The options of one flight's configuration (`configure`, `fly`), as the command line has
#: them: keyword -> what it sets.
CONFIG_OPTIONS = {
    'case': "parameter case of the plant, 'A', 'B' or 'C' (run.case)",
    'seed': 'the seed, an int in [0, 1000000) (run.seed)',
    'duration': 'flight length, s (run.duration_s)',
    'rate': 'step rate, Hz (run.rate_hz)',
    'observers': "observer names, 'mlnn,smo' or ['mlnn', 'smo']; 'truth' adds the oracle "
                 '(run.observers)',
    'feedback': 'the observer feeding the controller (controller.feedback)',
    'config': 'a named configuration, a YAML file, or a mapping {section: params} '
              '(e.g. a flight\'s .config) overlaid on the default',
    'set': "keys to set: {'plant.actuator.delay_s': 0.25} or ['KEY=VALUE', ...]",
    'realtime': 'True: step on the wall clock (graph engine only; run.mode)',
    'layout': "which nodes share a process: 'composed', 'processes' or groups (run.layout)",
    'no_wind': 'True: no gusts (plant.wind.enabled false)',
    'no_noise': 'True: no measurement noise (plant.noise.enabled false)',
}


def check_options(verb: str, options: dict, allowed: dict) -> None:
    """ConfigError for a keyword `verb` does not take, with the closest it does."""
    for key in options:
        if key not in allowed:
            close = difflib.get_close_matches(str(key), list(allowed), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ''
            raise ConfigError(f'{verb}: unknown option {key!r}{hint}; its options: '
                              f'{", ".join(allowed)}')


def _plain(value):
    """numpy scalars and arrays as Python values (a configuration holds plain types)."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, Path):
        return str(value)
    return value


def names_of(value, what: str) -> list[str]:
    """Comma-separated text or a list of names -> the names (ConfigError otherwise)."""
    if isinstance(value, str):
        names = [n.strip() for n in value.split(',') if n.strip()]
    elif isinstance(value, (list, tuple)) and all(isinstance(n, str) for n in value):
        names = [n.strip() for n in value if n.strip()]
    else:
        raise ConfigError(f'{what}: names as text "a,b" or a list of strings, got {value!r}')
    if not names:
        raise ConfigError(f'{what}: no names in {value!r}')
    return names


def _assignments(value) -> list:
    if value is None:
        return []
    if isinstance(value, dict):
        return [(key, _plain(v)) for key, v in value.items()]
    if isinstance(value, str):
        return [value]
    if isinstance(value, (list, tuple)):
        return list(value)
    raise ConfigError(f"set: {{'KEY': value}} or ['KEY=VALUE', ...], got {value!r}")


def configure_with(options: dict, pin_weights: bool = True) -> dict:
    """`configure` of an options dict; pin_weights=False for `quad train` (which makes the
    weights file the configuration would pin)."""
    check_options('configure', options, CONFIG_OPTIONS)
    sets = _assignments(options.get('set'))
    if options.get('no_wind'):
        sets.append('plant.wind.enabled=false')
    if options.get('no_noise'):
        sets.append('plant.noise.enabled=false')
    feedback = options.get('feedback')
    if feedback:
        sets.append(('controller.feedback', feedback))
        if feedback == 'truth':
            sets.append('run.truth_oracle=true')
    overrides = {'case': options.get('case'), 'seed': _plain(options.get('seed')),
                 'duration_s': _plain(options.get('duration')),
                 'rate_hz': _plain(options.get('rate'))}
    if options.get('observers') is not None:
        names = names_of(options['observers'], 'observers')
        overrides['observers'] = [n for n in names if n != 'truth']
        if 'truth' in names:
            sets.append('run.truth_oracle=true')
    if options.get('realtime'):
        overrides['mode'] = 'realtime'
    if options.get('layout'):
        overrides['layout'] = options['layout']
    config = options.get('config')
    return resolve(_plain(config) if isinstance(config, dict) else config, sets,
                   pin_weights=pin_weights, **overrides)


