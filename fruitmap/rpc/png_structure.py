"""A PNG's structure checked before OpenCV decodes it, so that a broken one writes no log line.

OpenCV's PNG decoder lets libpng print every fault it meets to stderr ("libpng error: IDAT:
incorrect data check", "... CRC error", "bad adaptive filter value"), one line per broken image
past any rate limit of ours (the fuzz drill's 3000 requests logged 360 lines, not 100). Here the
faults libpng would meet in random damage are found first and raised as BAD_IMAGE: chunks that
run past the data or fail their CRC, an IHDR libpng refuses, a palette image without PLTE, and
image data that does not inflate, inflates to another size than the header declares, or has a
row filter byte outside 0-4. The data is inflated in 1 MiB steps, so checking costs about one
more inflate of time and 1 MiB of memory. Crafted chunks with valid CRCs and bad contents are not
looked into.
"""

from __future__ import annotations

import struct
import zlib

import numpy as np

from fruitmap.errors import InvalidArgumentError

SIGNATURE_BYTES = 8
INFLATE_STEP_BYTES = 1024 * 1024
# Channels of each PNG colour type, and the bit depths the standard allows for it.
_CHANNELS = {0: 1, 2: 3, 3: 1, 4: 2, 6: 4}
_BIT_DEPTHS = {0: (1, 2, 4, 8, 16), 2: (8, 16), 3: (1, 2, 4, 8), 4: (8, 16), 6: (8, 16)}
# Adam7: (first row, first column, row step, column step) of each of the seven passes.
_ADAM7 = ((0, 0, 8, 8), (0, 4, 8, 8), (4, 0, 8, 4), (0, 2, 4, 4), (2, 0, 4, 2), (0, 1, 2, 2))
_ADAM7 += ((1, 0, 2, 1),)
MAX_FILTER_TYPE = 4


def _bad(field: str, problem: str) -> InvalidArgumentError:
    return InvalidArgumentError(
        f"{field}: not a valid PNG: {problem}", reason="BAD_IMAGE", metadata={"field": field}
    )


def _chunks(data: bytes, field: str):
    """(type, body) of each chunk up to IEND; raises on a chunk past the end or a bad CRC."""
    position = SIGNATURE_BYTES
    while position < len(data):
        if position + 12 > len(data):
            raise _bad(field, f"a chunk header at byte {position} runs past the data")
        (length,) = struct.unpack(">I", data[position : position + 4])
        end = position + 12 + length
        if end > len(data):
            raise _bad(field, f"a chunk of {length} bytes at byte {position} runs past the data")
        kind = data[position + 4 : position + 8]
        body = data[position + 8 : end - 4]
        (crc,) = struct.unpack(">I", data[end - 4 : end])
        if zlib.crc32(body, zlib.crc32(kind)) != crc:
            raise _bad(field, f"chunk {kind!r} at byte {position} fails its CRC")
        yield kind, body
        if kind == b"IEND":
            return
        position = end


def _row_segments(width: int, height: int, bits_per_pixel: int, interlaced: bool):
    """(rows, bytes per row with its filter byte) of the image, or of each Adam7 pass."""
    passes = _ADAM7 if interlaced else ((0, 0, 1, 1),)
    segments = []
    for row0, col0, row_step, col_step in passes:
        rows = (height - row0 + row_step - 1) // row_step
        cols = (width - col0 + col_step - 1) // col_step
        if rows > 0 and cols > 0:
            segments.append((rows, 1 + (cols * bits_per_pixel + 7) // 8))
    return segments


def check_png(data: bytes, field: str, *, image_data: bool = True) -> None:
    """Raises BAD_IMAGE where libpng would fail on (and print about) `data`, a PNG. Without
    `image_data` only the chunks, their CRCs and the header are checked (~0.3 ms for a 640x480
    frame's PNGs, against ~12 ms with the inflate): random damage fails a CRC, so what still
    reaches libpng is compressed data made broken with valid CRCs."""
    header, palette, compressed = None, False, []
    for kind, body in _chunks(data, field):
        if header is None:
            if kind != b"IHDR" or len(body) != 13:
                raise _bad(field, "the first chunk is not a 13-byte IHDR")
            header = struct.unpack(">IIBBBBB", body)
        elif kind == b"PLTE":
            palette = True
        elif kind == b"IDAT":
            compressed.append(body)
    if header is None:
        raise _bad(field, "no IHDR chunk")
    width, height, bit_depth, colour_type, compression, filtering, interlace = header
    if bit_depth not in _BIT_DEPTHS.get(colour_type, ()):
        raise _bad(field, f"bit depth {bit_depth} with colour type {colour_type}")
    if compression != 0 or filtering != 0 or interlace not in (0, 1):
        raise _bad(field, "unknown compression, filter or interlace method")
    if colour_type == 3 and not palette:
        raise _bad(field, "a palette image without a PLTE chunk")
    if image_data:
        segments = _row_segments(width, height, _CHANNELS[colour_type] * bit_depth, interlace == 1)
        _check_image_data(compressed, segments, field)


def _check_image_data(compressed: list[bytes], segments, field: str) -> None:
    """Inflates the IDAT data in steps, checking each row's filter byte and the total size."""
    # Where each row (of each pass) starts in the inflated stream.
    starts, base = [], 0
    for rows, stride in segments:
        starts.append((base, rows, stride))
        base += rows * stride
    expected = base
    inflater = zlib.decompressobj()
    produced = 0
    try:
        pending = b"".join(compressed)
        while pending and not inflater.eof:
            out = inflater.decompress(pending, INFLATE_STEP_BYTES)
            pending = inflater.unconsumed_tail
            _check_filters(out, produced, starts, field)
            produced += len(out)
            if produced > expected:
                break
    except zlib.error as error:
        raise _bad(field, f"the image data does not inflate ({error})") from None
    if produced != expected or not inflater.eof:
        raise _bad(
            field, f"the image data inflates to {produced}+ bytes, the header says {expected}"
        )
    if inflater.unused_data or pending:
        raise _bad(field, "bytes after the end of the compressed image data")


def _check_filters(out: bytes, offset: int, starts, field: str) -> None:
    """Raises when a row filter byte within out (at `offset` of the stream) is above 4."""
    values = np.frombuffer(out, dtype=np.uint8)
    end = offset + len(out)
    for base, rows, stride in starts:
        first = max(0, -(-(offset - base) // stride))
        last = min(rows, -(-(end - base) // stride))
        if first >= last:
            continue
        positions = base + stride * np.arange(first, last) - offset
        if np.any(values[positions] > MAX_FILTER_TYPE):
            raise _bad(field, "a row filter type above 4")
