"""Know the advisor of a recorded session: its skill and, for a person, the human side.

From a :class:`~ccrl_ros.analysis.runs.bag_episodes.RecordedRun` (the ``request_advice`` service
events, msg_docs/request_advice.md) every call to every advisor becomes a :class:`Call`: the
state asked about, what came back (by the kinds of ``protocol.NO_ADVICE_KINDS``) and how long
it took. Per advisor: its skill (``advisor_fit.estimate_skill`` over the answers) and the
human side (:class:`HumanSide`: response times, timeouts, "no advice", their trends over the
session). docs/analysis.md ("The advisor of a recorded session") describes each measure; a bag
without answered advice gives ``no advice recorded`` and no estimate.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from ccrl_ros.analysis.advisor.advisor_fit import Answer, SkillEstimate, estimate_skill
from ccrl_ros.analysis.runs.bag_episodes import AdviceCall, RecordedRun
from ccrl_ros.core.world import optimal_q
from ccrl_ros.protocol import (REQUEST_RECEIVED, REQUEST_SENT, RESPONSE_RECEIVED, RESPONSE_SENT,
                               decode_advice_reply, is_unseen, no_advice_kind)

NO_ADVICE = 'no advice recorded'
WHY = {
    'advice': 'a move',
    'declined': '"no advice" (the person sent a zero command)',
    'outside the view': '"no advice": the advisor cannot see the robot',
    'superseded': '"no advice": superseded by a newer request (the learner had given up)',
    'shutting down': '"no advice": the advisor was shutting down',
    'timed out': 'no command within the teleop timeout',
    'no advice': '"no advice" for another reason',
    'bad reply': 'a failure or malformed reply',
    'no reply': "no reply recorded (the learner's advice timeout, or the session ended)",
}
"""What a call got, by category (the reasons of msg_docs/request_advice.md and teleop.md)."""
OUTCOME = {'advice': 'advice', 'declined': 'no_advice', 'outside the view': 'no_advice',
           'superseded': 'no_advice', 'shutting down': 'no_advice', 'no advice': 'no_advice',
           'timed out': 'timeout', 'no reply': 'timeout', 'bad reply': 'failed'}
"""Category -> :data:`ccrl_ros.analysis.advisor.advisor_fit.OUTCOMES`."""
PLOT_FILES = ('advisor_skill.png', 'advisor_response.png')
PLOT_TITLES = {'advisor_skill.png': 'Advisor skill: likelihood of τ',
               'advisor_response.png': 'Advisor response times'}
ALPHA = 0.05


@dataclass
class Call:
    """One request to one advisor, as the bag recorded it."""

    advisor: int
    request_id: int
    episode: int
    step: int
    state: int
    in_view: bool
    move: int | None
    why: str
    """Its category (a key of :data:`WHY`)."""
    response_s: float | None
    """Seconds from request to reply (None: no reply, or no stamps)."""
    optimal: bool | None = None
    """Whether the move was optimal by Q* (None: no move)."""

    @property
    def outcome(self) -> str:
        return OUTCOME[self.why]


def categorise(call: AdviceCall) -> str:
    """The category of one recorded call (a key of :data:`WHY`)."""
    if call.move is not None:
        return 'advice'
    if not call.replied:
        return 'no reply'
    _rid, _move, text = decode_advice_reply(call.successful, call.reason)
    if call.successful or not is_unseen(text):
        return 'bad reply'
    return no_advice_kind(text)


def response_seconds(call: AdviceCall) -> float | None:
    """Request -> reply: the server's events (1 -> 2), else the learner's (0 -> 3)."""
    st = call.stamps
    for a, b in ((REQUEST_RECEIVED, RESPONSE_SENT), (REQUEST_SENT, RESPONSE_RECEIVED)):
        if a in st and b in st and st[b] >= st[a]:
            return (st[b] - st[a]) * 1e-9
    return None


def session_calls(run: RecordedRun, q_star: np.ndarray | None = None) -> list[Call]:
    """Every recorded call of the complete episodes, in request order."""
    world = run.world
    advisors = run.config.advisor_list
    if q_star is None:
        q_star = optimal_q(run.transitions(), advisors[0].gamma)
    out = []
    for ep in run.episodes:
        for step in sorted(ep.calls):
            for c in ep.calls[step]:
                state = world.index(c.cell) if world.inside(c.cell) else -1
                if state < 0:
                    continue  # a request for a cell outside the grid: not a question asked
                acfg = advisors[c.advisor] if c.advisor < len(advisors) else advisors[0]
                in_view = acfg.view == 'full' or world.in_view(c.cell)
                optimal = None
                if c.move is not None:
                    row = q_star[state]
                    optimal = bool(row[c.move] >= row.max() - 1e-9)
                out.append(Call(advisor=c.advisor, request_id=c.request_id,
                                episode=ep.episode, step=step, state=state, in_view=in_view,
                                move=c.move, why=categorise(c), response_s=response_seconds(c),
                                optimal=optimal))
    out.sort(key=lambda c: c.request_id)
    return out


# -- the human side -------------------------------------------------------------------------

@dataclass
class Trend:
    """How one quantity changed over the episodes of the session."""

    what: str
    n: int
    statistic: float = math.nan
    """Spearman's rho (response time), the logistic slope per episode (not answered), or the
    change in the share optimal from the first to the second half (skill)."""
    p: float = math.nan
    slope: float = math.nan
    """Theil-Sen slope (s per episode) of the response time; for 'not answered' the odds
    ratio per 10 episodes; unused for the skill."""
    slope_ci: tuple[float, float] = (math.nan, math.nan)
    first: float = math.nan
    """The value in the first half of the requests (median s, or a share)."""
    last: float = math.nan
    """... and in the second half."""
    note: str = ''
    """Why there is no test (replaces the text)."""
    detail: str = ''
    """More, appended to the text."""

    @property
    def significant(self) -> bool:
        return self.p == self.p and self.p < ALPHA

    def text(self) -> str:
        if self.note:
            return f'{self.what}: {self.note}'
        sig = 'significant' if self.significant else 'not significant'
        return (f'{self.what}: {self.first:.3g} in the first half, {self.last:.3g} in the '
                f'second (p = {self.p:.2g}, {sig} at 5 %)'
                + (f'; {self.detail}' if self.detail else ''))

    def as_dict(self) -> dict:
        return {'what': self.what, 'n': self.n, 'statistic': self.statistic, 'p': self.p,
                'slope': self.slope, 'slope_ci': list(self.slope_ci), 'first_half': self.first,
                'second_half': self.last, 'significant': self.significant, 'note': self.note,
                'text': self.text()}


@dataclass
class HumanSide:
    """Response times, unanswered requests and their trends for one advisor."""

    requests: int
    by_why: dict[str, int]
    times: np.ndarray
    """Seconds from request to reply of the calls the advisor answered itself (a move or a
    zero command), in request order."""
    trends: list[Trend] = field(default_factory=list)

    @property
    def median(self) -> float:
        return float(np.median(self.times)) if self.times.size else math.nan

    def quantiles(self) -> tuple[float, float]:
        if not self.times.size:
            return math.nan, math.nan
        return float(np.quantile(self.times, 0.25)), float(np.quantile(self.times, 0.75))

    @property
    def timeouts(self) -> int:
        return self.by_why.get('timed out', 0) + self.by_why.get('no reply', 0)

    @property
    def no_advice(self) -> int:
        return sum(v for k, v in self.by_why.items() if OUTCOME[k] == 'no_advice')

    def as_dict(self) -> dict:
        q1, q3 = self.quantiles()
        t = self.times
        return {'requests': self.requests, 'by_reply': dict(self.by_why),
                'timeouts': self.timeouts, 'no_advice': self.no_advice,
                'response_s': {'n': int(t.size), 'median': self.median, 'q25': q1, 'q75': q3,
                               'iqr': q3 - q1, 'mean': float(t.mean()) if t.size else math.nan,
                               'min': float(t.min()) if t.size else math.nan,
                               'max': float(t.max()) if t.size else math.nan},
                'trends': [tr.as_dict() for tr in self.trends]}


def _halves(n: int) -> tuple[slice, slice]:
    return slice(0, n // 2), slice(n // 2, n)


def response_trend(episodes: np.ndarray, times: np.ndarray) -> Trend:
    from scipy import stats
    tr = Trend('response time (s)', int(times.size))
    if times.size < 4 or np.all(times == times[0]) or np.all(episodes == episodes[0]):
        tr.note = f'too few distinct answers for a trend ({times.size} timed)'
        return tr
    rho, p = stats.spearmanr(episodes, times)
    slope, _icpt, lo, hi = stats.theilslopes(times, episodes)
    a, b = _halves(times.size)
    tr.statistic, tr.p, tr.slope, tr.slope_ci = float(rho), float(p), float(slope), (
        float(lo), float(hi))
    tr.first, tr.last = float(np.median(times[a])), float(np.median(times[b]))
    tr.detail = (f'Spearman rho = {rho:.2g} with the episode, Theil-Sen slope '
                 f'{slope:+.3g} s per episode [{lo:+.3g}, {hi:+.3g}]')
    return tr


def unanswered_trend(episodes: np.ndarray, unanswered: np.ndarray) -> Trend:
    tr = Trend('share of requests not answered with a move', int(unanswered.size))
    a, b = _halves(unanswered.size)
    if unanswered.size < 4 or unanswered.all() or not unanswered.any() \
            or np.all(episodes == episodes[0]):
        k = int(unanswered.sum())
        tr.note = f'{k} of {unanswered.size} not answered: no trend to test'
        return tr
    import statsmodels.api as sm
    tr.first, tr.last = float(unanswered[a].mean()), float(unanswered[b].mean())
    try:
        fit = sm.Logit(unanswered.astype(float), sm.add_constant(episodes.astype(float))
                       ).fit(disp=0)
        beta, p = float(fit.params[1]), float(fit.pvalues[1])
        lo, hi = (float(x) for x in fit.conf_int()[1])
    except Exception as err:  # noqa: BLE001 - separation: report the halves, no test
        tr.note = (f'{tr.first:.3g} in the first half, {tr.last:.3g} in the second (no '
                   f'logistic fit: {str(err).splitlines()[0][:60]})')
        return tr
    if not fit.mle_retvals.get('converged', True) or not all(
            math.isfinite(v) for v in (beta, p, lo, hi)):
        # Quasi-separation (nearly every request unanswered, as a person who let them time
        # out): the fit runs off to huge slopes whose odds overflow; no test, the halves.
        tr.note = (f'{tr.first:.3g} in the first half, {tr.last:.3g} in the second (the '
                   'logistic fit did not converge)')
        return tr
    tr.statistic, tr.p = beta, p
    tr.slope, tr.slope_ci = _odds(beta), (_odds(lo), _odds(hi))
    tr.detail = (f'logistic regression on the episode: odds x{tr.slope:.3g} per 10 episodes '
                 f'[{tr.slope_ci[0]:.3g}, {tr.slope_ci[1]:.3g}]')
    return tr


def _odds(beta: float) -> float:
    """The odds ratio over 10 episodes; inf past the float range, never OverflowError."""
    return math.exp(10 * beta) if 10 * beta < 709 else math.inf


def skill_trend(optimal: np.ndarray, drift_p: float) -> Trend:
    from scipy import stats
    tr = Trend('share of answers that were optimal', int(optimal.size))
    if optimal.size < 4:
        tr.note = f'{optimal.size} answers in view: too few for a trend'
        return tr
    a, b = _halves(optimal.size)
    x, y = optimal[a], optimal[b]
    tr.first, tr.last = float(x.mean()), float(y.mean())
    table = [[int(x.sum()), int((~x).sum())], [int(y.sum()), int((~y).sum())]]
    tr.p = float(stats.fisher_exact(table)[1])
    tr.statistic = tr.last - tr.first
    if drift_p == drift_p:
        tr.detail = (f"the skill fit's drift test (degrading vs softmax, meaningful when "
                     f'softmax fits): p = {drift_p:.2g}')
    return tr


def human_side(calls: Sequence[Call], drift_p: float = math.nan) -> HumanSide:
    by_why: dict[str, int] = {}
    for c in calls:
        by_why[c.why] = by_why.get(c.why, 0) + 1
    timed = [c for c in calls if c.response_s is not None and c.why in ('advice', 'declined')]
    times = np.array([c.response_s for c in timed], dtype=np.float64)
    side = HumanSide(requests=len(calls), by_why=by_why, times=times)
    episodes = np.array([c.episode for c in calls], dtype=np.int64)
    side.trends.append(response_trend(np.array([c.episode for c in timed], dtype=np.int64),
                                      times))
    side.trends.append(unanswered_trend(episodes, np.array(
        [c.move is None for c in calls], dtype=bool)))
    side.trends.append(skill_trend(np.array(
        [bool(c.optimal) for c in calls if c.move is not None and c.in_view], dtype=bool),
        drift_p))
    return side


# -- per advisor, and the section ------------------------------------------------------------

@dataclass
class AdvisorReport:
    """One advisor of the session: who answered, its skill, its human side."""

    index: int
    model: str
    """The advisor model the session configured (a person has none: what it was simulated
    with, or the default softmax)."""
    view: str
    kind: str
    """'simulated advisor', 'a person (teleop) or an external advisor', or '' (no reply)."""
    calls: list[Call]
    estimate: SkillEstimate
    human: HumanSide
    match: dict[str, Any] | None = None
    """What suits this advisor (ccrl_ros.studies.advisor_match), when computed."""

    def as_dict(self) -> dict:
        out = {'index': self.index, 'view': self.view, 'configured_model': self.model,
               'kind': self.kind, 'skill': self.estimate.as_dict(),
               'human': self.human.as_dict()}
        if self.match is not None:
            out['match'] = self.match
        return out


@dataclass
class AdvisorSection:
    """The advisor part of ``ccrl analyze``'s output for one run."""

    status: str
    """'estimated' or :data:`NO_ADVICE`."""
    message: str
    advisors: list[AdvisorReport] = field(default_factory=list)
    plots: list[str] = field(default_factory=list)

    def as_dict(self) -> dict:
        return {'status': self.status, 'message': self.message,
                'advisors': [a.as_dict() for a in self.advisors]}


MatchHook = Callable[[RecordedRun, AdvisorSection, dict], None]
"""``match(run, section, measures)``: fills each advisor's ``match`` (ccrl_ros.studies)."""


def advisor_lines(section: AdvisorSection | None) -> list[str]:
    """The advisor part of ``ccrl analyze``'s terminal output."""
    if section is None:
        return []
    if section.status == NO_ADVICE:
        return [section.message]
    out = []
    for a in section.advisors:
        c = a.estimate.counts
        head = f'advisor {a.index} ({a.kind or "no reply"})'
        if a.estimate.n:
            out.append(f'{head}: {a.estimate.summary()}')
        else:
            out.append(f'{head}: no answer in its view to fit ({c["requests"]} requests)')
        h = a.human
        q1, q3 = h.quantiles()
        out.append(f'advisor {a.index}: {h.requests} requests, {c["fitted"]} answers fitted, '
                   f'{c["outside_view"]} outside the view, {h.no_advice} "no advice", '
                   f'{h.timeouts} timed out; request -> reply median {h.median:.3g} s '
                   f'[IQR {q1:.3g}-{q3:.3g}]')
        for tr in h.trends:
            if tr.significant:
                out.append(f'advisor {a.index}: changed over the session: {tr.text()}')
        if a.match is not None:
            out.append(f'advisor {a.index}: {a.match["text"]}')
    return out


def _kind(run: RecordedRun, index: int) -> str:
    replies = [c for ep in run.episodes for cs in ep.calls.values() for c in cs
               if c.advisor == index and c.replied]
    if not replies:
        return ''
    with_importance = sum(1 for c in replies if c.importance is not None)
    if with_importance == len(replies):
        return 'simulated advisor'
    if with_importance == 0:
        return 'a person (teleop) or an external advisor'
    return 'mixed: some replies from a simulated advisor'


def advisor_section(run: RecordedRun) -> AdvisorSection:
    """Every advisor's skill and human side (module docstring); its plots are
    :func:`ccrl_ros.analysis.runs.advisor_plots.write_plots` (below this module's records)."""
    if not run.has_advice_events:
        return AdvisorSection(NO_ADVICE, 'no advice recorded: the bag has no request_advice '
                              'service events, so no answer of an advisor can be read')
    advisors = run.config.advisor_list
    trans = run.transitions()
    q_star = optimal_q(trans, advisors[0].gamma)
    calls = session_calls(run, q_star)
    answered = [c for c in calls if c.move is not None]
    if not answered:
        return AdvisorSection(NO_ADVICE, f'no advice recorded: {len(calls)} request'
                              f'{"s" if len(calls) != 1 else ""} to an advisor, none answered '
                              'with a move; no skill estimate')
    section = AdvisorSection('estimated', '')
    for i, acfg in enumerate(advisors):
        mine = [c for c in calls if c.advisor == i]
        answers = [Answer(state=c.state, move=c.move, episode=c.episode, in_view=c.in_view,
                          outcome=c.outcome) for c in mine]
        est = estimate_skill(trans, acfg.gamma, answers, n_episodes=run.config.episodes,
                             q_star=q_star)
        section.advisors.append(AdvisorReport(
            index=i, model=acfg.model, view=acfg.view, kind=_kind(run, i), calls=mine,
            estimate=est, human=human_side(mine, est.drift_p)))
    fitted = [a for a in section.advisors if a.estimate.n]
    section.message = '; '.join(
        f'advisor {a.index} {a.estimate.summary()}' for a in fitted) or \
        "answers only outside the advisors' field of view: counted, not fitted"
    return section
