"""Typed configuration: the shipped files, strict errors, overrides and the ROS params form."""

from pathlib import Path

import pytest
import yaml

from wip_control.core.config import (
    ConfigError,
    flatten,
    flatten_mapping,
    load_config,
    NODE_CONFIGS,
    packaged_config,
    parameter_specs,
    read_sections,
    scenario_names,
    write_params_file,
)

ROOT = Path(__file__).resolve().parents[2]
CONFIGS = sorted((ROOT / 'config').glob('*.yaml'))


def test_defaults_are_the_paper_values():
    cfg = load_config()
    assert cfg.plant.vehicle.M == 15.0 and cfg.plant.vehicle.R == 0.5
    assert cfg.reference_model.lqr.q == (5.0, 10.0)
    assert cfg.adaptive_controller.adaptive.K == (40.0, 50.0)
    assert cfg.trajectory_generator.agict.neurons == 65


@pytest.mark.parametrize('path', CONFIGS, ids=lambda p: p.name)
def test_shipped_config_loads_with_every_scenario(path):
    load_config(path)
    for name in scenario_names(path):
        load_config(path, name)


@pytest.mark.parametrize('path', CONFIGS, ids=lambda p: p.name)
def test_shipped_config_values_have_the_ros_types_nodes_declare(path):
    # ROS types a parameter from its YAML literal: '15' is an integer and a node declaring a
    # double would reject it. Every value in the shipped files must have the schema's type.
    cfg = load_config(path)
    nodes, _ = read_sections(path)
    for node, flat in nodes.items():
        kinds = {s.name: s.kind for s in parameter_specs(cfg.node(node))}
        for name, value in flat.items():
            assert name in kinds, f'{path.name}: {node}.{name} is not a parameter'
            kind = kinds[name]
            ok = {'float': isinstance(value, float), 'int': type(value) is int,
                  'bool': isinstance(value, bool), 'str': isinstance(value, str),
                  'float_list': isinstance(value, list)
                  and all(isinstance(v, float) for v in value)}[kind]
            assert ok, f'{path.name}: {node}.{name} = {value!r} is not a {kind}'


def test_paper_config_equals_the_paper_values_where_printed():
    cfg = load_config(packaged_config('paper.yaml'))
    v = cfg.plant.vehicle
    assert (v.M, v.m, v.I_w, v.I_M, v.L, v.d, v.R) == (15.0, 2.0, 1.0, 20.0, 1.0, 1.0, 0.5)
    assert cfg.plant.initial.yaw == -3.0 and cfg.plant.initial.v == 0.084
    assert cfg.plant.sim.duration == 5.0 and cfg.reference_model.lqr.tf == 3.0
    assert cfg.adaptive_controller.adaptive.theta0 == (0.27, 0.28, 0.16, 0.25)
    assert cfg.trajectory_generator.agict.sigma == 0.05
    assert cfg.command.profile.omega == (-0.05,)
    # The baseline's disturbance model is the plant's (the printed tau2 uses d2, d3).
    assert cfg.baseline_controller.baseline.disturbance == cfg.plant.disturbance
    assert cfg.baseline_controller.baseline.model == v


@pytest.mark.parametrize('override, match', [
    (['plant.vehicle.M=-1.0'], r'plant\.vehicle.*vehicle\.M must be finite and > 0'),
    (['adaptive_controller.adaptive.K=[1.0, 2.0, 3.0]'], r'adaptive\.K must be a list of 2'),
    (['plant.vehicle.mass=1.0'], r"unknown parameter 'plant\.vehicle\.mass'"),
    (['plant.sim.substeps=1.5'], r'plant\.sim\.substeps: expected an integer'),
    (['reference_model.lqr=3'], r'reference_model\.lqr is a group'),
    (['nosuchnode.x=1'], "unknown node 'nosuchnode'"),
    (['plant.vehicle.M'], 'must look like node.param=value'),
])
def test_bad_configuration_fails_with_a_clear_error_naming_the_field(override, match):
    with pytest.raises(ConfigError, match=match):
        load_config(overrides=override)


def test_unknown_section_and_unknown_scenario(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('plantt:\n  ros__parameters:\n    vehicle: {M: 1.0}\n')
    with pytest.raises(ConfigError, match="unknown node section 'plantt'"):
        load_config(bad)
    with pytest.raises(ConfigError, match="unknown scenario 'nope'"):
        load_config(packaged_config('paper.yaml'), 'nope')
    with pytest.raises(ConfigError, match='not found'):
        load_config(tmp_path / 'missing.yaml')


def test_resolved_params_file_round_trips(tmp_path):
    cfg = load_config(packaged_config('paper.yaml'), 'paper_yaw_3deg',
                      ['plant.sim.duration=2.0'])
    path = write_params_file(cfg, tmp_path / 'params.yaml')
    doc = yaml.safe_load(path.read_text())
    assert set(doc) == set(NODE_CONFIGS)
    assert doc['plant']['ros__parameters']['use_sim_time'] is False
    assert doc['command']['ros__parameters']['use_sim_time'] is True
    again = load_config(path)
    for node in NODE_CONFIGS:
        assert flatten(again.node(node)) == flatten(cfg.node(node))


def test_flatten_mapping_gives_ros_dotted_names():
    assert flatten_mapping({'a': {'b': 1, 'c': {'d': [1.0]}}}) == {'a.b': 1, 'a.c.d': [1.0]}


def test_a_key_given_twice_is_an_error_naming_file_key_and_lines(tmp_path):
    path = tmp_path / 'dup.yaml'
    path.write_text('/**/plant:\n  ros__parameters:\n    vehicle:\n      M: 15.0\n'
                    '      M: 150.0\n')
    with pytest.raises(ConfigError, match=r"dup.yaml: line 5: key 'M' given twice .*line 4"):
        load_config(path)


@pytest.mark.parametrize('content', [bytes(range(256)) * 4, b'\x00\x01\x02plant: 1\n',
                                     b'plant: [unclosed\n'])
def test_undecodable_or_invalid_files_are_config_errors_naming_the_file(tmp_path, content):
    path = tmp_path / 'garbage.yaml'
    path.write_bytes(content)
    with pytest.raises(ConfigError, match='garbage.yaml'):
        load_config(path)


def test_the_realtime_overlay_applies_with_realtime_pacing_only_and_overrides_win():
    from wip_control.core.config import REALTIME_OVERLAY
    path = ROOT / 'config' / 'default.yaml'
    lockstep = load_config(path, 'sequence_60s')
    assert lockstep.overlays == ('sequence_60s',)
    assert lockstep.plant.sim.control_period == 0.001
    realtime = load_config(path, 'sequence_60s', ['plant.sim.pacing=realtime'])
    assert realtime.overlays == ('sequence_60s', REALTIME_OVERLAY)
    assert realtime.plant.sim.control_period == 0.002
    assert realtime.adaptive_controller.adaptive.boundary_width == 0.016
    assert realtime.command.profile == lockstep.command.profile  # the scenario still applies
    chosen = load_config(path, None, ['plant.sim.pacing=realtime',
                                      'plant.sim.control_period=0.001'])
    assert chosen.plant.sim.control_period == 0.001  # an explicit override wins
