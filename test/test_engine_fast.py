"""The fast engine (ccrl_ros.engine.fast) agrees in distribution with the exact one.

Each cell (a method x world x view x advisor model, or a rule option of docs/choices.md that
changes the kernel) runs the same sessions -- the same seeds, so common random numbers -- in
both engines, and compares per session SP, HS, AR, the greedy path's length and the learning
curve (mean steps in each of CURVE_BLOCKS blocks of episodes). Each measure's paired
differences get a two-sided z test; the p values of the whole family are Bonferroni-corrected
(ALPHA over the number of tests). The sample size comes from :func:`sessions_needed`: 90 %
power to detect an SP difference of 2 points (the paired differences' variance of an
alternative whose discordant sessions are DISCORDANCE x 2 points), and every cell also shows
that its HS test detects a 5 % difference with 90 % power (:func:`detectable`). The same
tests must catch planted one-line bugs of the fast kernel (gamma 0.9 -> 0.89, and eq. 7's
episode count off by one): ``test_planted_bugs_are_caught``.
"""
from __future__ import annotations

import math
import os
import subprocess
import sys
from statistics import NormalDist
from typing import Any

import numpy as np
import pytest

from ccrl_ros.config import ADVISOR_MODELS, METHODS, VIEWS
from ccrl_ros.records import methods as core_methods
from ccrl_ros.core import rng
from ccrl_ros.engine import fast
from ccrl_ros.engine.batch import BatchResult, WorldCache, empty_result, run_batch
from ccrl_ros.engine.sweep import batch_measures
from test_engine_exact import RULE_SETTINGS, make_config

CACHE = WorldCache()
EPISODES = 40
CURVE_BLOCKS = 5
ALPHA = 0.05
POWER = 0.90
SP_DELTA = 0.02
HS_RELATIVE = 0.05
DISCORDANCE = 2.0
"""The design alternative: sessions whose SP differs between the engines make up twice the
net difference (three in one direction for one in the other)."""
MEASURES = ('sp', 'hs', 'ar', 'greedy_length') + tuple(f'curve_{b}' for b in range(CURVE_BLOCKS))

ALL_METHODS = tuple(m.name for m in core_methods.ALL)
# The quick cells: the paper's methods, both worlds and views, the softmax advisor.
QUICK_CELLS = [(f'{m}/{w}/{v}/softmax', {'world': w, 'method': m, 'view': v})
               for m in METHODS for w in ('I', 'II') for v in VIEWS]
# Every method x world x view x advisor model (autonomous asks no advisor: softmax only), and
# every rule option with CCRL and combined (world I, full view).
FULL_CELLS = [(f'{m}/{w}/{v}/{model}',
               {'world': w, 'method': m, 'view': v, 'advisor': {'model': model}})
              for m in ALL_METHODS for w in ('I', 'II') for v in VIEWS
              for model in (ADVISOR_MODELS if m != 'autonomous' else ('softmax',))]
FULL_CELLS += [(f'{m}/rule {name}', {'method': m, 'view': 'full'})  # cells_with_rules adds
               for name in sorted(RULE_SETTINGS) for m in ('ccrl', 'combined')]  # the rule


def z_quantile(p: float) -> float:
    return NormalDist().inv_cdf(p)


def sessions_needed(n_tests: int, delta: float = SP_DELTA, discordance: float = DISCORDANCE,
                    alpha: float = ALPHA, power: float = POWER) -> int:
    """Sessions per cell for a paired two-sided z test of SP at level alpha / n_tests to
    detect a difference ``delta`` with ``power``, the paired differences' variance being that
    of ``discordance * delta`` discordant sessions: n = (z_a + z_b)^2 var / delta^2."""
    z = z_quantile(1 - alpha / (2 * n_tests)) + z_quantile(power)
    var = discordance * delta - delta ** 2
    return math.ceil(z * z * var / delta ** 2)


def detectable(sd: float, n: int, n_tests: int, alpha: float = ALPHA,
               power: float = POWER) -> float:
    """The difference a paired z test on n sessions with differences of SD ``sd`` detects with
    ``power`` at level alpha / n_tests."""
    return (z_quantile(1 - alpha / (2 * n_tests)) + z_quantile(power)) * sd / math.sqrt(n)


def measures(res: BatchResult) -> dict[str, np.ndarray]:
    """Per session: SP, HS, AR, greedy length and the learning curve's blocks."""
    ms = batch_measures(res)
    out = {name: ms[name].astype(np.float64) for name in ('sp', 'hs', 'ar', 'greedy_length')}
    for b, block in enumerate(np.array_split(np.arange(res.steps.shape[1]), CURVE_BLOCKS)):
        out[f'curve_{b}'] = res.steps[:, block].mean(axis=1)
    return out


def paired_p(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """(two-sided p of a paired z test of equal means, SD of the differences)."""
    d = x - y
    sd = float(d.std(ddof=1)) if d.size > 1 else 0.0
    if sd == 0.0:
        return (1.0 if d.mean() == 0.0 else 0.0), 0.0
    z = abs(float(d.mean())) / (sd / math.sqrt(d.size))
    return 2.0 * (1.0 - NormalDist().cdf(z)), sd


def build(cells: list[tuple[str, dict[str, Any]]], n: int, base_seed: int) -> list:
    configs = []
    for _name, overrides in cells:
        o = dict(overrides)
        method = o.pop('method')
        view = o.pop('view')
        # A rule setting's own method fields arrive under 'method_fields'.
        rule_method = o.pop('method_fields', {})
        o = {key: (dict(value) if isinstance(value, dict) else value) for key, value in o.items()}
        learner = dict(o.get('learner', {}))
        learner.setdefault('beta', 1.3 if o.get('world', 'I') == 'I' else 0.7)
        o['learner'] = learner
        if rule_method:
            o['method'] = rule_method
        configs += [make_config(EPISODES, o, method, view, rng.session_seed(base_seed, 0, i))
                    for i in range(n)]
    return configs


def run_fast(configs: list, bug: str | None = None) -> BatchResult:
    out = empty_result(configs, EPISODES, CACHE.world(configs[0].world).n_states, False)
    if len({c.world for c in configs}) > 1:  # one world per Q array: run per world
        raise AssertionError('run_fast: one world per call')
    fast.run_into(out, CACHE, bug=bug)
    return out


def compare(cells: list[tuple[str, dict[str, Any]]], n: int, base_seed: int,
            bug: str | None = None) -> list[tuple[str, str, float, float, float]]:
    """Run every cell's n sessions in both engines; per cell and measure (cell, measure, p,
    SD of the differences, the exact engine's mean)."""
    configs = build(cells, n, base_seed)
    exact = _by_world(configs, lambda cfgs: run_batch(cfgs, engine='numba', cache=CACHE))
    quick = _by_world(configs, lambda cfgs: run_fast(cfgs, bug))
    results = []
    for c, (name, _overrides) in enumerate(cells):
        rows = slice(c * n, (c + 1) * n)
        me = {k: v[rows] for k, v in exact.items()}
        mf = {k: v[rows] for k, v in quick.items()}
        for key in MEASURES:
            p, sd = paired_p(mf[key], me[key])
            results.append((name, key, p, sd, float(me[key].mean())))
    return results


def _by_world(configs: list, run: Any) -> dict[str, np.ndarray]:
    """The measures of every session, each world's sessions run in one batch."""
    out: dict[str, np.ndarray] = {}
    order = np.arange(len(configs))
    parts = []
    for world in sorted({c.world for c in configs}):
        idx = order[[c.world == world for c in configs]]
        parts.append((idx, measures(run([configs[i] for i in idx]))))
    for key in MEASURES:
        column = np.zeros(len(configs))
        for idx, ms in parts:
            column[idx] = ms[key]
        out[key] = column
    return out


def cells_with_rules(cells: list[tuple[str, dict[str, Any]]]) -> list:
    """The cells with a rule setting's 'method' mapping moved to 'method_fields'."""
    out = []
    for name, overrides in cells:
        o = dict(overrides)
        if '/rule ' in name:
            rule = RULE_SETTINGS[name.split('/rule ')[1]][1]
            o = {'method': overrides['method'], 'view': 'full'}
            for key, value in rule.items():
                if key == 'method':
                    o['method_fields'] = value
                else:
                    o[key] = value
        out.append((name, o))
    return out


def check_agreement(cells: list[tuple[str, dict[str, Any]]], base_seed: int) -> None:
    """No measure of any cell differs at the corrected level, and every HS test of a cell
    with advice detects a 5 % difference of its HS."""
    cells = cells_with_rules(cells)
    n_tests = len(cells) * len(MEASURES)
    n = sessions_needed(n_tests)
    results = compare(cells, n, base_seed)
    assert len(results) == n_tests
    level = ALPHA / n_tests
    failed = [(name, key, p) for name, key, p, _sd, _mean in results if p < level]
    assert not failed, f'fast and exact engines differ (p < {level:.2g}): {failed[:5]}'
    for name, key, _p, sd, mean in results:
        if key == 'hs' and mean > 0:
            assert detectable(sd, n, n_tests) <= HS_RELATIVE * mean, (name, sd, mean)


def test_sample_size_formula() -> None:
    """The power computation: 90 % power for 2 points at one test needs (1.96 + 1.28)^2 x
    0.0396 / 0.0004 sessions; more tests, more sessions."""
    assert sessions_needed(1) == math.ceil((z_quantile(0.975) + z_quantile(0.9)) ** 2
                                           * 0.0396 / 0.0004)
    assert sessions_needed(100) > sessions_needed(10) > sessions_needed(1)
    assert detectable(1.0, 100, 1) == pytest.approx((1.959964 + 1.281552) / 10, rel=1e-5)


def test_fast_engine_is_deterministic() -> None:
    configs = build(cells_with_rules(QUICK_CELLS[:4]), 20, 7)
    first = [run_fast([c for c in configs if c.world == 'I'])]
    again = run_fast([c for c in configs if c.world == 'I'])
    for name in ('steps', 'reached', 'mode', 'helped', 'requests', 'ml', 'greedy_length'):
        assert np.array_equal(getattr(first[0], name), getattr(again, name)), name


def test_common_path_agrees_with_exact() -> None:
    """The paper's methods, both worlds and views, the softmax advisor."""
    check_agreement(QUICK_CELLS, 2012)


@pytest.mark.slow
@pytest.mark.skipif(os.environ.get('CCRL_FAST_FULL_MATRIX') != '1',
                    reason='the full matrix at its powered size (168 cells x 2,923 sessions '
                    'per engine, ~25 min on two loaded cores) runs with CCRL_FAST_FULL_MATRIX=1')
def test_every_method_model_and_rule_agrees_with_exact() -> None:
    """Every method x world x view x advisor model, and every rule option (CCRL, combined)."""
    check_agreement(FULL_CELLS, 2013)


def test_every_cell_runs_in_the_fast_engine() -> None:
    """Every cell of the full matrix runs in the fast engine, 12 sessions each, and no measure
    differs from the exact engine's at the corrected level (a smoke test, not powered)."""
    cells = cells_with_rules(FULL_CELLS)
    results = compare(cells, 12, 5)
    level = ALPHA / len(results)
    assert len(results) == len(FULL_CELLS) * len(MEASURES)
    assert not [(r[0], r[1]) for r in results if r[2] < level]


@pytest.mark.parametrize('bug', sorted(fast.BUGS))
def test_planted_bugs_are_caught(bug: str) -> None:
    """The same tests, on the fast kernel with a planted one-line bug, reject equality."""
    cells = cells_with_rules([c for c in QUICK_CELLS if '/I/full/' in c[0]])
    n_tests = len(QUICK_CELLS) * len(MEASURES)  # the quick test's family and level
    n = sessions_needed(n_tests)
    results = compare(cells, n, 2012, bug=bug)
    level = ALPHA / n_tests
    caught = [(name, key, p) for name, key, p, _sd, _mean in results if p < level]
    assert caught, (f'planted bug {bug!r} not caught: smallest p '
                    f'{min(r[2] for r in results):.3g} (level {level:.2g})')


def _jitted(path: str) -> dict[str, tuple[bool, bool, set[str]]]:
    """Per numba function of ``path``: (inlined into its callers, fast-math, names it calls)."""
    import ast
    tree = ast.parse(open(path, encoding='utf-8').read())
    out = {}
    for node in tree.body:
        if not isinstance(node, ast.FunctionDef):
            continue
        for dec in node.decorator_list:
            if isinstance(dec, ast.Call) and getattr(dec.func, 'id', '') == 'njit':
                kw = {k.arg: k.value for k in dec.keywords}
                inline = kw.get('inline')
                inlined = isinstance(inline, ast.Constant) and inline.value == 'always'
                calls = {n.func.attr if isinstance(n.func, ast.Attribute) else n.func.id
                         for n in ast.walk(node) if isinstance(n, ast.Call)
                         and isinstance(n.func, (ast.Attribute, ast.Name))}
                out[node.name] = (inlined, 'fastmath' in kw, calls)
    return out


def test_fast_kernels_share_no_fast_math_helper() -> None:
    # numba compiles a separately compiled callee with the flags of the first caller that
    # needs it (numba/numba#7168): a fast-math kernel of fast.py that reaches a helper of
    # kernels.py compiled on its own would make the exact engine's results depend on which
    # engine ran first in the process (it did: Q tables off in their last bits).
    from ccrl_ros.engine import kernels
    exact, mine = _jitted(kernels.__file__), _jitted(fast.__file__)
    both = {**exact, **mine}
    offenders = []
    for name, (_inlined, fastmath, _calls) in mine.items():
        if not fastmath:
            continue
        seen, todo = set(), [name]
        while todo:
            f = todo.pop()
            for callee in both.get(f, (False, False, set()))[2]:
                if callee in seen or callee not in both:
                    continue
                seen.add(callee)
                if callee in exact and not exact[callee][0]:
                    offenders.append(f'{name} -> {callee}')
                elif both[callee][0]:
                    todo.append(callee)
    assert not offenders, offenders
    assert any(fm for _i, fm, _c in mine.values())    # the check has fast-math code to check


def test_c_kernel_sessions_equal_the_exact_engines() -> None:
    """The C kernel is the exact engine's algorithm: with the same draws, nearly every session
    of the quick cells is the exact one, steps, modes, counts and Q table (a weight's rounding
    may move a draw across a boundary in a few)."""
    configs = build(cells_with_rules(QUICK_CELLS), 8, 31)
    same = total = 0
    for world in ('I', 'II'):
        group = [c for c in configs if c.world == world]
        n_states = CACHE.world(world).n_states
        mine = empty_result(group, EPISODES, n_states, True)
        fast.run_into(mine, CACHE)
        exact = run_batch(group, engine='numba', cache=CACHE, keep_q=True)
        assert exact.q is not None and mine.q is not None
        for i in range(len(group)):
            total += 1
            same += all(np.array_equal(getattr(mine, f)[i], getattr(exact, f)[i])
                        for f in ('steps', 'reached', 'mode', 'helped', 'requests',
                                  'unavailable', 'ml', 'rejected_at', 'converged_at',
                                  'greedy_length', 'helped_by', 'advisor_ml', 'q'))
    assert total == 16 * 8
    assert same >= 0.95 * total, f'{same} of {total} sessions identical'


def test_c_kernel_without_avx2_agrees(monkeypatch: pytest.MonkeyPatch,
                                      tmp_path: Any) -> None:
    """lean.c's portable path (compiled for plain x86-64 or any CPU without AVX2) gives the
    same sessions as the exact engine too."""
    from ccrl_ros.engine import native
    import platform
    if platform.machine() not in ('x86_64', 'AMD64'):
        pytest.skip('-march=x86-64 is an x86 flag')
    monkeypatch.setenv('CCRL_CACHE_DIR', str(tmp_path))
    monkeypatch.setattr(native, 'FLAGS', tuple('-march=x86-64' if f == '-march=native' else f
                                              for f in native.FLAGS))
    configs = build(cells_with_rules([c for c in QUICK_CELLS if '/I/' in c[0]]), 6, 41)
    mine = run_fast(configs)
    exact = run_batch(configs, engine='numba', cache=CACHE)
    same = int(np.all(mine.steps == exact.steps, axis=1).sum())
    assert same >= 0.9 * len(configs), f'{same} of {len(configs)}'
    assert len(list(tmp_path.glob('lean-*.so'))) == 1


def test_fast_engine_without_a_compiler_says_so(monkeypatch: pytest.MonkeyPatch,
                                                tmp_path: Any) -> None:
    """No C compiler (a bad $CC, or no gcc on PATH): one ConfigError line naming the engine
    field, what --engine fast needs, and that --engine numba is the exact engine."""
    from ccrl_ros.engine import native
    from ccrl_ros.engine.sweep.plan import check_engine
    from ccrl_ros.errors import ConfigError
    monkeypatch.setenv('CCRL_CACHE_DIR', str(tmp_path))
    configs = build(QUICK_CELLS[:1], 2, 3)
    path = os.environ['PATH']
    for env in ({'CC': '/no/such/cc'}, {'CC': '', 'PATH': str(tmp_path)}):
        for key, value in env.items():
            monkeypatch.setenv(key, value)
        with pytest.raises(ConfigError) as err:
            run_fast(configs)
        text = str(err.value)
        assert '\n' not in text and text.startswith('engine: --engine fast needs a C compiler')
        assert '--engine numba is the exact engine' in text
        with pytest.raises(ConfigError, match='--engine fast needs a C compiler'):
            check_engine('fast')  # ccrl sweep's check, before any work
    assert list(tmp_path.iterdir()) == []  # nothing half-written
    monkeypatch.setenv('PATH', path)
    monkeypatch.setenv('CC', 'false')  # a compiler that fails
    with pytest.raises(ConfigError, match=r'^engine: --engine fast: false could not compile '
                       r'lean\.c .*; --engine numba is the exact engine$'):
        run_fast(configs)
    assert list(tmp_path.iterdir()) == []  # its temporary files removed
    monkeypatch.setenv('CC', '')
    (tmp_path / 'file').write_text('')
    monkeypatch.setenv('CCRL_CACHE_DIR', str(tmp_path / 'file' / 'cache'))  # cannot be made
    with pytest.raises(ConfigError, match=r'^engine: --engine fast cannot keep its compiled '
                       r'kernel in .*file/cache .*CCRL_CACHE_DIR'):
        run_fast(configs)
    monkeypatch.undo()
    assert native.compiler()  # the machine's own compiler again


def test_c_kernel_compiles_once_atomically(tmp_path: Any) -> None:
    """Two processes that compile the kernel into an empty cache at once both load it, and
    leave one library (named by the source, compiler and CPU key) and no temporary file."""
    import subprocess
    import sys
    code = ('from ccrl_ros.engine import fast, native; '
            'print(native.library(fast.BUGS)._name)')
    env = {**os.environ, 'CCRL_CACHE_DIR': str(tmp_path)}
    procs = [subprocess.Popen([sys.executable, '-c', code], env=env, stdout=subprocess.PIPE,
                              text=True) for _ in range(2)]
    names = [p.communicate(timeout=300)[0].strip() for p in procs]
    assert [p.returncode for p in procs] == [0, 0]
    files = sorted(f.name for f in tmp_path.iterdir())
    assert len(files) == 1 and files[0].startswith('lean-') and files[0].endswith('.so'), files
    assert names == [str(tmp_path / files[0])] * 2


def test_ccrl_run_without_a_compiler_prints_only_the_error(tmp_path: Any) -> None:
    """``ccrl run --engine fast`` with a compiler that fails: exit 2 and one line, no table
    header before it."""
    env = dict(os.environ, CC='false', CCRL_CACHE_DIR=str(tmp_path))
    done = subprocess.run([sys.executable, '-m', 'ccrl_ros.cli', 'run', '--engine', 'fast',
                           '--seeds', '1'], env=env, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 2, done.stderr
    assert done.stdout == ''
    assert done.stderr.strip().splitlines() == [
        'ccrl run: error: engine: --engine fast: false could not compile lean.c (no message); '
        '--engine numba is the exact engine']
