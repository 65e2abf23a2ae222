"""quad_bringup.record.bag.mcapfile writes, byte for byte, the file mcap-python's own Writer
writes with BagWriter's settings (chunked, uncompressed, CRCs, every index, summary
repeated): for the same records in the same order, out-of-order log times, empty payloads,
chunks closed at arbitrary points, a schema and a channel added mid-file, metadata before
and after messages, and a file without any message."""
from __future__ import annotations

import io
import random

import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, IndexType, Writer

from quad_bringup.record.bag.mcapfile import McapFile


def _write(make, script):
    stream = io.BytesIO()
    writer = make(stream)
    writer.start(profile='ros2', library='test')
    close_chunk = writer.flush if isinstance(writer, Writer) else writer.finish_chunk
    script(writer, close_chunk)
    writer.finish()
    return stream.getvalue()


def _reference(stream):
    return Writer(stream, chunk_size=2 ** 62, compression=CompressionType.NONE,
                  index_types=IndexType.ALL, use_chunking=True, enable_crcs=True)


def _flight(seed, messages):
    def script(writer, close_chunk):
        rng = random.Random(seed)
        schema = writer.register_schema('pkg/msg/A', 'ros2msg', b'float64 x')
        channels = [writer.register_channel(f'/t{i}', 'cdr', schema, {'k': str(i)})
                    for i in range(3)]
        writer.add_metadata('quad_run', {'config': '{}'})
        for i in range(messages):
            data = bytes(rng.randrange(256) for _ in range(rng.choice((0, 1, 7, 60, 301))))
            writer.add_message(rng.choice(channels), rng.randrange(10 ** 12), data,
                               rng.randrange(10 ** 12), i + 1)
            if rng.random() < 0.01:
                close_chunk()
            if i == messages // 2:
                other = writer.register_schema('pkg/msg/B', 'ros2msg', b'int32 y')
                channels.append(writer.register_channel('/late', 'cdr', other, {}))
        close_chunk()
        writer.add_metadata('rosbag2', {'serialized_metadata': 'x'})
    return script


@pytest.mark.parametrize('seed, messages', [(1, 3000), (2, 1), (3, 0)])
def test_same_bytes_as_mcap_writer(seed, messages):
    ours = _write(McapFile, _flight(seed, messages))
    theirs = _write(_reference, _flight(seed, messages))
    assert ours == theirs
    reader = make_reader(io.BytesIO(ours), validate_crcs=True)
    assert reader.get_summary().statistics.message_count == messages
    assert sum(1 for _ in reader.iter_messages()) == messages
