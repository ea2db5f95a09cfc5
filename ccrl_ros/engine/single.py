"""``ccrl run``: one learning session (or a few seeds of it), its measures and learning curve.

The session comes from a YAML file of :class:`~ccrl_ros.config.SessionConfig` fields
(``--config``) with command-line flags on top, e.g.::

    ccrl run --world I --method ccrl --tau 0.01 --lam 0.05 --omega 1 --seed 7
"""
from __future__ import annotations

import argparse
from typing import Any

import yaml

from ccrl_ros.config import SessionConfig, paper_beta
from ccrl_ros.core.selftests import MODE_NAMES
from ccrl_ros.errors import ConfigError
from ccrl_ros.engine.batch import ENGINES, run_batch
from ccrl_ros.engine.sweep import session_measures

FLAGS = (
    # flag, section, field
    ('world', None, 'world'), ('episodes', None, 'episodes'), ('seed', None, 'seed'),
    ('method', 'method', 'method'), ('lam', 'method', 'lam'), ('omega', 'method', 'omega'),
    ('psi', 'method', 'psi'), ('k', 'method', 'k'), ('tau', 'advisor', 'tau'),
    ('view', 'advisor', 'view'), ('alpha', 'learner', 'alpha'), ('gamma', 'learner', 'gamma'),
    ('beta', 'learner', 'beta'), ('collision', 'env', 'collision'), ('wall', 'env', 'wall'),
)


def load_yaml_mapping(path: str, what: str) -> dict[str, Any]:
    """A YAML file that must hold a mapping; errors name the file and the line."""
    try:
        with open(path, encoding='utf-8') as fh:
            data = yaml.safe_load(fh)
    except OSError as err:
        raise ConfigError(what, f'cannot read {path}: {err.strerror}') from None
    except UnicodeDecodeError as err:
        raise ConfigError(what, f'not UTF-8 text (byte {err.start}): expected a YAML file',
                          path) from None
    except yaml.YAMLError as err:
        mark = getattr(err, 'problem_mark', None)
        where = f' at line {mark.line + 1}' if mark is not None else ''
        raise ConfigError(what, f'malformed YAML{where}: '
                          f'{getattr(err, "problem", None) or err}', path) from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(what, 'expected a mapping at the top level', path)
    return data


def config_from_args(args: argparse.Namespace) -> SessionConfig:
    data: dict[str, Any] = load_yaml_mapping(args.config, 'config') if args.config else {}
    for flag, section, name in FLAGS:
        value = getattr(args, flag)
        if value is None:
            continue
        if flag == 'omega':
            try:
                value = float(value)
            except ValueError:
                pass  # left as text: the config check names the allowed range
        target = data if section is None else data.setdefault(section, {})
        target[name] = value
    if 'beta' not in data.get('learner', {}):
        data.setdefault('learner', {})['beta'] = paper_beta(str(data.get('world', 'I')))
    return SessionConfig.from_mapping(data, source=args.config or 'command line')


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument('--config', help='YAML file of SessionConfig fields')
    for flag, _section, _name in FLAGS:
        kind = {'episodes': int, 'seed': int, 'k': int, 'lam': float, 'psi': float,
                'tau': float, 'alpha': float, 'gamma': float, 'beta': float}.get(flag, str)
        p.add_argument('--' + flag, type=kind, default=None)
    p.add_argument('--seeds', type=int, default=1,
                   help='run this many sessions, seeds seed .. seed+N-1')
    p.add_argument('--engine', choices=ENGINES, default='numba')


def run_cli(args: argparse.Namespace) -> int:
    cfg = config_from_args(args)
    cfgs = [cfg.replace(seed=cfg.seed + i) for i in range(args.seeds)]
    res = run_batch(cfgs, engine=args.engine)
    m = cfg.method
    print(f'world {cfg.world}, {cfg.advisor.view} view, method {m.method}, tau '
          f'{cfg.advisor.tau:g}, lambda {m.lam:g}, omega {m.omega:g}, psi {m.psi:g}, beta '
          f'{cfg.learner.beta:g}, {cfg.episodes} episodes, engine {args.engine}')
    print(f'{"seed":>6} {"SP":>3} {"greedy":>6} {"final":>5} {"HS":>6} {"AR":>4} '
          f'{"rejected":>8} {"converged":>9}')
    m = session_measures(res)
    for i, c in enumerate(cfgs):
        print(f'{c.seed:>6} {"yes" if m["sp"][i] else "no":>3} {m["greedy_length"][i]:>6} '
              f'{m["final_steps"][i]:>5} {m["hs"][i]:>6} {m["ar"][i]:>4} '
              f'{m["rejected_at"][i]:>8} {m["converged_at"][i]:>9}')
    if args.seeds == 1:
        curve = ' '.join(str(int(s)) for s in res.steps[0][:40])
        modes = ''.join(MODE_NAMES[int(x)][0] for x in res.mode[0][:40])
        print(f'first episodes, steps: {curve}')
        print(f'first episodes, modes: {modes} (a autonomous, g guided, r rejected, '
              'c converged, w warm-up)')
    return 0
