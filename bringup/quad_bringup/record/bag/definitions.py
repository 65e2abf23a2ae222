"""What a bag's topics are described by, and the package's error: the ros2msg message
definitions and RIHS01 type hashes of the installed share directories, and QoS profiles in
rosbag2's YAML form (docs/protocol.md "The bag"; the conventions: quad_bringup.record.bag).

Message definitions (.msg) and type hashes (.json) are read from the installed
``share/<pkg>/msg/`` directories (AMENT_PREFIX_PATH entries and ``sys.prefix``).
"""

from __future__ import annotations

import functools
import json
import os
import re
import sys
from pathlib import Path
from typing import Any

import yaml

DEFINITION_SEPARATOR = '\n' + '=' * 80 + '\n'
# rmw's RMW_DURATION_INFINITE as {sec, nsec}, what rosbag2 stores for "no deadline" etc.
INFINITE_DURATION = {'sec': 9223372036, 'nsec': 854775807}

_PRIMITIVES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring',
})
_TYPE_RE = re.compile(r'^([A-Za-z0-9_]+)/(?:msg/)?([A-Za-z0-9_]+)$')


class BagError(Exception):
    """A bag cannot be written, recovered or read; the message says why."""


# --------------------------------------------------------------------------------------
# Message definitions and type hashes from the installed share directories
# --------------------------------------------------------------------------------------

def _share_dirs() -> list[Path]:
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    seen: list[Path] = []
    for prefix in prefixes:
        share = Path(prefix) / 'share'
        if share not in seen:
            seen.append(share)
    return seen


def _split_type(type_name: str) -> tuple[str, str]:
    """'pkg/msg/Type' or 'pkg/Type' -> ('pkg', 'Type')."""
    match = _TYPE_RE.match(type_name.strip())
    if not match:
        raise BagError(
            f'message type {type_name!r} not understood: expected pkg/msg/Type or pkg/Type')
    return match.group(1), match.group(2)


@functools.lru_cache(maxsize=None)
def _definition_file(pkg: str, name: str, ext: str) -> Path:
    dirs = _share_dirs()
    for share in dirs:
        path = share / pkg / 'msg' / f'{name}{ext}'
        if path.is_file():
            return path
    raise BagError(
        f'no {ext} definition for {pkg}/msg/{name}: looked for {pkg}/msg/{name}{ext} under '
        + ', '.join(str(d) for d in dirs)
        + ' (is the message package installed? AMENT_PREFIX_PATH set?)')


@functools.lru_cache(maxsize=None)
def _msg_text(pkg: str, name: str) -> str:
    return _definition_file(pkg, name, '.msg').read_text(encoding='utf-8')


def _field_dependencies(text: str, pkg: str) -> set[str]:
    """The non-primitive field types of a .msg text, as 'pkg/Type' names."""
    deps: set[str] = set()
    for raw_line in text.splitlines():
        line = raw_line.split('#', 1)[0].strip()
        if not line:
            continue
        token = line.split(None, 1)[0]
        # strip array suffixes (T[], T[3], T[<=3]) and string bounds (string<=10)
        base = re.split(r'[\[<]', token, maxsplit=1)[0]
        if not base or base in _PRIMITIVES:
            continue
        if base == 'Header':
            deps.add('std_msgs/Header')
            continue
        parts = base.split('/')
        if len(parts) == 1:
            deps.add(f'{pkg}/{base}')
        elif len(parts) == 2:
            deps.add(base)
        elif len(parts) == 3 and parts[1] == 'msg':
            deps.add(f'{parts[0]}/{parts[2]}')
        else:
            raise BagError(f'field type {base!r} in {pkg} not understood')
    return deps


@functools.lru_cache(maxsize=None)
def _message_definition(pkg: str, name: str) -> str:
    seen: set[str] = set()

    def append(dep_pkg: str, dep_name: str, depth: int) -> str:
        if depth <= 0:
            raise BagError(f'message definition of {pkg}/msg/{name} nests too deep')
        text = _msg_text(dep_pkg, dep_name)
        out = [text]
        for dep in sorted(_field_dependencies(text, dep_pkg)):
            if dep in seen:
                continue
            seen.add(dep)
            sub_pkg, sub_name = dep.split('/')
            out.append(DEFINITION_SEPARATOR + f'MSG: {dep}\n' + append(sub_pkg, sub_name,
                                                                       depth - 1))
        return ''.join(out)

    return append(pkg, name, 50)


def message_definition(type_name: str) -> str:
    """The ros2msg schema text for ``type_name`` (e.g. 'nav_msgs/msg/Odometry'), as rosbag2
    writes it: the .msg text followed by every transitive dependency exactly once."""
    return _message_definition(*_split_type(type_name))


@functools.lru_cache(maxsize=None)
def _type_hash(pkg: str, name: str) -> str:
    path = _definition_file(pkg, name, '.json')
    full = f'{pkg}/msg/{name}'
    try:
        entries = json.loads(path.read_text(encoding='utf-8'))['type_hashes']
        for entry in entries:
            if entry['type_name'] == full:
                return str(entry['hash_string'])
    except (ValueError, KeyError, TypeError) as exc:
        raise BagError(f'{path}: not a type description file ({exc})') from None
    raise BagError(f'{path}: no type hash for {full}')


def type_hash(type_name: str) -> str:
    """The RIHS01 type hash of ``type_name`` from its installed .json type description."""
    return _type_hash(*_split_type(type_name))


def full_type_name(type_name: str) -> str:
    """'pkg/Type' or 'pkg/msg/Type' -> 'pkg/msg/Type', the name a bag records."""
    pkg, name = _split_type(type_name)
    return f'{pkg}/msg/{name}'


# --------------------------------------------------------------------------------------
# QoS profiles in rosbag2's (version 9) YAML form
# --------------------------------------------------------------------------------------

_QOS_KEYS = ('history', 'depth', 'reliability', 'durability', 'deadline', 'lifespan',
             'liveliness', 'liveliness_lease_duration', 'avoid_ros_namespace_conventions')
_QOS_DEFAULTS: dict[str, Any] = {
    'history': 'keep_last', 'depth': 10, 'reliability': 'reliable', 'durability': 'volatile',
    'deadline': INFINITE_DURATION, 'lifespan': INFINITE_DURATION, 'liveliness': 'automatic',
    'liveliness_lease_duration': INFINITE_DURATION, 'avoid_ros_namespace_conventions': False,
}


def _qos_enum(value: Any) -> str:
    name = getattr(value, 'name', value)  # rclpy policy enums have .name ('KEEP_LAST')
    return str(name).lower()


def _qos_duration(value: Any) -> dict[str, int]:
    if isinstance(value, dict):
        return {'sec': int(value['sec']), 'nsec': int(value['nsec'])}
    ns = getattr(value, 'nanoseconds', value)  # rclpy Duration
    ns = int(ns)
    if ns < 0 or ns >= INFINITE_DURATION['sec'] * 10**9 + INFINITE_DURATION['nsec']:
        return dict(INFINITE_DURATION)
    return {'sec': ns // 10**9, 'nsec': ns % 10**9}


def qos_yaml(*profiles: Any) -> str:
    """``offered_qos_profiles`` YAML text (rosbag2 Jazzy form) for BagWriter.add_topic.

    Each profile is a dict (missing keys default to keep_last/10/reliable/volatile/infinite
    durations/automatic) or an object with rclpy QoSProfile attributes. No profile: one
    default profile.
    """
    if not profiles:
        profiles = ({},)
    out = []
    for profile in profiles:
        get = (profile.get if isinstance(profile, dict)
               else lambda key, default, p=profile: getattr(p, key, default))
        item: dict[str, Any] = {}
        for key in _QOS_KEYS:
            value = get(key, _QOS_DEFAULTS[key])
            if key in ('history', 'reliability', 'durability', 'liveliness'):
                item[key] = _qos_enum(value)
            elif key in ('deadline', 'lifespan', 'liveliness_lease_duration'):
                item[key] = _qos_duration(value)
            elif key == 'depth':
                item[key] = int(value)
            else:
                item[key] = bool(value)
        out.append(item)
    return yaml.safe_dump(out, sort_keys=False, default_flow_style=False)


def parse_qos_yaml(text: str) -> list:
    """The QoS mappings of ``offered_qos_profiles`` YAML text (qos_yaml's output); [] for
    none; BagError if it is not such a sequence."""
    if not text or not text.strip():
        return []
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise BagError(f'offered_qos_profiles is not YAML: {exc}') from None
    if value is None:
        return []
    if not isinstance(value, list) or not all(isinstance(x, dict) for x in value):
        raise BagError('offered_qos_profiles must be a YAML sequence of QoS mappings '
                       f'(see qos_yaml()), got {text[:80]!r}')
    return value
