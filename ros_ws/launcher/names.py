"""ROS names for the launcher and the tools: a namespace checked as rcl checks it, and a name
resolved in a namespace. No ROS import.

Every topic and service of the suite is relative, so ``-r __ns:=/robot1`` moves all of them
under ``/robot1``; absolute names (the simulator's ``/clock``) stay where they are. Parameter
files are different: ROS matches a file's top-level key against the node's full name, so
``sim_bridge:`` applies to ``/sim_bridge`` only, not to ``/robot1/sim_bridge``; the files in
``config/`` are keyed ``/**/sim_bridge:``, which matches both.
"""

import re

__all__ = ['NAMESPACE_MAX_LENGTH', 'normalize_namespace', 'resolve_name', 'namespace_args']

#: Longest namespace rmw accepts (``RMW_NAMESPACE_MAX_LENGTH``), characters with the leading '/'.
NAMESPACE_MAX_LENGTH = 245

_CHARS = re.compile(r'[A-Za-z0-9_]+')


def normalize_namespace(text):
    """``text`` as the absolute namespace a node gets with ``-r __ns:=...``.

    ``''`` and ``'/'`` mean the root namespace and give ``''``. A relative namespace is taken
    from the root, as ``ros2 launch`` does (``robot1`` -> ``/robot1``). Otherwise the rules of
    ``rmw_validate_namespace`` apply: tokens of letters, digits and ``_`` that do not start with
    a digit, separated by single ``/``, no trailing ``/``, at most
    :data:`NAMESPACE_MAX_LENGTH` characters.

    Raises
    ------
    ValueError
        Naming the namespace and the rule it breaks.
    """
    if not isinstance(text, str):
        raise ValueError(f'namespace {text!r}: expected a string')
    if text in ('', '/'):
        return ''
    ns = text if text.startswith('/') else '/' + text
    problem = None
    if ns.endswith('/'):
        problem = "must not end with '/'"
    elif '//' in ns:
        problem = "must not contain repeated '/'"
    else:
        for token in ns[1:].split('/'):
            if not _CHARS.fullmatch(token):
                problem = "may contain only letters, digits, '_' and '/'"
                break
            if token[0] in '0123456789':
                problem = 'must not have a token that starts with a digit'
                break
    if problem is None and len(ns) > NAMESPACE_MAX_LENGTH:
        problem = f'must not be longer than {NAMESPACE_MAX_LENGTH} characters'
    if problem:
        raise ValueError(f'invalid namespace {text!r}: a ROS namespace {problem} '
                         '(for example /robot1)')
    return ns


def resolve_name(name, namespace=''):
    """The absolute name of topic or service ``name`` for a node in ``namespace``.

    Absolute names (``/clock``) are kept; relative ones (``joint_states``) are put under the
    namespace (``/robot1/joint_states``, or ``/joint_states`` in the root namespace). Private
    (``~``) names and substitutions are not resolved here.
    """
    if name.startswith('/'):
        return name
    if not name or name.startswith('~') or '{' in name:
        raise ValueError(f'{name!r}: expected a plain relative or absolute name')
    return f'{normalize_namespace(namespace)}/{name}'


def namespace_args(namespace):
    """The ``--ros-args`` arguments that put a node in ``namespace``: ``['-r', '__ns:=/ns']``,
    or ``[]`` for the root namespace (the namespace is checked first, see
    :func:`normalize_namespace`)."""
    ns = normalize_namespace(namespace)
    return ['-r', f'__ns:={ns}'] if ns else []
