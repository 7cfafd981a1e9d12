"""The one walker of serialized ``Float64MultiArray`` bytes (:mod:`wip_control.wire.cdr`),
pure: hand-built bytes, an independent serializer (``rosbags``), truncated and garbage input.

The rclpy side (bytes from ``serialize_message``) is in ``test/ros/test_cdr_rclpy.py``.
"""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from rosbags.typesys import get_typestore, Stores

from wip_control.wire import cdr
from wip_control.wire.layouts import ARRAY_LAYOUTS, WHEEL_TORQUE_LAYOUT

FLOAT_ARRAY = 'std_msgs/msg/Float64MultiArray'


def hand_built() -> bytes:
    """``labels ('stamp [s]', 'a [1]')``, size 3 / stride 5 on dim 1, data_offset 7,
    data [0.5, -2.0], little endian, laid out by hand (offsets relative to the body)."""
    body = struct.pack('<I', 2)                                      # 0: two dims
    body += struct.pack('<I', 10) + b'stamp [s]\x00' + b'\x00\x00'   # 4: label, pad to 20
    body += struct.pack('<II', 1, 1)                                 # 20: size, stride
    body += struct.pack('<I', 6) + b'a [1]\x00' + b'\x00\x00'        # 28: label, pad to 40
    body += struct.pack('<II', 3, 5)                                 # 40: size, stride
    body += struct.pack('<I', 7)                                     # 48: data_offset
    body += struct.pack('<I', 2)                                     # 52: count; 56 aligned
    body += struct.pack('<2d', 0.5, -2.0)                            # 56: data
    return b'\x00\x01\x00\x00' + body


def test_hand_built_bytes_decode_to_every_field():
    array = cdr.decode(hand_built())
    h = array.header
    assert h.dims == (cdr.Dimension('stamp [s]', 1, 1), cdr.Dimension('a [1]', 3, 5))
    assert h.labels == ('stamp [s]', 'a [1]')
    assert (h.data_offset, h.count, h.offset, h.little_endian) == (7, 2, 60, True)
    assert array.data == (0.5, -2.0)
    assert cdr.first_value(hand_built(), h) == 0.5
    # encode() writes exactly these bytes (padding zeroed, as laid out above).
    assert cdr.encode(['stamp [s]', 'a [1]'], [0.5, -2.0], data_offset=7, sizes=[1, 3],
                      strides=[1, 5]) == hand_built()


def test_trailing_bytes_after_the_data_are_allowed():
    assert cdr.decode(hand_built() + b'\x00' * 4).data == (0.5, -2.0)


@pytest.mark.parametrize('little_endian', [True, False])
@pytest.mark.parametrize('n', [0, 1, 3, 18])
def test_walker_equals_an_independent_serializer(little_endian, n):
    """``rosbags`` (an independent CDR implementation) serializes; the walker reads it back,
    both byte orders, empty data included (no alignment of an empty sequence)."""
    rng = np.random.default_rng(1234 + n)
    store = get_typestore(Stores.ROS2_JAZZY)
    t = store.types
    labels = [f'f{i} [{"m" * (i % 4)}]' for i in range(n)]  # label lengths hit every padding
    sizes = rng.integers(0, 2**32, n).tolist()
    strides = rng.integers(0, 2**32, n).tolist()
    data = rng.normal(size=n)
    msg = t[FLOAT_ARRAY](layout=t['std_msgs/msg/MultiArrayLayout'](
        dim=[t['std_msgs/msg/MultiArrayDimension'](label=lab, size=s, stride=st)
             for lab, s, st in zip(labels, sizes, strides, strict=True)], data_offset=42),
        data=data)
    buf = bytes(store.serialize_cdr(msg, FLOAT_ARRAY, little_endian=little_endian))
    array = cdr.decode(buf)
    assert array.header.little_endian is little_endian
    assert array.labels == tuple(labels)
    assert [d.size for d in array.header.dims] == sizes
    assert [d.stride for d in array.header.dims] == strides
    assert array.header.data_offset == 42
    assert array.data == tuple(data)  # bit for bit
    assert cdr.encode(labels, data, data_offset=42, sizes=sizes, strides=strides,
                      little_endian=little_endian) == buf


def test_every_truncation_raises_the_documented_error():
    buf = hand_built()
    for cut in range(len(buf)):
        with pytest.raises(cdr.CdrError, match='Float64MultiArray'):
            cdr.parse_header(buf[:cut])


@pytest.mark.parametrize('buf, reason', [
    (b'\x01\x01\x00\x00' + bytes(8), 'encapsulation'),
    (b'\x00\x07\x00\x00' + bytes(8), 'encapsulation'),  # XCDR2: not plain CDR
    (b'\x00\x01\x00\x00' + struct.pack('<I', 0xFFFFFFFF) + bytes(8), 'dimensions do not fit'),
    (b'\x00\x01\x00\x00' + struct.pack('<II', 1, 0xFFFF0000) + bytes(16), 'truncated label'),
    (b'\x00\x01\x00\x00' + struct.pack('<II', 1, 3) + b'\xff\xfe\x00\x00' + bytes(16),
     'not UTF-8'),
    (b'\x00\x01\x00\x00' + struct.pack('<III', 0, 0, 0x10000000) + bytes(16),
     'elements do not fit'),
])
def test_malformed_bytes_raise_with_a_reason(buf, reason):
    with pytest.raises(cdr.CdrError, match=reason):
        cdr.decode(buf)


def test_garbage_only_ever_raises_the_documented_error():
    """Random buffers (fixed seed), half of them with a valid encapsulation header, no
    dimension and a small element count so that the walk reaches the data: each parses or
    raises CdrError, nothing else."""
    rng = np.random.default_rng(7)
    parsed = 0
    for k in range(3000):
        buf = bytearray(rng.integers(0, 256, int(rng.integers(0, 120)), dtype=np.uint8))
        if k % 2 and len(buf) >= 16:
            buf[0:2] = b'\x00\x01'
            buf[4:8] = struct.pack('<I', 0)
            buf[12:16] = struct.pack('<I', int(rng.integers(0, 16)))
        try:
            array = cdr.decode(bytes(buf))
        except cdr.CdrError:
            continue
        parsed += 1
        assert len(array.data) == array.header.count
    assert parsed > 0  # some garbage is a valid (odd) array: the test reached the data


def test_header_cache_walks_a_repeated_header_once_and_rereads_a_new_one():
    cache = cdr.HeaderCache()
    labels = WHEEL_TORQUE_LAYOUT.labels
    for k in range(5):
        assert cache.decode(cdr.encode(labels, [k * 0.002, 1.0, -1.0])).data == \
            (k * 0.002, 1.0, -1.0)
    assert cache.parsed == 1
    other = cdr.encode(('stamp [s]', 'x [1]'), [7.5, 1.0])
    assert cache.decode(other).labels == ('stamp [s]', 'x [1]')
    assert cache.parsed == 2
    short = other[:-1]  # same prefix, the data cut: not the cached header, and an error
    with pytest.raises(cdr.CdrError, match='do not fit'):
        cache.header(short)
    with pytest.raises(cdr.CdrError, match='no first element'):
        cdr.first_value(b'', cdr.parse_header(cdr.encode((), ())))


@pytest.mark.parametrize('topic', sorted(ARRAY_LAYOUTS))
def test_layout_mismatch_names_labels_and_length(topic):
    layout = ARRAY_LAYOUTS[topic]
    assert cdr.layout_mismatch(layout.labels, len(layout), layout) is None
    assert 'do not match' in cdr.layout_mismatch(layout.labels[::-1], len(layout), layout)
    assert f'{len(layout) - 1} elements, expected {len(layout)}' in cdr.layout_mismatch(
        layout.labels, len(layout) - 1, layout)
    assert math.isnan(cdr.decode(cdr.encode(layout.labels, [math.nan] * len(layout))).data[0])
