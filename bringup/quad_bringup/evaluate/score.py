"""Scores of a flight: Table 4's MSE per observer and state, and what the figures show.

Everything is computed from the flight's messages alone: those recorded in its bag (the
bag is the evidence, so `quad score BAG --format json` prints exactly the run's
score.json), or the same messages received as the in-process engine sends them
(`FlightData.receiving`, a flight scored without a bag), through the same decoders, so
both give the same score.
Fast (issue 12): the per-step topics are read chunk by chunk through the chunks' message
indexes (`BagReader.batches`) and decoded in bulk (`quad_msgs_py.wire.decode_many`,
bit-identical to deserializing each message and converting it); a batch holding a message
the bulk decoder refuses is decoded message by message, and a bag the bulk reading does not
take as the per-message reading would (a corrupt chunk, counts that disagree, ...) is read
message by message (`FlightData(bag, bulk=False)`), so the scores are the same either way.
The series are arrays (`Series`: sorted stamps, one row per stamp), a bag's preallocated
from its message counts: memory grows with the flight's steps (~0.8 KB a step for four
observers), not with the bag's bytes.
MSE = mean over samples of (x_true - x_hat)^2 per state (the paper's MATLAB mean()), over
the samples where both exist (an observer's active window); angle errors are wrapped.
Beyond Table 4 (issue 14, additive sections of schema 1): ``mse_rates``, the same MSE of the
six rate estimates (x_dot .. psi_dot, world velocity and Euler rates, not wrapped), and
``convergence``, each observer's time to converge after its reset (`convergence_row`).
A flight with live parameter changes (`param` events, `live_changes`) also gets
``segments``: the flight split at each change, each scored as the whole flight's ``mse`` and
``tracking_rmse`` (docs/protocol.md "Live parameter changes"); no such key otherwise.
"""
from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from rclpy.serialization import deserialize_message

from quad_msgs_py import convert as C
from quad_msgs_py import topics as T
from quad_msgs_py.diagnostics import parse_event, parse_health
from quad_plant.angles import wrap_angle_error
from quad_plant.dynamics import MEASURED_INDICES, MEASURED_NAMES, RATE_INDICES

from ..record.bag import BagError, open_bag

SCHEMA_VERSION = 1
TRACKING_WINDOW_START_S = 10.0
ANGLE_NAMES = {'phi', 'theta', 'psi'}
CONTROL_NAMES = ('U1', 'U2', 'U3', 'U4')
#: The rate estimates of `mse_rates`, paper order (indices RATE_INDICES of the state).
RATE_NAMES = ('x_dot', 'y_dot', 'z_dot', 'phi_dot', 'theta_dot', 'psi_dot')
#: The trailing window of the rolling RMS of `convergence_row`.
CONVERGENCE_WINDOW_S = 1.0
NEVER = 'never'


class ScoreError(Exception):
    """The bag cannot be scored (with what could still be read)."""


#: The topics the scorer reads besides the estimates (/observers/<name>/estimate).
SCORED_TOPICS = frozenset({T.TRUTH, T.MEASUREMENT, T.REFERENCE, T.CONTROL, T.DIAGNOSTICS,
                           T.FEEDBACK})
#: What a message the scorer cannot take raises (it is skipped and counted as a problem).
_UNDECODABLE = (C.MessageError, ValueError, TypeError, RuntimeError, AttributeError)


def _scored_type(topic: str) -> str | None:
    """The graph's type of a topic the scorer reads, None for a topic it leaves alone."""
    if topic in SCORED_TOPICS:
        return T.MESSAGE_TYPES[topic]
    if T.observer_from_topic(topic) is not None:
        return T.ESTIMATE_TYPE
    return None


#: The bulk decoder (quad_msgs_py.wire.decode_many: (stamps, values) of many payloads of
#: one type, bit-identical to the per-message decoders, MessageError if one is bad).
try:
    from quad_msgs_py.wire import decode_many as _decode_many
except Exception:            # pragma: no cover - no usable wire module: per message
    _decode_many = None
#: The series a bag's topic feeds, per type, decoded in bulk (`_decode_many`).
_BULK_TYPES = frozenset({'nav_msgs/msg/Odometry', 'geometry_msgs/msg/PoseWithCovarianceStamped',
                         'geometry_msgs/msg/WrenchStamped'})
#: Messages of one topic decoded per bulk call (bounds the payloads held: ~6 MB of
#: Odometry), whatever the bag's length.
_BULK_BATCH = 2048
_WIDTH = {T.TRUTH: 12, T.REFERENCE: 12, T.MEASUREMENT: 6, T.CONTROL: 4}
_NOT_SERIES = frozenset({T.DIAGNOSTICS, T.FEEDBACK})


class Series(Mapping):
    """One per-step series of a flight: stamp (int ns) -> value row (a copy), read-only.

    ``stamps`` (N,) int64, sorted, unique; ``array`` (N, n) float64, row i the value at
    stamps[i]. Iterates the stamps in order, as Python ints."""

    __slots__ = ('stamps', 'array', '_index')

    def __init__(self, stamps: np.ndarray, array: np.ndarray):
        self.stamps = stamps
        self.array = array
        self._index = None

    @classmethod
    def of(cls, mapping) -> 'Series':
        """A Series of a Series (itself) or of any {stamp: vector} mapping."""
        if isinstance(mapping, Series):
            return mapping
        stamps = np.array(sorted(mapping), dtype=np.int64)
        if not len(stamps):
            return cls(stamps, np.zeros((0, 0)))
        return cls(stamps, np.array([mapping[s] for s in stamps.tolist()], dtype=float))

    def _position(self, stamp):
        if self._index is None:
            self._index = dict(zip(self.stamps.tolist(), range(len(self.stamps))))
        try:
            return self._index.get(int(stamp))
        except (TypeError, ValueError):
            return None

    def __getitem__(self, stamp) -> np.ndarray:
        i = self._position(stamp)
        if i is None:
            raise KeyError(stamp)
        return self.array[i].copy()

    def __contains__(self, stamp) -> bool:
        return self._position(stamp) is not None

    def __len__(self) -> int:
        return len(self.stamps)

    def __iter__(self):
        return iter(self.stamps.tolist())

    def __repr__(self) -> str:
        return f'Series({len(self)} stamps, width {self.array.shape[1:]})'

    def take(self, keep: np.ndarray) -> 'Series':
        return Series(self.stamps[keep], self.array[keep])


class _Collector:
    """A series while it is read: rows in arrival order (with log times), then a Series
    of the first row per stamp (`series`). `reserve` preallocates the rows of a topic
    whose message count is known (a bag's): no parts to concatenate, no copies."""

    __slots__ = ('parts', 'log_times', 'stamps', 'rows', 'buffer', 'fill')

    def __init__(self):
        self.parts: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self.log_times: list[int] = []
        self.stamps: list[int] = []
        self.rows: list[np.ndarray] = []
        self.buffer = None           # (log_times, stamps, rows) preallocated
        self.fill = 0

    def reserve(self, n: int, width: int) -> None:
        if n > 0 and self.buffer is None and not self.parts:
            self.buffer = (np.empty(n, np.int64), np.empty(n, np.int64),
                           np.empty((n, width), dtype=float))

    def add(self, log_time: int, stamp: int, row) -> None:
        self.log_times.append(log_time)
        self.stamps.append(stamp)
        self.rows.append(row)

    def _flush(self) -> None:
        if self.stamps:
            self._append(np.array(self.log_times, dtype=np.int64),
                         np.array(self.stamps, dtype=np.int64),
                         np.array(self.rows, dtype=float))
            self.log_times, self.stamps, self.rows = [], [], []

    def _append(self, log_times, stamps, rows) -> None:
        buffer, m = self.buffer, len(stamps)
        if (buffer is not None and not self.parts and self.fill + m <= len(buffer[1])
                and rows.shape[1:] == buffer[2].shape[1:]):
            a, b = self.fill, self.fill + m
            buffer[0][a:b], buffer[1][a:b], buffer[2][a:b] = log_times, stamps, rows
            self.fill = b
            return
        if buffer is not None:       # it does not fit: parts from here on
            self.parts.append(tuple(x[:self.fill] for x in buffer))
            self.buffer, self.fill = None, 0
        self.parts.append((log_times, stamps, rows))

    def add_many(self, log_times: np.ndarray, stamps: np.ndarray, rows: np.ndarray) -> None:
        self._flush()
        if len(stamps):
            self._append(log_times, stamps, rows)

    def series(self, by_log_time: bool, width: int) -> Series:
        """The first row (by log time if by_log_time, stable; else in arrival order) of
        every stamp, sorted by stamp."""
        self._flush()
        if self.buffer is not None:
            log_times, stamps, rows = (x[:self.fill] for x in self.buffer)
            if self.fill < len(self.buffer[1]):
                log_times, stamps, rows = log_times.copy(), stamps.copy(), rows.copy()
            self.buffer = None
        elif self.parts:
            log_times = np.concatenate([p[0] for p in self.parts])
            stamps = np.concatenate([p[1] for p in self.parts])
            rows = np.concatenate([p[2] for p in self.parts])
        else:
            return Series(np.zeros(0, np.int64), np.zeros((0, width)))
        self.parts = []
        if by_log_time and len(log_times) > 1 and (np.diff(log_times) < 0).any():
            order = np.argsort(log_times, kind='stable')
            stamps, rows = stamps[order], rows[order]
        if len(stamps) > 1 and not (np.diff(stamps) > 0).all():
            stamps, first = np.unique(stamps, return_index=True)
            rows = rows[first]
        return Series(stamps, np.ascontiguousarray(rows, dtype=float))


def _skip_values(log_time: int, stamp: int, row) -> None:
    """add_values of a topic the scorer does not read."""


def _type_name(msg) -> str:
    """'pkg/msg/Type' of an rclpy message object (e.g. nav_msgs/msg/Odometry)."""
    cls = type(msg)
    return f"{cls.__module__.split('.')[0]}/msg/{cls.__name__}"


class FlightData:
    """The decoded per-step series of one flight, keyed by step stamps (ns).

    Two sources, the same decoders: a bag (``FlightData(bag_path)``, decoded in bulk, or
    message by message with ``bulk=False``) or a flight's messages as they are sent
    (`FlightData.receiving(cfg)`, fed by the in-process engine's ``on_message``, then
    `finish()`): the same messages give the same data, so the same score. The series
    (``truth``, ``measurement``, ``reference``, ``control``, ``estimates[name]``) are
    `Series`: read-only mappings stamp -> row with the arrays ``stamps`` and ``array``.

    From a bag, reads what can be read: a truncated bag up to its last complete chunk, a
    bag missing topics without them, a topic of the wrong type not at all; ``problems``
    says what was wrong and what that leaves unscored. Raises ScoreError (never anything
    else for a bad bag) when nothing of a quadsitl flight can be read: not a bag, a foreign
    bag, a bag cut before its first complete chunk.
    """

    def __init__(self, bag_path, *, bulk: bool = True):
        """bulk=False: every message deserialized and converted on its own (the reference
        path the bulk reading must equal; also what any bag the bulk reading does not
        take is read with)."""
        bag_path = Path(bag_path)
        try:
            reader = open_bag(bag_path)
        except BagError as exc:
            raise ScoreError(str(exc)) from None
        self._begin(bag_path, self._run_metadata(reader),
                    problems=list(getattr(reader, 'problems', [])),
                    complete=bool(getattr(reader, 'complete', True)))
        wanted = {topic: expected for topic, type_name in reader.topics.items()
                  if (expected := self._admit(topic, type_name)) is not None}
        self._topics = dict(reader.topics)
        self._accepted = set(wanted)
        classes = {topic: T.message_class(expected) for topic, expected in wanted.items()}
        if wanted and bulk and _decode_many is not None:
            try:
                self._read_bulk(reader, wanted, classes)
            except Exception:  # noqa: BLE001 - anything unusual: the per-message reading
                self._reset_series()
            else:
                self._end(reader.message_counts)
                return
        self._read_per_message(reader, wanted, classes)
        self._end(reader.message_counts)

    def _read_per_message(self, reader, wanted, classes) -> None:
        """Every message deserialized and converted on its own, in log-time order."""
        last_log = None
        try:
            for topic, _, log_time, data in (reader.messages(sorted(wanted)) if wanted
                                             else ()):
                try:
                    msg = deserialize_message(data, classes[topic])
                except _UNDECODABLE as exc:
                    self._skip(topic, exc)
                else:
                    self._take(topic, msg, log_time)
                last_log = log_time
        except Exception as exc:  # noqa: BLE001 - any reader failure: keep what was read
            self.complete = False
            upto = 'before any message' if last_log is None else (
                f'after log time {last_log / 1e9:.3f} s')
            why = str(exc) if isinstance(exc, BagError) else f'{type(exc).__name__}: {exc}'
            self.problems.append(f'reading stopped {upto}: {why}; scored the messages read '
                                 'before it')

    def _read_bulk(self, reader, wanted, classes) -> None:
        """The bag's messages topic by topic and chunk by chunk (BagReader.batches), the
        per-step types decoded in bulk (`_decode_many`, bit-identical to the per-message
        decoders), a batch holding a message the bulk decoder refuses per message, the few
        others (diagnostics, feedback) per message in log-time order. Gives the data of
        `_read_per_message`; raises (then that is used) on anything the reader would read
        differently message by message (a corrupt chunk, ...)."""
        pending: dict[str, tuple[list[int], list[bytes]]] = {}
        others: list[tuple[int, int, str, bytes]] = []
        counts = reader.message_counts()
        for topic, expected in wanted.items():
            if expected in _BULK_TYPES:
                self._collector(topic).reserve(counts.get(topic, 0), _WIDTH.get(topic, 12))
        for topic, _, log_times, payloads in reader.batches(sorted(wanted)):
            if wanted[topic] not in _BULK_TYPES:
                others.extend((t, len(others) + i, topic, d)
                              for i, (t, d) in enumerate(zip(log_times, payloads)))
                continue
            buf = pending.get(topic)
            if buf is None:
                buf = pending[topic] = ([], [])
            buf[0].extend(log_times)
            buf[1].extend(payloads)
            if len(buf[1]) >= _BULK_BATCH:
                self._decode_batch(topic, wanted[topic], classes[topic], *buf)
                pending[topic] = ([], [])
        for topic, buf in pending.items():
            if buf[1]:
                self._decode_batch(topic, wanted[topic], classes[topic], *buf)
        others.sort(key=lambda x: (x[0], x[1]))
        for log_time, _, topic, data in others:
            self._take_serialized(topic, classes[topic], data, log_time)

    def _take_serialized(self, topic, cls, data, log_time) -> None:
        """One serialized message, message by message: deserialized and taken, or skipped
        (counted) if it cannot be."""
        try:
            msg = deserialize_message(data, cls)
        except _UNDECODABLE as exc:
            self._skip(topic, exc, log_time)
        else:
            self._take(topic, msg, log_time)

    def _decode_batch(self, topic, type_name, cls, log_times, payloads) -> None:
        try:
            stamps, rows = _decode_many(type_name, payloads)
        except C.MessageError:
            # one is bad: this batch message by message (the per-message path's skips)
            for log_time, data in zip(log_times, payloads):
                self._take_serialized(topic, cls, data, log_time)
            return
        if topic not in self._checked:   # the bulk decoder agrees with the per-message one
            self._checked.add(topic)
            one = _Collector()
            self._add(topic, deserialize_message(payloads[0], cls), log_times[0], one)
            got = one.series(False, rows.shape[1])
            if not (got.stamps.tolist() == [int(stamps[0])]
                    and got.array[0].tobytes() == rows[0].tobytes()):
                raise RuntimeError(f'{topic}: the bulk decoder differs from the per-message '
                                   'one')
        self._collector(topic).add_many(np.array(log_times, dtype=np.int64), stamps, rows)

    @classmethod
    def load(cls, bag_path) -> 'FlightData':
        """FlightData(bag_path), or the data `write_run_scores` read from this very bag
        (same files, sizes and modification times) in this process, if it did: the
        post-flight plots do not read the bag again. That one kept flight is handed out
        once (then dropped, so no flight stays in memory for long)."""
        kept = _LAST.pop('data', None)
        key = _LAST.pop('key', None)
        if kept is not None and key is not None and key == _bag_signature(bag_path):
            return kept
        return cls(bag_path)

    @classmethod
    def receiving(cls, cfg: dict) -> 'FlightData':
        """Empty, to be fed every message of the flight of `cfg` as it is sent, then
        finished: ``data = FlightData.receiving(cfg); fly(cfg, on_message=data.add_message);
        data.finish()``. The run metadata is what the bag would store (`run_metadata`,
        through its JSON), so the data, and the score, equal those of the flight's bag."""
        from ..runinfo import quad_run_record, run_metadata
        data = cls.__new__(cls)
        data._begin(None, cls._parse_run(quad_run_record(run_metadata(cfg))['config']),
                    problems=[], complete=True)
        data._topics = {}
        data._by_log_time = False      # first per stamp in the order received
        return data

    def add_message(self, topic: str, msg, log_time: int) -> None:
        """One message of the flight (a received one; a bag's are read in the constructor):
        taken if the scorer reads its topic, skipped (and counted) if it cannot be.
        ``msg``: the serialized bytes (as the recorder writes them; of the graph's type of
        the topic), decoded as a bag's are (in bulk, `_BULK_BATCH` at a time), or an rclpy
        message object."""
        serialized = isinstance(msg, (bytes, bytearray, memoryview))
        if topic not in self._topics:
            if serialized:
                self._topics[topic] = (T.MESSAGE_TYPES.get(topic) or (
                    T.ESTIMATE_TYPE if T.observer_from_topic(topic) is not None else ''))
            else:
                self._topics[topic] = _type_name(msg)
            if self._admit(topic, self._topics[topic]) is not None:
                self._accepted.add(topic)
        if topic not in self._accepted:
            return
        if not serialized:
            self._take(topic, msg, log_time)
            return
        expected = _scored_type(topic)
        cls = self._classes.get(topic)
        if cls is None:
            cls = self._classes[topic] = T.message_class(expected)
        data = bytes(msg)
        if expected in _BULK_TYPES and _decode_many is not None:
            buf = self._pending.get(topic)
            if buf is None:
                buf = self._pending[topic] = ([], [])
            buf[0].append(log_time)
            buf[1].append(data)
            if len(buf[1]) >= _BULK_BATCH:
                del self._pending[topic]
                self._decode_received(topic, expected, cls, *buf)
            return
        self._take_serialized(topic, cls, data, log_time)

    def add_values(self, topic: str, row: np.ndarray, stamp: int) -> None:
        """One received per-step message as the values its decoder gives (the in-process
        engine's lean path, quad_msgs_py.round_trip: a row of what `add_message` of its
        bytes would take), stamped and logged at `stamp`. Topics the scorer does not read
        are skipped, as by `add_message`."""
        add = self._value_adders.get(topic)
        if add is None:
            if topic not in self._topics:
                self._topics[topic] = (T.MESSAGE_TYPES.get(topic) or (
                    T.ESTIMATE_TYPE if T.observer_from_topic(topic) is not None else ''))
                if self._admit(topic, self._topics[topic]) is not None:
                    self._accepted.add(topic)
            add = self._collector(topic).add if topic in self._accepted else _skip_values
            self._value_adders[topic] = add
        add(stamp, stamp, row)

    def _decode_received(self, topic, expected, cls, log_times, payloads) -> None:
        try:
            self._decode_batch(topic, expected, cls, log_times, payloads)
        except Exception:  # noqa: BLE001 - the bulk decoder disagrees: per message
            for log_time, data in zip(log_times, payloads):
                self._take_serialized(topic, cls, data, log_time)

    def finish(self) -> 'FlightData':
        """After the last received message: the same checks as a bag's (ScoreError if
        nothing can be scored). Returns self."""
        if not self._finished:
            pending, self._pending = self._pending, {}
            for topic, buf in pending.items():
                self._decode_received(topic, _scored_type(topic), self._classes[topic], *buf)
            self._end(dict)      # (message counts: only asked of a bag cut short)
        return self

    # --- the one path of every message, whatever its source --------------------------
    def _begin(self, bag_path, run, problems: list, complete: bool) -> None:
        self.bag_path = bag_path
        self.problems = problems
        self.complete = complete
        self.run = run
        # the series (Series after the end; _Collector while reading)
        self.truth: Series = Series(np.zeros(0, np.int64), np.zeros((0, 12)))
        self.measurement: Series = Series(np.zeros(0, np.int64), np.zeros((0, 6)))
        self.reference: Series = Series(np.zeros(0, np.int64), np.zeros((0, 12)))
        self.control: Series = Series(np.zeros(0, np.int64), np.zeros((0, 4)))
        self.estimates: dict[str, Series] = {}
        self._reset_series()
        self._by_log_time = True            # a bag's: first per stamp in log-time order
        self._checked: set[str] = set()     # topics whose bulk decoding was checked
        self._pending: dict[str, tuple[list[int], list[bytes]]] = {}   # received, undecoded
        self._classes: dict = {}
        self.events: list[dict] = []
        self.plant_health: dict = {}        # the plant's last health report (str values)
        self.health: dict[str, dict] = {}   # every node's last health report (str values)
        self.feedback: list[tuple[int, str]] = []
        self._accepted: set[str] = set()    # received topics the scorer reads
        self._undecodable: dict[str, int] = {}
        self._first_error = None
        self._finished = False

    def _admit(self, topic: str, type_name) -> str | None:
        """The expected type of a scored topic recorded with the graph's type ('pkg/Type'
        accepted for 'pkg/msg/Type'); a scored topic of another type is a problem (None),
        topics of no interest are left alone (None)."""
        expected = _scored_type(topic)
        if expected is None:
            return None
        if type_name not in (expected, expected.replace('/msg/', '/')):
            self.problems.append(f'{topic} has type {type_name or "(no schema)"}, not '
                                 f'{expected}: its messages were skipped')
            return None
        try:
            T.message_class(expected)
        except ValueError as exc:  # pragma: no cover - the graph's own types
            self.problems.append(f'{topic}: {exc}: its messages were skipped')
            return None
        return expected

    def _reset_series(self) -> None:
        self._series: dict[str, _Collector] = {}     # topic -> collector
        self._value_adders: dict = {}                # topic -> add of add_values
        self.events = []
        self.plant_health = {}
        self.health = {}
        self.feedback = []
        self._undecodable = {}
        self._first_error = None

    def _collector(self, topic) -> _Collector:
        c = self._series.get(topic)
        if c is None:
            c = self._series[topic] = _Collector()
        return c

    def _take(self, topic, msg, log_time) -> None:
        try:
            self._add(topic, msg, log_time, None if topic in _NOT_SERIES
                      else self._collector(topic))
        except _UNDECODABLE as exc:
            self._skip(topic, exc, log_time)

    def _skip(self, topic, exc, log_time=None) -> None:
        """Counts an undecodable message; the first one (by log time, then as met) is
        named in the problem."""
        self._undecodable[topic] = self._undecodable.get(topic, 0) + 1
        key = (log_time if log_time is not None else 0, sum(self._undecodable.values()))
        if self._first_error is None or (self._by_log_time and key < self._first_error[0]):
            self._first_error = (key, f'{topic}: {exc}')

    def _end(self, message_counts) -> None:
        bad = self._undecodable
        if bad:
            self.problems.append(
                f'{sum(bad.values())} messages could not be decoded and were skipped ('
                + ', '.join(f'{t}: {n}' for t, n in sorted(bad.items()))
                + f'; first: {self._first_error[1]})')
        self._make_series()
        self._drop_foreign_stamps()
        self._check(message_counts)
        self._finished = True

    def _make_series(self) -> None:
        """The collected rows as Series: the first row per stamp (the first message in
        log-time order from a bag, in the order received otherwise)."""
        for topic, collector in self._series.items():   # in the order topics came
            name = T.observer_from_topic(topic) if topic not in _WIDTH else None
            series = collector.series(self._by_log_time, _WIDTH.get(topic, 12))
            if topic == T.TRUTH:
                self.truth = series
            elif topic == T.MEASUREMENT:
                self.measurement = series
            elif topic == T.REFERENCE:
                self.reference = series
            elif topic == T.CONTROL:
                self.control = series
            elif name is not None and len(series):
                self.estimates[name] = series
        self._series = {}
        self._value_adders = {}

    def _drop_foreign_stamps(self) -> None:
        """Keep only messages stamped at a step of the flight (a stamp /quad/truth has):
        anything else on a recorded topic (a stamp before step 0, after the end, off the
        step grid) is not part of this flight and must not reach the scores or plots."""
        if not self.truth:
            return
        steps = self.truth.stamps
        dropped = 0
        for attr in ('measurement', 'reference', 'control'):
            series = getattr(self, attr)
            keep = np.isin(series.stamps, steps)
            if not keep.all():
                dropped += int(len(keep) - keep.sum())
                setattr(self, attr, series.take(keep))
        for name, series in self.estimates.items():
            keep = np.isin(series.stamps, steps)
            if not keep.all():
                dropped += int(len(keep) - keep.sum())
                self.estimates[name] = series.take(keep)
        if dropped:
            self.problems.append(f'{dropped} messages stamped outside the flight\'s steps '
                                 '(no /quad/truth at their stamp) were ignored')

    @classmethod
    def _run_metadata(cls, reader) -> dict | None:
        meta = reader.metadata('quad_run')
        if not meta or 'config' not in meta:
            return None
        return cls._parse_run(meta['config'])

    @staticmethod
    def _parse_run(text: str) -> dict:
        """The quad_run record's JSON; {'_unreadable': True} if not a run's."""
        try:
            run = json.loads(text)
        except ValueError:
            run = None
        if not isinstance(run, dict) or not isinstance(run.get('config', {}), dict):
            return {'_unreadable': True}
        return run

    def _check(self, message_counts) -> None:
        """Problems for what is missing, or ScoreError if nothing can be scored
        (message_counts() -> {topic: n}: what the source holds)."""
        path = self.bag_path if self.bag_path is not None else 'the flight\'s messages'
        if not (self.truth or self.measurement or self.estimates or self.control
                or self.reference):
            topics = self._topics
            if not self.complete:
                why = ('the bag is cut short and holds no complete chunk of flight data'
                       if not any(message_counts().values()) else
                       'the bag is cut short and its readable part holds no flight data')
            elif not topics:
                why = 'the bag holds no topics'
            elif not self._accepted:
                why = ('not a quadsitl flight: no topic is a scored graph topic of the graph\'s '
                       'type (/quad/truth, /quad/measurement, /quad/control, '
                       '/observers/<name>/estimate, ...)')
            else:
                why = 'no flight data (/quad/truth, /quad/measurement, estimates, control)'
            listed = ', '.join(f'{t} [{ty or "?"}]' for t, ty in sorted(topics.items())[:8])
            more = f' (+{len(topics) - 8} more)' if len(topics) > 8 else ''
            detail = f'; topics: {listed}{more}' if topics else ''
            notes = f'; {"; ".join(self.problems)}' if self.problems else ''
            raise ScoreError(f'{path}: nothing to score: {why}{detail}{notes}')
        if self.run is None:
            self.problems.append('no quad_run metadata: case, seed and duration unknown')
        elif self.run.get('_unreadable'):
            self.run = None
            self.problems.append('quad_run metadata is not the expected JSON object: case, '
                                 'seed and duration unknown')
        if not self.truth:
            self.problems.append('no /quad/truth messages: nothing to score against, no MSE '
                                 'and no tracking RMSE')
        else:
            if not self.estimates:
                self.problems.append('no observer estimates (/observers/<name>/estimate): '
                                     'only the measurement row is scored'
                                     if self.measurement else 'no observer estimates')
            if not self.measurement:
                self.problems.append('no /quad/measurement messages: no measurement row')
            if not self.reference:
                self.problems.append('no /quad/reference messages: no tracking RMSE')
            configured = (self.run or {}).get('observers')
            if isinstance(configured, list):
                missing = [n for n in configured if isinstance(n, str)
                           and n != T.ORACLE_NAME and n not in self.estimates]
                if missing and self.estimates:
                    self.problems.append('configured observers without estimates in the bag: '
                                         + ', '.join(missing))
        if not self.control:
            self.problems.append('no /quad/control messages: no control effort')

    def _add(self, topic, msg, log_time, series: _Collector):
        """One decoded message into its series (the first per stamp is kept at the end)."""
        if topic == T.TRUTH or topic == T.REFERENCE:
            series.add(log_time, C.header_ns(msg), C.odometry_to_state(msg))
        elif topic == T.MEASUREMENT:
            series.add(log_time, C.header_ns(msg), C.msg_to_measurement(msg))
        elif topic == T.CONTROL:
            series.add(log_time, C.header_ns(msg), C.wrench_to_control(msg))
        elif topic == T.DIAGNOSTICS:
            for status in msg.status:
                event = parse_event(status)
                if event is not None:
                    self.events.append(event)
                health = parse_health(status)
                if health is not None:
                    self.health[health['node']] = health['values']
                    if health['node'] == 'plant':
                        self.plant_health = health['values']
        elif topic == T.FEEDBACK:
            self.feedback.append((log_time, msg.data))
        elif T.observer_from_topic(topic) is not None:
            series.add(log_time, C.header_ns(msg), C.odometry_to_state(msg))


def _window_mask(stamps: np.ndarray, window):
    if window is None:
        return np.ones(len(stamps), bool)
    t = stamps / 1e9
    return (t >= window[0] - 1e-12) & (t <= window[1] + 1e-12)


def _common(a: Series, b: Series) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(stamps both have, sorted; their rows in a; in b)."""
    stamps, ia, ib = np.intersect1d(a.stamps, b.stamps, assume_unique=True,
                                    return_indices=True)
    return stamps, ia, ib


def _scored_samples(truth, values, window):
    """(stamps, truth rows, value rows) of the stamps both have within `window`, or None."""
    truth, values = Series.of(truth), Series.of(values)
    stamps, it, iv = _common(truth, values)
    if len(stamps):
        mask = _window_mask(stamps, window)
        stamps, it, iv = stamps[mask], it[mask], iv[mask]
    if not len(stamps):
        return None
    return stamps, truth.array[it], values.array[iv]


def _mse_of(x_true, est, names, stamps) -> dict:
    """{name: MSE of column j} (angle errors wrapped) plus the samples' n and window."""
    row = {}
    for j, name in enumerate(names):
        err = x_true[:, j] - est[:, j]
        if name in ANGLE_NAMES:
            err = wrap_angle_error(err)
        row[name] = float(np.mean(err ** 2))
    row.update(n=int(len(stamps)), t_start=float(stamps[0] / 1e9), t_end=float(stamps[-1] / 1e9))
    return row


def mse_row(truth, values, indices, window=None) -> dict | None:
    """MSE per measured state of `values` (stamp -> vector: a Series or any mapping)
    against truth."""
    samples = _scored_samples(truth, values, window)
    if samples is None:
        return None
    stamps, x_true, est = samples
    est = est[:, list(indices)] if est.shape[1] == 12 else est
    return _mse_of(x_true[:, list(MEASURED_INDICES)], est, MEASURED_NAMES, stamps)


def mse_rates_row(truth, values, window=None) -> dict | None:
    """MSE per rate state (x_dot, y_dot, z_dot, phi_dot, theta_dot, psi_dot: indices
    RATE_INDICES of the paper-order state) of `values` (12-wide estimates) against truth,
    over the samples mse_row scores (the stamps both have, within `window`); rates are not
    wrapped. None without such samples or for values that are not 12-wide."""
    array = Series.of(values).array
    if array.ndim != 2 or array.shape[1] != 12:
        return None
    samples = _scored_samples(truth, values, window)
    if samples is None:
        return None
    stamps, x_true, est = samples
    return _mse_of(x_true[:, list(RATE_INDICES)], est[:, list(RATE_INDICES)], RATE_NAMES, stamps)


def noise_threshold(run) -> tuple[list | None, str | None]:
    """(sigma per measured channel, None) from the run's stored configuration:
    sqrt(plant.noise.variance[j]) for x, y, z, phi, theta, psi; or (None, why not) when the
    configuration has no readable variance, the noise is disabled or a variance is not > 0
    (then no rolling RMS can fall below it: `convergence` has no threshold)."""
    noise = _dig(run or {}, 'config', 'plant', 'noise')
    variance = noise.get('variance') if isinstance(noise, dict) else None
    if not (isinstance(variance, (list, tuple)) and len(variance) == 6
            and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                    and math.isfinite(v) for v in variance)):
        return None, ('no plant.noise.variance (6 numbers) in the run\'s configuration: no '
                      'threshold')
    if noise.get('enabled') is False:
        return None, 'measurement noise disabled (plant.noise.enabled false): no threshold'
    if any(v <= 0 for v in variance):
        return None, 'a measurement-noise variance is not > 0: no threshold'
    return [math.sqrt(float(v)) for v in variance], None


def convergence_row(truth, values, sigma, window_s: float = CONVERGENCE_WINDOW_S,
                    reason: str | None = None) -> dict | None:
    """An observer's time to converge after its reset (its first estimate), or 'never'.

    Over the stamps truth and `values` both have (the whole flight, not a score window):
    per measured channel j (x, y, z, phi, theta, psi; angle errors wrapped as in mse_row),
    the rolling RMS at a stamp t is sqrt(mean of err_j^2 over the samples in (t - window_s,
    t]); it counts only from t >= t0 + window_s (t0: the first estimate, so a full window of
    estimates lies behind it). The observer has converged at the first such t from which
    every channel's rolling RMS stays < sigma[j] up to its last estimate. ``t_s`` = t - t0,
    ``t_abs_s`` = t, both 'never' if the last counted window fails or none counts (fewer than
    window_s of estimates); ``final_rms``: the last window's RMS per channel (None if none
    counts). sigma None (no threshold, `reason` says why): t_s and t_abs_s None. Later
    resets (a realtime `late` reset, a restart under the same name) are not separated: the
    clock starts at the first estimate. None if truth and values share no stamp."""
    truth, values = Series.of(truth), Series.of(values)
    stamps, it, iv = _common(truth, values)
    if not len(stamps):
        return None
    est = values.array[iv]
    est = est[:, list(MEASURED_INDICES)] if est.shape[1] == 12 else est
    err = truth.array[it][:, list(MEASURED_INDICES)] - est
    for j, name in enumerate(MEASURED_NAMES):
        if name in ANGLE_NAMES:
            err[:, j] = wrap_angle_error(err[:, j])
    e2 = err ** 2
    n = len(stamps)
    width = int(round(window_s * 1e9))
    t0 = int(stamps[0])
    lo = np.searchsorted(stamps, stamps - width, side='right')     # window: stamps[lo..i]
    count = np.arange(1, n + 1) - lo
    first = int(np.searchsorted(stamps, t0 + width, side='left'))  # first counted window
    row = {'t_s': NEVER, 't_abs_s': NEVER, 'reset_t_s': t0 / 1e9,
           't_end': float(stamps[-1] / 1e9), 'n': int(n), 'window_s': float(window_s),
           'threshold': None if sigma is None else [float(s) for s in sigma],
           'final_rms': None}
    if first < n:
        last = e2[lo[-1]:]
        row['final_rms'] = [float(v) for v in np.sqrt(np.mean(last, axis=0))]
    if sigma is None:
        row.update(t_s=None, t_abs_s=None, reason=reason or 'no threshold')
        return row
    if first >= n:
        return row
    sig = np.asarray(sigma, dtype=float)
    # Cumulative sums of the squared errors, each capped at twice the largest window's
    # count times sigma^2: a capped sample alone puts its window above the threshold (as it
    # was), and the sums stay small enough that their differences keep their precision
    # after a diverging stretch; a non-finite error counts as capped.
    cap = 2.0 * float(count.max()) * sig ** 2
    e2c = np.where(np.isfinite(e2), np.minimum(e2, cap), cap)
    sums = np.concatenate([np.zeros((1, e2c.shape[1])), np.cumsum(e2c, axis=0)])
    mean_sq = (sums[1:] - sums[lo]) / count[:, None]
    rms = np.sqrt(np.maximum(mean_sq, 0.0))
    ok = (rms < sig).all(axis=1)[first:]
    bad = np.flatnonzero(~ok)
    if not len(bad):
        at = first
    elif bad[-1] == len(ok) - 1:
        return row
    else:
        at = first + int(bad[-1]) + 1
    row.update(t_s=(int(stamps[at]) - t0) / 1e9, t_abs_s=float(stamps[at] / 1e9))
    return row


def _dig(mapping, *keys):
    """mapping[k0][k1]... or None when a level is missing or not a mapping."""
    for key in keys:
        if not isinstance(mapping, dict):
            return None
        mapping = mapping.get(key)
    return mapping


def _mse_rows(data: FlightData, truth, window) -> dict:
    """score.json's `mse`: each observer's row (not the oracle's) and the measurement's,
    over `window` (None: every sample)."""
    mse = {}
    for name in sorted(data.estimates):
        if name == T.ORACLE_NAME:
            continue                      # the oracle is never scored as an observer
        row = mse_row(truth, data.estimates[name], MEASURED_INDICES, window)
        if row is not None:
            mse[name] = row
    meas = mse_row(truth, data.measurement, range(6), window)
    if meas is not None:
        mse['measurement'] = meas
    return mse


def _tracking_rmse(truth: Series, reference: Series, t0: float, t1: float) -> dict:
    """RMS of reference - truth in x, y, z, psi (wrapped) over the stamps both have in
    [t0, t1] s, with that `window`; {} without such stamps."""
    tracking = {}
    ref_stamps, it, ir = _common(truth, reference)
    if len(ref_stamps):
        mask = (ref_stamps / 1e9 >= t0 - 1e-12) & (ref_stamps / 1e9 <= t1 + 1e-12)
        sel = ref_stamps[mask]
        if len(sel):
            x = truth.array[it[mask]]
            r = reference.array[ir[mask]]
            for name, i in (('x', 0), ('y', 2), ('z', 4), ('psi', 10)):
                err = r[:, i] - x[:, i]
                if name == 'psi':
                    err = wrap_angle_error(err)
                tracking[name] = float(math.sqrt(np.mean(err ** 2)))
            tracking['window'] = [float(sel[0] / 1e9), float(sel[-1] / 1e9)]
    return tracking


def live_changes(events) -> tuple[list[dict], list[str]]:
    """The live parameter changes of a flight (docs/protocol.md "Live parameter changes"),
    from its `param` events (FlightData.events, or any dicts with node, kind, detail):
    ([{'node', 'step', 'changes'}] sorted by step, then node, in the order the events came
    otherwise; step and changes are the detail's, quad_msgs_py.parameters.parse_param_detail),
    problems for a `param` event whose detail is not one)."""
    from quad_msgs_py.parameters import parse_param_detail
    out, problems = [], []
    for event in events:
        if event.get('kind') != 'param':
            continue
        try:
            step, changes = parse_param_detail(event.get('detail'))
        except ValueError as exc:
            problems.append(f"param event of {event.get('node', '?')} at t = "
                            f"{event.get('t', float('nan')):.3f} s not read: {exc}")
            continue
        out.append({'node': event.get('node'), 'step': step, 'changes': changes})
    out.sort(key=lambda c: (c['step'], str(c['node'])))
    return out, problems


def _segments(data: FlightData, changes: list[dict], rate, stamps: np.ndarray, window,
              tracking_window, problems: list) -> list[dict]:
    """score.json's `segments`: the flight split at each distinct step of a live change
    (docs/protocol.md "Live parameter changes"), each scored as the whole flight's `mse`
    (and `tracking_rmse`) rows are, over its steps (within `window` and, for the tracking,
    the whole flight's tracking window)."""
    try:
        rate = float(rate)
    except (TypeError, ValueError):
        problems.append('live parameter changes, but no rate_hz in the run configuration: '
                        'no segments')
        return []
    if not len(stamps):
        return []
    n_steps = int(round(int(stamps[-1]) * rate / 1e9)) + 1
    after = [c for c in changes if c['step'] >= n_steps]
    for c in after:
        problems.append(f"live change of {c['node']} from step {c['step']}, after the "
                        f'flight\'s last step {n_steps - 1}: in no segment')
    starts = sorted({0} | {c['step'] for c in changes if c['step'] < n_steps})
    truth, reference = Series.of(data.truth), Series.of(data.reference)
    out = []
    for a, b in zip(starts, starts[1:] + [n_steps]):
        t_a, t_last = C.stamp_ns(a, rate) / 1e9, C.stamp_ns(b - 1, rate) / 1e9
        lo, hi = (t_a, t_last) if window is None else (max(t_a, window[0]),
                                                       min(t_last, window[1]))
        mse = _mse_rows(data, truth, (lo, hi)) if lo <= hi else {}
        t0, t1 = max(t_a, tracking_window[0]), min(t_last, tracking_window[1])
        out.append({'from_step': a, 'to_step': b, 'from_s': t_a,
                    'to_s': C.stamp_ns(b, rate) / 1e9,
                    'changes': [c for c in changes if c['step'] == a],
                    'mse': mse,
                    'tracking_rmse': _tracking_rmse(truth, reference, t0, t1) if t0 <= t1
                    else {}})
    return out


def score_flight(data: FlightData, window=None) -> dict:
    run = data.run or {}
    problems = list(data.problems)
    rate = _dig(run, 'config', 'run', 'rate_hz')
    duration = _dig(run, 'config', 'run', 'duration_s')
    rate = rate if isinstance(rate, (int, float)) else None
    duration = duration if isinstance(duration, (int, float)) else None
    mse = _mse_rows(data, data.truth, window)
    # Issue 14: the rate estimates' MSE (as mse's, same window) and the time to converge
    # after the reset (the whole flight), for the same observers (not the measurement).
    mse_rates, convergence = {}, {}
    sigma, no_threshold = noise_threshold(run)
    for name in sorted(data.estimates):
        if name == T.ORACLE_NAME:
            continue
        row = mse_rates_row(data.truth, data.estimates[name], window)
        if row is not None:
            mse_rates[name] = row
        row = convergence_row(data.truth, data.estimates[name], sigma, reason=no_threshold)
        if row is not None:
            convergence[name] = row

    # Steps: the truth's; without truth, the longest per-step series the bag holds.
    truth, reference = Series.of(data.truth), Series.of(data.reference)
    stepped = truth if len(truth) else max(
        [Series.of(data.measurement), Series.of(data.control), reference,
         *map(Series.of, data.estimates.values())], key=len)
    stamps = stepped.stamps
    t_end = float(stamps[-1] / 1e9) if len(stamps) else 0.0
    t0 = TRACKING_WINDOW_START_S if window is None else window[0]
    t1 = t_end if window is None else window[1]
    tracking = _tracking_rmse(truth, reference, t0, t1)
    control = {}
    controls = Series.of(data.control)
    if len(controls):
        U = controls.array[_window_mask(controls.stamps, window)]
        if len(U):
            for j, name in enumerate(CONTROL_NAMES):
                control[name] = {'total_variation': float(np.sum(np.abs(np.diff(U[:, j])))),
                                 'rms': float(math.sqrt(np.mean(U[:, j] ** 2)))}

    events = sorted(data.events, key=lambda e: (e['t'], e['kind'], e['detail']))
    events = [{'t': e['t'], 'kind': e['kind'], 'detail': e['detail']} for e in events]
    expected = int(round(duration * rate)) if duration and rate else None
    if any(e['kind'] == 'diverged' for e in events):
        outcome = 'diverged'
    elif expected is not None and len(stamps) < expected:
        outcome = 'aborted'
    else:
        outcome = 'completed'
    if not getattr(data, 'complete', True) and len(stamps):
        if expected is not None and len(stamps) >= expected:
            problems.append(f'unfinished bag, but all {expected} expected steps were read '
                            'and scored')
        else:
            of = f', of the {expected} expected ({duration:g} s)' if expected else ''
            problems.append(f'incomplete bag: scored the {len(stamps)} steps up to t = '
                            f'{t_end:.3f} s that could be read{of}'
                            + ('; outcome aborted because steps are missing'
                               if outcome == 'aborted' else ''))
    if window is not None and data.truth and not mse:
        problems.append(f'window [{window[0]:g}, {window[1]:g}] s holds no scored samples '
                        f'(the bag has steps from {stamps[0] / 1e9:.3f} to {t_end:.3f} s)')
    feedback = _dig(run, 'config', 'controller', 'feedback')
    if not isinstance(feedback, str):
        feedback = data.feedback[0][1] if data.feedback else None
    case = run.get('case', _dig(run, 'config', 'run', 'case'))
    seed = run.get('seed', _dig(run, 'config', 'run', 'seed'))
    result = {'schema': SCHEMA_VERSION, 'case': case, 'seed': seed, 'duration_s': duration,
              'steps': int(len(stamps)), 'feedback': feedback, 'mse': mse,
              'tracking_rmse': tracking, 'control': control, 'events': events,
              'outcome': outcome, 'plant': _plant_counts(data.plant_health),
              'mse_rates': mse_rates, 'convergence': convergence}
    stale = _stale_counts(data, rate)
    if stale:
        result['stale'] = stale
    if any(e['kind'] == 'param' for e in data.events):
        changes, unread = live_changes(data.events)
        problems += unread
        segments = _segments(data, changes, rate, stamps, window, (t0, t1), problems)
        if segments:
            result['segments'] = segments
    if window is not None:
        result['window'] = [float(window[0]), float(window[1])]
    if problems:
        result['problems'] = problems
    return result


def _stale_counts(data, rate) -> dict:
    """Realtime: the steps each acting node skipped as stale (docs/protocol.md "Realtime"),
    as it last reported them (`stale_steps` at `step` in its health), beside the count read
    from the bag over the same steps: the controller's steps without a command, an observer's
    steps without an estimate from its first one on (its `nan` steps, not published, not
    counted). {} in lockstep (no node reports stale steps)."""
    out = {}
    try:
        rate = float(rate)
    except (TypeError, ValueError):
        return out
    for node, values in sorted(data.health.items()):
        try:
            reported, at = int(values['stale_steps']), int(values['step'])
        except (KeyError, ValueError):
            continue
        if node == 'controller':
            series = Series.of(data.control)
        elif node in data.estimates:
            series = Series.of(data.estimates[node])
        else:
            continue
        steps = np.unique(np.rint(series.stamps * rate / 1e9).astype(np.int64))
        first = 0 if node == 'controller' or not len(steps) else int(steps[0])
        held = int(np.count_nonzero((steps >= first) & (steps <= at)))
        nan_steps = sum(1 for e in data.events if e['kind'] == 'nan'
                        and e.get('node', node) == node and e['t'] <= at / rate + 1e-9)
        out[node] = {'stale_steps': reported, 'at_step': at,
                     'bag_stale_steps': max(0, at - first + 1 - held - nan_steps)}
    return out


def _plant_counts(values: dict) -> dict:
    """late_commands (realtime: commands held because they came late) and timeouts, as
    the plant last reported them, and in realtime max_late_ms (how long after it was due the
    latest-arriving held command came), sim_lag_ms and max_sim_lag_ms (how far sim time ran
    behind wall time: at the end, at worst) and slipped_steps (steps the plant could not
    catch up, quad_plant.pacer); {} if the bag holds no plant health."""
    out = {}
    for key, kind in (('late_commands', int), ('timeouts', int), ('max_late_ms', float),
                      ('sim_lag_ms', float), ('max_sim_lag_ms', float),
                      ('slipped_steps', int)):
        try:
            out[key] = kind(values[key])
        except (KeyError, ValueError):
            pass
    return out


def resolve_bag_path(path) -> Path:
    """A run folder (holding `flight/`, no bag of its own) stands for its bag."""
    path = Path(path)
    if (path.is_dir() and not (path / 'metadata.yaml').exists()
            and not any(path.glob('*.mcap')) and (path / 'flight').is_dir()):
        return path / 'flight'
    return path


def score_bag(bag_path, window=None, *, keep: bool = False) -> dict:
    """score.json's dict for one bag (or run folder); `window` = (t0, t1) s or None.
    Raises ScoreError, with the reason, when nothing can be scored. keep=True: keep the
    decoded data for one `FlightData.load` of the same bag (the plots after a flight)."""
    path = resolve_bag_path(bag_path)
    _LAST.clear()
    data = FlightData(path)
    if keep:
        key = _bag_signature(path)
        if key is not None:
            _LAST.update(key=key, data=data)
    return score_flight(data, window)


#: The one flight score_bag(keep=True) read, for FlightData.load: {'key', 'data'}.
_LAST: dict = {}


def _bag_signature(bag_path):
    """What identifies a bag's bytes cheaply: its resolved path and every file's name,
    size, modification time and inode; None if unreadable."""
    try:
        path = resolve_bag_path(bag_path).resolve()
        files = [path] if path.is_file() else sorted(p for p in path.iterdir() if p.is_file())
        return (str(path),) + tuple(
            (f.name, st.st_size, st.st_mtime_ns, st.st_ino) for f in files
            for st in (f.stat(),))
    except OSError:
        return None


def format_table(score: dict) -> str:
    """Table 4 layout: a row per state, a column per observer and the measurement."""
    columns = [n for n in score['mse'] if n != 'measurement'] + (
        ['measurement'] if 'measurement' in score['mse'] else [])
    head = f"MSE, case {score.get('case')}, seed {score.get('seed')} ({score['outcome']})"
    lines = [head, '', '| state | ' + ' | '.join(columns) + ' |',
             '|---|' + '---|' * len(columns)]
    for state in MEASURED_NAMES if columns else ():
        unit = 'rad^2' if state in ANGLE_NAMES else 'm^2'
        cells = [f"{score['mse'][c][state]:.3e}" for c in columns]
        lines.append(f'| {state} ({unit}) | ' + ' | '.join(cells) + ' |')
    full = score['mse'].get('measurement', {})
    partial = [f"{c} [{score['mse'][c]['t_start']:.3f}, {score['mse'][c]['t_end']:.3f}] s"
               for c in columns if c != 'measurement' and full and
               (score['mse'][c]['t_start'], score['mse'][c]['t_end'])
               != (full['t_start'], full['t_end'])]
    if partial:
        lines += ['', 'scored over the time they ran: ' + ', '.join(partial)]
    tr = score.get('tracking_rmse') or {}
    if tr:
        lines += ['', 'tracking RMSE over [{:.1f}, {:.1f}] s: '.format(*tr['window'])
                  + ', '.join(f'{k} {tr[k]:.3f}' for k in ('x', 'y', 'z', 'psi'))]
    if score.get('control'):
        lines.append('control total variation: ' + ', '.join(
            f"{k} {v['total_variation']:.3g}" for k, v in score['control'].items()))
    plant = score.get('plant') or {}
    if plant.get('late_commands') or plant.get('timeouts') or plant.get('slipped_steps'):
        lag = (f", sim time up to {plant['max_sim_lag_ms']:.1f} ms behind wall, "
               f"{plant.get('slipped_steps', 0)} steps slipped"
               if 'max_sim_lag_ms' in plant else '')
        lines.append(f"plant: {plant.get('late_commands', 0)} late commands held, "
                     f"{plant.get('timeouts', 0)} timeouts{lag}")
    segments = score.get('segments') or []
    if segments:
        lines += ['', 'Per segment (live changes): MSE x, y, z, phi, theta, psi']
        for seg in segments:
            what = '; '.join(f"{c['node']} {json.dumps(c['changes'], sort_keys=True)}"
                             for c in seg['changes']) or 'as configured'
            tr = seg.get('tracking_rmse') or {}
            track = (', tracking RMSE ' + ', '.join(f'{k} {tr[k]:.3f}' for k in
                                                    ('x', 'y', 'z', 'psi'))) if tr else ''
            lines.append(f"  [{seg['from_s']:.3f}, {seg['to_s']:.3f}) s, steps "
                         f"{seg['from_step']}-{seg['to_step'] - 1}: {what}{track}")
            for name, row in seg['mse'].items():
                if name != 'measurement':
                    lines.append(f'    {name}: ' + ' '.join(f'{row[state]:.3e}'
                                                         for state in MEASURED_NAMES))
    lines.append(f"events: {len(score['events'])}")
    for e in score['events'][:20]:
        lines.append(f"  t={e['t']:.3f} {e['kind']}: {e['detail']}")
    return '\n'.join(lines) + '\n'


def format_csv(score: dict) -> str:
    lines = ['observer,state,mse,n,t_start,t_end']
    for name, row in score['mse'].items():
        for state in MEASURED_NAMES:
            lines.append(f"{name},{state},{row[state]!r},{row['n']},{row['t_start']},{row['t_end']}")
    return '\n'.join(lines) + '\n'


def unscored_score(bag_path, reason: str) -> dict:
    """The score.json of a run whose bag holds nothing to score: no rows, outcome aborted,
    the reason in problems; case, seed and duration from the bag's quad_run if readable."""
    run = {}
    try:
        run = FlightData._run_metadata(open_bag(bag_path)) or {}
    except BagError:
        pass
    return _unscored(run, reason)


def _unscored(run: dict, reason: str) -> dict:
    if run.get('_unreadable'):
        run = {}
    return {'schema': SCHEMA_VERSION, 'case': run.get('case'), 'seed': run.get('seed'),
            'duration_s': _dig(run, 'config', 'run', 'duration_s'), 'steps': 0,
            'feedback': _dig(run, 'config', 'controller', 'feedback'), 'mse': {},
            'tracking_rmse': {}, 'control': {}, 'events': [], 'outcome': 'aborted',
            'mse_rates': {}, 'convergence': {}, 'problems': [reason]}


def score_received(data: FlightData) -> dict:
    """score.json's dict of a flight received message by message (`FlightData.receiving`,
    fed to the end): the score its bag would get, the unscored score if nothing can be."""
    try:
        return score_flight(data.finish())
    except ScoreError as exc:
        return _unscored(data.run or {}, str(exc))


def write_score_files(out_dir, score: dict) -> dict:
    """score.json and table.md of a run folder, from its score; returns the score."""
    out_dir = Path(out_dir)
    (out_dir / 'score.json').write_text(json.dumps(score, indent=1, sort_keys=True) + '\n')
    (out_dir / 'table.md').write_text(format_table(score))
    return score


def write_run_scores(out_dir, bag_dir) -> dict:
    """score.json and table.md of a run folder, scored from its bag."""
    try:
        score = score_bag(bag_dir, keep=True)   # kept for the plots that follow
    except ScoreError as exc:   # e.g. a flight aborted before its first step: say so
        score = unscored_score(bag_dir, str(exc))
    return write_score_files(out_dir, score)
