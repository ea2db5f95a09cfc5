"""``ccrl sweep CONFIG.yaml``: the verb; the sweep is studies/sweep.py's ``run_sweep``."""
from __future__ import annotations

import argparse
import sys
from typing import Sequence

from ccrl_ros.errors import CcrlError, ConfigError

NAME = 'sweep'
HELP = 'run a parameter sweep from a YAML file'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments of ``ccrl sweep``."""
    from ccrl_ros.engine.batch import ENGINES
    parser.add_argument('config', metavar='CONFIG.yaml', help='the sweep file (see '
                        'config/sweeps/*.yaml)')
    parser.add_argument('--out', metavar='DIR',
                        help='directory for sessions.parquet/.csv, curves.npz, tables, plots '
                        '(required unless --dry-run)')
    parser.add_argument('--engine', choices=ENGINES, default='fast',
                        help='fast (default: a C kernel, the same algorithm, agreeing in '
                        'distribution; needs gcc), numba (compiled, exact against the '
                        'reference) or reference (the readable core loop, slow)')
    parser.add_argument('--chunk', type=int, default=None, metavar='N',
                        help='sessions per batch (default 4096 fast and numba, 32 reference; '
                        'a resumed sweep keeps its own)')
    parser.add_argument('--scheduler', metavar='ADDRESS', default=None,
                        help='run the chunks on a Dask distributed cluster, e.g. '
                        'tcp://HOST:8786 (default: in this process)')
    parser.add_argument('--resume', action='store_true',
                        help='continue the interrupted sweep in --out, skipping its finished '
                        'chunks')
    parser.add_argument('--force', action='store_true',
                        help='overwrite an existing result or interrupted sweep')
    parser.add_argument('--no-report', action='store_true',
                        help='skip tables.md and the plots at the end')
    parser.add_argument('--quiet', action='store_true', help='no progress bar')
    parser.add_argument('--dry-run', action='store_true',
                        help='validate and print the size of the grid, run nothing')


def run_cli(args: argparse.Namespace) -> int:
    """Run ``ccrl sweep``; a configuration error prints one line and returns 2."""
    from ccrl_ros.engine.sweep import PARTS_DIR, check_engine, load_sweep
    from ccrl_ros.studies.sweep import run_sweep
    try:
        plan = load_sweep(args.config)
        check_engine(args.engine)
        if args.dry_run:
            print(f'{args.config}: {len(plan.combinations)} combinations x '
                  f'{plan.replications} replications x {plan.sessions} sessions = '
                  f'{plan.n_sessions} sessions of {plan.episodes} episodes')
            return 0
        if not args.out:
            raise ConfigError('out', 'missing: give --out DIR for the results')
        summary = run_sweep(plan, args.out, engine=args.engine, chunk=args.chunk,
                            progress=not args.quiet, report=not args.no_report,
                            force=args.force, scheduler=args.scheduler, resume=args.resume)
    except CcrlError as err:
        print(f'ccrl sweep: error: {err}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f'ccrl sweep: interrupted; the finished chunks are kept in {args.out}/'
              f'{PARTS_DIR}: continue with --resume', file=sys.stderr)
        return 130
    resumed = (f', {summary.chunks_resumed} of {summary.chunks} chunks resumed'
               if summary.chunks_resumed else '')
    where = f' on {summary.scheduler}' if summary.scheduler else ''
    print(f'{summary.sessions} sessions ({summary.combinations} combinations), '
          f'{summary.agent_steps / 1e6:.1f} M agent steps in {summary.run_seconds:.1f} s '
          f'({summary.steps_per_second / 1e6:.2f} M steps/s, engine {summary.engine}{where}'
          f'{resumed}); report {summary.report_seconds:.1f} s; results in {summary.out_dir}')
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """``ccrl sweep`` from ``argv``, on its own."""
    parser = argparse.ArgumentParser(prog='ccrl sweep',
                                     description='run a parameter sweep from a YAML file')
    add_arguments(parser)
    return run_cli(parser.parse_args(argv))
