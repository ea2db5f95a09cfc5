"""docs/figures/reproduction_fig34_I_limited.png: Figs. 3 and 4 beside the paper's points."""
from __future__ import annotations

import math
import os

from ccrl_ros.analysis.sweeps.reproduction.data import Context
from ccrl_ros.analysis.sweeps.reproduction.fig_data import fig_rows
from ccrl_ros.paper import PAPER_CLAIMS


def write_figures(ctx: Context) -> list[str]:
    """docs/figures/reproduction_fig34_I_limited.png: Figs. 3 and 4 side by side, with the
    paper's stated points and the convergence-off variant. Returns Markdown-relative paths."""
    fig_data = fig_rows(ctx.main, 'limited')
    if fig_data is None or ctx.fig_dir is None:
        return []
    from matplotlib.figure import Figure
    os.makedirs(ctx.fig_dir, exist_ok=True)
    off = fig_rows(ctx.extras.get('convergence_off'), 'limited')
    high = fig_rows(ctx.main, 'limited', lam=max(ctx.main.combos['lam'].dropna()))
    fig = Figure(figsize=(9.0, 4.4), layout='constrained')
    axes = fig.subplots(1, 2, sharey=True)
    pos = {t: i for i, t in enumerate(fig_data.taus)}
    paper = {math.inf: [(fig_data.taus[0], PAPER_CLAIMS['fig3_expert'].value)],
             fig_data.omega: [(fig_data.taus[0], PAPER_CLAIMS['fig4_expert'].value),
                              (fig_data.taus[-1], PAPER_CLAIMS['fig4_random'].value)]}
    for ax, omega, title in ((axes[0], math.inf, 'Fig. 3: no assessment (Ω = ∞)'),
                             (axes[1], fig_data.omega, f'Fig. 4: assessment (Ω = '
                              f'{fig_data.omega:g})')):
        lines = [(fig_data, 'sp_final', 'ours, SP final', 'tab:blue', '-'),
                 (fig_data, 'sp_greedy', 'ours, SP greedy', 'tab:blue', ':')]
        if high is not None and high.lam != fig_data.lam and omega == math.inf:
            lines += [(high, 'sp_final', f'Λ = {high.lam:g}, SP final', 'tab:green', '-'),
                      (high, 'sp_greedy', f'Λ = {high.lam:g}, SP greedy', 'tab:green', ':')]
        if off is not None and omega == math.inf:
            lines += [(off, 'sp_final', 'convergence off, SP final', 'tab:red', '-'),
                      (off, 'sp_greedy', 'convergence off, SP greedy', 'tab:red', ':')]
        for data, col, label, color, ls in lines:
            ys = [data.value(omega, t, col) for t in data.taus]
            xs = [pos[t] for t, y in zip(data.taus, ys) if y is not None and t in pos]
            ys = [y for t, y in zip(data.taus, ys) if y is not None and t in pos]
            ax.plot(xs, ys, marker='o', color=color, ls=ls, label=label)
        px = [pos[t] for t, _ in paper.get(omega, []) if t in pos]
        py = [v for t, v in paper.get(omega, []) if t in pos]
        ax.plot(px, py, 'kX', ms=9, ls='none', label='paper (text)')
        if fig_data.auto is not None:
            ax.axhline(float(fig_data.auto['sp_final']), color='tab:gray', ls='--', lw=1,
                       label='ours, autonomous')
        ax.axhline(PAPER_CLAIMS['auto_I'].value, color='k', ls=':', lw=0.8,
                   label='paper, autonomous')
        ax.set_xticks(range(len(fig_data.taus)), [f'{t:g}' for t in fig_data.taus])
        ax.set_xlabel(f'advisor τ ({fig_data.taus[0]:g} expert … {fig_data.taus[-1]:g} random)')
        ax.set_title(title, fontsize=10)
        ax.set_ylim(-3, 103)
    axes[0].set_ylabel('SP, % of sessions')
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc='outside lower center', ncols=4, fontsize=7)
    fig.suptitle(f'CCRL, world I, limited view, Λ = {fig_data.lam:g} unless labelled',
                 fontsize=10)
    path = os.path.join(ctx.fig_dir, 'reproduction_fig34_I_limited.png')
    fig.savefig(path, dpi=90)
    return [os.path.relpath(path, ctx.doc_dir)]
