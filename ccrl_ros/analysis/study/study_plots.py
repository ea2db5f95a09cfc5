"""The plots of a study (``ccrl analyze DIR``): tau^ against SP and HS per condition, and the
learning curves per condition; PNGs, matplotlib Agg, no pyplot."""
from __future__ import annotations

import os
from typing import TYPE_CHECKING, Any

import numpy as np

from ccrl_ros.analysis.sweeps.plots import _figure, _save

if TYPE_CHECKING:
    from ccrl_ros.analysis.study.study_result import StudyAnalysis

PLOT_TITLES = {'study_tau.png': "Participants' skill against SP and HS, per condition",
               'study_learning.png': 'Learning curves per condition'}
CAPTIONS = {
    'study_tau.png': "Each point is one participant's session in one condition: x the "
                     "participant's tau^ (pooled over their sessions; bars: its 95 % "
                     'interval), y its SP (left: 100 = success) and HS (right: steps taken on '
                     'advice).',
    'study_learning.png': 'Steps per episode, the mean over the participants per condition '
                          '(thin: each participant).',
}


def _condition_label(c: dict[str, Any]) -> str:
    params = ', '.join(f'{k} {v:g}' if isinstance(v, (int, float)) and not isinstance(v, bool)
                       else f'{k} {v}' for k, v in c['params'].items())
    return f'{c["number"]}: {c["method"]}' + (f' ({params})' if params else '')


def write_plots(result: 'StudyAnalysis', out_dir: str) -> list[str]:
    """The study's plots into ``out_dir``; their paths."""
    doc = result.doc
    tau = {p['id']: p['tau'] for p in doc['participants'] if p['tau']}
    paths = []
    fig = _figure(11.0, 4.2)
    axes = fig.subplots(1, 2)
    for c in doc['conditions']:
        cells = sorted((cell for cell in c['cells'] if cell['participant'] in tau),
                       key=lambda cell: tau[cell['participant']]['value'])
        if not cells:
            continue
        x = np.array([tau[cell['participant']]['value'] for cell in cells])
        lo = np.array([tau[cell['participant']]['low'] for cell in cells])
        hi = np.array([tau[cell['participant']]['high'] for cell in cells])
        for ax, key in zip(axes, ('sp', 'hs')):
            y = np.array([cell[key] for cell in cells], dtype=float)
            ax.errorbar(x, y, xerr=[x - lo, hi - x], marker='o', capsize=3, alpha=0.8,
                        label=_condition_label(c))
    from matplotlib.ticker import NullFormatter
    for ax, label in zip(axes, ('SP (%)', 'HS (helped steps)')):
        ax.set_xscale('log')
        ax.xaxis.set_minor_formatter(NullFormatter())   # the labels of 2..9 x 10^k overlap
        ax.set_xlabel('tau^ of the participant (softmax fit)')
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    paths.append(_save(fig, os.path.join(out_dir, 'study_tau.png')))

    fig = _figure(7.0, 4.2)
    ax = fig.subplots()
    for i, c in enumerate(doc['conditions']):
        curves = [s['steps'] for p in doc['participants'] for s in p['sessions']
                  if s['condition'] == c['number'] and s['steps']]
        if not curves:
            continue
        n = min(len(s) for s in curves)
        arr = np.array([s[:n] for s in curves], dtype=float)
        color = f'C{i}'
        for row in arr:
            ax.plot(np.arange(1, n + 1), row, color=color, alpha=0.25, linewidth=0.8)
        ax.plot(np.arange(1, n + 1), arr.mean(axis=0), color=color, linewidth=2,
                label=_condition_label(c))
    ax.set_xlabel('episode')
    ax.set_ylabel('steps')
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    paths.append(_save(fig, os.path.join(out_dir, 'study_learning.png')))
    return paths
