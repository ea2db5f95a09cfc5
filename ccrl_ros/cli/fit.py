"""``ccrl fit --out DIR [--resume] [--doc docs/reproduction.md]``: fit the open rules.

Runs :class:`ccrl_ros.fit.search.Fit` on every claim of the paper, writing DIR/measured.jsonl
(every measurement, as it is made), DIR/fit.json (every outcome), DIR/fit.md (the section
"Which rules reproduce the paper"), DIR/options.md (the effect of each option) and
DIR/best.yaml (the best rule set as config overrides); ``--doc`` splices the section into a
Markdown file. Heavy: run it at low priority on a shared machine
(``nice -n 10 ccrl fit ...``). Every option is checked before any work
(:func:`check_options`): a refusal is one line naming the option and what is allowed.
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import sys
from typing import Sequence

from ccrl_ros.errors import ConfigError, short_repr

NAME = 'fit'
HELP = 'fit the rules the paper leaves open to its published numbers'

SIZE_HELP = 'REPLICATIONSxSESSIONS per cell'
MAX_FINALISTS = 20
"""Most rule sets confirmed besides the default (each is a run at the paper's size)."""
MAX_PASSES = 100
"""Most coordinate-descent passes (the descent stops earlier once a pass changes nothing)."""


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
    parser.add_argument('--engine', default='numba', choices=ENGINES,
                        help='the engine of the sessions (default numba, the exact one)')


def _command(args: argparse.Namespace) -> str:
    """The command as the doc shows it (DIR for the output directory)."""
    parts = ['nice -n 10 ccrl fit --out DIR']
    defaults = {'screen': (1, 100), 'confirm': (5, 100), 'grid': (1, 50), 'seed': 2012,
                'pairs_of': 8, 'triples_of': 5, 'finalists': 3, 'passes': 2, 'min_gain': 2.0,
                'dimensions': 'all', 'engine': 'numba'}
    for name, default in defaults.items():
        value = getattr(args, name)
        if value != default:
            shown = f'{value[0]}x{value[1]}' if isinstance(value, tuple) else value
            parts.append(f'--{name.replace("_", "-")} {shown}')
    if args.doc:
        parts.append(f'--doc {args.doc}')
    return ' '.join(parts)


def _dimensions(text: str) -> tuple[str, ...]:
    """``--dimensions``: all, or a comma-separated list of distinct known dimensions."""
    from ccrl_ros.fit.space import DIMENSIONS
    allowed = 'all or a comma-separated list of ' + ', '.join(DIMENSIONS)
    if text.strip() == 'all':
        return tuple(DIMENSIONS)
    names = [d.strip() for d in text.split(',')]
    if not any(names):
        raise ConfigError('dimensions', f'got {short_repr(text)}, empty: allowed {allowed}')
    dims: list[str] = []
    for d in names:
        if d not in DIMENSIONS:
            what = 'an empty name' if not d else short_repr(d)
            raise ConfigError('dimensions', f'got {what} in {short_repr(text)}, allowed '
                              + allowed)
        if d in dims:
            raise ConfigError('dimensions', f'{short_repr(d)} given twice in '
                              f'{short_repr(text)}: name each dimension once')
        dims.append(d)
    return tuple(dims)


def _check_doc(path: str) -> None:
    """``--doc``: an existing, readable UTF-8 file that can be replaced (the section is
    spliced into it after the fit; a typo must not cost the run)."""
    if os.path.isdir(path):
        raise ConfigError('doc', f'{path} is a directory; expected the Markdown file to splice '
                          'the section into (e.g. docs/reproduction.md)')
    if not os.path.isfile(path):
        raise ConfigError('doc', f'{path} does not exist; expected an existing Markdown file to '
                          'splice the section into (e.g. docs/reproduction.md)')
    try:
        with open(path, encoding='utf-8') as fh:
            fh.read()
    except (OSError, UnicodeDecodeError) as err:
        raise ConfigError('doc', f'{path} cannot be read as UTF-8 text: '
                          f'{str(err).splitlines()[0]}') from None
    folder = os.path.dirname(os.path.abspath(path))
    if not (os.access(path, os.W_OK) and os.access(folder, os.W_OK)):
        raise ConfigError('doc', f'{path} cannot be replaced (no permission to write it or '
                          f'{folder})')


def _check_out(out: str, resume: bool, force: bool) -> None:
    """``--out``, ``--resume``, ``--force``: a folder (or a path one can be made at); resume
    only a folder that holds a fit, and not together with force."""
    from ccrl_ros.fit.store import MANIFEST, MEASURED
    if resume and force:
        raise ConfigError('resume', '--resume continues the fit in --out, --force starts it '
                          'over: give one of them')
    if os.path.exists(out) and not os.path.isdir(out):
        raise ConfigError('out', f'{out} exists and is not a directory')
    parent = os.path.dirname(os.path.abspath(out))
    while not os.path.exists(parent):
        parent = os.path.dirname(parent)
    if not os.path.isdir(parent):
        raise ConfigError('out', f'{out} cannot be made: {parent} is not a directory')
    if resume and not any(os.path.isfile(os.path.join(out, n)) for n in (MANIFEST, MEASURED)):
        raise ConfigError('resume', f'{out} holds no fit to resume (no {MANIFEST} or '
                          f'{MEASURED}); run without --resume to start one')


def check_options(args: argparse.Namespace) -> tuple[str, ...]:
    """Every option of ``ccrl fit``, before any work (a refusal: one line, ConfigError); the
    dimensions to search."""
    from ccrl_ros.config import SessionConfig, check_value, count_meta, number
    from ccrl_ros.engine.sweep.plan import check_engine
    from ccrl_ros.fit.space import DIMENSIONS
    dims = _dimensions(args.dimensions)
    seed_meta = next(f.metadata for f in dataclasses.fields(SessionConfig) if f.name == 'seed')
    check_value('seed', args.seed, seed_meta)
    options = sum(len(DIMENSIONS[d]) for d in dims)
    for name, lo, hi, what in (
            ('pairs_of', 0, options, 'the options of the dimensions searched'),
            ('triples_of', 0, options, 'the options of the dimensions searched'),
            ('finalists', 0, MAX_FINALISTS, 'each is a run at the confirmation size'),
            ('passes', 1, MAX_PASSES, 'the descent ends when a pass changes nothing')):
        flag = name.replace('_', '-')
        try:
            check_value(flag, getattr(args, name), count_meta(what, lo, hi))
        except ConfigError as err:
            raise ConfigError(flag, f'{err.reason} ({what})') from None
    check_value('min-gain', args.min_gain, number('Descent threshold.', 0.0))
    check_engine(args.engine)
    if args.doc is not None:
        _check_doc(args.doc)
    _check_out(args.out, args.resume, args.force)
    return dims


def run_cli(args: argparse.Namespace) -> int:
    from ccrl_ros.fit.claims import paper_targets
    from ccrl_ros.fit.evaluate import Size
    from ccrl_ros.fit.report import best_yaml, options_table, section, write_doc
    from ccrl_ros.fit.search import Fit, Settings, write_json
    from ccrl_ros.fit.store import Store, code_digest
    dims = check_options(args)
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
