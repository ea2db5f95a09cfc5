"""The fit of the open rules (ccrl_ros/fit, issue 14): the paper's data, the distances, the
store, the command line, and that the search finds a planted rule set."""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import pytest

from ccrl_ros import paper
from ccrl_ros.errors import ConfigError
from ccrl_ros.fit import claims as cl
from ccrl_ros.fit.evaluate import Size, measure_cells, measure_fig1
from ccrl_ros.fit.search import Fit, Settings
from ccrl_ros.fit.space import DIMENSIONS, RuleSet, run_key
from ccrl_ros.fit.store import Store

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


# --- the paper's numbers ----------------------------------------------------------------------

def test_paper_tables_and_claims_are_whole():
    assert len(paper.PAPER_TABLES) == 30
    assert len(paper.blocks()) == 10
    for view, tau in paper.blocks():
        assert [r.method for r in paper.table_rows(view, tau)] == list(paper.TABLE_METHODS)
    # The best printed Score per block, ties kept (Table I, tau = 0.1: IA 0.98 = Combined).
    assert paper.best_methods('full', 0.1) == {'ia', 'combined'}
    assert paper.best_methods('limited', 1.0) == {'ccrl'}
    assert paper.best_methods('full', None) == {'combined'}
    targets = cl.paper_targets()
    ids = [c.id for c in targets.claims]
    assert len(ids) == len(set(ids)) == 82
    assert all(c.where and c.label for c in targets.claims)
    kinds = {c.kind for c in targets.claims}
    assert kinds == {'sp', 'hs', 'steps', 'optimal', 'sp_at_most', 'worst_tau', 'best'}
    # Every row of the tables is an SP claim and an HS claim; 'All levels' spans four taus.
    rows = [c for c in targets.claims if c.id.startswith('T')]
    assert len(rows) == 60
    assert all(len(c.cells) == 4 for c in rows if '_all_' in c.id)
    # The table rows' parameters lie on the Score grid, so the rankings see them.
    grid = set(targets.grid_cells())
    assert all(cell in grid for c in rows for cell in c.cells)


def test_cells_are_canonical_and_valid():
    a = cl.Cell.make('autonomous', 'I', 'limited', tau=0.3, lam=0.9)
    assert a == cl.Cell.make('autonomous') and a.key == 'I/full/autonomous'
    ia = cl.Cell.make('ia', 'I', 'limited', tau=1.0, psi=0.1, lam=0.9)
    assert ia.lam == 0.05 and ia.key == 'I/limited/ia/tau=1/psi=0.1'
    from ccrl_ros.fit.evaluate import cell_config
    for cell in cl.paper_targets().cells():
        cfg = cell_config(cell, RuleSet(), 200)
        assert cfg.method.method == cell.method and cfg.advisor.view == cell.view
        assert cfg.learner.beta == paper.PAPER_CLAIMS[f'beta_{cell.world}'].value


# --- distances ---------------------------------------------------------------------------------

def _measured(sp, hs=None, fig1=None, definition='final_episode'):
    cells = {'c': cl.CellStats(sp_final=tuple(sp), sp_greedy=tuple(sp),
                               hs=tuple(hs or [0.0] * len(sp)), ar=tuple([0.0] * len(sp)))}
    return cl.Measured(cells=cells, fig1=fig1 or {}, sp_definition=definition)


class _KeyCell:
    key = 'c'
    tau = 0.3


def test_sp_distance_and_tolerance():
    # At 500 sessions two standard errors of a difference exceed 5 points between about 20
    # and 80 %; near the ends the 5 points decide.
    assert cl.sp_tolerance(99.0, 99.0, 500) == 5.0
    assert cl.sp_tolerance(50.0, 50.0, 500) == pytest.approx(200 * math.sqrt(0.5 / 500))
    assert cl.sp_tolerance(15.0, 15.0, 500) == 5.0
    claim = cl.Claim('x', 'sp', 63.0, 'here', (_KeyCell(),))
    near = cl.evaluate(claim, _measured([60.0, 64.0]))
    assert near.ours == 62.0 and near.distance == 1.0 and near.reproduced
    assert near.se == pytest.approx(2.0)
    far = cl.evaluate(claim, _measured([70.0, 70.0]))
    tol = 200 * math.sqrt((0.63 * 0.37 + 0.7 * 0.3) / 500)
    assert far.distance == 7.0 and not far.reproduced
    assert far.tolerance == pytest.approx(tol) and far.normalised == pytest.approx(7.0 / tol)
    bound = cl.Claim('y', 'sp_at_most', 53.0, 'here', (_KeyCell(),))
    assert cl.evaluate(bound, _measured([40.0])).distance == 0.0
    assert cl.evaluate(bound, _measured([60.0])).distance == 7.0


def test_hs_and_steps_are_log_ratios():
    hs = cl.Claim('h', 'hs', 100.0, 'here', (_KeyCell(),))
    o = cl.evaluate(hs, _measured([0.0], hs=[150.0]))
    assert o.distance == pytest.approx(math.log(1.5)) and o.reproduced
    assert not cl.evaluate(hs, _measured([0.0], hs=[151.0])).reproduced
    assert math.isfinite(cl.evaluate(hs, _measured([0.0], hs=[0.0])).distance)
    steps = cl.Claim('s', 'steps', 178.0, 'here', tau=1.0)
    o = cl.evaluate(steps, _measured([0.0], fig1={1.0: (172.6, 0.0)}))
    assert o.distance == pytest.approx(abs(math.log(172.6 / 178))) and o.reproduced
    assert not cl.evaluate(steps, _measured([0.0], fig1={1.0: (150.0, 0.0)})).reproduced


def test_worst_tau_and_total():
    cells = tuple(cl.Cell.make('ccrl', 'I', 'limited', tau=t, lam=0.05, omega=1.0)
                  for t in (0.01, 0.3, 1.0))
    claim = cl.Claim('w', 'worst_tau', 0.3, 'here', cells)

    def measured(values):
        return cl.Measured(cells={c.key: cl.CellStats((v,), (v,), (0.0,), (0.0,))
                                  for c, v in zip(cells, values)}, fig1={})
    hit = cl.evaluate(claim, measured([80.0, 50.0, 60.0]))
    assert hit.reproduced and hit.ours == 0.3 and hit.distance == 0.0
    miss = cl.evaluate(claim, measured([80.0, 70.0, 60.0]))
    assert not miss.reproduced and miss.ours == 1.0 and miss.distance == 10.0
    assert cl.total([hit, miss]) == pytest.approx(10.0 / cl.SP_POINTS)


# --- the rule space ----------------------------------------------------------------------------

def test_rule_sets_and_twins():
    by = {o.label: o for opts in DIMENSIONS.values() for o in opts}
    default = RuleSet()
    # Twins run one set of sessions: q_learning advice with a Q-learning learner is "same",
    # collision_update is moot once collisions terminate, the SP definition runs nothing.
    assert run_key(RuleSet((by['advised=q_learning'],))) == run_key(default)
    assert run_key(RuleSet((by['sp=greedy'],))) == run_key(default)
    assert (run_key(RuleSet((by['collision=terminate'], by['collision_update=terminal'])))
            == run_key(RuleSet((by['collision=terminate'],))))
    assert run_key(RuleSet((by['collision_update=terminal'],))) != run_key(default)
    assert (run_key(RuleSet((by['update=sarsa'], by['advised=q_learning'])))
            != run_key(RuleSet((by['update=sarsa'],))))
    with pytest.raises(ValueError):
        RuleSet((by['gamma=0.8'], by['gamma=0.95']))
    rs = RuleSet.from_labels(['gamma=0.95', 'sp=greedy'])
    assert rs.sp_definition == 'greedy' and rs.session_overrides() == {
        'learner': {'gamma': 0.95}}
    assert RuleSet.from_labels(rs.to_json()) == rs
    with pytest.raises(ValueError, match='unknown option'):
        RuleSet.from_labels(['gamma=2'])


# --- the search finds a planted rule set -------------------------------------------------------

PLANT_EPISODES = 80
PLANT_CELLS = (
    cl.Cell.make('autonomous'),
    cl.Cell.make('ccrl', 'I', 'full', tau=0.3, lam=0.3, omega=7.0),
    cl.Cell.make('ccrl', 'I', 'limited', tau=0.01, lam=0.05, omega=math.inf),
    cl.Cell.make('ia', 'I', 'full', tau=0.1, psi=0.5),
    cl.Cell.make('combined', 'I', 'full', tau=1.0, lam=0.3, omega=7.0, psi=1.0),
)


def planted_targets(rules: RuleSet, size: Size) -> cl.Targets:
    """Published numbers generated by the engine from a known rule set: SP and HS of a few
    cells and the advisor alone at tau 1 (Fig. 1)."""
    stats, _ = measure_cells(PLANT_CELLS, rules, size)
    fig1 = measure_fig1(rules, [1.0])
    out = []
    for cell in PLANT_CELLS:
        s = stats[cell.key]
        sp = sum(s.sp(rules.sp_definition)) / len(s.hs)
        out.append(cl.Claim(f'{cell.key}_sp', 'sp', sp, 'planted', (cell,), n=size.per_cell))
        if cell.method != 'autonomous':
            out.append(cl.Claim(f'{cell.key}_hs', 'hs', sum(s.hs) / len(s.hs), 'planted',
                                (cell,)))
    out.append(cl.Claim('fig1_steps', 'steps', fig1[1.0][0], 'planted', tau=1.0))
    return cl.Targets(claims=tuple(out))


@pytest.mark.parametrize('plant_seed', [777, 4242])
def test_fit_ranks_a_planted_variant_first(plant_seed):
    """The fit must find the rule set the numbers came from: a pair (so neither single is
    enough), measured on other session seeds than the fit's (so it must see through noise),
    among every option of four dimensions (24 rule sets)."""
    planted = RuleSet.from_labels(['convergence=literal', 'q_init=pessimistic'])
    targets = planted_targets(planted, Size(2, 40, seed=plant_seed, episodes=PLANT_EPISODES))
    settings = Settings(screen=Size(1, 40, seed=1, episodes=PLANT_EPISODES),
                        confirm=Size(2, 40, seed=5, episodes=PLANT_EPISODES),
                        grid=Size(1, 1, episodes=PLANT_EPISODES), pairs_of=4, triples_of=3,
                        finalists=2, passes=2, min_gain=0.5,
                        dimensions=('q_init', 'convergence', 'collision_update',
                                    'mislead_compare'))
    lines: list[str] = []
    result = Fit(targets, settings, Store(None), lines.append).run()
    assert result.best.rules == planted, [(x.rules.label, x.total) for x in result.confirmed]
    screened = sorted(result.screened, key=lambda x: x.order)
    assert screened[0].rules == planted, [(x.rules.label, x.total) for x in screened[:3]]
    assert result.best.reproduced > result.default.reproduced
    assert result.default.total > 2 * result.best.total
    # Every stage ran (triples when three of the best singles lie in distinct dimensions).
    assert {'default', 'singles', 'pairs', 'descent1'} <= set(result.stages)
    top = [x.rules.options[0].dimension for x in sorted(
        (x for x in result.screened if x.stage == 'singles'), key=lambda x: x.order)][:3]
    if len(set(top)) == 3:
        assert 'triples' in result.stages
    # Finalists: where the search ended, then the best single option (distinct from it).
    assert len(result.confirmed) == 3 and result.default.rules == RuleSet()
    assert any(len(x.rules.options) == 1 for x in result.confirmed)
    assert len(lines) == len(result.screened) + len(result.confirmed)


def test_store_resumes_and_refuses(tmp_path):
    planted = RuleSet.from_labels(['advised=none'])
    size = Size(1, 6, seed=3, episodes=30)
    targets = planted_targets(planted, size)
    settings = Settings(screen=size, confirm=Size(2, 6, seed=3, episodes=30),
                        grid=Size(1, 1, episodes=30), pairs_of=2, triples_of=0, finalists=1,
                        passes=1, dimensions=('advised', 'sp'))
    out = str(tmp_path / 'fit')
    store = Store(out)
    assert store.open(resume=False, force=False, manifest={'code': 'a'}) == 0
    first = Fit(targets, settings, store, lambda line: None).run()
    n = store.lines
    assert n > 0
    with pytest.raises(ConfigError, match='--resume'):
        Store(out).open(resume=False, force=False, manifest={'code': 'a'})
    with pytest.raises(ConfigError, match='other code'):
        Store(out).open(resume=True, force=False, manifest={'code': 'b'})
    # A line cut by a kill is dropped; the rest is read back and nothing is measured again.
    with open(os.path.join(out, 'measured.jsonl'), 'a', encoding='utf-8') as fh:
        fh.write('{"run": "cut')
    again = Store(out)
    assert again.open(resume=True, force=False, manifest={'code': 'a'}) == n
    log: list[str] = []
    second = Fit(targets, settings, again, log.append).run()
    assert again.lines == n, 'a resumed fit measured again'
    assert [x.total for x in second.confirmed] == [x.total for x in first.confirmed]
    assert second.best.rules == first.best.rules


# --- the command line --------------------------------------------------------------------------

def test_cli_writes_results_and_splices_the_doc(tmp_path):
    doc = tmp_path / 'reproduction.md'
    doc.write_text('# Report\n\ntext\n\n## Regenerating\n\nhow\n', encoding='utf-8')
    out = tmp_path / 'fit'
    cmd = [sys.executable, '-m', 'ccrl_ros.cli', 'fit', '--out', str(out), '--screen', '1x2',
           '--confirm', '2x2', '--grid', '1x1', '--dimensions', 'collision_update,sp',
           '--pairs-of', '2', '--triples-of', '0', '--finalists', '1', '--passes', '1',
           '--doc', str(doc)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=900, cwd=REPO)
    assert proc.returncode == 0, proc.stderr
    assert 'ccrl fit: best' in proc.stderr
    data = json.loads((out / 'fit.json').read_text(encoding='utf-8'))
    assert len(data['confirmed']) == 2 and len(data['confirmed'][0]['outcomes']) == 82
    text = doc.read_text(encoding='utf-8')
    assert text.index('## Which rules reproduce the paper') < text.index('## Regenerating')
    assert text.startswith('# Report') and text.count('## Which rules') == 1
    assert '### What no rule set in the space reproduces' in text
    assert (out / 'options.md').read_text(encoding='utf-8').count('\n| `') == 2
    # Without --resume the measurements are not thrown away; bad input is one line.
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=REPO)
    assert again.returncode == 2 and '--resume' in again.stderr
    assert len(again.stderr.strip().splitlines()) == 1
    bad = subprocess.run(cmd[:5] + ['--dimensions', 'colour'], capture_output=True, text=True,
                         timeout=120, cwd=REPO)
    assert bad.returncode == 2 and 'dimensions' in bad.stderr
    measured = (out / 'measured.jsonl').read_text(encoding='utf-8')
    resumed = subprocess.run(cmd + ['--resume'], capture_output=True, text=True, timeout=300,
                             cwd=REPO)
    assert resumed.returncode == 0, resumed.stderr
    assert 'resumed with' in resumed.stderr
    assert (out / 'measured.jsonl').read_text(encoding='utf-8') == measured  # nothing re-run
    assert doc.read_text(encoding='utf-8').count('## Which rules') == 1


N_OPTIONS = sum(len(v) for v in DIMENSIONS.values())


@pytest.mark.parametrize('options, message', [
    (['--seed', '-1'], r'seed: got -1, allowed an integer in \[0, 9223372036854775807\]'),
    (['--min-gain', 'nan'], r'min-gain: got nan, allowed a number in \[0, inf\)'),
    (['--min-gain', 'inf'], r'min-gain: got inf, allowed a number in \[0, inf\)'),
    (['--passes', '0'], r'passes: got 0, allowed an integer in \[1, 100\]'),
    (['--dimensions', ''], r"dimensions: got '', empty: allowed all or a comma-separated"),
    (['--dimensions', ' , '], r"dimensions: got ' , ', empty"),
    (['--dimensions', 'update,,sp'], r"dimensions: got an empty name in 'update,,sp'"),
    (['--dimensions', 'update,sp,update'], r"dimensions: 'update' given twice"),
    (['--dimensions', 'colour'], r"dimensions: got 'colour' in 'colour', allowed all or"),
    (['--triples-of', '1000000000'],
     rf'triples-of: got 1000000000, allowed an integer in \[0, {N_OPTIONS}\]'),
    (['--dimensions', 'update,sp', '--pairs-of', '3'],
     r'pairs-of: got 3, allowed an integer in \[0, 2\] \(the options of the dimensions'),
    (['--finalists', '-1'], r'finalists: got -1, allowed an integer in \[0, 20\]'),
    (['--doc', '{tmp}'], r'doc: .* is a directory; expected the Markdown file'),
    (['--doc', '{tmp}/no/such.md'], r'doc: .*no/such.md does not exist; expected an existing'),
    (['--doc', '{tmp}/binary.md'], r'doc: .*binary.md cannot be read as UTF-8 text'),
    (['--resume', '--force'], r'resume: --resume continues the fit in --out, --force starts'),
    (['--resume'], r'resume: .*out holds no fit to resume \(no manifest.json or '
                   r'measured.jsonl\); run without --resume'),
    (['--out', '{tmp}/a_file'], r'out: .*a_file exists and is not a directory'),
    (['--out', '{tmp}/a_file/out'], r'out: .*a_file/out cannot be made: .*a_file is not a'),
])
def test_cli_checks_every_option_before_any_work(tmp_path, monkeypatch, capsys, options,
                                                 message):
    """Each refusal is one line, exit 2, with nothing measured or written (issue 21, 20)."""
    import re

    from ccrl_ros.cli import fit as cli
    (tmp_path / 'a_file').write_text('mine')
    (tmp_path / 'binary.md').write_bytes(b'\xff\xfe not text')
    (tmp_path / 'out').mkdir()
    (tmp_path / 'out' / 'notes.txt').write_text('mine')
    before = sorted(str(p) for p in tmp_path.rglob('*'))

    def no_work(self):
        raise AssertionError('the fit started')
    monkeypatch.setattr(Fit, 'run', no_work)
    argv = ['--out', str(tmp_path / 'out')] + [o.format(tmp=tmp_path) for o in options]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and err.startswith('ccrl fit: error: '), err
    assert re.search(message, err), err
    assert sorted(str(p) for p in tmp_path.rglob('*')) == before
    assert (tmp_path / 'a_file').read_text() == 'mine'


def test_store_refuses_resume_where_no_fit_was(tmp_path):
    out = tmp_path / 'fit'
    with pytest.raises(ConfigError, match=r'resume: .*fit holds no fit to resume'):
        Store(str(out)).open(resume=True, force=False, manifest={'code': 'a'})
    assert not out.exists()
    with pytest.raises(ConfigError, match=r'resume: --resume continues .* give one of them'):
        Store(str(out)).open(resume=True, force=True, manifest={'code': 'a'})
    (tmp_path / 'file').write_text('x')
    with pytest.raises(ConfigError, match=r'out: .*file exists and is not a directory'):
        Store(str(tmp_path / 'file')).open(resume=False, force=False, manifest={'code': 'a'})
    # A fit stopped before its first measurement holds its manifest: that resumes.
    assert Store(str(out)).open(resume=False, force=False, manifest={'code': 'a'}) == 0
    assert Store(str(out)).open(resume=True, force=False, manifest={'code': 'a'}) == 0


def test_reproduction_report_keeps_the_fit_section():
    from ccrl_ros.analysis.sweeps.reproduction import FIT_BEGIN, FIT_END, _keep_fit
    old = f'# R\n\nold\n\n{FIT_BEGIN}\n## Which rules\nfit\n{FIT_END}\n\n## Regenerating\nx\n'
    new = '# R\n\nnew\n\n## Regenerating\ny\n'
    kept = _keep_fit(old, new)
    assert 'new' in kept and 'old' not in kept and 'fit\n' in kept
    assert kept.index(FIT_BEGIN) < kept.index('## Regenerating') and kept.endswith('y\n')
    assert _keep_fit(new, new) == new
