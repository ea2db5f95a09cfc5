"""What ``ccrl audit`` finds: its checks, its exit statuses, the departures and the result
(the report and the verdict line). No rclpy; docs/analysis.md, "The audit"."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ccrl_ros.analysis.runs.bag_episodes import ranges

CHECKS = ('consistency', 'configuration', 'supervisor decision', 'protocol', 'learner',
          'simulator transition', 'episode summary', 'final status')
EXIT_CONFORMS, EXIT_DEPARTS, EXIT_UNREADABLE, EXIT_PARTIAL = 0, 1, 2, 3
"""``ccrl audit``'s exit status: conforms (everything recorded and checked), departs from the
algorithm, the bag cannot be read (or holds no complete episode), conforms where checkable
(the bag misses messages; the report says which)."""
EXIT_CODES = f"""exit status:
  {EXIT_CONFORMS}  the run conforms to the algorithm (every episode recorded and checked)
  {EXIT_DEPARTS}  the run departs from the algorithm (the first place is reported)
  {EXIT_UNREADABLE}  the bag cannot be read, or holds no complete episode (one line on stderr)
  {EXIT_PARTIAL}  conforms where checkable: the bag misses messages (a recorder started late or
     was killed, a gap), and the report says exactly which episodes or messages"""


@dataclass
class Departure:
    """One place where the recording departs from the algorithm."""

    check: str
    """One of CHECKS."""
    message: str
    episode: int = 0
    step: int | None = None

    @property
    def where(self) -> str:
        if not self.episode:
            return 'the recording'
        if self.step is None:
            return f'episode {self.episode}'
        return f'episode {self.episode}, step {self.step}'

    def text(self) -> str:
        return f'{self.where} ({self.check}): {self.message}'


@dataclass
class AuditResult:
    path: Path
    departures: list[Departure] = field(default_factory=list)
    counts: dict[str, int] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    episodes: int = 0
    of_episodes: int = 0
    full: list[int] = field(default_factory=list)
    """Episodes every check ran on."""
    partly: dict[int, list[str]] = field(default_factory=dict)
    """Complete episodes some checks could not run on -> what was not checked."""
    missing: str = ''
    """What the bag lacks (RecordedRun.missing_text), '' if nothing."""
    q: Any = None
    """The learner's Q table after the session as the audit replayed it (rebuilt moves
    included); None if the bag does not tell it (a transition lost for good)."""

    @property
    def conforms(self) -> bool:
        """No departure (possibly only where checkable: see ``checked_all``)."""
        return not self.departures

    @property
    def checked_all(self) -> bool:
        """Every episode of the session recorded and every check run."""
        return not self.missing and not self.partly

    @property
    def exit_code(self) -> int:
        if self.departures:
            return EXIT_DEPARTS
        return EXIT_CONFORMS if self.checked_all else EXIT_PARTIAL

    def verdict(self) -> str:
        """The verdict without the path: ``conforms``, ``conforms on episodes 2-40; ...`` or
        the first departure."""
        if not self.conforms:
            return f'departs from the algorithm at {self.departures[0].text()}'
        if self.checked_all:
            return 'conforms'
        text = f'conforms on episodes {ranges(self.full + list(self.partly))}'
        if self.partly:
            reasons = list(dict.fromkeys(r for rs in self.partly.values() for r in rs))
            text += f' (episodes {ranges(self.partly)} in part: {"; ".join(reasons)})'
        return text + (f'; {self.missing}' if self.missing else '')

    def summary(self) -> str:
        """One line: the verdict."""
        if self.conforms and self.checked_all:
            return f'{self.path}: conforms to the algorithm ({self.episodes} episodes checked)'
        return f'{self.path}: {self.verdict()}'

    def report(self) -> str:
        lines = [self.summary()]
        for d in self.departures[1:]:
            lines.append(f'  also at {d.text()}')
        c = self.counts
        lines.append(
            f'  checked: {c.get("decisions", 0)} supervisor decisions, '
            f'{c.get("transitions", 0)} simulator transitions, {c.get("own_moves", 0)} own '
            f'moves and {c.get("advised_moves", 0)} advised moves of the learner, '
            f'{c.get("asks", 0)} advice-request tests, {c.get("summaries", 0)} episode '
            'summaries')
        lines += [f'  note: {n}' for n in self.notes]
        lines += [f'  warning: {w}' for w in self.warnings]
        return '\n'.join(lines)
