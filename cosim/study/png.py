"""PNG files written straight from an RGB pixel array (PNG specification, 2nd edition).

Every row unfiltered and the whole image deflated at zlib level 1: a figure of mostly
plain background compresses about as well as with the adaptive filters of an image
library at its default level, in a quarter of the time (docs/performance.md).
"""
from __future__ import annotations

import struct
import zlib

import numpy as np

SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _chunk(kind: bytes, data: bytes) -> bytes:
    return (struct.pack(">I", len(data)) + kind + data
            + struct.pack(">I", zlib.crc32(kind + data)))


def encode(rgb: np.ndarray, text: dict[str, str] | None = None, level: int = 1) -> bytes:
    """The PNG file of ``rgb`` (height x width x 3, uint8: 8-bit truecolour), with
    ``text`` as tEXt chunks (Latin-1 keywords and values)."""
    rgb = np.asarray(rgb)
    height, width, channels = rgb.shape
    if channels != 3:
        raise ValueError(f"expected RGB pixels (height x width x 3), got {rgb.shape}")
    rows = np.zeros((height, 1 + 3 * width), dtype=np.uint8)   # filter byte 0: none
    rows[:, 1:].reshape(height, width, 3)[...] = rgb           # one copy, of any strides
    header = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    chunks = [_chunk(b"IHDR", header)]
    for key, value in (text or {}).items():
        chunks.append(_chunk(b"tEXt", key.encode("latin-1") + b"\0" + value.encode("latin-1")))
    chunks.append(_chunk(b"IDAT", zlib.compress(rows.tobytes(), level)))
    chunks.append(_chunk(b"IEND", b""))
    return SIGNATURE + b"".join(chunks)
