"""Search spaces for tuning an observer (`quad tune`, docs/tuning.md): a plain declaration on
the observer class, no ROS and no optimiser here.

    class MyObserver(Observer):
        search_space = [SearchParam('tau_s', 0.01, 2.0, log=True)]

A SearchParam names a key of the observer's own configuration section and its range. A
vector key (`shape`, its length) is searched either element by element or, with `groups`,
one dimension per group of elements that share a value: channels the physics treats alike
(CHANNEL_GROUPS: x and y, which the symmetric vehicle and the isotropic gust treat alike; z,
which carries the thrust, the mass error of cases B and C and the climb; phi and theta alike;
psi, with its own inertia and no gust), so that each physically distinct channel can go its
own way while the observers' spaces keep comparable dimensions.

`dimensions(space)` lists the search's dimensions (name, low, high, log);
`section_overlay(space, values, section)` turns one point (dimension name -> value) into
the observer section's new values; `defaults_point(space, section)` is the configured
setting as a point (None where a group's elements differ or a value is out of range).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

__all__ = ['CHANNEL_GROUPS', 'POSITION_ANGLE', 'Dimension', 'SearchParam', 'SearchSpaceError',
           'defaults_point', 'dimensions', 'search_space_of', 'section_overlay']

#: The six measured channels (x, y, z, phi, theta, psi) grouped as the physics treats them
#: (module docstring): the built-in observers' poles and gains are searched in these groups.
CHANNEL_GROUPS = {'xy': (0, 1), 'z': (2,), 'phi_theta': (3, 4), 'psi': (5,)}
#: A coarser grouping (positions, angles), for a user's class that wants fewer dimensions.
POSITION_ANGLE = {'pos': (0, 1, 2), 'att': (3, 4, 5)}


class SearchSpaceError(ValueError):
    """A search space that cannot be searched (said why)."""


@dataclass(frozen=True)
class SearchParam:
    """One key of the observer's section: its range [low, high], searched on a log scale if
    `log`; a vector of `shape` numbers if shape is given, one dimension per element or per
    group (label -> element indices) if `groups`."""
    key: str
    low: float
    high: float
    log: bool = False
    shape: int | None = None
    groups: dict | None = None


class Dimension(NamedTuple):
    name: str            # 'key' for a scalar, 'key[label]' for a group, 'key[i]' for an element
    low: float
    high: float
    log: bool
    key: str
    indices: tuple | None     # the vector elements it sets (None: a scalar)


def _check(param: SearchParam, where: str) -> None:
    if not isinstance(param, SearchParam):
        raise SearchSpaceError(f'{where}: search_space entries must be SearchParam, got {param!r}')
    ok = all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
             for v in (param.low, param.high)) and param.low < param.high
    if not ok:
        raise SearchSpaceError(f'{where}.{param.key}: range must be two finite numbers, low < '
                               f'high, got [{param.low!r}, {param.high!r}]')
    if param.log and param.low <= 0:
        raise SearchSpaceError(f'{where}.{param.key}: a log range must be positive, got '
                               f'[{param.low}, {param.high}]')
    if param.shape is None:
        if param.groups:
            raise SearchSpaceError(f'{where}.{param.key}: groups need a vector shape')
        return
    if isinstance(param.shape, bool) or not isinstance(param.shape, int) or param.shape < 1:
        raise SearchSpaceError(f'{where}.{param.key}: shape must be a positive integer, got '
                               f'{param.shape!r}')
    if param.groups:
        seen = sorted(i for indices in param.groups.values() for i in indices)
        if seen != list(range(param.shape)):
            raise SearchSpaceError(f'{where}.{param.key}: groups {param.groups} must cover '
                                   f'the elements 0..{param.shape - 1} once each')


def dimensions(space, where: str = 'search_space') -> list[Dimension]:
    """The search's dimensions, in declaration order (names unique)."""
    out = []
    for param in space:
        _check(param, where)
        bounds = (float(param.low), float(param.high), bool(param.log), param.key)
        if param.shape is None:
            out.append(Dimension(param.key, *bounds, None))
        elif param.groups:
            out.extend(Dimension(f'{param.key}[{label}]', *bounds, tuple(indices))
                       for label, indices in param.groups.items())
        else:
            out.extend(Dimension(f'{param.key}[{i}]', *bounds, (i,)) for i in range(param.shape))
    names = [d.name for d in out]
    if len(set(names)) != len(names):
        raise SearchSpaceError(f'{where}: a key is declared twice: {names}')
    return out


def search_space_of(cls) -> list[SearchParam]:
    """The class's declared space; SearchSpaceError if it declares none."""
    space = getattr(cls, 'search_space', None)
    if not space:
        raise SearchSpaceError(f'{cls.__module__}.{cls.__qualname__} declares no search_space '
                               '(a list of quad_observers.search.SearchParam, docs/tuning.md)')
    dimensions(space, f'{cls.__qualname__}.search_space')
    return list(space)


def section_overlay(space, values: dict, section: dict) -> dict:
    """The observer section's keys set by the point `values` (dimension name -> value): a
    scalar key gets its value, a vector key a copy of the section's list with its searched
    elements replaced."""
    out: dict = {}
    for dim in dimensions(space):
        value = float(values[dim.name])
        if dim.indices is None:
            out[dim.key] = value
            continue
        if dim.key not in out:
            current = section.get(dim.key)
            if not isinstance(current, list):
                raise SearchSpaceError(f'{dim.key}: the section holds {current!r}, not a list '
                                       'to search')
            out[dim.key] = [float(v) for v in current]
        for i in dim.indices:
            out[dim.key][i] = value
    return out


def defaults_point(space, section: dict) -> dict | None:
    """The section's own setting as a point of the space, or None when it is not one (a
    group whose elements differ, a value outside the range or missing)."""
    point = {}
    for dim in dimensions(space):
        current = section.get(dim.key)
        try:
            values = [current] if dim.indices is None else [current[i] for i in dim.indices]
            values = [float(v) for v in values]
        except (TypeError, IndexError, ValueError):
            return None
        if len(set(values)) != 1 or not dim.low <= values[0] <= dim.high:
            return None
        point[dim.name] = values[0]
    return point
