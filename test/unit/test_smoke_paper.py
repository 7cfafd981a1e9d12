"""The paper command runs end to end and writes its metrics (checked in detail elsewhere)."""

import json

from wip_control.core.metrics import METRIC_KEYS
from wip_control.tools.paper import main


def test_wip_paper_writes_one_metrics_object_per_run(tmp_path):
    out = tmp_path / 'm.json'
    assert main(['--duration', '0.2', '--json', str(out)]) == 0
    data = json.loads(out.read_text())
    assert set(data) == {'adaptive', 'baseline_-10%', 'baseline_+10%'}
    for metrics in data.values():
        assert set(metrics) == set(METRIC_KEYS)
        assert metrics['fell'] is False
