"""docs/beyond.md: the beyond sweeps (config/sweeps/beyond_*.yaml), then their tables.

    python -m ccrl_ros.cli.beyond --results DIR [--run [--sessions N] [--episodes E]
        [--seed S] [--force]] [--out docs/beyond.md]
        [--teams-only | --trust-only | --importance-only | --budget-only]

Each experiment of docs/beyond.md is a sweep file that ``ccrl sweep FILE --out DIR/NAME`` runs
(resumable); ``--run`` runs the ones DIR lacks (or continues an interrupted one) with the
sizes given, the files' own by default. The tables are then read from DIR alone by
:mod:`ccrl_ros.analysis.sweeps.beyond`. ``--out`` keeps the hand-written text above the generated
part, and a ``--*-only`` build replaces just its own section in place (``splice``).
"""
from __future__ import annotations

import os
import sys
import time
from typing import Any, Sequence

from ccrl_ros.analysis.sweeps import beyond as analysis
from ccrl_ros.analysis.sweeps.beyond import Results, splice
from ccrl_ros.engine.sweep import parse_sweep, read_sweep_file
from ccrl_ros.engine.sweep import run as sweep_run
from ccrl_ros.engine.sweep.store import MANIFEST, PARTS_DIR, read_results
from ccrl_ros.errors import ConfigError
from ccrl_ros.resources import config_path

SECTIONS: dict[str, tuple[str, ...]] = {
    'teams': ('teams',),
    'trust': ('trust', 'trust_grid'),
    'importance': ('importance',),
    'budget': ('budget',),
}
"""The --*-only sections and the sweeps each reads (a full build reads every sweep)."""


def sweep_file(name: str) -> str:
    """config/sweeps/beyond_NAME.yaml."""
    return config_path('sweeps', f'beyond_{name}.yaml')


def plan_of(name: str, sizes: dict[str, int]) -> Any:
    """The plan of one beyond sweep, with ``sizes`` (sessions, episodes, seed) over the file's."""
    path = sweep_file(name)
    data = dict(read_sweep_file(path))
    data.update(sizes)
    return parse_sweep(data, source=path)


def run_sweeps(results: str, names: Sequence[str], sizes: dict[str, int], force: bool = False,
               progress: bool = True) -> None:
    """Run the beyond sweeps ``names`` into RESULTS/NAME unless finished there with the same
    plan; an interrupted one is resumed. ConfigError when a finished one is another sweep."""
    for name in names:
        plan = plan_of(name, sizes)
        out = os.path.join(results, name)
        done = os.path.exists(os.path.join(out, 'sessions.parquet'))
        if done and not force:
            _, run = read_results(out, columns=['seed'])
            if run.get('sweep') != plan.mapping:
                raise ConfigError('results', f'{out} holds another sweep than {plan.source} '
                                  'with these sizes: give another --results or --force')
            continue
        resume = not force and os.path.isfile(os.path.join(out, PARTS_DIR, MANIFEST))
        if progress:
            print(f'beyond: {name}: {plan.n_sessions} sessions -> {out}', file=sys.stderr)
        sweep_run.run_sweep(plan, out, progress=progress, force=force, resume=resume)


def build(results: str, command: str, teams_only: bool = False, trust_only: bool = False,
          importance_only: bool = False, budget_only: bool = False) -> str:
    """The whole generated doc, or (``*_only``) just those sections, for :func:`splice`."""
    t0 = time.time()
    only = [k for k, on in (('teams', teams_only), ('trust', trust_only),
                            ('importance', importance_only), ('budget', budget_only)) if on]
    needed = [n for k in only for n in SECTIONS[k]] if only else list(analysis.SWEEPS)
    res = {name: Results(os.path.join(results, name)) for name in needed}
    sizes = {(r.sessions, r.episodes, r.seed) for r in res.values()}
    if len(sizes) > 1:
        raise ConfigError('results', f'the sweeps in {results} have different sizes '
                          '(sessions, episodes, seed): ' + ', '.join(
                              f'{n} {(r.sessions, r.episodes, r.seed)}' for n, r in res.items()))

    def alone(flag: str) -> str:
        return command.replace(' --out ', f' {flag} --out ', 1)
    lines: list[str] = []
    if not only:
        lines += analysis.header_lines(res['variants'], command)
        lines += analysis.variant_lines(res['variants'])
        lines += analysis.model_lines(res['models'])
    if not only or teams_only:
        lines += analysis.team_lines(res['teams'])
    if not only or trust_only:
        lines += analysis.trust_lines(res['trust'], res['trust_grid'], alone('--trust-only'))
    if not only or importance_only:
        lines += analysis.importance_lines(res['importance'])
    if not only or budget_only:
        lines += analysis.budget_lines(res['budget'], alone('--budget-only'))
    if not only:
        seconds = sum(r.seconds for r in res.values())
        lines += [f'{analysis.BOTTOM_MARK} {time.time() - t0:.0f} s from sweeps of '
                  f'{seconds:.0f} s, by `{command}`; `--teams-only`, `--trust-only`, '
                  '`--importance-only` or `--budget-only` regenerate just that section in '
                  'place)', '']
    return '\n'.join(lines)


def command_line(results: str, sizes: dict[str, int]) -> str:
    """The command named in the doc: the one that runs the sweeps at the sizes of the results
    read (sessions, episodes, seed) and builds the doc from them."""
    text = f'python -m ccrl_ros.cli.beyond --run --results {results} --out docs/beyond.md'
    return text + ''.join(f' --{k} {v}' for k, v in sizes.items())


__all__ = ['build', 'run_sweeps', 'plan_of', 'sweep_file', 'splice', 'SECTIONS']


if __name__ == '__main__':   # the command line moved to ccrl_ros/cli/ (issue 25)
    raise SystemExit('python -m ccrl_ros.studies.beyond is now '
                     'python -m ccrl_ros.cli.beyond')
