"""CCRL's self-tests (paper II, eqs. 1-4): when to ask for advice and whether to keep taking it.

``Supervisor`` holds the per-session state the tests need (episode results T_i, the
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
  * eq. (3)'s reference (``mislead_reference``): the K episodes just before the judged one
    (default), or ``before_run``: the K episodes before the run of consecutive guided
    episodes it belongs to (``run_start``, its first episode) -- the paper's "the K episodes
    previous to the assisted episodes"; and its test (``mislead_compare``): worse (T_a > the
    mean, default) or ``not_better`` (T_a >= the mean).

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

Several advisors (``SessionConfig.advisors``, ``n_advisors`` here): each advisor i has its own
assessment -- its own count ML_i (count) or posterior (a_i, b_i) (trust) -- and is judged only
on the guided episodes it advised:

    advisor i is refused   (count) if ML_i > Omega;   (trust) if a_i / (a_i + b_i) < threshold
    before episode n, if the tests say "guided":
        count: if every advisor is refused the episode is rejected (as eq. 4 for one advisor:
               ``rejected_at`` is the episode after the guided one that refused the last one);
        trust: if every advisor is distrusted the episode is rejected, unless it is a probe
               (trust_probe > 0 and the last guided episode >= trust_probe episodes ago); a
               probe asks all advisors;
        the episode's ranking ``order`` = the advisors not refused (a probe: all), most trusted
        first: highest a_i / (a_i + b_i) under trust, fewest misleads ML_i under count; ties to
        the lower index.
    each step that asks goes to the first advisor of ``order`` that can answer now (in a
    limited view: that sees the robot); if none can, the request is unanswered (unavailable).
    after a guided episode that eq. (3) judges, the outcome x (misled or not) is charged to one
    advisor, the episode's main advisor: the one whose answers were executed most often in it
    (ties to the one ranked first; no answer executed, with mislead_needs_help = false:
    order[0], the one asked first). Only its ML_i, or its posterior, changes.

So in a limited view an expert that sees the robot only in the field of view and a novice that
sees it everywhere share an episode: the more trusted one answers where it can, the other fills
in elsewhere, and the episode is charged to whichever gave most of its advice (splitting the
blame of one episode outcome between them would make them indistinguishable). A refused
advisor is never asked, so once the novice is refused the expert advises alone, is charged
with the episodes it advises, and is judged on its own merits. Methods without the episode
tests (ia, autonomous) rank all advisors by index (no assessment). With one advisor all of this
reduces to the rules above (``ml`` is then ML_0; with several it is the sum of the ML_i).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

from ccrl_ros.config import MethodConfig
from ccrl_ros.records import methods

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
    order: tuple[int, ...] = ()
    """The advisors to ask this episode, most trusted first (several advisors: see above)."""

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
    n_advisors: int = 1
    """Advisors of the session, each assessed on its own."""
    advisor_ml: list[int] = field(default_factory=list)
    """ML_i per advisor (sums to ``ml``)."""
    advisor_a: list[float] = field(default_factory=list)
    """The trust posteriors' a_i (advisor 0's is also ``trust_a``)."""
    advisor_b: list[float] = field(default_factory=list)
    """The trust posteriors' b_i."""
    run_start: int = 0
    """The first episode of the current (or last) run of consecutive guided episodes."""

    def __post_init__(self) -> None:
        if math.isnan(self.trust_a):
            self.trust_a = self.cfg.trust_a
        if math.isnan(self.trust_b):
            self.trust_b = self.cfg.trust_b
        if self.n_advisors < 1:
            raise ValueError(f'n_advisors: got {self.n_advisors!r}, allowed an integer >= 1')
        extra = self.n_advisors - 1
        if not self.advisor_ml:
            self.advisor_ml = [self.ml] + [0] * extra
        if not self.advisor_a:
            self.advisor_a = [self.trust_a] + [self.cfg.trust_a] * extra
        if not self.advisor_b:
            self.advisor_b = [self.trust_b] + [self.cfg.trust_b] * extra

    def advisor_trust(self, i: int) -> float:
        """Advisor i's posterior mean a_i / (a_i + b_i)."""
        return self.advisor_a[i] / (self.advisor_a[i] + self.advisor_b[i])

    def refused(self, i: int) -> bool:
        """Whether advisor i is refused now (count: ML_i > Omega; trust: distrusted)."""
        if self.trusting:
            return self.advisor_trust(i) < self.cfg.trust_threshold
        return self.advisor_ml[i] > self.cfg.omega

    @staticmethod
    def main_advisor(order: Sequence[int], helped_by: Sequence[int]) -> int:
        """The advisor a judged episode is charged to: most executed answers, ties to the
        first of ``order``; order[0] if none was executed."""
        best = order[0]
        for i in order:
            if helped_by[i] > helped_by[best]:
                best = i
        return best

    def ranking(self, mode: int) -> tuple[int, ...]:
        """The advisors to ask in an episode of ``mode``, most trusted first."""
        everyone = range(self.n_advisors)
        if not self.asks:
            return tuple(everyone)
        if mode != MODE_GUIDED:
            return ()
        chosen = [i for i in everyone if not self.refused(i)] or list(everyone)  # a probe
        if self.trusting:
            return tuple(sorted(chosen, key=lambda i: (-self.advisor_trust(i), i)))
        return tuple(sorted(chosen, key=lambda i: (self.advisor_ml[i], i)))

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
        return methods.method(self.cfg.method).episode_tests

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
        if mode == MODE_GUIDED and self.trusting and all(
                self.refused(i) for i in range(self.n_advisors)):
            probe = self.cfg.trust_probe > 0 and n - self.last_guided >= self.cfg.trust_probe
            if not probe:
                mode = MODE_REJECTED
                if not self.rejected_at:
                    self.rejected_at = n
        if mode == MODE_GUIDED:
            if n == 1 or self.last_guided != n - 1:
                self.run_start = n
            self.last_guided = n
        self.pending = Decision(episode=n, mode=mode, ir=ir, t_c=t_c, t_p=t_p, ml=self.ml,
                                order=self.ranking(mode))
        return self.pending

    def record(self, steps: int, reached: bool, helped_steps: int,
               helped_by: Sequence[int] | None = None) -> None:
        """Take the result of the episode just decided; update ML and the rejection.

        ``helped_by[i]``: the steps advisor i answered (needed with several advisors; with one
        it is ``(helped_steps,)``)."""
        decision = self.pending
        if decision is None or decision.episode != len(self.costs) + 1:
            raise RuntimeError('record() without a matching decide()')
        if helped_by is None:
            if self.n_advisors != 1:
                raise ValueError('record(): helped_by is needed with several advisors')
            helped_by = (helped_steps,)
        elif len(helped_by) != self.n_advisors:
            raise ValueError(f'record(): helped_by has {len(helped_by)} entries, the session '
                             f'{self.n_advisors} advisors')
        cost = self.cost(steps, reached)
        needs_help = self.cfg.mislead_needs_help
        if decision.guided and (helped_steps > 0 or not needs_help):
            if self.cfg.mislead_reference == 'before_run':
                reference = recent_mean(self.costs[:self.run_start - 1], self.cfg.k)
            else:
                reference = recent_mean(self.costs, self.cfg.k)
            if not math.isnan(reference):
                if self.cfg.mislead_compare == 'not_better':
                    misled = cost >= reference
                else:
                    misled = cost > reference
                i = self.main_advisor(decision.order, helped_by)
                lam = self.cfg.trust_forget
                if misled:
                    self.ml += 1
                    self.advisor_ml[i] += 1
                if self.trusting:
                    self.advisor_a[i] = lam * self.advisor_a[i] + (0.0 if misled else 1.0)
                    self.advisor_b[i] = lam * self.advisor_b[i] + (1.0 if misled else 0.0)
                if (misled and not self.rejected_at and not self.trusting
                        and all(self.refused(i) for i in range(self.n_advisors))):
                    self.rejected_at = decision.episode + 1
                self.trust_a, self.trust_b = self.advisor_a[0], self.advisor_b[0]
        self.costs.append(cost)
        self.reached.append(bool(reached))
        self.pending = None
