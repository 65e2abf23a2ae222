"""Helpers shared by the evaluation tests beside quad_bringup (tests/quad_bringup) and their
halves that fly the graph (tests/graph)."""
from __future__ import annotations

import math
import struct
import zlib

#: Relative tolerance of a score against its independent computation.
REL = 1e-12
PNG_MAGIC = b'\x89PNG\r\n\x1a\n'


def assert_close(a, b, what):
    assert math.isfinite(a) and math.isfinite(b), what
    assert abs(a - b) <= REL * max(abs(a), abs(b)), f'{what}: {a!r} vs {b!r}'


def png_size(path):
    """(width, height) from the IHDR chunk, after checking the signature and its CRC."""
    raw = path.read_bytes()
    assert raw[:8] == PNG_MAGIC, path
    length, kind = struct.unpack('>I4s', raw[8:16])
    assert kind == b'IHDR' and length == 13
    body = raw[16:29]
    assert struct.unpack('>I', raw[29:33])[0] == zlib.crc32(b'IHDR' + body)
    assert raw[-12:] == b'\x00\x00\x00\x00IEND\xaeB`\x82', 'PNG not finished'
    return struct.unpack('>II', body[:8])
