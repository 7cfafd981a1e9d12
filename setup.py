"""ament_python build script for wip_control (colcon, ``pip install``, ``ros2 run``)."""

from glob import glob
import os
import sys

from setuptools import setup

PACKAGE = 'wip_control'

# Executables users start with ``ros2 run wip_control <name>``: node and tool entry points.
ROS_EXECUTABLES = {
    'plant': 'wip_sim.plant_node:main',
    'trajectory_generator': 'wip_control.trajectory_node:main',
    'reference_model': 'wip_control.reference_node:main',
    'adaptive_controller': 'wip_control.controller_node:main_adaptive',
    'baseline_controller': 'wip_control.controller_node:main_baseline',
    'command': 'wip_control.command_node:main',
    'recorder': 'wip_control.bag.recorder_node:main',
    'player': 'wip_control.bag.player_node:main',
    'bringup': 'wip_control.bringup:main',
}

# Command-line tools (also reachable as ``python -m``).
CLI_TOOLS = {
    'wip-paper': 'wip_control.paper:main',
    'wip-bringup': 'wip_control.bringup:main',
    'wip-bag': 'wip_control.bag.cli:main',
    'wip-play': 'wip_control.bag.player_node:main',
    'wip-plot': 'wip_control.plot:main',
    'wip-sweep': 'wip_control.sweep:main',
}

# ``ros2 run wip_control <name>`` runs ``<prefix>/lib/wip_control/<name>``. colcon builds run
# ``setup.py develop/install`` and setup.cfg puts the console scripts there. A wheel (``pip
# install``) puts them in ``<prefix>/bin``, so wheels also carry one small launcher per
# executable in ``lib/wip_control`` that runs the console script of the same prefix.
LAUNCHER = """#!/bin/sh
# ros2 run launcher of a pip (wheel) install of wip_control: ros2 run looks for executables in
# <prefix>/lib/wip_control, pip installs console scripts in <prefix>/bin.
exec "$(dirname "$0")/../../bin/{name}" "$@"
"""
WHEEL_COMMANDS = ('bdist_wheel', 'editable_wheel')


def ros2_run_launchers() -> list[tuple[str, list[str]]]:
    """``data_files`` entry with the launchers, for wheel builds only (colcon has the scripts)."""
    if not any(cmd in sys.argv for cmd in WHEEL_COMMANDS):
        return []
    directory = os.path.join('build', 'ros2_run_launchers')
    os.makedirs(directory, exist_ok=True)
    files = []
    for name in ROS_EXECUTABLES:
        path = os.path.join(directory, name)
        with open(path, 'w') as f:
            f.write(LAUNCHER.format(name=name))
        os.chmod(path, 0o755)
        files.append(path)
    return [('lib/' + PACKAGE, files)]


setup(
    name=PACKAGE,
    version='0.1.0',
    packages=['wip_control', 'wip_control.bag', 'wip_sim'],
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', sorted(glob('config/*.yaml'))),
        ('share/' + PACKAGE + '/launch', sorted(glob('launch/*.launch.py'))),
        *ros2_run_launchers(),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='wip_control maintainers',
    maintainer_email='wip-control@example.com',
    description='Yang-Li-Li (2013) wheeled inverted pendulum control stack for ROS 2 Jazzy.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            f'{name} = {target}'
            for name, target in {**ROS_EXECUTABLES, **CLI_TOOLS}.items()
        ],
    },
)
