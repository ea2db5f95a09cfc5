"""What suits this advisor: the method and Λ, Ω, Ψ that work best with an advisor of the
recorded skill, found with the engine and scored with the paper's measures.

For one advisor of a recorded run (its skill from
``ccrl_ros.analysis.runs.advisor_session``), sessions of the recorded world, rules, learner and
session length are run by the engine (``ccrl_ros.engine.batch.run_batch``) with a
simulated advisor of that skill -- softmax at tau^ and at the ends of its 95 % interval (the
"skill points"); ``model='best'`` uses the best-fitting model instead (reliable: rho^ and
its interval; adversarial: rho^ and its interval at tau^; degrading: its two estimates) --
for every combination of the grid (default: the paper's, ``config/sweeps/paper.yaml``:
CCRL Λ x Ω, IA Ψ, combined Λ x Ω x Ψ; 455 combinations) and for the session's own
combination. Per skill point SP (% of sessions), HS and the Score of eq. 8
(``ccrl_ros.analysis.sweeps.measures.score``, normalised over the grid at that point, as the
paper's tables are per advisor skill: over every combination measured at that point) are
computed.

Two stages, so that the pick is not the luckiest of 455 small samples: every combination
gets ``sessions`` sessions per skill point; the ``finalists`` best by Score at tau^ (and the
two best of each method, the best by mean Score over the points and by SP) get ``confirm``
fresh sessions (other seeds: the second replication of ``ccrl_ros.core.rng.session_seed``
of ``seed``) per point, and the picks come from those. Stage two's Scores are normalised
over stage one's means of the whole grid and the finalists' fresh means together.

Run time: (455 x sessions + (finalists + 1 + about 7) x confirm) x points sessions; the
defaults (8, 100, 12, 3 points) are 16 000-17 000 sessions of 200 episodes: 15-40 s on the
2-core machine at load 7-8 (measured: docs/choices.md, "Knowing the advisor").
``sessions=0`` skips the match.

Layering: this module imports the engine and the analysis and neither imports it.
"""
from __future__ import annotations

import dataclasses
import math
import os
import time
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from ccrl_ros.analysis.sweeps import measures as paper_measures
from ccrl_ros.analysis.advisor.advisor_fit import Estimate, SkillEstimate
from ccrl_ros.analysis.sweeps.labels import params_text
from ccrl_ros.analysis.sweeps.tables import METHOD_LABELS
from ccrl_ros.config import AdvisorConfig, MethodConfig, SessionConfig, check_value
from ccrl_ros.core import rng
from ccrl_ros.records import advisor_models, methods
from ccrl_ros.core.world import GridWorld
from ccrl_ros.engine.batch import ENGINES, WorldCache, run_batch
from ccrl_ros.engine.sweep import batch_measures, read_sweep_file
from ccrl_ros.errors import ConfigError
from ccrl_ros.resources import config_path

GRID_METHODS = ('ccrl', 'ia', 'combined')
MODELS = ('softmax', 'best')
CHUNK = 4000
"""Sessions per engine batch (bounds the memory of the per-episode arrays)."""


@dataclass(frozen=True)
class MatchOptions:
    """The size of the search (see the module docstring for the run time)."""

    sessions: int = 8
    """Stage one: sessions per combination and skill point (0: no match)."""
    confirm: int = 100
    """Stage two: sessions per finalist and skill point."""
    finalists: int = 12
    """Stage two's combinations picked by Score at tau^ (besides each method's best two)."""
    seed: int = 0
    """Base seed of the sessions (common random numbers across combinations)."""
    w1: float = 0.5
    """W1 of eq. 8 (W2 = 1 - W1)."""
    model: str = 'softmax'
    """softmax: the advisor at tau^ and its interval; best: the best-fitting model."""
    grid: str = ''
    """A sweep file whose lam, omega and psi lists make the grid ('' = the paper's)."""
    engine: str = 'numba'
    """The engine of the sessions (``engine.batch.ENGINES``)."""

    def __post_init__(self) -> None:
        for name, lo, hi in (('sessions', 0, 100000), ('confirm', 1, 100000),
                             ('finalists', 1, 1000), ('seed', 0, 2 ** 62)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
                raise ConfigError(f'match_{name}', f'got {value!r}, allowed an integer in '
                                  f'[{lo}, {hi}]')
        paper_measures.check_weight(self.w1)
        if self.engine not in ENGINES:
            raise ConfigError('match_engine', f'got {self.engine!r}, allowed one of '
                              + ', '.join(ENGINES))
        if self.model not in MODELS:
            raise ConfigError('match_model', f'got {self.model!r}, allowed one of '
                              + ', '.join(MODELS))


@dataclass(frozen=True)
class Combo:
    """A method and the thresholds it uses (None where unused)."""

    method: str
    lam: float | None = None
    omega: float | None = None
    psi: float | None = None

    @classmethod
    def of(cls, m: MethodConfig) -> 'Combo':
        uses = methods.method(m.method).uses
        return cls(m.method, m.lam if 'lam' in uses else None,
                   m.omega if 'omega' in uses else None, m.psi if 'psi' in uses else None)

    def method_config(self, base: MethodConfig) -> MethodConfig:
        changes: dict[str, Any] = {'method': self.method}
        for name in ('lam', 'omega', 'psi'):
            if getattr(self, name) is not None:
                changes[name] = getattr(self, name)
        return dataclasses.replace(base, **changes)

    @property
    def params(self) -> str:
        nan = math.nan
        return params_text({'lam': nan if self.lam is None else self.lam,
                            'omega': nan if self.omega is None else self.omega,
                            'psi': nan if self.psi is None else self.psi}, show_beta=False)

    def text(self) -> str:
        label = METHOD_LABELS.get(self.method, self.method)
        return label if self.params == '—' else f'{label} with {self.params}'

    def as_dict(self) -> dict[str, Any]:
        return {'method': self.method, 'lam': self.lam, 'omega': self.omega, 'psi': self.psi,
                'parameters': self.params, 'text': self.text()}


def grid_combos(path: str = '') -> list[Combo]:
    """CCRL Λ x Ω, IA Ψ and combined Λ x Ω x Ψ from a sweep file (default: the paper's)."""
    path = path or os.path.join(config_path('sweeps'), 'paper.yaml')
    data = read_sweep_file(path)
    meta = {f.name: f.metadata for f in dataclasses.fields(MethodConfig)}
    values: dict[str, list[float]] = {}
    for key in ('lam', 'omega', 'psi'):
        raw = data.get(key)
        if not isinstance(raw, list) or not raw:
            raise ConfigError(key, 'expected a non-empty list in the grid file', path)
        values[key] = [check_value(key, v, meta[key], path) for v in raw]
    out = [Combo('ccrl', lam=a, omega=o) for a in values['lam'] for o in values['omega']]
    out += [Combo('ia', psi=p) for p in values['psi']]
    out += [Combo('combined', lam=a, omega=o, psi=p) for a in values['lam']
            for o in values['omega'] for p in values['psi']]
    return out


class _RecordedWorld(WorldCache):
    """The engine's world cache, serving the world the bag recorded for every name."""

    def __init__(self, world: GridWorld) -> None:
        super().__init__()
        self._recorded = world

    def world(self, name: str) -> GridWorld:
        return self._recorded


@dataclass(frozen=True)
class SkillPoint:
    label: str
    advisor: AdvisorConfig

    @property
    def text(self) -> str:
        """The advisor in a phrase (its model's ``AdvisorModel.text``)."""
        a = self.advisor
        model = advisor_models.model(a.model)
        return model.text.format(**{name: getattr(a, name) for name in model.uses})

    def as_dict(self) -> dict[str, Any]:
        """The point in match.json: its label, its phrase, the model, every model parameter
        (``advisor_models.FIELDS``, so a new model's own parameter is written too) and the
        view."""
        fields = ('model', *advisor_models.FIELDS, 'view')
        return {'label': self.label, 'advisor': self.text,
                **{k: getattr(self.advisor, k) for k in fields}}


def _ends(est: Estimate) -> list[tuple[str, float]]:
    pts = [('estimate', est.value)]
    for label, x in (('interval low', est.low), ('interval high', est.high)):
        if all(abs(x - y) > 1e-12 * max(1.0, abs(y)) for _, y in pts):
            pts.append((label, x))
    return pts


def skill_points(estimate: SkillEstimate, view: str, gamma: float, model: str = 'softmax'
                 ) -> list[SkillPoint]:
    """The advisors to simulate: the estimate and the ends of the interval of the model's
    ``AdvisorModel.spans`` parameter (the others at their estimate)."""
    name = estimate.best if model == 'best' else 'softmax'
    fit = estimate.fits[name]
    record = advisor_models.model(name)
    point: dict[str, Any] = {p.field: fit.params[p.name].value for p in record.fit}
    base = AdvisorConfig(view=view, gamma=gamma, model=name)
    if record.spans is None:
        return [SkillPoint('estimate', dataclasses.replace(base, **point))]
    span = next(p for p in record.fit if p.name == record.spans)
    return [SkillPoint(lb, dataclasses.replace(base, **{**point, span.field: x}))
            for lb, x in _ends(fit.params[span.name])]


def evaluate(base: SessionConfig, world: GridWorld, combos: Sequence[Combo],
             points: Sequence[SkillPoint], sessions: int, replication: int, seed: int,
             engine: str = 'numba') -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """(SP %, mean HS, mean AR) [combo, point] of ``sessions`` sessions each of ``engine``,
    and the number of agent steps run."""
    seeds = [rng.session_seed(seed, replication, s) for s in range(sessions)]
    cache = _RecordedWorld(world)
    configs = []
    for c in combos:
        method = c.method_config(base.method)
        for p in points:
            cfg = base.replace(advisor=p.advisor, advisors=(), method=method)
            configs += [cfg.replace(seed=s) for s in seeds]
    sp = np.zeros(len(configs))
    hs = np.zeros(len(configs))
    ar = np.zeros(len(configs))
    steps = 0
    for start in range(0, len(configs), CHUNK):
        res = run_batch(configs[start:start + CHUNK], engine=engine, cache=cache)
        m = batch_measures(res)
        stop = start + len(res)
        sp[start:stop], hs[start:stop], ar[start:stop] = m['sp'], m['hs'], m['ar']
        steps += int(res.steps.sum())
    shape = (len(combos), len(points), sessions)
    return (100.0 * sp.reshape(shape).mean(axis=2), hs.reshape(shape).mean(axis=2),
            ar.reshape(shape).mean(axis=2), steps)


def _bounds(sp: np.ndarray, hs: np.ndarray) -> list[tuple[float, float, float, float]]:
    """(min SP, max SP, min HS, max HS) per skill point (column)."""
    return [(float(sp[:, j].min()), float(sp[:, j].max()), float(hs[:, j].min()),
             float(hs[:, j].max())) for j in range(sp.shape[1])]


def _order(score: np.ndarray, sp: np.ndarray, hs: np.ndarray) -> list[int]:
    """Indices best first: Score, then SP, then lower HS (measures.best_rows' order)."""
    return sorted(range(len(score)), key=lambda i: (-score[i], -sp[i], hs[i]))


def match_advisor(base: SessionConfig, world: GridWorld, estimate: SkillEstimate, view: str,
                  gamma: float, recorded: dict[str, Any], options: MatchOptions
                  ) -> dict[str, Any]:
    """What suits one advisor (module docstring); a JSON-ready mapping with ``text``."""
    t0 = time.monotonic()
    points = skill_points(estimate, view, gamma, options.model)
    own = Combo.of(base.method)
    grid = grid_combos(options.grid)
    sp1, hs1, _ar1, steps1 = evaluate(base, world, grid, points, options.sessions, 0,
                                      options.seed, options.engine)
    bounds = _bounds(sp1, hs1)

    def scores(sp: np.ndarray, hs: np.ndarray) -> np.ndarray:
        out = np.zeros_like(sp)
        for j, (a, b, c, d) in enumerate(bounds):
            out[:, j] = paper_measures.score(sp[:, j], hs[:, j], a, b, c, d, options.w1)
        return out
    score1 = scores(sp1, hs1)
    pick: list[int] = []

    def add(indices: Sequence[int]) -> None:
        pick.extend(i for i in indices if i not in pick)
    add(_order(score1[:, 0], sp1[:, 0], hs1[:, 0])[:options.finalists])
    for m in GRID_METHODS:
        mine = [i for i, c in enumerate(grid) if c.method == m]
        add([mine[k] for k in _order(score1[mine, 0], sp1[mine, 0], hs1[mine, 0])[:2]])
    add(_order(score1.mean(axis=1), sp1.mean(axis=1), hs1.mean(axis=1))[:3])
    add(sorted(range(len(grid)), key=lambda i: (-sp1[i, 0], hs1[i, 0]))[:2])
    finalists = [grid[i] for i in pick]
    if own not in finalists:
        finalists.append(own)
    alone = Combo('autonomous')
    sp2, hs2, ar2, steps2 = evaluate(base, world, finalists + [alone], points,
                                     options.confirm, 1, options.seed, options.engine)
    sp_alone = float(sp2[-1, 0])
    sp2, hs2, ar2 = sp2[:-1], hs2[:-1], ar2[:-1]
    # The group of eq. 8 at a skill point: every measured combination (stage one's means and
    # the finalists' fresh ones), so a Score lies in [0, 1].
    bounds = _bounds(np.vstack([sp1, sp2]), np.vstack([hs1, hs2]))
    score2 = scores(sp2, hs2)

    def entry(k: int) -> dict[str, Any]:
        per = [{'point': p.label, 'advisor': p.text, 'sp': float(sp2[k, j]),
                'hs': float(hs2[k, j]), 'ar': float(ar2[k, j]), 'score': float(score2[k, j])}
               for j, p in enumerate(points)]
        return {**finalists[k].as_dict(), 'sp': float(sp2[k, 0]), 'hs': float(hs2[k, 0]),
                'ar': float(ar2[k, 0]), 'score': float(score2[k, 0]),
                'mean_score': float(score2[k].mean()), 'per_point': per}
    contenders = [k for k, c in enumerate(finalists) if c.method in GRID_METHODS]
    best = _order(score2[contenders, 0], sp2[contenders, 0], hs2[contenders, 0])
    best_k = contenders[best[0]]
    best_sp_k = min(contenders, key=lambda k: (-sp2[k, 0], hs2[k, 0]))
    robust_k = contenders[_order(score2[contenders].mean(axis=1), sp2[contenders].mean(
        axis=1), hs2[contenders].mean(axis=1))[0]]
    by_method = []
    for m in GRID_METHODS:
        mine = [k for k in contenders if finalists[k].method == m]
        if mine:
            by_method.append(entry(mine[_order(score2[mine, 0], sp2[mine, 0],
                                               hs2[mine, 0])[0]]))
    own_k = finalists.index(own)
    seconds = time.monotonic() - t0
    n_sessions = (len(grid) * options.sessions + (len(finalists) + 1) * options.confirm) \
        * len(points)
    out = {
        'model': points[0].advisor.model, 'points': [p.as_dict() for p in points],
        'best': entry(best_k), 'best_sp': entry(best_sp_k), 'robust': entry(robust_k),
        'by_method': by_method, 'session': {**entry(own_k), 'recorded': recorded},
        'autonomous_sp': sp_alone,
        'normalisation': [{'point': p.label, 'sp_min': float(a), 'sp_max': float(b),
                           'hs_min': float(c), 'hs_max': float(d)}
                          for p, (a, b, c, d) in zip(points, bounds)],
        'size': {'grid_combinations': len(grid), 'sessions': options.sessions,
                 'confirm_sessions': options.confirm, 'finalists': len(finalists),
                 'skill_points': len(points), 'engine_sessions': n_sessions,
                 'agent_steps': steps1 + steps2, 'seconds': seconds, 'seed': options.seed,
                 'w1': options.w1, 'episodes': base.episodes},
    }
    out['text'] = match_text(estimate, out, options.model)
    return out


def match_text(estimate: SkillEstimate, m: dict[str, Any], model: str = 'softmax') -> str:
    """The sentence of the report (the issue's example, with the numbers of this run)."""
    tau = estimate.tau
    assert tau is not None
    b, s = m['best'], m['session']
    sps = [p['sp'] for p in b['per_point']]
    rec = s['recorded']
    reached = 'yes' if rec.get('sp') else 'no'
    head = f'this advisor behaves like τ {"≈ " if not tau.at_bound else ""}{tau.text()}'
    if model == 'best' and m['model'] != 'softmax':
        head += f' (simulated as its best-fitting model: {m["points"][0]["advisor"]})'
    lo, hi = round(min(sps)), round(max(sps))
    span = ('' if len(sps) < 2 else f'; over the interval SP {lo} %' if lo == hi
            else f'; over the interval SP {lo}–{hi} %')
    return (f'{head}; for such an advisor {b["text"]} reaches SP {b["sp"]:.0f} % with HS '
            f'{b["hs"]:.0f} (Score {b["score"]:.2f}{span}; autonomous learning: SP '
            f'{m["autonomous_sp"]:.0f} %); this session used {s["text"]} and reached SP '
            f'{reached} with HS {rec.get("hs")} (for such an advisor the engine expects SP '
            f'{s["sp"]:.0f} % with HS {s["hs"]:.0f}, Score {s["score"]:.2f})')


def match_section(run: Any, section: Any, measures: dict[str, Any],
                  options: MatchOptions | None = None) -> None:
    """Fill ``report.match`` for every advisor of ``section`` with an estimate (the hook
    ``ccrl analyze`` passes to ``analysis.runs.bag_report.analyze``)."""
    options = options or MatchOptions()
    if options.sessions == 0:
        return
    base = run.config.replace(env=run.env)
    by_advisor = list(measures.get('hs_by_advisor') or [])
    for report in section.advisors:
        if report.estimate.n and report.estimate.tau is not None:
            recorded = {'sp': bool(measures.get('sp')), 'hs': measures.get('hs'),
                        'hs_this_advisor': (by_advisor[report.index]
                                            if report.index < len(by_advisor) else None),
                        'greedy_length': measures.get('greedy_length'),
                        'optimal_length': measures.get('optimal_length')}
            report.match = match_advisor(base, run.world, report.estimate, report.view,
                                         run.config.advisor_list[report.index].gamma,
                                         recorded, options)
