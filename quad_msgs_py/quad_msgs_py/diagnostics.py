"""/diagnostics content of the quadsitl graph: events and health.

An event (timeout, fallback, switch, ...) is one DiagnosticStatus named '<node>: event'
with KeyValues kind, t (sim seconds), t_ns (integer ns) and detail; the recorder and the
scorer read them back with :func:`parse_event` (score.json ``events``).
"""
from __future__ import annotations

import math

import numpy as np

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from .convert import MessageError, _set_stamp, as_int

__all__ = ['EVENT_KINDS', 'OK', 'WARN', 'ERROR', 'STALE', 'event_status', 'parse_event',
           'health_status', 'parse_health', 'diagnostic_array']

EVENT_KINDS = ('timeout', 'fallback', 'switch', 'nan', 'diverged', 'duplicate', 'late',
               'bad_input', 'observer', 'join', 'leave',   # observer: any other event an observer core reports
               'overload',   # realtime plant: the machine is not keeping up with the wall clock
               'param',      # a live parameter change (quad_msgs_py.parameters.param_detail)
               'fault')      # an injected fault began (quad_msgs_py.faults)
_ERROR_KINDS = frozenset({'diverged', 'nan'})
EVENT_SUFFIX = ': event'
HEALTH_SUFFIX = ': health'

OK = DiagnosticStatus.OK            # b'\x00'
WARN = DiagnosticStatus.WARN        # b'\x01'
ERROR = DiagnosticStatus.ERROR      # b'\x02'
STALE = DiagnosticStatus.STALE      # b'\x03'
_LEVELS = {0: OK, 1: WARN, 2: ERROR, 3: STALE}


def _level(level) -> bytes:
    if isinstance(level, (bytes, bytearray)):
        if len(level) == 1 and level[0] in _LEVELS:
            return bytes(level)
    elif not isinstance(level, bool) and isinstance(level, int) and level in _LEVELS:
        return _LEVELS[level]
    raise ValueError(f'diagnostic level must be OK/WARN/ERROR/STALE (0..3), got {level!r}')


def _node(node) -> str:
    if not isinstance(node, str) or not node or ':' in node:
        raise ValueError(f'node must be a non-empty name without ":", got {node!r}')
    return node


def event_status(node: str, kind: str, t_ns: int, detail: str = '') -> DiagnosticStatus:
    """The DiagnosticStatus of one event of ``node`` at sim time ``t_ns`` (integer ns).

    Level WARN, ERROR for 'diverged' and 'nan'; message = kind.
    """
    _node(node)
    if kind not in EVENT_KINDS:
        raise ValueError(f'unknown event kind {kind!r}; expected one of {EVENT_KINDS}')
    t_ns = as_int(t_ns, 't_ns (integer nanoseconds)')
    if not isinstance(detail, str):
        raise ValueError(f'detail must be a str, got {type(detail).__name__}')
    return DiagnosticStatus(
        level=ERROR if kind in _ERROR_KINDS else WARN,
        name=node + EVENT_SUFFIX, message=kind, hardware_id=node,
        values=[KeyValue(key='kind', value=kind),
                KeyValue(key='t', value=f'{t_ns / 1e9:.9f}'),
                KeyValue(key='t_ns', value=str(t_ns)),
                KeyValue(key='detail', value=detail)])


def parse_event(status) -> dict | None:
    """{'t': seconds, 't_ns', 'kind', 'detail', 'node'} of a status made by event_status;
    None for any other status (health, other tools' diagnostics, malformed events)."""
    name = getattr(status, 'name', None)
    if not isinstance(name, str) or not name.endswith(EVENT_SUFFIX):
        return None
    values = {kv.key: kv.value for kv in getattr(status, 'values', ())}
    kind = values.get('kind')
    if kind not in EVENT_KINDS:
        return None
    try:
        if 't_ns' in values:
            t_ns = int(values['t_ns'])
            t = t_ns / 1e9
        else:
            t = float(values['t'])
            t_ns = round(t * 1e9)
    except (KeyError, ValueError):
        return None
    if not math.isfinite(t):
        return None
    return {'t': t, 't_ns': t_ns, 'kind': kind, 'detail': values.get('detail', ''),
            'node': name[:-len(EVENT_SUFFIX)]}


def _fmt(v) -> str:
    if isinstance(v, bool):
        return 'true' if v else 'false'
    if isinstance(v, str):
        return v
    if isinstance(v, float):
        return repr(float(v))   # shortest exact round trip ('nan', 'inf' too); numpy floats
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, np.floating):
        return repr(float(v))
    raise ValueError(f'diagnostic value must be float, int, bool or str, got {type(v).__name__}')


def health_status(node: str, values: dict, level=OK, message: str = '') -> DiagnosticStatus:
    """A '<node>: health' status with one KeyValue per entry of ``values`` (floats written
    with repr, so they parse back exactly)."""
    _node(node)
    if not isinstance(message, str):
        raise ValueError(f'message must be a str, got {type(message).__name__}')
    kvs = []
    for k, v in values.items():
        if not isinstance(k, str) or not k:
            raise ValueError(f'diagnostic keys must be non-empty str, got {k!r}')
        kvs.append(KeyValue(key=k, value=_fmt(v)))
    return DiagnosticStatus(level=_level(level), name=node + HEALTH_SUFFIX, message=message,
                            hardware_id=node, values=kvs)


def parse_health(status) -> dict | None:
    """{'node', 'level' (int), 'message', 'values': {key: str}} of a health_status, else None."""
    name = getattr(status, 'name', None)
    if not isinstance(name, str) or not name.endswith(HEALTH_SUFFIX):
        return None
    level = status.level
    level = level[0] if isinstance(level, (bytes, bytearray)) else int(level)
    return {'node': name[:-len(HEALTH_SUFFIX)], 'level': level, 'message': status.message,
            'values': {kv.key: kv.value for kv in status.values}}


def diagnostic_array(stamp_ns: int, statuses) -> DiagnosticArray:
    """DiagnosticArray stamped ``stamp_ns`` (sim time) holding ``statuses``."""
    statuses = list(statuses)
    for s in statuses:
        if not isinstance(s, DiagnosticStatus):
            raise MessageError(f'diagnostic_array takes DiagnosticStatus, got {type(s).__name__}')
    msg = DiagnosticArray()
    _set_stamp(msg.header, stamp_ns, '')
    msg.status = statuses
    return msg
