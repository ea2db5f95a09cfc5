"""``python -m ccrl_ros.studies.reproduction DIR --run-extras --out docs/reproduction.md``.

Runs the extra sweeps the report needs (:data:`EXTRAS`: world II and the alternative rules
that bear on Figs. 3/4, each derived from DIR's resolved sweep, so their sessions are paired
with DIR's) into ``DIR/extras/NAME``, then writes the report with
:func:`ccrl_ros.analysis.sweeps.reproduction.build_report`, which only reads results. ``ccrl
reproduction`` is the same command.
"""
from __future__ import annotations

import argparse
import os
import sys
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence


from ccrl_ros import yaml_input
from ccrl_ros.analysis.sweeps import measures
from ccrl_ros.analysis.sweeps.reproduction import EXTRAS_DIR, _nearest, _read_json, build_report
from ccrl_ros.analysis.sweeps.stats import ALPHA
from ccrl_ros.engine import sweep
from ccrl_ros.engine.sweep import SWEPT_FIELDS
from ccrl_ros.errors import CcrlError, ConfigError
from ccrl_ros.paper import FIG4_OMEGA, FIG_LAMBDA


@dataclass(frozen=True)
class Extra:
    """A small sweep derived from the main one (module docstring)."""

    name: str
    title: str
    build: Callable[[Mapping[str, Any]], dict]
    """main resolved sweep (run.json 'sweep') -> the extra's sweep mapping."""


def _inherit(main: Mapping[str, Any]) -> dict:
    """The scalars and the rule overrides of the main sweep, without the swept fields."""
    out: dict[str, Any] = {k: main[k] for k in ('replications', 'sessions', 'episodes', 'seed')
                           if k in main}
    for key in ('env', 'learner', 'advisor', 'method'):
        sub = dict(main.get(key) or {})
        for name in SWEPT_FIELDS.get(key, ()):
            sub.pop(name, None)
        out[key] = sub
    return out


def _world_ii(main: Mapping[str, Any]) -> dict:
    out = _inherit(main)
    out.update(description='World II: autonomous baseline and expert CCRL (paper III.F).',
               methods=['autonomous', 'ccrl'], worlds=['II'], views=['full', 'limited'],
               tau=[min(float(t) for t in main['tau'])], lam=list(main['lam']),
               omega=list(main['omega']), beta='paper')
    return out


def _fig_variant(**method: Any) -> Callable[[Mapping[str, Any]], dict]:
    def build(main: Mapping[str, Any]) -> dict:
        out = _inherit(main)
        finite = [o for o in main['omega'] if o != 'inf']
        # Fig. 4's Omega as the main sweep spells it (or its smallest finite Omega).
        fig4 = next((o for o in finite if o == FIG4_OMEGA), min(finite)) if finite else None
        omegas = (['inf'] if 'inf' in main['omega'] else []) + [fig4] if finite else ['inf']
        out['method'] = {**out['method'], **method}
        worlds = [w for w in main['worlds'] if w == 'I'] or list(main['worlds'])[:1]
        out.update(description='Figs. 3/4 with ' + ', '.join(
            f'method.{k} = {v}' for k, v in method.items()),
            methods=['ccrl'], worlds=worlds, views=list(main['views']), tau=list(main['tau']),
            lam=[_nearest([float(v) for v in main['lam']], FIG_LAMBDA)], omega=omegas,
            beta={w: main['beta'][w] for w in worlds})
        return out
    return build


EXTRAS: tuple[Extra, ...] = (
    Extra('world_II', 'World II: autonomous and expert CCRL', _world_ii),
    Extra('convergence_off', 'Figs. 3/4 with MethodConfig.convergence = off',
          _fig_variant(convergence='off')),
    Extra('mislead_all', 'Figs. 3/4 with MethodConfig.mislead_needs_help = false',
          _fig_variant(mislead_needs_help=False)),
)
"""The extra sweeps: world II, and the documented alternative rules that bear on Figs. 3/4
(named as in :data:`ccrl_ros.analysis.sweeps.reproduction.EXTRA_NAMES`, which the report reads)."""


def run_extras(main_dir: str, engine: str | None = None, force: bool = False,
               progress: bool = False, names: Sequence[str] | None = None) -> list[str]:
    """Run the missing extra sweeps (all with ``force``) into DIR/extras/NAME; their dirs."""
    info = _read_json(os.path.join(main_dir, 'run.json'))
    if not info:
        raise ConfigError('results', f'no run.json in {main_dir}; run `ccrl sweep` first')
    engine = engine or info.get('engine', 'numba')
    done = []
    for extra in EXTRAS:
        if names is not None and extra.name not in names:
            continue
        out = os.path.join(main_dir, EXTRAS_DIR, extra.name)
        if not force and os.path.exists(os.path.join(out, 'sessions.parquet')):
            done.append(out)
            continue
        os.makedirs(out, exist_ok=True)
        path = os.path.join(out, 'sweep.yaml')
        with open(path, 'w', encoding='utf-8') as fh:
            fh.write(f'# {extra.title}: derived from {os.path.abspath(main_dir)}/run.json by '
                     'ccrl_ros.studies.reproduction\n')
            yaml_input.dump(extra.build(info['sweep']), fh, sort_keys=False)
        sweep.run_sweep(sweep.load_sweep(path), out, engine=engine, progress=progress,
                        force=True)
        done.append(out)
    return done


# --- loading ---------------------------------------------------------------------------------


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments of the reproduction report."""
    parser.add_argument('dir', metavar='DIR', help='the output directory of `ccrl sweep '
                        'config/sweeps/reproduction.yaml`')
    parser.add_argument('--out', metavar='FILE', default=None,
                        help='the report (default DIR/reproduction.md)')
    parser.add_argument('--figures', metavar='DIR', default=None,
                        help='where the PNGs go (default: figures/ beside --out)')
    parser.add_argument('--run-extras', action='store_true',
                        help='run the missing extra sweeps into DIR/extras first')
    parser.add_argument('--force-extras', action='store_true',
                        help='with --run-extras: run every extra sweep again')
    parser.add_argument('--engine', default=None, help='engine of the extra sweeps (default: '
                        "the main sweep's)")
    parser.add_argument('--w1', type=float, default=0.5, help='weight of SP in the Score')
    parser.add_argument('--alpha', type=float, default=ALPHA, help='significance level')
    parser.add_argument('--quiet', action='store_true', help='no progress bars')


def _command(args: argparse.Namespace) -> str:
    parts = ['python -m ccrl_ros.studies.reproduction', args.dir]
    if args.run_extras:
        parts.append('--run-extras')
    if args.force_extras:
        parts.append('--force-extras')
    if args.engine:
        parts += ['--engine', args.engine]
    if args.out:
        parts += ['--out', args.out]
    if args.figures:
        parts += ['--figures', args.figures]
    if args.w1 != 0.5:
        parts += ['--w1', f'{args.w1:g}']
    if args.alpha != ALPHA:
        parts += ['--alpha', f'{args.alpha:g}']
    return ' '.join(parts)


def run_cli(args: argparse.Namespace) -> int:
    """Write the report; an error prints one line and returns 2."""
    out = args.out or os.path.join(args.dir, 'reproduction.md')
    figures = args.figures or os.path.join(os.path.dirname(os.path.abspath(out)), 'figures')
    try:
        if not 0.0 < args.alpha < 1.0:
            raise ConfigError('alpha', f'got {args.alpha!r}, allowed a number in (0, 1)')
        measures.check_weight(args.w1)
        if args.run_extras:
            run_extras(args.dir, args.engine, args.force_extras, progress=not args.quiet)
        path = build_report(args.dir, out, figures, args.w1, args.alpha, _command(args))
    except CcrlError as err:
        print(f'reproduction: error: {err}', file=sys.stderr)
        return 2
    print(path)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='python -m ccrl_ros.studies.reproduction',
                                     description='docs/reproduction.md from a sweep of '
                                     'config/sweeps/reproduction.yaml')
    add_arguments(parser)
    return run_cli(parser.parse_args(argv))


if __name__ == '__main__':
    sys.exit(main())
