"""QoS profiles of the quadsitl graph, and their rosbag2 (Jazzy) metadata form.

Publishers and subscribers of a topic both use ``qos_for(topic, realtime)``, so every pair
matches. The QoS is mode-dependent (docs/protocol.md "QoS", "Realtime"): in realtime the
estimate topics offer (and their readers request) a deadline and a liveliness lease
(``RealtimeQoS``, from ``run.realtime``), and the nodes that act on per-step data read it
through ``acting_reader_qos``: depth 1, so a node that falls behind gets the newest step and
never a backlog. Writers and the recorder keep depth 1000, so the bag stays complete.
"""
from __future__ import annotations

from collections.abc import Iterable
from typing import NamedTuple

from rclpy.duration import Duration

from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile,
                       ReliabilityPolicy)

from . import topics as _t

#: Every per-step topic (/clock included): nothing may be lost, a lagging reader is buffered.
STEP_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE,
                      liveliness=LivelinessPolicy.AUTOMATIC)
#: Latched state: /quad/feedback, /quad/sync/ready, /quad/sync/end (a late joiner gets the last).
# Depth 64, not 1: these topics have many writers (every node announces on
# /quad/sync/ready) and a keyless topic keeps one history for all of them, so a reader of
# depth 1 overwrote announcements that arrived in the same executor turn (measured: 2 of 8
# launches hung at startup). Each writer sends a handful of samples at most.
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=64,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL,
                         liveliness=LivelinessPolicy.AUTOMATIC)
#: /diagnostics: deep enough that a burst of events (a fuzz of bad input: measured, depth
#: 100 let 1115 of about 2040 events through) reaches the recorder.
DIAGNOSTICS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.VOLATILE,
                             liveliness=LivelinessPolicy.AUTOMATIC)
#: /quad/sync/recorder_progress.
SYNC_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE,
                      liveliness=LivelinessPolicy.AUTOMATIC)

#: A reader that only wants the newest sample (a client watching a live run's /clock): best
#: effort, depth 1, so a client starved of CPU reads the current sim time when it runs again
#: instead of working through a backlog (measured under a busy core: a reader with STEP_QOS
#: lagged the plant by 1-2.5 s of sim time). Matches the graph's reliable writers.
LATEST_ONLY_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                             reliability=ReliabilityPolicy.BEST_EFFORT,
                             durability=DurabilityPolicy.VOLATILE,
                             liveliness=LivelinessPolicy.AUTOMATIC)

_BY_TOPIC = {
    _t.CLOCK: STEP_QOS, _t.TRUTH: STEP_QOS, _t.MEASUREMENT: STEP_QOS, _t.WIND: STEP_QOS,
    _t.ROTOR_SPEEDS: STEP_QOS, _t.ROTOR_CMD: STEP_QOS, _t.CONTROL: STEP_QOS,
    _t.REFERENCE: STEP_QOS,
    _t.FEEDBACK: LATCHED_QOS, _t.SYNC_READY: LATCHED_QOS, _t.SYNC_END: LATCHED_QOS,
    _t.SYNC_MEMBERSHIP: LATCHED_QOS, _t.SYNC_JOINED: LATCHED_QOS,
    _t.DIAGNOSTICS: DIAGNOSTICS_QOS,
    _t.SYNC_PROGRESS: SYNC_QOS,
}


class RealtimeQoS(NamedTuple):
    """The realtime estimate topics' deadline and liveliness lease (nanoseconds)."""
    deadline_ns: int
    lease_ns: int


def realtime_qos(config: dict) -> RealtimeQoS | None:
    """From the resolved configuration: None in lockstep (no deadline, no lease), else
    `run.realtime.deadline_steps` and `lease_steps` as durations at `run.rate_hz`."""
    run = config['run']
    if run['mode'] != 'realtime':
        return None
    step_ns = 1e9 / float(run['rate_hz'])
    rt = run['realtime']
    return RealtimeQoS(int(round(rt['deadline_steps'] * step_ns)),
                       int(round(rt['lease_steps'] * step_ns)))


def _with(base: QoSProfile, realtime: RealtimeQoS | None, depth: int | None = None) -> QoSProfile:
    q = QoSProfile(history=base.history, depth=base.depth if depth is None else depth,
                   reliability=base.reliability, durability=base.durability,
                   liveliness=base.liveliness)
    if realtime is not None:
        q.deadline = Duration(nanoseconds=realtime.deadline_ns)
        q.liveliness_lease_duration = Duration(nanoseconds=realtime.lease_ns)
    return q


_REALTIME_ESTIMATE_QOS: dict[RealtimeQoS, QoSProfile] = {}


def qos_for(topic: str, realtime: RealtimeQoS | None = None) -> QoSProfile:
    """The QoS profile of a graph topic, for its writers and its complete readers (the
    recorder's, the plant's). ValueError if unknown. Estimate topics: STEP_QOS, in realtime
    with the deadline and the lease of `realtime` (offered by the writer, requested by the
    reader: a reader requesting none matches too).

    Returns a shared profile: do not modify it.
    """
    q = _BY_TOPIC.get(topic)
    if q is not None:
        return q
    if _t.observer_from_topic(topic) is not None:
        if realtime is None:
            return STEP_QOS
        if realtime not in _REALTIME_ESTIMATE_QOS:
            _REALTIME_ESTIMATE_QOS[realtime] = _with(STEP_QOS, realtime)
        return _REALTIME_ESTIMATE_QOS[realtime]
    raise ValueError(f'no QoS defined for topic {topic!r}: not a quadsitl graph topic')


def acting_reader_qos(topic: str, realtime: RealtimeQoS | None = None) -> QoSProfile:
    """The QoS of a reader that acts on a per-step topic (an observer's inputs, the
    controller's estimates): in lockstep qos_for(topic) (nothing may be lost: sim time waits);
    in realtime depth 1 (the newest step only: the node skips stale ones and counts them),
    with the estimate topics' deadline and lease."""
    if realtime is None:
        return qos_for(topic)
    base = qos_for(topic, realtime)
    return _with(base, realtime if _t.observer_from_topic(topic) is not None else None, depth=1)


# rosbag2 Jazzy (metadata version 9) writes policies as rmw's strings and durations as
# {sec, nsec}; "unspecified" durations (0) are what DDS reports as infinite.
_INFINITE_SEC = 9223372036
_INFINITE_NSEC = 854775807
_HISTORY = {HistoryPolicy.SYSTEM_DEFAULT: 'system_default', HistoryPolicy.KEEP_LAST: 'keep_last',
            HistoryPolicy.KEEP_ALL: 'keep_all', HistoryPolicy.UNKNOWN: 'unknown'}
_RELIABILITY = {ReliabilityPolicy.SYSTEM_DEFAULT: 'system_default',
                ReliabilityPolicy.RELIABLE: 'reliable',
                ReliabilityPolicy.BEST_EFFORT: 'best_effort',
                ReliabilityPolicy.UNKNOWN: 'unknown',
                ReliabilityPolicy.BEST_AVAILABLE: 'best_available'}
_DURABILITY = {DurabilityPolicy.SYSTEM_DEFAULT: 'system_default',
               DurabilityPolicy.TRANSIENT_LOCAL: 'transient_local',
               DurabilityPolicy.VOLATILE: 'volatile',
               DurabilityPolicy.UNKNOWN: 'unknown',
               DurabilityPolicy.BEST_AVAILABLE: 'best_available'}
# What a publisher's endpoint info reports for a system-default liveliness: automatic.
_LIVELINESS = {LivelinessPolicy.SYSTEM_DEFAULT: 'automatic',
               LivelinessPolicy.AUTOMATIC: 'automatic',
               LivelinessPolicy.MANUAL_BY_TOPIC: 'manual_by_topic',
               LivelinessPolicy.UNKNOWN: 'unknown',
               LivelinessPolicy.BEST_AVAILABLE: 'best_available'}


def _duration_lines(key: str, duration) -> list[str]:
    ns = int(duration.nanoseconds)
    if ns <= 0 or ns >= 2 ** 63 - 1:        # unspecified (0) or infinite
        sec, nsec = _INFINITE_SEC, _INFINITE_NSEC
    else:
        sec, nsec = divmod(ns, 1_000_000_000)
    return [f'  {key}:', f'    sec: {sec}', f'    nsec: {nsec}']


def offered_qos_yaml(qos: QoSProfile | Iterable[QoSProfile]) -> str:
    """The ``offered_qos_profiles`` string rosbag2 Jazzy stores for a channel.

    One profile (or a sequence of them, one per publisher) -> a YAML list of mappings with
    history, depth, reliability, durability, deadline, lifespan, liveliness,
    liveliness_lease_duration, avoid_ros_namespace_conventions, in yaml-cpp's block style
    (no trailing newline), e.g. for STEP_QOS::

        - history: keep_last
          depth: 1000
          reliability: reliable
          durability: volatile
          deadline:
            sec: 9223372036
            nsec: 854775807
          ...
    """
    profiles = [qos] if isinstance(qos, QoSProfile) else list(qos)
    if not profiles:
        raise ValueError('offered_qos_yaml needs at least one QoSProfile')
    lines: list[str] = []
    for p in profiles:
        if not isinstance(p, QoSProfile):
            raise ValueError(f'expected rclpy.qos.QoSProfile, got {type(p).__name__}')
        block = [f'history: {_HISTORY[p.history]}',
                 f'  depth: {int(p.depth)}',
                 f'  reliability: {_RELIABILITY[p.reliability]}',
                 f'  durability: {_DURABILITY[p.durability]}']
        block += _duration_lines('deadline', p.deadline)
        block += _duration_lines('lifespan', p.lifespan)
        block.append(f'  liveliness: {_LIVELINESS[p.liveliness]}')
        block += _duration_lines('liveliness_lease_duration', p.liveliness_lease_duration)
        block.append('  avoid_ros_namespace_conventions: '
                     + ('true' if p.avoid_ros_namespace_conventions else 'false'))
        block[0] = '- ' + block[0]
        lines += block
    return '\n'.join(lines)
