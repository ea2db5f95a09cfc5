"""The plots of one recorded run (``ccrl analyze``), as PNGs; matplotlib Agg, no pyplot.

- ``learning_curve.png``:
  steps per episode, guided episodes shaded, the episode from which advice was refused
  marked, the world's optimal path length drawn.
- ``improvement_rate.png``:
  IR of each decision (eq. 1) with the Lambda line: below it the episode is guided (eq. 2).
- ``mislead_count.png``:
  ML before each episode (eq. 3) with the Omega line: advice is refused once ML > Omega.
- ``advice.png``:
  advice per episode (moves executed on advice, requests left unanswered, answers not
  executed) and the cumulative share of requests answered with an executed move.
- ``greedy_path_3d.png``:
  the final greedy path (argmax of the Q table replayed from the recorded transitions) in
  the world, with the obstacles, the start, the goal and the advisor's field of view.

Cells are unit cubes ``[x, x+1] x [y, y+1] x [z, z+1]``, as in the ``grid`` frame of the
recorded markers (msg_docs/world_markers.md).
"""
from __future__ import annotations

import math
import os
from typing import Sequence

import numpy as np

from ccrl_ros.analysis.runs.bag_episodes import Cell, EpisodeRow, RecordedRun
from ccrl_ros.analysis.sweeps.plots import METHOD_STYLE, _figure, _save

GUIDED_COLOR = '#9ecae1'
REJECT_COLOR = 'tab:red'
CONVERGED_COLOR = 'tab:green'
PLOT_FILES = ('learning_curve.png', 'improvement_rate.png', 'mislead_count.png', 'advice.png',
              'greedy_path_3d.png')
PLOT_TITLES = {
    'learning_curve.png': 'Learning curve',
    'improvement_rate.png': 'Improvement rate IR and Λ',
    'mislead_count.png': 'Mislead count ML and Ω',
    'advice.png': 'Advice over time',
    'greedy_path_3d.png': 'Final greedy path in the world',
}


def _episodes(rows: Sequence[EpisodeRow]) -> np.ndarray:
    return np.array([r.episode for r in rows], dtype=np.int64)


def _shade_guided(ax, rows: Sequence[EpisodeRow], label: bool = True) -> None:
    first = True
    for r in rows:
        if r.guided:
            ax.axvspan(r.episode - 0.5, r.episode + 0.5, color=GUIDED_COLOR, alpha=0.45, lw=0,
                       label='guided episode' if first and label else None)
            first = False


def _mark_events(ax, run: RecordedRun, rows: Sequence[EpisodeRow]) -> None:
    rejected = next((r.episode for r in rows if r.advice_rejected), 0)
    if rejected:
        ax.axvline(rejected - 0.5, color=REJECT_COLOR, ls='--', lw=1.4,
                   label=f'advice refused from episode {rejected}')
    converged = next((r.episode for r in rows if r.mode == 3), 0)
    if converged:
        ax.axvline(converged - 0.5, color=CONVERGED_COLOR, ls=':', lw=1.4,
                   label=f'converged from episode {converged}')


def _legend(fig, *axes) -> None:
    """One legend below the axes (outside the data), in three columns."""
    handles, labels = [], []
    for ax in axes:
        h, lab = ax.get_legend_handles_labels()
        handles += h
        labels += lab
    if handles:
        fig.legend(handles, labels, loc='outside lower center', ncols=3, fontsize=7,
                   frameon=False)


def _title(run: RecordedRun, what: str) -> str:
    cfg = run.config
    name = METHOD_STYLE.get(cfg.method.method, (cfg.method.method, ''))[0]
    return f'{what}: {name}, world {run.world.name}, seed {cfg.seed}'


def plot_learning_curve(run: RecordedRun, rows: Sequence[EpisodeRow], path: str) -> str:
    fig = _figure(7.2, 4.6)
    ax = fig.add_subplot()
    ep = _episodes(rows)
    steps = np.array([r.steps for r in rows])
    reached = np.array([r.reached for r in rows], dtype=bool)
    _shade_guided(ax, rows)
    ax.plot(ep, steps, '-', color='tab:blue', lw=1.2, label='steps per episode')
    ax.plot(ep[reached], steps[reached], 'o', color='tab:blue', ms=3.5, label='reached goal')
    if (~reached).any():
        ax.plot(ep[~reached], steps[~reached], 'x', color='tab:gray', ms=4,
                label='goal not reached')
    ax.axhline(run.world.optimal_length, color='black', ls=':', lw=1.2,
               label=f'optimal path ({run.world.optimal_length} steps)')
    _mark_events(ax, run, rows)
    ax.set_xlim(0.5, max(len(rows), 1) + 0.5)
    ax.set_ylim(0, max(run.env.max_steps, int(steps.max(initial=0))) * 1.05)
    ax.set_xlabel('episode')
    ax.set_ylabel('steps')
    ax.set_title(_title(run, 'Learning curve'), fontsize=10)
    _legend(fig, ax)
    return _save(fig, path)


def plot_improvement_rate(run: RecordedRun, rows: Sequence[EpisodeRow], path: str) -> str:
    fig = _figure(7.2, 4.0)
    ax = fig.add_subplot()
    ep = _episodes(rows)
    ir = np.array([r.ir for r in rows], dtype=np.float64)
    lam = run.config.method.lam
    _shade_guided(ax, rows)
    ax.plot(ep, ir, '.-', color='tab:purple', lw=1, ms=4, label='IR = (T_p − T_c) / T_p')
    ax.axhline(lam, color=REJECT_COLOR, lw=1.2, label=f'Λ = {lam:g}: guided when IR < Λ')
    ax.axhline(0.0, color='black', lw=0.5)
    _mark_events(ax, run, rows)
    if np.isfinite(ir).any():
        lo, hi = float(np.nanmin(ir)), float(np.nanmax(ir))
        pad = 0.1 * max(hi - lo, 0.1)
        ax.set_ylim(min(lo, lam) - pad, max(hi, lam) + pad)
    else:
        ax.text(0.5, 0.5, 'IR undefined in every episode (fewer than 2K results)',
                transform=ax.transAxes, ha='center')
    ax.set_xlim(0.5, max(len(rows), 1) + 0.5)
    ax.set_xlabel('episode')
    ax.set_ylabel('improvement rate IR (eq. 1)')
    ax.set_title(_title(run, 'IR before each episode'), fontsize=10)
    _legend(fig, ax)
    return _save(fig, path)


def plot_mislead_count(run: RecordedRun, rows: Sequence[EpisodeRow], path: str) -> str:
    fig = _figure(7.2, 4.0)
    ax = fig.add_subplot()
    ep = _episodes(rows)
    ml = np.array([r.ml for r in rows], dtype=np.float64)
    omega = run.config.method.omega
    _shade_guided(ax, rows)
    ax.step(ep, ml, where='mid', color='tab:brown', lw=1.5, label='ML before the episode')
    top = float(ml.max(initial=0))
    if math.isinf(omega):
        ax.text(0.02, 0.9, 'Ω = ∞: no advice assessment', transform=ax.transAxes, fontsize=8)
    else:
        ax.axhline(omega, color=REJECT_COLOR, lw=1.2,
                   label=f'Ω = {omega:g}: advice refused when ML > Ω')
        top = max(top, omega)
    _mark_events(ax, run, rows)
    ax.set_ylim(-0.2, top + 1.2)
    ax.set_xlim(0.5, max(len(rows), 1) + 0.5)
    ax.set_xlabel('episode')
    ax.set_ylabel('mislead count ML (eq. 3)')
    ax.set_title(_title(run, 'ML before each episode'), fontsize=10)
    _legend(fig, ax)
    return _save(fig, path)


def plot_advice(run: RecordedRun, rows: Sequence[EpisodeRow], path: str) -> str:
    fig = _figure(7.2, 4.2)
    ax = fig.add_subplot()
    ep = _episodes(rows)
    helped = np.array([r.helped for r in rows], dtype=np.float64)
    unavailable = np.array([r.advice_unavailable for r in rows], dtype=np.float64)
    ignored = np.array([r.advice_ignored or 0 for r in rows], dtype=np.float64)
    requests = np.array([r.requests for r in rows], dtype=np.float64)
    _shade_guided(ax, rows, label=False)
    ax.bar(ep, helped, width=0.8, color='tab:green', label='advised moves executed')
    ax.bar(ep, unavailable, width=0.8, bottom=helped, color='tab:orange',
           label='requests without advice')
    if ignored.any():
        ax.bar(ep, ignored, width=0.8, bottom=helped + unavailable, color='tab:gray',
               label='answers not executed')
    _mark_events(ax, run, rows)
    ax.set_xlim(0.5, max(len(rows), 1) + 0.5)
    ax.set_ylim(0, max(float((helped + unavailable + ignored).max(initial=0)), 1.0) * 1.05)
    ax.set_xlabel('episode')
    ax.set_ylabel('steps')
    ax2 = ax.twinx()
    total = np.cumsum(requests)
    with np.errstate(invalid='ignore', divide='ignore'):
        share = np.where(total > 0, 100.0 * np.cumsum(helped) / total, np.nan)
    ax2.plot(ep, share, color='black', lw=1.2, label='cumulative % of requests advised')
    ax2.set_ylim(-3, 103)
    ax2.set_ylabel('% of requests answered and executed')
    if not requests.any():
        ax.text(0.5, 0.5, 'no advice was requested in this run', transform=ax.transAxes,
                ha='center')
    _legend(fig, ax, ax2)
    ax.set_title(_title(run, 'Advice over time'), fontsize=10)
    return _save(fig, path)


def _box_edges(lo: Sequence[float], hi: Sequence[float]) -> list[tuple[np.ndarray, ...]]:
    corners = [(x, y, z) for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    edges = []
    for i, a in enumerate(corners):
        for b in corners[i + 1:]:
            if sum(p != q for p, q in zip(a, b)) == 1:
                edges.append(tuple(np.array([a[k], b[k]]) for k in range(3)))
    return edges


def plot_greedy_path(run: RecordedRun, cells: Sequence[Cell], length: int, path: str) -> str:
    """The 3D view: obstacles (grey cubes), start (green), goal (gold), field of view (blue
    box), the greedy path through the cell centres (red)."""
    world = run.world
    n = world.size
    fig = _figure(7.0, 6.4)
    ax = fig.add_subplot(projection='3d', computed_zorder=False)
    filled = np.zeros((n, n, n), dtype=bool)
    colors = np.empty((n, n, n), dtype=object)
    for c in world.obstacles:
        filled[c] = True
        colors[c] = '#7f7f8c59'
    for c, col in ((world.start, '#2ca02cd0'), (world.goal, '#ffbf00e0')):
        filled[c] = True
        colors[c] = col
    ax.voxels(filled, facecolors=colors, edgecolor='#55555530', linewidth=0.3)
    for xs, ys, zs in _box_edges([0, 0, 0], [n, n, n]):
        ax.plot(xs, ys, zs, color='#bbbbbb', lw=0.6)
    lo = world.fov_min
    hi = [h + 1 for h in world.fov_max]
    for i, (xs, ys, zs) in enumerate(_box_edges(lo, hi)):
        ax.plot(xs, ys, zs, color='tab:blue', lw=1.4,
                label='advisor field of view' if i == 0 else None)
    pts = np.array(cells, dtype=np.float64) + 0.5
    if len(pts):
        label = (f'greedy path: {length} steps' if length > 0
                 else f'greedy path: does not reach the goal ({len(pts) - 1} moves drawn)')
        ax.plot(pts[:, 0], pts[:, 1], pts[:, 2], '-o', color='tab:red', lw=2.2, ms=3,
                label=label, zorder=10)
    ax.plot([], [], 's', color='#2ca02c', label=f'start {list(world.start)}')
    ax.plot([], [], 's', color='#ffbf00', label=f'goal {list(world.goal)}')
    ax.plot([], [], 's', color='#7f7f8c', label=f'{len(world.obstacles)} obstacles')
    ax.set_xlim(0, n)
    ax.set_ylim(0, n)
    ax.set_zlim(0, n)
    ax.set_xlabel('x (forward)')
    ax.set_ylabel('y (left)')
    ax.set_zlabel('z (up)')
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev=24, azim=-58)
    ax.legend(fontsize=7, loc='upper left')
    ax.set_title(_title(run, f'Final greedy path (optimal {world.optimal_length})'),
                 fontsize=10)
    return _save(fig, path)


def write_plots(run: RecordedRun, rows: Sequence[EpisodeRow], cells: Sequence[Cell],
                length: int, out_dir: str) -> list[str]:
    """Every plot of the module docstring into ``out_dir``; returns the paths."""
    os.makedirs(out_dir, exist_ok=True)
    p = {name: os.path.join(out_dir, name) for name in PLOT_FILES}
    return [
        plot_learning_curve(run, rows, p['learning_curve.png']),
        plot_improvement_rate(run, rows, p['improvement_rate.png']),
        plot_mislead_count(run, rows, p['mislead_count.png']),
        plot_advice(run, rows, p['advice.png']),
        plot_greedy_path(run, cells, length, p['greedy_path_3d.png']),
    ]
