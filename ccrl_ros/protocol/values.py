"""How numbers travel as text in ``diagnostic_msgs/KeyValue``, and the lenient readers."""
from __future__ import annotations

import math
from typing import Any, Iterable, Mapping


# --- KeyValue text --------------------------------------------------------------------------

def kv_text(value: Any) -> str:
    """A KeyValue value: ints as digits, floats round-trip exact (repr), bools lower-case."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return repr(value)
    return str(value)


def kv_bool(value: str) -> bool:
    """A KeyValue bool, as the nodes read it: ``true``, ``1`` or ``yes`` (any case)."""
    return value.strip().lower() in ('true', '1', 'yes')


def join_numbers(values: Iterable[Any]) -> str:
    """``'1,0'``: numbers as one KeyValue value (floats repr-exact)."""
    return ','.join(kv_text(v) for v in values)


def get_int(values: Mapping[str, str], key: str, default: Any = 0) -> Any:
    """``values[key]`` as an int; ``default`` if missing or unreadable (the analysis reads
    recorded messages leniently: a bad value is a finding, not a crash)."""
    try:
        return int(values[key])
    except (KeyError, ValueError):
        return default


def get_float(values: Mapping[str, str], key: str) -> float:
    """``values[key]`` as a float; NaN if missing or unreadable."""
    try:
        return float(values[key])
    except (KeyError, ValueError):
        return math.nan


def get_bool(values: Mapping[str, str], key: str) -> bool:
    """``values[key]`` as a bool (:func:`kv_bool`); false if missing."""
    return kv_bool(values.get(key, ''))


__all__ = ['kv_text', 'kv_bool', 'join_numbers', 'get_int', 'get_float', 'get_bool']
