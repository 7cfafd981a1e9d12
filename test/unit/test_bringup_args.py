"""Issue 11: bringup's defaults and flags (no processes): realtime uses the working config,
``--duration 0`` is open-ended, ``--no-command`` leaves the scripted profile out."""

from __future__ import annotations

import pytest

from wip_control.core.config import ConfigError
from wip_control.tools import graph
from wip_control.tools.bringup import open_ended, parse_args, resolve_config


def test_realtime_defaults_to_the_working_config_lockstep_to_the_paper():
    path, cfg = resolve_config(parse_args(['--mode', 'realtime']))
    assert path.name == 'default.yaml' and cfg.plant.sim.pacing == 'realtime'
    assert cfg.trajectory_generator.shaping.enabled  # the stabilised design
    path, cfg = resolve_config(parse_args([]))
    assert path.name == 'paper.yaml'
    path, _ = resolve_config(parse_args(['--mode', 'lockstep']))
    assert path.name == 'paper.yaml'


def test_duration_zero_is_open_ended_and_keeps_the_configured_length():
    args = parse_args(['--duration', '0'])
    assert open_ended(args)
    _, cfg = resolve_config(args)
    assert cfg.plant.sim.duration > 0  # not used by an open-ended plant, but still valid
    assert not open_ended(parse_args(['--duration', '2.5']))
    with pytest.raises(ConfigError):
        resolve_config(parse_args(['--duration', '-1']))
    assert graph.plant_extra(False, open_ended=True)['plant']['open_ended'] is True


def test_no_command_leaves_the_profile_out_and_the_generator_starts_without_one():
    assert not parse_args([]).no_command and parse_args(['--no-command']).no_command
    names = [n.name for n in graph.nodes_for('adaptive', command=False)]
    assert 'command' not in names and 'trajectory_generator' in names
    assert graph.command_extra(False) == {'trajectory_generator': {'require_command': False}}
    assert graph.command_extra(True) == {}
