"""Typed field specifications: what a configurable value may be, and what it means.

A :class:`Field` is the one description of a value read from a file, a flag or a parameter:
its kind, its range or choices, and its documentation (written once, there). The config
dataclasses carry one per field (their ``metadata``), the nodes declare their node-only
parameters from them (``nodes/common.py`` builds the ROS parameter descriptors from the same
Field), ``ccrl launch`` checks its system file with them, and the sweep and ``ccrl run`` count
their arguments with :func:`count`. :func:`check_value` is the one check and
:func:`describe_range` its one wording (``got 0, allowed an integer in [1, 10000]``).

Why each numeric range is what it is: the fields' documentation in ``config.py``; the rule
for YAML scalars: ``yaml_input.py``.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any, Callable, Iterator, Mapping, Sequence

from ccrl_ros.errors import ConfigError, short_repr
from ccrl_ros.yaml_input import yaml11_reading

_DECIMAL = re.compile(r'[-+]?[0-9]{1,30}')

KINDS = ('int', 'float', 'choice', 'bool', 'str', 'str_array', 'int_list', 'list', 'mapping')
"""``int_list``: ``length`` integers in [lo, hi] (a cell); ``list``: a list of ``item`` values;
``mapping``: a free-form mapping (kept as given)."""


@dataclass(frozen=True)
class Field(Mapping[str, Any]):
    """One value's specification. It is also a read-only mapping of its attributes, so a
    dataclass field carries it as its ``metadata`` (``f.metadata['lo']``)."""

    doc: str
    kind: str
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    inf_ok: bool = False
    """A float that may also be ``inf`` (written ``inf`` or ``.inf``)."""
    choices: tuple[str, ...] = ()
    dynamic: bool = False
    """A node parameter the node uses while it runs (``ros2 param set``); any other is read
    once at start and read-only."""
    length: int = 0
    """An ``int_list``'s number of integers."""
    item: 'Field | None' = None
    """A ``list``'s field of every item."""

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f'kind {self.kind!r}, expected one of {", ".join(KINDS)}')

    def __getitem__(self, key: str) -> Any:
        if key not in _KEYS:
            raise KeyError(key)
        return getattr(self, key)

    def __iter__(self) -> Iterator[str]:
        return iter(_KEYS)

    def __len__(self) -> int:
        return len(_KEYS)

    def describe(self) -> str:
        return describe_range(self)

    def check(self, name: str, value: Any, source: str = '') -> Any:
        return check_value(name, value, self, source)


_KEYS = ('doc', 'kind', 'lo', 'hi', 'lo_open', 'hi_open', 'inf_ok', 'choices', 'dynamic',
         'length', 'item')


def number(doc: str, lo: float | None = None, hi: float | None = None, *, integer: bool = False,
           lo_open: bool = False, hi_open: bool = False, inf_ok: bool = False,
           dynamic: bool = False) -> Field:
    """A number in [lo, hi] (None: unbounded; ``lo_open`` / ``hi_open``: the end excluded)."""
    return Field(doc, 'int' if integer else 'float', lo, hi, lo_open, hi_open, inf_ok,
                 dynamic=dynamic)


def count(doc: str, lo: int, hi: int) -> Field:
    """An integer in [lo, hi] (a number of seeds, sessions, replications, robots)."""
    return number(doc, lo, hi, integer=True)


def choice(doc: str, choices: Sequence[str], dynamic: bool = False) -> Field:
    return Field(doc, 'choice', choices=tuple(choices), dynamic=dynamic)


def flag(doc: str, dynamic: bool = False) -> Field:
    return Field(doc, 'bool', dynamic=dynamic)


def text(doc: str, dynamic: bool = False) -> Field:
    return Field(doc, 'str', dynamic=dynamic)


def text_list(doc: str) -> Field:
    """A list of strings (a ROS string array parameter)."""
    return Field(doc, 'str_array')


def int_list(doc: str, length: int, lo: int, hi: int) -> Field:
    """A list of ``length`` integers, each in [lo, hi] (a cell ``[x, y, z]`` of a world)."""
    return Field(doc, 'int_list', lo, hi, length=length)


def items(doc: str, item: Field) -> Field:
    """A list whose every item is an ``item`` (checked as ``name[i]``)."""
    return Field(doc, 'list', item=item)


def mapping(doc: str) -> Field:
    """A free-form mapping, kept as given (a world's ``generator``)."""
    return Field(doc, 'mapping')


def describe_range(meta: Mapping[str, Any]) -> str:
    """Human text for the allowed values of a field, e.g. ``(0, 1]`` or ``one of a, b``."""
    kind = meta['kind']
    if kind == 'choice':
        return 'one of ' + ', '.join(meta['choices'])
    if kind == 'bool':
        return 'true or false'
    if kind == 'str':
        return 'a string'
    if kind == 'str_array':
        return 'a list of strings'
    if kind == 'mapping':
        return 'a mapping'
    if kind == 'list':
        return 'a list, each item ' + describe_range(meta['item'])
    if kind == 'int_list':
        return f"a list of {meta['length']} integers in [{meta['lo']:d}, {meta['hi']:d}]"
    lo, hi = meta['lo'], meta['hi']
    left = '(' if meta['lo_open'] or lo is None else '['
    right = ')' if meta['hi_open'] or hi is None else ']'
    fmt = 'd' if kind == 'int' else 'g'
    lo_s = '-inf' if lo is None else f'{lo:{fmt}}'
    hi_s = 'inf' if hi is None else f'{hi:{fmt}}'
    out = f'{"an integer" if kind == "int" else "a number"} in {left}{lo_s}, {hi_s}{right}'
    if meta.get('inf_ok'):
        out += ' or inf'
    return out


def check_value(name: str, value: Any, meta: Mapping[str, Any], source: str = '',
                error: type[ConfigError] = ConfigError) -> Any:
    """Return ``value`` coerced to the field's type, or raise ConfigError (``error``) naming
    the range.

    The one check of every value read from a file, a flag or a parameter: a number must lie
    in the field's range, inside which every computation is defined (see the fields). Each
    kind's reading is one function of :data:`_READERS`."""
    kind = meta['kind']
    if kind == 'list' and isinstance(value, (list, tuple)):
        return [check_value(f'{name}[{i}]', v, meta['item'], source, error)
                for i, v in enumerate(value)]
    try:
        return _READERS[kind](value, meta)
    except _Refused:
        raise _refusal(name, value, meta, source, error) from None


class _Refused(Exception):
    """The value is none of the field's (:func:`check_value` names the range)."""


def _refusal(name: str, given: Any, meta: Mapping[str, Any], source: str,
             error: type[ConfigError]) -> ConfigError:
    got = short_repr(given)
    if isinstance(given, str) and meta['kind'] in ('int', 'float', 'bool'):
        why = yaml11_reading(given.strip())  # e.g. 1:30, 0x10, yes: text in YAML 1.2
        got += f' ({why})' if why else ''
    return error(name, f'got {got}, allowed {describe_range(meta)}', source)


def _typed(value: Any, cls: type | tuple[type, ...]) -> Any:
    if not isinstance(value, cls):
        raise _Refused
    return value


def _choice(value: Any, meta: Mapping[str, Any]) -> str:
    if not isinstance(value, str) or value not in meta['choices']:
        raise _Refused
    return value


def _str_array(value: Any, meta: Mapping[str, Any]) -> list[str]:
    if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
        raise _Refused
    return list(value)


def _int_list(value: Any, meta: Mapping[str, Any]) -> list[int]:
    if (not isinstance(value, (list, tuple)) or len(value) != meta['length']
            or not all(_is_integer(v) and meta['lo'] <= v <= meta['hi'] for v in value)):
        raise _Refused
    return [int(v) for v in value]


def _number(value: Any, meta: Mapping[str, Any]) -> int | float:
    if isinstance(value, str) and meta.get('inf_ok') and value.strip().lower() in ('inf', '.inf'):
        value = math.inf
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _Refused
    if meta['kind'] == 'int':
        if isinstance(value, float) and not value.is_integer():
            raise _Refused
        value = int(value)
    else:
        try:
            value = float(value)
        except OverflowError:  # an integer beyond the largest float
            raise _Refused from None
        if math.isnan(value) or (math.isinf(value) and not (meta.get('inf_ok') and value > 0)):
            raise _Refused
        if math.isinf(value):
            return value
    lo, hi = meta['lo'], meta['hi']
    if lo is not None and (value < lo or (meta['lo_open'] and value == lo)):
        raise _Refused
    if hi is not None and (value > hi or (meta['hi_open'] and value == hi)):
        raise _Refused
    return value


def _refuse_any(value: Any, meta: Mapping[str, Any]) -> Any:
    raise _Refused  # a list field given no list


_READERS: dict[str, Callable[[Any, Mapping[str, Any]], Any]] = {
    'int': _number, 'float': _number, 'choice': _choice,
    'bool': lambda v, m: _typed(v, bool), 'str': lambda v, m: _typed(v, str),
    'mapping': lambda v, m: _typed(v, dict), 'str_array': _str_array, 'int_list': _int_list,
    'list': _refuse_any}
"""How each kind reads a value (or refuses it: :class:`_Refused`)."""


def _is_integer(value: Any) -> bool:
    """An int, or a float with an integral value (as an ``int`` field reads it); no bool."""
    if isinstance(value, bool):
        return False
    return isinstance(value, int) or (isinstance(value, float) and value.is_integer())


def check_values(name: str, raw: Any, meta: Mapping[str, Any], source: str = '') -> list[Any]:
    """A value or a non-empty list of distinct values of one field (a sweep's grid axis), each
    checked by :func:`check_value` (``name[i]`` in a list)."""
    values = raw if isinstance(raw, list) else [raw]
    if not values:
        raise ConfigError(name, 'empty list, give at least one value: '
                          + describe_range(meta), source)
    out: list[Any] = []
    seen: set[Any] = set()
    for i, item in enumerate(values):
        where = f'{name}[{i}]' if isinstance(raw, list) else name
        value = check_value(where, item, meta, source)
        if value in seen:
            raise ConfigError(where, f'duplicate value {short_repr(item)}', source)
        seen.add(value)
        out.append(value)
    return out


def check_keys(data: Any, allowed: Sequence[str], what: str, source: str = '',
               prefix: str = '', error: type[ConfigError] = ConfigError) -> dict[str, Any]:
    """``data`` as a dict, if it is a mapping of only ``allowed`` keys; else ``error`` naming
    ``what`` (not a mapping) or the unknown key, after ``prefix`` (``method.``)."""
    if not isinstance(data, Mapping):
        raise error(what, 'expected a mapping of ' + ', '.join(allowed), source)
    for key in data:
        if key not in allowed:
            raise error(prefix + str(key), 'unknown key, allowed: ' + ', '.join(allowed),
                        source)
    return dict(data)


def check_fields(data: Any, spec: Mapping[str, Field], what: str, source: str = '',
                 prefix: str = '', required: Sequence[str] = (),
                 error: type[ConfigError] = ConfigError) -> dict[str, Any]:
    """A mapping read against declared fields: only ``spec``'s keys, every ``required`` one,
    each value checked by its field (:func:`check_value`). Returns key -> checked value for
    the keys given; ``error`` (a ConfigError class) names the key and its allowed range."""
    given = check_keys(data, tuple(spec), what, source, prefix, error)
    for key in required:
        if key not in given:
            raise error(prefix + key, 'missing, allowed ' + spec[key].describe(), source)
    return {key: check_value(prefix + key, value, spec[key], source, error)
            for key, value in given.items()}


TRUE_WORDS = ('true', '1', 'yes', 'on')
FALSE_WORDS = ('false', '0', 'no', 'off')
"""The words a text argument (a launch argument) may give a bool field, in any case."""


def from_text(name: str, text: str, meta: Mapping[str, Any], source: str = '') -> Any:
    """The value of a text argument (``name:=text`` of a launch) for a field: a bool from
    :data:`TRUE_WORDS` / :data:`FALSE_WORDS`, a number in decimal, else the text stripped;
    then :func:`check_value`. A text refused is quoted as given (``got 'two', allowed an
    integer in [1, 4]``)."""
    kind, word = meta['kind'], text.strip()
    value: Any = word
    if kind == 'bool' and word.lower() in TRUE_WORDS + FALSE_WORDS:
        value = word.lower() in TRUE_WORDS
    elif kind == 'int' and _DECIMAL.fullmatch(word):
        value = int(word)
    elif kind == 'float':
        try:
            value = float(word)
        except ValueError:
            value = word
    try:
        return check_value(name, value, meta, source)
    except ConfigError:
        raise ConfigError(name, f'got {short_repr(text)}, allowed {describe_range(meta)}',
                          source) from None
