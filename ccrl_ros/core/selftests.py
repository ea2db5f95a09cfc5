"""CCRL's self-tests (paper II, eqs. 1-4): when to ask for advice and whether to keep taking it.

:class:`Supervisor` holds the per-session state the tests need (episode results T_i, the
mislead count ML, whether advice was refused or the learner converged) and decides, before each
episode, its mode. The same class runs in the reference loop, in the supervisor node and in the
offline audit, so the decisions exist in one place; the numba kernels repeat it and are tested
against it.

Definitions (K is the window, n the episode about to run, episodes numbered from 1):

    T_c = mean(T_{n-K} .. T_{n-1})        T_p = mean(T_{n-2K} .. T_{n-K-1})
    IR  = (T_p - T_c) / T_p                                                  (1)
    ask for the whole episode n  if  IR < Lambda                            (2)
    after a guided episode n:  ML += 1  if  T_a(n) > mean(T_{n-K} .. T_{n-1})   (3)
    refuse advice for the rest of the session once  ML > Omega              (4)

Choices where the paper is silent (documented in docs/choices.md, each a MethodConfig field):
  * n <= 2K, IR undefined: ``warmup`` (default: learn autonomously).
  * convergence, "2K episodes with the same result": ``convergence`` = goal (default: the last
    2K results are equal *and* all reached the goal; taken literally the rule fires after the
    first 2K time-outs), literal, or off; ``convergence_sticky`` (default: stop for good).
  * T_i of an episode that missed the goal: ``failed_cost`` (default: the step limit).
  * ML judges only guided episodes in which advice was executed (``mislead_needs_help``).

Beyond the paper, ``assessment = trust`` replaces the permanent rejection of eq. (4) by a
reliability estimate that can recover (ML is still counted, for the record):

    after each judged guided episode (the episodes eq. 3 judges), with x = 1 if it was no worse
    than the recent mean (cost <= mean(T_{n-K} .. T_{n-1})) and x = 0 if it misled:
        a <- lambda * a + x        b <- lambda * b + (1 - x)          (a, b from trust_a, trust_b)
    before episode n, if the tests above say "guided" but a / (a + b) < trust_threshold, the
    advisor is distrusted: the episode runs without advice (mode rejected; ``rejected_at`` is
    the first such episode) -- unless it is a probe: trust_probe > 0 and the last guided
    episode is at least trust_probe episodes ago. A probe is an ordinary guided episode, judged
    like any other, so an advisor whose advice has become good earns its trust back (a few good
    probes lift the mean over the threshold; forgetting lets recent outcomes outweigh old ones).

With the defaults (a = b = 1, lambda = 0.9, threshold 0.25) two misleads in a row give
a / (a + b) = 0.23: distrust, as early as Omega = 1's rejection; one mislead (0.32), or two with
a good episode between them (0.39), do not.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from ccrl_ros.config import MethodConfig

MODE_AUTONOMOUS = 0
"""The learner acts alone this episode."""
MODE_GUIDED = 1
"""The learner asks the advisor during this episode (every step for CCRL, when unsure for the
combined method)."""
MODE_REJECTED = 2
"""Advice has been refused for good (ML > Omega): the learner acts alone."""
MODE_CONVERGED = 3
"""The convergence rule fired: the learner acts alone."""
MODE_WARMUP = 4
"""The first 2K episodes, before IR is defined, learned autonomously."""
MODE_NAMES = ('autonomous', 'guided', 'rejected', 'converged', 'warmup')


def improvement_rate(costs: list[float], k: int) -> tuple[float, float, float]:
    """(IR, T_c, T_p) from the episode costs so far (eq. 1); NaN while fewer than 2K."""
    if len(costs) < 2 * k:
        return math.nan, math.nan, math.nan
    t_c = 0.0
    for c in costs[-k:]:
        t_c += c
    t_c = t_c / k
    t_p = 0.0
    for c in costs[-2 * k:-k]:
        t_p += c
    t_p = t_p / k
    return (t_p - t_c) / t_p, t_c, t_p


def recent_mean(costs: list[float], k: int) -> float:
    """mean(T_{n-K} .. T_{n-1}), the reference of the mislead test (eq. 3)."""
    if len(costs) < k:
        return math.nan
    total = 0.0
    for c in costs[-k:]:
        total += c
    return total / k


@dataclass(frozen=True)
class Decision:
    """The supervisor's decision for one episode, with the numbers behind it."""

    episode: int
    mode: int
    ir: float
    t_c: float
    t_p: float
    ml: int

    @property
    def guided(self) -> bool:
        return self.mode == MODE_GUIDED

    @property
    def mode_name(self) -> str:
        return MODE_NAMES[self.mode]


@dataclass
class Supervisor:
    """Per-session state of the CCRL self-tests."""

    cfg: MethodConfig
    max_steps: int
    costs: list[float] = field(default_factory=list)
    """T_i of every finished episode, in order."""
    reached: list[bool] = field(default_factory=list)
    """Whether each finished episode reached the goal."""
    ml: int = 0
    """Mislead count ML (eq. 3)."""
    rejected_at: int = 0
    """First episode run with advice refused (0: never)."""
    converged_at: int = 0
    """First episode run after the convergence rule fired (0: never)."""
    pending: Decision | None = None
    trust_a: float = math.nan
    """The trust posterior's a (assessment = trust)."""
    trust_b: float = math.nan
    """The trust posterior's b."""
    last_guided: int = 0
    """The last episode run guided (0: none), for the trust probes."""

    def __post_init__(self) -> None:
        if math.isnan(self.trust_a):
            self.trust_a = self.cfg.trust_a
        if math.isnan(self.trust_b):
            self.trust_b = self.cfg.trust_b

    @property
    def trusting(self) -> bool:
        """Whether the trust assessment replaces the count of eq. (4)."""
        return self.cfg.assessment == 'trust'

    @property
    def trust(self) -> float:
        """The posterior mean a / (a + b)."""
        return self.trust_a / (self.trust_a + self.trust_b)

    @property
    def asks(self) -> bool:
        """Whether this method uses the episode-level tests at all."""
        return self.cfg.method in ('ccrl', 'combined')

    def cost(self, steps: int, reached: bool) -> float:
        """T_i of an episode (see ``failed_cost``)."""
        if reached or self.cfg.failed_cost == 'steps':
            return float(steps)
        return float(self.max_steps)

    def _converged(self) -> bool:
        rule = self.cfg.convergence
        window = 2 * self.cfg.k
        if rule == 'off' or len(self.costs) < window:
            return False
        last = self.costs[-window:]
        if any(c != last[0] for c in last):
            return False
        return rule == 'literal' or all(self.reached[-window:])

    def decide(self) -> Decision:
        """The mode of the next episode (called once before each episode)."""
        n = len(self.costs) + 1
        ir, t_c, t_p = improvement_rate(self.costs, self.cfg.k)
        if not self.asks:
            mode = MODE_AUTONOMOUS
        elif self.rejected_at and not self.trusting:
            mode = MODE_REJECTED
        elif self.converged_at and self.cfg.convergence_sticky:
            mode = MODE_CONVERGED
        elif self._converged():
            mode = MODE_CONVERGED
            if not self.converged_at:
                self.converged_at = n
        elif math.isnan(ir):
            mode = MODE_GUIDED if self.cfg.warmup == 'guided' else MODE_WARMUP
        elif ir < self.cfg.lam:
            mode = MODE_GUIDED
        else:
            mode = MODE_AUTONOMOUS
        if mode == MODE_GUIDED and self.trusting and self.trust < self.cfg.trust_threshold:
            probe = self.cfg.trust_probe > 0 and n - self.last_guided >= self.cfg.trust_probe
            if not probe:
                mode = MODE_REJECTED
                if not self.rejected_at:
                    self.rejected_at = n
        if mode == MODE_GUIDED:
            self.last_guided = n
        self.pending = Decision(episode=n, mode=mode, ir=ir, t_c=t_c, t_p=t_p, ml=self.ml)
        return self.pending

    def record(self, steps: int, reached: bool, helped_steps: int) -> None:
        """Take the result of the episode just decided; update ML and the rejection."""
        decision = self.pending
        if decision is None or decision.episode != len(self.costs) + 1:
            raise RuntimeError('record() without a matching decide()')
        cost = self.cost(steps, reached)
        judged = decision.guided and (helped_steps > 0 or not self.cfg.mislead_needs_help)
        if judged:
            reference = recent_mean(self.costs, self.cfg.k)
            if not math.isnan(reference):
                misled = cost > reference
                if misled:
                    self.ml += 1
                    if (self.ml > self.cfg.omega and not self.rejected_at
                            and not self.trusting):
                        self.rejected_at = decision.episode + 1
                if self.trusting:
                    lam = self.cfg.trust_forget
                    self.trust_a = lam * self.trust_a + (0.0 if misled else 1.0)
                    self.trust_b = lam * self.trust_b + (1.0 if misled else 0.0)
        self.costs.append(cost)
        self.reached.append(bool(reached))
        self.pending = None
