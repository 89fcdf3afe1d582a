"""Message definitions of installed ROS interfaces, as rosbag2 stores them in a recording.

rosbag2's ``ros2msg`` schema encoding: the type's own ``.msg`` text first; then, for each type
it depends on (recursively, each once, depth first, dependencies of one file in sorted order),
a line of 80 ``=``, a line ``MSG: <type as written in the field>`` and that type's ``.msg``
text. The ``.msg`` files come from ``share/<package>/msg/`` of the install (the ament index, or
the Python environment's ``share`` folder where the registry wheels put them).
"""

import functools
import importlib
import importlib.util
import json
import os
from pathlib import Path
import re
import sys

__all__ = ['type_name_of', 'message_class', 'definition_file', 'message_definition',
           'type_hash', 'DELIMITER']

DELIMITER = '=' * 80

# Field types of a .msg line: the first word of a non-comment line, an array suffix allowed.
_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_PRIMITIVES = {'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16',
               'uint16', 'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'}


def type_name_of(msg_or_class):
    """``pkg/msg/Type`` of a message instance or class (``sensor_msgs/msg/Image``)."""
    cls = msg_or_class if isinstance(msg_or_class, type) else type(msg_or_class)
    package, kind = cls.__module__.split('.')[:2]
    return f'{package}/{kind}/{cls.__name__}'


def _split(type_name):
    parts = type_name.split('/')
    if len(parts) == 2:
        return parts[0], 'msg', parts[1]
    if len(parts) == 3:
        return tuple(parts)
    raise ValueError(f'type name {type_name!r} is not pkg/Type or pkg/msg/Type')


def message_class(type_name):
    """The Python class of ``pkg/msg/Type`` (imports ``pkg.msg``)."""
    package, kind, name = _split(type_name)
    module = importlib.import_module(f'{package}.{kind}')
    try:
        return getattr(module, name)
    except AttributeError:
        raise ValueError(f'{package}.{kind} has no type {name!r}') from None


def _share_dirs(package):
    dirs = []
    try:
        from ament_index_python.packages import get_package_share_directory
        dirs.append(Path(get_package_share_directory(package)))
    except Exception:  # not in the ament index (registry wheels): look in the environment
        pass
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix:
            dirs.append(Path(prefix) / 'share' / package)
    dirs.append(Path(sys.prefix) / 'share' / package)
    try:
        spec = importlib.util.find_spec(package)
    except (ImportError, ValueError):
        spec = None
    if spec is not None and spec.origin:
        # <prefix>/lib/pythonX.Y/site-packages/<package>/__init__.py -> <prefix>/share/<package>
        dirs.append(Path(spec.origin).resolve().parents[4] / 'share' / package)
    return dirs


@functools.lru_cache(maxsize=None)
def definition_file(type_name, extension='msg'):
    """Path of the ``.msg`` (or ``.json``) file of ``type_name``; ``FileNotFoundError`` if none."""
    package, kind, name = _split(type_name)
    for share in _share_dirs(package):
        path = share / kind / f'{name}.{extension}'
        if path.is_file():
            return path
    raise FileNotFoundError(f'no {name}.{extension} of {package} found in the share folders')


def _dependencies(text, package):
    deps = set()
    for match in _FIELD_TYPE.finditer(text):
        field_type = match.group(1)
        if field_type in _PRIMITIVES:
            continue
        deps.add(field_type if '/' in field_type else f'{package}/{field_type}')
    return sorted(deps)


@functools.lru_cache(maxsize=None)
def message_definition(type_name):
    """The complete ``ros2msg`` definition text of ``type_name``, as rosbag2 records it."""
    seen = set()

    def append(name, depth):
        if depth > 50:
            raise RecursionError(f'definition of {type_name} nests too deep')
        package = _split(name)[0]
        text = definition_file(name).read_text()
        out = text
        for dep in _dependencies(text, package):
            if dep in seen:
                continue
            seen.add(dep)
            out += f'\n{DELIMITER}\nMSG: {dep}\n' + append(dep, depth + 1)
        return out

    return append(type_name, 0)


@functools.lru_cache(maxsize=None)
def type_hash(type_name):
    """The type's ``RIHS01_...`` hash from its installed type description, or ``''``."""
    package, kind, name = _split(type_name)
    try:
        data = json.loads(definition_file(type_name, 'json').read_text())
    except (FileNotFoundError, ValueError):
        return ''
    wanted = f'{package}/{kind}/{name}'
    for entry in data.get('type_hashes', []):
        if entry.get('type_name') == wanted:
            return entry.get('hash_string', '')
    return ''
