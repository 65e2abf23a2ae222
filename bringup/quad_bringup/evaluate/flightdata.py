"""A flight read into series: the decoded per-step messages its scores are computed from.

Two sources, the same decoders: the messages recorded in a flight's bag
(`FlightData(bag)`: the bag is the evidence), or the same messages received as the
in-process engine sends them (`FlightData.receiving`, a flight scored without a bag), so
both give the same data, and so the same score (evaluate/score.py).
Fast (issue 12): the per-step topics are read chunk by chunk through the chunks' message
indexes (`BagReader.batches`) and decoded in bulk (`quad_msgs_py.wire.decode_many`,
bit-identical to deserializing each message and converting it); a batch holding a message
the bulk decoder refuses is decoded message by message, and a bag the bulk reading does not
take as the per-message reading would (a corrupt chunk, counts that disagree, ...) is read
message by message (`FlightData(bag, bulk=False)`), so the data are the same either way.
The series are arrays (`Series`: sorted stamps, one row per stamp), a bag's preallocated
from its message counts: memory grows with the flight's steps (~0.8 KB a step for four
observers), not with the bag's bytes.
"""
from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from rclpy.serialization import deserialize_message

from quad_msgs_py import convert as C
from quad_msgs_py import topics as T
from quad_msgs_py.diagnostics import parse_event, parse_health

from ..errors import QuadError
from ..record.bag import BagError, open_bag


class ScoreError(QuadError):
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


def resolve_bag_path(path) -> Path:
    """A run folder (holding `flight/`, no bag of its own) stands for its bag."""
    path = Path(path)
    if (path.is_dir() and not (path / 'metadata.yaml').exists()
            and not any(path.glob('*.mcap')) and (path / 'flight').is_dir()):
        return path / 'flight'
    return path


#: The one flight score_bag(keep=True) read (`keep_for_load`), for FlightData.load:
#: {'key', 'data'}.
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


def keep_for_load(bag_path, data) -> None:
    """Keep `data`, just read from bag_path, for one `FlightData.load` of the same bag
    (dropping any flight kept before); data None: only drop the kept flight (before
    reading another, so no two stay in memory)."""
    _LAST.clear()
    if data is not None:
        key = _bag_signature(bag_path)
        if key is not None:
            _LAST.update(key=key, data=data)
