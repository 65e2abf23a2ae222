"""rosbag2-compatible MCAP bags without rosbag2: writing, crash recovery, reading.

A bag is what rosbag2 (Jazzy, MCAP storage) leaves::

    <bag_dir>/metadata.yaml            rosbag2_bagfile_information, version 9
    <bag_dir>/<basename>_0.mcap        profile ros2, ros2msg schemas with every dependency,
                                       cdr channels, chunked, uncompressed, chunk CRCs

ROS-free: no rclpy node, no DDS. Message definitions (.msg) and type hashes (.json) are
read from the installed ``share/<pkg>/msg/`` directories (AMENT_PREFIX_PATH entries and
``sys.prefix``). Data are already-serialized CDR bytes (e.g. from
``rclpy.serialization.serialize_message`` or a raw subscription).

Crash safety: :class:`BagWriter` closes the chunk in progress and flushes the file at least
every ``flush_interval_ns`` of *log time* (sim time for the recorder), so a killed writer
loses less than that much data; :func:`recover` turns the footer-less file into a finished
bag. Flushing hands the bytes to the OS (survives SIGKILL, not a power cut: no fsync).

Conventions taken from rosbag2 Jazzy (rosbag2_cpp LocalMessageDefinitionSource,
rosbag2_storage_mcap, rosbag2_storage yaml.hpp/qos.cpp):

- schema name ``pkg/msg/Type``, encoding ``ros2msg``, data = the type's .msg text, then for
  every transitive dependency, once, depth first in sorted order:
  ``"\\n" + "=" * 80 + "\\nMSG: pkg/Type\\n" + text``;
- channel metadata ``offered_qos_profiles`` (YAML text) and ``topic_type_hash`` (RIHS01);
- a metadata record ``rosbag2`` holding ``serialized_metadata`` (the metadata.yaml content,
  written at close, as rosbag2's ``update_metadata`` does);
- metadata.yaml version 9: ``offered_qos_profiles`` is a YAML sequence with string enums
  (``keep_last``, ``reliable``, ...), durations as ``{sec, nsec}``.

Deviations from rosbag2's defaults: chunk CRCs are written (rosbag2 sets noChunkCRC), and
each message gets a per-channel sequence number (1, 2, ...; rosbag2 writes 0).
"""

from __future__ import annotations

import functools
import heapq
import io
import json
import operator
import os
import re
import struct
import sys
from pathlib import Path
from typing import Any, Iterable, Iterator

import yaml
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import (
    Attachment,
    Channel,
    Chunk,
    DataEnd,
    Footer,
    Header,
    Message,
    Metadata,
    Schema,
)
from mcap.stream_reader import CRCValidationError, breakup_chunk
from mcap.writer import CompressionType, IndexType
from mcap.writer import Writer as McapWriter

try:
    from mcap import __version__ as _MCAP_VERSION
except ImportError:  # pragma: no cover
    _MCAP_VERSION = '?'

__all__ = [
    'BagError', 'BagReader', 'BagWriter', 'message_definition', 'open_bag', 'qos_yaml',
    'recover', 'type_hash',
]

MAGIC = b'\x89MCAP0\r\n'
DEFINITION_SEPARATOR = '\n' + '=' * 80 + '\n'
ROS_DISTRO = 'jazzy'
METADATA_VERSION = 9
# rmw's RMW_DURATION_INFINITE as {sec, nsec}, what rosbag2 stores for "no deadline" etc.
INFINITE_DURATION = {'sec': 9223372036, 'nsec': 854775807}

_PRIMITIVES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring',
})
_TYPE_RE = re.compile(r'^([A-Za-z0-9_]+)/(?:msg/)?([A-Za-z0-9_]+)$')
_MESSAGE_HEADER = struct.Struct('<BQ')


def _library_string() -> str:
    from ..runinfo import software_version
    return f'quadsitl quad_bringup.record.bag/{software_version()} (mcap-python/{_MCAP_VERSION})'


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


def _full_type(type_name: str) -> str:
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


def _parse_qos(text: str) -> list:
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


# --------------------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------------------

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
    - Costs about 3-8 us per write() on the project's machines (mostly mcap's Python
      record building); a chunk flush (~0.5 MB) takes a few ms.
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
        # mcap's own chunk-size trigger is disabled: we close chunks ourselves (size or time)
        # and flush the stream each time, so a crash loses only the chunk in progress.
        self._writer = McapWriter(
            self._stream, chunk_size=2**62, compression=CompressionType.NONE,
            index_types=IndexType.ALL, use_chunking=True, enable_crcs=True)
        self._writer.start(profile='ros2', library=_library_string())
        self._stream.flush()
        self._topics: dict[str, _Topic] = {}
        self._schemas: dict[tuple[str, str, bytes], int] = {}
        self._chunk_bytes = 0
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
        full = _full_type(type_name)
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
        self._check_open()
        if not isinstance(topic, str) or not topic:
            raise BagError(f'invalid topic name {topic!r}')
        if qos_text is None:
            qos_text = ''
        _parse_qos(qos_text)  # validate now, not at close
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
        self._chunk_bytes += 64 + len(schema_data) + len(qos_text)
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
        self._writer.add_message(entry.channel_id, log_time_ns, data, publish_time_ns,
                                 entry.count)
        self._total += 1
        if log_time_ns > self._t_max:
            self._t_max = log_time_ns
        if self._t_min is None:
            self._t_min = log_time_ns
            self._flush_base = log_time_ns
        elif log_time_ns < self._t_min:
            self._t_min = log_time_ns
        self._chunk_bytes += 31 + len(data)
        if (self._chunk_bytes > self.chunk_size
                or log_time_ns - self._flush_base >= self.flush_interval_ns):
            self.flush()

    def flush(self) -> None:
        """Closes the chunk in progress (if it holds messages) and flushes the file."""
        self._check_open()
        self._writer.flush()
        self._chunk_bytes = 0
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
                    'offered_qos_profiles': _parse_qos(entry.qos_text),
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
            self._writer.flush()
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


# --------------------------------------------------------------------------------------
# Sequential scanning (footer-less / torn files)
# --------------------------------------------------------------------------------------

_OPNAMES = {int(op): op.name for op in Opcode}


class _Scanner:
    """Reads the complete records of an MCAP data section in file order, stopping cleanly
    at a torn end. Framing is checked against the file size before mcap's record parsers
    run (mcap's StreamReader silently returns short data for a truncated record); chunks
    are checked with their CRC and yielded whole or not at all."""

    def __init__(self, path: Path):
        self.path = path
        self.size = 0
        self.header: Header | None = None
        self.error: str | None = None   # why reading stopped early (None: footer reached)
        self.complete = False           # reached DataEnd (all data present)
        self.footer = False             # reached the footer and closing magic
        self.good_bytes = 0             # bytes of complete records read

    def records(self) -> Iterator[Any]:
        try:
            f = open(self.path, 'rb')  # noqa: SIM115
        except OSError as exc:
            raise BagError(f'cannot open {self.path}: {exc.strerror}') from None
        with f:
            self.size = os.fstat(f.fileno()).st_size
            if self.size == 0:
                self.error = ('file is empty (0 bytes): nothing was flushed before the '
                              'writer stopped')
                return
            magic = f.read(8)
            if magic != MAGIC:
                if len(magic) < 8 and MAGIC.startswith(magic):
                    self.error = f'file ends inside the MCAP magic ({self.size} bytes)'
                    return
                raise BagError(f'{self.path} is not an MCAP file (starts with {magic!r})')
            pos = 8
            self.good_bytes = 8
            while True:
                head = f.read(9)
                if not head:
                    self.error = (f'file ends after {pos} bytes without a footer (the writer '
                                  'did not finish)')
                    return
                if len(head) < 9:
                    self.error = f'torn record header at byte {pos}'
                    return
                opcode, length = _MESSAGE_HEADER.unpack(head)
                name = _OPNAMES.get(opcode, f'unknown opcode 0x{opcode:02x}')
                available = self.size - pos - 9
                if length > available:
                    self.error = (f'torn {name} record at byte {pos}: it needs {length} bytes, '
                                  f'{available} present')
                    return
                if self.complete and opcode != Opcode.FOOTER:
                    f.seek(length, io.SEEK_CUR)  # summary section: indexes, repeats
                    pos += 9 + length
                    continue
                body = f.read(length)
                try:
                    records = self._parse(opcode, body, length)
                except (McapError, CRCValidationError, struct.error, UnicodeDecodeError,
                        ValueError, KeyError) as exc:
                    self.error = f'corrupt {name} record at byte {pos}: {exc}'
                    return
                pos += 9 + length
                if opcode == Opcode.HEADER:
                    self.header = records[0]
                elif opcode == Opcode.DATA_END:
                    self.complete = True
                elif opcode == Opcode.FOOTER:
                    self.complete = True
                    tail = f.read(8)
                    if tail != MAGIC:
                        self.error = f'footer at byte {pos - 9 - length} lacks the closing magic'
                    else:
                        self.footer = True
                    self.good_bytes = pos
                    return
                self.good_bytes = pos
                yield from records

    @staticmethod
    def _parse(opcode: int, body: bytes, length: int) -> list:
        stream = ReadDataStream(io.BytesIO(body))
        if opcode == Opcode.CHUNK:
            chunk = Chunk.read(stream)
            if chunk.compression not in ('', 'zstd', 'lz4'):
                raise McapError(f'unsupported chunk compression {chunk.compression!r}')
            if chunk.uncompressed_crc == 0 and chunk.compression == '':
                # no CRC to check: at least the size must agree
                if len(chunk.data) != chunk.uncompressed_size:
                    raise McapError('chunk size mismatch')
            return breakup_chunk(chunk, validate_crc=True)
        if opcode == Opcode.MESSAGE:
            return [Message.read(stream, length)]
        if opcode == Opcode.SCHEMA:
            return [Schema.read(stream)]
        if opcode == Opcode.CHANNEL:
            return [Channel.read(stream)]
        if opcode == Opcode.METADATA:
            return [Metadata.read(stream)]
        if opcode == Opcode.HEADER:
            return [Header.read(stream)]
        if opcode == Opcode.ATTACHMENT:
            return [Attachment.read(stream)]
        if opcode == Opcode.DATA_END:
            return [DataEnd.read(stream)]
        if opcode == Opcode.FOOTER:
            return [Footer.read(stream)]
        return []  # indexes, statistics, unknown records: not needed here


# --------------------------------------------------------------------------------------
# Recovery
# --------------------------------------------------------------------------------------

def recover(raw_mcap_path: str | os.PathLike, bag_dir: str | os.PathLike, *,
            chunk_size: int = 768 * 1024) -> dict:
    """Rewrites every complete record of a (possibly killed) writer's MCAP file into a new,
    finished bag directory ``bag_dir``; the raw file is left in place.

    Returns ``{'messages', 'last_log_time_ns', 'error', 'topics', 'metadata',
    'bytes_read', 'bytes_total', 'bag'}``: ``error`` says why reading stopped (None if the
    raw file was complete); ``last_log_time_ns`` is the largest recovered log time (None if
    no message survived).
    """
    raw = Path(raw_mcap_path)
    if not raw.is_file():
        raise BagError(f'cannot recover {raw}: no such file')
    out = Path(bag_dir)
    if out.exists() and out.resolve() == raw.parent.resolve():
        raise BagError(f'cannot recover {raw} into its own directory {out}: move it aside '
                       'first (the raw file is kept)')
    scanner = _Scanner(raw)
    records = scanner.records()
    schemas: dict[int, Schema] = {}
    channels: dict[int, tuple[str, int]] = {}  # raw channel id -> (topic, new channel id)
    topics: dict[str, int] = {}
    messages = 0
    last: int | None = None
    skipped = 0
    writer = None
    try:
        # Read the header before creating anything: a non-MCAP file raises here.
        first = next(records, None)
        if scanner.header is not None and scanner.header.profile != 'ros2':
            raise BagError(f'{raw}: MCAP profile is {scanner.header.profile!r}, not ros2')
        writer = BagWriter(out, chunk_size=chunk_size)
        pending = [] if first is None else [first]
        for record in _chain(pending, records):
            if isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                if record.id in channels:
                    continue
                schema = schemas.get(record.schema_id)
                if schema is None:
                    skipped += 1
                    continue
                meta = dict(record.metadata)
                qos_text = meta.pop('offered_qos_profiles', '')
                hash_ = meta.pop('topic_type_hash', '')
                if record.topic in topics:
                    new_id = topics[record.topic]
                else:
                    new_id = writer._add_channel(record.topic, schema.name, schema.encoding,
                                                 schema.data, qos_text, hash_, meta)
                    topics[record.topic] = new_id
                channels[record.id] = (record.topic, new_id)
            elif isinstance(record, Message):
                entry = channels.get(record.channel_id)
                if entry is None:
                    skipped += 1
                    continue
                writer.write(entry[0], record.data, record.log_time, record.publish_time)
                messages += 1
                if last is None or record.log_time > last:
                    last = record.log_time
            elif isinstance(record, Metadata):
                if record.name != 'rosbag2':  # stale: rewritten at close
                    writer.add_metadata(record.name, dict(record.metadata))
    finally:
        if writer is not None:
            writer.close()
    error = scanner.error
    if skipped:
        error = (error + '; ' if error else '') + (
            f'{skipped} records referred to unknown schemas/channels and were skipped')
    return {
        'messages': messages,
        'last_log_time_ns': last,
        'error': error,
        'topics': writer.message_counts if writer else {},
        'bytes_read': scanner.good_bytes,
        'bytes_total': scanner.size,
        'bag': str(out),
    }


def _chain(first: list, rest: Iterator) -> Iterator:
    yield from first
    yield from rest


# --------------------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------------------

def _has_footer(path: Path, size: int) -> bool:
    footer_len = 9 + 8 + 8 + 4  # record header + summary_start, summary_offset_start, crc
    if size < 8 + footer_len + 8:
        return False
    with open(path, 'rb') as f:
        f.seek(-(footer_len + 8), io.SEEK_END)
        tail = f.read()
    return tail[-8:] == MAGIC and tail[0] == Opcode.FOOTER and tail[1:9] == struct.pack(
        '<Q', footer_len - 9)


class _FileData:
    """What one .mcap file holds, via its summary or a sequential scan."""

    def __init__(self, path: Path):
        self.path = path
        self.problems: list[str] = []
        self.types: dict[str, str] = {}          # topic -> type
        self.counts: dict[str, int] = {}         # topic -> messages
        self.metadata: list[tuple[str, dict]] = []
        self.indexed = False
        self._loaded: list[tuple[int, int, str, bytes]] | None = None
        try:
            size = path.stat().st_size
        except OSError as exc:
            raise BagError(f'cannot read {path}: {exc.strerror}') from None
        if size == 0:
            raise BagError(f'{path} is an empty file (0 bytes): the writer was stopped before '
                           'its first flush, nothing to read')
        try:
            with open(path, 'rb') as f:
                head = f.read(8)
        except OSError as exc:
            raise BagError(f'cannot read {path}: {exc.strerror}') from None
        if head != MAGIC:
            if len(head) < 8 and MAGIC.startswith(head):
                raise BagError(f'{path} is torn inside the MCAP magic ({size} bytes): '
                               'nothing to read')
            raise BagError(f'{path} is not an MCAP file (starts with {head!r})')
        if _has_footer(path, size):
            try:
                self._open_indexed()
                self.indexed = True
            except (McapError, struct.error, ValueError, KeyError, UnicodeDecodeError,
                    EOFError) as exc:
                self.problems.append(f'{path.name}: summary unreadable ({exc}); read '
                                     'sequentially instead')
        else:
            self.problems.append(f'{path.name}: no footer (the writer did not finish)')
        if not self.indexed:
            self._scan()

    def _check_header(self, header: Header | None) -> None:
        if header is None:
            raise BagError(f'{self.path}: no MCAP header record')
        if header.profile != 'ros2':
            raise BagError(f'{self.path}: MCAP profile is {header.profile!r}, not ros2 '
                           '(not a ROS 2 bag)')

    def _open_indexed(self) -> None:
        with open(self.path, 'rb') as f:
            reader = make_reader(f)
            self._check_header(reader.get_header())
            summary = reader.get_summary()
            if summary is None:
                raise McapError('file has a footer but no summary section')
            for channel in summary.channels.values():
                schema = summary.schemas.get(channel.schema_id)
                self.types[channel.topic] = schema.name if schema else ''
                self.counts.setdefault(channel.topic, 0)
            if summary.statistics is not None:
                for cid, n in summary.statistics.channel_message_counts.items():
                    channel = summary.channels.get(cid)
                    if channel is not None:
                        self.counts[channel.topic] = self.counts.get(channel.topic, 0) + n
            else:
                for _, channel, _ in reader.iter_messages(log_time_order=False):
                    self.counts[channel.topic] += 1
            self.metadata = [(m.name, dict(m.metadata)) for m in reader.iter_metadata()]

    def _scan(self) -> None:
        scanner = _Scanner(self.path)
        schemas: dict[int, Schema] = {}
        channels: dict[int, Channel] = {}
        loaded: list[tuple[int, int, str, bytes]] = []
        orphans = 0
        for record in scanner.records():
            if isinstance(record, Header):
                self._check_header(record)
            elif isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                channels[record.id] = record
                schema = schemas.get(record.schema_id)
                self.types.setdefault(record.topic, schema.name if schema else '')
                self.counts.setdefault(record.topic, 0)
            elif isinstance(record, Message):
                channel = channels.get(record.channel_id)
                if channel is None:
                    orphans += 1
                    continue
                loaded.append((record.log_time, len(loaded), channel.topic, record.data))
                self.counts[channel.topic] += 1
            elif isinstance(record, Metadata):
                self.metadata.append((record.name, dict(record.metadata)))
        if scanner.header is None:
            raise BagError(f'{self.path}: not a readable MCAP file: no header record after '
                           f'the magic ({scanner.error or "no records"})')
        self._check_header(scanner.header)
        loaded.sort(key=lambda x: (x[0], x[1]))
        self._loaded = loaded
        if not scanner.complete:
            upto = (f'messages up to log time {max(x[0] for x in loaded)} ns'
                    if loaded else 'no messages')
            self.problems.append(
                f'{self.path.name}: read sequentially {scanner.good_bytes} of {scanner.size} '
                f'bytes, {len(loaded)} messages ({upto}); stopped: '
                f'{scanner.error or "no data end record"}')
        elif scanner.error is not None:
            self.problems.append(f'{self.path.name}: {scanner.error}')
        if orphans:
            self.problems.append(f'{self.path.name}: {orphans} messages on unknown channels '
                                 'were skipped')

    def messages(self, topics: set[str] | None) -> Iterator[tuple[int, str, str, bytes]]:
        if self._loaded is not None:
            for log_time, _, topic, data in self._loaded:
                if topics is None or topic in topics:
                    yield log_time, topic, self.types[topic], data
            return
        with open(self.path, 'rb') as f:
            reader = make_reader(f, validate_crcs=True)
            try:
                for schema, channel, message in reader.iter_messages(
                        topics=None if topics is None else list(topics),
                        log_time_order=True):
                    yield (message.log_time, channel.topic,
                           schema.name if schema else '', message.data)
            except (McapError, CRCValidationError, struct.error, ValueError,
                    EOFError) as exc:
                raise BagError(f'{self.path}: corrupt data while reading messages: {exc}'
                               ) from None


class BagReader:
    """Reads a bag directory (metadata.yaml + .mcap files, or only .mcap files) or a bare
    .mcap file. Footer-less or torn files are read sequentially up to their last complete
    chunk; ``problems`` says what was wrong and how far the data go."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self.problems: list[str] = []
        self.bag_info: dict | None = None  # metadata.yaml's rosbag2_bagfile_information
        if not self.path.exists():
            raise BagError(f'no such bag: {self.path} does not exist')
        if self.path.is_dir():
            files = self._files_of_directory()
        elif self.path.is_file():
            files = [self.path]
        else:
            raise BagError(f'{self.path} is neither a bag directory nor a file')
        self.files = files
        self._data = [_FileData(p) for p in files]
        for data in self._data:
            self.problems.extend(data.problems)
        self.topics: dict[str, str] = {}
        for data in self._data:
            for topic, type_name in data.types.items():
                self.topics.setdefault(topic, type_name)
        self._check_counts()

    def _files_of_directory(self) -> list[Path]:
        meta = self.path / 'metadata.yaml'
        if meta.is_file():
            try:
                doc = yaml.safe_load(meta.read_text(encoding='utf-8'))
                info = doc['rosbag2_bagfile_information']
                names = [Path(p).name for p in info['relative_file_paths']]
                self.bag_info = info
            except (yaml.YAMLError, KeyError, TypeError, ValueError, OSError) as exc:
                unreadable = ' '.join(str(exc).split())  # YAML errors span lines
                self.problems.append(f'metadata.yaml unreadable ({unreadable}); using the '
                                     '.mcap files in the directory')
            else:
                files = [self.path / n for n in names]
                missing = [str(p) for p in files if not p.is_file()]
                if missing:
                    raise BagError(f'{meta} lists files that are missing: {missing}')
                if not files:
                    raise BagError(f'{meta} lists no storage files')
                bad = [p.name for p in files if p.suffix != '.mcap']
                if bad:
                    raise BagError(f'{meta}: only MCAP storage is supported, got {bad}')
                return files
        else:
            self.problems.append('no metadata.yaml (the recorder did not finish?); using the '
                                 '.mcap files in the directory')
        files = sorted(self.path.glob('*.mcap'))
        if not files:
            if meta.is_file():
                raise BagError(f'{self.path} is not a readable bag: metadata.yaml is '
                               f'unreadable ({unreadable}) and there is no .mcap file')
            raise BagError(f'{self.path} is not a bag: no metadata.yaml and no .mcap file')
        return files

    def _check_counts(self) -> None:
        if not self.bag_info:
            return
        try:
            expected = {t['topic_metadata']['name']: int(t['message_count'])
                        for t in self.bag_info.get('topics_with_message_count') or []}
        except (KeyError, TypeError, ValueError):
            self.problems.append('metadata.yaml topics_with_message_count malformed')
            return
        actual = self.message_counts()
        if expected != actual:
            self.problems.append(f'metadata.yaml message counts {expected} differ from the '
                                 f'data {actual}')

    def metadata(self, name: str) -> dict[str, str] | None:
        """The first MCAP metadata record called ``name`` (e.g. 'quad_run'), or None."""
        for data in self._data:
            for rec_name, values in data.metadata:
                if rec_name == name:
                    return dict(values)
        return None

    @property
    def metadata_names(self) -> list[str]:
        return [name for data in self._data for name, _ in data.metadata]

    def message_counts(self) -> dict[str, int]:
        counts: dict[str, int] = {}
        for data in self._data:
            for topic, n in data.counts.items():
                counts[topic] = counts.get(topic, 0) + n
        return counts

    @property
    def complete(self) -> bool:
        """True if every file was finished (read through its index)."""
        return all(d.indexed for d in self._data)

    def messages(self, topics: Iterable[str] | str | None = None
                 ) -> Iterator[tuple[str, str, int, bytes]]:
        """(topic, type_name, log_time_ns, data) in log-time order (ties: file order)."""
        if isinstance(topics, str):
            topics = [topics]
        wanted = None if topics is None else set(topics)
        sources = [d.messages(wanted) for d in self._data]
        stream = sources[0] if len(sources) == 1 else heapq.merge(
            *sources, key=lambda x: x[0])
        for log_time, topic, type_name, data in stream:
            yield topic, type_name, log_time, data

    def __repr__(self) -> str:
        return (f'BagReader({str(self.path)!r}, topics={len(self.topics)}, '
                f'problems={len(self.problems)})')


def open_bag(path: str | os.PathLike) -> BagReader:
    """Opens a bag directory or a bare .mcap file for reading (see BagReader)."""
    return BagReader(path)
