"""Topic names, frames, observer names and message types of the quadsitl graph.

The one source of truth for the topic table (docs/protocol.md "Topics"): every node, the recorder, the scorer
and the tools take names and types from here, never from string literals of their own.
"""
from __future__ import annotations

import functools
import importlib
import re

# --- fixed topics (docs/protocol.md "Topics") -------------------------------------------------
CLOCK = '/clock'
TRUTH = '/quad/truth'
MEASUREMENT = '/quad/measurement'
WIND = '/quad/wind'
ROTOR_SPEEDS = '/quad/rotor_speeds'
ROTOR_CMD = '/quad/rotor_cmd'
CONTROL = '/quad/control'
REFERENCE = '/quad/reference'
FEEDBACK = '/quad/feedback'
DIAGNOSTICS = '/diagnostics'

# --- internal coordination (not recorded by default) ------------------------------------
SYNC_READY = '/quad/sync/ready'
SYNC_PROGRESS = '/quad/sync/recorder_progress'
SYNC_END = '/quad/sync/end'
#: launcher -> plant, controller, recorder: an observer is being added / removed (JSON)
SYNC_MEMBERSHIP = '/quad/sync/membership'
#: plant -> everyone: an observer joined the barrier at step k0 / left it after step k (JSON)
SYNC_JOINED = '/quad/sync/joined'
SYNC_TOPICS = (SYNC_READY, SYNC_PROGRESS, SYNC_END, SYNC_MEMBERSHIP, SYNC_JOINED)

# --- frames and joints -------------------------------------------------------------------
WORLD_FRAME = 'odom'        # ENU (REP-103)
BODY_FRAME = 'base_link'    # FLU
ROTOR_NAMES = ('rotor_1', 'rotor_2', 'rotor_3', 'rotor_4')

# --- observer names ----------------------------------------------------------------------
OBSERVER_NAME_PATTERN = re.compile(r'[a-z][a-z0-9_]*')
#: Names that can never be an observer: they are rows of the score table / topics of their own.
RESERVED_NAMES = frozenset({'measurement', 'reference'})
#: The diagnostic oracle's name: allowed as an observer *node* (it publishes the true state
#: on /observers/truth/estimate), but never scored as an observer.
ORACLE_NAME = 'truth'

_ESTIMATE_PREFIX = '/observers/'
_ESTIMATE_SUFFIX = '/estimate'
_ESTIMATE_RE = re.compile(r'/observers/([a-z][a-z0-9_]*)/estimate')


def validate_observer_name(name: str) -> str:
    """Return ``name`` if it is a valid observer name, else raise ValueError.

    Valid: a ROS name segment ``[a-z][a-z0-9_]*`` that is not reserved
    ('measurement', 'reference'). 'truth' (the oracle) is accepted; scorers skip it.
    """
    if not isinstance(name, str):
        raise ValueError(f'observer name must be a str, got {type(name).__name__}: {name!r}')
    if not OBSERVER_NAME_PATTERN.fullmatch(name):
        raise ValueError(
            f'invalid observer name {name!r}: must match [a-z][a-z0-9_]* '
            '(lower-case letter first, then lower-case letters, digits, underscores)')
    if name in RESERVED_NAMES:
        raise ValueError(
            f'observer name {name!r} is reserved (reserved: {", ".join(sorted(RESERVED_NAMES))})')
    return name


def estimate_topic(name: str) -> str:
    """'/observers/<name>/estimate' for a valid observer name (ValueError otherwise)."""
    return _ESTIMATE_PREFIX + validate_observer_name(name) + _ESTIMATE_SUFFIX


def observer_from_topic(topic: str) -> str | None:
    """The observer name of an estimate topic, or None if ``topic`` is not one."""
    if not isinstance(topic, str):
        return None
    m = _ESTIMATE_RE.fullmatch(topic)
    if m is None or m.group(1) in RESERVED_NAMES:
        return None
    return m.group(1)


# --- message types -----------------------------------------------------------------------
ODOMETRY_TYPE = 'nav_msgs/msg/Odometry'
ESTIMATE_TYPE = ODOMETRY_TYPE

#: topic -> ROS 2 type name, for the fixed topics of the table (estimates: ESTIMATE_TYPE).
MESSAGE_TYPES = {
    CLOCK: 'rosgraph_msgs/msg/Clock',
    TRUTH: ODOMETRY_TYPE,
    MEASUREMENT: 'geometry_msgs/msg/PoseWithCovarianceStamped',
    WIND: 'geometry_msgs/msg/Vector3Stamped',
    ROTOR_SPEEDS: 'sensor_msgs/msg/JointState',
    ROTOR_CMD: 'sensor_msgs/msg/JointState',
    CONTROL: 'geometry_msgs/msg/WrenchStamped',
    REFERENCE: ODOMETRY_TYPE,
    FEEDBACK: 'std_msgs/msg/String',
    DIAGNOSTICS: 'diagnostic_msgs/msg/DiagnosticArray',
}

# docs/protocol.md "Topics" table order; estimates go between the controller's topics and /quad/feedback.
_BEFORE_ESTIMATES = (CLOCK, TRUTH, MEASUREMENT, WIND, ROTOR_SPEEDS, ROTOR_CMD, CONTROL,
                     REFERENCE)
_AFTER_ESTIMATES = (FEEDBACK, DIAGNOSTICS)
#: Recorded topics that do not carry exactly one message per step.
NON_PER_STEP_TOPICS = frozenset(_AFTER_ESTIMATES)

_TYPE_NAME_RE = re.compile(r'([A-Za-z][A-Za-z0-9_]*)/(msg|srv|action)/([A-Z][A-Za-z0-9]*)')


def type_of(topic: str) -> str:
    """The type name of any graph topic, estimate topics included (ValueError if unknown)."""
    t = MESSAGE_TYPES.get(topic)
    if t is not None:
        return t
    if observer_from_topic(topic) is not None:
        return ESTIMATE_TYPE
    raise ValueError(f'unknown topic {topic!r}: not in the topic table (docs/protocol.md "Topics")')


@functools.lru_cache(maxsize=None)
def message_class(type_name: str):
    """Import the rclpy message class for 'pkg/msg/Type' (e.g. nav_msgs.msg.Odometry)."""
    m = _TYPE_NAME_RE.fullmatch(type_name) if isinstance(type_name, str) else None
    if m is None:
        raise ValueError(f'bad message type name {type_name!r}: expected "pkg/msg/Type"')
    pkg, kind, name = m.groups()
    try:
        module = importlib.import_module(f'{pkg}.{kind}')
    except ImportError as exc:
        raise ValueError(f'message type {type_name!r}: cannot import {pkg}.{kind} ({exc})') \
            from None
    try:
        return getattr(module, name)
    except AttributeError:
        raise ValueError(f'message type {type_name!r}: {pkg}.{kind} has no {name}') from None


def _estimate_entries(observers) -> list[tuple[str, str]]:
    if isinstance(observers, str):
        raise ValueError('observers must be a list of names, not a single str')
    seen = set()
    out = []
    for name in observers:
        validate_observer_name(name)
        if name in seen:
            raise ValueError(f'observer {name!r} listed twice')
        seen.add(name)
        out.append((estimate_topic(name), ESTIMATE_TYPE))
    return out


def recorded_topics(observers) -> list[tuple[str, str]]:
    """(topic, type name) of every topic the recorder records, in the topic table's order.

    ``observers``: the observer names whose estimates are recorded ('truth' included if the
    oracle runs). Raises ValueError on an invalid or repeated name.
    """
    est = _estimate_entries(observers)
    return ([(t, MESSAGE_TYPES[t]) for t in _BEFORE_ESTIMATES] + est
            + [(t, MESSAGE_TYPES[t]) for t in _AFTER_ESTIMATES])


def per_step_topics(observers) -> list[tuple[str, str]]:
    """The recorded topics that carry exactly one message per step (all but feedback and
    diagnostics); an observer's estimate: one per step it ran."""
    return [(t, ty) for t, ty in recorded_topics(observers) if t not in NON_PER_STEP_TOPICS]
