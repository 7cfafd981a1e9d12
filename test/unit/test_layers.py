"""The architecture rule, enforced: imports go one way through the layers, with no cycles.

Layers, lowest first (a module may import its own layer and the layers below it only)::

    wip_sim  <-  wip_control.core  <-  wip_control.wire  <-  wip_control.bag
             <-  wip_control.ros  <-  wip_control.nodes  <-  wip_control.tools

``bag`` sits below ``ros`` because the rclpy glue of the recorder and player
(:mod:`wip_control.ros.bag_qos`) converts the bag's QoS records to rclpy's; the bag format itself
never sees rclpy. Every ``import`` statement counts, also those inside functions (a
function-local import hides a cycle from Python, not from this test). ``wip_sim``, ``core``,
``wire`` and ``bag`` never import rclpy or a ROS message package; ``test_no_rclpy_in_cores``
also imports every module of those folders with rclpy blocked.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ('wip_sim', 'wip_control')

#: Layer of each package prefix (longest prefix wins); higher may import lower, never upward.
LAYERS: dict[str, int] = {
    'wip_sim': 0,
    'wip_control.core': 1,
    'wip_control.wire': 2,
    'wip_control.bag': 3,
    'wip_control.ros': 4,
    'wip_control.nodes': 5,
    'wip_control.tools': 6,
}
#: The package roots only carry docstrings and the version: they may import nothing.
ROOTS = ('wip_control',)
#: Layers that must never import rclpy or ROS message/interface packages.
PURE = ('wip_sim', 'wip_control.core', 'wip_control.wire', 'wip_control.bag')
#: (``ament_index_python`` is allowed: a pure-Python file lookup, which the bag's ``msgdefs``
#: uses to find the installed ``.msg`` files.)
ROS_PACKAGES = ('rclpy', 'rosidl_runtime_py', 'rcl_interfaces', 'std_msgs', 'std_srvs',
                'sensor_msgs', 'geometry_msgs', 'nav_msgs', 'rosgraph_msgs', 'diagnostic_msgs',
                'builtin_interfaces', 'visualization_msgs')


def module_files() -> dict[str, Path]:
    """Dotted module name -> file, for every module of the two packages."""
    out: dict[str, Path] = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob('*.py')):
            parts = list(path.relative_to(ROOT).with_suffix('').parts)
            if parts[-1] == '__init__':
                parts.pop()
            out['.'.join(parts)] = path
    return out


def imports_of(name: str, source: str, is_package: bool) -> set[str]:
    """Every module ``name`` imports (absolute, relative and function-local imports)."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ''
            if node.level:
                parts = name.split('.') if is_package else name.split('.')[:-1]
                parts = parts[:len(parts) - (node.level - 1)]
                base = '.'.join(parts + ([base] if base else []))
            found.add(base)
            # ``from pkg import mod`` imports the module pkg.mod
            found.update(f'{base}.{alias.name}' for alias in node.names)
    return found


def layer_of(module: str) -> str | None:
    best = None
    for prefix in LAYERS:
        if (module == prefix or module.startswith(prefix + '.')) and \
                (best is None or len(prefix) > len(best)):
            best = prefix
    return best


def graph(files: dict[str, Path]) -> dict[str, set[str]]:
    """Module -> the project modules it imports."""
    out: dict[str, set[str]] = {}
    for name, path in files.items():
        deps = imports_of(name, path.read_text(), path.name == '__init__.py')
        out[name] = {d for d in deps if d in files and d != name}
    return out


def upward_imports(deps: dict[str, set[str]]) -> list[str]:
    """``'a -> b'`` for every import of a higher layer (or of anything by a package root)."""
    bad = []
    for mod, targets in sorted(deps.items()):
        for target in sorted(targets):
            if mod in ROOTS:
                bad.append(f'{mod} -> {target} (a package root imports nothing)')
                continue
            src, dst = layer_of(mod), layer_of(target)
            if src is None:
                bad.append(f'{mod}: in no layer')
            elif dst is not None and LAYERS[dst] > LAYERS[src]:
                bad.append(f'{mod} ({src}) -> {target} ({dst}): upward import')
            elif dst is None and target not in ROOTS:
                bad.append(f'{mod} -> {target}: target in no layer')
    return bad


def cycles(deps: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(deps.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(deps):
        if v not in index:
            visit(v)
    return found


def ros_imports(files: dict[str, Path]) -> list[str]:
    bad = []
    for name, path in files.items():
        if layer_of(name) not in PURE:
            continue
        for dep in imports_of(name, path.read_text(), path.name == '__init__.py'):
            if dep.split('.')[0] in ROS_PACKAGES:
                bad.append(f'{name} imports {dep}')
    return sorted(set(bad))


@pytest.fixture(scope='module')
def files() -> dict[str, Path]:
    return module_files()


def test_every_module_lies_in_a_layer(files):
    assert len(files) > 40  # the walk found the package
    assert [m for m in files if m not in ROOTS and layer_of(m) is None] == []


def test_imports_go_one_way_through_the_layers(files):
    assert upward_imports(graph(files)) == []


def test_no_import_cycles(files):
    assert cycles(graph(files)) == []


def test_pure_layers_never_import_rclpy_or_messages(files):
    assert ros_imports(files) == []


# -- the checker itself catches what it must --------------------------------------------------

def test_checker_reports_an_upward_import_also_inside_a_function():
    source = 'def f():\n    from wip_control.ros import io\n    return io\n'
    deps = imports_of('wip_control.core.stack', source, False)
    assert 'wip_control.ros.io' in deps
    bad = upward_imports({'wip_control.core.stack': {'wip_control.ros.io'}})
    assert bad == ['wip_control.core.stack (wip_control.core) -> wip_control.ros.io '
                   '(wip_control.ros): upward import']


def test_checker_resolves_relative_imports():
    deps = imports_of('wip_control.bag.writer', 'from . import msgdefs\nfrom .metadata import X\n',
                      False)
    assert {'wip_control.bag.msgdefs', 'wip_control.bag.metadata'} <= deps


def test_checker_finds_a_cycle_within_one_layer():
    deps = {'wip_control.ros.io': {'wip_control.ros.params'},
            'wip_control.ros.params': {'wip_control.ros.io'},
            'wip_control.ros.qos': set()}
    assert cycles(deps) == [['wip_control.ros.io', 'wip_control.ros.params']]


def test_checker_flags_rclpy_in_a_pure_layer(tmp_path):
    bad = tmp_path / 'x.py'
    bad.write_text('def f():\n    import rclpy.node\n')
    assert ros_imports({'wip_control.wire.x': bad}) == ['wip_control.wire.x imports rclpy.node']
    assert ros_imports({'wip_control.ros.x': bad}) == []
