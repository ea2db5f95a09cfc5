"""``ccrl run``: one learning session (or a few seeds of it), its measures and learning curve.

The session comes from a YAML file of :class:`~ccrl_ros.config.SessionConfig` fields
(``--config``) with command-line flags on top, e.g.::

    ccrl run --world I --method ccrl --tau 0.01 --lam 0.05 --omega 1 --seed 7
"""
from __future__ import annotations

from typing import Any, Mapping

from ccrl_ros.config import SessionConfig, check_value, count_meta
from ccrl_ros.core.selftests import MODE_NAMES
from ccrl_ros.core.world import world_beta
from ccrl_ros.engine.batch import run_batch
from ccrl_ros.engine.sweep import batch_measures, sessions_per_batch
from ccrl_ros.engine.sweep.plan import check_engine
from ccrl_ros.errors import ConfigError
from ccrl_ros.yaml_input import read_yaml_mapping

FLAGS = (
    # flag, section, field
    ('world', None, 'world'), ('episodes', None, 'episodes'), ('seed', None, 'seed'),
    ('method', 'method', 'method'), ('lam', 'method', 'lam'), ('omega', 'method', 'omega'),
    ('psi', 'method', 'psi'), ('k', 'method', 'k'), ('tau', 'advisor', 'tau'),
    ('view', 'advisor', 'view'), ('alpha', 'learner', 'alpha'), ('gamma', 'learner', 'gamma'),
    ('beta', 'learner', 'beta'), ('collision', 'env', 'collision'), ('wall', 'env', 'wall'),
)


def load_yaml_mapping(path: str, what: str) -> dict[str, Any]:
    """A YAML file that must hold a mapping, read by the one reader
    (:func:`ccrl_ros.yaml_input.read_yaml_mapping`); errors name the file and the line."""
    return read_yaml_mapping(path, what)


SEEDS_META = count_meta("Sessions to run, seeds seed .. seed + N - 1 (as a sweep's sessions).",
                        1, 10_000_000)
"""``--seeds``: run in batches of at most :data:`~ccrl_ros.engine.sweep.BATCH_CELLS`
session-episodes, each printed as it finishes, so memory does not grow with N."""


def _section(data: dict[str, Any], name: str, source: str | None) -> dict[str, Any]:
    """The sub-mapping ``name`` of a config (created if absent) for a flag to set."""
    section = data.setdefault(name, {})
    if section is None:
        section = data[name] = {}
    if not isinstance(section, dict):
        raise ConfigError(name, 'expected a mapping of ' + name + ' fields', source or '')
    return section


def config_from_flags(config: str | None, flags: Mapping[str, Any]) -> SessionConfig:
    """The session of ``ccrl run``: the YAML file ``config`` (if any) with the FLAGS given
    (``flags``: flag -> value, None where not given) on top; beta the world's if unset."""
    data: dict[str, Any] = load_yaml_mapping(config, 'config') if config else {}
    for flag, section, name in FLAGS:
        value = flags.get(flag)
        if value is None:
            continue
        if flag == 'omega':
            try:
                value = float(value)
            except ValueError:
                pass  # left as text: the config check names the allowed range
        target = data if section is None else _section(data, section, config)
        target[name] = value
    learner = _section(data, 'learner', config)
    if 'beta' not in learner:
        learner['beta'] = world_beta(str(data.get('world', 'I')))
    return SessionConfig.from_mapping(data, source=config or 'command line')


def run_sessions(cfg: SessionConfig, seeds: int, engine: str) -> int:
    """Run ``seeds`` sessions of ``cfg`` (seeds cfg.seed ..) on ``engine`` in batches, printing
    each batch's measures as it ends (the first episodes' curve for one session); exit 0."""
    check_engine(engine)
    if engine == 'fast':  # built (or found built) before the header: a failure is one line
        from ccrl_ros.engine import fast, native
        native.library(fast.BUGS)
    n_seeds = check_value('seeds', seeds, SEEDS_META, 'command line')
    largest = SessionConfig.field_meta('seed')['hi']
    if cfg.seed + n_seeds - 1 > largest:
        raise ConfigError('seeds', f'seed {cfg.seed} + seeds {n_seeds} - 1 exceeds the '
                          f'largest seed, {largest}', 'command line')
    m = cfg.method
    print(f'world {cfg.world}, {cfg.advisor.view} view, method {m.method}, tau '
          f'{cfg.advisor.tau:g}, lambda {m.lam:g}, omega {m.omega:g}, psi {m.psi:g}, beta '
          f'{cfg.learner.beta:g}, {cfg.episodes} episodes, engine {engine}')
    print(f'{"seed":>6} {"SP":>3} {"greedy":>6} {"final":>5} {"HS":>6} {"AR":>4} '
          f'{"rejected":>8} {"converged":>9}', flush=True)
    batch = sessions_per_batch(cfg.episodes, 4096)
    for first in range(0, n_seeds, batch):
        # One batch at a time, printed as it ends: memory stays that of one batch.
        cfgs = [cfg.replace(seed=cfg.seed + i) for i in range(first, min(n_seeds, first + batch))]
        res = run_batch(cfgs, engine=engine)
        ms = batch_measures(res)
        for i, c in enumerate(cfgs):
            print(f'{c.seed:>6} {"yes" if ms["sp"][i] else "no":>3} {ms["greedy_length"][i]:>6} '
                  f'{ms["final_steps"][i]:>5} {ms["hs"][i]:>6} {ms["ar"][i]:>4} '
                  f'{ms["rejected_at"][i]:>8} {ms["converged_at"][i]:>9}')
        print(end='', flush=True)
    if n_seeds == 1:
        curve = ' '.join(str(int(s)) for s in res.steps[0][:40])
        modes = ''.join(MODE_NAMES[int(x)][0] for x in res.mode[0][:40])
        print(f'first episodes, steps: {curve}')
        print(f'first episodes, modes: {modes} (a autonomous, g guided, r rejected, '
              'c converged, w warm-up)')
    return 0
