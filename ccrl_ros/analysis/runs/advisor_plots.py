"""The advisor plots of ``ccrl analyze`` (matplotlib Agg, no pyplot).

``advisor_skill.png``
    per advisor, the softmax log-likelihood of its answers against tau (log axis), relative to
    its maximum, with the 95 % interval shaded and the paper's levels marked.
``advisor_response.png``
    per advisor, the time from request to reply against the episode (a move that was optimal,
    another move, a zero command; timeouts and missing replies drawn at the top) with a
    running median, and the distribution of the times.
"""
from __future__ import annotations

import os
from typing import TYPE_CHECKING

import numpy as np

from ccrl_ros.analysis.advisor.advisor_fit import CHI2_HALF, ONE_SIDED_DROP, PAPER_SCALE
from ccrl_ros.analysis.sweeps.plots import _figure, _save

if TYPE_CHECKING:
    from ccrl_ros.analysis.runs.advisor_session import AdvisorSection

COLORS = ('tab:blue', 'tab:orange', 'tab:green', 'tab:purple')
CAPTIONS = {
    'advisor_skill.png': 'Log-likelihood of the recorded answers for a softmax advisor of '
                         'temperature τ (eq. 6, over Q* of the recorded world), relative to its '
                         'maximum; shaded: the 95 % interval (where the curve is above the '
                         'dotted line; at an end of the allowed range, above the dash-dotted '
                         "one); grey lines: the paper's advisor levels.",
    'advisor_response.png': "Seconds from a request to the advisor's reply (its own service "
                            'events), by episode: optimal moves, other moves, zero commands '
                            '("no advice"); triangles: timed out or no reply; black: running '
                            'median. Right: the distribution of the answered requests.',
}


def plot_skill(section: 'AdvisorSection', path: str) -> str | None:
    fitted = [a for a in section.advisors if a.estimate.profile is not None]
    if not fitted:
        return None
    fig = _figure(7.2, 4.2)
    ax = fig.add_subplot()
    low = 0.0
    for a in fitted:
        grid, ll = a.estimate.profile  # type: ignore[misc]
        est = a.estimate.tau
        assert est is not None
        rel = ll - max(float(ll.max()), a.estimate.fits['softmax'].loglik)
        color = COLORS[a.index % len(COLORS)]
        ax.plot(grid, rel, color=color, lw=1.5, label=f'advisor {a.index}: τ {est.text()}')
        ax.axvspan(est.low, est.high, color=color, alpha=0.15, lw=0)
        ax.axvline(est.value, color=color, lw=1, ls='--')
        low = min(low, -4 * ONE_SIDED_DROP)
    ax.axhline(-CHI2_HALF, color='black', lw=0.8, ls=':',
               label='−χ²₁(0.95)/2: the two-sided 95 % bound')
    ax.axhline(-ONE_SIDED_DROP, color='gray', lw=0.8, ls='-.',
               label='−ln 20: the one-sided bound at an end of the range')
    for tau, name in PAPER_SCALE:
        ax.axvline(tau, color='gray', lw=0.5)
        ax.text(tau, 0.02, f' {name} ({tau:g})', rotation=90, va='bottom',
                ha='left' if tau == PAPER_SCALE[-1][0] else 'right', fontsize=7,
                color='dimgray', transform=ax.get_xaxis_transform())
    ax.set_xscale('log')
    ax.set_ylim(low, 0.5)
    ax.set_xlabel('advisor temperature τ (eq. 6)')
    ax.set_ylabel('log-likelihood − its maximum')
    ax.set_title('How likely the recorded answers are for a softmax advisor of each τ',
                 fontsize=10)
    fig.legend(loc='outside lower center', ncols=1, fontsize=7, frameon=False)
    return _save(fig, path)


def plot_response(section: 'AdvisorSection', path: str) -> str | None:
    rows = [a for a in section.advisors if a.calls]
    if not rows:
        return None
    fig = _figure(8.4, 3.3 * len(rows) + 0.6)
    axes = fig.subplots(len(rows), 2, squeeze=False, width_ratios=(3, 1), sharey='row')
    for (ax, hx), a in zip(axes, rows):
        timed = [c for c in a.calls if c.response_s is not None]
        times = np.array([c.response_s for c in timed]) if timed else np.zeros(0)
        top = float(times.max()) * 1.6 if times.size else 1.0
        groups = (
            ('optimal move', 'tab:green', 'o', [c for c in timed if c.optimal]),
            ('another move', 'tab:orange', 'o',
             [c for c in timed if c.move is not None and not c.optimal]),
            ('zero command ("no advice")', 'tab:gray', 'x',
             [c for c in timed if c.why == 'declined']),
            ('other "no advice"', 'tab:brown', '+',
             [c for c in timed if c.move is None and c.why not in ('declined', 'timed out')]),
        )
        for label, color, marker, cs in groups:
            if cs:
                ax.plot([c.episode for c in cs], [c.response_s for c in cs], marker,
                        color=color, ms=3, ls='', label=f'{label} ({len(cs)})')
        late = [c for c in a.calls if c.why in ('timed out', 'no reply')]
        if late:
            ax.plot([c.episode for c in late], [top] * len(late), 'v', color='tab:red', ms=4,
                    ls='', label=f'timed out / no reply ({len(late)})')
        answered = sorted((c.episode, c.response_s) for c in timed
                          if c.why in ('advice', 'declined'))
        if len(answered) >= 5:
            ep = np.array([e for e, _ in answered], dtype=float)
            t = np.array([x for _, x in answered], dtype=float)
            w = max(5, len(t) // 15)
            med = np.array([np.median(t[max(0, i - w):i + w + 1]) for i in range(len(t))])
            ax.plot(ep, med, '-', color='black', lw=1.2, label=f'running median ({2 * w + 1})')
        if times.size and times.min() > 0:
            ax.set_yscale('log')
        ax.set_xlabel('episode')
        ax.set_ylabel('request → reply (s)')
        ax.set_title(f'advisor {a.index} ({a.kind or "no reply"})', fontsize=9)
        ax.legend(fontsize=6, loc='upper left', bbox_to_anchor=(0.0, -0.2), ncols=3,
                  frameon=False)
        answered_times = a.human.times
        if answered_times.size:
            positive = answered_times[answered_times > 0]
            if positive.size:
                bins = np.geomspace(positive.min() / 1.2, positive.max() * 1.2, 25)
                hx.hist(positive, bins=bins, orientation='horizontal', color='tab:blue',
                        alpha=0.7)
            median_s = float(np.median(answered_times))
            hx.axhline(median_s, color='black', lw=1, label=f'median {median_s:.3g} s')
            hx.legend(fontsize=6, frameon=False)
        hx.set_xlabel('answers')
    return _save(fig, path)


def write_plots(section: 'AdvisorSection', out_dir: str) -> list[str]:
    out = []
    for name, fn in (('advisor_skill.png', plot_skill),
                     ('advisor_response.png', plot_response)):
        path = fn(section, os.path.join(out_dir, name))
        if path:
            out.append(path)
    return out
