"""The one Markdown table of the reports (reproduction, tables, fit, beyond)."""
from __future__ import annotations

from typing import Sequence


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[str]],
                   align: str = '') -> list[str]:
    """The lines of a Markdown table; ``align`` one letter per column (r: right, else left)."""
    marks = ['---:' if align[i:i + 1] == 'r' else '---' for i in range(len(header))]
    out = ['| ' + ' | '.join(header) + ' |', '|' + '|'.join(marks) + '|']
    return out + ['| ' + ' | '.join(r) + ' |' for r in rows]
