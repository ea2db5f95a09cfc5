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
from dataclasses import dataclass
from typing import Any, Iterator, Mapping, Sequence

from ccrl_ros.errors import ConfigError, short_repr
from ccrl_ros.yaml_input import yaml11_reading

KINDS = ('int', 'float', 'choice', 'bool', 'str', 'str_array')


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


_KEYS = ('doc', 'kind', 'lo', 'hi', 'lo_open', 'hi_open', 'inf_ok', 'choices', 'dynamic')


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


def check_value(name: str, value: Any, meta: Mapping[str, Any], source: str = '') -> Any:
    """Return ``value`` coerced to the field's type, or raise ConfigError naming the range.

    The one check of every value read from a file, a flag or a parameter: a number must lie
    in the field's range, inside which every computation is defined (see the fields)."""
    kind = meta['kind']
    given = value

    def bad() -> ConfigError:
        got = short_repr(given)
        if isinstance(given, str) and kind in ('int', 'float', 'bool'):
            why = yaml11_reading(given.strip())  # e.g. 1:30, 0x10, yes: text in YAML 1.2
            got += f' ({why})' if why else ''
        return ConfigError(name, f'got {got}, allowed {describe_range(meta)}', source)

    if kind == 'choice':
        if not isinstance(value, str) or value not in meta['choices']:
            raise bad()
        return value
    if kind == 'bool':
        if not isinstance(value, bool):
            raise bad()
        return value
    if kind == 'str':
        if not isinstance(value, str):
            raise bad()
        return value
    if kind == 'str_array':
        if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
            raise bad()
        return list(value)
    if isinstance(value, str) and meta.get('inf_ok') and value.strip().lower() in ('inf', '.inf'):
        value = math.inf
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise bad()
    if kind == 'int':
        if isinstance(value, float) and not value.is_integer():
            raise bad()
        value = int(value)
    else:
        try:
            value = float(value)
        except OverflowError:  # an integer beyond the largest float
            raise bad() from None
        if math.isnan(value):
            raise bad()
        if math.isinf(value):
            if meta.get('inf_ok') and value > 0:
                return value
            raise bad()
    lo, hi = meta['lo'], meta['hi']
    if lo is not None and (value < lo or (meta['lo_open'] and value == lo)):
        raise bad()
    if hi is not None and (value > hi or (meta['hi_open'] and value == hi)):
        raise bad()
    return value
