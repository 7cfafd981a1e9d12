"""Pure helpers of wip_control.ros.params: descriptors (ranges and units from the field
declarations), writability, ROS -> Python values. No ROS graph; imports rclpy message types."""

from __future__ import annotations

import array
import math

import pytest

from wip_control.bag.recording import RecorderConfig
from wip_control.core.config import AdaptiveConfig, BaselineConfig, parameter_specs, PlantConfig
from wip_control.ros.params import descriptor, extra_spec, is_writable, to_python


def _spec(config, name):
    return next(s for s in parameter_specs(config) if s.name == name)


def test_descriptor_float_range_comes_from_the_declaration():
    d = descriptor(_spec(PlantConfig(), 'vehicle.M'), read_only=True)
    (rng,) = d.floating_point_range
    assert (rng.from_value, rng.to_value, rng.step) == (0.0, math.inf, 0.0)
    assert d.read_only and 'unit kg' in d.additional_constraints
    assert 'finite and > 0' in d.additional_constraints  # the open bound, stated exactly
    (rng,) = descriptor(_spec(PlantConfig(), 'sim.control_period'), True).floating_point_range
    assert (rng.from_value, rng.to_value) == (1e-5, 0.1)
    (rng,) = descriptor(_spec(PlantConfig(), 'initial.tilt'), True).floating_point_range
    assert (rng.from_value, rng.to_value) == (-math.pi / 2, math.pi / 2)


def test_descriptor_integer_range_and_one_sided_bounds():
    (rng,) = descriptor(_spec(PlantConfig(), 'sim.substeps'), True).integer_range
    assert (rng.from_value, rng.to_value, rng.step) == (1, 1000, 1)
    (rng,) = descriptor(_spec(RecorderConfig(), 'queue_depth'), True).integer_range
    assert (rng.from_value, rng.to_value) == (100, 1_000_000)
    (rng,) = descriptor(_spec(RecorderConfig(), 'flush_period'), True).floating_point_range
    assert (rng.from_value, rng.to_value) == (0.001, 0.1)
    # Lower bound only on the open side of the baseline's model error: -1 < e.
    (rng,) = descriptor(_spec(BaselineConfig(), 'baseline.model_error'),
                        True).floating_point_range
    assert (rng.from_value, rng.to_value) == (-1.0, math.inf)


def test_descriptor_has_no_range_for_an_unbounded_quantity_or_a_list():
    d = descriptor(_spec(PlantConfig(), 'initial.yaw'), True)
    assert not d.floating_point_range and not d.integer_range
    assert d.additional_constraints == 'unit rad; finite'
    d = descriptor(_spec(AdaptiveConfig(), 'adaptive.K'), read_only=False)
    assert not d.floating_point_range
    assert 'list of 2 numbers, each finite and > 0' in d.additional_constraints
    assert 'validated by the config dataclass when set' in d.additional_constraints
    assert not d.read_only


def test_descriptor_states_choices_and_what_infinity_means():
    d = descriptor(_spec(AdaptiveConfig(), 'safety.torque_limit'), True)
    (rng,) = d.floating_point_range
    assert rng.to_value == math.inf and '(inf: none)' in d.additional_constraints
    d = descriptor(_spec(PlantConfig(), 'vehicle.inertia_convention'), True)
    assert 'one of printed, physical' in d.additional_constraints


def test_descriptor_of_a_node_level_parameter_has_no_range():
    d = descriptor(extra_spec('autostart', True, 'start at once'), True)
    assert d.description == 'start at once' and not d.floating_point_range
    assert d.additional_constraints == ''


@pytest.mark.parametrize('name, writable, expected', [
    ('adaptive.K', ['adaptive.'], True),
    ('adaptive.K', ['adaptive.K'], True),
    ('adaptive.Kx', ['adaptive.K'], False),     # a name is not a prefix without the dot
    ('adaptive', ['adaptive.'], False),
    ('geometry.R', ['adaptive.', 'safety.torque_limit'], False),
    ('safety.torque_limit', ['adaptive.', 'safety.torque_limit'], True),
    ('x', [], False),
])
def test_is_writable(name, writable, expected):
    assert is_writable(name, writable) is expected


def test_to_python_turns_ros_sequences_into_lists():
    assert to_python(array.array('d', [1.0, 2.0])) == [1.0, 2.0]
    assert to_python((1, 2)) == [1, 2]
    assert to_python(['a']) == ['a'] and to_python(1.5) == 1.5 and to_python('s') == 's'


def test_section_matching_follows_rcl_wildcards():
    from wip_control.ros.params import section_matches
    for section in ('/**', '/**/plant', '/wip/plant', '/*/plant', '/wip/*'):
        assert section_matches(section, '/wip/plant'), section
    for section in ('plant', '/plant', '/**/command', '/other/plant', '/*'):
        assert not section_matches(section, '/wip/plant'), section
    assert section_matches('plant', '/plant') and section_matches('/**/plant', '/plant')


def test_keys_of_wildcard_and_own_sections_are_told_apart(tmp_path):
    from wip_control.ros.params import keys_by_section_kind
    path = tmp_path / 'p.yaml'
    path.write_text('/**:\n  ros__parameters:\n    robot_description: x\n    use_sim_time: true\n'
                    '/**/plant:\n  ros__parameters:\n    vehicle: {MM: 3.0}\n'
                    '/**/command:\n  ros__parameters:\n    publish_period: 0.1\n')
    wildcard, specific = keys_by_section_kind([str(path)], '/wip/plant')
    assert wildcard == {'robot_description', 'use_sim_time'}
    assert specific == {'vehicle.MM'}


def test_same_length_groups_come_from_the_config_dataclass():
    from wip_control.core.config import CommandConfig
    from wip_control.ros.params import same_length_groups
    assert same_length_groups(CommandConfig()) == [
        ('profile.times', 'profile.v', 'profile.omega')]
