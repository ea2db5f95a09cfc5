"""The advisor section of ``report.html`` (:mod:`ccrl_ros.analysis.runs.report_html`): per advisor
its skill from its answers, the model comparison, the human side and, when ``ccrl analyze``
searched for it, the collaboration that suits it."""
from __future__ import annotations

from typing import Any

from ccrl_ros.analysis.runs.advisor_plots import CAPTIONS
from ccrl_ros.analysis.runs.advisor_session import NO_ADVICE, PLOT_TITLES, AdvisorSection
from ccrl_ros.analysis.runs.page import _table, esc, figure_html
from ccrl_ros.records import advisor_models


def _match_html(m: dict[str, Any]) -> str:
    out = [f'<div class="verdict ok" data-match="1">{esc(m["text"][0].upper() + m["text"][1:])}'
           '</div>']
    points = m['points']
    header = ['method', 'parameters', 'SP %', 'HS', 'Score'] + [
        f'SP % at {p["advisor"]}' for p in points[1:]]
    rows, classes = [], []
    for e in m['by_method']:
        rows.append([e['method'], e['parameters'], e['sp'], e['hs'], e['score']]
                    + [p['sp'] for p in e['per_point'][1:]])
        classes.append('best' if e['text'] == m['best']['text'] else '')
    s = m['session']
    rows.append([f'this session: {s["method"]}', s['parameters'], s['sp'], s['hs'],
                 s['score']] + [p['sp'] for p in s['per_point'][1:]])
    classes.append('')
    out.append(f'<p>Best per method for an advisor of {esc(points[0]["advisor"])} (engine '
               'sessions of this world, rules, learner and session length; Score of eq. 8 '
               'normalised over the grid at that skill):</p>')
    out.append(_table(header, rows, classes, ' class="match"'))
    size = m['size']
    out.append(
        f'<p class="sub">Highest SP: {esc(m["best_sp"]["text"])} ({m["best_sp"]["sp"]:.0f} % '
        f'with HS {m["best_sp"]["hs"]:.0f}). Best mean Score over the interval: '
        f'{esc(m["robust"]["text"])} ({m["robust"]["mean_score"]:.2f}). Autonomous learning: '
        f'SP {m["autonomous_sp"]:.0f} %. Search: {size["grid_combinations"]} combinations x '
        f'{size["sessions"]} sessions, then {size["finalists"]} finalists x '
        f'{size["confirm_sessions"]} fresh sessions, at {size["skill_points"]} skill '
        f'point(s): {size["engine_sessions"]} sessions of {size["episodes"]} episodes in '
        f'{size["seconds"]:.0f} s (seed {size["seed"]}; <code>--match-sessions</code> sets the '
        'size, 0 skips it).</p>')
    return '\n'.join(out)


def _advisor_html(a: Any) -> str:
    est = a.estimate
    c = est.counts
    out = [f'<div class="advisor" data-advisor="{a.index}"><h3>Advisor {a.index}: '
           f'{esc(a.kind or "no reply recorded")}</h3>',
           f'<p class="sub">view {esc(a.view)}; configured as {esc(a.model)} (a simulated '
           'advisor answers by it; a person has none)</p>']
    if est.n:
        out.append(f'<div class="verdict ok" data-skill="1">Behaves like '
                   f'{esc(est.summary()[len("behaves like "):])}</div>')
    else:
        out.append('<div class="warn">No answer in the advisor\'s view to fit.</div>')
    out.append('<div class="cols"><div><h4>Requests</h4>')
    h = a.human
    rows = [('requests', c['requests']), ('answers fitted (a move, in view)', c['fitted']),
            ('answers outside the field of view (counted, not fitted)', c['outside_view']),
            ('"no advice"', c['no_advice']), ('timed out / no reply', c['timeout']),
            ('failed or malformed replies', c['failed'])]
    rows += [(f'  reply: {why}', n) for why, n in sorted(h.by_why.items())]
    out.append(_table(('', 'count'), rows))
    q1, q3 = h.quantiles()
    out.append('<h4>Request → reply</h4>')
    d = h.as_dict()['response_s']
    out.append(_table(('', 's'), [('answers timed', d['n']), ('median', d['median']),
                                  ('interquartile range', f'{q1:.3g} – {q3:.3g}'),
                                  ('mean', d['mean']), ('min', d['min']), ('max', d['max'])]))
    out.append('</div><div>')
    if est.fits:
        out.append('<h4>Advisor models (AIC; best marked)</h4>')
        fit_rows: list[tuple[Any, ...]] = []
        classes: list[str] = []
        for name, f in est.fits.items():
            fit_rows.append((advisor_models.model(name).label,
                             ', '.join(v.labelled() for v in f.params.values()),
                             f.loglik, f.aic, f.weight, 100 * f.expected_optimal))
            classes.append('best' if name == est.best else '')
        out.append(_table(('model', 'parameters (95 %)', 'log-lik', 'AIC', 'weight',
                           'predicted % optimal'), fit_rows, classes))
    out.append('<h4>Over the session (fatigue or learning)</h4><ul>')
    out += [f'<li>{esc(tr.text())}</li>' for tr in h.trends]
    out.append('</ul></div></div>')
    if a.match is not None:
        out.append('<h4>What suits this advisor</h4>')
        out.append(_match_html(a.match))
    out.append('</div>')
    return '\n'.join(out)


def advisor_html(section: AdvisorSection | None) -> str:
    """The section, or '' for an analysis without it."""
    if section is None:
        return ''
    out = ['<h3 id="advisors">Advisors: skill from the recorded answers</h3>']
    if section.status == NO_ADVICE:
        out.append(f'<div class="warn" data-no-advice="1">{esc(section.message)}</div>')
        return '\n'.join(out)
    out.append('<p class="sub">τ by maximum likelihood of the answers under eq. 6 (softmax '
               'over Q* of the recorded world); 95 % profile-likelihood intervals; the '
               "paper's scale: expert 0.01, moderately expert 0.1, limited skills 0.3, "
               'novice 0.9, random 1.</p>')
    out += [_advisor_html(a) for a in section.advisors]
    if section.plots:
        out.append('<div class="plots">')
        out += [figure_html(path, PLOT_TITLES, CAPTIONS) for path in section.plots]
        out.append('</div>')
    return '\n'.join(out)
