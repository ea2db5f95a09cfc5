"""``report.html`` of a study: one self-contained page (plots embedded), in the style of
``report_html``: the participants' skill, the conditions, the tests, the plots, the sessions."""
from __future__ import annotations

from typing import TYPE_CHECKING, Any

from ccrl_ros.analysis.runs.page import CSS, SCRIPT, _table, esc, figure_html, fmt
from ccrl_ros.analysis.study.study_plots import CAPTIONS, PLOT_TITLES, _condition_label

if TYPE_CHECKING:
    from ccrl_ros.analysis.study.study_result import StudyAnalysis


def _interval(iv: dict[str, Any] | None) -> str:
    if not iv:
        return '—'
    if iv.get('one_sided') == 'low':
        return f'≤ {fmt(iv["high"])} (one-sided)'
    if iv.get('one_sided') == 'high':
        return f'≥ {fmt(iv["low"])} (one-sided)'
    return f'{fmt(iv["value"])} [{fmt(iv["low"])}, {fmt(iv["high"])}]'


def _truth(sim: dict[str, Any] | None) -> str:
    if sim is None:
        return 'a person'
    # `simulated: {}` is a stand-in with the advisor's defaults, not a person.
    return ', '.join(f'{k} {fmt(v)}' for k, v in sim.items()) or 'simulated, advisor defaults'


def _participants(doc: dict[str, Any], extra: dict[str, Any]) -> str:
    times = {p['id']: p['response']['response_s'] for p in extra['participants']}
    rows = []
    for p in doc['participants']:
        best = p['best_model'] or '—'
        params = ', '.join(f'{k} {_interval(v)}' for k, v in p['best_params'].items())
        t = times.get(p['id'], {})
        rows.append((p['id'], _truth(p['simulated']), _interval(p['tau']),
                     f'{best} ({params})' if params else best, p['drift_p'], p['answers'],
                     p['optimal_share'], t.get('median'), t.get('iqr')))
    return _table(('participant', 'who', 'τ̂ [95 %]', 'best model', 'drift p', 'answers',
                   'share optimal', 'response median (s)', 'response IQR (s)'), rows)


def _conditions(doc: dict[str, Any]) -> str:
    rows = [(_condition_label(c), c['participants'], c['sp'], c['hs'], c['ar'], c['score'])
            for c in doc['conditions']]
    head = _table(('condition', 'participants', 'SP %', 'HS', 'AR', 'Score'), rows)
    ids = [p['id'] for p in doc['participants']]
    cells = []
    for c in doc['conditions']:
        by = {cell['participant']: cell for cell in c['cells']}
        for pid in ids:
            if pid in by:
                b = by[pid]
                cells.append((_condition_label(c), pid, b['sp'], b['hs'], b['ar'], b['score']))
    return head + '<h3>Per condition and participant</h3>' + _table(
        ('condition', 'participant', 'SP %', 'HS', 'AR', 'Score (within the participant)'),
        cells)


def _tests(doc: dict[str, Any]) -> str:
    rows = [(t['test'], t['measure'], t.get('blocks', t.get('participants')), t['statistic'],
             t['p'], t['note']) for t in doc['tests']]
    return _table(('test', 'measure', 'participants', 'statistic', 'p', 'note'), rows)


def _sessions(doc: dict[str, Any]) -> str:
    rows = []
    for p in doc['participants']:
        for s in p['sessions']:
            sk = s['skill']
            rows.append((p['id'], s['position'], f'{s["condition"]}: {s["method"]}', s['seed'],
                         s['sp'], s['hs'], s['ar'], s['score'], _interval(sk['tau']),
                         sk['best_model'] or '—', sk['drift_p'], s['audit'] or '—', s['dir']))
    return _table(('participant', 'place', 'condition', 'seed', 'SP', 'HS', 'AR', 'Score',
                   'τ̂ of the session', 'best model', 'drift p', 'audit', 'folder'), rows)


def render(result: 'StudyAnalysis') -> str:
    doc, extra = result.doc, result.extra
    warn = ''.join(f'<div class="warn">{esc(w)}</div>' for w in result.warnings)
    cut = extra['cut_sessions']
    cut_html = ('<p>Sessions cut short and run again (kept): ' + esc(', '.join(cut)) + '</p>'
                if cut else '')
    plots = ''.join(figure_html(p, PLOT_TITLES, CAPTIONS) for p in result.plots)
    n = sum(len(p['sessions']) for p in doc['participants'])
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>Study {esc(result.name)}</title>
<style>{CSS}</style></head><body>
<h1>Study {esc(result.name)}</h1>
<p class="sub">{len(doc['participants'])} participants, {len(doc['conditions'])} conditions,
{n} sessions ({esc(doc['order'])} order); Score of eq. 8 with W1 = {fmt(doc['w1'])}.</p>
{warn}
<div class="card"><h2>Participants: the advisor's skill</h2>
<p>Pooled over each participant's sessions: the softmax temperature τ̂ with its 95 %
profile-likelihood interval, the best advisor model by AIC with its parameters, and the
drift test (degrading against softmax over the whole study).</p>{_participants(doc, extra)}
</div>
<div class="card"><h2>Conditions</h2>{_conditions(doc)}</div>
<div class="card"><h2>Does the condition matter?</h2>
<p>Friedman's test with the participant as block (Wilcoxon's for two conditions), and a
linear mixed model with the participant as random intercept (likelihood-ratio test of the
condition).</p>{_tests(doc)}</div>
<div class="card"><h2>Plots</h2><div class="plots">{plots}</div></div>
<div class="card"><h2>Sessions</h2>{cut_html}{_sessions(doc)}</div>
{SCRIPT}</body></html>
"""
