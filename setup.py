"""ament_python build script for wip_control (colcon, ``pip install``, ``ros2 run``)."""

from glob import glob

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

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=['wip_control', 'wip_control.bag', 'wip_sim'],
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', sorted(glob('config/*.yaml'))),
        ('share/' + PACKAGE + '/launch', sorted(glob('launch/*.launch.py'))),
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
