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

import base64
import datetime
import html
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterable, Sequence

from ccrl_ros.analysis.runs.bag_plots import PLOT_TITLES

if TYPE_CHECKING:
    import pandas as pd

    from ccrl_ros.analysis.runs.bag_report import BagAnalysis

PAGE_BG = '#e8ecf1'
"""The page background; plots are white, cards are #f8f9fb (tests look for the plots)."""

CSS = f"""
* {{ box-sizing: border-box; }}
html {{ background: {PAGE_BG}; }}
body {{ margin: 0 auto; max-width: 1640px; padding: 18px 22px 40px;
  font: 14px/1.45 "DejaVu Sans", "Liberation Sans", Arial, sans-serif; color: #1d2430; }}
h1 {{ font-size: 24px; margin: 4px 0 2px; }}
h2 {{ font-size: 19px; margin: 0 0 6px; }}
h3 {{ font-size: 15px; margin: 14px 0 6px; }}
.sub {{ color: #5a6473; margin: 0 0 14px; }}
.card {{ background: #f8f9fb; border: 1px solid #cdd5df; border-radius: 8px;
  padding: 14px 16px; margin: 16px 0; }}
.verdict {{ padding: 7px 10px; border-radius: 6px; margin: 8px 0; font-weight: bold; }}
.ok {{ background: #d8f0dc; color: #14532d; border: 1px solid #9fd3aa; }}
.bad {{ background: #fbe0e0; color: #7f1d1d; border: 1px solid #eaa; }}
.warn {{ background: #fff4d1; color: #6b4e00; border: 1px solid #ecd48a; padding: 6px 10px;
  border-radius: 6px; margin: 6px 0; }}
.cols {{ display: flex; flex-wrap: wrap; gap: 18px; }}
.cols > div {{ flex: 1 1 360px; min-width: 300px; }}
table {{ border-collapse: collapse; font-size: 13px; }}
th, td {{ border: 1px solid #cdd5df; padding: 3px 8px; text-align: left; }}
th {{ background: #e3e8ef; }}
td.num {{ text-align: right; font-variant-numeric: tabular-nums; }}
tr.best td {{ background: #e4f4e7; font-weight: bold; }}
.plots {{ display: flex; flex-wrap: wrap; gap: 16px; margin-top: 8px; }}
figure {{ margin: 0; background: #ffffff; border: 1px solid #cdd5df; border-radius: 6px;
  padding: 6px; flex: 0 1 auto; }}
figure img {{ display: block; max-width: 100%; height: auto; }}
figcaption {{ font-size: 12px; color: #404a58; padding: 4px 2px 0; max-width: 780px; }}
details summary {{ cursor: pointer; margin: 8px 0; }}
.episodes {{ max-height: 480px; overflow: auto; display: inline-block; }}
code {{ font-size: 12px; background: #eef1f5; padding: 0 3px; border-radius: 3px; }}
"""

SCRIPT = """
<script>
window.addEventListener('load', function () {
  var imgs = document.querySelectorAll('img.plot');
  var ok = 0;
  imgs.forEach(function (im) { if (im.complete && im.naturalWidth > 0) { ok += 1; } });
  document.documentElement.setAttribute('data-plots-decoded', ok + '/' + imgs.length);
});
</script>
"""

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


def esc(value: Any) -> str:
    return html.escape(str(value), quote=True)


def fmt(value: Any) -> str:
    """Numbers for people: integers plain, floats to 4 significant digits, NaN as '—'."""
    if value is None:
        return '—'
    if isinstance(value, bool):
        return 'yes' if value else 'no'
    if isinstance(value, float):
        if math.isnan(value):
            return '—'
        if math.isinf(value):
            return '∞' if value > 0 else '−∞'
        if value.is_integer() and abs(value) < 1e9:
            return str(int(value))
        return f'{value:.4g}'
    return str(value)


def _table(header: Sequence[str], rows: Iterable[Sequence[Any]],
           classes: Sequence[str] | None = None, attrs: str = '') -> str:
    out = [f'<table{attrs}><thead><tr>']
    out += [f'<th>{esc(h)}</th>' for h in header]
    out.append('</tr></thead><tbody>')
    for i, row in enumerate(rows):
        cls = f' class="{classes[i]}"' if classes and classes[i] else ''
        cells = []
        for v in row:
            num = isinstance(v, (int, float)) and not isinstance(v, bool)
            cells.append(f'<td class="num">{esc(fmt(v))}</td>' if num
                         else f'<td>{esc(fmt(v))}</td>')
        out.append(f'<tr{cls}>' + ''.join(cells) + '</tr>')
    out.append('</tbody></table>')
    return ''.join(out)


def figure_html(path: str, titles: dict[str, str], captions: dict[str, str]) -> str:
    """One plot as a captioned ``<figure>``: its title and caption by file name."""
    name = Path(path).name
    title = esc(titles.get(name, name))
    return (f'<figure data-plot="{esc(name)}"><img class="plot" alt="{title}" '
            f'src="{_img(path)}"><figcaption><b>{title}.</b> '
            f'{esc(captions.get(name, ""))}</figcaption></figure>')


def _img(path: str) -> str:
    data = base64.b64encode(Path(path).read_bytes()).decode('ascii')
    return f'data:image/png;base64,{data}'


def _config_rows(config: dict[str, Any]) -> list[tuple[str, Any]]:
    rows: list[tuple[str, Any]] = []
    for key, value in config.items():
        if isinstance(value, dict):
            rows += [(f'{key}.{k}', v) for k, v in value.items()]
        else:
            rows.append((key, value))
    return rows


MEASURE_LABELS = (
    ('episodes', 'episodes analysed'),
    ('ar', 'AR: advice requests (guided episodes; IA: episodes with a request)'),
    ('hs', 'HS: helped steps (moves executed on advice)'),
    ('requests', 'step-level advice requests'),
    ('sp', 'SP: reached the optimal solution'),
    ('sp_final', 'last episode optimal'),
    ('sp_greedy', 'final greedy path optimal'),
    ('greedy_length', 'final greedy path length (−1: does not reach the goal)'),
    ('optimal_length', 'optimal path length'),
    ('final_steps', 'steps of the last episode'),
    ('rejected_at', 'advice refused from episode (0: never)'),
    ('converged_at', 'converged from episode (0: never)'),
    ('total_steps', 'total steps'),
)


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
                                             MEASURE_LABELS if key in m]))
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
    from ccrl_ros.analysis.runs.advisor_html import advisor_html   # it uses this page's helpers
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
    header = ('method', 'world', 'view', 'τ', 'parameters', 'sessions', 'SP %', 'HS', 'AR',
              'Score')
    rows, classes = [], []
    best = comparison['score'].max() if comparison['score'].notna().any() else None
    for _, r in comparison.iterrows():
        rows.append((r['method'], r['world'], r['view'] or '—', r['tau'], r['parameters'],
                     int(r['sessions']), float(r['sp']), float(r['hs']), float(r['ar']),
                     float(r['score'])))
        classes.append('best' if best is not None and r['score'] == best else '')
    out.append(_table(header, rows, classes, ' id="comparison-table"'))
    out.append('<h3>Runs</h3>')
    cols = ('label', 'method', 'seed', 'episodes', 'ar', 'hs', 'sp', 'greedy_length',
            'rejected_at', 'audit')
    out.append(_table(('run', 'method', 'seed', 'episodes', 'AR', 'HS', 'SP',
                       'greedy path', 'refused from', 'audit'),
                      [[r[c] for c in cols] for _, r in runs.iterrows()]))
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
