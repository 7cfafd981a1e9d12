"""A recorded lockstep run of the paper scenario: complete bag, figures and metrics from it.

Issue 4: bringup records by default with the recorder subscribed before the plant's first
step; in lockstep every state, reference, torque and controller-state message is in the bag
(one per step, every stamp once); ``wip-plot`` draws the six figures from the bag and its
metrics equal the in-process ``wip-paper`` metrics for the same config.
"""

from __future__ import annotations

import json

from conftest import PAPER
import numpy as np
import pytest

from wip_control.bag.reader import BagReader, float_array_fields
from wip_control.core.config import load_config
from wip_control.tools.figures import FIGURES
from wip_control.tools.paper import run_paper
from wip_control.tools.plot import main as plot_main
from wip_control.wire.layouts import JOINT_STATES

PER_STEP = ('joint_states', 'odom', 'tilt_reference', 'reference_model', 'wheel_torque_cmd',
            'controller_state')


@pytest.mark.timeout(300)
def test_recorded_paper_run_is_complete_and_its_figures_and_metrics_match(run_bringup,
                                                                           tmp_path):
    code, out, run_dir = run_bringup('--config', str(PAPER))
    assert code == 0, out
    bag = run_dir / 'bag'
    # bringup deferred the chain's topics until the nodes had matched (and lost none, below).
    log = (run_dir / 'logs' / 'recorder.err').read_text()
    assert 'deferred until ~/subscribe_deferred' in log and \
        'subscribed to the deferred topics' in log, log[-2000:]
    cfg = load_config(PAPER)
    steps = cfg.plant.sim.steps
    expected = np.arange(steps + 1) * cfg.plant.sim.period_ns
    with BagReader(bag) as reader:
        counts = {name.rsplit('/', 1)[-1]: info.message_count
                  for name, info in reader.topics.items()}
        for topic in PER_STEP:
            assert counts[topic] == steps + 1, (topic, counts)
        for topic in ('tilt_reference', 'reference_model', 'wheel_torque_cmd',
                      'controller_state'):
            stamps = float_array_fields(reader, f'/wip/{topic}')['stamp [s]']
            assert np.array_equal(np.round(stamps * 1e9).astype(np.int64), expected), topic
        js = [m.message.header.stamp for m in reader.decoded([f'/wip/{JOINT_STATES}'])]
        assert [s.sec * 10**9 + s.nanosec for s in js] == expected.tolist()
        # /clock every clock_period (plant default 10 ms) and with the last state.
        every = round(0.01 / cfg.plant.sim.control_period)
        clock = [m.message.clock for m in reader.decoded(['/clock'])]
        clock_ns = [c.sec * 10**9 + c.nanosec for c in clock]
        assert clock_ns == sorted(set(expected[::every].tolist()) | {int(expected[-1])})
        # The run's parameters and the code version are in the bag.
        custom = reader.metadata.custom_data
        assert 'vehicle' in custom['wip_control.run_parameters']
        assert custom['wip_control.version']

    out_dir = tmp_path / 'figures'
    assert plot_main([str(bag), '--out', str(out_dir), '--names', 'adaptive']) == 0
    for key in FIGURES:
        png = out_dir / f'{key}.png'
        assert png.stat().st_size > 10_000, png  # a real plot, not an empty canvas
        assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    from_bag = json.loads((out_dir / 'metrics.json').read_text())['adaptive']
    assert (out_dir / 'metrics.md').read_text().startswith('| run |')
    in_process = run_paper(PAPER, None, [], None, 'adaptive', 'sampled')['adaptive'].metrics
    assert set(from_bag) == set(in_process)
    for key, value in in_process.items():
        if isinstance(value, float):
            # The lockstep graph is bit-identical to the sampled loop; the bag's yaw and v are
            # rebuilt from wheel angles (two roundings, < 1e-15 relative).
            assert from_bag[key] == pytest.approx(value, rel=1e-12, abs=1e-15), key
        else:
            assert from_bag[key] == value, key
