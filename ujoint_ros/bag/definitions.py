# SPDX-License-Identifier: Apache-2.0
"""
Message definitions as rosbag2 writes them into a schema, found through the ament index.

:func:`message_definition` builds the ``ros2msg`` schema text of a type (its ``.msg`` file,
then each dependency's) and finds its RIHS01 type hash, from the installed ``share/`` folders.
"""

import functools
import importlib.util
import json
from pathlib import Path
import re
import sys
from typing import List, Optional, Set, Tuple

# rosbag2 (LocalMessageDefinitionSource) finds the dependencies of a .msg with this pattern:
# the first word of a line, optionally followed by an array suffix, then whitespace.
_MSG_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
# rosidl's primitive types (rosbag2's list, plus wstring which it lacks).
_PRIMITIVE_TYPES = frozenset((
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'))
_MSGTYPE = re.compile(r'^([a-zA-Z][a-zA-Z0-9_]*)/(?:msg/)?([a-zA-Z][a-zA-Z0-9_]*)$')
_DEFINITION_SEPARATOR = '=' * 80 + '\n'


def normalize_msgtype(msgtype: object) -> Tuple[str, str]:
    """Split ``pkg/msg/Type`` (or ``pkg/Type``) into package and type name."""
    match = _MSGTYPE.match(msgtype) if isinstance(msgtype, str) else None
    if match is None:
        raise ValueError(f'message type {msgtype!r} is not of the form pkg/msg/Type')
    return match.group(1), match.group(2)


def _share_directories(package: str) -> List[Path]:
    """
    Return the candidate ``share/<package>`` directories, most specific first.

    The ament index comes first (it honours overlays, and it is what rosbag2 uses); then the
    prefix the package's Python module is installed under (``<prefix>/lib/pythonX/
    site-packages/<package>`` next to ``<prefix>/share/<package>``), then ``sys.prefix``.
    """
    found: List[Path] = []
    try:
        from ament_index_python.packages import get_package_share_directory
        found.append(Path(get_package_share_directory(package)))
    except (ImportError, LookupError, OSError, ValueError):
        pass
    try:
        spec = importlib.util.find_spec(package)
    except (ImportError, ValueError):
        spec = None
    locations = list(spec.submodule_search_locations or []) if spec is not None else []
    for location in locations:
        for parent in Path(location).resolve().parents:
            if (parent / 'share' / package / 'msg').is_dir():
                found.append(parent / 'share' / package)
                break
    found.append(Path(sys.prefix) / 'share' / package)
    unique: List[Path] = []
    for directory in found:
        if directory not in unique:
            unique.append(directory)
    return unique


def _find_msg_file(package: str, name: str, suffix: str) -> Optional[Path]:
    for directory in _share_directories(package):
        candidate = directory / 'msg' / f'{name}{suffix}'
        if candidate.is_file():
            return candidate
    return None


def _msg_dependencies(text: str, package: str) -> List[str]:
    """
    Return the message types a ``.msg`` text refers to, sorted, as rosbag2 names them.

    A type without a package belongs to the package of the ``.msg`` (as rosidl resolves it):
    ``Wrench`` in geometry_msgs is ``geometry_msgs/Wrench``; qualified names stay as written.
    """
    dependencies: Set[str] = set()
    for match in _MSG_FIELD_TYPE.finditer(text):
        field_type = match.group(1)
        if field_type in _PRIMITIVE_TYPES:
            continue
        dependencies.add(field_type if '/' in field_type else f'{package}/{field_type}')
    return sorted(dependencies)


@functools.lru_cache(maxsize=None)
def message_definition(msgtype: str) -> Tuple[str, str]:
    """
    Return the ``ros2msg`` schema text of ``msgtype`` and its RIHS01 type hash ('' if unknown).

    The text is built as rosbag2 builds it: the type's ``.msg`` file, then for each dependency
    not yet written (depth first, sorted at each level) a line of 80 ``=``, a line
    ``MSG: <dependency as written in the .msg>`` and that dependency's ``.msg`` text.
    Raises LookupError when a ``.msg`` file cannot be found. Results are cached
    (``message_definition.cache_clear()`` forgets them).
    """
    package, name = normalize_msgtype(msgtype)
    key = f'{package}/msg/{name}'
    written: Set[str] = set()

    def full_text(dep_package: str, dep_name: str, depth: int) -> str:
        if depth <= 0:
            raise LookupError(f'the definition of {key} nests too deeply')
        msg_file = _find_msg_file(dep_package, dep_name, '.msg')
        if msg_file is None:
            places = ', '.join(str(d / 'msg') for d in _share_directories(dep_package))
            raise LookupError(f'no {dep_name}.msg of {dep_package} (looked in {places})')
        text = msg_file.read_text(encoding='utf-8')
        parts = [text]
        for dependency in _msg_dependencies(text, dep_package):
            if dependency in written:
                continue
            written.add(dependency)
            sub_package, sub_name = normalize_msgtype(dependency)
            parts.append(f'\n{_DEFINITION_SEPARATOR}MSG: {dependency}\n')
            parts.append(full_text(sub_package, sub_name, depth - 1))
        return ''.join(parts)

    text = full_text(package, name, 50)
    type_hash = ''
    hash_file = _find_msg_file(package, name, '.json')
    if hash_file is not None:
        try:
            hashes = json.loads(hash_file.read_text(encoding='utf-8'))['type_hashes']
            type_hash = next(h['hash_string'] for h in hashes if h['type_name'] == key)
        except (OSError, ValueError, KeyError, TypeError, StopIteration):
            type_hash = ''
    return text, type_hash
