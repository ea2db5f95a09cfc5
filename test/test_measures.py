"""The Score of eq. 8, the per-combination measures and the significance marking."""
from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from ccrl_ros.analysis.sweeps import measures
from ccrl_ros.analysis.sweeps.stats import anova, mark_best, tukey_different
from ccrl_ros.errors import ConfigError

SPREAD = np.array([-0.02, -0.01, 0.0, 0.01, 0.02])
"""Five replication offsets with a fixed, small within-method variance."""


# --- eq. 8 -----------------------------------------------------------------------------------

def test_score_hand_worked_example() -> None:
    # Table I, expert rows: SP 99, 98, 100 %; HS 292.2, 268.6, 96.8.
    sp = np.array([99.0, 98.0, 100.0])
    hs = np.array([292.2, 268.6, 96.8])
    got = measures.score(sp, hs, sp.min(), sp.max(), hs.min(), hs.max(), 0.5)
    # SP terms (99-98)/2 = 0.5, 0, 1; HS terms 0, (292.2-268.6)/195.4, 1.
    expected = [0.5 * 0.5 + 0.5 * 0.0, 0.5 * 0.0 + 0.5 * (23.6 / 195.4), 1.0]
    assert got == pytest.approx(expected)
    # W1 = 1 ranks by SP alone, W1 = 0 by HS alone.
    assert measures.score(sp, hs, 98, 100, 96.8, 292.2, 1.0) == pytest.approx([0.5, 0, 1])
    assert measures.score(sp, hs, 98, 100, 96.8, 292.2, 0.0) == pytest.approx(
        [0, 23.6 / 195.4, 1])


def test_score_when_max_equals_min() -> None:
    # All SP equal: the SP term is 1 for everyone (0.5 * 1); HS still ranks (0.5 * (1, 0)).
    got = measures.score(np.array([50.0, 50.0]), np.array([10.0, 20.0]), 50, 50, 10, 20)
    assert got == pytest.approx([1.0, 0.5])
    # A lone combination (both spans zero) scores 1.
    assert measures.score(np.array([30.0]), np.array([5.0]), 30, 30, 5, 5) == pytest.approx([1])
    assert not np.isnan(measures.normalised(np.array([1.0]), 1.0, 1.0, False)).any()


@pytest.mark.parametrize('w1', [-0.1, 1.5, 'half', True])
def test_weight_out_of_range(w1) -> None:
    with pytest.raises(ConfigError, match=r'w1: .*\[0, 1\]'):
        measures.score(np.array([1.0]), np.array([1.0]), 0, 1, 0, 1, w1)


# --- analyse ---------------------------------------------------------------------------------

def _rows(method, tau, lam, omega, psi, sp_by_rep, hs_by_rep, world='I', view='full'):
    """Two sessions per replication with the given success flags and helped steps."""
    out = []
    for r, (sps, hss) in enumerate(zip(sp_by_rep, hs_by_rep)):
        for s, (sp, hs) in enumerate(zip(sps, hss)):
            out.append({'method': method, 'world': world, 'view': view, 'tau': tau, 'lam': lam,
                        'omega': omega, 'psi': psi, 'beta': 1.3, 'replication': r,
                        'session': s, 'sp': sp, 'hs': hs, 'ar': hs // 10, 'requests': hs,
                        'final_steps': 13})
    return out


def _sessions() -> pd.DataFrame:
    nan = math.nan
    rows = []
    # tau 0.01: ccrl SP 100 % (reps 100, 100), HS 100; ia SP 50 % (reps 0, 100), HS 300.
    rows += _rows('ccrl', 0.01, 0.05, math.inf, nan, [[1, 1], [1, 1]], [[100, 100]] * 2)
    rows += _rows('ia', 0.01, nan, nan, 0.3, [[0, 0], [1, 1]], [[300, 300]] * 2)
    # tau 1: ccrl SP 0 %, HS 50; ia SP 50 %, HS 250 (reps 200, 300).
    rows += _rows('ccrl', 1.0, 0.05, math.inf, nan, [[0, 0], [0, 0]], [[50, 50]] * 2)
    rows += _rows('ia', 1.0, nan, nan, 0.3, [[1, 0], [0, 1]], [[200, 200], [300, 300]])
    # A combined combination present at tau 1 only: scored there, left out of 'all levels'.
    rows += _rows('combined', 1.0, 0.05, 1.0, 0.3, [[0, 0], [0, 0]], [[50, 50]] * 2)
    # The autonomous baseline: no tau, no view, no score.
    rows += _rows('autonomous', nan, nan, nan, nan, [[1, 0], [1, 1]], [[0, 0]] * 2, view=None)
    df = pd.DataFrame(rows)
    df['sp'] = df['sp'].astype(bool)
    return df


def test_analyse_measures_and_scores() -> None:
    a = measures.analyse(_sessions())
    c = a.combos.set_index(['method', 'tau'])
    assert c.loc[('ccrl', 0.01), 'sp'] == 100 and c.loc[('ccrl', 0.01), 'hs'] == 100
    assert c.loc[('ia', 0.01), 'sp'] == 50 and c.loc[('ia', 1.0), 'hs'] == 250
    # tau 0.01 group: ccrl best on both measures.
    assert c.loc[('ccrl', 0.01), 'score'] == pytest.approx(1.0)
    assert c.loc[('ia', 0.01), 'score'] == pytest.approx(0.0)
    # tau 1 group: SP 0..50, HS 50..250: ccrl 0.5*0 + 0.5*1; ia 0.5*1 + 0.5*0; combined = ccrl.
    assert c.loc[('ccrl', 1.0), 'score'] == pytest.approx(0.5)
    assert c.loc[('ia', 1.0), 'score'] == pytest.approx(0.5)
    assert c.loc[('combined', 1.0), 'score'] == pytest.approx(0.5)
    auto = a.combos[a.combos['method'] == 'autonomous'].iloc[0]
    assert auto['sp'] == 75 and math.isnan(auto['score'])

    # Replication scores use the group's bounds; their mean is the combination's score.
    reps = a.replications
    ia1 = c.index.get_loc(('ia', 0.01))
    ia_combo = a.combos.index[ia1]
    rep_scores = reps.loc[reps['combo'] == ia_combo, 'score'].to_numpy()
    assert rep_scores == pytest.approx([0.5 * (0 - 50) / 50 + 0.0, 0.5 * (100 - 50) / 50])
    for combo, row in a.combos.dropna(subset=['score']).iterrows():
        assert reps.loc[reps['combo'] == combo, 'score'].mean() == pytest.approx(row['score'])

    # 'All levels': ccrl (1 + 0.5)/2, ia (0 + 0.5)/2; combined lacks tau 0.01 so it is out.
    lv = a.levels.set_index('method')
    assert set(lv.index) == {'ccrl', 'ia'}
    assert lv.loc['ccrl', 'score'] == pytest.approx(0.75)
    assert lv.loc['ia', 'score'] == pytest.approx(0.25)
    assert lv.loc['ia', 'sp'] == pytest.approx(50) and lv.loc['ia', 'hs'] == pytest.approx(275)
    lv_reps = a.level_replications
    ccrl_level = a.levels.index[a.levels['method'] == 'ccrl'][0]
    assert lv_reps.loc[lv_reps['level'] == ccrl_level, 'score'].mean() == pytest.approx(0.75)


def test_best_rows_tie_breaks_on_sp_then_hs() -> None:
    frame = pd.DataFrame({'method': ['ccrl'] * 3, 'score': [0.8, 0.8, 0.8],
                          'sp': [60.0, 70.0, 70.0], 'hs': [10.0, 30.0, 20.0], 'lam': [1, 2, 3]})
    best = measures.best_rows(frame, ['method'])
    assert list(best['lam']) == [3]


# --- significance ----------------------------------------------------------------------------

def test_clear_winner_is_marked_alone() -> None:
    m = mark_best({'ccrl': 0.5 + SPREAD, 'ia': 0.6 + SPREAD, 'combined': 0.9 + SPREAD})
    assert m.marked == ('combined',)
    assert m.ranking == ('combined', 'ia', 'ccrl')
    assert m.p_anova < 0.05


def test_tie_of_two_both_marked() -> None:
    m = mark_best({'ccrl': 0.4 + SPREAD, 'ia': 0.9 + SPREAD, 'combined': 0.905 + SPREAD[::-1]})
    assert set(m.marked) == {'ia', 'combined'}
    assert not m.different[('combined', 'ia')]
    assert m.different[('combined', 'ccrl')] and m.different[('ia', 'ccrl')]


def test_no_difference_none_marked() -> None:
    m = mark_best({'ccrl': 0.70 + SPREAD, 'ia': 0.705 + SPREAD[::-1],
                   'combined': 0.70 + np.roll(SPREAD, 2)})
    assert m.marked == ()
    assert m.p_anova >= 0.05


def test_top_not_separable_from_all_others_none_marked() -> None:
    # combined > ia > ccrl in steps each too small for Tukey, but combined vs ccrl is large:
    # no top-k set beats all the rest, so nothing is marked although ANOVA rejects.
    m = mark_best({'ccrl': 0.50 + 1.5 * SPREAD, 'ia': 0.53 + 1.5 * SPREAD,
                   'combined': 0.56 + 1.5 * SPREAD})
    assert m.p_anova < 0.05
    assert not m.different[('combined', 'ia')] and not m.different[('ia', 'ccrl')]
    assert m.marked == ()


def test_anova_and_tukey_match_the_libraries() -> None:
    from scipy.stats import f_oneway
    a, b, c = 0.5 + SPREAD, 0.52 + SPREAD[::-1], 0.6 + np.roll(SPREAD, 1)
    assert anova([a, b, c]) == pytest.approx(tuple(f_oneway(a, b, c)))
    diff = tukey_different({'x': a, 'y': b, 'z': c})
    assert diff[frozenset(('x', 'z'))] and not diff[frozenset(('x', 'y'))]


def test_degenerate_samples() -> None:
    # Zero within-method variance: exact decision instead of a NaN test.
    m = mark_best({'a': [1.0] * 5, 'b': [0.5] * 5, 'c': [0.5] * 5})
    assert m.marked == ('a',)
    assert mark_best({'a': [1.0] * 5, 'b': [1.0] * 5}).marked == ()
    # One replication, or one method: nothing can be tested.
    one = mark_best({'a': [1.0], 'b': [0.0]})
    assert one.marked == () and 'replications' in one.note
    assert mark_best({'a': [1.0, 0.9]}).marked == ()
