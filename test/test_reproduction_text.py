"""The reproduction report's verdicts are computed: on small synthetic sweeps where a
comparison flips, the sentence flips with it (no sweep is run)."""
from __future__ import annotations

import math
from typing import Any

import pandas as pd

from ccrl_ros.analysis.sweeps.reproduction import baseline_sections, figs_sections
from ccrl_ros.analysis.sweeps.reproduction.data import Context, SweepData
from ccrl_ros.analysis.sweeps.reproduction.fig_data import fig_rows
from ccrl_ros.paper import PAPER_CLAIMS

TAUS = (0.01, 0.3, 1.0)
COLUMNS = dict(psi=math.nan, beta=1.3, se_final=1.0, se_greedy=1.0, hs=100.0, sessions=500,
               final_steps=20.0, converged_episode=50.0, rejected_episode=30.0,
               greedy_lost=0.0, final_only=0.0, greedy_only=0.0)


def row(**values) -> dict:
    out = dict(COLUMNS, world='I', view='limited', lam=0.05, omega=math.inf, ar=40.0,
               converged=100.0, rejected=0.0)
    out.update(values)
    out.setdefault('sp_greedy', out['sp_final'])
    return out


def context(inf_sp=(94.0, 93.0, 92.8), one_sp=(89.0, 78.8, 70.4), auto=64.0,
            one_ar=(19.3, 12.2, 11.9), extras=None) -> Context:
    """CCRL in world I's limited view at Lambda 0.05, Omega inf and 1, three advisors, and
    the autonomous baseline: the cells Figs. 3/4 read."""
    rows = [row(method='autonomous', tau=math.nan, lam=math.nan, sp_final=auto, ar=0.0)]
    for tau, inf, one, ar in zip(TAUS, inf_sp, one_sp, one_ar):
        rows.append(row(method='ccrl', tau=tau, sp_final=inf))
        rows.append(row(method='ccrl', tau=tau, omega=1.0, sp_final=one, ar=ar,
                        rejected=95.0, converged=1.0))
    none: Any = None  # the Figs. 3/4 text reads only the combinations
    data = SweepData(path='synthetic', info={'sweep': {'episodes': 200}}, final=none,
                     greedy=none, combos=pd.DataFrame(rows))
    return Context(main=data, extras=extras or {}, missing=[], alpha=0.05, fig_dir=None,
                   doc_dir='.', command='', figures=[], blocks={})


def fig3(ctx: Context) -> str:
    fig = fig_rows(ctx.main, 'limited')
    assert fig is not None
    return figs_sections.fig3_text(ctx, fig, None)


def fig4(ctx: Context) -> str:
    fig = fig_rows(ctx.main, 'limited')
    assert fig is not None
    return figs_sections.fig4_text(ctx, fig, {})


def test_fig3_verdict_follows_the_random_advisor() -> None:
    broken = fig3(context())
    assert broken.startswith('**Why Fig. 3 differs.**')
    assert 'above the autonomous 64.0 %' in broken
    assert 'Two rules of our model break the cycle.' in broken
    cycle = fig3(context(inf_sp=(94.0, 40.0, 20.0)))
    assert cycle.startswith('**Fig. 3 agrees.**')
    assert 'below the autonomous 64.0 %' in cycle
    assert 'break' not in cycle


def test_fig4_verdicts_follow_the_data() -> None:
    text = fig4(context())
    assert text.startswith('**Why Fig. 4 differs.**')
    assert 'falls monotonically with τ' in text
    assert 'the expert does worse than without (89.0 % against 94.0 %' in text
    assert 'because in the limited view' in text
    assert 'The random advisor ends above the autonomous baseline' in text
    assert 'exploration that Q-learning uses' in text
    assert 'Q-learning' in text and 'minimum between' in text
    # The paper's own verdicts come from paper.py: 72 < 82 (worse), 53 < 63 (below).
    assert 'the paper: worse, 72 against 82 %' in text
    assert 'the paper: below, 53 against 63 %' in text
    # The expert better with assessment, the random advisor below the baseline, the
    # minimum at the paper's tau: the sentences turn.
    paper = (PAPER_CLAIMS['fig4_expert'].value, 50.0, PAPER_CLAIMS['fig4_random'].value)
    turned = fig4(context(inf_sp=(70.0, 60.0, 60.0), one_sp=paper))
    assert turned.startswith('**Fig. 4 agrees.**')
    assert 'is lowest at τ = 0.3 and rises again towards τ = 1' in turned
    assert 'the expert does better than without' in turned
    assert 'because' not in turned
    assert 'The random advisor ends below the autonomous baseline' in turned
    assert 'exploration that Q-learning uses' not in turned
    assert 'the defaults has the Fig. 4 minimum between' in turned


def test_baseline_agreement_is_computed() -> None:
    agreeing = baseline_sections._baseline_agreement(context())
    assert agreeing.startswith('The baseline agreeing is therefore by construction')
    apart = baseline_sections._baseline_agreement(context(auto=80.0))
    assert apart.startswith('Here it does not agree (world I: 80.0 % against 63.0 %')


def test_convergence_off_shape_is_computed() -> None:
    ctx = context()
    fig = fig_rows(ctx.main, 'limited')
    assert fig is not None
    low = fig_rows(context(inf_sp=(94.0, 42.8, 43.2)).main, 'limited')
    high = fig_rows(context(inf_sp=(94.0, 92.0, 91.0)).main, 'limited')
    assert low is not None and high is not None
    shaped = figs_sections._convergence_off_text(ctx, fig, low)
    assert 'final-episode SP falls to 43.2 %' in shaped
    assert "the shape of the paper's Fig. 3." in shaped
    assert 'Greedy SP falls too' in shaped  # the synthetic greedy SP equals the final one
    flat = figs_sections._convergence_off_text(ctx, fig, high)
    assert "not the shape of the paper's Fig. 3." in flat
    assert 'in the measurement' not in flat


def test_expert_world_ii_reading_is_computed() -> None:
    def ctx_with(final: float, greedy: float) -> Context:
        ctx = context()
        extra = pd.DataFrame([row(method='ccrl', world='II', view='full', tau=0.01, omega=1.0,
                                  beta=0.7, sp_final=final, sp_greedy=greedy)])
        ctx.main.combos = pd.concat([ctx.main.combos, extra], ignore_index=True)
        return ctx

    greedy = ' '.join(baseline_sections._world_ii_text(ctx_with(78.8, 99.4), None))
    assert 'The difference is the exploration left in the last episode' in greedy
    assert "Greedy SP is the closer reading of the paper's 96 %." in greedy
    final = ' '.join(baseline_sections._world_ii_text(ctx_with(95.0, 80.0), None))
    assert 'The difference is the exploration' not in final
    assert "Final-episode SP is the closer reading of the paper's 96 %." in final


def test_no_paper_number_is_typed_into_the_report() -> None:
    """The paper's numbers come from ccrl_ros/paper.py: none of them (ten and above, bar the
    100 of percentages and the 60 of seconds per minute) is a literal of the report's code,
    as a number or inside its text ('paper 72 %')."""
    import ast
    import pathlib
    import re

    from ccrl_ros.analysis.sweeps import reproduction
    from ccrl_ros.paper import PAPER_TABLES

    paper = {c.value for c in PAPER_CLAIMS.values()}
    paper |= {v for r in PAPER_TABLES for v in (r.sp, r.hs)}
    paper = {float(v) for v in paper if v >= 10} - {60.0, 100.0}
    number = re.compile(r'(?<![\w.])\d+(?:\.\d+)?(?![\w.]*\d)')
    found = []
    for path in pathlib.Path(reproduction.__file__).parent.glob('*.py'):
        for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'))):
            if not isinstance(node, ast.Constant) or isinstance(node.value, bool):
                continue
            if isinstance(node.value, (int, float)):
                values = [float(node.value)]
            elif isinstance(node.value, str):
                values = [float(m) for m in number.findall(node.value)]
            else:
                continue
            found += [f'{path.name}:{node.lineno}: {v:g}' for v in values if v in paper]
    assert not found, found


def test_ties_read_as_ties() -> None:
    """Equal numbers give neither verdict: no 'closer' reading, no 'worse' expert."""
    ctx = context()
    extra = pd.DataFrame([row(method='ccrl', world='II', view='full', tau=0.01, omega=1.0,
                              beta=0.7, sp_final=92.0, sp_greedy=100.0)])
    ctx.main.combos = pd.concat([ctx.main.combos, extra], ignore_index=True)
    text = ' '.join(baseline_sections._world_ii_text(ctx, None))
    assert "Neither SP reading is closer to the paper's 96 %." in text
    same = fig4(context(inf_sp=(89.0, 80.0, 70.0), auto=70.4))
    assert 'the expert does no better than without (89.0 % against 89.0 %' in same
    assert 'The random advisor ends level with the autonomous baseline' in same
