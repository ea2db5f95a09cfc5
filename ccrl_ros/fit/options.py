"""The options of ``ccrl fit``, checked before any work (cli/fit.py is the verb).

Each refusal is one line (:class:`~ccrl_ros.errors.ConfigError`) naming the option and what is
allowed, so a typo never costs a run of hours.
"""
from __future__ import annotations

import os

from ccrl_ros.errors import ConfigError, short_repr

MAX_FINALISTS = 20
"""Most rule sets confirmed besides the default (each is a run at the paper's size)."""
MAX_PASSES = 100
"""Most coordinate-descent passes (the descent stops earlier once a pass changes nothing)."""


def dimensions_of(text: str) -> tuple[str, ...]:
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


def check_doc(path: str) -> None:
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


def check_out(out: str, resume: bool, force: bool) -> None:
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


def check_options(*, dimensions: str, seed: int, pairs_of: int, triples_of: int,
                  finalists: int, passes: int, min_gain: float, engine: str, doc: str | None,
                  out: str, resume: bool, force: bool) -> tuple[str, ...]:
    """Every option of ``ccrl fit``, before any work (a refusal: one line, ConfigError); the
    dimensions to search."""
    import dataclasses
    from ccrl_ros.config import SessionConfig, check_value, count_meta, number
    from ccrl_ros.engine.sweep.plan import check_engine
    from ccrl_ros.fit.space import DIMENSIONS
    dims = dimensions_of(dimensions)
    seed_meta = next(f.metadata for f in dataclasses.fields(SessionConfig) if f.name == 'seed')
    check_value('seed', seed, seed_meta)
    options = sum(len(DIMENSIONS[d]) for d in dims)
    given = {'pairs_of': pairs_of, 'triples_of': triples_of, 'finalists': finalists,
             'passes': passes}
    for name, lo, hi, what in (
            ('pairs_of', 0, options, 'the options of the dimensions searched'),
            ('triples_of', 0, options, 'the options of the dimensions searched'),
            ('finalists', 0, MAX_FINALISTS, 'each is a run at the confirmation size'),
            ('passes', 1, MAX_PASSES, 'the descent ends when a pass changes nothing')):
        flag = name.replace('_', '-')
        try:
            check_value(flag, given[name], count_meta(what, lo, hi))
        except ConfigError as err:
            raise ConfigError(flag, f'{err.reason} ({what})') from None
    check_value('min-gain', min_gain, number('Descent threshold.', 0.0))
    check_engine(engine)
    if doc is not None:
        check_doc(doc)
    check_out(out, resume, force)
    return dims
