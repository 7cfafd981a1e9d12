"""Guard: every pure core imports with rclpy (and every ROS message package) blocked."""

from pathlib import Path
import subprocess
import sys

#: Every module of the pure layers (whole folders, not a hand-kept list), and the pure tools.
PURE_FOLDERS = ('wip_sim', 'wip_control/core', 'wip_control/wire', 'wip_control/bag')
PURE_TOOLS = ['wip_control', 'wip_control.tools.paper', 'wip_control.tools.figures',
              'wip_control.tools.sweep', 'wip_control.tools.plot', 'wip_control.tools.processes',
              'wip_control.tools.executables']
ROOT = Path(__file__).resolve().parents[2]


def pure_modules() -> list[str]:
    mods = []
    for folder in PURE_FOLDERS:
        for path in sorted((ROOT / folder).rglob('*.py')):
            parts = list(path.relative_to(ROOT).with_suffix('').parts)
            if parts[-1] == '__init__':
                parts.pop()
            mods.append('.'.join(parts))
    return mods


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
    importlib.import_module(mod)
print('ok')
"""


def test_the_folder_walk_finds_every_layer():
    mods = pure_modules()
    for folder in PURE_FOLDERS:
        assert any(m.startswith(folder.replace('/', '.') + '.') for m in mods), folder
    assert 'wip_control.core.stack' in mods and 'wip_sim.kinematics' in mods


def test_every_core_imports_without_rclpy():
    result = subprocess.run([sys.executable, '-c', BLOCKER, *pure_modules(), *PURE_TOOLS],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == 'ok'


def test_the_guard_really_blocks_rclpy():
    result = subprocess.run([sys.executable, '-c', BLOCKER, 'rclpy'], capture_output=True,
                            text=True, timeout=60)
    assert result.returncode != 0 and 'blocked import of rclpy' in result.stderr
