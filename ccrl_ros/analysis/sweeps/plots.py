"""The paper's figures, as PNGs in a sweep directory (matplotlib, Agg, no display needed).

``ccrl plots DIR`` (also run at the end of ``ccrl sweep``) writes

- ``fig1_advisor_skill_W.png``:
  Fig. 1: the advisor alone (``ccrl_ros.engine.advisor_skill``) on world W under the
  sweep's environment rules: average steps and % optimal episodes vs tau from 0.01 to 1.
- ``fig3_ccrl_no_assessment_W_V.png`` / ``fig4_ccrl_assessment_W_V.png``:
  Figs. 3 and 4: CCRL's SP vs tau without (Omega = inf) and with (Omega = 1) advice
  assessment at Lambda = 0.05, for every world W and view V of the sweep (the paper shows
  world I, limited view), with the autonomous baseline.
- ``ccrl_omega_W_V.png``:
  CCRL's SP vs tau for every Omega of the sweep at that Lambda (the trade-off of III.F).
- ``curves_W_V_tauT.png``:
  mean learning curves (steps and helped steps per episode) of each method's best-scoring
  combination at advisor skill T, with the autonomous baseline.

W in a file name is the world's tag (``world_tags``): its name (``I``, ``II``), or for a world
given by path its file's stem with characters outside ``[A-Za-z0-9_.-]`` replaced by ``_``
(``worlds: [maps/my world.yaml]`` gives ``fig1_advisor_skill_my_world.png``), never the path
itself; two worlds with the same stem get 8 hex digits of a digest of their paths appended.
``--advisor-episodes`` (Fig. 1) is at most ``MAX_ADVISOR_EPISODES`` = 100,000 per τ: the
episodes run at once, about 190 bytes each (10^6 held 189 MB and took minutes; the
10^9 of issue 21 would need 190 GB). A figure that cannot be written (a full disk) is one
line naming it (``OutputError``), the partial PNG removed; ``ccrl tables DIR`` writes the report
again.

Choices (collected into docs/choices.md):

* "Or whatever of that the sweep contains": Lambda is the sweep's value nearest 0.05; Fig. 4
  uses Omega = 1, or the smallest finite Omega if 1 was not swept; Fig. 3 is skipped when
  Omega = inf was not swept; with several beta values the paper's beta of the world is used
  if present, else the smallest.
* Error bars are one standard error of the mean over the replications' SP (the spread the
  significance tests see); tau is drawn on evenly spaced category positions, as the paper's
  levels (0.01, 0.1, 0.3, 0.9, 1) are far from evenly spaced.
* The pyplot state machine is not used (Figure objects only), so importing this module
  changes no global matplotlib backend.
"""
from __future__ import annotations

import collections
import hashlib
import json
import math
import os
import re
from typing import Iterable, Sequence

import numpy as np
import pandas as pd

from ccrl_ros.analysis.sweeps import measures
from ccrl_ros.config import AdvisorConfig, EnvConfig
from ccrl_ros.errors import ConfigError, writing
from ccrl_ros.paper import WORLDS

METHOD_STYLE = {'autonomous': ('Autonomous', 'tab:gray'), 'ccrl': ('CCRL', 'tab:blue'),
                'ia': ('IA', 'tab:orange'), 'combined': ('Combined', 'tab:green')}


def _figure(width: float = 6.4, height: float = 4.2):
    from matplotlib.figure import Figure
    return Figure(figsize=(width, height), layout='constrained')


REPORT_HINT = 'the sweep results are complete: write the report again with ccrl tables {dir}'
"""What a report file that cannot be written leaves (its error's hint)."""
MAX_ADVISOR_EPISODES = 100_000
"""Most advisor-alone episodes per τ of Fig. 1: they are run at once, about 190 bytes each
(1e6 held 189 MB and took 4.7 min per τ on this machine, loaded; 1e9 would need 190 GB)."""


def check_advisor_episodes(episodes: int) -> int:
    """``--advisor-episodes``, refused in one line outside [1, MAX_ADVISOR_EPISODES]."""
    if isinstance(episodes, bool) or not isinstance(episodes, int) or not (
            1 <= episodes <= MAX_ADVISOR_EPISODES):
        raise ConfigError('advisor-episodes', f'got {episodes!r}, allowed an integer in '
                          f'[1, {MAX_ADVISOR_EPISODES}]')
    return episodes


def _save(fig, path: str) -> str:
    root, ext = os.path.splitext(path)
    partial = f'{root}.partial{ext}'      # a failed write leaves the figure from before whole
    with writing(path, partial, hint=REPORT_HINT.format(dir=os.path.dirname(path) or '.')):
        fig.savefig(partial, dpi=120, format=ext.lstrip('.') or 'png')
        os.replace(partial, path)
    return path


_UNSAFE = re.compile(r'[^A-Za-z0-9_.-]+')


def world_tags(worlds: Iterable[str]) -> dict[str, str]:
    """A part of a file name for each world: its name (I, II) or its file's stem (a world
    given by path: never the path itself), with characters outside [A-Za-z0-9_.-] replaced;
    a digest of the world's text appended where two worlds would share a tag."""
    stems = {}
    for world in sorted(set(str(w) for w in worlds)):
        stem = os.path.splitext(os.path.basename(world.rstrip('/')))[0]
        stems[world] = _UNSAFE.sub('_', stem).strip('._') or 'world'
    counts = collections.Counter(stems.values())
    return {w: t if counts[t] == 1 else f'{t}-{hashlib.sha1(w.encode()).hexdigest()[:8]}'
            for w, t in stems.items()}


def _tau_name(tau: float) -> str:
    return f'{tau:g}'


def _run_info(out_dir: str) -> dict:
    path = os.path.join(out_dir, 'run.json')
    if not os.path.exists(path):
        return {}
    with open(path, encoding='utf-8') as fh:
        return json.load(fh)


# --- Fig. 1 ----------------------------------------------------------------------------------

def plot_advisor_skill(world: str, path: str, env: EnvConfig | None = None,
                       gamma: float | None = None, episodes: int = 500, seed: int = 0) -> str:
    """Fig. 1 for one world: the advisor alone, average steps and % optimal vs tau."""
    from ccrl_ros.core.world import load_world
    from ccrl_ros.engine.advisor_skill import advisor_skill
    grid = load_world(world)
    points = advisor_skill(grid, env, episodes=episodes, seed=seed, gamma=gamma)
    taus = [p.tau for p in points]
    fig = _figure()
    ax = fig.add_subplot()
    ax.plot(taus, [p.mean_steps for p in points], 'o-', color='tab:blue',
            label='average steps')
    ax.axhline(grid.optimal_length, color='tab:blue', ls=':', lw=1,
               label=f'optimal ({grid.optimal_length} steps)')
    ax.set_xlabel('advisor temperature τ (0.01 expert … 1 random)')
    ax.set_ylabel('average steps per episode', color='tab:blue')
    ax2 = ax.twinx()
    ax2.plot(taus, [p.pct_optimal for p in points], 's--', color='tab:red',
             label='% optimal episodes')
    ax2.set_ylabel('% episodes on an optimal path', color='tab:red')
    ax2.set_ylim(-3, 103)
    lines = ax.get_legend_handles_labels()
    lines2 = ax2.get_legend_handles_labels()
    ax.legend(lines[0] + lines2[0], lines[1] + lines2[1], loc='center right', fontsize=8)
    ax.set_title(f'Fig. 1: advisor alone, world {world} ({episodes} episodes per τ)')
    return _save(fig, path)


# --- Figs. 3 and 4 ---------------------------------------------------------------------------

def _nearest(values: Sequence[float], target: float) -> float:
    return min(values, key=lambda v: (abs(v - target), v))


def _pick_beta(values: Sequence[float], world: str) -> float:
    known = WORLDS.get(world)   # a world of one's own has no paper beta: the smallest one
    return known.beta if known is not None and known.beta in values else min(values)


def _sp_by_tau(analysis: measures.Analysis, combos: pd.DataFrame) -> pd.DataFrame:
    """SP mean and standard error over replications, per tau, for the given combos."""
    reps = analysis.replications
    rows = []
    for combo, r in combos.sort_values('tau').iterrows():
        sp = reps.loc[reps['combo'] == combo, 'sp'].to_numpy(dtype=np.float64)
        se = float(sp.std(ddof=1) / math.sqrt(len(sp))) if len(sp) > 1 else 0.0
        rows.append({'tau': float(r['tau']), 'sp': float(r['sp']), 'se': se,
                     'ar': float(r['ar'])})
    return pd.DataFrame(rows)


def _baseline(analysis: measures.Analysis, world: str, beta: float) -> float | None:
    c = analysis.combos
    auto = c[(c['method'] == 'autonomous') & (c['world'] == world) & (c['beta'] == beta)]
    return float(auto['sp'].iloc[0]) if not auto.empty else None


def plot_sp_vs_tau(analysis: measures.Analysis, world: str, view: str, lam: float,
                   omegas: Sequence[float], beta: float, path: str, title: str) -> str | None:
    """CCRL SP vs tau at Lambda ``lam``, one line per Omega in ``omegas``."""
    c = analysis.combos
    ccrl = c[(c['method'] == 'ccrl') & (c['world'] == world) & (c['view'] == view)
             & (c['lam'] == lam) & (c['beta'] == beta)]
    taus = sorted(ccrl['tau'].unique())
    if not taus:
        return None
    pos = {t: i for i, t in enumerate(taus)}
    fig = _figure()
    ax = fig.add_subplot()
    for omega in omegas:
        data = _sp_by_tau(analysis, ccrl[ccrl['omega'] == omega])
        if data.empty:
            continue
        label = 'Ω = ∞ (no assessment)' if math.isinf(omega) else f'Ω = {omega:g}'
        ax.errorbar([pos[t] for t in data['tau']], data['sp'], yerr=data['se'], marker='o',
                    capsize=3, label=label)
    base = _baseline(analysis, world, beta)
    if base is not None:
        ax.axhline(base, color='tab:gray', ls='--', label=f'autonomous ({base:.0f}%)')
    ax.set_xticks(range(len(taus)), [_tau_name(t) for t in taus])
    ax.set_xlabel('advisor temperature τ (0.01 expert … 1 random)')
    ax.set_ylabel('SP: % sessions reaching the optimum')
    ax.set_ylim(-3, 103)
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8)
    return _save(fig, path)


def plot_ccrl_figures(analysis: measures.Analysis, out_dir: str) -> list[str]:
    """Figs. 3 and 4 and the Omega overview for every (world, view) with CCRL sessions."""
    c = analysis.combos
    ccrl = c[c['method'] == 'ccrl']
    paths: list[str] = []
    tags = world_tags(c['world'].unique())
    for (world, view), group in ccrl.groupby(['world', 'view'], sort=True):
        lam = _nearest(sorted(group['lam'].unique()), 0.05)
        beta = _pick_beta(sorted(group['beta'].unique()), str(world))
        omegas = sorted(group.loc[(group['lam'] == lam) & (group['beta'] == beta),
                                  'omega'].unique())
        finite = [o for o in omegas if not math.isinf(o)]
        tag = f'{tags[str(world)]}_{view}'
        where = f'world {world}, {view} view, Λ = {lam:g}, β = {beta:g}'
        if any(math.isinf(o) for o in omegas):
            p = plot_sp_vs_tau(analysis, str(world), str(view), lam, [math.inf], beta,
                               os.path.join(out_dir, f'fig3_ccrl_no_assessment_{tag}.png'),
                               f'Fig. 3: CCRL without advice assessment\n{where}')
            paths += [p] if p else []
        if finite:
            omega = 1.0 if 1.0 in finite else finite[0]
            p = plot_sp_vs_tau(analysis, str(world), str(view), lam, [omega], beta,
                               os.path.join(out_dir, f'fig4_ccrl_assessment_{tag}.png'),
                               f'Fig. 4: CCRL with advice assessment (Ω = {omega:g})\n{where}')
            paths += [p] if p else []
        if len(omegas) > 1:
            p = plot_sp_vs_tau(analysis, str(world), str(view), lam, omegas, beta,
                               os.path.join(out_dir, f'ccrl_omega_{tag}.png'),
                               f'CCRL: SP vs advisor skill for each Ω\n{where}')
            paths += [p] if p else []
    return paths


# --- learning curves -------------------------------------------------------------------------

def _curve_key(method: str, world: str, view, values: Sequence) -> tuple:
    nums = tuple(None if v is None or (isinstance(v, float) and math.isnan(v)) else float(v)
                 for v in values)
    view = '' if view is None or (isinstance(view, float) and math.isnan(view)) else str(view)
    return (str(method), str(world), view) + nums


def load_curves(out_dir: str) -> dict[tuple, dict[str, np.ndarray]]:
    """curves.npz as combination key -> {'steps', 'helped', 'reached', 'sessions'}."""
    path = os.path.join(out_dir, 'curves.npz')
    if not os.path.exists(path):
        return {}
    # NpzFile decompresses an array on every item access: read each one exactly once.
    with np.load(path) as npz:
        data = {name: npz[name] for name in npz.files}
    out = {}
    for i in range(len(data['method'])):
        key = _curve_key(data['method'][i], data['world'][i], data['view'][i] or None,
                         [data[k][i] for k in ('tau', 'lam', 'omega', 'psi', 'beta')])
        out[key] = {'steps': data['steps_mean'][i], 'helped': data['helped_mean'][i],
                    'reached': data['reached_mean'][i], 'sessions': data['sessions'][i]}
    return out


def _log_steps_axis(ax) -> None:
    """Log scale (the curves fall from ~200 to the optimum, 13-16) with plain step labels."""
    from matplotlib.ticker import FixedLocator, NullFormatter, ScalarFormatter
    ax.set_yscale('log')
    ax.yaxis.set_major_locator(FixedLocator([10, 15, 20, 30, 50, 100, 150, 200]))
    ax.yaxis.set_major_formatter(ScalarFormatter())
    ax.yaxis.set_minor_formatter(NullFormatter())


def plot_learning_curves(analysis: measures.Analysis, out_dir: str) -> list[str]:
    """For every (world, view, tau): the best combination of each method, plus autonomous."""
    curves = load_curves(out_dir)
    if not curves:
        return []
    c = analysis.combos

    def curve_of(row: pd.Series):
        return curves.get(_curve_key(row['method'], row['world'], row['view'],
                                     [row[k] for k in ('tau', 'lam', 'omega', 'psi',
                                                       'beta')]))

    paths: list[str] = []
    tags = world_tags(c['world'].unique())
    collab = c[c['method'].isin(measures.COLLABORATIVE)]
    for (world, view, tau), group in collab.groupby(['world', 'view', 'tau'], sort=True):
        best = measures.best_rows(group, ['method'])
        fig = _figure(7.0, 5.2)
        ax, ax2 = fig.subplots(2, 1, sharex=True, height_ratios=[2, 1])
        autos = c[(c['method'] == 'autonomous') & (c['world'] == world)]
        for _, row in autos.iterrows():
            cur = curve_of(row)
            if cur is not None:
                ax.plot(np.arange(1, len(cur['steps']) + 1), cur['steps'], color='tab:gray',
                        lw=1, label=f'Autonomous (β={row["beta"]:g})')
        for m in measures.COLLABORATIVE:
            rows = best[best['method'] == m]
            if rows.empty:
                continue
            row = rows.iloc[0]
            cur = curve_of(row)
            if cur is None:
                continue
            from ccrl_ros.analysis.sweeps.labels import params_text
            name, color = METHOD_STYLE[m]
            episodes = np.arange(1, len(cur['steps']) + 1)
            label = f'{name} ({params_text(row, False)})'
            ax.plot(episodes, cur['steps'], color=color, lw=1, label=label)
            ax2.plot(episodes, cur['helped'], color=color, lw=1)
        ax.set_ylabel('mean steps per episode')
        _log_steps_axis(ax)
        ax.legend(fontsize=7)
        ax.set_title(f'Learning curves, world {world}, {view} view, advisor τ = {tau:g} '
                     '(best combination per method)', fontsize=9)
        ax2.set_ylabel('mean helped steps')
        ax2.set_xlabel('episode')
        name = f'curves_{tags[str(world)]}_{view}_tau{_tau_name(float(tau))}.png'
        paths.append(_save(fig, os.path.join(out_dir, name)))
    return paths


# --- entry points ----------------------------------------------------------------------------

def write_plots(out_dir: str, w1: float = 0.5, advisor_episodes: int = 500,
                fig1: bool = True, analysis: measures.Analysis | None = None) -> list[str]:
    """Every figure of the module docstring; the PNG paths written. ``analysis`` (of this
    directory's sessions, with the same ``w1``) saves reading and analysing them again."""
    check_advisor_episodes(advisor_episodes)
    if analysis is None:
        analysis = measures.analyse(measures.load_sessions(out_dir), w1)
    paths: list[str] = []
    if fig1:
        info = _run_info(out_dir).get('sweep', {})
        env = EnvConfig.from_mapping(info.get('env') or {}, 'run.json', 'env.')
        gamma = (info.get('advisor') or {}).get('gamma', AdvisorConfig.gamma)
        tags = world_tags(analysis.combos['world'].unique())
        for world in sorted(analysis.combos['world'].unique()):
            paths.append(plot_advisor_skill(str(world), os.path.join(
                out_dir, f'fig1_advisor_skill_{tags[str(world)]}.png'), env, gamma,
                advisor_episodes))
    paths += plot_ccrl_figures(analysis, out_dir)
    paths += plot_learning_curves(analysis, out_dir)
    return paths


if __name__ == '__main__':   # the command line moved to ccrl_ros/cli/ (issue 25)
    raise SystemExit('python -m ccrl_ros.analysis.sweeps.plots is now '
                     'python -m ccrl_ros.cli.plots')
