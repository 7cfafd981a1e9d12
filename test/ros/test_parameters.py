"""Parameters from a params file: wrong types, out-of-range values and unknown keys stop a node
at start with a message naming the parameter; run-time changes go through the config
validation; physical constants are read-only."""

from __future__ import annotations

import sys

from conftest import load_json, PAPER, probe_cmd, wait_exit
import pytest
import yaml

from wip_control.core.config import load_config
from wip_control.tools import graph
from wip_control.tools.processes import wait_for


def params_with(tmp_path, node: str, **changes):
    doc = graph.params_file_document(load_config(PAPER))
    section = doc[f'/**/{node}']['ros__parameters']
    for dotted, value in changes.items():
        keys = dotted.split('__')
        target = section
        for key in keys[:-1]:
            target = target.setdefault(key, {})
        target[keys[-1]] = value
    path = tmp_path / 'bad.yaml'
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


@pytest.mark.timeout(60)
@pytest.mark.parametrize('node, changes, expected', [
    ('plant', {'vehicle__M': 15}, ["'vehicle.M' has the wrong type", 'a double']),
    ('adaptive_controller', {'safety__tilt_limit': 2.0}, ["'safety.tilt_limit'", 'range']),
    ('adaptive_controller', {'adaptive__KK': [1.0, 2.0]}, ['adaptive.KK', 'not parameters']),
    ('adaptive_controller', {'adaptive__K': [40.0]}, ['adaptive.K', '2']),
    ('trajectory_generator', {'cmd_timeout': -1.0}, ["'cmd_timeout'"]),
])
def test_a_bad_params_file_stops_the_node_naming_the_parameter(processes, tmp_path, node,
                                                              changes, expected):
    path = params_with(tmp_path, node, **changes)
    managed = processes.start(node, graph.command(node, graph.ros_arguments(node, str(path))))
    code = wait_exit(managed.proc, 40, f'{node} to refuse the parameters')
    assert code == 2
    err = managed.errors()
    for text in expected:
        assert text in err, err[-2000:]


@pytest.mark.timeout(90)
def test_runtime_gain_changes_are_validated_and_constants_are_read_only(processes, tmp_path):
    params = graph.write_params(load_config(PAPER), tmp_path / 'params.yaml')
    processes.start('ctrl', graph.command('adaptive_controller', graph.ros_arguments(
        'adaptive_controller', str(params))))
    out = tmp_path / 'set.json'
    setter = processes.start('setter', probe_cmd(
        'setparam', str(out), '--node', 'adaptive_controller',
        '--set', 'adaptive.K=[-1.0, 50.0]',        # invalid: K must be > 0
        '--set', 'adaptive.K=[30.0, 45.0]',        # valid gain change
        '--set', 'geometry.R=0.6',                 # read-only
        '--set', 'safety.torque_limit=25.0'))      # valid
    assert wait_exit(setter.proc, 60, 'the parameter setter') == 0, setter.errors()
    doc = load_json(out)
    bad, good, ro, limit = doc['results']
    assert not bad['successful'] and 'adaptive.K' in bad['reason']
    assert good['successful'], good
    assert not ro['successful'] and 'read-only' in ro['reason'].lower()
    assert limit['successful'], limit
    assert doc['values']['adaptive.K'] == [30.0, 45.0]
    assert doc['values']['geometry.R'] == 0.5
    assert 'parameters changed: adaptive.K' in processes.processes['ctrl'].errors()


@pytest.mark.timeout(120)
def test_a_whole_command_profile_set_one_list_at_a_time_is_applied_once_complete(processes,
                                                                               tmp_path):
    """``ros2 param load`` (and the SetParameters service) set parameters one at a time: a
    longer profile arrives as times, then v, then omega. Each is accepted; the profile is
    applied once the three lengths agree; a bad value is still refused at once."""
    params = graph.write_params(load_config(PAPER), tmp_path / 'params.yaml')
    node = processes.start('command', graph.command('command', graph.ros_arguments(
        'command', str(params))))
    out = tmp_path / 'set.json'
    setter = processes.start('setter', probe_cmd(
        'setparam', str(out), '--node', 'command',
        '--set', 'profile.times=[0.0, 1.0, 2.0]',
        '--set', 'profile.v=[0.0, 0.2, 0.0]',
        '--set', 'profile.omega=[0.0, 0.0, 0.1]',
        '--set', 'profile.v=[0.0, .nan, 0.0]'))   # refused: not finite
    assert wait_exit(setter.proc, 60, 'the parameter setter') == 0, setter.errors()
    doc = load_json(out)
    times, v, omega, bad = doc['results']
    assert times['successful'] and v['successful'] and omega['successful'], doc['results']
    assert not bad['successful'] and 'profile.v' in bad['reason'], bad
    assert doc['values']['profile.v'] == [0.0, 0.2, 0.0]
    err = node.errors()
    assert 'profile.times accepted; not applied until these have the same length' in err, err
    assert ('parameters changed: profile.omega = [0.0, 0.0, 0.1], profile.times = '
            '[0.0, 1.0, 2.0], profile.v = [0.0, 0.2, 0.0]') in err, err[-3000:]


TRIGGER = """
import sys, rclpy
from std_srvs.srv import Trigger
rclpy.init()
node = rclpy.create_node('starter')
client = node.create_client(Trigger, sys.argv[1])
assert client.wait_for_service(timeout_sec=60)
future = client.call_async(Trigger.Request())
rclpy.spin_until_future_complete(node, future, timeout_sec=60)
print('started' if future.result().success else future.result().message, flush=True)
"""


@pytest.mark.timeout(150)
def test_a_plant_waiting_for_start_or_for_torques_says_what_to_do(processes, tmp_path):
    """A run's params.yaml reused by hand (autostart: false): the plant names the service that
    starts it; started alone in lockstep, its miss warnings say which node is missing."""
    params = graph.write_params(load_config(PAPER), tmp_path / 'params.yaml',
                                graph.plant_extra(False))
    plant = processes.start('plant', graph.command('plant', graph.ros_arguments(
        'plant', str(params))))
    hint = 'start it with: ros2 service call /wip/plant/start std_srvs/srv/Trigger'
    wait_for(lambda: hint in plant.errors(), 60, 'the start hint')
    starter = processes.start('starter', [sys.executable, '-c', TRIGGER, '/wip/plant/start'])
    assert wait_exit(starter.proc, 90, 'the start call') == 0, starter.errors()
    assert 'started' in starter.output()
    wait_for(lambda: 'lockstep miss' in plant.errors(), 60, 'a lockstep miss')
    line = next(t for t in plant.errors().splitlines() if 'lockstep miss' in t)
    assert 'no node publishes /wip/wheel_torque_cmd (start a controller' in line, line


@pytest.mark.timeout(90)
def test_wildcard_block_keys_of_other_nodes_are_ignored_own_section_typos_are_not(processes,
                                                                                 tmp_path):
    doc = graph.params_file_document(load_config(PAPER))
    doc = {'/**': {'ros__parameters': {'robot_description': '<robot/>'}}, **doc}
    good = tmp_path / 'wildcard.yaml'
    good.write_text(yaml.safe_dump(doc, sort_keys=False))
    plant = processes.start('plant', graph.command('plant', graph.ros_arguments(
        'plant', str(good))))
    wait_for(lambda: 'configuration:' in plant.errors() or plant.proc.poll() is not None, 60,
             'the plant to start')
    assert plant.proc.poll() is None, plant.errors()[-2000:]
    assert 'ignoring robot_description of a wildcard (/**) section' in plant.errors()
    doc['/**/plant']['ros__parameters']['vehicle']['MM'] = 3.0  # a typo in its own section
    bad = tmp_path / 'typo.yaml'
    bad.write_text(yaml.safe_dump(doc, sort_keys=False))
    typo = processes.start('typo', graph.command('plant', graph.ros_arguments(
        'plant', str(bad))))
    assert wait_exit(typo.proc, 60, 'the plant to refuse') == 2
    assert 'vehicle.MM' in typo.errors() and 'robot_description' not in typo.errors().split(
        'cannot start')[-1]


def test_the_diagnostics_period_knob_is_validated():
    from wip_control.ros.diagnostics import PERIOD, PERIOD_ENV, period_from_environment
    assert period_from_environment({}) == PERIOD
    assert period_from_environment({PERIOD_ENV: ' 0.2 '}) == 0.2
    for bad in ('abc', 'nan', 'inf', '0', '-1', '0.01', '61'):
        with pytest.raises(ValueError, match=PERIOD_ENV):
            period_from_environment({PERIOD_ENV: bad})


@pytest.mark.timeout(60)
def test_a_bad_diagnostics_period_stops_the_node_naming_the_variable(processes, tmp_path):
    path = params_with(tmp_path, 'reference_model')
    env = dict(processes.env, WIP_DIAGNOSTICS_PERIOD='fast')
    managed = processes.start('reference_model', graph.command(
        'reference_model', graph.ros_arguments('reference_model', str(path))), env=env)
    assert wait_exit(managed.proc, 40, 'reference_model to refuse the period') == 2
    err = managed.errors()
    assert "WIP_DIAGNOSTICS_PERIOD='fast'" in err and 'Traceback' not in err, err[-2000:]


@pytest.mark.timeout(90)
def test_a_misspelt_kernel_choice_stops_every_node_with_a_clear_error(processes, tmp_path):
    # WIP_KERNELS=compild: the generator (the kernels' user) and a node that has none both
    # refuse at start, naming the variable and the choices, without a traceback.
    path = tmp_path / 'params.yaml'
    path.write_text(yaml.safe_dump(graph.params_file_document(load_config(PAPER)),
                                   sort_keys=False))
    env = {**processes.env, 'WIP_KERNELS': 'compild'}
    for node in ('trajectory_generator', 'plant'):
        proc = processes.start(node, graph.command(node, graph.ros_arguments(node, str(path))),
                               env=env)
        assert wait_exit(proc.proc, 60, f'{node} to refuse') == 2
        err = proc.errors()
        assert f"[{node}] cannot start: WIP_KERNELS='compild': expected one of numpy, " \
            'compiled' in err, err[-2000:]
        assert 'Traceback' not in err, err[-2000:]
