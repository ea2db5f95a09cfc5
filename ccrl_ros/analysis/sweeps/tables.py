"""The analogues of the paper's Tables I and II, written to ``DIR/tables.md``.

``ccrl tables DIR [--w1 0.5] [--alpha 0.05] [--no-plots] [--advisor-episodes N]`` checks its
options first (``--w1`` in [0, 1], ``--alpha`` in (0, 1), N in [1, 100000]), then reads
``DIR/sessions.parquet`` and
writes, for every world and view of the sweep, a table with one block per advisor skill tau
and one 'All levels' block: for each of CCRL, IA and Combined, its best-scoring parameters
(eq. 8, see ``.measures``), SP, HS, AR and Score. The methods whose scores are
significantly best by one-way ANOVA and Tukey's HSD over the replications (the paper's gray
cells, ``.stats``) are in bold; the block's ANOVA p value is in the last column. Above each
table: the autonomous baseline SP of the world. It also writes ``DIR/combinations.csv`` (every
combination's SP, HS, AR and Score, for analyses beyond the best rows) and, unless
``--no-plots``, the figures of ``.plots``.

Choices (collected into docs/choices.md):

* The autonomous baseline has no view (its advisor is never consulted), so the same baseline
  heads both view tables of a world.
* Best combination per method: highest Score, ties broken by higher SP, then lower HS, then
  sweep order. The significance test compares the methods' best combinations only, as the
  paper's tables do; picking the best of many combinations favours methods with more
  combinations a little (a selection effect the paper shares).
* When the sweep has several beta values for a world, beta is shown as one of the parameters
  of a combination (it is then swept like Lambda or Psi).
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Sequence

import pandas as pd

from ccrl_ros.analysis.sweeps import measures
from ccrl_ros.analysis.sweeps.labels import params_text, skill_label
from ccrl_ros.analysis.sweeps.stats import ALPHA, Marking, mark_best
from ccrl_ros.core import measures as core_measures
from ccrl_ros.records import methods
from ccrl_ros.errors import ConfigError, writing

METHOD_LABELS = {m.name: m.label for m in methods.ALL}
"""Method name -> its name in tables (``Method.label``)."""


@dataclass
class Row:
    """One method's best combination in a block."""

    method: str
    params: str
    values: dict[str, float]
    """The summaries of the measures shown in tables (``core.measures.in_tables``)."""
    score: float
    marked: bool = False

    @property
    def sp(self) -> float:
        """SP in % (the paper's measures, which the reproduction compares by name)."""
        return self.values['sp']

    @property
    def hs(self) -> float:
        return self.values['hs']

    @property
    def ar(self) -> float:
        return self.values['ar']


@dataclass
class Block:
    """One advisor skill (tau) or 'All levels' (tau None) of a table."""

    tau: float | None
    rows: list[Row]
    marking: Marking | None = None


@dataclass
class Table:
    """One world and view."""

    world: str
    view: str
    blocks: list[Block] = field(default_factory=list)


def _block(frame: pd.DataFrame, samples_of, tau: float | None, show_beta: bool,
           alpha: float) -> Block:
    """Best row per method of ``frame`` (one group), with the significance marks."""
    best = measures.best_rows(frame, ['method'])
    order = [m for m in measures.COLLABORATIVE if m in set(best['method'])]
    best = best.set_index('method').loc[order]
    samples = dict(zip(order, samples_of(list(best['_id']))))
    marking = mark_best(samples, alpha)
    shown = core_measures.in_tables()
    rows = [Row(method=m, params=params_text(r, show_beta),
                values={k.name: float(r[k.name]) for k in shown}, score=float(r['score']),
                marked=m in marking.marked) for m, r in best.iterrows()]
    return Block(tau=tau, rows=rows, marking=marking)


def build_tables(analysis: measures.Analysis, alpha: float = ALPHA) -> list[Table]:
    """One Table per (world, view) with collaborative methods in the sweep."""
    combos = analysis.combos
    collab = combos[combos['method'].isin(measures.COLLABORATIVE)].copy()
    collab['_id'] = collab.index
    levels = analysis.levels.copy()
    levels['_id'] = levels.index
    tables: list[Table] = []
    for (world, view), group in collab.groupby(['world', 'view'], sort=True):
        show_beta = group['beta'].nunique() > 1
        table = Table(world=str(world), view=str(view))
        for tau, sub in group.groupby('tau', sort=True):
            table.blocks.append(_block(sub, lambda ids: measures.replication_samples(
                analysis, ids), float(tau), show_beta, alpha))
        lv = levels[(levels['world'] == world) & (levels['view'] == view)]
        if not lv.empty and group['tau'].nunique() > 1:
            table.blocks.append(_block(lv, lambda ids: measures.level_samples(analysis, ids),
                                       None, show_beta, alpha))
        tables.append(table)
    return tables


def baseline_text(analysis: measures.Analysis, world: str) -> str:
    """The autonomous baseline line of a world."""
    combos = analysis.combos
    auto = combos[(combos['method'] == 'autonomous') & (combos['world'] == world)]
    if auto.empty:
        return 'Autonomous baseline: not in this sweep.'
    parts = [f'β={r["beta"]:g}: SP **{r["sp"]:.1f}%**, mean final-episode steps '
             f'{r["final_steps"]:.1f} ({int(r["sessions"])} sessions)'
             for _, r in auto.sort_values('beta').iterrows()]
    return 'Autonomous baseline (no advice), ' + '; '.join(parts) + '.'


def cell_text(m: core_measures.Measure, value: float) -> str:
    """A summarised measure in a table: one decimal, % for a share; — where the sessions
    lack it (a sweep run before the measure was added)."""
    if math.isnan(value):
        return '—'
    return f'{value:.1f}%' if m.summary == 'percent' else f'{value:.1f}'


def _p_text(marking: Marking | None) -> str:
    if marking is None or marking.note:
        return f'— ({marking.note})' if marking is not None else '—'
    if math.isnan(marking.p_anova):
        return '—'
    return '<0.001' if marking.p_anova < 0.001 else f'{marking.p_anova:.3f}'


def render_markdown(tables: Sequence[Table], analysis: measures.Analysis, alpha: float,
                    source: str = '') -> str:
    """The text of tables.md."""
    combos = analysis.combos
    reps = int(combos['replications'].max()) if not combos.empty else 0
    per_rep = (int(round(float((combos['sessions'] / combos['replications']).max())))
               if not combos.empty else 0)
    w1 = analysis.w1
    shown = core_measures.in_tables()
    lines = [
        '# CCRL sweep: best scores per method (analogues of Tables I and II)', '',
        f'Source: `{source}`.' if source else '', '',
        f'Score = eq. 8 with W1 = {w1:g} (SP), W2 = {1 - w1:g} (HS), normalised over all '
        'parameter combinations of CCRL, IA and Combined at the same world, view and advisor '
        'temperature τ; "All levels" is the mean Score over τ. '
        + ', '.join(f'{m.label} = {m.caption}' for m in shown) + '.', '',
        f'**Bold**: significantly best by one-way ANOVA and Tukey HSD at '
        f'{100 * (1 - alpha):g} % over the {reps} replications ({per_rep} sessions each) of '
        "each method's best combination; two bold rows are both better than the third but "
        'not different from each other; none bold: no significant difference. p = ANOVA p '
        'value of the block.', '',
    ]
    if not tables:
        lines += ['No collaborative method (ccrl, ia, combined) in this sweep.', '']
        for world in sorted(combos['world'].unique()):
            lines += [f'## World {world}', '', baseline_text(analysis, world), '']
    for table in tables:
        lines += [f'## World {table.world}, {table.view} view', '',
                  baseline_text(analysis, table.world), '',
                  '| Advisor (τ) | Method | Parameters | '
                  + ''.join(f'{m.label} | ' for m in shown) + 'Score | p |',
                  '|---|---|---|' + '---:|' * len(shown) + '---:|---:|']
        for block in table.blocks:
            for i, row in enumerate(block.rows):
                cells = ([METHOD_LABELS[row.method], row.params]
                         + [cell_text(m, row.values[m.name]) for m in shown]
                         + [f'{row.score:.2f}'])
                if row.marked:
                    cells = [f'**{c}**' for c in cells]
                first = i == 0
                lines.append('| ' + ' | '.join(
                    [skill_label(block.tau) if first else ''] + cells
                    + [_p_text(block.marking) if first else '']) + ' |')
        lines.append('')
    return '\n'.join(lines) + '\n'


def write_tables(out_dir: str, w1: float = 0.5, alpha: float = ALPHA,
                 analysis: measures.Analysis | None = None) -> str:
    """Write DIR/tables.md and DIR/combinations.csv from DIR/sessions.parquet; the .md path.
    ``analysis`` (of this directory's sessions, with the same ``w1``) saves re-reading them."""
    if not 0.0 < alpha < 1.0:
        raise ConfigError('alpha', f'got {alpha!r}, allowed a number in (0, 1)')
    if analysis is None:
        analysis = measures.analyse(measures.load_sessions(out_dir), w1)
    tables = build_tables(analysis, alpha)
    from ccrl_ros.analysis.sweeps.plots import REPORT_HINT
    hint = REPORT_HINT.format(dir=out_dir)
    path = os.path.join(out_dir, 'tables.md')
    text = render_markdown(tables, analysis, alpha, source=os.path.abspath(out_dir))
    with writing(path, path + '.partial', hint):
        with open(path + '.partial', 'w', encoding='utf-8') as fh:
            fh.write(text)
        os.replace(path + '.partial', path)
    bounds = ('sp_min', 'sp_max', 'hs_min', 'hs_max')
    cols = [c for c in analysis.combos.columns if c not in bounds]
    # pandas writes an infinite Omega as inf, like sessions.csv.
    combos_path = os.path.join(out_dir, 'combinations.csv')
    with writing(combos_path, combos_path + '.partial', hint):
        analysis.combos[cols].to_csv(combos_path + '.partial', index=False,
                                     float_format='%.6g')
        os.replace(combos_path + '.partial', combos_path)
    return path


def write_report(out_dir: str, w1: float = 0.5, alpha: float = ALPHA, plots: bool = True,
                 advisor_episodes: int = 500) -> list[str]:
    """tables.md, combinations.csv and (``plots``) the figures, analysing the sessions once;
    every option is checked first."""
    from ccrl_ros.analysis.sweeps import plots as figures
    if plots:
        figures.check_advisor_episodes(advisor_episodes)
    measures.check_weight(w1)
    if not 0.0 < alpha < 1.0:
        raise ConfigError('alpha', f'got {alpha!r}, allowed a number in (0, 1)')
    analysis = measures.analyse(measures.load_sessions(out_dir), w1)
    paths = [write_tables(out_dir, w1, alpha, analysis)]
    if plots:
        paths += figures.write_plots(out_dir, w1, advisor_episodes, analysis=analysis)
    return paths


if __name__ == '__main__':   # the command line moved to ccrl_ros/cli/ (issue 25)
    raise SystemExit('python -m ccrl_ros.analysis.sweeps.tables is now '
                     'ccrl tables (python -m ccrl_ros.cli tables)')
