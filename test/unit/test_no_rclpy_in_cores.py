"""Guard: every pure core imports with rclpy (and every ROS message package) blocked."""

import subprocess
import sys

CORES = [
    'wip_sim', 'wip_sim.model', 'wip_sim.disturbances', 'wip_sim.integrate', 'wip_sim.simulator',
    'wip_control', 'wip_control.layouts', 'wip_control.kinematics', 'wip_control.reference_model',
    'wip_control.adaptive', 'wip_control.honn', 'wip_control.baseline', 'wip_control.commands',
    'wip_control.safety', 'wip_control.config', 'wip_control.stack', 'wip_control.metrics',
    'wip_control.closed_loop', 'wip_control.paper', 'wip_control.figures',
]
OPTIONAL_CORES = ['wip_control.design', 'wip_control.sweep', 'wip_control.bag.reader',
                  'wip_control.bag.writer', 'wip_control.bag.recover', 'wip_control.plot']

BLOCKER = """
import importlib.abc, importlib.util, sys
BLOCKED = ('rclpy', 'rosidl', 'rcl_interfaces', 'std_msgs', 'sensor_msgs', 'geometry_msgs',
           'nav_msgs', 'rosgraph_msgs', 'diagnostic_msgs', 'builtin_interfaces')
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in BLOCKED:
            raise ImportError(f'blocked import of {name}')
        return None
sys.meta_path.insert(0, Block())
import importlib
for mod in sys.argv[1:]:
    if importlib.util.find_spec(mod) is None:
        continue
    importlib.import_module(mod)
print('ok')
"""


def test_every_core_imports_without_rclpy():
    result = subprocess.run([sys.executable, '-c', BLOCKER, *CORES, *OPTIONAL_CORES],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == 'ok'


def test_the_guard_really_blocks_rclpy():
    result = subprocess.run([sys.executable, '-c', BLOCKER, 'rclpy'], capture_output=True,
                            text=True, timeout=60)
    assert result.returncode != 0 and 'blocked import of rclpy' in result.stderr
