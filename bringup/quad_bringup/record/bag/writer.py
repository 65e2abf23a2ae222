"""Writing a rosbag2-compatible MCAP bag: BagWriter (docs/protocol.md "The bag"; the
layout and rosbag2's conventions: quad_bringup.record.bag).

Data are already-serialized CDR bytes (e.g. from ``rclpy.serialization.serialize_message``
or a raw subscription). Crash safety: BagWriter closes the chunk in progress and flushes the
file at least every ``flush_interval_ns`` of *log time* (sim time for the recorder), so a
killed writer loses less than that much data (recovery.recover finishes its file). Flushing
hands the bytes to the OS (survives SIGKILL, not a power cut: no fsync).
"""

from __future__ import annotations

import operator
import os
from pathlib import Path

import yaml

from .definitions import BagError, full_type_name, message_definition, parse_qos_yaml, type_hash
from .mcapfile import McapFile

try:
    from mcap import __version__ as _MCAP_VERSION
except ImportError:  # pragma: no cover
    _MCAP_VERSION = '?'

ROS_DISTRO = 'jazzy'
METADATA_VERSION = 9


def _library_string() -> str:
    from ...runinfo import software_version
    return f'quadsitl quad_bringup.record.bag/{software_version()} (mcap-python/{_MCAP_VERSION})'


class _Topic:
    __slots__ = ('channel_id', 'count', 'type_name', 'qos_text', 'hash')

    def __init__(self, channel_id: int, type_name: str, qos_text: str, hash_: str):
        self.channel_id = channel_id
        self.count = 0
        self.type_name = type_name
        self.qos_text = qos_text
        self.hash = hash_


class BagWriter:
    """Writes a rosbag2-compatible MCAP bag directory.

    Not thread-safe: call it from one thread. Use as a context manager, or call close().

    - ``bag_dir`` is created (parents too); an existing non-empty directory is an error.
    - The file is ``<bag_dir>/<storage_name or bag_dir's name>_0.mcap`` (``self.path``).
    - Flush policy: the chunk in progress is closed and the file flushed when it exceeds
      ``chunk_size`` bytes, and when a message's log time is ``flush_interval_ns`` or more
      past the largest log time at the previous flush. So after a kill, every message with
      log time <= (largest log time written) - flush_interval_ns is in the file; if the
      kill tears the chunk being flushed, everything before that chunk (log time <
      t_kill - flush_interval_ns) is. Metadata records are flushed at once.
    - Costs about 1-2 us per write() on the project's machines (bag.mcapfile: one record
      header packed into the chunk buffer); a chunk flush (~0.75 MB) takes a few ms.
    """

    def __init__(self, bag_dir: str | os.PathLike, *, chunk_size: int = 768 * 1024,
                 flush_interval_ns: int = 1_000_000_000, storage_name: str | None = None):
        self.bag_dir = Path(bag_dir)
        if self.bag_dir.exists():
            if not self.bag_dir.is_dir():
                raise BagError(f'cannot create bag {self.bag_dir}: exists and is not a '
                               'directory')
            if any(self.bag_dir.iterdir()):
                raise BagError(f'cannot create bag {self.bag_dir}: directory exists and is '
                               'not empty')
        if chunk_size <= 0 or flush_interval_ns <= 0:
            raise BagError('chunk_size and flush_interval_ns must be positive')
        self.bag_dir.mkdir(parents=True, exist_ok=True)
        stem = storage_name or self.bag_dir.resolve().name
        self.file_name = f'{stem}_0.mcap'
        self.path = self.bag_dir / self.file_name
        self.chunk_size = int(chunk_size)
        self.flush_interval_ns = int(flush_interval_ns)
        self._stream = open(self.path, 'xb')  # noqa: SIM115 - closed in close()
        # Chunks are closed here (by size or by log time) and the stream flushed each time,
        # so a crash loses only the chunk in progress.
        self._writer = McapFile(self._stream)
        self._writer.start(profile='ros2', library=_library_string())
        self._stream.flush()
        self._topics: dict[str, _Topic] = {}
        self._schemas: dict[tuple[str, str, bytes], int] = {}
        self._flush_base: int | None = None  # max log time in the file when last flushed
        self._t_min: int | None = None
        self._t_max = 0
        self._total = 0
        self._closed = False
        self._metadata_written = False

    # -- topics -------------------------------------------------------------------------
    def add_topic(self, topic: str, type_name: str, offered_qos_yaml: str) -> int:
        """Registers ``topic`` (schema once per type, channel once per topic); returns the
        channel id. Idempotent; allowed at any time (topics may appear mid-flight)."""
        existing = self._topics.get(topic)
        full = full_type_name(type_name)
        if existing is not None:
            if existing.type_name != full:
                raise BagError(f'topic {topic!r} is already recorded with type '
                               f'{existing.type_name}, not {full}')
            return existing.channel_id
        return self._add_channel(topic, full, 'ros2msg', message_definition(full).encode(),
                                 offered_qos_yaml, type_hash(full))

    def _add_channel(self, topic: str, type_name: str, schema_encoding: str,
                     schema_data: bytes, qos_text: str, hash_: str,
                     extra_metadata: dict[str, str] | None = None) -> int:
        """Registers a channel with the schema as given (add_topic's schema is the installed
        definition; recovery.recover copies a raw file's schemas as they were recorded)."""
        self._check_open()
        if not isinstance(topic, str) or not topic:
            raise BagError(f'invalid topic name {topic!r}')
        if qos_text is None:
            qos_text = ''
        parse_qos_yaml(qos_text)  # validate now, not at close
        key = (type_name, schema_encoding, bytes(schema_data))
        schema_id = self._schemas.get(key)
        if schema_id is None:
            schema_id = self._writer.register_schema(type_name, schema_encoding,
                                                     bytes(schema_data))
            self._schemas[key] = schema_id
        metadata = dict(extra_metadata or {})
        metadata['offered_qos_profiles'] = qos_text
        metadata['topic_type_hash'] = hash_
        channel_id = self._writer.register_channel(topic, 'cdr', schema_id, metadata)
        self._topics[topic] = _Topic(channel_id, type_name, qos_text, hash_)
        return channel_id

    # -- messages -----------------------------------------------------------------------
    def write(self, topic: str, data: bytes, log_time_ns: int,
              publish_time_ns: int | None = None) -> None:
        """Appends one serialized (CDR) message. Hot path: keep it lean."""
        try:
            entry = self._topics[topic]
        except KeyError:
            self._check_open()
            raise BagError(f'topic {topic!r} was not added (call add_topic first)') from None
        if self._closed:
            self._check_open()
        # Validate before mcap starts a record: a failing struct.pack mid-record would
        # leave a torn record inside the chunk.
        try:
            log_time_ns = operator.index(log_time_ns)
            publish_time_ns = (log_time_ns if publish_time_ns is None
                               else operator.index(publish_time_ns))
        except TypeError:
            raise BagError('timestamps must be integer nanoseconds, got '
                           f'{log_time_ns!r}, {publish_time_ns!r}') from None
        if not (0 <= log_time_ns < 1 << 64 and 0 <= publish_time_ns < 1 << 64):
            raise BagError(f'timestamps must be in [0, 2**64) ns, got {log_time_ns}, '
                           f'{publish_time_ns}')
        if not isinstance(data, (bytes, bytearray, memoryview)):
            raise BagError(f'message data must be bytes, got {type(data).__name__}')
        entry.count += 1
        chunk_bytes = self._writer.add_message(entry.channel_id, log_time_ns, data,
                                               publish_time_ns, entry.count)
        self._total += 1
        if log_time_ns > self._t_max:
            self._t_max = log_time_ns
        if self._t_min is None:
            self._t_min = log_time_ns
            self._flush_base = log_time_ns
        elif log_time_ns < self._t_min:
            self._t_min = log_time_ns
        if (chunk_bytes > self.chunk_size
                or log_time_ns - self._flush_base >= self.flush_interval_ns):
            self.flush()

    def flush(self) -> None:
        """Closes the chunk in progress (if it holds messages) and flushes the file."""
        self._check_open()
        self._writer.finish_chunk()
        self._stream.flush()
        if self._t_min is not None:
            self._flush_base = self._t_max

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """Adds an MCAP metadata record (e.g. 'quad_run', {'config': json}); flushed at once."""
        self._check_open()
        if not isinstance(name, str) or not name:
            raise BagError(f'invalid metadata name {name!r}')
        if name == 'rosbag2':
            raise BagError("metadata name 'rosbag2' is reserved (written at close)")
        if not isinstance(data, dict) or not all(
                isinstance(k, str) and isinstance(v, str) for k, v in data.items()):
            raise BagError(f'metadata {name!r} must be a dict of str to str')
        self._writer.add_metadata(name, dict(data))
        self._stream.flush()

    @property
    def message_counts(self) -> dict[str, int]:
        return {topic: entry.count for topic, entry in self._topics.items()}

    @property
    def closed(self) -> bool:
        return self._closed

    # -- finishing ----------------------------------------------------------------------
    def _check_open(self) -> None:
        if self._closed:
            raise BagError(f'bag {self.bag_dir} is closed')

    def bag_metadata(self) -> dict:
        """The rosbag2_bagfile_information mapping (what metadata.yaml will hold)."""
        start = self._t_min if self._t_min is not None else 0
        duration = self._t_max - start if self._t_min is not None else 0
        return {
            'version': METADATA_VERSION,
            'storage_identifier': 'mcap',
            'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': self._total,
            'topics_with_message_count': [
                {'topic_metadata': {
                    'name': topic,
                    'type': entry.type_name,
                    'serialization_format': 'cdr',
                    'offered_qos_profiles': parse_qos_yaml(entry.qos_text),
                    'type_description_hash': entry.hash,
                }, 'message_count': entry.count}
                for topic, entry in self._topics.items()
            ],
            'compression_format': '',
            'compression_mode': '',
            'relative_file_paths': [self.file_name],
            'files': [{
                'path': self.file_name,
                'starting_time': {'nanoseconds_since_epoch': start},
                'duration': {'nanoseconds': duration},
                'message_count': self._total,
            }],
            'custom_data': {},
            'ros_distro': ROS_DISTRO,
        }

    def close(self) -> None:
        """Finishes the MCAP (summary, footer) and writes metadata.yaml. Idempotent."""
        if self._closed:
            return
        info = self.bag_metadata()
        try:
            self._writer.finish_chunk()
            self._writer.add_metadata('rosbag2', {
                'serialized_metadata': yaml.safe_dump(info, sort_keys=False)})
            self._writer.finish()
            self._stream.flush()
            os.fsync(self._stream.fileno())
        finally:
            self._stream.close()
            self._closed = True
        text = yaml.safe_dump({'rosbag2_bagfile_information': info}, sort_keys=False,
                              default_flow_style=False)
        tmp = self.bag_dir / '.metadata.yaml.tmp'
        tmp.write_text(text, encoding='utf-8')
        os.replace(tmp, self.bag_dir / 'metadata.yaml')

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
