"""The one walker of a serialized ``std_msgs/msg/Float64MultiArray`` (pure, no rclpy).

The recorder's loss counter, the bag reader, the plot tool and the codecs' fallback read the
stack's arrays from their CDR bytes with this module, so there is one definition of where each
field sits. Layout of the bytes (plain CDR, XCDR1; alignment is relative to the end of the
4-byte encapsulation header)::

    octet[4]  encapsulation: 00 00 (big endian) or 00 01 (little endian), 2 option bytes
    uint32    len(layout.dim)
    per dim:  uint32 len(label) + 1, label bytes, NUL    (string)
              uint32 size, uint32 stride                 (aligned to 4)
    uint32    layout.data_offset
    uint32    len(data)
    float64   data[i]                                    (aligned to 8 when len(data) > 0)

Trailing bytes after the last element are allowed (``serialize_message`` may add padding).

Errors: every malformed, truncated or unsupported buffer raises :class:`CdrError` (a
``ValueError``) with a reason; no ``IndexError``, ``struct.error`` or ``UnicodeDecodeError``
escapes. :func:`layout_mismatch` compares a parsed header with a documented
:class:`~wip_control.wire.layouts.ArrayLayout` (labels and length).

Speed: the stack's publishers send the same header every step, so :class:`HeaderCache` keeps
the bytes up to ``data[0]`` of the last parsed message; a buffer starting with the same bytes
has the same header (the element count is part of those bytes) and costs one comparison.
"""

from __future__ import annotations

from collections.abc import Sequence
import struct
from typing import NamedTuple

from wip_control.wire.layouts import ArrayLayout

HEADER_SIZE = 4  # encapsulation header, bytes
_MIN_DIM_SIZE = 12  # bytes of one dimension with an empty label: length, size, stride
_LE = (struct.Struct('<I'), struct.Struct('<d'))
_BE = (struct.Struct('>I'), struct.Struct('>d'))
_LE2, _BE2 = struct.Struct('<II'), struct.Struct('>II')  # size + stride, data_offset + count


class CdrError(ValueError):
    """The bytes are not a (supported) serialized ``Float64MultiArray``; the message says why."""


class Dimension(NamedTuple):
    """One ``std_msgs/MultiArrayDimension``."""

    label: str
    size: int
    stride: int


class ArrayHeader(NamedTuple):
    """Everything of a serialized ``Float64MultiArray`` before ``data[0]``.

    Attributes
    ----------
    dims : tuple of Dimension
        ``layout.dim``.
    data_offset : int
        ``layout.data_offset`` (elements, as in the message; not a byte offset).
    count : int
        ``len(data)``.
    offset : int
        Byte offset of ``data[0]`` in the buffer (encapsulation header included).
    little_endian : bool
        Byte order of the buffer.
    """

    dims: tuple[Dimension, ...]
    data_offset: int
    count: int
    offset: int
    little_endian: bool

    @property
    def labels(self) -> tuple[str, ...]:
        """``layout.dim[i].label`` for every dimension."""
        return tuple(d.label for d in self.dims)

    @property
    def end(self) -> int:
        """Byte offset just after the last element."""
        return self.offset + 8 * self.count


class DecodedArray(NamedTuple):
    """A decoded ``Float64MultiArray``: its header and ``data``."""

    header: ArrayHeader
    data: tuple[float, ...]

    @property
    def labels(self) -> tuple[str, ...]:
        return self.header.labels


def _align(pos: int, n: int) -> int:
    return (pos + n - 1) & -n


def parse_header(buffer: bytes | bytearray | memoryview) -> ArrayHeader:
    """Walk the bytes of a serialized ``Float64MultiArray`` up to ``data[0]``.

    Parameters
    ----------
    buffer : bytes-like
        The CDR bytes, encapsulation header included.

    Returns
    -------
    ArrayHeader

    Raises
    ------
    CdrError
        Unsupported encapsulation, truncated buffer, a label that is not UTF-8, or more
        elements than the buffer holds.
    """
    size = len(buffer)
    if size < HEADER_SIZE + 4:
        raise CdrError(f'Float64MultiArray: {size} bytes is shorter than the CDR header')
    if buffer[0] != 0 or buffer[1] not in (0, 1):
        raise CdrError('Float64MultiArray: unsupported CDR encapsulation '
                       f'{bytes(buffer[:2]).hex()} (plain CDR 0000 or 0001 expected)')
    little = buffer[1] == 1
    u32 = (_LE if little else _BE)[0].unpack_from
    # Positions are relative to the body (after the encapsulation header); ``end`` is its size.
    end = size - HEADER_SIZE
    (n_dims,) = u32(buffer, HEADER_SIZE)
    pos = 4
    if n_dims * _MIN_DIM_SIZE > end - pos:
        raise CdrError(f'Float64MultiArray: {n_dims} dimensions do not fit in {size} bytes')
    dims = []
    for i in range(n_dims):
        pos = (pos + 3) & -4
        if pos + 4 > end:
            raise CdrError(f'Float64MultiArray: truncated at the label of dim {i} '
                           f'({size} bytes)')
        (length,) = u32(buffer, HEADER_SIZE + pos)
        pos += 4
        if pos + length > end:
            raise CdrError(f'Float64MultiArray: truncated label of dim {i} ({length} bytes '
                           f'announced, {end - pos} left)')
        start = HEADER_SIZE + pos
        try:
            label = str(buffer[start:start + length - 1], 'utf-8') if length else ''
        except UnicodeDecodeError as exc:
            raise CdrError(f'Float64MultiArray: label of dim {i} is not UTF-8 ({exc})') from None
        pos = (pos + length + 3) & -4
        if pos + 8 > end:
            raise CdrError(f'Float64MultiArray: truncated at the size and stride of dim {i} '
                           f'({size} bytes)')
        dim_size, stride = (_LE2 if little else _BE2).unpack_from(buffer, HEADER_SIZE + pos)
        pos += 8
        dims.append(Dimension(label, dim_size, stride))
    pos = (pos + 3) & -4
    if pos + 8 > end:
        raise CdrError(f'Float64MultiArray: truncated at layout.data_offset and the length of '
                       f'data ({size} bytes)')
    data_offset, count = (_LE2 if little else _BE2).unpack_from(buffer, HEADER_SIZE + pos)
    pos += 8
    if count:
        pos = (pos + 7) & -8
    if pos + 8 * count > end:
        raise CdrError(f'Float64MultiArray: {count} elements do not fit in {size} bytes')
    return ArrayHeader(tuple(dims), data_offset, count, pos + HEADER_SIZE, little)


def values(buffer: bytes | bytearray | memoryview, header: ArrayHeader) -> tuple[float, ...]:
    """``data`` of a buffer whose header is ``header`` (from :func:`parse_header` or a cache)."""
    fmt = ('<' if header.little_endian else '>') + f'{header.count}d'
    return struct.unpack_from(fmt, buffer, header.offset)


def decode(buffer: bytes | bytearray | memoryview) -> DecodedArray:
    """Header and data of a serialized ``Float64MultiArray``; :class:`CdrError` if malformed."""
    header = parse_header(buffer)
    return DecodedArray(header, values(buffer, header))


def first_value(buffer: bytes | bytearray | memoryview, header: ArrayHeader) -> float:
    """``data[0]`` (the stack's stamp, s) of a buffer with ``header``; needs ``count > 0``."""
    if header.count == 0:
        raise CdrError('Float64MultiArray: empty data, no first element')
    f64 = (_LE if header.little_endian else _BE)[1]
    return f64.unpack_from(buffer, header.offset)[0]


class HeaderCache:
    """:func:`parse_header` with the header of the last parsed buffer remembered.

    A buffer whose bytes up to ``data[0]`` equal those of the last parsed one has the same
    header (labels, count and byte order are all in those bytes), so the common case of one
    publisher's stream is one bytes comparison. Use one cache per stream (topic).
    """

    def __init__(self) -> None:
        self._prefix = b''
        self._header: ArrayHeader | None = None
        self.parsed = 0  # buffers that needed the full walk (for tests and curiosity)

    def header(self, buffer: bytes | bytearray | memoryview) -> ArrayHeader:
        """Header of ``buffer``; :class:`CdrError` if it is malformed."""
        cached = self._header
        if (cached is not None and len(buffer) >= cached.end
                and buffer[:cached.offset] == self._prefix):
            return cached
        header = parse_header(buffer)
        self.parsed += 1
        self._header = header
        self._prefix = bytes(buffer[:header.offset])
        return header

    def decode(self, buffer: bytes | bytearray | memoryview) -> DecodedArray:
        """Like :func:`decode`, through the cache."""
        header = self.header(buffer)
        return DecodedArray(header, values(buffer, header))


def layout_mismatch(labels: Sequence[str], count: int, layout: ArrayLayout) -> str | None:
    """Why an array with ``labels`` and ``count`` elements is not in ``layout`` (None if it is).

    The stack's arrays carry one labelled dimension per element, in the layout's order.
    """
    labels = tuple(labels)
    if labels != layout.labels:
        return (f'{layout.topic}: layout labels {list(labels)[:4]}... do not match the '
                f'documented layout {list(layout.labels)[:4]}...')
    if count != len(layout):
        return f'{layout.topic}: {count} elements, expected {len(layout)}'
    return None


def encode(labels: Sequence[str], data: Sequence[float], *, data_offset: int = 0,
           little_endian: bool = True, sizes: Sequence[int] | None = None,
           strides: Sequence[int] | None = None) -> bytes:
    """CDR bytes of a ``Float64MultiArray`` (padding zeroed): the inverse of :func:`decode`.

    Each dimension has size and stride 1 unless ``sizes`` / ``strides`` are given. For tests
    and tools; the nodes encode with the rclpy-built templates of :mod:`wip_control.ros.codecs`.
    """
    u32, f64 = _LE if little_endian else _BE
    sizes = [1] * len(labels) if sizes is None else list(sizes)
    strides = [1] * len(labels) if strides is None else list(strides)
    if not len(sizes) == len(strides) == len(labels):
        raise ValueError(f'{len(labels)} labels, {len(sizes)} sizes, {len(strides)} strides')
    body = bytearray(u32.pack(len(labels)))

    def pad(n: int) -> None:
        body.extend(bytes(_align(len(body), n) - len(body)))

    for label, size, stride in zip(labels, sizes, strides, strict=True):
        raw = label.encode('utf-8') + b'\x00'
        pad(4)
        body += u32.pack(len(raw)) + raw
        pad(4)
        body += u32.pack(size) + u32.pack(stride)
    pad(4)
    body += u32.pack(data_offset) + u32.pack(len(data))
    if len(data):
        pad(8)
        for v in data:
            body += f64.pack(v)
    return bytes((0, 1 if little_endian else 0, 0, 0)) + bytes(body)
