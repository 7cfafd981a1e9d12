"""Issue 14: a fleet of vehicles over one DDS domain (``wip-bringup --vehicles N``).

Each vehicle is a complete stack in its own namespace on its own clock (``/wipK/clock``), so
the N lockstep loops are independent: every vehicle's recorded run must equal the in-process
sampled loop of *its own* configuration bit for bit (no cross-talk between vehicles, no
vehicle stepping on another's clock), and different masses must give different results.
"""

from __future__ import annotations

import json

from conftest import load_json, PAPER
from equality import assert_equals_in_process, steps_mapping
import numpy as np
import pytest

from wip_control.bag.reader import BagReader
from wip_control.core.config import load_config
from wip_control.tools.plot import bag_steps
from wip_control.tools.plot import main as plot_main

MASSES = {'/wip1': 15.0, '/wip2': 12.0, '/wip3': 18.0}  # paper.yaml: M = 15 kg
DURATION = 0.5


@pytest.mark.timeout(400)
def test_three_vehicle_lockstep_run_in_one_bag_each_equal_to_its_own_in_process_loop(
        run_bringup, tmp_path):
    code, out, run_dir = run_bringup(
        '--config', str(PAPER), '--duration', str(DURATION), '--vehicles', '3',
        '--set-vehicle', '2', f'plant.vehicle.M={MASSES["/wip2"]}',
        '--set-vehicle', '3', f'plant.vehicle.M={MASSES["/wip3"]}', timeout=360.0)
    assert code == 0, out
    print(out)
    summary = load_json(run_dir / 'summary.json')
    assert summary['ok'], out
    assert set(summary['vehicles']) == set(MASSES)
    bag = run_dir / 'bag'
    with BagReader(bag) as reader:
        topics = set(reader.topics)
    for ns in MASSES:  # one bag: every vehicle's topics, each vehicle its own clock
        assert {f'{ns}/joint_states', f'{ns}/controller_state', f'{ns}/clock'} <= topics
    assert '/clock' not in topics

    results = {}
    for ns, mass in MASSES.items():
        cfg = load_config(PAPER, None, [f'plant.sim.duration={DURATION}',
                                        f'plant.vehicle.M={mass}'])
        steps, bag_cfg = bag_steps(bag, namespace=ns)
        assert bag_cfg.plant.vehicle.M == mass  # its own parameters, stored in the bag
        _, _, ref = assert_equals_in_process(steps_mapping(steps), cfg, 'adaptive')
        collected = np.load(run_dir / f'collected_{ns.strip("/")}.npz')
        assert np.array_equal(collected['controller_state'], steps.controller_state)
        metrics = summary['vehicles'][ns]['metrics']
        assert metrics['tilt_rms'] == pytest.approx(ref.metrics['tilt_rms'], rel=1e-9)
        results[ns] = metrics
    # Distinct results: the mass changes the tilt and the forward effort of every vehicle.
    tilt = [results[ns]['tilt_rms'] for ns in MASSES]
    tau2 = [results[ns]['tau2_max'] for ns in MASSES]
    assert len(set(tilt)) == 3 and len(set(tau2)) == 3, results

    figures = tmp_path / 'figures'
    assert plot_main([str(bag), '--out', str(figures), '--names', 'fleet']) == 0
    from_bag = json.loads((figures / 'metrics.json').read_text())
    assert sorted(from_bag) == [f'fleet {ns}' for ns in MASSES]
    for ns in MASSES:
        assert from_bag[f'fleet {ns}']['tilt_rms'] == pytest.approx(results[ns]['tilt_rms'],
                                                                    rel=1e-12)
        assert (figures / f'fleet_{ns.strip("/")}' / 'fig6_tilt.png').stat().st_size > 10_000


@pytest.mark.timeout(300)
@pytest.mark.parametrize('mode', ['lockstep', 'realtime'])
def test_two_composed_vehicles(run_bringup, mode):
    """``--composed`` with a fleet: one process per vehicle; lockstep collects every state of
    each vehicle, realtime runs each on the wall schedule."""
    code, out, run_dir = run_bringup('--config', str(PAPER), '--duration', '0.5', '--vehicles',
                                     '2', '--composed', '--mode', mode, '--no-record',
                                     '--set-vehicle', '2', 'plant.vehicle.M=12.0',
                                     timeout=240.0)
    assert code == 0, out
    summary = load_json(run_dir / 'summary.json')
    assert summary['ok'], out
    assert sorted(summary['stopped']) == ['wip1.stack', 'wip2.stack']
    for ns in ('/wip1', '/wip2'):
        vehicle = summary['vehicles'][ns]
        assert vehicle['plant']['finished'] == 'true'
        assert vehicle['plant']['fell'] == 'false'
        assert vehicle['plant']['step'] == vehicle['plant']['steps_total']
        if mode == 'lockstep':
            assert vehicle['steps'] == 501
        else:  # the wall schedule skips states a loaded machine cannot answer in time
            print(f'{ns}: {vehicle["steps"]} states answered in realtime')
            assert vehicle['steps'] > 0
    assert summary['vehicles']['/wip1']['metrics'] != summary['vehicles']['/wip2']['metrics']
