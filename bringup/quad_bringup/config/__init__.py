"""Run configuration: ROS 2 parameter files, named overlays, `--set` paths, validation.

A configuration file has one section per node, `<section>: ros__parameters: {...}`; the
resolved configuration is the plain dict {section: params}. The default configuration
(`default_config`) defines every key: this package's `default.yaml` holds `run` and
`training`, each core ships its own sections (quad_plant: `vehicle`, `plant`; quad_smc:
`controller`; quad_observers: one per built-in observer). A named configuration (a file in
this package's config folder, `--config NAME`) or a user file (`--config FILE`) is an
overlay that may only change keys the default has (new top-level sections are allowed: they
configure user observers). `--set a.b.c=VALUE` sets one key; VALUE is parsed as YAML
(numbers, lists, booleans, strings).
"""
from __future__ import annotations

import copy
import math
import hashlib
import json
from importlib import resources
from pathlib import Path

import yaml

from quad_msgs_py.graph import active_observers, is_replay

from ..errors import QuadError

CONFIG_PACKAGE = 'quad_bringup.config'


class ConfigError(QuadError, ValueError):
    """A malformed or invalid configuration, with a message naming the key."""


def config_dir() -> Path:
    return Path(str(resources.files(CONFIG_PACKAGE)))


def named_configs() -> list[str]:
    return sorted(p.stem for p in config_dir().glob('*.yaml'))


def load_parameter_file(path) -> dict:
    """{section: params} from a ROS 2 parameter file."""
    path = Path(path)
    try:
        raw = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f'configuration file not found: {path}') from None
    except yaml.YAMLError as exc:
        raise ConfigError(f'{path}: not valid YAML: {exc}') from None
    if raw is None:
        return {}
    if not isinstance(raw, dict):
        raise ConfigError(f'{path}: expected sections `<node>: ros__parameters: ...`')
    out = {}
    for section, body in raw.items():
        if not isinstance(body, dict) or set(body) != {'ros__parameters'}:
            raise ConfigError(f'{path}: section {section!r} must contain exactly '
                              f'`ros__parameters:` (ROS 2 parameter-file format)')
        params = body['ros__parameters'] or {}
        if not isinstance(params, dict):
            raise ConfigError(f'{path}: {section}.ros__parameters must be a mapping')
        out[str(section)] = params
    return out


def default_config() -> dict:
    """The default configuration, in this order (that of the bag and `quad config show`):
    `run` from default.yaml; the cores' own defaults (package data), quad_plant's `vehicle`
    and `plant`, quad_smc's `controller`, quad_observers' `smo`, `mlnn`, `shlnn`, `ekf`;
    then default.yaml's other sections (`training`). Each section has one home."""
    from quad_observers.registry import default_config as observer_defaults
    from quad_plant.params import default_config as plant_defaults
    from quad_smc.controller import default_config as controller_defaults
    own = load_parameter_file(config_dir() / 'default.yaml')
    resolved = {'run': own.pop('run')}
    for core in (plant_defaults(), controller_defaults(), observer_defaults()):
        for section, params in core.items():
            if section in resolved or section in own:
                raise ConfigError(f'default section {section!r} is defined twice')
            resolved[section] = params
    resolved.update(own)
    return resolved


def _locate(name_or_file: str) -> Path:
    candidate = Path(name_or_file)
    if candidate.suffix in ('.yaml', '.yml') or candidate.exists():
        return candidate
    named = config_dir() / f'{name_or_file}.yaml'
    if not named.exists():
        raise ConfigError(f'unknown configuration {name_or_file!r}: named configurations are '
                          f'{named_configs()}, or give a .yaml file')
    return named


def _same_kind(default, value) -> bool:
    if isinstance(default, bool) or isinstance(value, bool):
        return isinstance(default, bool) and isinstance(value, bool)
    if isinstance(default, (int, float)):
        return isinstance(value, (int, float))
    if isinstance(default, str):
        return isinstance(value, str)
    if isinstance(default, list):
        return isinstance(value, list)
    if isinstance(default, dict):
        return isinstance(value, dict)
    return True


def _like(default, value):
    """value with the default's number type: an integer where the default is a float (or a
    list of floats) becomes a float. The nodes declare their configuration as ROS 2
    parameters, whose types are strict and taken from the value (docs/configuration.md "ROS
    parameters"): `--set mlnn.rate_scale=1` must still make a double parameter."""
    def is_int(v):
        return isinstance(v, int) and not isinstance(v, bool)
    if isinstance(default, float) and is_int(value):
        return float(value)
    if isinstance(default, list) and default and isinstance(value, list) \
            and all(isinstance(v, float) for v in default) \
            and all(is_int(v) or isinstance(v, float) for v in value):
        return [float(v) for v in value]
    return value


#: Mappings whose keys are the user's (names -> MODULE:CLASS): any key may be added.
OPEN_MAPPINGS = {'run.observer_classes'}


def _overlay(base: dict, overlay: dict, where: str, strict: bool) -> None:
    if where in OPEN_MAPPINGS:
        strict = False
    for key, value in overlay.items():
        path = f'{where}.{key}' if where else str(key)
        if key not in base:
            if strict:
                raise ConfigError(f'unknown configuration key {path!r}'
                                  + _suggest(key, base))
            base[key] = copy.deepcopy(value)
            continue
        current = base[key]
        if isinstance(current, dict) and isinstance(value, dict):
            if key == 'cases' and strict:
                _overlay_cases(current, value, path)
            else:
                _overlay(current, value, path, strict=strict)
        elif not _same_kind(current, value):
            raise ConfigError(f'{path}: expected {type(current).__name__} like '
                              f'{current!r}, got {value!r}')
        else:
            base[key] = _like(current, copy.deepcopy(value))


def _overlay_file(resolved: dict, overlay: dict) -> None:
    """A configuration file on the resolved configuration: its `run` first, then the other
    sections, strictly, except the section of a user observer it names in
    run.observer_classes (new keys: the class checks its own section)."""
    if 'run' in overlay:
        _overlay(resolved, {'run': overlay['run']}, '', strict=True)
    classes = resolved['run']['observer_classes']
    for section, params in overlay.items():
        if section == 'run':
            continue
        if section in classes and section not in resolved:
            resolved[section] = {}
        strict = section not in classes
        if section in resolved and isinstance(resolved[section], dict) and isinstance(params, dict):
            _overlay(resolved[section], params, section, strict=strict)
        else:
            _overlay(resolved, {section: params}, '', strict=True)


def _overlay_cases(cases: dict, overlay: dict, where: str) -> None:
    """A case table may gain new cases, each complete; known cases keep their key set."""
    fields = set(next(iter(cases.values())))
    for name, body in overlay.items():
        if not isinstance(body, dict):
            raise ConfigError(f'{where}.{name} must be a mapping of {sorted(fields)}')
        if name in cases:
            _overlay(cases[name], body, f'{where}.{name}', strict=True)
        else:
            missing = fields - set(body)
            if missing:
                raise ConfigError(f'{where}.{name}: a new case needs every parameter; '
                                  f'missing {sorted(missing)}')
            _overlay(dict.fromkeys(fields, 0.0), body, f'{where}.{name}', strict=True)
            cases[name] = dict(body)


def _suggest(key, mapping) -> str:
    import difflib
    close = difflib.get_close_matches(str(key), [str(k) for k in mapping], n=1)
    return f' (did you mean {close[0]!r}?)' if close else f'; known keys: {sorted(map(str, mapping))}'


def parse_set(assignment) -> tuple[list[str], object]:
    """--set KEY=VALUE (VALUE parsed as YAML) -> (key parts, value); or a pair (KEY, value):
    the value as it is (the Python API's ``set={KEY: value}``, docs/api.md)."""
    if isinstance(assignment, tuple) and len(assignment) == 2:
        key, value = assignment
        if not isinstance(key, str):
            raise ConfigError(f'set: keys are dotted names SECTION.KEY, got {key!r}')
        parts = [p for p in key.strip().split('.') if p]
        if len(parts) < 2:
            raise ConfigError(f'set key {key!r} must be SECTION.KEY[.SUBKEY...], e.g. '
                              f'plant.actuator.delay_s')
        return parts, value
    if not isinstance(assignment, str) or '=' not in assignment:
        raise ConfigError(f'--set expects KEY=VALUE, got {assignment!r}')
    key, _, text = assignment.partition('=')
    parts = [p for p in key.strip().split('.') if p]
    if len(parts) < 2:
        raise ConfigError(f'--set key {key!r} must be SECTION.KEY[.SUBKEY...], e.g. '
                          f'plant.actuator.delay_s')
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f'--set {key}: cannot parse value {text!r}: {exc}') from None
    return parts, value


def _nest(parts, value) -> dict:
    out: dict = {}
    cursor = out
    for p in parts[:-1]:
        cursor = cursor.setdefault(p, {})
    cursor[parts[-1]] = value
    return out


def resolve(config: str | dict | None = None, sets=(), pin_weights: bool = True,
            base: dict | None = None, **run_overrides) -> dict:
    """The full configuration: default, then the named/file overlay, then --set, then options.

    config: a named configuration, a YAML file, or a mapping {section: params} overlaid as
    a file's sections are (a resolved configuration is one: resolving it again gives it
    back). sets: 'KEY=VALUE' texts (`parse_set`) or (KEY, value) pairs.

    run_overrides are `run` keys from command-line options (case, seed, duration_s, ...);
    None values are ignored. pin_weights: record the neural observers' weights-file hashes
    (off for `quad train`, which makes the file). base: start from this resolved
    configuration (a bag's, for `quad replay`) instead of the defaults; its keys must be
    the defaults' (default_config).
    """
    resolved = default_config()
    for section, params in (base or {}).items():    # user observers' sections are new
        if section in resolved:
            _overlay(resolved[section], params, section, strict=True)
        else:
            resolved[section] = copy.deepcopy(params)
    if isinstance(config, dict):        # sections {section: params}, as a file holds them
        _overlay_file(resolved, config)
    elif config and config != 'default':
        if not isinstance(config, (str, Path)):
            raise ConfigError(f'config: a named configuration, a .yaml file or a mapping '
                              f'{{section: params}}, got {config!r}')
        path = _locate(str(config))
        _overlay_file(resolved, weights_beside(load_parameter_file(path), path.parent))
    for assignment in sets:
        parts, value = parse_set(assignment)
        _overlay(resolved, _nest(parts, value), '', strict=parts[0] in resolved)
    run = {k: v for k, v in run_overrides.items() if v is not None}
    if run:
        _overlay(resolved, {'run': run}, '', strict=True)
    validate(resolved)
    if pin_weights:
        record_weights(resolved)
        check_observers(resolved)
    return resolved


def set_observer_keys(cfg: dict, name: str, assignments) -> None:
    """`quad observer start ... --set NAME.KEY=VALUE`: into the observer's own section only
    (checked like `quad fly --set` for a section the configuration has, open otherwise)."""
    for assignment in assignments:
        parts, value = parse_set(assignment)
        if parts[0] != name:
            raise ConfigError(f'--set {assignment!r}: a started observer takes keys of its '
                              f'own section only ({name}.KEY=VALUE)')
        strict = name in cfg
        _overlay(cfg.setdefault(name, {}), _nest(parts[1:], value), name, strict=strict)


def check_observers(cfg: dict) -> None:
    """Build every observer of the run once, so a bad observer section (or an unknown
    observer) is a configuration error now, not a node dying at start-up."""
    classes = cfg['run']['observer_classes']
    for name in active_observers(cfg):
        check_observer(cfg, name, classes.get(name, name))


def check_observer(cfg: dict, name: str, class_spec: str) -> None:
    """Build one observer (built-in name or MODULE:CLASS) from cfg; ConfigError if it fails."""
    from quad_observers.registry import load_class, observer_config
    try:
        load_class(class_spec)(observer_config(cfg, name), 1.0 / float(cfg['run']['rate_hz']))
    except (ValueError, KeyError, TypeError) as exc:
        detail = f'missing key {exc}' if isinstance(exc, KeyError) else str(exc)
        raise ConfigError(f'observer {name!r}: {detail}') from None


#: The seed ranges (docs/configuration.md "Seeds"): a run's seed (every `quad fly`, `sweep`,
#: `study`, `replay`) is below 1,000,000; `quad train`'s data flights and `quad tune`'s trial
#: flights have their own reserved ranges, refused as run seeds, so every evaluation is out of
#: the sample that trained or tuned what it evaluates.
RUN_SEEDS = range(0, 1_000_000)
TRAINING_SEEDS = range(1_000_000, 2_000_000)
TUNING_SEEDS = range(2_000_000, 3_000_000)
TRAINING_SEED_BASE = TRAINING_SEEDS.start


def _seed_text(seeds: range) -> str:
    return f'[{seeds.start:,}, {seeds.stop:,})'


def check_seed(seed, seeds: range, what: str) -> int:
    """seed as an int if it is a whole number in `seeds`; ConfigError naming the ranges."""
    if isinstance(seed, bool) or not isinstance(seed, int) or seed not in seeds:
        raise ConfigError(f'{what} must be an integer in {_seed_text(seeds)}, got {seed!r} '
                          f'(run seeds {_seed_text(RUN_SEEDS)}; reserved: training data '
                          f'{_seed_text(TRAINING_SEEDS)}, tuning {_seed_text(TUNING_SEEDS)})')
    return seed


def weights_beside(sections: dict, folder: Path) -> dict:
    """A configuration file's sections with each relative `weights` path made absolute
    against the file's folder (so `quad tune`'s overlay names the weights it trained beside
    it, wherever the command runs); 'shipped', 'none', 'zero' and absolute paths stay."""
    from quad_observers.weights import WEIGHTS_KEYWORDS
    out = {}
    for name, params in sections.items():
        weights = params.get('weights') if isinstance(params, dict) else None
        if isinstance(weights, str) and weights not in WEIGHTS_KEYWORDS \
                and not Path(weights).expanduser().is_absolute():
            params = dict(params, weights=str((Path(folder) / weights).resolve()))
        out[name] = params
    return out


def record_weights(cfg: dict, names=None) -> None:
    """Pin each running neural observer's weights file (or those of `names`): its sha256
    goes into the configuration (and so into the bag); the observer refuses a file with
    another hash. `weights: none` and `zero` name no file (weights.NO_FILE)."""
    from quad_observers.weights import NO_FILE, file_sha256, resolve_path
    for name in (active_observers(cfg) if names is None else names):
        section = cfg.get(name, {})
        source = section.get('weights')
        if not isinstance(source, str) or source in NO_FILE:
            continue
        path = resolve_path(source)
        if source != 'shipped':
            section['weights'] = str(path)         # the bag records where it was
        if not path.is_file():
            raise ConfigError(f'{name}.weights: file not found: {path} (make one with '
                              f'`quad train --out FILE`, or set {name}.weights: none or zero)')
        sha = file_sha256(path)
        if section.get('weights_sha256') and section['weights_sha256'] != sha:
            raise ConfigError(f'{name}.weights: {path} has sha256 {sha}, the configuration '
                              f"asks for {section['weights_sha256']} (set "
                              f"{name}.weights_sha256='' to accept this file)")
        section['weights_sha256'] = sha


def validate(cfg: dict) -> None:
    """Cross-key checks every node relies on (each node validates its own section too)."""
    from quad_msgs_py.topics import validate_observer_name
    from quad_plant.params import vehicle_params
    from quad_plant.plant import steps_for
    run = cfg['run']
    rate = run['rate_hz']
    if not isinstance(rate, (int, float)) or not rate > 0:
        raise ConfigError(f'run.rate_hz must be a positive number, got {rate!r}')
    if run['case'] not in cfg['vehicle']['cases']:
        raise ConfigError(f"run.case {run['case']!r} is not one of "
                          f"{sorted(cfg['vehicle']['cases'])}")
    if run['mode'] not in ('lockstep', 'realtime'):
        raise ConfigError(f"run.mode must be lockstep or realtime, got {run['mode']!r}")
    if not run['duration_s'] > 0:
        raise ConfigError('run.duration_s must be positive')
    try:
        steps_for(run['duration_s'], rate, 'run.duration_s')
        steps_for(cfg['plant']['actuator']['delay_s'], rate, 'plant.actuator.delay_s')
        if cfg['plant']['noise']['enabled']:
            steps_for(cfg['plant']['noise']['hold_s'], rate, 'plant.noise.hold_s')
        for case in cfg['vehicle']['cases']:
            vehicle_params(cfg['vehicle'], case)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    check_seed(run['seed'], RUN_SEEDS, 'run.seed')
    training = cfg.get('training', {})
    for where, recipe in (('training', training), ('training.small', training.get('small', {}))):
        for key in ('seeds', 'validation_seeds'):
            for seed in recipe.get(key, []):
                check_seed(seed, TRAINING_SEEDS, f'{where}.{key}')
    if not run['timeout_s'] > 0:
        raise ConfigError('run.timeout_s must be positive')
    observers = run['observers']
    if not isinstance(observers, list) or not observers:
        raise ConfigError('run.observers must be a non-empty list of observer names')
    for name in observers:
        try:
            validate_observer_name(name)
        except ValueError as exc:
            raise ConfigError(f'run.observers: {exc}') from None
    if len(set(observers)) != len(observers):
        raise ConfigError(f'run.observers has duplicates: {observers}')
    feedback = cfg['controller']['feedback']
    if feedback not in active_observers(cfg) and not is_replay(cfg):
        raise ConfigError(f'controller.feedback {feedback!r} is not among the observers that '
                          f'run: {active_observers(cfg)}')
    if cfg['controller']['model'] not in ('nominal', 'case'):
        raise ConfigError("controller.model must be 'nominal' or 'case'")
    ctrl = cfg['controller']
    if not _positive_number(ctrl['fallback_timeout_s']):
        raise ConfigError(f"controller.fallback_timeout_s must be a positive number of "
                          f"seconds, got {ctrl['fallback_timeout_s']!r}")
    for name in ctrl['fallback_order']:
        try:
            validate_observer_name(name)
        except ValueError as exc:
            raise ConfigError(f'controller.fallback_order: {exc}') from None
    realtime = run['realtime']
    if not isinstance(realtime, dict):
        raise ConfigError(f'run.realtime must be a mapping, got {realtime!r}')
    for key in ('deadline_steps', 'lease_steps', 'max_catch_up_steps',
                'command_hold_limit_steps', 'max_gap_steps', 'deadline_grace_steps'):
        value = realtime.get(key)
        lowest = 0 if key == 'deadline_grace_steps' else 1
        if isinstance(value, bool) or not isinstance(value, int) or value < lowest:
            raise ConfigError(f'run.realtime.{key} must be an integer >= {lowest}, '
                              f'got {value!r}')
    from quad_msgs_py.faults import parse_schedule

    from .layout import process_groups, run_nodes
    try:
        process_groups(run.get('layout'), run_nodes(cfg))
        parse_schedule(run.get('faults'), run_nodes(cfg))
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    window = run['recorder_window_steps']
    if isinstance(window, bool) or not isinstance(window, int) or window < 1:
        raise ConfigError(f'run.recorder_window_steps must be an integer >= 1, got {window!r}')
    if not _positive_number(run['startup_timeout_s']):
        raise ConfigError('run.startup_timeout_s must be positive')
    # The cores check their own sections (gains, limits, filters): build them once now, so
    # a bad value is a configuration error here, not a node dying at start-up.
    from quad_plant.plant import Plant
    from quad_smc.controller import SlidingModeController, controller_model
    try:
        SlidingModeController(ctrl, controller_model(cfg), 1.0 / rate)
        Plant(cfg)
    except (ValueError, KeyError, TypeError) as exc:
        detail = f'missing key {exc}' if isinstance(exc, KeyError) else str(exc)
        raise ConfigError(detail) from None


def _positive_number(value) -> bool:
    return (not isinstance(value, bool) and isinstance(value, (int, float))
            and math.isfinite(value) and value > 0)


def to_parameter_file(cfg: dict) -> str:
    return yaml.safe_dump({s: {'ros__parameters': p} for s, p in cfg.items()},
                          sort_keys=False)


def canonical_json(cfg: dict) -> str:
    return json.dumps(cfg, sort_keys=True, separators=(',', ':'))


def config_hash(cfg: dict) -> str:
    return hashlib.sha256(canonical_json(cfg).encode()).hexdigest()
