"""Which methods are significantly best: one-way ANOVA and Tukey's HSD at 95 % (paper III.G).

The samples are the replication scores of each method's best combination in a group (see
``.measures`` for how they are computed). The paper's rule for its tables, "significant best
scores are marked in gray. When two scores are marked it means they are significantly better
than the third, but there is no significance between them. When none is marked it means there
is no significant difference", becomes ``mark_best``:

1. one-way ANOVA (``scipy.stats.f_oneway``) over the methods; p >= alpha: none is marked;
2. Tukey's HSD (``statsmodels`` ``pairwise_tukeyhsd``, family-wise alpha) between every pair;
3. with the methods ranked by mean score, the marked set is the smallest top-k (k < number of
   methods) whose every member is significantly different from (and, being ranked above,
   better than) every method outside it. k = 1: the top method beats all others; k = 2: the
   top two both beat the third but, k = 1 having failed, do not differ from each other. No
   such k: none is marked.

Choices (collected into docs/choices.md):

* A test needs at least two methods and at least two replications per method (a within-group
  variance); otherwise nothing is marked, rather than guessing.
* Zero within-group variance (every replication of every method scores the same, which happens
  in degenerate grids): the F and Tukey statistics are undefined; the decision is then exact —
  means that differ are different — instead of a NaN test.
* Tukey's HSD is run even when the design is unbalanced; with equal replications (always the
  case in a sweep) the marked set is exactly the paper's rule.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np

ALPHA = 0.05
"""The paper's 95 % confidence level."""


@dataclass(frozen=True)
class Marking:
    """The outcome of the tests for one group of methods."""

    marked: tuple[str, ...]
    """The significantly best methods (empty: no significant difference)."""
    ranking: tuple[str, ...]
    """All methods, best mean first."""
    means: dict[str, float]
    f_stat: float
    p_anova: float
    different: dict[tuple[str, str], bool] = field(default_factory=dict)
    """Tukey's decision per (a, b), a ranked above b: True = significantly different."""
    note: str = ''
    """Why nothing was tested, if so."""


def anova(samples: Sequence[np.ndarray]) -> tuple[float, float]:
    """(F, p) of a one-way ANOVA; (inf, 0) / (nan, 1) when the within variance is zero."""
    from scipy.stats import f_oneway
    arrays = [np.asarray(s, dtype=np.float64) for s in samples]
    if _within_ss(arrays) == 0.0:
        means = {float(a.mean()) for a in arrays}
        return (np.inf, 0.0) if len(means) > 1 else (np.nan, 1.0)
    res = f_oneway(*arrays)
    return float(res.statistic), float(res.pvalue)


def _within_ss(arrays: Sequence[np.ndarray]) -> float:
    return float(sum(((a - a.mean()) ** 2).sum() for a in arrays))


def tukey_different(samples: Mapping[str, np.ndarray], alpha: float = ALPHA
                    ) -> dict[frozenset, bool]:
    """Tukey's HSD decision for every unordered pair of methods."""
    names = list(samples)
    arrays = [np.asarray(samples[n], dtype=np.float64) for n in names]
    if _within_ss(arrays) == 0.0:
        return {frozenset((a, b)): bool(arrays[i].mean() != arrays[j].mean())
                for i, a in enumerate(names) for j, b in enumerate(names) if i < j}
    from statsmodels.stats.multicomp import pairwise_tukeyhsd
    endog = np.concatenate(arrays)
    groups = np.concatenate([[n] * len(a) for n, a in zip(names, arrays)])
    res = pairwise_tukeyhsd(endog, groups, alpha=alpha)
    unique = [str(g) for g in res.groupsunique]
    # statsmodels lists the pairs in upper-triangle order of its sorted group names.
    rows, cols = np.triu_indices(len(unique), 1)
    return {frozenset((unique[i], unique[j])): bool(rej)
            for i, j, rej in zip(rows, cols, res.reject)}


def mark_best(samples: Mapping[str, Sequence[float] | np.ndarray],
              alpha: float = ALPHA) -> Marking:
    """The paper's 'marked in gray' rule over the methods' replication scores."""
    arrays = {k: np.asarray(v, dtype=np.float64) for k, v in samples.items()}
    arrays = {k: v[~np.isnan(v)] for k, v in arrays.items()}
    means = {k: float(v.mean()) if len(v) else float('nan') for k, v in arrays.items()}
    ranking = tuple(sorted(arrays, key=lambda k: (-means[k], k)))
    if len(arrays) < 2:
        return Marking((), ranking, means, np.nan, np.nan, note='fewer than two methods')
    if min(len(v) for v in arrays.values()) < 2:
        return Marking((), ranking, means, np.nan, np.nan,
                       note='fewer than two replications')
    f_stat, p = anova(list(arrays.values()))
    if not p < alpha:
        return Marking((), ranking, means, f_stat, p)
    diff = tukey_different(arrays, alpha)
    different = {(a, b): diff[frozenset((a, b))]
                 for i, a in enumerate(ranking) for b in ranking[i + 1:]}
    for k in range(1, len(ranking)):
        top, rest = ranking[:k], ranking[k:]
        if all(different[(a, b)] and means[a] > means[b] for a in top for b in rest):
            return Marking(top, ranking, means, f_stat, p, different)
    return Marking((), ranking, means, f_stat, p, different)
