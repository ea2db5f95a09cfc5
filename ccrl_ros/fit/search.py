"""The search for the rule set under which the paper's numbers come out.

Stages (each rule set is measured once; ``.store`` keeps every measurement, so a rerun
replays the stages from the store and continues where the last run stopped):

1. **default**: today's rules, screened.
2. **singles**: every option of every dimension alone (``.space.DIMENSIONS``).
3. **pairs**: every pair of the ``pairs_of`` best single options (by total, from different
   dimensions); **triples**: every triple of the ``triples_of`` best.
4. **descent**: coordinate descent from the best set so far: for each dimension in turn, the
   set with each of its options (and with its default) is measured, and the best replaces the
   current set if it lowers the total by more than ``min_gain`` -- or if it drops an option
   at a cost of at most ``min_gain`` (so an option whose gain is within the screening noise
   does not stay); passes repeat until one changes nothing (at most ``passes``).
5. **confirm**: the finalists -- the best set found, then the best single option, then the
   best pair, ... while distinct, ``finalists`` in all -- and the default, at the paper's size
   (5 x 100 sessions per cell, standard errors over the replications), with the rankings of
   Tables I/II from a Score grid (``grid`` size per grid cell).

Screening uses the claims without rankings (``.claims.Targets.numeric``) at the
``screen`` size; the ranking is by the total (``.claims.total``), ties to more claims
reproduced, then to fewer changes. The final order is by the confirmed total over every claim.
Two sets whose screening outcomes are identical (the same sessions under other names, e.g. an
option that changes nothing in the presence of another) count as one.

``ccrl fit`` (``cli/fit.py``; ``fit/options.py``, ``check_options``) checks every option first, as
``ccrl sweep`` does, each refusal one line naming the option and what is allowed: ``--seed`` in
the session seed's range; ``--min-gain`` a finite number >= 0; ``--passes`` 1-100 (the descent
ends earlier once a pass changes nothing; 0 would skip it); ``--dimensions`` ``all`` or known,
distinct names (an empty list or item is refused); ``--pairs-of`` and ``--triples-of`` at most the
number of options of the dimensions searched (more pairs or triples do not exist); ``--finalists``
0-20 (each is a run at the confirmation size); ``--doc`` an existing, writable UTF-8 file (the
section is spliced into it after the run: a typo must not cost the run, and must not create a
new file); ``--out`` a folder or a path where one can be made; ``--resume`` not with ``--force``,
and only where a fit was started (``manifest.json`` or ``measured.jsonl``).
"""
from __future__ import annotations

import itertools
import json
import os
import sys
import time
from dataclasses import dataclass, field
from typing import Callable, Sequence

from ccrl_ros.fit import claims as cl
from ccrl_ros.fit.evaluate import PAPER_SIZE, Size, Timer, measure_cells, measure_fig1
from ccrl_ros.fit.space import DIMENSIONS, Option, RuleSet, run_key
from ccrl_ros.fit.store import Store


@dataclass(frozen=True)
class Settings:
    """How big and how wide the search is."""

    screen: Size = Size(1, 100)
    confirm: Size = PAPER_SIZE
    grid: Size = Size(1, 50)
    pairs_of: int = 8
    triples_of: int = 5
    finalists: int = 3
    passes: int = 2
    min_gain: float = 2.0
    """Descent: the total a change must gain (or may lose, when it drops an option)."""
    dimensions: tuple[str, ...] = tuple(DIMENSIONS)
    engine: str = 'numba'

    def options(self) -> list[Option]:
        return [o for d in self.dimensions for o in DIMENSIONS[d]]


@dataclass
class Scored:
    """A rule set's outcomes at one size."""

    rules: RuleSet
    stage: str
    outcomes: list[cl.Outcome]

    @property
    def total(self) -> float:
        return cl.total(self.outcomes)

    @property
    def reproduced(self) -> int:
        return sum(o.reproduced for o in self.outcomes)

    @property
    def order(self) -> tuple[float, int, int, str]:
        return (round(self.total, 9), -self.reproduced, len(self.rules.options),
                self.rules.label)


@dataclass
class Result:
    """What a fit found."""

    settings: Settings
    screened: list[Scored]
    """Every rule set screened, in the order measured."""
    confirmed: list[Scored]
    """The finalists and the default at the paper's size, best first."""
    stages: dict[str, list[str]] = field(default_factory=dict)
    """Stage -> labels of the rule sets it measured."""
    seconds: float = 0.0
    """Wall time of this run (measurements read back from the store cost nothing)."""
    steps: int = 0
    """Agent steps of every measurement in the store."""
    measured_seconds: float = 0.0
    """Wall time of every measurement in the store (all runs of this fit)."""
    loads: list[float] = field(default_factory=list)
    """The 1-minute load average at the end of each measurement in the store."""

    @property
    def default(self) -> Scored:
        return next(s for s in self.confirmed if not s.rules.options)

    @property
    def best(self) -> Scored:
        return self.confirmed[0]


class Fit:
    """A search over rule sets for the targets (module docstring)."""

    def __init__(self, targets: cl.Targets, settings: Settings, store: Store,
                 log: Callable[[str], None] | None = None) -> None:
        self.targets = targets
        self.settings = settings
        self.store = store
        self.log = log or (lambda line: print(line, file=sys.stderr, flush=True))
        self.screened: dict[str, Scored] = {}
        self.order: list[str] = []
        self.stages: dict[str, list[str]] = {}
        self.descended: Scored | None = None
        """Where the coordinate descent ended."""

    # --- measurements ---------------------------------------------------------------------

    def measured(self, rules: RuleSet, size: Size, cells: Sequence[cl.Cell]) -> cl.Measured:
        """The rule set's statistics of ``cells`` at ``size`` and its Fig. 1 points, measuring
        what the store lacks."""
        run = run_key(rules)
        missing = self.store.missing(run, size.key, [c.key for c in cells])
        if missing:
            todo = [c for c in cells if c.key in set(missing)]
            with Timer() as t:
                stats, steps = measure_cells(todo, rules, size, self.settings.engine)
            self.store.add_cells(run, size.key, rules.to_json(), stats, steps, t.seconds)
        fig1 = {}
        taus = self.targets.fig1_taus()
        if taus:
            env = _fig1_key(rules, self.targets.fig1_world)
            if any((env, t) not in self.store.fig1 for t in taus):
                with Timer() as t:
                    values = measure_fig1(rules, taus, self.targets.fig1_world)
                self.store.add_fig1(env, values, t.seconds)
            fig1 = {t: self.store.fig1[(env, t)] for t in taus}
        have = self.store.get(run, size.key)
        return cl.Measured(cells={c.key: have[c.key] for c in cells}, fig1=fig1,
                           sp_definition=rules.sp_definition)

    def screen(self, rules: RuleSet, stage: str) -> Scored:
        """The rule set's numeric claims at the screening size (once per rule set)."""
        label = rules.label
        self.stages.setdefault(stage, [])
        if label not in self.stages[stage]:
            self.stages[stage].append(label)
        if label in self.screened:
            return self.screened[label]
        t0 = time.perf_counter()
        measured = self.measured(rules, self.settings.screen, self.targets.cells())
        scored = Scored(rules, stage, cl.outcomes(self.targets, measured))
        self.screened[label] = scored
        self.order.append(label)
        self.log(f'fit: {stage:8s} {scored.total:8.2f} total, {scored.reproduced:3d}/'
                 f'{len(scored.outcomes)} reproduced  {label}  '
                 f'({time.perf_counter() - t0:.1f} s)')
        return scored

    def confirm(self, rules: RuleSet) -> Scored:
        """Every claim at the paper's size, the rankings from the Score grid."""
        t0 = time.perf_counter()
        measured = self.measured(rules, self.settings.confirm, self.targets.cells())
        results = cl.outcomes(self.targets, measured)
        if any(c.ranking for c in self.targets.claims):
            grid = self.measured(rules, self.settings.grid, self.targets.grid_cells())
            results += [cl.evaluate(c, grid, self.targets) for c in self.targets.claims
                        if c.ranking]
        by_id = {o.claim.id: o for o in results}
        scored = Scored(rules, 'confirm', [by_id[c.id] for c in self.targets.claims])
        self.log(f'fit: confirm  {scored.total:8.2f} total, {scored.reproduced:3d}/'
                 f'{len(scored.outcomes)} reproduced  {rules.label}  '
                 f'({time.perf_counter() - t0:.1f} s)')
        return scored

    # --- the stages -------------------------------------------------------------------------

    def best_screened(self, n: int = 1, exclude: Sequence[str] = ()) -> list[Scored]:
        ranked = sorted((s for s in self.screened.values() if s.rules.label not in exclude),
                        key=lambda s: s.order)
        return ranked[:n]

    def finalists(self, default: Scored, best: Scored) -> list[RuleSet]:
        """The sets to confirm (module docstring, stage 5), distinct from the default and from
        each other by their screening outcomes."""
        ranked = sorted(self.screened.values(), key=lambda x: x.order)
        candidates = [best] + [next((x for x in ranked if len(x.rules.options) == n), None)
                               for n in range(1, 1 + max(len(x.rules.options) for x in ranked))]
        candidates += ranked
        chosen: list[Scored] = []
        for x in candidates:
            if len(chosen) >= self.settings.finalists:
                break
            if x is None or not x.rules.options or _same_outcomes(x, default):
                continue
            if any(_same_outcomes(x, c) for c in chosen):
                continue
            chosen.append(x)
        return [x.rules for x in chosen]

    def run(self) -> Result:
        t0 = time.perf_counter()
        s = self.settings
        default = self.screen(RuleSet(), 'default')
        singles = [self.screen(RuleSet((o,)), 'singles') for o in s.options()]
        ranked = [x.rules.options[0] for x in sorted(singles, key=lambda x: x.order)]
        for a, b in itertools.combinations(ranked[:s.pairs_of], 2):
            if a.dimension != b.dimension:
                self.screen(RuleSet((a, b)), 'pairs')
        for trio in itertools.combinations(ranked[:s.triples_of], 3):
            if len({o.dimension for o in trio}) == 3:
                self.screen(RuleSet(trio), 'triples')
        current = self.best_screened()[0]
        for p in range(s.passes):
            changed = False
            for dim in s.dimensions:
                tried = [self.screen(current.rules.with_option(o), f'descent{p + 1}')
                         for o in DIMENSIONS[dim]]
                without = self.screen(current.rules.with_option(None, dim), f'descent{p + 1}')
                step = _step(current, tried + [without], without, s.min_gain)
                if step is not current:
                    current, changed = step, True
            if not changed:
                break
        self.descended = current
        finalists = self.finalists(default, current)
        confirmed = [self.confirm(r) for r in finalists + [default.rules]]
        confirmed.sort(key=lambda x: x.order)
        return Result(settings=s, screened=[self.screened[k] for k in self.order],
                      confirmed=confirmed, stages=self.stages,
                      seconds=time.perf_counter() - t0, steps=self.store.steps,
                      measured_seconds=self.store.seconds, loads=list(self.store.loads))


def _step(current: Scored, tried: Sequence[Scored], without: Scored, min_gain: float
          ) -> Scored:
    """One descent step in one dimension (module docstring, stage 4): the best of ``tried`` if
    it gains more than ``min_gain``, else the set without the dimension's option if that costs
    at most ``min_gain``, else ``current``."""
    best = min(tried, key=lambda x: x.order)
    if best.rules != current.rules and current.total - best.total > min_gain:
        return best
    if (len(without.rules.options) < len(current.rules.options)
            and without.total - current.total <= min_gain):
        return without
    return current


def _same_outcomes(a: Scored, b: Scored) -> bool:
    return [o.ours for o in a.outcomes] == [o.ours for o in b.outcomes]


def _fig1_key(rules: RuleSet, world: str) -> str:
    over = rules.session_overrides()
    env = over.get('env', {})
    gamma = over.get('advisor', {}).get('gamma')
    return json.dumps({'world': world, 'env': env, 'advisor_gamma': gamma}, sort_keys=True)


def result_json(result: Result) -> dict:
    """The result as plain data (DIR/fit.json)."""
    def scored(x: Scored) -> dict:
        return {'rules': x.rules.to_json(), 'label': x.rules.label, 'stage': x.stage,
                'total': x.total, 'reproduced': x.reproduced, 'claims': len(x.outcomes),
                'outcomes': [{'id': o.claim.id, 'paper': _plain(o.claim.value),
                              'ours': _plain(o.ours), 'se': o.se, 'distance': o.distance,
                              'tolerance': o.tolerance, 'reproduced': o.reproduced}
                             for o in x.outcomes]}
    s = result.settings
    return {'settings': {'screen': s.screen.key, 'confirm': s.confirm.key, 'grid': s.grid.key,
                         'pairs_of': s.pairs_of, 'triples_of': s.triples_of,
                         'finalists': s.finalists, 'passes': s.passes, 'min_gain': s.min_gain,
                         'dimensions': list(s.dimensions)},
            'stages': result.stages, 'seconds': result.seconds, 'steps': result.steps,
            'measured_seconds': result.measured_seconds, 'loads': result.loads,
            'confirmed': [scored(x) for x in result.confirmed],
            'screened': [scored(x) for x in result.screened]}


def _plain(value: object) -> object:
    if isinstance(value, frozenset):
        return sorted(value)
    return value


def write_json(result: Result, out_dir: str) -> str:
    path = os.path.join(out_dir, 'fit.json')
    with open(path + '.tmp', 'w', encoding='utf-8') as fh:
        json.dump(result_json(result), fh, indent=1, default=str)
    os.replace(path + '.tmp', path)
    return path
