"""Writer, reader, metadata and schemas without rclpy, checked against independent readers.

``rosbags`` (an independent implementation of rosbag2 on PyPI) serializes the test messages and
reads our bags back; ``mcap``'s own reader checks the MCAP records.
"""

from __future__ import annotations

from pathlib import Path
import subprocess
import sys

from mcap.reader import make_reader
import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Reader as Rosbag2Reader
from rosbags.typesys import get_typestore, Stores
import yaml

from wip_control.bag import msgdefs
from wip_control.bag.metadata import (
    BagError,
    BagMetadata,
    dump_qos_profiles,
    INFINITE,
    parse_qos_profiles,
    QosProfile,
    QosTime,
)
from wip_control.bag.reader import (
    BagReader,
    decode_float64_multiarray,
    float_array_fields,
)
from wip_control.bag.writer import BagWriter
from wip_control.wire import layouts

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
TWIST = 'geometry_msgs/msg/Twist'
JOINT_STATE = 'sensor_msgs/msg/JointState'
FLOAT_ARRAY = 'std_msgs/msg/Float64MultiArray'
PUBLISHER_QOS = QosProfile(history='unknown', depth=0)  # what rclpy reports for a publisher


def _twist(rng: np.random.Generator) -> object:
    t = TYPESTORE.types
    return t[TWIST](linear=t['geometry_msgs/msg/Vector3'](x=rng.normal(), y=0.0, z=0.0),
                    angular=t['geometry_msgs/msg/Vector3'](x=0.0, y=0.0, z=rng.normal()))


def _joint_state(rng: np.random.Generator, k: int) -> object:
    t = TYPESTORE.types
    header = t['std_msgs/msg/Header'](stamp=t['builtin_interfaces/msg/Time'](sec=k, nanosec=5),
                                      frame_id='')
    return t[JOINT_STATE](header=header, name=list(layouts.JOINT_NAMES),
                          position=rng.normal(size=3), velocity=rng.normal(size=3),
                          effort=rng.normal(size=3))


def _torque(values: list[float]) -> object:
    t = TYPESTORE.types
    dims = [t['std_msgs/msg/MultiArrayDimension'](label=label, size=1, stride=1)
            for label in layouts.WHEEL_TORQUE_LAYOUT.labels]
    return t[FLOAT_ARRAY](layout=t['std_msgs/msg/MultiArrayLayout'](dim=dims, data_offset=0),
                          data=np.asarray(values, dtype=np.float64))


def _cdr(msg: object, msgtype: str) -> bytes:
    return bytes(TYPESTORE.serialize_cdr(msg, msgtype))


def write_sample_bag(path: Path, n: int = 30, seed: int = 7) -> list[tuple[str, int, bytes]]:
    """A bag with Twist, JointState and two Float64MultiArray topics; returns what was written."""
    rng = np.random.default_rng(seed)
    written = []
    with BagWriter(path, custom_data={'wip_control.test': 'yes'}) as bag:
        bag.add_metadata('wip_control', {'wip_control.test': 'yes'})
        channels = {
            '/wip/cmd_vel': bag.add_topic('/wip/cmd_vel', TWIST, offered_qos=[PUBLISHER_QOS]),
            '/wip/joint_states': bag.add_topic('/wip/joint_states', JOINT_STATE),
            '/wip/wheel_torque_cmd': bag.add_topic('/wip/wheel_torque_cmd', FLOAT_ARRAY),
            '/wip/other_array': bag.add_topic('/wip/other_array', FLOAT_ARRAY),
        }
        for k in range(n):
            t_ns = 1_000_000_000 + k * 10_000_000
            for topic, data in (
                    ('/wip/cmd_vel', _cdr(_twist(rng), TWIST)),
                    ('/wip/joint_states', _cdr(_joint_state(rng, k), JOINT_STATE)),
                    ('/wip/wheel_torque_cmd', _cdr(_torque([k * 0.01, *rng.normal(size=2)]),
                                                   FLOAT_ARRAY))):
                bag.write(channels[topic], data, t_ns, publish_time_ns=t_ns - 1000, sequence=k)
                written.append((topic, t_ns, data))
            if k % 10 == 9:
                bag.flush()
    return written


# -- schemas and type hashes ------------------------------------------------------------------
def _msg_file(type_name: str) -> str:
    parsed = msgdefs.parse_type_name(type_name)
    path = msgdefs.package_share_directory(parsed.package) / 'msg' / f'{parsed.name}.msg'
    return path.read_text()


def test_schema_text_is_msg_file_then_dependencies_after_80_equals():
    expected = (_msg_file(TWIST) + '\n' + '=' * 80 + '\nMSG: geometry_msgs/Vector3\n'
                + _msg_file('geometry_msgs/msg/Vector3'))
    assert msgdefs.message_definition(TWIST) == expected


def test_schema_dependencies_are_sorted_depth_first_and_each_once():
    text = msgdefs.message_definition('nav_msgs/msg/Odometry')
    names = [line[5:] for line in text.splitlines() if line.startswith('MSG: ')]
    # Odometry names Header, PoseWithCovariance, TwistWithCovariance: sorted, then each one's
    # own dependencies right after it; Header/Time appear once although reachable twice.
    assert names == ['geometry_msgs/PoseWithCovariance', 'geometry_msgs/Pose',
                     'geometry_msgs/Point', 'geometry_msgs/Quaternion',
                     'geometry_msgs/TwistWithCovariance', 'geometry_msgs/Twist',
                     'geometry_msgs/Vector3', 'std_msgs/Header', 'builtin_interfaces/Time']
    assert text.startswith(_msg_file('nav_msgs/msg/Odometry'))


@pytest.mark.parametrize('type_name', sorted(set(layouts.TOPIC_TYPES.values())))
def test_schemas_of_every_stack_type_parse_in_rosbags_and_hashes_match(type_name):
    from rosbags.typesys import get_types_from_msg
    types = get_types_from_msg(msgdefs.message_definition(type_name), type_name)
    assert type_name in types
    # The RIHS01 hash read from share/<pkg>/msg/<T>.json equals rosbags' own computation.
    assert msgdefs.type_description_hash(type_name) == TYPESTORE.hash_rihs01(type_name)


@pytest.mark.parametrize('bad', ['Twist', 'geometry_msgs/msg/', '1pkg/msg/T', 'a/b/c/d'])
def test_bad_type_names_are_rejected(bad):
    with pytest.raises(BagError, match='invalid ROS type name'):
        msgdefs.parse_type_name(bad)


def test_unknown_package_is_a_clear_error():
    with pytest.raises(BagError, match='no_such_pkg'):
        msgdefs.message_definition('no_such_pkg/msg/Thing')


# -- QoS serialization ----------------------------------------------------------------------
def test_qos_profiles_dump_like_yaml_cpp_and_round_trip():
    profiles = [PUBLISHER_QOS, QosProfile(reliability='best_effort', durability='transient_local',
                                          deadline=QosTime(0, 5_000_000), depth=7)]
    text = dump_qos_profiles(profiles)
    assert text.splitlines()[:6] == [
        '- history: unknown', '  depth: 0', '  reliability: reliable', '  durability: volatile',
        '  deadline:', '    sec: 9223372036']
    assert text.count('\n- ') == 1 and not text.endswith('\n')
    assert parse_qos_profiles(text) == profiles
    assert dump_qos_profiles([]) == '[]' and parse_qos_profiles('[]') == []


def test_qos_of_metadata_version_8_integer_codes_parse():
    v8 = ('- history: 3\n  depth: 0\n  reliability: 1\n  durability: 2\n'
          '  deadline: {sec: 2147483647, nsec: 4294967295}\n  lifespan: {sec: 0, nsec: 0}\n'
          '  liveliness: 1\n  liveliness_lease_duration: {sec: 0, nsec: 0}\n'
          '  avoid_ros_namespace_conventions: false\n')
    (profile,) = parse_qos_profiles(v8)
    assert (profile.history, profile.reliability, profile.durability, profile.liveliness) == (
        'unknown', 'reliable', 'volatile', 'automatic')
    assert profile.deadline == INFINITE  # Fast DDS Foxy "infinite" normalised


def test_invalid_qos_is_rejected_with_the_offending_profile():
    with pytest.raises(BagError, match='bad offered QoS profile'):
        parse_qos_profiles([{'history': 'keep_last', 'depth': 1, 'reliability': 'sometimes'}])
    with pytest.raises(ValueError, match='QosProfile.reliability'):
        QosProfile(reliability='sometimes')


# -- writer -> independent readers ----------------------------------------------------------
def test_written_bag_opens_in_rosbags_with_every_topic_type_count_and_value(tmp_path):
    bag = tmp_path / 'sample'
    written = write_sample_bag(bag)
    with AnyReader([bag], default_typestore=TYPESTORE) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        types = {c.topic: c.msgtype for c in reader.connections}
        got = [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]
        decoded = {c.topic: [] for c in reader.connections}
        for c, _t, raw in reader.messages():
            decoded[c.topic].append(reader.deserialize(raw, c.msgtype))
    assert counts == {'/wip/cmd_vel': 30, '/wip/joint_states': 30, '/wip/wheel_torque_cmd': 30,
                      '/wip/other_array': 0}
    assert types == {'/wip/cmd_vel': TWIST, '/wip/joint_states': JOINT_STATE,
                     '/wip/wheel_torque_cmd': FLOAT_ARRAY, '/wip/other_array': FLOAT_ARRAY}
    assert got == written  # same bytes, same order, same log times
    rng = np.random.default_rng(7)
    for k in range(30):  # regenerate the values with the same seed and compare field by field
        twist, joints, torque = _twist(rng), _joint_state(rng, k), _torque(
            [k * 0.01, *rng.normal(size=2)])
        assert decoded['/wip/cmd_vel'][k].linear.x == twist.linear.x
        assert decoded['/wip/cmd_vel'][k].angular.z == twist.angular.z
        assert decoded['/wip/joint_states'][k].name == ['left_wheel_joint', 'right_wheel_joint',
                                                        'tilt_joint']
        np.testing.assert_array_equal(decoded['/wip/joint_states'][k].position, joints.position)
        np.testing.assert_array_equal(decoded['/wip/joint_states'][k].effort, joints.effort)
        assert decoded['/wip/joint_states'][k].header.stamp.sec == k
        np.testing.assert_array_equal(decoded['/wip/wheel_torque_cmd'][k].data, torque.data)
        assert [d.label for d in decoded['/wip/wheel_torque_cmd'][k].layout.dim] == list(
            layouts.WHEEL_TORQUE_LAYOUT.labels)


def test_metadata_yaml_has_the_version_9_fields_rosbag2_writes(tmp_path):
    bag = tmp_path / 'sample'
    write_sample_bag(bag, n=12)
    document = yaml.safe_load((bag / 'metadata.yaml').read_text())
    assert list(document) == ['rosbag2_bagfile_information']
    info = document['rosbag2_bagfile_information']
    # The keys of rosbag2_storage's YAML encoder for BagMetadata (Jazzy).
    assert set(info) == {'version', 'storage_identifier', 'duration', 'starting_time',
                         'message_count', 'topics_with_message_count', 'compression_format',
                         'compression_mode', 'relative_file_paths', 'files', 'custom_data',
                         'ros_distro'}
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    assert info['ros_distro'] == 'jazzy'
    assert info['relative_file_paths'] == ['sample_0.mcap']
    assert (bag / 'sample_0.mcap').is_file()
    assert info['message_count'] == 36
    assert info['starting_time'] == {'nanoseconds_since_epoch': 1_000_000_000}
    assert info['duration'] == {'nanoseconds': 110_000_000}
    assert info['files'] == [{'path': 'sample_0.mcap',
                              'starting_time': {'nanoseconds_since_epoch': 1_000_000_000},
                              'duration': {'nanoseconds': 110_000_000}, 'message_count': 36}]
    assert info['compression_format'] == '' and info['compression_mode'] == ''
    assert info['custom_data'] == {'wip_control.test': 'yes'}
    topics = {t['topic_metadata']['name']: t for t in info['topics_with_message_count']}
    twist = topics['/wip/cmd_vel']
    assert set(twist['topic_metadata']) == {'name', 'type', 'serialization_format',
                                            'offered_qos_profiles', 'type_description_hash'}
    assert twist['topic_metadata']['serialization_format'] == 'cdr'
    # Version 9: a YAML list of mappings with policy names (not a string as in version <= 8).
    assert twist['topic_metadata']['offered_qos_profiles'] == [PUBLISHER_QOS.to_dict()]
    assert topics['/wip/joint_states']['topic_metadata']['offered_qos_profiles'] == []
    assert twist['topic_metadata']['type_description_hash'] == TYPESTORE.hash_rihs01(TWIST)
    # rosbags' rosbag2 reader accepts it and sees the same times and counts.
    with Rosbag2Reader(bag) as reader:
        assert reader.message_count == 36
        assert reader.start_time == 1_000_000_000
        assert reader.ros_distro == 'jazzy'
        qos = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}
        assert qos['/wip/cmd_vel'][0].history.name == 'UNKNOWN'


def test_mcap_records_follow_the_ros2_profile(tmp_path):
    bag = tmp_path / 'sample'
    write_sample_bag(bag, n=5)
    with open(bag / 'sample_0.mcap', 'rb') as f:
        reader = make_reader(f)
        header = reader.get_header()
        summary = reader.get_summary()
        records = {m.name: m.metadata for m in reader.iter_metadata()}
    assert header.profile == 'ros2' and header.library.startswith('wip_control-bag/')
    assert sorted(s.name for s in summary.schemas.values()) == sorted(
        [TWIST, JOINT_STATE, FLOAT_ARRAY])  # one schema per type, shared by two channels
    for schema in summary.schemas.values():
        assert schema.encoding == 'ros2msg'
        assert schema.data.decode() == msgdefs.message_definition(schema.name)
    for channel in summary.channels.values():
        schema = summary.schemas[channel.schema_id]
        assert channel.message_encoding == 'cdr'
        assert set(channel.metadata) == {'offered_qos_profiles', 'topic_type_hash'}
        assert channel.metadata['topic_type_hash'] == TYPESTORE.hash_rihs01(schema.name)
        parse_qos_profiles(channel.metadata['offered_qos_profiles'])
    assert summary.statistics.message_count == 15
    assert summary.statistics.chunk_count >= 1
    # rosbag2's own record of the bag metadata, and ours written at open.
    stored = BagMetadata.from_dict({'rosbag2_bagfile_information': yaml.safe_load(
        records['rosbag2']['serialized_metadata'])})
    assert stored == BagMetadata.load(bag / 'metadata.yaml')
    assert records['wip_control'] == {'wip_control.test': 'yes'}


def test_reader_decodes_and_extracts_labelled_float_arrays(tmp_path):
    bag = tmp_path / 'sample'
    written = write_sample_bag(bag, n=20)
    with BagReader(bag) as reader:
        assert reader.message_count == 60
        assert reader.topics['/wip/joint_states'].type == JOINT_STATE
        raw = [(m.topic, m.log_time_ns, m.data) for m in reader.messages()]
        assert raw == written
        only = list(reader.messages(['/wip/cmd_vel'], start_ns=1_050_000_000))
        assert [m.log_time_ns for m in only] == [1_000_000_000 + k * 10_000_000
                                                 for k in range(5, 20)]
        joints = [d.message for d in reader.decoded(['/wip/joint_states'])]
        assert list(joints[3].name) == list(layouts.JOINT_NAMES)
        fields = float_array_fields(reader, '/wip/wheel_torque_cmd', log_time_key='log_time')
        assert list(fields) == [*layouts.WHEEL_TORQUE_LAYOUT.labels, 'log_time']
        np.testing.assert_allclose(fields['stamp [s]'], np.arange(20) * 0.01)
        np.testing.assert_allclose(fields['log_time'], 1.0 + np.arange(20) * 0.01)
        torques = [decode_float64_multiarray(d) for t, _, d in written
                   if t == '/wip/wheel_torque_cmd']
        np.testing.assert_array_equal(fields['tau_left [N*m]'], [x.data[1] for x in torques])
        assert float_array_fields(reader, '/wip/other_array') == {}
        with pytest.raises(BagError, match='not std_msgs/msg/Float64MultiArray'):
            float_array_fields(reader, '/wip/cmd_vel')
        with pytest.raises(BagError, match='no topic'):
            list(reader.messages(['/nope']))


def test_float_array_fields_reject_inconsistent_labels(tmp_path):
    with BagWriter(tmp_path / 'bad') as bag:
        cid = bag.add_topic('/wip/x', FLOAT_ARRAY)
        bag.write(cid, _cdr(_torque([0.0, 1.0, 2.0]), FLOAT_ARRAY), 1)
        t = TYPESTORE.types
        other = t[FLOAT_ARRAY](layout=t['std_msgs/msg/MultiArrayLayout'](
            dim=[t['std_msgs/msg/MultiArrayDimension'](label=x, size=1, stride=1)
                 for x in ('stamp [s]', 'a [1]', 'b [1]')], data_offset=0),
            data=np.zeros(3))
        bag.write(cid, _cdr(other, FLOAT_ARRAY), 2)
    with BagReader(tmp_path / 'bad') as reader, pytest.raises(BagError, match='message 1 has '):
        float_array_fields(reader, '/wip/x')


def test_decode_float64_multiarray_matches_rosbags_for_empty_and_big_endian():
    empty = _cdr(_torque([]), FLOAT_ARRAY)
    assert decode_float64_multiarray(empty).data.size == 0
    msg = _torque([1.5, -2.0, 3.25])
    big = bytes(TYPESTORE.serialize_cdr(msg, FLOAT_ARRAY, little_endian=False))
    decoded = decode_float64_multiarray(big)
    assert decoded.labels == layouts.WHEEL_TORQUE_LAYOUT.labels
    np.testing.assert_array_equal(decoded.data, [1.5, -2.0, 3.25])
    with pytest.raises(BagError, match='truncated|do not fit'):
        decode_float64_multiarray(_cdr(msg, FLOAT_ARRAY)[:-9])


def test_writer_refuses_existing_output_and_bad_input(tmp_path):
    (tmp_path / 'exists').mkdir()
    (tmp_path / 'exists' / 'f').write_text('x')
    with pytest.raises(BagError, match='already exists'):
        BagWriter(tmp_path / 'exists')
    with BagWriter(tmp_path / 'ok') as bag:
        with pytest.raises(BagError, match='absolute'):
            bag.add_topic('relative', TWIST)
        cid = bag.add_topic('/a', TWIST)
        with pytest.raises(BagError, match='already added'):
            bag.add_topic('/a', TWIST)
        with pytest.raises(BagError, match='unknown channel'):
            bag.write(cid + 10, b'', 0)
        with pytest.raises(BagError, match='negative'):
            bag.write(cid, b'', -1)
        with pytest.raises(BagError, match='must be str'):
            bag.add_metadata('m', {'k': 1})  # type: ignore[dict-item]
    with pytest.raises(BagError, match='closed'):
        bag.write(cid, b'', 0)


def test_empty_bag_is_valid_for_rosbags(tmp_path):
    with BagWriter(tmp_path / 'empty') as bag:
        bag.add_topic('/a', TWIST)
    with Rosbag2Reader(tmp_path / 'empty') as reader:
        assert reader.message_count == 0
        assert [c.topic for c in reader.connections] == ['/a']


def test_reader_errors_name_the_problem(tmp_path):
    with pytest.raises(BagError, match='no such bag'):
        BagReader(tmp_path / 'missing')
    (tmp_path / 'junk').mkdir()
    (tmp_path / 'junk' / 'junk_0.mcap').write_bytes(b'not an mcap file at all')
    with pytest.raises(BagError, match='not an MCAP file'):
        BagReader(tmp_path / 'junk')
    (tmp_path / 'junk' / 'metadata.yaml').write_text('rosbag2_bagfile_information: {version: 9}')
    with pytest.raises(BagError, match='missing key'):
        BagReader(tmp_path / 'junk')


def test_cli_info_lists_topics_like_ros2_bag_info(tmp_path):
    bag = tmp_path / 'sample'
    write_sample_bag(bag, n=4)
    out = subprocess.run([sys.executable, '-m', 'wip_control.tools.bag_cli', 'info', str(bag)],
                         capture_output=True, text=True, timeout=60, check=True).stdout
    assert 'Storage id:        mcap' in out
    assert 'Messages:          12' in out
    assert 'Duration:          0.030000000s' in out
    (line,) = [x for x in out.splitlines() if 'Topic: /wip/joint_states ' in x]
    assert line.endswith('| Type: sensor_msgs/msg/JointState | Count: 4 | Serialization Format: '
                         'cdr')
    missing = subprocess.run([sys.executable, '-m', 'wip_control.tools.bag_cli', 'info',
                              str(tmp_path / 'nope')], capture_output=True, text=True, timeout=60,
                             check=False)
    assert missing.returncode == 1 and 'no such bag' in missing.stderr
