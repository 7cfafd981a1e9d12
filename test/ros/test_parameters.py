"""Parameters from a params file: wrong types, out-of-range values and unknown keys stop a node
at start with a message naming the parameter; run-time changes go through the config
validation; physical constants are read-only."""

from __future__ import annotations

from conftest import load_json, PAPER, probe_cmd, wait_exit
import pytest
import yaml

from wip_control.core.config import load_config
from wip_control.tools import graph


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
