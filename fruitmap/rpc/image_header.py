"""Size of a PNG or JPEG image read from its header, before anything is decoded.

A PNG of zeros compresses about 1000:1 (a 0.78 MB PNG decoded to 20000 x 20000 uint16, 800 MB,
in 3.5 s), so a request well within the message size limit could make a worker allocate
gigabytes. Reading the declared size first lets the codec refuse such images up front.
"""

from __future__ import annotations

import struct

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
JPEG_START = b"\xff\xd8"
# JPEG start-of-frame markers (baseline, progressive, lossless...); C4, C8 and CC share the
# range but are tables and a reserved marker, not frames.
_JPEG_FRAME_MARKERS = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}
# Markers that stand alone, without a length field.
_JPEG_BARE_MARKERS = frozenset([0x01, *range(0xD0, 0xD8)])
_JPEG_START_OF_SCAN = 0xDA


def encoded_image_size(data: bytes) -> tuple[int, int] | None:
    """(height, width) declared by a PNG or JPEG header; None when `data` is neither."""
    if data.startswith(PNG_SIGNATURE):
        return _png_size(data)
    if data.startswith(JPEG_START):
        return _jpeg_size(data)
    return None


def _png_size(data: bytes) -> tuple[int, int] | None:
    # The first chunk of every PNG is IHDR: length (4), "IHDR", width (4), height (4), ...
    header = data[len(PNG_SIGNATURE) : len(PNG_SIGNATURE) + 16]
    if len(header) < 16 or header[4:8] != b"IHDR":
        return None
    width, height = struct.unpack(">II", header[8:16])
    return height, width


def _jpeg_size(data: bytes) -> tuple[int, int] | None:
    # Segments follow the start marker: FF <marker> <length: 2 bytes, includes itself> ...
    # The frame header (SOFn) carries precision (1), height (2), width (2); it precedes the
    # first scan, after which the entropy-coded data is not segment-structured.
    position = len(JPEG_START)
    while position + 4 <= len(data):
        if data[position] != 0xFF:
            return None
        marker = data[position + 1]
        if marker == 0xFF:  # fill byte
            position += 1
            continue
        if marker in _JPEG_BARE_MARKERS:
            position += 2
            continue
        if marker == _JPEG_START_OF_SCAN:
            return None
        (length,) = struct.unpack(">H", data[position + 2 : position + 4])
        if marker in _JPEG_FRAME_MARKERS:
            frame = data[position + 4 : position + 9]
            if len(frame) < 5:
                return None
            height, width = struct.unpack(">HH", frame[1:5])
            return height, width
        if length < 2:
            return None
        position += 2 + length
    return None
