"""Loss counters of the recorder (pure)."""

from __future__ import annotations

import numpy as np
import pytest
from rosbags.typesys import get_typestore, Stores

from wip_control.bag.loss import (
    float64_array_first,
    Float64ArrayFirst,
    is_stamped_array,
    newest_stamps_ns,
    SequenceGapCounter,
    StampGapCounter,
)
from wip_control.wire import layouts

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


def test_sequence_gaps_count_missing_samples_and_restarts():
    counter = SequenceGapCounter()
    missing = [counter.update(s) for s in (1, 2, 3, 7, 8, 10, 1, 2)]
    assert missing == [0, 0, 0, 3, 0, 1, 0, 0]
    counter.count(3)
    counter.count(1)
    assert counter.lost == 4 and counter.resets == 1


def test_stamp_gaps_find_missing_control_steps():
    tc = 0.002
    rng = np.random.default_rng(5)
    stamps = np.arange(1000) * tc
    dropped = np.sort(rng.choice(np.arange(1, 999), size=37, replace=False))
    kept = np.delete(stamps, dropped)
    counter = StampGapCounter()
    total = sum(counter.update(float(s)) for s in kept)
    assert total == 37 == counter.missing
    assert counter.period == pytest.approx(tc)


def test_stamp_gaps_ignore_repeats_learn_the_period_late_and_survive_restarts():
    counter = StampGapCounter()
    for s in (0.0, 0.02, 0.04, 0.04, 0.05, 0.06, 0.09):
        counter.update(s)
    # 0.02 steps first looked like the period; the 0.01 step reveals the two steps missing
    # before it (0.01, 0.03); 0.06 -> 0.09 misses 0.07 and 0.08.
    assert counter.repeated == 1 and counter.period == pytest.approx(0.01)
    assert counter.missing == 4
    for s in (0.0, 0.01, 0.03):  # the simulation restarted from 0: one more step missing
        counter.update(s)
    assert counter.restarts == 1 and counter.missing == 5


def _array(values, labels=layouts.CONTROLLER_STATE_LAYOUT.labels) -> bytes:
    t = TYPESTORE.types
    dims = [t['std_msgs/msg/MultiArrayDimension'](label=x, size=1, stride=1) for x in labels]
    msg = t['std_msgs/msg/Float64MultiArray'](
        layout=t['std_msgs/msg/MultiArrayLayout'](dim=dims, data_offset=0),
        data=np.asarray(values, dtype=np.float64))
    return bytes(TYPESTORE.serialize_cdr(msg, 'std_msgs/msg/Float64MultiArray'))


def test_first_element_is_read_from_cdr_with_and_without_cache():
    first = Float64ArrayFirst()
    n = len(layouts.CONTROLLER_STATE_LAYOUT)
    for k in range(5):
        data = _array([k * 0.002] + [1.0] * (n - 1))
        assert first(data) == k * 0.002 == float64_array_first(data)
    other = _array([7.5, 1.0], labels=('stamp [s]', 'x [1]'))  # another layout: re-parsed
    assert first(other) == 7.5
    assert first(_array([], labels=())) is None
    assert float64_array_first(b'\x00\x01\x00') is None


def test_only_the_stacks_stamped_arrays_have_a_stamp():
    array = 'std_msgs/msg/Float64MultiArray'
    assert is_stamped_array('/wip/wheel_torque_cmd', array)
    assert is_stamped_array('/wip3/controller_state', array)  # a fleet's namespace
    assert not is_stamped_array('/wip/effort_controller/commands', array)  # bare efforts
    assert not is_stamped_array('/wip/wheel_torque_cmd', 'std_msgs/msg/String')
    torque = _array([0.004, -8.5, -8.4], labels=('stamp [s]', 'tau_left [N*m]',
                                                 'tau_right [N*m]'))
    efforts = _array([-8.5, -8.4], labels=('tau_left [N*m]', 'tau_right [N*m]'))
    newest = newest_stamps_ns([('/wip/wheel_torque_cmd', array, torque),
                               ('/wip/effort_controller/commands', array, efforts)])
    assert newest == {'/wip/wheel_torque_cmd': 4_000_000}
