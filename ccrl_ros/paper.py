"""Every number Gil, Stern & Edan publish, as data, each with the place in the paper it is from.

This module is the one home of the paper's numbers: the reproduction report
(``ccrl_ros.analysis.sweeps.reproduction``) and the fit of the open rules (``ccrl_ros.fit``)
read them from here. It imports nothing of the project, so every layer may use it.

What our copy of the paper gives (the text of the paper the project was given; its figures are
not in it):

* III.F: autonomous SP 63 % (world I, beta = 1.3) and 37 % (world II, beta = 0.7); expert
  (tau = 0.01) CCRL 99 % and 96 % (worlds I and II, full view; Lambda and Omega not given).
* III.B, Fig. 1 (the advisor alone, per tau): the figure itself is not in the text; the text
  says that tau = 0.01 reaches the goal in the optimal 13 steps in 100 % of the cases, and that
  tau = 1 (random) never reaches the optimal solution and needs 178 steps on average.
* III.F, Figs. 3 and 4 (world I, limited view, Lambda = 0.05; Fig. 3 without advice assessment,
  Fig. 4 with Omega = 1): the figures are not in the text; the text gives the expert's SP, 82 %
  without and 72 % with assessment, 53 % for the random advisor with assessment, that SP is
  lowest at tau = 0.3 with assessment, and "very low performance" without assessment,
  "especially ... when advice is random".
* III.G, Tables I (full view) and II (limited view), world I: per advisor level and method the
  best-scoring parameters, SP, HS and Score (eq. 8, W1 = W2 = 0.5). The gray marks of
  significance are not in the text.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

PAPER = 'Gil, Stern & Edan, "A Cognitive Robot Collaborative Reinforcement Learning Algorithm"'

FIGURES_IN_TEXT = False
"""Our copy of the paper is its text: Figs. 1-4 are captions only, so only the numbers the text
states about them are data here."""

SESSIONS_PER_CELL = 500
"""The paper's sample per parameter combination: five replications of 100 sessions (III.E)."""
REPLICATIONS = 5
SESSIONS = 100
EPISODES = 200
"""Episodes per session, and the step limit per episode (III.E)."""
K = 5
"""K of eqs. 1 and 3 (III.E)."""


@dataclass(frozen=True)
class PaperWorld:
    """One of the paper's two grid worlds, as its text describes it: the one home of these
    numbers (``config.paper_beta``, ``engine/calibrate.py`` and the claims below read them)."""

    obstacles: int
    """Obstacle cells (III.D)."""
    path_length: int
    """Steps of the shortest path from start to goal (III.D)."""
    beta: float
    """The best temperature decay of the autonomous learner, T = 1/n^beta (III.F)."""
    sp: float
    """The autonomous learner's SP (%) at that beta (III.F)."""


WORLDS: dict[str, PaperWorld] = {
    'I': PaperWorld(obstacles=60, path_length=13, beta=1.3, sp=63.0),
    'II': PaperWorld(obstacles=100, path_length=16, beta=0.7, sp=37.0),
}
"""The paper's worlds by name; any other world has no paper beta (``config.paper_beta``)."""


@dataclass(frozen=True)
class Claim:
    """One number the paper states, and where."""

    value: float
    where: str


PAPER_CLAIMS: dict[str, Claim] = {
    'beta_I': Claim(WORLDS['I'].beta, 'III.F, 1st paragraph: best beta 1.3 (world I) and 0.7 '
                    '(world II)'),
    'beta_II': Claim(WORLDS['II'].beta, 'III.F, 1st paragraph'),
    'auto_I': Claim(WORLDS['I'].sp, 'III.F, 1st paragraph: autonomous SP 63 % (world I)'),
    'auto_II': Claim(WORLDS['II'].sp, 'III.F, 1st paragraph: autonomous SP 37 % (world II)'),
    'expert_I': Claim(99.0, 'III.F, 1st paragraph: expert (tau = 0.01) CCRL 99 % (world I, '
                      'full view)'),
    'expert_II': Claim(96.0, 'III.F, 1st paragraph: expert CCRL 96 % (world II, full view)'),
    'fig3_expert': Claim(82.0, 'III.F, discussion of Fig. 4: "72% vs. 82%", expert without '
                         'assessment (Fig. 3, world I limited view, Lambda = 0.05)'),
    'fig4_expert': Claim(72.0, 'III.F, discussion of Fig. 4: expert with assessment '
                         '(Omega = 1)'),
    'fig4_random': Claim(53.0, 'III.F, discussion of Fig. 4: random advisor (tau = 1), "a 53 '
                         'percent success rate slightly below the autonomous value"'),
    'fig4_worst_tau': Claim(0.3, 'III.F, discussion of Fig. 4: "The worse performance appears '
                            'when the advisor\'s expertise is midway (tau = 0.3)"'),
    'fig1_expert_steps': Claim(13.0, 'III.B, Fig. 1: tau = 0.01 reaches the goal "in the '
                               'optimal number of steps (13 steps in this example)"'),
    'fig1_expert_optimal': Claim(100.0, 'III.B, Fig. 1: tau = 0.01 reaches the goal in the '
                                 'optimal 13 steps "in 100% of the cases"'),
    'fig1_random_steps': Claim(178.0, 'III.B, Fig. 1: a tau = 1 advisor "requires an average '
                               'of 178 steps"'),
    'fig1_random_optimal': Claim(0.0, 'III.B, Fig. 1: random action selections "do not '
                                 'achieve the optimal solution at all"'),
    'optimal_I': Claim(float(WORLDS['I'].path_length), 'III.D: shortest paths 13 (world I) '
                       'and 16 (world II) steps'),
    'optimal_II': Claim(float(WORLDS['II'].path_length), 'III.D'),
}
"""Single numbers from the paper's text, with their place."""

FIG3_RANDOM_WHERE = ('III.F, discussion of Fig. 3: without advice assessment "very low '
                     'performance ... especially seen when advice is random"; Fig. 4\'s '
                     'assessment "helps break this vicious cycle and improves performance"')
"""The one statement about Fig. 3's random advisor: a bound, not a number."""


@dataclass(frozen=True)
class Quote:
    """A statement of the paper, quoted as printed, and where."""

    text: str
    where: str


QUOTES: dict[str, Quote] = {
    'vicious_cycle': Quote('"vicious cycle"', 'III.F, discussion of Fig. 3'),
    'fig3_random': Quote('"resulting in very low performance ... especially ... when advice '
                         'is random"', 'III.F, discussion of Fig. 3'),
    'fig3_random_short': Quote('"very low performance"', 'III.F, discussion of Fig. 3'),
    'convergence': Quote('"if after 2K episodes the robot produces the same result ... it '
                         'stops asking"', 'II, the convergence rule after eq. 2'),
    'lambda_ar': Quote('"As Λ rises, high improvement is required and the robot asks for help '
                       'more frequently"', 'III.F'),
    'omega_skill': Quote('"When the advisor is skilled a use of high values of Ω achieves the '
                         'best performance, while when the advisor has limited or no skills '
                         'lower values of Ω result in better learning"', 'III.F'),
    'ia_uncertain': Quote('"When introducing less competent advisors, IA suffers from the same '
                          'problem ... bad advice leaves the robot uncertain, leading it to ask '
                          'for more advice"', 'III.G'),
    'combined_best': Quote('"Overall, the combined method achieves the best results"',
                           'III.G'),
    'ia_vs_ccrl': Quote('"IA performs better when assisted by skillful advisors (τ = 0.01, '
                        '0.1) and in average in the full view cases, while CCRL achieves '
                        'better results with lesser skilled advisors (τ = 0.3, 1) and in '
                        'average in the limited cases"', 'III.G'),
}
"""The paper's statements the reproduction report checks, as printed."""

FIG3_RANDOM_TEXT = 'very low'
"""The paper's word for Fig. 3's random advisor (:data:`FIG3_RANDOM_WHERE`); the fit reads it
as a bound: below Fig. 4's random SP (``PAPER_CLAIMS['fig4_random']``)."""
SKILLFUL_TAUS = (0.01, 0.1)
"""The advisors the paper calls skillful (III.G, ``QUOTES['ia_vs_ccrl']``)."""
LESSER_SKILLED_TAUS = (0.3, 1.0)
"""The advisors the paper calls lesser skilled (III.G, ``QUOTES['ia_vs_ccrl']``)."""


@dataclass(frozen=True)
class PaperRow:
    """One row of Table I or II (paper III.G)."""

    view: str
    tau: float | None
    """None: the 'All levels (average)' row."""
    method: str
    lam: float | None
    omega: float | None
    psi: float | None
    sp: float
    hs: float
    score: float

    @property
    def params(self) -> str:
        pairs = (('Λ', self.lam), ('Ω', self.omega), ('Ψ', self.psi))
        parts = [f'{s}={v:g}' for s, v in pairs if v is not None]
        return ', '.join(parts)

    @property
    def table(self) -> str:
        return 'Table I' if self.view == 'full' else 'Table II'

    @property
    def where(self) -> str:
        level = 'All levels' if self.tau is None else f'tau = {self.tau:g}'
        return f'III.G, {self.table} ({self.view} view), {level}, {self.method}'


def _rows(view: str, data: Sequence[tuple]) -> list[PaperRow]:
    return [PaperRow(view, *row) for row in data]


_N = None
PAPER_TABLES: list[PaperRow] = _rows('full', [  # Table I, "Scores for full view case"
    (0.01, 'ccrl', 0.05, 1, _N, 99, 292.2, 0.96),
    (0.01, 'ia', _N, _N, 0.7, 98, 268.6, 0.96),
    (0.01, 'combined', 0.3, 1, 1.0, 100, 96.8, 1.00),
    (0.1, 'ccrl', 0.3, 1, _N, 67, 825.2, 0.72),
    (0.1, 'ia', _N, _N, 1.0, 99, 200.5, 0.98),
    (0.1, 'combined', 0.3, 1, 1.0, 98, 156.2, 0.98),
    (0.3, 'ccrl', 0.9, 1, _N, 11, 593.6, 0.47),
    (0.3, 'ia', _N, _N, 1.3, 96, 747.9, 0.87),
    (0.3, 'combined', 0.05, 1, 1.0, 80, 623.7, 0.81),
    (1.0, 'ccrl', 0.9, 1, _N, 55, 271.4, 0.74),
    (1.0, 'ia', _N, _N, 0.1, 62, 915.1, 0.68),
    (1.0, 'combined', 0.05, 1, 0.3, 61, 308.8, 0.77),
    (_N, 'ccrl', 0.3, 1, _N, 55, 595.4, 0.69),
    (_N, 'ia', _N, _N, 0.7, 84, 988.9, 0.77),
    (_N, 'combined', 0.05, 1, 1.0, 82, 290.9, 0.88),
]) + _rows('limited', [  # Table II, "Scores for limited view case"
    (0.01, 'ccrl', 0.05, 7, _N, 80, 135.3, 0.85),
    (0.01, 'ia', _N, _N, 1.3, 82, 153.9, 0.86),
    (0.01, 'combined', 0.05, 7, 0.3, 73, 51.5, 0.84),
    (0.1, 'ccrl', 0.2, 1, _N, 66, 25.5, 0.78),
    (0.1, 'ia', _N, _N, 1.3, 80, 171.9, 0.82),
    (0.1, 'combined', 0.05, 1, 0.3, 67, 15.9, 0.80),
    (0.3, 'ccrl', 0.05, 1, _N, 59, 39.9, 0.69),
    (0.3, 'ia', _N, _N, 0.1, 60, 136.2, 0.62),
    (0.3, 'combined', 0.5, 1, 0.3, 60, 19.2, 0.72),
    (1.0, 'ccrl', 0.01, 1, _N, 63, 28.8, 0.74),
    (1.0, 'ia', _N, _N, 0.1, 63, 149.6, 0.63),
    (1.0, 'combined', 0.5, 1, 0.3, 61, 18.9, 0.73),
    (_N, 'ccrl', 0.3, 1, _N, 62, 27.9, 0.73),
    (_N, 'ia', _N, _N, 0.1, 63, 121.4, 0.66),
    (_N, 'combined', 0.05, 1, 0.3, 63, 17.4, 0.74),
])
"""Tables I (full view) and II (limited view) of world I, as printed (SP in %). The paper's
gray marks of significance did not survive in the text we have, so they are not compared."""

TABLE_TAUS = (0.01, 0.1, 0.3, 1.0)
"""The advisor levels of the paper's tables (its 'All levels' row averages over these)."""
TABLE_METHODS = ('ccrl', 'ia', 'combined')
FIG_LAMBDA = 0.05
"""Lambda of Figs. 3 and 4 (III.F)."""
FIG4_OMEGA = 1.0
"""Omega of Fig. 4 (III.F); Fig. 3 has no advice assessment (Omega = infinity here)."""
FIG1_TAUS = (0.01, 1.0)
"""The advisor levels the text quantifies for Fig. 1."""


def table_rows(view: str, tau: float | None) -> list[PaperRow]:
    """The rows of one block of Table I (full) or II (limited): one per method."""
    return [r for r in PAPER_TABLES if r.view == view and r.tau == tau]


def best_methods(view: str, tau: float | None) -> frozenset[str]:
    """The methods with the block's highest printed Score (several when the Scores tie)."""
    rows = table_rows(view, tau)
    top = max(r.score for r in rows)
    return frozenset(r.method for r in rows if r.score == top)


def blocks() -> list[tuple[str, float | None]]:
    """(view, tau) of every block of Tables I and II, in print order (tau None: All levels)."""
    out: list[tuple[str, float | None]] = []
    for r in PAPER_TABLES:
        if (r.view, r.tau) not in out:
            out.append((r.view, r.tau))
    return out
