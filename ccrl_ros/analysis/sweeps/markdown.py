"""The one Markdown table of the reports (reproduction, tables, fit, beyond), and the number
formats the reproduction report writes in its tables and prose."""
from __future__ import annotations

import math
from typing import Sequence


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[str]],
                   align: str = '') -> list[str]:
    """The lines of a Markdown table; ``align`` one letter per column (r: right, else left)."""
    marks = ['---:' if align[i:i + 1] == 'r' else '---' for i in range(len(header))]
    out = ['| ' + ' | '.join(header) + ' |', '|' + '|'.join(marks) + '|']
    return out + ['| ' + ' | '.join(r) + ' |' for r in rows]


def table_block(header: Sequence[str], rows: Sequence[Sequence[str]],
                align: str = '') -> list[str]:
    """:func:`markdown_table` followed by the blank line that ends a Markdown block."""
    return markdown_table(header, rows, align) + ['']


def _missing(value: float | None) -> bool:
    return value is None or (isinstance(value, float) and math.isnan(value))


def pct(value: float | None, se: float | None = None) -> str:
    """A percentage with one decimal ('64.0 %'), '± se' when a positive standard error is
    given; '—' for a missing value (None or NaN)."""
    if value is None or _missing(value):
        return '—'
    text = f'{value:.1f} %'
    return text + f' ± {se:.1f}' if se is not None and se > 0 else text


def num(value: float | None, digits: int = 1) -> str:
    """A number with ``digits`` decimals; '—' for a missing value (None or NaN)."""
    if value is None or _missing(value):
        return '—'
    return f'{value:.{digits}f}'
