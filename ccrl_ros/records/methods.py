"""One record per advice-request method: every layer reads its traits here.

A :class:`Method` says what a method is (its label, the collaboration parameters it uses, its
kernel code) and how it behaves (whether it asks per step, runs CCRL's episode tests, spends a
budget, lets the teacher decide, takes several advisors). The code paths that differ per
method live in :class:`ccrl_ros.core.agent.Learner` (reference) and
:mod:`ccrl_ros.engine.kernels` (numba); adding a method is adding a record here and those two
paths (``docs/architecture.md``, "How to add a method"). Pure data: imports nothing.
"""
from __future__ import annotations

from dataclasses import dataclass

from ccrl_ros.records import check_codes

PARAMS = ('tau', 'lam', 'omega', 'psi')
"""The collaboration parameters a sweep expands, in the order of the combination columns."""

# The per-step request tests (Method.request; Learner.wants_advice, the kernels' ASK_* kinds).
NEVER = 'never'
"""Never asks (autonomous)."""
GUIDED = 'guided'
"""Every step of a guided episode (ccrl)."""
WIDTH = 'width'
"""Where the learner's Q range is below Psi (eq. 5: ia; ask_uncertain, budgeted)."""
GUIDED_WIDTH = 'guided_width'
"""Both: a guided episode and a Q range below Psi (combined)."""
ALWAYS = 'always'
"""Every step while the budget lasts (early)."""
TEACHER = 'teacher'
"""Where the teacher's importance max Q* - min Q* exceeds ``importance``."""
STUDENT = 'student'
"""Where the learner's Q range exceeds ``student_importance`` (ask_important)."""


@dataclass(frozen=True)
class Method:
    """The traits of one method (see the module docstring)."""

    name: str
    """The value of ``MethodConfig.method``."""
    label: str
    """The name in tables and reports."""
    code: int
    """The kernel code (``engine.kernels``); the index of the record in :data:`ALL`."""
    uses: tuple[str, ...]
    """The collaboration parameters (of :data:`PARAMS`) the method reads; a sweep expands
    only these, and an unused one cannot change a session."""
    request: str
    """Its per-step request test: NEVER, GUIDED, WIDTH, GUIDED_WIDTH, ALWAYS, TEACHER or
    STUDENT (the module's constants)."""
    paper: bool = False
    """One of the paper's four methods (the others are the budgeted baselines)."""
    per_step: bool = False
    """It asks step by step, so its AR counts the episodes with at least one request (else
    AR counts guided episodes)."""
    episode_tests: bool = False
    """It runs CCRL's episode-level tests (eqs. 1-4): guided, autonomous, rejected modes."""
    budgeted: bool = False
    """It spends ``MethodConfig.budget`` advised steps per session."""
    teacher_initiated: bool = False
    """The teacher decides when to advise (Torrey & Taylor 2013)."""
    watches: bool = False
    """The teacher must see every state for its importance (max Q* - min Q*), so a person
    behind a teleop node cannot be its advisor."""
    corrects_mistakes: bool = False
    """The learner draws its own move first; advice replaces it only where it differs."""
    multi_advisor: bool = False
    """It accepts several advisors (``SessionConfig.advisors``)."""

    @property
    def asks(self) -> bool:
        """Whether it ever consults an advisor (every method but autonomous)."""
        return bool(self.uses)

    @property
    def collaborative(self) -> bool:
        """Scored against the other advice-taking methods (eq. 8's groups)."""
        return self.asks


ALL: tuple[Method, ...] = (
    Method('autonomous', 'Autonomous', 0, (), NEVER, paper=True, multi_advisor=True),
    Method('ccrl', 'CCRL', 1, ('tau', 'lam', 'omega'), GUIDED, paper=True,
           episode_tests=True, multi_advisor=True),
    Method('ia', 'IA', 2, ('tau', 'psi'), WIDTH, paper=True, per_step=True,
           multi_advisor=True),
    Method('combined', 'Combined', 3, ('tau', 'lam', 'omega', 'psi'), GUIDED_WIDTH,
           paper=True, episode_tests=True, multi_advisor=True),
    Method('early', 'Early advising', 4, ('tau',), ALWAYS, per_step=True, budgeted=True,
           teacher_initiated=True),
    Method('importance', 'Importance advising', 5, ('tau',), TEACHER, per_step=True,
           budgeted=True, teacher_initiated=True, watches=True),
    Method('mistake', 'Mistake correcting', 6, ('tau',), TEACHER, per_step=True,
           budgeted=True, teacher_initiated=True, watches=True, corrects_mistakes=True),
    Method('ask_uncertain', 'Ask uncertain', 7, ('tau', 'psi'), WIDTH, per_step=True,
           budgeted=True),
    Method('ask_important', 'Ask important', 8, ('tau',), STUDENT, per_step=True,
           budgeted=True),
)
"""Every method, in kernel-code order: the paper's four, then the budgeted baselines."""
check_codes(ALL, 'Method')

BY_NAME: dict[str, Method] = {m.name: m for m in ALL}
"""Method name -> record."""

NAMES = tuple(m.name for m in ALL)
"""Every method name (``MethodConfig.method``'s allowed values)."""
PAPER = tuple(m.name for m in ALL if m.paper)
"""The paper's methods."""
BUDGETED = tuple(m.name for m in ALL if m.budgeted)
"""The budgeted action-advising baselines (Torrey & Taylor 2013; Amir et al. 2016)."""
COLLABORATIVE = tuple(m.name for m in ALL if m.collaborative)
"""The advice-taking methods, scored against each other (eq. 8)."""
MULTI_ADVISOR = tuple(m.name for m in ALL if m.multi_advisor)
"""The methods that accept several advisors."""


def method(name: str) -> Method:
    """The record of ``name``; KeyError for an unknown method (configs validate names)."""
    return BY_NAME[name]
