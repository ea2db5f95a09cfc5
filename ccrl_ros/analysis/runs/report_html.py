"""``report.html`` of ``ccrl analyze``: one self-contained page (no external file, font or
script; every plot embedded as a base64 PNG), readable offline and in any browser.

Layout: a header; for several bags the comparison (Score of eq. 8) and a table of the runs;
then per run its verdict of the audit, warnings, configuration, measures and plots, its
advisors (:mod:`.advisor_html`) and its episodes in a collapsible table. The page is
static; one inline script only records, for tests and curious readers, how many embedded
images the browser decoded
(``<html data-plots-decoded="N/M">``).
"""
from __future__ import annotations

import datetime
from typing import TYPE_CHECKING, Any, Sequence

from ccrl_ros.analysis.runs.advisor_html import advisor_html
from ccrl_ros.analysis.runs.bag_plots import PLOT_TITLES
from ccrl_ros.analysis.runs.page import CSS, SCRIPT, _table, esc, figure_html
from ccrl_ros.core import measures as core_measures

if TYPE_CHECKING:
    import pandas as pd

    from ccrl_ros.analysis.runs.bag_analysis import BagAnalysis

CAPTIONS = {
    'learning_curve.png': 'Steps per episode; shaded: guided episodes (advice asked on every '
                          'step for CCRL, when unsure for the combined method); dotted: the '
                          "world's optimal path; dashed red: advice refused from that "
                          'episode on (ML > Ω).',
    'improvement_rate.png': 'IR = (T_p − T_c)/T_p before each episode (eq. 1) and the '
                            'threshold Λ: an episode is guided when IR < Λ (eq. 2).',
    'mislead_count.png': 'ML before each episode: guided episodes with more steps than the '
                         'mean of the K before them (eq. 3); advice is refused once ML > Ω '
                         '(eq. 4).',
    'advice.png': 'Per episode: moves executed on advice, requests without advice (outside the '
                  'field of view, declined, timed out) and answers not executed; line: '
                  'cumulative share of requests answered and executed.',
    'greedy_path_3d.png': 'The final greedy policy (argmax of the Q table replayed from the '
                          'recorded transitions) walked from the start, in the world: '
                          "obstacles grey, start green, goal gold, the advisor's field of "
                          'view blue.',
}


def _config_rows(config: dict[str, Any]) -> list[tuple[str, Any]]:
    rows: list[tuple[str, Any]] = []
    for key, value in config.items():
        if isinstance(value, dict):
            rows += [(f'{key}.{k}', v) for k, v in value.items()]
        else:
            rows.append((key, value))
    return rows


RUN_FACT_LABELS = (('episodes', 'episodes analysed'), ('optimal_length', 'optimal path length'))
"""The facts of a run shown before its measures (whose labels are the table's,
``core.measures.Measure.text``)."""


def measure_labels() -> tuple[tuple[str, str], ...]:
    """(key, label) of every row of a run's measures table: its facts, then the table's."""
    return RUN_FACT_LABELS + tuple((m.name, m.text) for m in core_measures.table())


def _bag_section(a: 'BagAnalysis', index: int) -> str:
    run = a.run
    out = [f'<section class="card" id="run-{index}"><h2>{esc(run.label)}</h2>',
           f'<p class="sub"><code>{esc(run.path)}</code> · namespace '
           f'<code>{esc(run.namespace or "/")}</code> · {len(a.rows)} of '
           f'{run.config.episodes} episodes</p>']
    if a.audit is not None:
        cls = 'ok' if a.audit.conforms else 'bad'
        text = ('Audit: the recorded run conforms to the algorithm'
                if a.audit.conforms and a.audit.checked_all else f'Audit: {a.audit.verdict()}')
        out.append(f'<div class="verdict {cls}">{esc(text)}</div>')
    for w in run.warnings:
        out.append(f'<div class="warn">Warning: {esc(w)}</div>')
    m = a.measures
    out.append('<div class="cols"><div><h3>Configuration</h3>')
    out.append(_table(('field', 'value'), _config_rows(run.config.to_mapping())))
    out.append('</div><div><h3>Measures</h3>')
    out.append(_table(('measure', 'value'), [(label, m.get(key)) for key, label in
                                             measure_labels() if key in m]))
    out.append('<h3>World</h3>')
    world = run.world
    out.append(_table(('', ''), [
        ('name', world.name), ('size', f'{world.size}³'), ('start', str(list(world.start))),
        ('goal', str(list(world.goal))), ('obstacles', len(world.obstacles)),
        ('field of view', f'{list(world.fov_min)} – {list(world.fov_max)}'),
        ('rules', ', '.join(f'{k}={v}' for k, v in run.env.to_mapping().items()))]))
    out.append('</div></div><h3>Plots</h3><div class="plots">')
    out += [figure_html(path, PLOT_TITLES, CAPTIONS) for path in a.plots]
    out.append('</div>')
    out.append(advisor_html(a.advisors))
    out.append('<details><summary>Episodes (as in episodes.csv)</summary><div class="episodes">')
    cols = ('episode', 'steps', 'reached', 'mode_name', 'helped', 'requests',
            'advice_answered', 'advice_unavailable', 'ir', 't_c', 't_p', 'ml')
    out.append(_table(cols, [[getattr(r, c) for c in cols] for r in a.rows]))
    out.append('</div></details></section>')
    return '\n'.join(out)


def _comparison_section(comparison: 'pd.DataFrame', runs: 'pd.DataFrame', w1: float,
                        group: str) -> str:
    out = ['<section class="card" id="comparison"><h2>Comparison</h2>',
           f'<p class="sub">Score (eq. 8) = {w1:g}·(SP − min SP)/(max SP − min SP) + '
           f'{1 - w1:g}·(max HS − HS)/(max HS − min HS), normalised over '
           + ('all collaborative runs below' if group == 'all' else
              'the runs of the same world, view and advisor τ')
           + '; 1 where every run has the same value. Runs with the same configuration and '
           'different seeds are one combination (SP in % of its sessions). The autonomous '
           'baseline asks for nothing and is not scored.</p>']
    shown = core_measures.in_tables()
    header = (('method', 'world', 'view', 'τ', 'parameters', 'sessions')
              + tuple(m.summary_label for m in shown) + ('Score',))
    rows, classes = [], []
    best = comparison['score'].max() if comparison['score'].notna().any() else None
    for _, r in comparison.iterrows():
        rows.append((r['method'], r['world'], r['view'] or '—', r['tau'], r['parameters'],
                     int(r['sessions']), *(float(r[m.name]) for m in shown),
                     float(r['score'])))
        classes.append('best' if best is not None and r['score'] == best else '')
    out.append(_table(header, rows, classes, ' id="comparison-table"'))
    out.append('<h3>Runs</h3>')
    # The measures of the tables, then the two that say how a run ended.
    ended = [core_measures.measure(name) for name in ('greedy_length', 'rejected_at')]
    listed = [m for m in shown if m not in ended] + ended
    cols = ('label', 'method', 'seed', 'episodes') + tuple(m.name for m in listed) + ('audit',)
    out.append(_table(('run', 'method', 'seed', 'episodes') + tuple(m.label for m in listed)
                      + ('audit',), [[r[c] for c in cols] for _, r in runs.iterrows()]))
    out.append('</section>')
    return '\n'.join(out)


def render(analyses: Sequence['BagAnalysis'], comparison: 'pd.DataFrame | None',
           runs: 'pd.DataFrame', w1: float = 0.5, group: str = 'all') -> str:
    """The whole page as text."""
    now = datetime.datetime.now().strftime('%Y-%m-%d %H:%M')
    title = ('CCRL run: ' + analyses[0].run.label if len(analyses) == 1
             else f'CCRL runs: {len(analyses)} bags')
    parts = ['<!DOCTYPE html>', '<html lang="en"><head><meta charset="utf-8">',
             '<meta name="viewport" content="width=device-width, initial-scale=1">',
             f'<title>{esc(title)}</title><style>{CSS}</style>{SCRIPT}</head><body>',
             f'<h1>{esc(title)}</h1>',
             f'<p class="sub">ccrl analyze, {esc(now)} · Gil, Stern &amp; Edan\'s CCRL '
             'algorithm · every number below is read from the bag(s)</p>']
    if comparison is not None:
        parts.append(_comparison_section(comparison, runs, w1, group))
    for i, a in enumerate(analyses):
        parts.append(_bag_section(a, i + 1))
    parts.append('</body></html>')
    return '\n'.join(parts)
