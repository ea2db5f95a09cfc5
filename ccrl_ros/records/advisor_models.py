"""One record per simulated-advisor model: every layer reads its traits here.

An :class:`AdvisorModel` says what a model is (its label, the ``AdvisorConfig`` fields it
reads, its kernel code), how it answers (``answer``: the reference, which
``core.advisor.SimulatedAdvisor`` runs), how likely an answer is under it (``loglik`` and
``probs``: the skill fit of ``analysis/advisor/advisor_fit.py``, over the parameters ``fit``),
and which advisors the collaboration search simulates from its fit (``spans``, ``text``:
``studies/advisor_match.py``). The answer and the likelihood are written in the words their
callers supply (:class:`Answering`, :class:`Answers`), so this module imports only layer 0
and ``config.ADVISOR_MODELS`` and the parameters' ranges (:data:`FIELDS`) are views of it.
The compiled kernels branch on ``code`` (``engine/kernels.py``, ``_advise_model``); adding a
model is a record here, that branch, and a new parameter's ``AdvisorConfig`` field
(``docs/architecture.md``, "How to add an advisor model").
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Protocol

import numpy as np

from ccrl_ros.fields import Field, number
from ccrl_ros.records import check_codes

TAU_MIN = 1e-6
"""Lowest softmax temperature of an advisor. The softmax weighs exp((Q - max Q) / tau) as
``(Q - max Q) * (1 / tau)``; below ~5.6e-309, 1 / tau is inf and the best action's weight
0 * inf = NaN (an advisor answering garbage). At 1e-6 the softmax is already exactly greedy
in both paper worlds (their smallest Q* gap within a state, 0.022, gives exp(-22157) = 0), so
nothing below it is lost."""

FIELDS: dict[str, Field] = {
    'tau': number(
        'Advisor skill: softmax temperature over Q* (0.01 expert ... 1 random); at least '
        '1e-6 (TAU_MIN, already greedy in both paper worlds).', TAU_MIN, 1000.0),
    'rho': number(
        'reliable: probability of the best move; adversarial: probability of the worst move.',
        0.0, 1.0),
    'tau_end': number(
        'degrading: the softmax temperature at the last episode of the session (at least '
        '1e-6, as tau).', TAU_MIN, 1000.0),
}
"""The models' parameters (``AdvisorConfig`` fields): documentation and allowed range."""


class Answering(Protocol):
    """What a model's ``answer`` may use: the advisor (``SimulatedAdvisor``) and its draws."""

    @property
    def config(self) -> Any:
        """The advisor's ``AdvisorConfig`` (its model's parameters: ``config.rho``, ...)."""

    @property
    def inv_tau(self) -> float:
        """1 / config.tau, as the reference computes it."""

    @property
    def episodes(self) -> int:
        """The session's length (a model's time axis)."""

    def aux(self, episode: int, step: int) -> float:
        """The answer's second uniform number (its own stream)."""

    def softmax(self, row: np.ndarray, inv_tau: float, u: float) -> int:
        """The softmax choice over ``row`` (eq. 6) at 1/tau = ``inv_tau`` with the draw u."""

    def best(self, row: np.ndarray) -> int:
        """argmax, ties to the lowest action."""

    def worst(self, row: np.ndarray) -> int:
        """argmin, ties to the lowest action."""

    @property
    def n_actions(self) -> int:
        """The number of moves (6)."""


class Answers(Protocol):
    """What a model's likelihood may use: the fitted answers (the fit's ``AnswerData``),
    grouped by (state, move, episode), m groups."""

    @property
    def count(self) -> np.ndarray:
        """float64 [m]: answers per group."""

    @property
    def optimal(self) -> np.ndarray:
        """bool [m, 6]: the optimal moves of the group's state."""

    @property
    def worst(self) -> np.ndarray:
        """bool [m, 6]: the worst moves of the group's state."""

    @property
    def best_share(self) -> np.ndarray:
        """[answer optimal] / k(s) [m]: a greedy advisor's mass on the answer."""

    @property
    def worst_share(self) -> np.ndarray:
        """[answer worst] / w(s) [m]: a worst-move advisor's mass on the answer."""

    @property
    def n_actions(self) -> int:
        """The number of moves (6)."""

    def softmax_logp(self, inv_tau: np.ndarray | float) -> np.ndarray:
        """log P(answer) [m] under eq. 6 (one 1/tau, or one per group)."""

    def softmax_probs(self, inv_tau: np.ndarray | float) -> np.ndarray:
        """P(a | s) [m, 6] under eq. 6."""

    def per_episode(self, f: Callable[[int, int], float]) -> np.ndarray:
        """f(episode, episodes) of each group's episode [m]."""

    def floored_loglik(self, p: np.ndarray) -> float:
        """sum count * log p of the answers' probabilities p [m], p floored above 0."""


@dataclass(frozen=True)
class FitParam:
    """One parameter the skill fit estimates."""

    name: str
    """Its name in the fit's results (``ModelFit.params``)."""
    field: str
    """The ``AdvisorConfig`` field it sets in a simulated advisor (the collaboration search)."""
    log: bool
    """A temperature, searched on a log axis over the fit's tau range; else a probability in
    [0, 1]."""


@dataclass(frozen=True)
class AdvisorModel:
    """The traits of one advisor model (see the module docstring)."""

    name: str
    """The value of ``AdvisorConfig.model``."""
    label: str
    """The name in reports."""
    code: int
    """The kernel code (``engine/kernels.py``); the index of the record in :data:`ALL`."""
    describe: str
    """How it answers, for ``AdvisorConfig.model``'s documentation."""
    uses: tuple[str, ...]
    """The ``AdvisorConfig`` fields (of :data:`FIELDS`) it reads."""
    answer: Callable[[Answering, np.ndarray, float, int, int], int]
    """The reference answer from (advisor, Q* row, main draw u, episode, step)."""
    fit: tuple[FitParam, ...]
    """The parameters the skill fit estimates, in order (one or two)."""
    loglik: Callable[[Answers, dict[str, float]], float]
    """The log-likelihood of the answers at the fit parameters (by name)."""
    probs: Callable[[Answers, dict[str, float]], np.ndarray]
    """P(a | s) [m, 6] at the fit parameters: the same model as ``loglik``."""
    text: str
    """A simulated advisor in a sentence: a format of its ``uses`` (``'τ = {tau:.3g}'``)."""
    spans: str | None = None
    """The fit parameter whose estimate and interval ends the collaboration search simulates
    (the others at their estimate); None: the estimate alone."""
    over_time: bool = False
    """Its answers change over the session: the fit needs answers from two episodes or more."""
    schedule: Callable[[Any, int, int], float] | None = None
    """Its 1/tau in an episode, f(config, episode, episodes): the kernels read it per episode
    (packed by ``engine/packing.py``); None: the tables at 1/tau."""
    kernel_number: str = 'rho'
    """The ``AdvisorConfig`` field the kernels receive as the advisor's one number."""


def degrading_inv_tau(tau: float, tau_end: float, episode: int, episodes: int) -> float:
    """1/tau_n of the degrading advisor in ``episode`` (from 1) of ``episodes``."""
    if episodes <= 1:
        return 1.0 / tau
    return 1.0 / (tau + (tau_end - tau) * ((episode - 1) / (episodes - 1)))


def _degrading_schedule(cfg: Any, episode: int, episodes: int) -> float:
    return degrading_inv_tau(cfg.tau, cfg.tau_end, episode, episodes)


def _reliable_answer(a: Answering, row: np.ndarray, u: float, episode: int, step: int) -> int:
    if u < a.config.rho:
        return a.best(row)
    return int(a.aux(episode, step) * a.n_actions)


def _adversarial_answer(a: Answering, row: np.ndarray, u: float, episode: int,
                        step: int) -> int:
    if u < a.config.rho:
        return a.worst(row)
    return a.softmax(row, a.inv_tau, a.aux(episode, step))


def _degrading_inv(d: Answers, p: dict[str, float]) -> np.ndarray:
    return d.per_episode(lambda n, episodes: degrading_inv_tau(p['tau_start'], p['tau_end'],
                                                               n, episodes))


# The likelihoods of the answers given: for reliable and adversarial the answers'
# probabilities only (the same formulas as ``probs``, cheaper), floored instead of log 0
# (rho = 1 and an answer that is not the best move): the likelihood stays finite, so the
# searches see a steep slope rather than -inf.
def _reliable_loglik(d: Answers, p: dict[str, float]) -> float:
    return d.floored_loglik(p['rho'] * d.best_share + (1.0 - p['rho']) / d.n_actions)


def _reliable_probs(d: Answers, p: dict[str, float]) -> np.ndarray:
    k = d.optimal.sum(axis=1, keepdims=True)
    return p['rho'] * d.optimal / k + (1.0 - p['rho']) / d.n_actions


def _adversarial_loglik(d: Answers, p: dict[str, float]) -> float:
    rho = p['rho']
    return d.floored_loglik(rho * d.worst_share + (1.0 - rho) * np.exp(
        d.softmax_logp(1.0 / p['tau'])))


def _adversarial_probs(d: Answers, p: dict[str, float]) -> np.ndarray:
    w = d.worst.sum(axis=1, keepdims=True)
    return p['rho'] * d.worst / w + (1.0 - p['rho']) * d.softmax_probs(1.0 / p['tau'])


_TAU = FitParam('tau', 'tau', log=True)
_RHO = FitParam('rho', 'rho', log=False)

ALL: tuple[AdvisorModel, ...] = (
    AdvisorModel(
        'softmax', 'Softmax (paper)', 0, 'over Q* at tau (eq. 6)', ('tau',),
        answer=lambda a, row, u, episode, step: a.softmax(row, a.inv_tau, u),
        fit=(_TAU,), loglik=lambda d, p: float(d.count @ d.softmax_logp(1.0 / p['tau'])),
        probs=lambda d, p: d.softmax_probs(1.0 / p['tau']), text='τ = {tau:.3g}',
        spans='tau'),
    AdvisorModel(
        'reliable', 'Reliable', 1, 'the best move by Q* with probability rho, else a '
        'uniformly random move', ('rho',), answer=_reliable_answer, fit=(_RHO,),
        loglik=_reliable_loglik, probs=_reliable_probs, text='reliable ρ = {rho:.3g}',
        spans='rho'),
    AdvisorModel(
        'degrading', 'Degrading', 2, 'softmax whose tau rises linearly over the session from '
        'tau (episode 1) to tau_end (last episode)', ('tau', 'tau_end'),
        answer=lambda a, row, u, episode, step: a.softmax(
            row, _degrading_schedule(a.config, episode, a.episodes), u),
        fit=(FitParam('tau_start', 'tau', log=True), FitParam('tau_end', 'tau_end', log=True)),
        loglik=lambda d, p: float(d.count @ d.softmax_logp(_degrading_inv(d, p))),
        probs=lambda d, p: d.softmax_probs(_degrading_inv(d, p)),
        text='degrading τ {tau:.3g} → {tau_end:.3g}', over_time=True,
        schedule=_degrading_schedule),
    AdvisorModel(
        'adversarial', 'Adversarial', 3, 'the worst move by Q* with probability rho, else '
        'softmax at tau', ('rho', 'tau'), answer=_adversarial_answer, fit=(_RHO, _TAU),
        loglik=_adversarial_loglik, probs=_adversarial_probs,
        text='adversarial ρ = {rho:.3g}, τ = {tau:.3g}', spans='rho'),
)
"""Every model, in kernel-code order: the paper's softmax first."""
check_codes(ALL, 'AdvisorModel')

BY_NAME: dict[str, AdvisorModel] = {m.name: m for m in ALL}
"""Model name -> record."""
NAMES = tuple(m.name for m in ALL)
"""Every model name (``AdvisorConfig.model``'s allowed values, the fit's models)."""
MODEL_CODES = {m.name: m.code for m in ALL}
"""Model name -> kernel code."""
MODEL_SOFTMAX, MODEL_RELIABLE, MODEL_DEGRADING, MODEL_ADVERSARIAL = (
    MODEL_CODES['softmax'], MODEL_CODES['reliable'], MODEL_CODES['degrading'],
    MODEL_CODES['adversarial'])
"""The kernel codes the compiled kernels branch on."""
MODEL_DOC = ('How the advisor answers: '
             + '; '.join(f'{m.name} = {m.describe}' for m in ALL) + '.')
"""``AdvisorConfig.model``'s documentation, from every record's ``describe``."""


def model(name: str) -> AdvisorModel:
    """The record of ``name``; KeyError for an unknown model (configs validate names)."""
    return BY_NAME[name]
