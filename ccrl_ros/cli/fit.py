"""``ccrl fit --out DIR [--resume] [--doc docs/reproduction.md]``: fit the open rules.

Runs :class:`ccrl_ros.fit.search.Fit` on every claim of the paper, writing DIR/measured.jsonl
(every measurement, as it is made), DIR/fit.json (every outcome), DIR/fit.md (the section
"Which rules reproduce the paper"), DIR/options.md (the effect of each option) and
DIR/best.yaml (the best rule set as config overrides); ``--doc`` splices the section into a
Markdown file. Heavy: run it at low priority on a shared machine
(``nice -n 10 ccrl fit ...``). Every option is checked before any work
(:func:`ccrl_ros.fit.options.check_options`): a refusal is one line naming the option and
what is allowed.
"""
from __future__ import annotations

import argparse
import os
import sys
from typing import Sequence


NAME = 'fit'
HELP = 'fit the rules the paper leaves open to its published numbers'

SIZE_HELP = 'REPLICATIONSxSESSIONS per cell'


def _size(text: str) -> tuple[int, int]:
    try:
        r, s = (int(v) for v in text.lower().split('x'))
    except ValueError:
        raise argparse.ArgumentTypeError(f'got {text!r}, expected {SIZE_HELP}, e.g. 5x100')
    if not (1 <= r <= 1000 and 1 <= s <= 100000):
        raise argparse.ArgumentTypeError(f'got {text!r}, allowed 1-1000 x 1-100000')
    return r, s


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from ccrl_ros.engine.batch import ENGINES
    from ccrl_ros.fit.space import DIMENSIONS
    parser.add_argument('--out', required=True, metavar='DIR',
                        help='where the measurements and results go')
    parser.add_argument('--resume', action='store_true',
                        help='continue the fit in DIR from its measurements')
    parser.add_argument('--force', action='store_true',
                        help='discard the measurements in DIR and start again')
    parser.add_argument('--doc', metavar='FILE', default=None,
                        help='splice the section "Which rules reproduce the paper" into FILE '
                             '(e.g. docs/reproduction.md)')
    parser.add_argument('--screen', type=_size, default=(1, 100), metavar='RxS',
                        help='screening size (default 1x100)')
    parser.add_argument('--confirm', type=_size, default=(5, 100), metavar='RxS',
                        help="confirmation size (default 5x100, the paper's)")
    parser.add_argument('--grid', type=_size, default=(1, 50), metavar='RxS',
                        help='size of each Score-grid combination (default 1x50)')
    parser.add_argument('--seed', type=int, default=2012, help='base seed (default 2012)')
    parser.add_argument('--pairs-of', type=int, default=8, metavar='N',
                        help='pairs of the N best single options (default 8)')
    parser.add_argument('--triples-of', type=int, default=5, metavar='N',
                        help='triples of the N best single options (default 5)')
    parser.add_argument('--finalists', type=int, default=3, metavar='N',
                        help='rule sets confirmed besides the default (default 3)')
    parser.add_argument('--passes', type=int, default=2, metavar='N',
                        help='coordinate-descent passes at most (default 2)')
    parser.add_argument('--min-gain', type=float, default=2.0, metavar='X',
                        help='descent: the total a change must gain (default 2)')
    parser.add_argument('--dimensions', default='all', metavar='LIST',
                        help='comma-separated dimensions to search (default all: '
                             + ', '.join(DIMENSIONS) + ')')
    parser.add_argument('--engine', default='fast', choices=ENGINES,
                        help='the engine of the sessions (default fast; numba is the exact '
                        'one)')


def _command(args: argparse.Namespace) -> str:
    """The command as the doc shows it (DIR for the output directory)."""
    parts = ['nice -n 10 ccrl fit --out DIR']
    defaults = {'screen': (1, 100), 'confirm': (5, 100), 'grid': (1, 50), 'seed': 2012,
                'pairs_of': 8, 'triples_of': 5, 'finalists': 3, 'passes': 2, 'min_gain': 2.0,
                'dimensions': 'all', 'engine': 'fast'}
    for name, default in defaults.items():
        value = getattr(args, name)
        if value != default:
            shown = f'{value[0]}x{value[1]}' if isinstance(value, tuple) else value
            parts.append(f'--{name.replace("_", "-")} {shown}')
    if args.doc:
        parts.append(f'--doc {args.doc}')
    return ' '.join(parts)


def run_cli(args: argparse.Namespace) -> int:
    import platform
    from ccrl_ros.fit.claims import paper_targets
    from ccrl_ros.fit.evaluate import Size
    from ccrl_ros.fit.options import check_options
    from ccrl_ros.fit.report import best_yaml, options_table, section, write_doc
    from ccrl_ros.fit.search import Fit, Settings, write_json
    from ccrl_ros.fit.store import Store, code_digest
    dims = check_options(dimensions=args.dimensions, seed=args.seed, pairs_of=args.pairs_of,
                         triples_of=args.triples_of, finalists=args.finalists,
                         passes=args.passes, min_gain=args.min_gain, engine=args.engine,
                         doc=args.doc, out=args.out, resume=args.resume, force=args.force)
    (screen_r, screen_s), (confirm_r, confirm_s), (grid_r, grid_s) = (
        args.screen, args.confirm, args.grid)
    settings = Settings(screen=Size(screen_r, screen_s, seed=args.seed),
                        confirm=Size(confirm_r, confirm_s, seed=args.seed),
                        grid=Size(grid_r, grid_s, seed=args.seed), pairs_of=args.pairs_of,
                        triples_of=args.triples_of, finalists=args.finalists,
                        passes=args.passes, min_gain=args.min_gain, dimensions=dims,
                        engine=args.engine)
    store = Store(args.out)
    read = store.open(args.resume, args.force, {'code': code_digest(),
                                                'command': _command(args)})
    if read:
        print(f'ccrl fit: resumed with {read} measurements from {args.out}', file=sys.stderr)
    print(f'ccrl fit: load average {os.getloadavg()[0]:.2f} at start', file=sys.stderr)
    result = Fit(paper_targets(), settings, store).run()
    write_json(result, args.out)
    machine = (f'{os.cpu_count()} CPUs ({platform.machine()}, Python '
               f'{platform.python_version()}), niceness {os.nice(0)}')
    block = section(result, _command(args), machine)
    with open(os.path.join(args.out, 'fit.md'), 'w', encoding='utf-8') as fh:
        fh.write('\n'.join(block) + '\n')
    with open(os.path.join(args.out, 'options.md'), 'w', encoding='utf-8') as fh:
        fh.write('\n'.join(options_table(result)) + '\n')
    with open(os.path.join(args.out, 'best.yaml'), 'w', encoding='utf-8') as fh:
        fh.write(f'# The best rule set of `{_command(args)}`: {result.best.rules.label}\n')
        fh.write('\n'.join(best_yaml(result.best.rules)) + '\n')
    if args.doc:
        write_doc(args.doc, block)
    best = result.best
    print(f'ccrl fit: best {best.rules.label}: total {best.total:.1f}, {best.reproduced} of '
          f'{len(best.outcomes)} claims reproduced (default {result.default.total:.1f}, '
          f'{result.default.reproduced}); {result.seconds / 60:.1f} min; results in '
          f'{args.out}', file=sys.stderr)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    from ccrl_ros.errors import CcrlError
    parser = argparse.ArgumentParser(prog='ccrl fit', description=__doc__.split('\n')[0])
    add_arguments(parser)
    args = parser.parse_args(argv)
    try:
        return run_cli(args)
    except CcrlError as err:
        print(f'ccrl fit: error: {err}', file=sys.stderr)
        return 2
