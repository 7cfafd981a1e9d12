"""Message definitions (MCAP ``ros2msg`` schemas) and RIHS01 type hashes from the ament index.

:func:`message_definition` builds the schema text exactly as rosbag2's
``LocalMessageDefinitionSource`` does for ``.msg`` files:

1. the root type's ``.msg`` file, verbatim;
2. for each dependency of a definition, in sorted (byte-wise) order, depth first, each type once
   for the whole schema: ``'\\n'``, a line of 80 ``=``, a line ``MSG: <dependency>`` and that
   type's ``.msg`` text (followed, recursively, by its own not-yet-seen dependencies).

Dependencies are the non-primitive field types found at the start of a line (``pkg/Type`` kept as
written, a bare ``Type`` prefixed with the package of the file that names it). Type names are
accepted as ``pkg/msg/Type`` or ``pkg/Type``. Type hashes come from ``share/<pkg>/msg/<T>.json``
(``type_hashes`` entry of the type itself).

No rclpy import; ``ament_index_python`` locates the package share directories.
"""

from __future__ import annotations

from functools import lru_cache
import json
from pathlib import Path
import re
import sys
from typing import NamedTuple

from ament_index_python.packages import get_package_share_directory, PackageNotFoundError

from .metadata import BagError

SEPARATOR = '=' * 80
# Same pattern as rosbag2 (field type at the start of a line, optional array suffix, blank).
_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
# rosbag2's list plus wstring (rosbag2 would look for a package-local ``wstring`` type there).
PRIMITIVE_TYPES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16', 'int32',
    'uint32', 'int64', 'uint64', 'string', 'wstring'})
_NAME = r'[a-zA-Z][a-zA-Z0-9_]*'
_TYPE_2 = re.compile(rf'^({_NAME})/({_NAME})$')
_TYPE_3 = re.compile(rf'^({_NAME})/({_NAME})/({_NAME})$')


class TypeName(NamedTuple):
    """A ROS interface type split into package, namespace (``msg``) and name."""

    package: str
    namespace: str
    name: str

    @property
    def full(self) -> str:
        """``pkg/msg/Type``."""
        return f'{self.package}/{self.namespace}/{self.name}'


def parse_type_name(type_name: str) -> TypeName:
    """Split ``pkg/msg/Type`` or ``pkg/Type`` (namespace ``msg``); raise ``BagError`` if bad."""
    match = _TYPE_3.match(type_name)
    if match:
        return TypeName(*match.groups())
    match = _TYPE_2.match(type_name)
    if match:
        return TypeName(match.group(1), 'msg', match.group(2))
    raise BagError(f'invalid ROS type name {type_name!r} (expected pkg/msg/Type)')


def package_share_directory(package: str) -> Path:
    """Share directory of an ament package.

    Uses ``AMENT_PREFIX_PATH`` through ``ament_index_python``; when that variable is unset (the
    pip-wheel venv does not set it), looks in the index of this interpreter's prefix
    (``sys.prefix``), where the wheels install theirs.
    """
    try:
        return Path(get_package_share_directory(package))
    except PackageNotFoundError:
        raise BagError(f'ROS package {package!r} not found in the ament index') from None
    except OSError:  # AMENT_PREFIX_PATH unset or empty
        marker = Path(sys.prefix) / 'share' / 'ament_index' / 'resource_index' / 'packages'
        if (marker / package).is_file():
            return Path(sys.prefix) / 'share' / package
        raise BagError(f'ROS package {package!r} not found: AMENT_PREFIX_PATH is unset and '
                       f'{marker} has no entry for it') from None


def _interface_file(type_name: TypeName, suffix: str) -> Path:
    return (package_share_directory(type_name.package) / type_name.namespace
            / f'{type_name.name}{suffix}')


@lru_cache(maxsize=256)
def _msg_text(package: str, namespace: str, name: str) -> str:
    path = _interface_file(TypeName(package, namespace, name), '.msg')
    try:
        return path.read_text(encoding='utf-8')
    except FileNotFoundError:
        raise BagError(f'no message definition {path} for {package}/{namespace}/{name}') from None


def msg_dependencies(text: str, package: str) -> list[str]:
    """Sorted, de-duplicated non-primitive field types named in a ``.msg`` text."""
    found: set[str] = set()
    for match in _FIELD_TYPE.finditer(text):
        field_type = match.group(1)
        if field_type in PRIMITIVE_TYPES:
            continue
        found.add(field_type if '/' in field_type else f'{package}/{field_type}')
    return sorted(found)


_MAX_DEPTH = 50  # rosbag2's ROSBAG2_CPP_LOCAL_MESSAGE_DEFINITION_SOURCE_MAX_RECURSION_DEPTH


@lru_cache(maxsize=128)
def message_definition(type_name: str) -> str:
    """Complete ``ros2msg`` definition of ``type_name`` as rosbag2 writes it into MCAP schemas.

    Parameters
    ----------
    type_name
        ``pkg/msg/Type`` (or ``pkg/Type``).

    Returns
    -------
    str
        The root ``.msg`` text followed by every dependency (see the module docstring).
    """
    seen: set[str] = set()

    def append(name: str, depth: int) -> str:
        if depth <= 0:
            raise BagError(f'maximum recursion depth reached resolving {type_name}')
        parsed = parse_type_name(name)
        text = _msg_text(*parsed)
        result = text
        for dependency in msg_dependencies(text, parsed.package):
            if dependency not in seen:
                seen.add(dependency)
                result += f'\n{SEPARATOR}\nMSG: {dependency}\n' + append(dependency, depth - 1)
        return result

    return append(type_name, _MAX_DEPTH)


@lru_cache(maxsize=128)
def type_description_hash(type_name: str) -> str:
    """RIHS01 hash of ``type_name`` from ``share/<pkg>/msg/<Type>.json``."""
    parsed = parse_type_name(type_name)
    path = _interface_file(parsed, '.json')
    try:
        document = json.loads(path.read_text(encoding='utf-8'))
    except FileNotFoundError:
        raise BagError(f'no type description {path} for {type_name}') from None
    except json.JSONDecodeError as exc:
        raise BagError(f'{path}: invalid JSON: {exc}') from None
    for entry in document.get('type_hashes', ()):
        if entry.get('type_name') == parsed.full:
            return str(entry['hash_string'])
    raise BagError(f'{path}: no type hash for {parsed.full}')
