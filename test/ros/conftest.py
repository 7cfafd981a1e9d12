"""Fixtures of the ROS graph tests (real processes, a private domain, localhost discovery).

Builds on ``test/conftest.py`` (``ros_env``: own ``ROS_DOMAIN_ID``; ``processes``: stopped at
teardown even on failure). ROS tests are serialized on this 2-core machine: they measure nothing
in wall time, but parallel graphs would only make each other slow.
"""

from __future__ import annotations

from collections.abc import Callable
import json
from pathlib import Path
import subprocess
import sys
import time
from typing import Any

import pytest

from wip_control.tools.processes import ProcessGroup, wait_for

HERE = Path(__file__).resolve().parent
REPO = HERE.parent.parent
PAPER = REPO / 'config' / 'paper.yaml'
DEFAULT = REPO / 'config' / 'default.yaml'


def bringup_cmd(*args: str) -> list[str]:
    return [sys.executable, '-m', 'wip_control.tools.bringup', *args]


def wait_exit(proc: subprocess.Popen[bytes], timeout: float, what: str) -> int:
    """Wait for ``proc`` to exit (raises TimeoutError naming ``what``)."""
    wait_for(lambda: proc.poll() is not None, timeout, what, interval=0.1)
    return proc.returncode


@pytest.fixture
def run_bringup(processes: ProcessGroup, tmp_path: Path) -> Callable[..., tuple[int, str, Path]]:
    """``run_bringup(*args, timeout=...)`` -> ``(exit status, stdout+stderr, run dir)``."""
    counter = {'n': 0}

    def run(*args: str, timeout: float = 180.0) -> tuple[int, str, Path]:
        counter['n'] += 1
        run_dir = tmp_path / f'run{counter["n"]}'
        name = f'bringup{counter["n"]}'
        managed = processes.start(name, bringup_cmd('--run-dir', str(run_dir), *args))
        code = wait_exit(managed.proc, timeout, f'{name} to finish')
        return code, managed.output() + managed.errors(), run_dir

    return run


def load_json(path: Path) -> Any:
    return json.loads(path.read_text())


def probe_cmd(*args: str, controller: str = 'adaptive') -> list[str]:
    """The independent plain-rclpy probe of this directory (``probe.py``); with the baseline
    controller there is no ``reference_model`` publisher to wait for."""
    topics = ['command/cmd_vel', 'joint_states', 'odom', 'tilt_reference', 'wheel_torque_cmd',
              'controller_state', 'effort_controller/commands', '/clock', '/diagnostics']
    if controller == 'adaptive':
        topics.append('reference_model')
    return [sys.executable, str(HERE / 'probe.py'), *args, '--topics', ','.join(topics)]


def wait_file(path: Path, timeout: float, what: str,
              check: Callable[[Any], bool] = lambda doc: True) -> Any:
    """Wait until JSON file ``path`` exists and ``check(document)`` holds."""
    def ready() -> Any:
        if not path.exists():
            return None
        try:
            doc = load_json(path)
        except json.JSONDecodeError:  # being rewritten
            return None
        return doc if check(doc) else None
    return wait_for(ready, timeout, what, interval=0.1)


def sleep_briefly() -> None:
    time.sleep(0.05)


def start_graph(processes: ProcessGroup, directory: Path, controller: str = 'adaptive',
                overrides: tuple[str, ...] = (), wait_for: tuple[str, ...] = (),
                config: Path = PAPER) -> Path:
    """Start every node of the graph as its own process, the way ``ros2 run`` would, with the
    plant on ``autostart`` waiting for every node (and ``wait_for``) to report ready."""
    from wip_control.core.config import load_config
    from wip_control.tools import graph
    cfg = load_config(config, None, list(overrides))
    nodes = graph.nodes_for(controller)
    names = [n.name for n in nodes if n.name != 'plant'] + list(wait_for)
    params = graph.write_params(cfg, directory / 'params.yaml', graph.plant_extra(True, names))
    for node in nodes:
        processes.start(node.name, graph.command(
            node.executable, graph.ros_arguments(node.name, str(params))))
    return params


def node_status(doc: dict, name: str, ns: str = '/wip') -> dict | None:
    """The latest /diagnostics status of node ``name`` in a probe document."""
    return doc['diagnostics'].get(f'{ns}/{name}')
