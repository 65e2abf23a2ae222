"""Reading a bag: BagReader and open_bag, over each .mcap file's data (_FileData: through
its summary, or a sequential RecordScanner of a footer-less or torn file, which
recovery.recover also reads) (docs/protocol.md "The bag", "Opening a bag elsewhere").

Two ways to the messages: `BagReader.messages` (one at a time, in log-time order, through
mcap's reader) and `BagReader.batches` (in bulk for the scorer: per topic and chunk, one
chunk in memory at a time, found through the chunk's message indexes, or a walk over its
records without them; the chunk's CRC checked; BagError wherever it might read otherwise
than `messages`).
"""

from __future__ import annotations

import heapq
import io
import os
import struct
import zlib
from pathlib import Path
from typing import Any, Iterable, Iterator

import numpy as np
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

from .definitions import BagError

MAGIC = b'\x89MCAP0\r\n'
_MESSAGE_HEADER = struct.Struct('<BQ')
_CHUNK_HEAD = struct.Struct('<BQQQQII')   # opcode, length, start, end, size, crc, len(compr.)
_RECORD_HEAD = struct.Struct('<BQH')      # opcode, length, (message) channel id
_LOG_TIME = struct.Struct('<Q')
_MESSAGE_FIXED = 2 + 4 + 8 + 8            # channel id, sequence, log time, publish time
_INDEX_HEAD = struct.Struct('<BQHI')      # message index: opcode, length, channel, size

# --------------------------------------------------------------------------------------
# Sequential scanning (footer-less / torn files)
# --------------------------------------------------------------------------------------

_OPNAMES = {int(op): op.name for op in Opcode}


class RecordScanner:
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
        self._chunk_indexes: list = []
        self._channel_topics: dict[int, str] = {}   # channel id -> topic (indexed files)
        self._statistics_counts = False              # counts from the Statistics record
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
                self._channel_topics[channel.id] = channel.topic
            self._chunk_indexes = sorted(summary.chunk_indexes,
                                         key=lambda c: c.chunk_start_offset)
            self._statistics_counts = summary.statistics is not None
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
        scanner = RecordScanner(self.path)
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

    def batches(self, topics: set[str] | None
                ) -> Iterator[tuple[str, str, list[int], list[bytes]]]:
        """The messages of ``topics`` in bulk: (topic, type_name, log_times, payloads) per
        topic and chunk, in file order (not log-time order: sort by log time if it
        matters). Raises BagError on anything the per-message `messages` would read
        differently (a corrupt chunk, messages outside chunks, counts that disagree with
        the summary): the caller then reads per message."""
        if self._loaded is not None:
            grouped: dict[str, tuple[list[int], list[bytes]]] = {}
            for log_time, _, topic, data in self._loaded:
                if topics is None or topic in topics:
                    entry = grouped.get(topic)
                    if entry is None:
                        entry = grouped[topic] = ([], [])
                    entry[0].append(log_time)
                    entry[1].append(data)
            for topic, (log_times, payloads) in grouped.items():
                yield topic, self.types[topic], log_times, payloads
            return
        wanted = {cid: topic for cid, topic in self._channel_topics.items()
                  if topics is None or topic in topics}
        seen: dict[str, int] = {}
        buffer = bytearray()     # one buffer for every chunk: no allocation per chunk
        with open(self.path, 'rb') as f:
            for index in self._chunk_indexes:
                f.seek(index.chunk_start_offset)
                if len(buffer) < index.chunk_length:
                    buffer = bytearray(index.chunk_length)
                view = memoryview(buffer)[:index.chunk_length]
                got = f.readinto(view)
                data = self._chunk_records(view[:got])
                per: dict[int, tuple[list[int], list[bytes]]] = {}
                if not self._indexed_messages(f, data, index, wanted, per):
                    per = {}
                    self._walk(data, wanted, per)
                for cid, (log_times, payloads) in per.items():
                    topic = wanted[cid]
                    seen[topic] = seen.get(topic, 0) + len(payloads)
                    yield topic, self.types[topic], log_times, payloads
        for topic in wanted.values():
            if seen.get(topic, 0) != self.counts.get(topic, 0):
                raise BagError(f'{self.path}: {seen.get(topic, 0)} {topic} messages in the '
                               f'chunks, the summary counts {self.counts.get(topic)}')

    def _indexed_messages(self, f, data: bytes, index, wanted: dict[int, str],
                          per: dict[int, tuple[list[int], list[bytes]]]) -> bool:
        """The wanted channels' messages of a chunk through its message indexes (no walk
        over every record), each indexed record checked to be a message of that channel
        at that log time; False if the chunk has no usable indexes (then walk it)."""
        offsets = index.message_index_offsets
        if not offsets or not index.message_index_length:
            return False
        start = min(offsets.values())
        f.seek(start)
        block = f.read(index.message_index_length)
        u8 = np.frombuffer(data, dtype=np.uint8)
        for cid, topic in wanted.items():
            at = offsets.get(cid)
            if at is None:
                continue            # no message of the channel in this chunk
            pos = at - start
            try:
                opcode, _, channel, size = _INDEX_HEAD.unpack_from(block, pos)
            except struct.error:
                return False
            if opcode != Opcode.MESSAGE_INDEX or channel != cid or size % 16 \
                    or pos + _INDEX_HEAD.size + size > len(block):
                return False
            pairs = np.frombuffer(block, dtype='<u8', count=size // 8,
                                  offset=pos + _INDEX_HEAD.size).reshape(-1, 2)
            order = np.argsort(pairs[:, 1], kind='stable')
            log_times, where = pairs[order, 0], pairs[order, 1]
            n = len(where)
            if not n:
                continue
            if (where[-1] + 31 > len(data)) or (n > 1 and (np.diff(where) == 0).any()):
                return False
            w = where.astype(np.int64)
            head = u8[w[:, None] + np.arange(31)]           # each record's fixed part
            lengths = np.ascontiguousarray(head[:, 1:9]).view('<u8').ravel()
            ends = w + 9 + lengths.astype(np.int64)
            if ((head[:, 0] != Opcode.MESSAGE).any()
                    or (np.ascontiguousarray(head[:, 9:11]).view('<u2').ravel() != cid).any()
                    or (np.ascontiguousarray(head[:, 15:23]).view('<u8').ravel()
                        != log_times).any()
                    or (lengths < _MESSAGE_FIXED).any() or (ends > len(data)).any()):
                return False
            begins = (w + 31).tolist()
            per[cid] = (log_times.tolist(),
                        [bytes(data[a:b]) for a, b in zip(begins, ends.tolist())])
        return True

    def _chunk_records(self, record: memoryview) -> memoryview | bytes:
        """The (decompressed, CRC-checked) records of one chunk record."""
        try:
            opcode, length, _, _, size, crc, clen = _CHUNK_HEAD.unpack_from(record, 0)
            if opcode != Opcode.CHUNK or length + 9 != len(record):
                raise BagError(f'{self.path}: a chunk index points at no chunk')
            pos = _CHUNK_HEAD.size
            compression = bytes(record[pos:pos + clen]).decode('utf-8')
            pos += clen
            (rlen,) = _LOG_TIME.unpack_from(record, pos)
            pos += 8
            data = record[pos:pos + rlen]
            if len(data) != rlen:
                raise BagError(f'{self.path}: torn chunk')
        except (struct.error, UnicodeDecodeError) as exc:
            raise BagError(f'{self.path}: corrupt chunk: {exc}') from None
        if compression:
            import mcap.stream_reader as sr
            try:
                if compression == 'zstd' and sr.zstandard is not None:
                    data = sr.zstandard.decompress(data, size)
                elif compression == 'lz4' and sr.lz4 is not None:
                    data = sr.lz4.decompress(data)
                else:
                    raise BagError(f'{self.path}: chunk compression {compression!r} '
                                   'unsupported')
            except BagError:
                raise
            except Exception as exc:  # noqa: BLE001 - any decompressor failure
                raise BagError(f'{self.path}: chunk does not decompress: {exc}') from None
        if len(data) != size:
            raise BagError(f'{self.path}: chunk size mismatch')
        if crc != 0 and zlib.crc32(data) != crc:
            raise BagError(f'{self.path}: chunk CRC mismatch')
        return data

    def _walk(self, data: bytes, wanted: dict[int, str],
              per: dict[int, tuple[list[int], list[bytes]]]) -> int:
        """Appends (log time, payload) of the wanted channels' messages of a chunk's
        records to ``per``; returns how many messages the chunk holds."""
        end = len(data)
        pos = 0
        count = 0
        unpack_head, unpack_time = _RECORD_HEAD.unpack_from, _LOG_TIME.unpack_from
        known = self._channel_topics
        message = int(Opcode.MESSAGE)
        try:
            while pos < end:
                opcode, length, cid = unpack_head(data, pos)
                nxt = pos + 9 + length
                if nxt > end:
                    raise BagError(f'{self.path}: torn record inside a chunk')
                if opcode == message:
                    if length < _MESSAGE_FIXED:
                        raise BagError(f'{self.path}: short message record')
                    count += 1
                    if cid in wanted:
                        entry = per.get(cid)
                        if entry is None:
                            entry = per[cid] = ([], [])
                        entry[0].append(unpack_time(data, pos + 15)[0])
                        entry[1].append(bytes(data[pos + 31:nxt]))
                    elif cid not in known:
                        raise BagError(f'{self.path}: message on an unknown channel')
                elif opcode not in (Opcode.SCHEMA, Opcode.CHANNEL):
                    raise BagError(f'{self.path}: record 0x{opcode:02x} inside a chunk')
                pos = nxt
        except struct.error as exc:
            raise BagError(f'{self.path}: corrupt chunk: {exc}') from None
        return count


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

    def batches(self, topics: Iterable[str] | str | None = None
                ) -> Iterator[tuple[str, str, list[int], list[bytes]]]:
        """The messages of ``topics`` in bulk, chunk by chunk (memory: one chunk at a time
        for finished files): (topic, type_name, log_times, payloads) in file order, each
        batch one topic's messages of one chunk in the order they were written. Not in
        log-time order across batches: a caller that needs `messages`' order sorts each
        topic's messages stably by log time (files in order, then chunks, then records).
        Raises BagError wherever `messages` might read differently (see
        _FileData.batches): read per message then."""
        if isinstance(topics, str):
            topics = [topics]
        wanted = None if topics is None else set(topics)
        for data in self._data:
            yield from data.batches(wanted)

    def __repr__(self) -> str:
        return (f'BagReader({str(self.path)!r}, topics={len(self.topics)}, '
                f'problems={len(self.problems)})')


def open_bag(path: str | os.PathLike) -> BagReader:
    """Opens a bag directory or a bare .mcap file for reading (see BagReader)."""
    return BagReader(path)
