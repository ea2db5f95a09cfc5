"""How rcl reads ROS parameters: ``-p`` rules, parameter files, node keys (no rclpy here).

The nodes check what a user gives them before rcl does, and ``launch_plan`` reads the
session a launch will run from its parameter file, so both follow rcl's own rules, written
once here: how a ``-p name:=value`` is typed (:func:`rcl_scalar`), which ``-p`` rules and
``--params-file`` arguments a command line holds, which sections of a parameter file apply to
a node (:func:`node_key_matches`, :func:`node_parameters`), and what value a node is given
(:func:`file_value`). docs/ros2.md shows them at work with the real ``ros2`` clients.
"""
from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

from ccrl_ros.errors import ConfigError


def rcl_scalar(text: str) -> Any:
    """A ``-p name:=value`` value typed as rcl types it (rcl_yaml_param_parser, get_value):
    quoted: a string; yes/no/true/false/on/off (a few spellings): a bool; what strtoll reads
    whole: an integer; what strtod reads whole (or .inf / .nan): a double; else a string."""
    s = text
    if len(s) >= 2 and s[0] == s[-1] and s[0] in '\'"':
        return s[1:-1]
    if s.startswith('!!str '):
        return s[6:]
    if s in ('Y', 'y', 'yes', 'Yes', 'YES', 'true', 'True', 'TRUE', 'on', 'On', 'ON'):
        return True
    if s in ('N', 'n', 'no', 'No', 'NO', 'false', 'False', 'FALSE', 'off', 'Off', 'OFF'):
        return False
    body = s.lstrip()
    try:
        # strtoll with base 0: decimal, 0x hex, 0 octal.
        sign = -1 if body.startswith('-') else 1
        digits = body[1:] if body[:1] in '+-' else body
        if digits.lower().startswith('0x'):
            return sign * int(digits[2:], 16)
        if len(digits) > 1 and digits.startswith('0') and digits.isdigit():
            return sign * int(digits, 8)
        if digits.isdigit():
            return sign * int(digits)
    except ValueError:
        pass
    special = s.lstrip('+-').lower()
    if special in ('.nan', '.inf'):
        value = math.nan if special == '.nan' else math.inf
        return -value if s.startswith('-') else value
    if not body or body.strip() != body or '_' in body:
        return s
    try:
        return float(body)
    except ValueError:
        return s


def rcl_array(text: str) -> list[Any]:
    """A ``-p name:=[a, b]`` value as rcl reads it: a list of :func:`rcl_scalar` items."""
    body = text.strip()
    inner = body[1:-1] if body.endswith(']') else body[1:]
    return [rcl_scalar(item.strip()) for item in inner.split(',') if item.strip()]


def command_line_parameters(argv: Sequence[str]) -> list[tuple[str, str, str]]:
    """(node prefix or '', name, value text) of every ``-p`` / ``--param`` rule inside
    ``--ros-args`` (up to ``--``), in order."""
    out = []
    inside = False
    i = 0
    while i < len(argv):
        arg = argv[i]
        if arg == '--ros-args':
            inside = True
        elif arg == '--' and inside:
            inside = False
        elif inside and arg in ('-p', '--param') and i + 1 < len(argv):
            rule = argv[i + 1]
            i += 1
            head, sep, value = rule.partition(':=')
            if sep:
                prefix, colon, name = head.rpartition(':')
                out.append((prefix if colon else '', name, value))
        i += 1
    return out


def check_params_files(argv: Sequence[str]) -> str:
    """Why a ``--params-file`` argument is unusable ('' if none is): checked before rcl sees
    it, because rcl reports it in several log lines of its own."""
    from ccrl_ros.yaml_input import read_yaml
    for i, arg in enumerate(argv):
        if arg != '--params-file':
            continue
        if i + 1 >= len(argv):
            return '--params-file: missing the file name'
        path = argv[i + 1]
        try:  # the one reader, also refusing what rcl would read otherwise (yes, 010, ~)
            data = read_yaml(path, 'parameter', ros_params=True)
        except ConfigError as err:
            return f'--params-file: {err}'
        if not isinstance(data, dict) or not all(
                isinstance(v, dict) and 'ros__parameters' in v for v in data.values()):
            return (f'--params-file: {path} is not a ROS parameter file (expected '
                    '<node or /**>: {ros__parameters: {...}})')
    return ''


def node_key_matches(pattern: str, fqn: str) -> bool:
    """Whether a parameter file's node key (``/**``, ``/**/learner``, ``/ccrl/learner``,
    ``/*/learner``) applies to the node ``fqn``, as rcl matches them."""
    want = [p for p in ('/' + pattern.lstrip('/')).split('/') if p]
    have = [p for p in fqn.split('/') if p]

    def match(i: int, j: int) -> bool:
        if i == len(want):
            return j == len(have)
        if want[i] == '**':
            return any(match(i + 1, k) for k in range(j, len(have) + 1))
        return j < len(have) and want[i] in ('*', have[j]) and match(i + 1, j + 1)
    return match(0, 0)


def node_parameters(doc: Mapping[str, Any], fqn: str) -> dict[str, Any]:
    """The parameters a parameter file gives the node ``fqn``: every matching section in file
    order, a later one winning key by key (nested sections merged), as rcl applies them."""
    out: dict[str, Any] = {}

    def merge(into: dict[str, Any], new: Mapping[str, Any]) -> None:
        for key, value in new.items():
            if isinstance(value, dict) and isinstance(into.get(key), dict):
                merge(into[key], value)
            else:
                into[key] = value
    for key, section in doc.items():
        if not isinstance(section, dict) or not node_key_matches(str(key), fqn):
            continue
        params = section.get('ros__parameters')
        if isinstance(params, dict):
            merge(out, params)
    return out


def params_files(argv: Sequence[str]) -> list[str]:
    """The ``--params-file`` arguments of a command line, in order."""
    return [argv[i + 1] for i, a in enumerate(argv[:-1]) if a == '--params-file']


def flatten(params: Mapping[str, Any], prefix: str = '') -> dict[str, Any]:
    """Nested parameters as rcl names them: ``{'method': {'lam': 0.1}}`` -> ``method.lam``."""
    out: dict[str, Any] = {}
    for key, value in params.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            out.update(flatten(value, name + '.'))
        else:
            out[name] = value
    return out


def file_value(argv: Sequence[str], fqn: str, name: str) -> tuple[bool, Any]:
    """(found, value) of parameter ``name`` of node ``fqn`` in the command line's parameter
    files, the last file giving it winning, as rcl applies them."""
    from ccrl_ros.yaml_input import read_yaml
    found, value = False, None
    for path in params_files(argv):
        try:
            doc = read_yaml(path, 'parameter', ros_params=True)
        except ConfigError:
            continue
        if not isinstance(doc, dict):
            continue
        params = flatten(node_parameters(doc, fqn))
        if name in params:
            found, value = True, params[name]
    return found, value
