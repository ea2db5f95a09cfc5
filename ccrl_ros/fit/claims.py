"""The fit's targets: every claim of :mod:`ccrl_ros.paper`, the sessions each needs, and how far
a measured value is from it.

A **cell** is one parameter combination the paper reports (world, view, method, tau, Lambda,
Omega, Psi; beta is the paper's per world). A **claim** is one published number (or bound, or
ranking) and the cells it is measured on. Kinds and distances (``distance``):

```
========== ==================================================== ============ ==============
kind       measured                                             distance d   reproduced
========== ==================================================== ============ ==============
sp         SP (%) of the cell, or the mean over the cells        |ours - paper| d <= tol_sp
           (a table's "All levels" row: the four tau)            points
hs         HS of the cell (mean over cells)                      |log ratio|  ratio <= 1.5
steps      the advisor alone: mean steps at tau (Fig. 1)         |log ratio|  ratio <= 1.1
optimal    the advisor alone: % of optimal episodes (Fig. 1)     points       d <= tol_sp
sp_at_most SP (%) that the paper bounds from above (Fig. 3's     max(0, ours  d <= tol_sp
           "very low" random advisor: below Fig. 4's 53 %)       - bound)
worst_tau  the tau of lowest SP among the cells (Fig. 4)         SP(paper's   d == 0
                                                                 tau) - min
best       the method with the best Score of a table block       0 or 1       d == 0
           (eq. 8 over a grid of parameters, ``best_method``)
========== ==================================================== ============ ==============
```

tol_sp = max(5, 2 sqrt(p (1 - p) / N + q (1 - q) / N)) points, with p the paper's and q our
proportion and N the paper's sessions behind the number (500 per cell): "within 2 standard
errors of the paper's sample size, or 5 points". At N = 500 the two standard errors of a
difference exceed 5 points for proportions between about 20 and 80 % (6.3 points at 50 %);
near 0 or 100 % the 5 points decide.

HS of 0 (no advice at all) is taken as 0.5 in the log ratio, so the distance stays finite.

The **total** of a rule set is the sum over claims of d / tol, each claim's distance in units of
its own tolerance (tol = tol_sp, log 1.5, log 1.1, 5 points for worst_tau, 1 for best): a claim
just reproduced adds 1, an exact one 0. Rankings (kind best) need a grid of every parameter
combination to normalise the Score, so the search screens without them and the confirmation
adds them (``ccrl_ros.fit.search``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from ccrl_ros import paper
from ccrl_ros.analysis.sweeps import measures
from ccrl_ros.records import methods

HS_RATIO = 1.5
"""HS is reproduced within this factor of the paper's."""
STEPS_RATIO = 1.1
"""Fig. 1's advisor steps are reproduced within this factor (the text's numbers are means of
the advisor alone, with little sampling error, so 1.5 would accept almost anything)."""
SP_POINTS = 5.0
"""SP is reproduced within this many points, or two standard errors if more."""
W1 = 0.5
"""Eq. 8's weight of SP in the tables' Score (III.G: equal weights)."""

GRID_LAMBDAS = (0.01, 0.05, 0.2, 0.3, 0.5, 0.9)
"""Lambda of the Score grid: the paper's range 0.01-0.9 with every value its tables name."""
GRID_OMEGAS = (1.0, 7.0)
"""Omega of the Score grid: the ends of the paper's range 1-7 (its tables name only these)."""
GRID_PSIS = (0.1, 0.3, 0.7, 1.0, 1.3)
"""Psi of the Score grid: the paper's range 0.1-1.5 with every value its tables name."""
FIG4_TAUS = (0.01, 0.1, 0.3, 0.9, 1.0)
"""The advisors of Fig. 4 we measure: the tables' levels and the novice 0.9 of III.B."""

_UNUSED = {'tau': 0.01, 'lam': 0.05, 'omega': 1.0, 'psi': 1.0}
"""What a method's unused parameters are set to in a cell (the config defaults)."""
USES = {name: methods.method(name).uses for name in methods.PAPER}


@dataclass(frozen=True, order=True)
class Cell:
    """One parameter combination: a group of sessions that share every setting but the seed."""

    world: str
    view: str
    method: str
    tau: float
    lam: float
    omega: float
    psi: float

    @classmethod
    def make(cls, method: str, world: str = 'I', view: str = 'full', **params: float | None
             ) -> 'Cell':
        """The canonical cell: parameters the method does not use take the defaults, and an
        autonomous cell has no view (its advisor is never asked), so equal sessions have one
        key."""
        used = USES[method]
        values = {}
        for name, default in _UNUSED.items():
            value = params.get(name)
            values[name] = float(value) if name in used and value is not None else default
        return cls(world=world, view='full' if not methods.method(method).asks else view,
                   method=method, **values)

    @property
    def key(self) -> str:
        parts = [self.world, self.view, self.method]
        for name in USES[self.method]:
            parts.append(f'{name}={getattr(self, name):g}')
        return '/'.join(parts)

    def mapping(self) -> dict[str, Any]:
        """The SessionConfig mapping of this cell (beta: the paper's for the world)."""
        return {'world': self.world,
                'learner': {'beta': paper.PAPER_CLAIMS[f'beta_{self.world}'].value},
                'advisor': {'tau': self.tau, 'view': self.view},
                'method': {'method': self.method, 'lam': self.lam, 'omega': self.omega,
                           'psi': self.psi}}


@dataclass(frozen=True)
class Claim:
    """One published number, bound or ranking, and what it is measured on."""

    id: str
    kind: str
    """sp, hs, steps, optimal, sp_at_most, worst_tau or best (module docstring)."""
    value: Any
    """The paper's value: a number; for worst_tau a tau; for best a frozenset of methods."""
    where: str
    cells: tuple[Cell, ...] = ()
    """sp, hs, sp_at_most: the cells averaged; worst_tau: one cell per tau."""
    tau: float = 0.0
    """steps, optimal: the advisor's temperature."""
    block: tuple[str, float | None] = ('', None)
    """best: the (view, tau) of the table block; tau None = All levels."""
    n: int = paper.SESSIONS_PER_CELL
    """The paper's sessions behind the number (for the SP tolerance)."""
    label: str = ''

    @property
    def ranking(self) -> bool:
        """Whether the claim needs the Score grid (kind best)."""
        return self.kind == 'best'


@dataclass(frozen=True)
class Targets:
    """A set of claims to fit (the paper's, or a planted variant's in the tests)."""

    claims: tuple[Claim, ...]
    grid_taus: tuple[float, ...] = paper.TABLE_TAUS
    grid_views: tuple[str, ...] = ('full', 'limited')
    grid_lambdas: tuple[float, ...] = GRID_LAMBDAS
    grid_omegas: tuple[float, ...] = GRID_OMEGAS
    grid_psis: tuple[float, ...] = GRID_PSIS
    fig1_world: str = 'I'

    def numeric(self) -> tuple[Claim, ...]:
        return tuple(c for c in self.claims if not c.ranking)

    def cells(self, rankings: bool = False) -> list[Cell]:
        """Every cell the claims need, sorted; with ``rankings`` also the Score grid."""
        out = {cell for c in self.claims for cell in c.cells}
        if rankings and any(c.ranking for c in self.claims):
            out |= set(self.grid_cells())
        return sorted(out)

    def fig1_taus(self) -> list[float]:
        return sorted({c.tau for c in self.claims if c.kind in ('steps', 'optimal')})

    def grid_cells(self) -> list[Cell]:
        """The Score grid of the rankings: every combination of the tables' methods at each
        grid tau and view (world I)."""
        out = []
        for view in self.grid_views:
            for tau in self.grid_taus:
                for combo in grid_combos(self):
                    out.append(Cell.make(combo[0], 'I', view, tau=tau, **dict(combo[1:])))
        return out


def grid_combos(targets: Targets) -> list[tuple]:
    """(method, (name, value), ...) of every Score-grid combination, tau aside."""
    out: list[tuple] = []
    for lam in targets.grid_lambdas:
        for omega in targets.grid_omegas:
            out.append(('ccrl', ('lam', lam), ('omega', omega)))
    for psi in targets.grid_psis:
        out.append(('ia', ('psi', psi)))
    for lam in targets.grid_lambdas:
        for omega in targets.grid_omegas:
            for psi in targets.grid_psis:
                out.append(('combined', ('lam', lam), ('omega', omega), ('psi', psi)))
    return out


def _row_cells(row: paper.PaperRow) -> tuple[Cell, ...]:
    taus = paper.TABLE_TAUS if row.tau is None else (row.tau,)
    return tuple(Cell.make(row.method, 'I', row.view, tau=tau, lam=row.lam, omega=row.omega,
                           psi=row.psi) for tau in taus)


def paper_targets() -> Targets:
    """Every claim of :mod:`ccrl_ros.paper` (module docstring of ccrl_ros.paper)."""
    p = paper.PAPER_CLAIMS
    claims: list[Claim] = []
    for w in ('I', 'II'):
        claims.append(Claim(f'auto_{w}', 'sp', p[f'auto_{w}'].value, p[f'auto_{w}'].where,
                            (Cell.make('autonomous', w),), label=f'autonomous SP, world {w}'))
    # The paper gives world II's expert SP without its Lambda and Omega: Table I's expert
    # CCRL parameters are assumed (world I's 99 % is that very row of Table I).
    expert_ii = paper.table_rows('full', 0.01)[0]
    claims.append(Claim('expert_II', 'sp', p['expert_II'].value,
                        p['expert_II'].where + f" (parameters of Table I's expert CCRL row, "
                        f'{expert_ii.params}, assumed)',
                        (Cell.make('ccrl', 'II', 'full', tau=0.01, lam=expert_ii.lam,
                                   omega=expert_ii.omega),),
                        label='expert CCRL SP, world II, full view'))
    for key, kind, tau, label in (
            ('fig1_expert_steps', 'steps', 0.01, 'Fig. 1: advisor alone, steps, τ = 0.01'),
            ('fig1_expert_optimal', 'optimal', 0.01, 'Fig. 1: advisor alone, % optimal, '
             'τ = 0.01'),
            ('fig1_random_steps', 'steps', 1.0, 'Fig. 1: advisor alone, steps, τ = 1'),
            ('fig1_random_optimal', 'optimal', 1.0, 'Fig. 1: advisor alone, % optimal, '
             'τ = 1')):
        claims.append(Claim(key, kind, p[key].value, p[key].where, tau=tau, label=label))
    lam = paper.FIG_LAMBDA

    def fig(tau: float, omega: float) -> Cell:
        return Cell.make('ccrl', 'I', 'limited', tau=tau, lam=lam, omega=omega)
    inf = math.inf
    claims.append(Claim('fig3_expert', 'sp', p['fig3_expert'].value, p['fig3_expert'].where,
                        (fig(0.01, inf),), label='Fig. 3 (no assessment): expert SP'))
    claims.append(Claim('fig3_random', 'sp_at_most', p['fig4_random'].value,
                        paper.FIG3_RANDOM_WHERE, (fig(1.0, inf),),
                        label="Fig. 3 (no assessment): random SP below Fig. 4's 53 %"))
    claims.append(Claim('fig4_expert', 'sp', p['fig4_expert'].value, p['fig4_expert'].where,
                        (fig(0.01, paper.FIG4_OMEGA),), label='Fig. 4 (Ω = 1): expert SP'))
    claims.append(Claim('fig4_random', 'sp', p['fig4_random'].value, p['fig4_random'].where,
                        (fig(1.0, paper.FIG4_OMEGA),), label='Fig. 4 (Ω = 1): random SP'))
    claims.append(Claim('fig4_worst_tau', 'worst_tau', p['fig4_worst_tau'].value,
                        p['fig4_worst_tau'].where,
                        tuple(fig(t, paper.FIG4_OMEGA) for t in FIG4_TAUS),
                        label='Fig. 4 (Ω = 1): the worst advisor'))
    for row in paper.PAPER_TABLES:
        cells = _row_cells(row)
        level = 'all' if row.tau is None else f'{row.tau:g}'
        base = f'{row.table[6:]}_{row.view}_{level}_{row.method}'
        name = f'{row.table}, τ {level}, {row.method} ({row.params})'
        claims.append(Claim(f'T{base}_sp', 'sp', float(row.sp), row.where + ': SP', cells,
                            n=paper.SESSIONS_PER_CELL * len(cells), label=name + ': SP'))
        claims.append(Claim(f'T{base}_hs', 'hs', float(row.hs), row.where + ': HS', cells,
                            label=name + ': HS'))
    for view, block_tau in paper.blocks():
        level = 'all' if block_tau is None else f'{block_tau:g}'
        table = 'Table I' if view == 'full' else 'Table II'
        where = 'All levels' if block_tau is None else f'tau = {block_tau:g}'
        claims.append(Claim(f'best_{view}_{level}', 'best', paper.best_methods(view, block_tau),
                            f'III.G, {table}, {where}: the highest printed Score',
                            block=(view, block_tau),
                            label=f'{table}, τ {level}: best Score'))
    return Targets(claims=tuple(claims))


# --- measured values and distances ------------------------------------------------------------

@dataclass(frozen=True)
class CellStats:
    """What a rule set gave in one cell: per replication the means of its sessions."""

    sp_final: tuple[float, ...]
    """% of sessions whose last episode was optimal, per replication."""
    sp_greedy: tuple[float, ...]
    """% of sessions whose final greedy path is optimal, per replication."""
    hs: tuple[float, ...]
    ar: tuple[float, ...]

    def sp(self, definition: str) -> tuple[float, ...]:
        return self.sp_greedy if definition == 'greedy' else self.sp_final

    def to_json(self) -> dict[str, list[float]]:
        return {'sp_final': list(self.sp_final), 'sp_greedy': list(self.sp_greedy),
                'hs': list(self.hs), 'ar': list(self.ar)}

    @classmethod
    def from_json(cls, data: Mapping[str, Sequence[float]]) -> 'CellStats':
        return cls(*(tuple(float(v) for v in data[k])
                     for k in ('sp_final', 'sp_greedy', 'hs', 'ar')))


@dataclass(frozen=True)
class Measured:
    """A rule set's measurements: cell statistics and the advisor alone (Fig. 1)."""

    cells: Mapping[str, CellStats]
    """Cell key -> statistics."""
    fig1: Mapping[float, tuple[float, float]]
    """tau -> (mean steps, % optimal episodes) of the advisor alone."""
    sp_definition: str = 'final_episode'


def _mean(values: Sequence[float]) -> float:
    return sum(values) / len(values)


def _se(values: Sequence[float]) -> float:
    """Standard error of the mean over replications (nan with one)."""
    n = len(values)
    if n < 2:
        return math.nan
    m = _mean(values)
    return math.sqrt(sum((v - m) ** 2 for v in values) / (n - 1) / n)


@dataclass(frozen=True)
class Outcome:
    """One claim against one rule set's measurements."""

    claim: Claim
    ours: Any
    """Our value (a number; for worst_tau a tau; for best a method)."""
    se: float
    """Standard error of ours over replications (nan where it does not apply)."""
    distance: float
    tolerance: float
    reproduced: bool

    @property
    def normalised(self) -> float:
        return self.distance / self.tolerance


def sp_tolerance(paper_pct: float, ours_pct: float, n: int) -> float:
    """Points within which an SP is reproduced (module docstring)."""
    p, q = paper_pct / 100.0, min(1.0, max(0.0, ours_pct / 100.0))
    two_se = 200.0 * math.sqrt(p * (1.0 - p) / n + q * (1.0 - q) / n)
    return max(SP_POINTS, two_se)


def _cell_sp(measured: Measured, cells: Sequence[Cell]) -> tuple[float, float]:
    """Mean SP over the cells and its standard error over replications."""
    per_cell = [measured.cells[c.key].sp(measured.sp_definition) for c in cells]
    reps = [_mean([pc[r] for pc in per_cell]) for r in range(len(per_cell[0]))]
    return _mean(reps), _se(reps)


def _cell_hs(measured: Measured, cells: Sequence[Cell]) -> tuple[float, float]:
    per_cell = [measured.cells[c.key].hs for c in cells]
    reps = [_mean([pc[r] for pc in per_cell]) for r in range(len(per_cell[0]))]
    return _mean(reps), _se(reps)


def _log_ratio(ours: float, theirs: float) -> float:
    return abs(math.log(max(ours, 0.5) / max(theirs, 0.5)))


def evaluate(claim: Claim, measured: Measured, targets: Targets | None = None) -> Outcome:
    """The claim's outcome under ``measured`` (module docstring)."""
    kind = claim.kind
    if kind in ('sp', 'sp_at_most'):
        ours, se = _cell_sp(measured, claim.cells)
        tol = sp_tolerance(claim.value, ours, claim.n)
        d = abs(ours - claim.value) if kind == 'sp' else max(0.0, ours - claim.value)
        return Outcome(claim, ours, se, d, tol, d <= tol)
    if kind == 'hs':
        ours, se = _cell_hs(measured, claim.cells)
        tol = math.log(HS_RATIO)
        d = _log_ratio(ours, claim.value)
        return Outcome(claim, ours, se, d, tol, d <= tol + 1e-12)
    if kind == 'steps':
        ours = measured.fig1[claim.tau][0]
        tol = math.log(STEPS_RATIO)
        d = _log_ratio(ours, claim.value)
        return Outcome(claim, ours, math.nan, d, tol, d <= tol + 1e-12)
    if kind == 'optimal':
        ours = measured.fig1[claim.tau][1]
        tol = sp_tolerance(claim.value, ours, claim.n)
        d = abs(ours - claim.value)
        return Outcome(claim, ours, math.nan, d, tol, d <= tol)
    if kind == 'worst_tau':
        sps = {c.tau: _cell_sp(measured, (c,))[0] for c in claim.cells}
        worst = min(sps, key=lambda t: (sps[t], t))
        d = sps[claim.value] - sps[worst]
        return Outcome(claim, worst, math.nan, d, SP_POINTS, worst == claim.value)
    if kind == 'best':
        if targets is None:
            raise ValueError('a ranking claim needs the targets (its Score grid)')
        method = best_method(targets, measured, *claim.block)
        hit = method in claim.value
        return Outcome(claim, method, math.nan, 0.0 if hit else 1.0, 1.0, hit)
    raise ValueError(f'claim {claim.id}: unknown kind {kind!r}')


def _combo_cells(targets: Targets, combo: tuple, view: str, taus: Sequence[float]
                 ) -> list[Cell]:
    return [Cell.make(combo[0], 'I', view, tau=t, **dict(combo[1:])) for t in taus]


def best_method(targets: Targets, measured: Measured, view: str, tau: float | None) -> str:
    """The method whose best combination has the block's highest Score (eq. 8, W1 = 0.5).

    As in the paper (III.G): at one tau, SP and HS are normalised by their minimum and
    maximum over every grid combination of the three methods (``Targets.grid_combos``); for
    'All levels' a combination's Score is the mean of its Scores over the grid's taus. Each
    method is represented by its best-scoring combination. Ties go to the method named first
    of ccrl, ia, combined.
    """
    taus = targets.grid_taus if tau is None else (tau,)
    combos = grid_combos(targets)
    scores = np.zeros(len(combos))
    for t in taus:
        stats = [measured.cells[_combo_cells(targets, combo, view, (t,))[0].key]
                 for combo in combos]
        sp = np.array([_mean(s.sp(measured.sp_definition)) for s in stats])
        hs = np.array([_mean(s.hs) for s in stats])
        scores += measures.score(sp, hs, sp.min(), sp.max(), hs.min(), hs.max(), W1) / len(taus)
    best: dict[str, float] = {}
    for combo, value in zip(combos, scores):
        best[combo[0]] = max(best.get(combo[0], -math.inf), value)
    return max(paper.TABLE_METHODS, key=lambda m: (best[m], -paper.TABLE_METHODS.index(m)))


def outcomes(targets: Targets, measured: Measured, rankings: bool = False) -> list[Outcome]:
    """Every claim's outcome (the rankings only with ``rankings``: they need the grid)."""
    return [evaluate(c, measured, targets) for c in targets.claims
            if rankings or not c.ranking]


def total(results: Sequence[Outcome]) -> float:
    """The fit's total: the sum of the claims' distances in units of their tolerances."""
    return float(sum(o.normalised for o in results))
