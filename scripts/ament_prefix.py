"""Make an editable install of wip_control visible to ``ros2 run``, ``ros2 launch`` and
``ros2 pkg list``: write the ament index entry, the ``lib/wip_control`` launchers and
``share/wip_control`` into the install prefix (``scripts/setup_venv.sh`` runs this each time).

    python scripts/ament_prefix.py PREFIX

Why not the wheel: setuptools' editable wheel carries no ``data_files`` (its
``editable_wheel`` asks the distribution for ``has_data``, which setuptools' ``Distribution``
does not have, so ``install_data`` never runs; checked with setuptools 84.2.1), and a wheel
cannot hold symlinks anyway. What ``ros2`` looks up, under ``PREFIX`` on ``AMENT_PREFIX_PATH``:

* ``share/ament_index/resource_index/packages/wip_control``: an empty marker file (the package
  exists; its prefix is PREFIX), as colcon and the wheel write it;
* ``lib/wip_control/<executable>``: a small launcher per entry of ``ROS_EXECUTABLES`` that runs
  ``PREFIX/bin/<executable>``, the console script of the editable install (so it runs the
  source tree);
* ``share/wip_control/package.xml``, ``launch/*.launch.py``, ``config/*.yaml`` and
  ``config/*.xml`` (the Fast DDS writer profile): one symlink per
  file into the source tree, as ``colcon build --symlink-install`` makes them, so an edit of a
  launch or config file shows at once. Files, not directories: ``ros2 launch`` finds a launch
  file with ``os.walk`` of the share directory, which does not descend into a symlinked
  directory. A new file needs this script again (``scripts/setup_venv.sh`` runs it each time).

Entries this script made that no longer have a source (a removed executable, launch or config
file) are removed. Plain Python, no import of the package: runnable before it is installed.
"""

from __future__ import annotations

import os
from pathlib import Path
import runpy
import sys

PACKAGE = 'wip_control'
REPO = Path(__file__).resolve().parents[1]
SHARED = {'launch': ('*.launch.py',), 'config': ('*.yaml', '*.xml')}


def _replace_with_link(link: Path, target: Path) -> None:
    if link.is_symlink() and Path(os.readlink(link)) == target:
        return
    if link.is_symlink() or link.exists():
        link.unlink()
    link.symlink_to(target)


def _remove_stale_links(directory: Path, keep: set[str]) -> None:
    for entry in directory.iterdir():
        if entry.is_symlink() and entry.name not in keep:
            entry.unlink()


def install(prefix: Path, repo: Path = REPO) -> list[Path]:
    """Write the entries under ``prefix`` for the source tree ``repo``; returns them."""
    table = runpy.run_path(str(repo / PACKAGE / 'tools' / 'executables.py'))
    executables: dict[str, str] = table['ROS_EXECUTABLES']
    launcher: str = table['ROS2_RUN_LAUNCHER']
    made: list[Path] = []

    index = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / PACKAGE
    index.parent.mkdir(parents=True, exist_ok=True)
    if index.is_symlink() or not index.is_file():
        index.unlink(missing_ok=True)
        index.write_text('')
    made.append(index)

    lib = prefix / 'lib' / PACKAGE
    lib.mkdir(parents=True, exist_ok=True)
    marker = launcher.splitlines()[1]  # the comment line: ours, safe to replace or remove
    for name in executables:
        path = lib / name
        text = launcher.format(name=name)
        if path.is_symlink():
            path.unlink()
        if not path.is_file() or path.read_text() != text:
            path.write_text(text)
        path.chmod(0o755)
        made.append(path)
    for entry in lib.iterdir():
        if entry.name not in executables and entry.is_file() and not entry.is_symlink():
            try:
                ours = marker in entry.read_text()
            except (OSError, UnicodeDecodeError):
                ours = False
            if ours:
                entry.unlink()

    share = prefix / 'share' / PACKAGE
    share.mkdir(parents=True, exist_ok=True)
    _replace_with_link(share / 'package.xml', repo / 'package.xml')
    made.append(share / 'package.xml')
    for sub, patterns in SHARED.items():
        directory = share / sub
        if directory.is_symlink():  # an earlier layout: a symlinked directory
            directory.unlink()
        directory.mkdir(exist_ok=True)
        sources = sorted(s for pattern in patterns for s in (repo / sub).glob(pattern))
        for source in sources:
            _replace_with_link(directory / source.name, source)
            made.append(directory / source.name)
        _remove_stale_links(directory, {s.name for s in sources})
    return made


def main(argv: list[str]) -> int:
    if len(argv) != 2 or argv[1] in ('-h', '--help'):
        print(__doc__)
        return 0 if len(argv) == 2 else 2
    prefix = Path(argv[1]).resolve()
    made = install(prefix)
    print(f'ament_prefix: {PACKAGE} visible to ros2 under {prefix} ({len(made)} entries); '
          f'export AMENT_PREFIX_PATH={prefix}:$AMENT_PREFIX_PATH')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv))
