"""``python -m ccrl_ros.cli.beyond --results DIR [--run ...] [--out docs/beyond.md]``: the
command line of docs/beyond.md; the sweeps and the doc are studies/beyond.py's."""
from __future__ import annotations

import argparse
import os
import sys
from typing import Sequence

from ccrl_ros.errors import CcrlError, ConfigError


def main(argv: Sequence[str] | None = None) -> int:
    """Run the beyond sweeps DIR lacks (``--run``), then write docs/beyond.md from DIR."""
    from ccrl_ros.analysis.sweeps import beyond as analysis
    from ccrl_ros.analysis.sweeps.beyond import Results, splice
    from ccrl_ros.studies import beyond
    from ccrl_ros.studies.beyond import SECTIONS, build, command_line, run_sweeps
    parser = argparse.ArgumentParser(description=(beyond.__doc__ or '').splitlines()[0])
    parser.add_argument('--results', required=True, metavar='DIR',
                        help="the beyond sweeps' results, one directory per sweep: DIR/"
                        + ', DIR/'.join(analysis.SWEEPS))
    parser.add_argument('--run', action='store_true',
                        help='first run the sweeps DIR lacks (resuming an interrupted one)')
    parser.add_argument('--force', action='store_true',
                        help='with --run: run every sweep again')
    parser.add_argument('--out', default='',
                        help='the doc to update (hand-written text before the generated part '
                        'is kept; with --*-only only those sections are replaced)')
    parser.add_argument('--sessions', type=int, default=None,
                        help="with --run: sessions per cell (default: the sweep files', 300)")
    parser.add_argument('--episodes', type=int, default=None,
                        help="with --run: episodes per session (default: the files', 200)")
    parser.add_argument('--seed', type=int, default=None,
                        help="with --run: the base seed (default: the files', 2012)")
    parser.add_argument('--quiet', action='store_true', help='no progress bars')
    parser.add_argument('--teams-only', action='store_true',
                        help='only the several-advisors table')
    parser.add_argument('--trust-only', action='store_true',
                        help='only the trust-parameter sweep')
    parser.add_argument('--importance-only', action='store_true',
                        help="only the baselines' importance-threshold sweep")
    parser.add_argument('--budget-only', action='store_true',
                        help="only the baselines' budget sweep")
    args = parser.parse_args(argv)
    sizes = {k: getattr(args, k) for k in ('sessions', 'episodes', 'seed')
             if getattr(args, k) is not None}
    flags = (args.teams_only, args.trust_only, args.importance_only, args.budget_only)
    names = [n for k, on in zip(SECTIONS, flags) if on for n in SECTIONS[k]] or \
        list(analysis.SWEEPS)
    try:
        if sizes and not args.run:
            raise ConfigError('run', '--sessions, --episodes and --seed size the sweeps that '
                              '--run runs; without --run the results are read as they are')
        if args.run:
            run_sweeps(args.results, names, sizes, force=args.force, progress=not args.quiet)
        first = Results(os.path.join(args.results, names[0]))
        shown = {'sessions': first.sessions, 'episodes': first.episodes, 'seed': first.seed}
        text = build(args.results, command_line(args.results, shown), *flags)
    except CcrlError as err:
        print(f'beyond: error: {err}', file=sys.stderr)
        return 2
    if args.out:
        try:
            with open(args.out, encoding='utf-8') as fh:
                old = fh.read()
        except FileNotFoundError:
            old = ''
        with open(args.out, 'w', encoding='utf-8') as fh:
            fh.write(splice(old, text))
    print(text)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
