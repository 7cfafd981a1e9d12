"""The shipped Foxglove layout (``foxglove/wip_control.json``, installed in
``share/wip_control/foxglove``) plots what its labels say: every ``data[i]`` of a stack array is
the field its label names, every topic is one the stack publishes, the 3D panel shows the viz
markers, and the diagnostics panels read ``/diagnostics``."""

from __future__ import annotations

import json
from pathlib import Path
import re

from wip_control.wire import layouts

REPO = Path(__file__).resolve().parents[2]
LAYOUT = REPO / 'foxglove' / 'wip_control.json'


def _series() -> list[dict]:
    doc = json.loads(LAYOUT.read_text())
    return [p for key, cfg in doc['configById'].items() if key.startswith('Plot!')
            for p in cfg['paths']]


def test_array_paths_index_the_field_of_their_label():
    arrays = {layouts.resolve(t): lay for t, lay in layouts.ARRAY_LAYOUTS.items()}
    checked = 0
    for s in _series():
        m = re.fullmatch(r'(/[\w/]+)\.data\[(\d+)\]', s['value'])
        if m is None:
            continue
        layout = arrays[m.group(1)]
        name = s['label'].split(' [')[0]
        assert layout.names[int(m.group(2))] == name, s
        checked += 1
    assert checked >= 8


def test_topics_exist_and_panels_read_the_stack():
    known = {layouts.resolve(t) for t in layouts.TOPIC_TYPES}
    for s in _series():
        assert s['value'].split('.')[0] in known, s['value']
    values = {s['value'] for s in _series()}
    assert layouts.resolve(layouts.JOINT_STATES) + '.position[2]' in values
    assert layouts.JOINT_NAMES[2] == layouts.TILT_JOINT  # position[2] is the tilt
    doc = json.loads(LAYOUT.read_text())
    three_d = doc['configById']['3D!wip']
    assert three_d['followTf'] == layouts.ODOM_FRAME
    assert layouts.resolve(layouts.VIZ_MARKERS) in three_d['topics']
    panels = set(doc['configById'])
    assert {'DiagnosticSummary!wip', 'DiagnosticStatusPanel!wip'} <= panels
    assert json.dumps(doc['layout']).count('!') == len(panels)  # every panel is placed
    titles = ' '.join(cfg.get('title', '') for cfg in doc['configById'].values())
    for what in ('velocity', 'yaw', 'tilt', 'torques'):
        assert what in titles


def test_setup_installs_the_layout():
    assert "glob('foxglove/*.json')" in (REPO / 'setup.py').read_text()
