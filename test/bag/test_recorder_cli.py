"""The recorder's command line, as ``ros2 bag record`` users type it: ``-a`` records every
(not hidden) topic of the graph, and without ``-o`` the bag is ``./rosbag2_<date>-<time>``."""

from __future__ import annotations

import re
import signal
import sys

import pytest

from wip_control.bag.reader import BagReader
from wip_control.bag.ready import read_ready_file
from wip_control.tools.processes import wait_for

pytestmark = pytest.mark.timeout(240)

N = 20  # messages published on each topic once the recorder is matched

PUBLISHER = f"""
import sys, time
import rclpy
from std_msgs.msg import String
rclpy.init()
node = rclpy.create_node('talker')
pubs = [node.create_publisher(String, t, 10) for t in ('/other/chatter', '/_hidden/chatter')]
while any(p.get_subscription_count() == 0 for p in pubs[:1]):
    time.sleep(0.05)
time.sleep(0.5)  # let the match settle on the recorder's side too
for i in range({N}):
    for p in pubs:
        p.publish(String(data=f'hello {{i}}'))
    time.sleep(0.02)
print('done', flush=True)
while rclpy.ok():
    rclpy.spin_once(node, timeout_sec=0.1)
"""


def test_recorder_a_records_every_visible_topic_into_a_rosbag2_named_bag(processes, tmp_path):
    ready = tmp_path / 'ready.json'
    recorder = processes.start('recorder', [
        sys.executable, '-m', 'wip_control.tools.entry', 'recorder', '-a',
        '--ros-args', '-p', f'ready_file:={ready}'], cwd=tmp_path)
    wait_for(lambda: ready.exists(), 90, 'the recorder to start')
    talker = processes.start('talker', [sys.executable, '-c', PUBLISHER])
    wait_for(lambda: 'done' in talker.output() or talker.proc.poll() is not None, 120,
             'the talker to publish')
    assert talker.proc.poll() is None, talker.errors()
    recorder.proc.send_signal(signal.SIGINT)
    wait_for(lambda: recorder.proc.poll() is not None, 60, 'the recorder to stop')
    assert recorder.proc.returncode == 0, recorder.errors()
    bags = [p for p in tmp_path.iterdir() if p.is_dir()]
    assert len(bags) == 1, bags
    assert re.fullmatch(r'rosbag2_\d{4}_\d{2}_\d{2}-\d{2}_\d{2}_\d{2}', bags[0].name)
    assert read_ready_file(ready)['bag'] == str(bags[0])
    with BagReader(bags[0]) as bag:
        channels = bag.channels()
        assert '/other/chatter' in channels, sorted(channels)
        assert '/_hidden/chatter' not in channels  # hidden, as rosbag2 without the flag
        texts = [m.data for m in bag.messages(['/other/chatter'])]
    assert len(texts) == N  # every message sent after the match, reliable
    assert channels['/other/chatter'].message_encoding == 'cdr'
