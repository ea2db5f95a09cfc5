"""Know the advisor: its skill estimated from its answers by maximum likelihood (paper eq. 6).

Pure numpy/scipy over the core's world and advisor models (no rclpy, no bag code). Given the
compiled world, the gamma of the advisor's Q* (``ccrl_ros.core.world.optimal_q``, the
table the simulated advisor uses) and the answered requests (state, move, episode, in or out
of the advisor's field of view), ``estimate_skill`` fits every advisor model of
``ccrl_ros.core.advisor`` (``AdvisorConfig.model``):

- ``softmax`` (tau):
  P(a | s) = exp(Q*(s,a)/tau) / sum_b exp(Q*(s,b)/tau) (eq. 6).
- ``reliable`` (rho):
  the best move with probability rho, else a uniformly random one:
  P(a | s) = rho [a optimal] / k(s) + (1 - rho) / 6, k(s) the number of optimal moves.
- ``adversarial`` (rho, tau):
  the worst move with probability rho, else softmax at tau:
  P(a | s) = rho [a worst] / w(s) + (1 - rho) softmax_tau(a | s).
- ``degrading`` (tau_start, tau_end):
  softmax at tau_n = tau_start + (tau_end - tau_start) (n - 1) / (N - 1) in episode n of N
  (``ccrl_ros.core.advisor.degrading_inv_tau``).

Each parameter gets its maximum-likelihood estimate and a 95 % profile-likelihood interval,
{x : 2 (l(x^) - max_others l(x, others)) <= chi2_1(0.95) = 3.84}. At the end of the allowed
range (an expert whose answers are all optimal has its softmax MLE at the lowest tau allowed,
a person who always gives the best move has rho^ = 1) the MLE is that end and the interval is
one-sided, {x : l(x^) - l(x) <= ln 20}: for a sample of only optimal answers this bound is
exact, the tau (or rho) at which a sample that good has probability 5 %
(l(x^) - l(x) = -ln P_x(every answer optimal)). The models are compared by AIC (Akaike
weights); the likelihood-ratio test of degrading against softmax tells whether the skill
changed over the session.

Choices (collected into docs/choices.md):

* Moves tied in Q* (within ``OPTIMAL_TOL``) are equally good: the reliable advisor's best move
  and the adversarial advisor's worst move are shared among the tied moves. The simulated
  advisors break ties to the lowest action; a person has no such rule. The likelihood of rho
  depends on an answer only through "was it optimal" (given an optimal answer, which of the
  tied moves is 1/k whatever rho), so the estimate is the same under either tie rule.
* tau is searched in ``TAU_RANGE`` = [0.001, 1000] (the upper end is AdvisorConfig's; at
  0.001 every Q* gap of the packaged worlds is hundreds of tau wide: a greedy advisor).
* Answers outside the advisor's field of view (a limited-view advisor cannot see the robot
  there: a guess, or a person answering blind) are counted, not fitted; so are "no advice"
  replies and timeouts (``Answer`` ``outcome``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import Callable, Sequence

import numpy as np
from scipy import optimize, stats

from ccrl_ros.analysis.sweeps.labels import SKILL_LABELS
from ccrl_ros.records import advisor_models
from ccrl_ros.core.learner import N_ACTIONS
from ccrl_ros.core.world import Transitions, optimal_q
from ccrl_ros.errors import ConfigError

TAU_RANGE = (1e-3, 1e3)
"""The allowed tau of the fits (AdvisorConfig allows (0, 1000])."""
RHO_RANGE = (0.0, 1.0)
OPTIMAL_TOL = 1e-9
"""Q* values within this of the row's best (worst) are tied: each is an optimal (worst) move."""
PROB_FLOOR = 1e-300
"""The smallest probability of an answer (a model that rules an answer out scores ln 1e-300)."""
PROFILE_GRID = 11
"""Grid points of the inner search of a two-parameter profile (then Brent's refinement)."""
JOINT_GRID = 15
"""Grid points per axis of the first, coarse search of a two-parameter model."""
LEVEL = 0.95
CHI2_HALF = float(stats.chi2.ppf(LEVEL, 1)) / 2.0
"""Half the chi2_1 quantile: the drop in log-likelihood that bounds a two-sided interval."""
ONE_SIDED_DROP = math.log(1.0 / (1.0 - LEVEL))
"""ln 20: the drop that bounds the one-sided interval of an estimate at the end of its range."""
MODELS = advisor_models.NAMES
"""The models fitted (the records of :mod:`ccrl_ros.records.advisor_models`, in their order)."""
PAPER_SCALE = tuple((tau, name.lower()) for tau, name in sorted(SKILL_LABELS.items()))
"""The paper's advisor levels (III.B, Tables I-II): expert 0.01, moderately expert 0.1,
limited skills 0.3, novice 0.9, random 1."""
OUTCOMES = ('advice', 'no_advice', 'timeout', 'failed')
"""What a request got: a move; an explicit "no advice"; no answer within the timeout; a bad or
missing reply."""


@dataclass(frozen=True)
class Answer:
    """One advice request and what the advisor answered."""

    state: int
    move: int | None
    """The move answered (None: no move)."""
    episode: int = 1
    """The learner's episode (from 1): the degrading model's time axis."""
    in_view: bool = True
    """Whether the advisor could see the robot (always True for a full-view advisor)."""
    outcome: str = 'advice'
    """One of :data:`OUTCOMES`."""


@dataclass(frozen=True)
class Estimate:
    """One parameter's MLE and 95 % interval."""

    name: str
    value: float
    low: float
    high: float
    bounds: tuple[float, float]
    at_bound: str = ''
    """'' (inside the range: a two-sided interval), 'low' or 'high' (the MLE is that end of
    the allowed range: the interval is one-sided)."""

    def contains(self, x: float) -> bool:
        return self.low <= x <= self.high

    def text(self, digits: int = 2) -> str:
        """E.g. ``0.12 [0.09, 0.16]``, or ``<= 0.04 (one-sided 95 %; ...)`` at an end."""
        def f(x: float) -> str:
            return f'{x:.{digits}g}'
        if self.at_bound == 'low':
            return (f'<= {f(self.high)} (one-sided 95 %; the MLE is the lower end of the '
                    f'allowed range, {f(self.value)})')
        if self.at_bound == 'high':
            return (f'>= {f(self.low)} (one-sided 95 %; the MLE is the upper end of the '
                    f'allowed range, {f(self.value)})')
        return f'{f(self.value)} [{f(self.low)}, {f(self.high)}]'

    def labelled(self, digits: int = 2) -> str:
        """``tau = 0.12 [0.09, 0.16]`` or ``tau <= 0.04 (one-sided ...)``."""
        return f'{self.name}{"" if self.at_bound else " ="} {self.text(digits)}'

    def as_dict(self) -> dict:
        return {'name': self.name, 'value': self.value, 'low': self.low, 'high': self.high,
                'bounds': list(self.bounds), 'at_bound': self.at_bound,
                'one_sided': bool(self.at_bound), 'text': self.text()}


@dataclass
class ModelFit:
    """One advisor model fitted to the answers."""

    model: str
    params: dict[str, Estimate]
    loglik: float
    n: int
    expected_optimal: float
    """The share of optimal answers the fitted model predicts (for these states)."""
    aic: float = math.nan
    bic: float = math.nan
    weight: float = math.nan
    """Akaike weight among the models fitted."""

    @property
    def k(self) -> int:
        return len(self.params)

    def as_dict(self) -> dict:
        return {'model': self.model, 'params': {k: v.as_dict() for k, v in self.params.items()},
                'loglik': self.loglik, 'n_params': self.k, 'aic': self.aic, 'bic': self.bic,
                'akaike_weight': self.weight, 'expected_optimal_share': self.expected_optimal}


@dataclass
class SkillEstimate:
    """The skill of one advisor from its answers (see the module docstring)."""

    counts: dict[str, int]
    """requests, fitted (answers in view), outside_view (answers counted, not fitted),
    no_advice, timeout, failed."""
    n_optimal: int = 0
    fits: dict[str, ModelFit] = field(default_factory=dict)
    best: str = ''
    """The model of lowest AIC."""
    drift_p: float = math.nan
    """p of the likelihood-ratio test degrading vs softmax (small: the skill changed)."""
    profile: tuple[np.ndarray, np.ndarray] | None = None
    """(tau grid, softmax log-likelihood) for a plot of the profile."""

    @property
    def n(self) -> int:
        return self.counts['fitted']

    @property
    def share_optimal(self) -> float:
        return self.n_optimal / self.n if self.n else math.nan

    @property
    def share_optimal_interval(self) -> tuple[float, float]:
        """Wilson 95 % interval of the share of optimal answers."""
        return wilson(self.n_optimal, self.n)

    @property
    def tau(self) -> Estimate | None:
        fit = self.fits.get('softmax')
        return fit.params['tau'] if fit else None

    @property
    def scale(self) -> str:
        return scale_text(self.tau) if self.tau else ''

    def summary(self) -> str:
        """One sentence: tau with its interval, its place on the paper's scale, the share of
        optimal answers and the best model."""
        tau = self.tau
        if not self.n or tau is None:
            return 'no answers to fit'
        lo, hi = self.share_optimal_interval
        text = (f"behaves like {tau.labelled()}; on the paper's scale: {self.scale}; "
                f'{self.n_optimal} of {self.n} answers optimal ({100 * self.share_optimal:.0f} '
                f'% [{100 * lo:.0f}, {100 * hi:.0f}])')
        if self.best and self.best != 'softmax':
            best = self.fits[self.best]
            text += (f'; best model: {self.best} (' + ', '.join(
                v.labelled() for v in best.params.values()) + ')')
        return text

    def as_dict(self) -> dict:
        lo, hi = self.share_optimal_interval if self.n else (math.nan, math.nan)
        return {'counts': dict(self.counts), 'optimal_answers': self.n_optimal,
                'optimal_share': self.share_optimal, 'optimal_share_interval': [lo, hi],
                'tau': self.tau.as_dict() if self.tau else None, 'scale': self.scale,
                'best_model': self.best, 'drift_p': self.drift_p,
                'models': {k: v.as_dict() for k, v in self.fits.items()},
                'summary': self.summary()}


# -- the paper's scale ----------------------------------------------------------------------

def nearest_level(tau: float) -> tuple[float, str]:
    """The paper's level closest to ``tau`` on a log scale."""
    return min(PAPER_SCALE, key=lambda lv: abs(math.log(tau) - math.log(lv[0])))


def scale_text(est: Estimate) -> str:
    """Where an estimate of tau lies on the paper's scale, e.g. ``moderately expert (paper:
    0.1); the interval spans moderately expert to limited skills``."""
    tau = est.value
    lowest, highest = PAPER_SCALE[0][0], PAPER_SCALE[-1][0]
    if est.at_bound == 'low' or tau < lowest / math.sqrt(10.0):
        head = f"expert (below the paper's scale, which starts at tau = {lowest:g})"
    elif tau > highest * math.sqrt(10.0):
        head = f"random (above the paper's scale, which ends at tau = {highest:g})"
    else:
        level, name = nearest_level(tau)
        head = f"{name} (nearest of the paper's levels: tau = {level:g})"
    inside = [name for lv, name in PAPER_SCALE if est.low <= lv <= est.high]
    if inside:
        head += '; the interval holds ' + ', '.join(inside)
    return head


def wilson(k: int, n: int, level: float = LEVEL) -> tuple[float, float]:
    """Wilson score interval of a binomial share k / n."""
    if n == 0:
        return math.nan, math.nan
    z = float(stats.norm.ppf(0.5 + level / 2))
    p = k / n
    den = 1 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return max(0.0, mid - half), min(1.0, mid + half)


# -- the data, reduced ----------------------------------------------------------------------

@dataclass(frozen=True)
class AnswerData:
    """Fitted answers grouped by (state, move, episode), with their Q* rows."""

    q: np.ndarray
    """float64 [m, 6]: Q* of the state, shifted so that its best value is 0."""
    move: np.ndarray
    """int64 [m]."""
    episode: np.ndarray
    """int64 [m]."""
    count: np.ndarray
    """float64 [m]: how many answers the group holds."""
    optimal: np.ndarray
    """bool [m, 6]: the optimal moves of the state (ties within OPTIMAL_TOL)."""
    worst: np.ndarray
    """bool [m, 6]: the worst moves of the state."""
    episodes: int
    """The session's length N (the degrading model's time axis)."""
    episode_values: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    """The distinct episodes of ``episode``, sorted."""
    episode_index: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    """Each group's position in ``episode_values``."""

    @property
    def n(self) -> int:
        return int(self.count.sum())

    @classmethod
    def build(cls, q_star: np.ndarray, states: Sequence[int], moves: Sequence[int],
              episodes: Sequence[int] | None = None, n_episodes: int = 1) -> 'AnswerData':
        s = np.asarray(states, dtype=np.int64)
        a = np.asarray(moves, dtype=np.int64)
        e = np.ones_like(s) if episodes is None else np.asarray(episodes, dtype=np.int64)
        if s.shape != a.shape or s.shape != e.shape:
            raise ConfigError('answers', 'states, moves and episodes need the same length')
        if a.size and (a.min() < 0 or a.max() >= N_ACTIONS):
            raise ConfigError('move', f'got {int(a.min() if a.min() < 0 else a.max())}, '
                              f'allowed an integer in [0, {N_ACTIONS - 1}]')
        if s.size and (s.min() < 0 or s.max() >= q_star.shape[0]):
            raise ConfigError('state', f'got {int(s.min() if s.min() < 0 else s.max())}, '
                              f'allowed an integer in [0, {q_star.shape[0] - 1}]')
        keys, count = np.unique(np.stack([s, a, e], axis=1), axis=0, return_counts=True) \
            if s.size else (np.zeros((0, 3), dtype=np.int64), np.zeros(0, dtype=np.int64))
        rows = q_star[keys[:, 0]] if keys.size else np.zeros((0, N_ACTIONS))
        best = rows.max(axis=1, keepdims=True) if keys.size else np.zeros((0, 1))
        low = rows.min(axis=1, keepdims=True) if keys.size else np.zeros((0, 1))
        values, index = np.unique(keys[:, 2], return_inverse=True)
        return cls(q=rows - best, move=keys[:, 1], episode=keys[:, 2],
                   count=count.astype(np.float64), optimal=rows >= best - OPTIMAL_TOL,
                   worst=rows <= low + OPTIMAL_TOL, episodes=max(1, int(n_episodes)),
                   episode_values=values, episode_index=index.reshape(-1))

    def chosen(self, table: np.ndarray) -> np.ndarray:
        return table[np.arange(len(self.move)), self.move]

    @property
    def answer_optimal(self) -> np.ndarray:
        return self.chosen(self.optimal)

    @cached_property
    def best_share(self) -> np.ndarray:
        """[answer optimal] / k(s): the reliable advisor's best-move mass on the answer."""
        return self.answer_optimal / self.optimal.sum(axis=1)

    @cached_property
    def worst_share(self) -> np.ndarray:
        """[answer worst] / w(s): the adversarial advisor's worst-move mass on the answer."""
        return self.chosen(self.worst) / self.worst.sum(axis=1)

    # The words the models' likelihoods are written in (advisor_models.Answers).
    @property
    def n_actions(self) -> int:
        return N_ACTIONS

    def softmax_logp(self, inv_tau: np.ndarray | float) -> np.ndarray:
        return softmax_logp(self, inv_tau)

    def softmax_probs(self, inv_tau: np.ndarray | float) -> np.ndarray:
        return softmax_probs(self, inv_tau)

    def per_episode(self, f: Callable[[int, int], float]) -> np.ndarray:
        """f(episode, episodes) of each group's episode, computed once per distinct one."""
        per = np.array([f(int(n), self.episodes) for n in self.episode_values],
                       dtype=np.float64)
        return per[self.episode_index]

    def floored_loglik(self, p: np.ndarray) -> float:
        """sum count * log p, p floored at PROB_FLOOR (a model that rules an answer out)."""
        return float(self.count @ np.log(np.maximum(p, PROB_FLOOR)))


# -- the models' probabilities of the answers given ------------------------------------------

def softmax_logp(data: AnswerData, inv_tau: np.ndarray | float) -> np.ndarray:
    """log P(answer) under eq. 6 at 1/tau = ``inv_tau`` (a number, or one per group).

    The rows are shifted to a best value of 0 (as :func:`ccrl_ros.core.learner.softmax_choice`
    does), so the exponentials lie in (0, 1] and their sum in [1, 6]: no overflow, and the
    log of the sum needs no further guard.
    """
    z = data.q * np.asarray(inv_tau, dtype=np.float64).reshape(-1, 1)
    return data.chosen(z) - np.log(np.exp(z).sum(axis=1))


def softmax_probs(data: AnswerData, inv_tau: np.ndarray | float) -> np.ndarray:
    """P(a | s) [m, 6] under eq. 6."""
    w = np.exp(data.q * np.asarray(inv_tau, dtype=np.float64).reshape(-1, 1))
    return w / w.sum(axis=1, keepdims=True)


def _record(model: str) -> advisor_models.AdvisorModel:
    if model not in advisor_models.BY_NAME:
        raise ConfigError('model', f'got {model!r}, allowed one of {", ".join(MODELS)}')
    return advisor_models.model(model)


def probabilities(data: AnswerData, model: str, params: dict[str, float]) -> np.ndarray:
    """P(a | s) [m, 6] of ``model`` with ``params`` (names as in :data:`PARAMS`)."""
    return _record(model).probs(data, params)


def loglik(data: AnswerData, model: str, params: dict[str, float]) -> float:
    """Log-likelihood of the answers under ``model`` (its record's ``loglik``)."""
    return _record(model).loglik(data, params)


PARAMS = {m.name: tuple(p.name for p in m.fit) for m in advisor_models.ALL}
"""Each model's parameters, in order."""
_FIT_PARAMS = {m.name: m.fit for m in advisor_models.ALL}


# -- maximisation and profile intervals ------------------------------------------------------

def _axis(log: bool, tau_range: tuple[float, float]) -> tuple[float, float, bool]:
    """(lo, hi, log scale) of a parameter's search axis (``FitParam.log``)."""
    if not log:
        return RHO_RANGE[0], RHO_RANGE[1], False
    return math.log(tau_range[0]), math.log(tau_range[1]), True


def _max_1d(f: Callable[[float], float], lo: float, hi: float, n_grid: int = 41
            ) -> tuple[float, float]:
    """(x, f(x)) maximising a unimodal-ish f on [lo, hi]: a grid, then Brent's bounded
    search around the best grid point (ends kept when they win)."""
    xs = np.linspace(lo, hi, n_grid)
    ys = np.array([f(x) for x in xs])
    i = int(np.nanargmax(ys))
    a, b = xs[max(i - 1, 0)], xs[min(i + 1, n_grid - 1)]
    res = optimize.minimize_scalar(lambda x: -f(x), bounds=(a, b), method='bounded',
                                   options={'xatol': 1e-6 * (hi - lo)})
    best_x, best_y = float(xs[i]), float(ys[i])
    if res.success and -res.fun > best_y:
        best_x, best_y = float(res.x), float(-res.fun)
    return best_x, best_y


def _at_bound(profile: Callable[[float], float], x_hat: float, l_hat: float, lo: float,
              hi: float) -> tuple[float, str]:
    """(x_hat, '') or, when an end of the range is as likely as the maximum (within rounding:
    the likelihood of only optimal answers flattens out towards tau = 0), (that end, 'low' or
    'high')."""
    tol = 1e-9 * (1.0 + abs(l_hat))
    for end, name in ((lo, 'low'), (hi, 'high')):
        if abs(x_hat - end) <= 1e-6 * (hi - lo) or profile(end) >= l_hat - tol:
            return end, name
    return x_hat, ''


def _interval(profile: Callable[[float], float], x_hat: float, l_hat: float, lo: float,
              hi: float) -> tuple[float, float, float, str]:
    """(x_hat, low, high, at_bound): the profile-likelihood interval (module docstring)."""
    span = hi - lo
    x_hat, at = _at_bound(profile, x_hat, l_hat, lo, hi)
    drop = ONE_SIDED_DROP if at else CHI2_HALF

    def g(x: float) -> float:
        return profile(x) - (l_hat - drop)

    def side(end: float) -> float:
        if abs(end - x_hat) <= 1e-12 * span or g(end) >= 0:
            return end
        if g(x_hat) <= 0:      # a flat-topped profile the search did not climb: no width
            return x_hat
        return float(optimize.brentq(g, x_hat, end, xtol=1e-6 * span)) if end > x_hat \
            else float(optimize.brentq(g, end, x_hat, xtol=1e-6 * span))
    low = lo if at == 'low' else side(lo)
    high = hi if at == 'high' else side(hi)
    return x_hat, low, high, at


def _estimate(name: str, x_hat: float, low: float, high: float, at: str, log: bool,
              tau_range: tuple[float, float]) -> Estimate:
    bounds = tau_range if log else RHO_RANGE
    lo, hi = _axis(log, tau_range)[:2]

    def conv(x: float) -> float:      # the ends exactly (exp(log(0.001)) is not 0.001)
        if x <= lo:
            return float(bounds[0])
        if x >= hi:
            return float(bounds[1])
        return math.exp(x) if log else float(x)
    return Estimate(name=name, value=conv(x_hat), low=conv(low), high=conv(high),
                    bounds=(float(bounds[0]), float(bounds[1])), at_bound=at)


def _params_of(model: str, xs: Sequence[float]) -> dict[str, float]:
    out = {}
    for p, x in zip(_FIT_PARAMS[model], xs):
        out[p.name] = math.exp(x) if p.log else float(x)
    return out


def fit_model(data: AnswerData, model: str, tau_range: tuple[float, float] = TAU_RANGE
              ) -> ModelFit:
    """MLE and profile intervals of ``model``'s parameters."""
    names = PARAMS[_record(model).name]
    axes = [_axis(p.log, tau_range) for p in _FIT_PARAMS[model]]

    def ll(*xs: float) -> float:
        return loglik(data, model, _params_of(model, xs))

    if len(names) == 1:
        lo, hi, log = axes[0]
        x_hat, l_hat = _max_1d(ll, lo, hi)
        x_hat, low, high, at = _interval(ll, x_hat, l_hat, lo, hi)
        params = {names[0]: _estimate(names[0], x_hat, low, high, at, log, tau_range)}
        best: tuple[float, ...] = (x_hat,)
    else:
        (lo0, hi0, log0), (lo1, hi1, log1) = axes

        def prof0(x0: float) -> float:
            return _max_1d(lambda x1: ll(x0, x1), lo1, hi1, n_grid=PROFILE_GRID)[1]

        def prof1(x1: float) -> float:
            return _max_1d(lambda x0: ll(x0, x1), lo0, hi0, n_grid=PROFILE_GRID)[1]

        g0 = np.linspace(lo0, hi0, JOINT_GRID)
        g1 = np.linspace(lo1, hi1, JOINT_GRID)
        grid = np.array([[ll(a, b) for b in g1] for a in g0])
        i, j = np.unravel_index(int(np.nanargmax(grid)), grid.shape)
        res = optimize.minimize(lambda v: -ll(v[0], v[1]), x0=[g0[i], g1[j]],
                                bounds=[(lo0, hi0), (lo1, hi1)], method='L-BFGS-B')
        x0_hat, x1_hat = (float(res.x[0]), float(res.x[1])) if res.success and \
            -res.fun >= grid[i, j] else (float(g0[i]), float(g1[j]))
        l_hat = ll(x0_hat, x1_hat)
        # Each profile is measured from its own value at the optimum (the inner search may
        # find a hair more than the joint one).
        x0_hat, low0, high0, at0 = _interval(prof0, x0_hat, max(l_hat, prof0(x0_hat)),
                                             lo0, hi0)
        x1_hat, low1, high1, at1 = _interval(prof1, x1_hat, max(l_hat, prof1(x1_hat)),
                                             lo1, hi1)
        params = {names[0]: _estimate(names[0], x0_hat, low0, high0, at0, log0, tau_range),
                  names[1]: _estimate(names[1], x1_hat, low1, high1, at1, log1, tau_range)}
        best = (x0_hat, x1_hat)
    point = _params_of(model, best)
    expected = float(data.count @ (probabilities(data, model, point) * data.optimal).sum(
        axis=1)) / max(data.n, 1)
    return ModelFit(model=model, params=params, loglik=ll(*best), n=data.n,
                    expected_optimal=expected)


def fit_models(data: AnswerData, models: Sequence[str] = MODELS,
               tau_range: tuple[float, float] = TAU_RANGE) -> dict[str, ModelFit]:
    """Every model of ``models`` fitted, with AIC, BIC and Akaike weights."""
    fits = {m: fit_model(data, m, tau_range) for m in models}
    for f in fits.values():
        f.aic = 2 * f.k - 2 * f.loglik
        f.bic = f.k * math.log(max(f.n, 1)) - 2 * f.loglik
    low = min(f.aic for f in fits.values())
    total = sum(math.exp(-(f.aic - low) / 2) for f in fits.values())
    for f in fits.values():
        f.weight = math.exp(-(f.aic - low) / 2) / total
    return fits


def count_answers(answers: Sequence[Answer]) -> dict[str, int]:
    """requests, fitted, outside_view, no_advice, timeout, failed."""
    counts = {'requests': len(answers), 'fitted': 0, 'outside_view': 0, 'no_advice': 0,
              'timeout': 0, 'failed': 0}
    for a in answers:
        if a.move is not None:
            counts['fitted' if a.in_view else 'outside_view'] += 1
        else:
            counts[a.outcome if a.outcome in ('no_advice', 'timeout') else 'failed'] += 1
    return counts


def estimate_skill(trans: Transitions, gamma: float, answers: Sequence[Answer],
                   n_episodes: int = 1, models: Sequence[str] = MODELS,
                   tau_range: tuple[float, float] = TAU_RANGE,
                   q_star: np.ndarray | None = None) -> SkillEstimate:
    """The advisor's skill from its ``answers`` in the world ``trans`` (module docstring).

    ``gamma`` is the discount of the advisor's Q* (``AdvisorConfig.gamma``); ``q_star`` may
    be given to save the value iteration. Only answers with a move and ``in_view`` are fitted.
    """
    if not (0 < tau_range[0] < tau_range[1] <= 1e6):
        raise ConfigError('tau_range', f'got {tau_range!r}, allowed 0 < low < high <= 1e6')
    unknown = [m for m in models if m not in MODELS]
    if unknown or not models:
        raise ConfigError('models', f'got {list(models)!r}, allowed some of '
                          + ', '.join(MODELS))
    counts = count_answers(answers)
    est = SkillEstimate(counts=counts)
    fitted = [a for a in answers if a.move is not None and a.in_view]
    if not fitted:
        return est
    q = optimal_q(trans, gamma) if q_star is None else q_star
    moves = [int(a.move) for a in fitted if a.move is not None]
    data = AnswerData.build(q, [a.state for a in fitted], moves,
                            [a.episode for a in fitted], n_episodes)
    est.n_optimal = int(data.count @ data.answer_optimal)
    if len(data.episode_values) < 2:   # no time axis: the degrading model is softmax
        models = [m for m in models if not advisor_models.model(m).over_time]
    est.fits = fit_models(data, models, tau_range)
    est.best = min(est.fits.values(), key=lambda f: f.aic).model
    if 'softmax' in est.fits and 'degrading' in est.fits:
        lr = max(0.0, 2 * (est.fits['degrading'].loglik - est.fits['softmax'].loglik))
        est.drift_p = float(stats.chi2.sf(lr, 1))
    tau = est.fits['softmax'].params['tau'] if 'softmax' in est.fits else None
    if tau is not None:      # the profile for a plot: the interval and the paper's scale
        lo = max(tau_range[0], min(tau.low / 2, PAPER_SCALE[0][0] / 3))
        hi = min(tau_range[1], max(tau.high * 2, PAPER_SCALE[-1][0] * 3))
        grid = np.geomspace(lo, hi, 241)
        est.profile = (grid, np.array([loglik(data, 'softmax', {'tau': t}) for t in grid]))
    return est
