"""``ros2 run wip_control <exe>`` really works: in a colcon install tree and after a pip (wheel)
install. There is no ``ros2`` CLI here, so the lookup ``ros2 run`` does is reproduced: the
package prefix from the ament index on ``AMENT_PREFIX_PATH`` (``ament_index_python``), then the
executable file ``<prefix>/lib/wip_control/<exe>``; each node executable must start (log its
configuration) and exit with status 0 on SIGINT."""

from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import sys

from conftest import PAPER, REPO, wait_exit
import pytest

from wip_control.core.config import load_config
from wip_control.tools import graph
from wip_control.tools.processes import wait_for

NODES = ('plant', 'trajectory_generator', 'reference_model', 'adaptive_controller',
         'baseline_controller', 'command')
HELP = ('bringup', 'player')
PY = f'python{sys.version_info.major}.{sys.version_info.minor}'


def setup_executables() -> set[str]:
    """``ROS_EXECUTABLES`` as setup.py reads it: the data file, by ``runpy`` (no import)."""
    import runpy
    assert "'executables.py'" in (REPO / 'setup.py').read_text()  # setup.py reads this file
    return set(runpy.run_path(str(REPO / 'wip_control' / 'tools' / 'executables.py'))
               ['ROS_EXECUTABLES'])


@pytest.fixture(scope='module')
def colcon_install(tmp_path_factory) -> tuple[Path, Path]:
    ws = tmp_path_factory.mktemp('colcon_ws')
    colcon = Path(sys.executable).with_name('colcon')
    proc = subprocess.run(
        [str(colcon), '--log-base', str(ws / 'log'), 'build', '--base-paths', str(REPO),
         '--build-base', str(ws / 'build'), '--install-base', str(ws / 'install'),
         '--packages-select', 'wip_control'],
        cwd=ws, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    prefix = ws / 'install' / 'wip_control'
    return prefix, prefix / 'lib' / PY / 'site-packages'


@pytest.fixture(scope='module')
def pip_install(tmp_path_factory) -> tuple[Path, Path]:
    """A fresh venv with ``pip install`` of the package (a wheel build, not editable).

    The ROS wheels and the other dependencies come from this test run's environment through a
    ``.pth`` line (no downloads). pip leaves the test environment's own wip_control alone: it
    lies outside the new venv. (``pip install --prefix`` from the test environment would
    uninstall it.)
    """
    import site
    import venv
    prefix = tmp_path_factory.mktemp('pip_venv')
    venv.EnvBuilder(with_pip=True).create(prefix)
    site_dir = prefix / 'lib' / PY / 'site-packages'
    (site_dir / 'wip_test_dependencies.pth').write_text(
        '\n'.join(site.getsitepackages()) + '\n')
    proc = subprocess.run(
        [str(prefix / 'bin' / 'python'), '-m', 'pip', 'install', '--quiet', '--no-deps',
         '--no-build-isolation', '--no-index', str(REPO)],
        capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return prefix, site_dir


def ros2_run_path(prefix: Path, exe: str, monkeypatch) -> Path:
    """What ``ros2 run wip_control exe`` executes, found the way ros2run finds it."""
    from ament_index_python.packages import get_package_prefix
    monkeypatch.setenv('AMENT_PREFIX_PATH', os.pathsep.join(
        [str(prefix), os.environ.get('AMENT_PREFIX_PATH', sys.prefix)]))
    found = Path(get_package_prefix('wip_control'))
    assert found == prefix
    path = found / 'lib' / 'wip_control' / exe
    assert path.is_file() and os.access(path, os.X_OK), path
    return path


def check_install(prefix: Path, site: Path, processes, ros_env, tmp_path, monkeypatch) -> None:
    # every executable of the one table is installed where ros2 run looks for it
    assert sorted(p.name for p in (prefix / 'lib' / 'wip_control').iterdir()
                  if p.name in setup_executables()) == sorted(setup_executables())
    assert set(graph.EXECUTABLES) == setup_executables()
    env = dict(ros_env, AMENT_PREFIX_PATH=f'{prefix}{os.pathsep}{ros_env["AMENT_PREFIX_PATH"]}')
    env.pop('PYTHONPATH', None)
    if site.name == 'site-packages' and 'install' in site.parts:  # colcon: source setup.sh
        env['PYTHONPATH'] = str(site)
    params = graph.write_params(load_config(PAPER), tmp_path / 'params.yaml')
    started = {}
    for exe in NODES:
        path = ros2_run_path(prefix, exe, monkeypatch)
        started[exe] = processes.start(exe, [str(path), *graph.ros_arguments(exe, str(params))],
                                       env=env)
    for exe, managed in started.items():
        wait_for(lambda m=managed: 'configuration:' in m.errors() or m.proc.poll() is not None,
                 60, f'{exe} to start')
        assert managed.proc.poll() is None, managed.errors()[-2000:]
    for exe, managed in started.items():
        managed.proc.send_signal(signal.SIGINT)
        assert wait_exit(managed.proc, 30, f'{exe} to stop') == 0, managed.errors()[-2000:]
    for exe in HELP:
        proc = subprocess.run([str(ros2_run_path(prefix, exe, monkeypatch)), '--help'],
                              env=env, capture_output=True, text=True, timeout=60)
        assert proc.returncode == 0 and 'usage' in proc.stdout.lower(), proc.stderr
    recorder = ros2_run_path(prefix, 'recorder', monkeypatch)
    ready = tmp_path / 'ready.json'
    managed = processes.start('recorder', [str(recorder), '--ros-args', '-p',
                                           f'output:={tmp_path / "bag"}', '-p',
                                           f'ready_file:={ready}'], env=env)
    wait_for(lambda: ready.exists() or managed.proc.poll() is not None, 60, 'the recorder')
    managed.proc.send_signal(signal.SIGINT)
    assert wait_exit(managed.proc, 30, 'recorder to stop') == 0, managed.errors()[-2000:]


@pytest.mark.timeout(400)
def test_every_executable_runs_from_a_colcon_install_tree(colcon_install, processes, ros_env,
                                                          tmp_path, monkeypatch):
    check_install(*colcon_install, processes, ros_env, tmp_path, monkeypatch)


@pytest.mark.timeout(400)
def test_every_executable_runs_after_a_pip_install(pip_install, processes, ros_env, tmp_path,
                                                   monkeypatch):
    prefix, site = pip_install
    assert (prefix / 'bin' / 'plant').is_file()  # console scripts where pip puts them
    check_install(prefix, site, processes, ros_env, tmp_path, monkeypatch)


# -- after exactly the README's setup (scripts/setup_venv.sh: editable install) --------------

def readme_prefix(monkeypatch) -> Path:
    """The venv this suite runs in, made by scripts/setup_venv.sh (the README's setup), on
    ``AMENT_PREFIX_PATH`` as the README says; the lookups are ament_index_python's, which
    ``ros2 run``, ``ros2 launch`` and ``ros2 pkg list`` make."""
    import ament_index_python  # the ros-ament-index-python wheel of requirements.txt
    assert Path(ament_index_python.__file__).is_relative_to(sys.prefix)
    prefix = Path(sys.prefix)
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(prefix))
    return prefix


def test_the_readme_setup_makes_the_package_visible_to_ros2(monkeypatch):
    from ament_index_python.packages import (
        get_package_prefix,
        get_package_share_directory,
        get_packages_with_prefixes,
    )
    prefix = readme_prefix(monkeypatch)
    assert (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' /
            'wip_control').is_file()
    assert get_packages_with_prefixes()['wip_control'] == str(prefix)  # ros2 pkg list
    assert Path(get_package_prefix('wip_control')) == prefix  # ros2 run
    share = Path(get_package_share_directory('wip_control'))  # ros2 launch
    assert share == prefix / 'share' / 'wip_control'
    # ros2 launch finds a launch file by walking the share directory (os.walk does not
    # follow directory symlinks): wip.launch.py must be found that way
    found = [Path(root) / f for root, _, files in os.walk(share) for f in files
             if f == 'wip.launch.py']
    assert len(found) == 1, found
    # editable: the shared files are the source tree's, so an edit shows without reinstalling
    assert found[0].resolve() == REPO / 'launch' / 'wip.launch.py'
    assert (share / 'package.xml').resolve() == REPO / 'package.xml'
    for name in ('paper.yaml', 'default.yaml', 'fastdds_writer.xml'):
        assert (share / 'config' / name).resolve() == REPO / 'config' / name
    # every executable of the one table, where ros2 run looks for it
    for exe in sorted(setup_executables()):
        path = prefix / 'lib' / 'wip_control' / exe
        assert path.is_file() and os.access(path, os.X_OK), path


def test_ament_prefix_writes_links_and_launchers_and_removes_stale_ones(tmp_path):
    """scripts/ament_prefix.py on a scratch prefix: what setup_venv.sh does to the venv."""
    import runpy
    script = runpy.run_path(str(REPO / 'scripts' / 'ament_prefix.py'))
    made = script['install'](tmp_path)
    lib = tmp_path / 'lib' / 'wip_control'
    assert sorted(p.name for p in lib.iterdir()) == sorted(setup_executables())
    assert '/../../bin/plant' in (lib / 'plant').read_text()
    link = tmp_path / 'share' / 'wip_control' / 'config' / 'paper.yaml'
    assert link.is_symlink() and link.resolve() == REPO / 'config' / 'paper.yaml'
    # stale: a launcher of an executable that is gone, a link to a removed config
    (lib / 'old_node').write_text((lib / 'plant').read_text().replace('plant', 'old_node'))
    (lib / 'not_ours').write_text('#!/bin/sh\n')
    gone = tmp_path / 'share' / 'wip_control' / 'config' / 'gone.yaml'
    gone.symlink_to(tmp_path / 'nowhere.yaml')
    assert script['install'](tmp_path) == made  # idempotent
    assert not (lib / 'old_node').exists() and (lib / 'not_ours').exists()
    assert not gone.is_symlink()


def help_commands(prefix: Path) -> dict[str, list[str]]:
    """Every executable of tools/executables.py: ros2 run's path for the ROS ones, the
    console script for the tools."""
    import runpy
    table = runpy.run_path(str(REPO / 'wip_control' / 'tools' / 'executables.py'))
    commands = {exe: [str(prefix / 'lib' / 'wip_control' / exe)]
                for exe in table['ROS_EXECUTABLES']}
    commands.update({tool: [str(prefix / 'bin' / tool)] for tool in table['CLI_TOOLS']})
    return commands


@pytest.mark.timeout(400)
def test_help_on_every_executable_prints_usage_and_starts_nothing(monkeypatch, ros_env):
    prefix = readme_prefix(monkeypatch)
    env = dict(ros_env, AMENT_PREFIX_PATH=str(prefix))
    for name, cmd in help_commands(prefix).items():
        for flag in ('--help', '-h') if name == 'plant' else ('--help',):
            proc = subprocess.run([*cmd, flag], env=env, capture_output=True, text=True,
                                  timeout=120)
            out = proc.stdout + proc.stderr
            assert proc.returncode == 0, f'{name} {flag}: {proc.returncode}\n{out}'
            assert proc.stdout.lower().startswith('usage'), f'{name} {flag}:\n{out}'
            # a node that started would log its resolved configuration or open a bag
            assert 'configuration:' not in out and 'recording ' not in out, f'{name}:\n{out}'
            assert 'Traceback' not in out, f'{name}:\n{out}'
