"""The pure ``Float64MultiArray`` walker (:mod:`wip_control.wire.cdr`) against the bytes rclpy
itself serializes (``serialize_message``): every field, the stack layouts and odd ones."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rclpy.serialization import serialize_message
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from wip_control.ros import codecs
from wip_control.ros.errors import InputError
from wip_control.wire import cdr
from wip_control.wire.layouts import ARRAY_LAYOUTS


def _message(labels, sizes, strides, data_offset, data) -> Float64MultiArray:
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=lab, size=s, stride=st)
                      for lab, s, st in zip(labels, sizes, strides, strict=True)]
    msg.layout.data_offset = data_offset
    msg.data = [float(v) for v in data]
    return msg


@pytest.mark.parametrize('n_dims, n_data', [(0, 0), (0, 3), (1, 0), (3, 5), (18, 18)])
def test_walker_reads_every_field_of_rclpy_bytes(n_dims, n_data):
    rng = np.random.default_rng(100 * n_dims + n_data)
    labels = [f'v{i} [{"s" * (i % 5)}]' for i in range(n_dims)]  # every label padding
    sizes = rng.integers(0, 2**32, n_dims).tolist()
    strides = rng.integers(0, 2**32, n_dims).tolist()
    data = rng.normal(size=n_data) * 1e3
    data[:1] = math.inf if n_data else data[:1]  # the walker does not judge values
    msg = _message(labels, sizes, strides, 9, data)
    buf = serialize_message(msg)
    array = cdr.decode(buf)
    assert array.labels == tuple(labels)
    assert [d.size for d in array.header.dims] == sizes
    assert [d.stride for d in array.header.dims] == strides
    assert array.header.data_offset == 9
    assert array.data == tuple(msg.data)  # bit for bit
    # encode() writes rclpy's bytes but for the alignment padding, which Fast CDR leaves
    # uninitialised (compare with it zeroed).
    theirs = bytearray(buf)
    for start, end in codecs._padding(msg):
        theirs[start:end] = bytes(end - start)
    ours = cdr.encode(labels, data, data_offset=9, sizes=sizes, strides=strides)
    assert bytes(theirs[:len(ours)]) == ours
    assert len(theirs) - len(ours) < 8  # at most trailing padding after the data


@pytest.mark.parametrize('topic', sorted(ARRAY_LAYOUTS))
def test_walker_reads_the_codec_templates_and_agrees_with_the_layout(topic):
    layout = ARRAY_LAYOUTS[topic]
    codec = codecs.ArrayCodec(layout)
    values = [math.e * (i - 3) for i in range(len(layout))]
    array = cdr.HeaderCache().decode(codec.encode(values))
    assert cdr.layout_mismatch(array.labels, len(array.data), layout) is None
    assert array.data == tuple(values)
    assert cdr.decode(serialize_message(codec.message(values))).data == tuple(values)


def test_codec_fallback_rejects_truncated_and_garbage_bytes_with_input_errors():
    codec = codecs.ArrayCodec(ARRAY_LAYOUTS['wheel_torque_cmd'])
    msg = codec.message([1.0, 2.0, 3.0])
    msg.layout.dim[1].size = 4  # valid, but not the template: takes the walker
    buf = serialize_message(msg)
    assert codec.decode(buf) == (1.0, 2.0, 3.0)
    for cut in range(cdr.parse_header(buf).end):  # (rclpy may add trailing padding)
        with pytest.raises(InputError, match='not a Float64MultiArray'):
            codec.decode(buf[:cut])
    msg.layout.dim[1].label = 'tau_l [N*m]'
    with pytest.raises(InputError, match='do not match the documented layout'):
        codec.decode(serialize_message(msg))
