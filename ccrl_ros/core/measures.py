"""The measure table: every per-session measure as one :class:`Measure` record (pure numpy).

A record says the measure's name, dtype, labels, unit, how a session's value is made from its
episodes (``compute``, over :class:`SessionArrays`) and how sessions are summarised
(``summary``). :data:`MEASURES` is the table; :func:`compute_measures` computes all of it.
The reference (``SessionResult.measures``), the sweeps (``engine.sweep.batch_measures``: the
sessions files' columns and schema), the bag analysis (``analysis.runs.bag_report.
run_measures``), the per-combination analysis, the tables and the run report all read the
table at call time, so a test may add a record (``monkeypatch.setattr``). The
per-combination Score (eq. 8) is :mod:`ccrl_ros.analysis.sweeps.measures`. How to add a
measure: ``docs/architecture.md``.
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from functools import cached_property
from typing import Any, Callable, Sequence

import numpy as np

from ccrl_ros.core.selftests import MODE_GUIDED, MODE_REJECTED

DTYPES = {'bool': np.bool_, 'int32': np.int32}
"""A measure's dtype (the sessions files' column type) -> its numpy type."""
SUMMARIES = ('percent', 'mean', 'none')
"""How a combination's sessions are summarised: the % of sessions where the (bool) measure
holds, the mean over sessions, or not at all (kept per session only)."""


@dataclass(frozen=True)
class SessionArrays:
    """What every measure is computed from: per-episode arrays [S, E] (one session: [E]) and
    per-session values [S] (or one value for every session)."""

    steps: Any
    reached: Any
    mode: Any
    """The supervisor's mode of each episode (``core.selftests.MODE_*``)."""
    helped: Any
    """Steps executed on advice."""
    requests: Any
    """Steps on which the learner asked."""
    unavailable: Any
    """Requests the advisor could not answer."""
    per_step: Any
    """The method asks per step (``Method.per_step``): AR counts episodes with a request."""
    optimal_length: Any
    greedy_length: Any
    """Steps of the final greedy path to the goal (-1: it does not arrive)."""
    greedy_sp: Any
    """SP is ``sp_greedy`` (``sp_definition: greedy``), else ``sp_final``."""
    rejected_at: Any
    """First episode with advice refused (0: never)."""
    converged_at: Any
    """First episode of convergence (0: never)."""
    episode: Any = None
    """The episode number of each column (None: 1..E; a recording may lack some)."""

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:
            value = getattr(self, name)
            if name == 'episode' and value is None:
                value = np.arange(1, np.shape(self.steps)[-1] + 1)
            object.__setattr__(self, name, np.asarray(value))

    @cached_property
    def after_refusal(self) -> np.ndarray:
        """[.., E]: the episode comes after the first refused one (two measures read it)."""
        rejected = self.rejected_at[..., None]
        return (self.episode > rejected) & (rejected > 0)


NAME = re.compile(r'[a-z][a-z0-9_]*')


@dataclass(frozen=True)
class Measure:
    """One per-session measure: what every layer needs to compute, store and show it."""

    name: str
    """The key in every result (sessions-file column, measures.json key); lower_snake_case."""
    dtype: str
    """``bool`` or ``int32`` (:data:`DTYPES`)."""
    label: str
    """Short name: the tables' column, the run comparison, the notes ('SP', 'HS')."""
    text: str
    """What one session's value is: its label in the run report (report.html)."""
    unit: str
    """Unit of a session's value ('steps', 'episodes', 'episode number'; '' for bool)."""
    compute: Callable[[SessionArrays], Any]
    """A session's value from its episodes: arrays [S] (or 0-d for one session)."""
    summary: str = 'mean'
    """How sessions are summarised per combination and replication (:data:`SUMMARIES`)."""
    caption: str = ''
    """What a table's cell is, for the tables' legend (needed where ``in_tables``)."""
    in_tables: bool = False
    """A column of the sweep's tables.md and of the run comparison (needs a summary)."""
    stored: bool = True
    """A column of the sweep's sessions files (sessions.parquet, sessions.csv)."""

    def __post_init__(self) -> None:
        if not NAME.fullmatch(self.name):
            raise ValueError(f'Measure.name: got {self.name!r}, allowed lower_snake_case')
        if self.dtype not in DTYPES:
            raise ValueError(f'Measure.dtype of {self.name}: got {self.dtype!r}, allowed one '
                             f'of {", ".join(DTYPES)}')
        if self.summary not in SUMMARIES:
            raise ValueError(f'Measure.summary of {self.name}: got {self.summary!r}, allowed '
                             f'one of {", ".join(SUMMARIES)}')
        if self.summary == 'percent' and self.dtype != 'bool':
            raise ValueError(f'Measure.summary of {self.name}: percent needs dtype bool')
        if self.in_tables and (self.summary == 'none' or not self.caption):
            raise ValueError(f'Measure.in_tables of {self.name}: needs a summary and a caption')

    def value(self, arrays: SessionArrays) -> np.ndarray:
        """The measure of every session of ``arrays``, in its dtype."""
        return np.asarray(self.compute(arrays)).astype(DTYPES[self.dtype])

    def python(self, value: Any) -> bool | int:
        """One session's value as a plain Python value (JSON, tables)."""
        return bool(value) if self.dtype == 'bool' else int(value)

    @property
    def summary_label(self) -> str:
        """The label of a summarised value ('SP %', 'HS')."""
        return f'{self.label} %' if self.summary == 'percent' else self.label


def _sp_final(a: SessionArrays) -> np.ndarray:
    return a.reached[..., -1] & (a.steps[..., -1] == a.optimal_length)


def _sp_greedy(a: SessionArrays) -> np.ndarray:
    return a.greedy_length == a.optimal_length


def _last_helped(a: SessionArrays) -> np.ndarray:
    helped = a.helped > 0
    last = helped.shape[-1] - 1 - np.argmax(helped[..., ::-1], axis=-1)
    number = np.take_along_axis(np.broadcast_to(a.episode, helped.shape), last[..., None],
                                axis=-1)[..., 0]
    return np.where(helped.any(axis=-1), number, 0)


MEASURES: tuple[Measure, ...] = (
    Measure('sp', 'bool', 'SP', 'SP: reached the optimal solution', '',
            lambda a: np.where(a.greedy_sp, _sp_greedy(a), _sp_final(a)), summary='percent',
            caption='% of sessions reaching the optimum', in_tables=True),
    Measure('sp_final', 'bool', 'last episode optimal', 'last episode optimal', '', _sp_final,
            summary='none'),
    Measure('sp_greedy', 'bool', 'greedy path optimal', 'final greedy path optimal', '',
            _sp_greedy, summary='none'),
    Measure('hs', 'int32', 'HS', 'HS: helped steps (moves executed on advice)', 'steps',
            lambda a: a.helped.sum(axis=-1, dtype=np.int64),
            caption='mean helped steps per session', in_tables=True),
    Measure('ar', 'int32', 'AR',
            'AR: advice requests (guided episodes; IA: episodes with a request)', 'episodes',
            lambda a: np.where(a.per_step, (a.requests > 0).sum(axis=-1),
                               (a.mode == MODE_GUIDED).sum(axis=-1)),
            caption='mean advice requests (guided episodes; for IA, episodes with a request)',
            in_tables=True),
    Measure('requests', 'int32', 'requests', 'step-level advice requests', 'steps',
            lambda a: a.requests.sum(axis=-1, dtype=np.int64)),
    Measure('final_steps', 'int32', 'final episode steps', 'steps of the last episode', 'steps',
            lambda a: a.steps[..., -1]),
    Measure('greedy_length', 'int32', 'greedy path length',
            'final greedy path length (−1: does not reach the goal)', 'steps',
            lambda a: a.greedy_length, summary='none'),
    Measure('rejected_at', 'int32', 'rejected at', 'advice refused from episode (0: never)',
            'episode number', lambda a: a.rejected_at, summary='none'),
    Measure('converged_at', 'int32', 'converged at', 'converged from episode (0: never)',
            'episode number', lambda a: a.converged_at, summary='none'),
    Measure('guided_after', 'int32', 'guided after refusal',
            'episodes after the first refused one that ran guided (probes)', 'episodes',
            lambda a: ((a.mode == MODE_GUIDED) & a.after_refusal).sum(axis=-1),
            summary='none'),
    Measure('refused_after', 'int32', 'refused after refusal',
            'episodes after the first refused one that ran refused', 'episodes',
            lambda a: ((a.mode == MODE_REJECTED) & a.after_refusal).sum(axis=-1),
            summary='none'),
    Measure('last_helped', 'int32', 'last helped episode',
            'last episode with a helped step (0: none)', 'episode number', _last_helped,
            summary='none'),
    Measure('total_steps', 'int32', 'total steps', 'total steps', 'steps',
            lambda a: a.steps.sum(axis=-1, dtype=np.int64), summary='none', stored=False),
    Measure('unavailable', 'int32', 'unavailable advice',
            'requests the advisor could not answer (outside its view, declined, timed out)',
            'steps', lambda a: a.unavailable.sum(axis=-1, dtype=np.int64), summary='none',
            stored=False),
)
"""The table, in the order of the sessions files' measure columns (``docs/sweeps.md``)."""


def table() -> tuple[Measure, ...]:
    """The measure table as it is now (read at call time: a test may add a record)."""
    names = [m.name for m in MEASURES]
    if len(set(names)) != len(names):
        raise ValueError(f'MEASURES: a name twice in {", ".join(names)}')
    return MEASURES


def measure(name: str) -> Measure:
    """The record of ``name`` (KeyError naming the table's names)."""
    for m in table():
        if m.name == name:
            return m
    raise KeyError(f'{name!r}: not a measure; the table has {", ".join(names())}')


def names() -> tuple[str, ...]:
    """Every measure's name, in the table's order."""
    return tuple(m.name for m in table())


def stored() -> tuple[Measure, ...]:
    """The measures that are columns of the sessions files."""
    return tuple(m for m in table() if m.stored)


def summarised() -> tuple[Measure, ...]:
    """The measures summarised per combination (``summary`` other than ``none``)."""
    return tuple(m for m in table() if m.summary != 'none')


def in_tables() -> tuple[Measure, ...]:
    """The measures shown as columns of the tables and the run comparison."""
    return tuple(m for m in table() if m.in_tables)


def compute_measures(arrays: SessionArrays, which: Sequence[Measure] | None = None
                     ) -> dict[str, np.ndarray]:
    """Every measure of the table (or of ``which``) for the sessions of ``arrays``: arrays
    [S] in each measure's dtype, or 0-d for one session."""
    return {m.name: m.value(arrays) for m in (table() if which is None else which)}
