"""Recovering a bag from a killed writer's raw (footer-less, possibly torn) MCAP file:
every complete record is rewritten into a new, finished bag (docs/protocol.md "Run folder",
"The bag": the launcher recovers a dead recorder's file into flight/).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Iterator

from mcap.records import Channel, Message, Metadata, Schema

from .definitions import BagError
from .reader import RecordScanner
from .writer import BagWriter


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
    scanner = RecordScanner(raw)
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
