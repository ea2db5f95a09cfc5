"""The variation points of the algorithm, one record per variant, at layer 0 (below the core,
which runs them; config reads their names and fields): ``methods`` (``Method``: autonomous,
CCRL, IA, combined and the baselines) and ``advisor_models`` (``AdvisorModel``: softmax,
reliable, degrading, adversarial). docs/architecture.md's "How to add" lists say which files
a new one takes."""
from __future__ import annotations

from typing import Any, Sequence


def check_codes(records: Sequence[Any], what: str) -> None:
    """Each record's kernel ``code`` is its index in ``records`` and each ``name`` is unique:
    a ValueError naming the record otherwise. The compiled kernels branch on the code, so a
    record numbered like another would run as that one there, silently."""
    seen: set[str] = set()
    for index, record in enumerate(records):
        if record.code != index:
            raise ValueError(f'{what}.code of {record.name!r}: got {record.code}, expected '
                             f'{index} (its index in ALL)')
        if record.name in seen:
            raise ValueError(f'{what}.name: {record.name!r} twice in ALL')
        seen.add(record.name)
