"""Sweep plans: a sweep file (YAML) -> a validated grid of combinations -> chunks.

:func:`load_sweep` reads and validates a sweep file (every value against the config fields'
own metadata) and expands its grid into a :class:`SweepPlan`; :func:`count_combinations`
sizes it by arithmetic first; :func:`plan_chunks` cuts its sessions into chunks that never mix
worlds. The sweep file's keys and the choices behind them: ``docs/sweeps.md``.
"""
from __future__ import annotations

import dataclasses
import hashlib
import importlib.util
import json
import math
from dataclasses import dataclass
from typing import Any, Iterator, Mapping, Sequence

import numpy as np

from ccrl_ros.config import (ALL_METHODS, METHODS, AdvisorConfig,  # noqa: F401
                             EnvConfig, LearnerConfig, MethodConfig, SessionConfig,
                             check_value, count_meta, describe_range, paper_beta)
from ccrl_ros.core import methods, rng
from ccrl_ros.core.world import load_world
from ccrl_ros.engine.batch import ENGINES
from ccrl_ros.errors import ConfigError, short_repr
from ccrl_ros.yaml_input import read_yaml

GRID_KEYS = ('methods', 'worlds', 'views', 'tau', 'lam', 'omega', 'psi', 'beta')
SCALAR_KEYS = ('replications', 'sessions', 'episodes', 'seed', 'sp_definition', 'description')
OVERRIDE_KEYS: dict[str, Any] = {'env': EnvConfig, 'learner': LearnerConfig,
                                 'advisor': AdvisorConfig, 'method': MethodConfig}
ALL_KEYS = GRID_KEYS + SCALAR_KEYS + tuple(OVERRIDE_KEYS)

PARAMS = methods.PARAMS
"""The collaboration parameters, in the order of the combination columns."""
USES: dict[str, tuple[str, ...]] = {m.name: m.uses for m in methods.ALL}
"""Which collaboration parameters each method uses (``Method.uses``; the sweep expands
them)."""

# Fields the grid sets: an override of one of them would contradict the grid.
SWEPT_FIELDS = {'learner': ('beta',), 'advisor': ('tau', 'view'),
                'method': ('method', 'lam', 'omega', 'psi')}

COMBO_COLUMNS = ('method', 'world', 'view', 'tau', 'lam', 'omega', 'psi', 'beta')
SESSION_COLUMNS = COMBO_COLUMNS + (
    'replication', 'session', 'seed', 'sp', 'sp_final', 'sp_greedy', 'hs', 'ar', 'requests',
    'final_steps', 'greedy_length', 'rejected_at', 'converged_at')
"""The columns of sessions.csv / sessions.parquet, in order."""


def _meta(cls: type, name: str) -> Mapping[str, Any]:
    """The validation metadata of one field of a config dataclass."""
    for f in dataclasses.fields(cls):
        if f.name == name:
            return f.metadata
    raise KeyError(name)


MAX_COMBINATIONS = 100_000
"""Most combinations of a sweep (the paper's grid has 9,102)."""
MAX_SESSIONS = 1_000_000_000
"""Most sessions of a sweep (the paper's grid has 4.55 M; 1e9 is weeks of computing)."""
MAX_CURVE_CELLS = 10_000_000
"""Most combinations x episodes: the learning-curve sums are three int64 arrays of that
size held for the whole sweep (240 MB at the bound; the paper's grid: 1.8 M)."""
BATCH_CELLS = 2 ** 23
"""Most sessions x episodes of one batch (a chunk, or a group of ``ccrl run --seeds``): its
result arrays take about 26 bytes per session-episode, so about 220 MB at the bound."""


def sessions_per_batch(episodes: int, preferred: int) -> int:
    """``preferred`` sessions per batch, fewer for long sessions (:data:`BATCH_CELLS`)."""
    return max(1, min(preferred, BATCH_CELLS // max(1, episodes)))


FIELD_META: dict[str, Mapping[str, Any]] = {
    'methods': _meta(MethodConfig, 'method'),
    'worlds': _meta(SessionConfig, 'world'),
    'views': _meta(AdvisorConfig, 'view'),
    'tau': _meta(AdvisorConfig, 'tau'),
    'lam': _meta(MethodConfig, 'lam'),
    'omega': _meta(MethodConfig, 'omega'),
    'psi': _meta(MethodConfig, 'psi'),
    'beta': _meta(LearnerConfig, 'beta'),
    'episodes': _meta(SessionConfig, 'episodes'),
    'seed': _meta(SessionConfig, 'seed'),
    'sp_definition': _meta(SessionConfig, 'sp_definition'),
    'replications': count_meta('Replications per combination (paper: 5).', 1, 100000),
    'sessions': count_meta('Sessions per replication (paper: 100).', 1, 10000000),
    'description': {'doc': 'Free text describing the sweep.', 'kind': 'str'},
}
"""The metadata every sweep key is validated with (the config fields' own, where one exists)."""


@dataclass(frozen=True)
class Combination:
    """One point of the grid: a method and the parameters it uses (None where unused)."""

    method: str
    world: str
    view: str | None
    beta: float
    tau: float | None = None
    lam: float | None = None
    omega: float | None = None
    psi: float | None = None

    def session_config(self, base: SessionConfig, seed: int) -> SessionConfig:
        """The session of this combination with ``seed``; unused fields keep ``base``'s."""
        advisor = base.advisor
        if self.view is not None:
            advisor = dataclasses.replace(advisor, view=self.view)
        if self.tau is not None:
            advisor = dataclasses.replace(advisor, tau=self.tau)
        changes: dict[str, Any] = {'method': self.method}
        for name in ('lam', 'omega', 'psi'):
            value = getattr(self, name)
            if value is not None:
                changes[name] = value
        return base.replace(world=self.world, seed=seed, advisor=advisor,
                            learner=dataclasses.replace(base.learner, beta=self.beta),
                            method=dataclasses.replace(base.method, **changes))

    def label(self) -> str:
        parts = [self.method, f'world {self.world}']
        if self.view is not None:
            parts.append(f'{self.view} view')
        for name in PARAMS:
            value = getattr(self, name)
            if value is not None:
                parts.append(f'{name}={value:g}')
        parts.append(f'beta={self.beta:g}')
        return ', '.join(parts)


@dataclass(frozen=True)
class SweepPlan:
    """A validated sweep: the combinations and how many sessions each gets."""

    combinations: tuple[Combination, ...]
    replications: int
    sessions: int
    seed: int
    base: SessionConfig
    """Episodes, sp_definition and the overrides; the grid fields are set per combination."""
    mapping: Mapping[str, Any]
    """The sweep as read (for run.json)."""
    source: str = ''

    @property
    def episodes(self) -> int:
        return self.base.episodes

    @property
    def n_sessions(self) -> int:
        return len(self.combinations) * self.replications * self.sessions

    def seeds(self) -> np.ndarray:
        """int64 [replications, sessions]: the session seeds, the same for every combination
        (``session_seed`` returns 63-bit values)."""
        out = np.zeros((self.replications, self.sessions), dtype=np.int64)
        for r in range(self.replications):
            for s in range(self.sessions):
                out[r, s] = rng.session_seed(self.seed, r, s)
        return out

    def tasks(self) -> Iterator[tuple[int, int, int]]:
        """(combination index, replication, session) of every session, in output order."""
        for c in range(len(self.combinations)):
            for r in range(self.replications):
                for s in range(self.sessions):
                    yield c, r, s


def read_sweep_file(path: str) -> dict[str, Any]:
    """The mapping of a sweep file; ConfigError (one line) when unreadable or malformed
    (:mod:`ccrl_ros.yaml_input`: duplicate keys, size, depth and aliases bounded)."""
    data = read_yaml(path, 'sweep')
    if not isinstance(data, dict):
        raise ConfigError('sweep', 'expected a mapping of ' + ', '.join(ALL_KEYS), path)
    return data


def _values(key: str, raw: Any, source: str, meta_key: str | None = None) -> list[Any]:
    """A grid key's values, each checked against the field metadata (of ``meta_key``)."""
    meta = FIELD_META[meta_key or key]
    items = raw if isinstance(raw, list) else [raw]
    if not items:
        raise ConfigError(key, 'empty list, give at least one value: '
                          + describe_range(meta), source)
    out: list[Any] = []
    seen: set[Any] = set()
    for i, item in enumerate(items):
        name = f'{key}[{i}]' if isinstance(raw, list) else key
        value = check_value(name, item, meta, source)
        if value in seen:
            raise ConfigError(name, f'duplicate value {short_repr(item)}', source)
        seen.add(value)
        out.append(value)
    return out


def _betas(raw: Any, worlds: Sequence[str], source: str) -> dict[str, list[float]]:
    """beta per world: ``paper``, a number or list, or a mapping world -> number or list."""
    if raw == 'paper':
        return {w: [paper_beta(w)] for w in worlds}
    if isinstance(raw, dict):
        given = {str(k): v for k, v in raw.items()}
        for key in given:
            if key not in worlds:
                raise ConfigError(f'beta.{key}', "is not one of the sweep's worlds: "
                                  + ', '.join(worlds), source)
        out: dict[str, list[float]] = {}
        for w in worlds:
            if w not in given:
                raise ConfigError(f'beta.{w}', 'missing: give beta for every world', source)
            if given[w] == 'paper':
                out[w] = [paper_beta(w)]
            else:
                out[w] = _values(f'beta.{w}', given[w], source, meta_key='beta')
        return out
    if isinstance(raw, str):
        allowed = describe_range(FIELD_META['beta'])
        raise ConfigError('beta', f'got {raw!r}, allowed paper, {allowed}, a list of those or '
                          'a mapping world -> beta', source)
    values = _values('beta', raw, source)
    return {w: list(values) for w in worlds}


def count_combinations(grid: Mapping[str, Sequence[Any]],
                       betas: Mapping[str, Sequence[float]]) -> int:
    """How many combinations the grid expands to, by arithmetic (nothing is listed): per
    method, worlds' betas x views x the values of each parameter it uses."""
    total = 0
    per_world = sum(len(betas[w]) for w in grid['worlds'])
    for method in grid['methods']:
        uses = USES[method]
        n = per_world * (len(grid['views']) if uses else 1)
        for p in PARAMS:
            if p in uses:
                n *= len(grid[p])
        total += n
    return total


def _check_size(grid: Mapping[str, Sequence[Any]], betas: Mapping[str, Sequence[float]],
                scalars: Mapping[str, Any], source: str) -> None:
    """Refuse a sweep too large to hold, before any of it is built."""
    combos = count_combinations(grid, betas)
    sessions = combos * scalars['replications'] * scalars['sessions']
    cells = combos * scalars['episodes']
    if combos > MAX_COMBINATIONS:
        raise ConfigError('sweep', f'the grid has {combos} combinations, allowed at most '
                          f'{MAX_COMBINATIONS}: give fewer values', source)
    if sessions > MAX_SESSIONS:
        raise ConfigError('sweep', f'{combos} combinations x {scalars["replications"]} '
                          f'replications x {scalars["sessions"]} sessions = {sessions} '
                          f'sessions, allowed at most {MAX_SESSIONS}', source)
    if cells > MAX_CURVE_CELLS:
        raise ConfigError('sweep', f'{combos} combinations x {scalars["episodes"]} episodes = '
                          f'{cells} learning-curve points, allowed at most {MAX_CURVE_CELLS}',
                          source)


def parse_sweep(data: Mapping[str, Any], source: str = '') -> SweepPlan:
    """Validate a sweep mapping and expand its grid; ConfigError names the first bad key."""
    if not isinstance(data, Mapping):
        raise ConfigError('sweep', 'expected a mapping of ' + ', '.join(ALL_KEYS), source)
    for key in data:
        if key not in ALL_KEYS:
            raise ConfigError(str(key), 'unknown key, allowed: ' + ', '.join(ALL_KEYS), source)
    if 'methods' not in data:
        raise ConfigError('methods', 'missing, allowed a list of ' + ', '.join(ALL_METHODS),
                          source)

    defaults = {'worlds': 'I', 'views': 'full', 'tau': AdvisorConfig.tau,
                'lam': MethodConfig.lam, 'omega': MethodConfig.omega, 'psi': MethodConfig.psi}
    grid: dict[str, list[Any]] = {}
    for key in GRID_KEYS:
        if key != 'beta':
            grid[key] = _values(key, data.get(key, defaults.get(key)), source)
    for i, world in enumerate(grid['worlds']):
        try:
            load_world(world)
        except ConfigError as err:
            name = f'worlds[{i}]' if isinstance(data.get('worlds'), list) else 'worlds'
            raise ConfigError(name, str(err).split(': ', 1)[-1], source) from None
    betas = _betas(data.get('beta', 'paper'), grid['worlds'], source)

    scalars: dict[str, Any] = {}
    for key, default in (('replications', 5), ('sessions', 100), ('episodes', 200),
                         ('seed', 0), ('sp_definition', SessionConfig.sp_definition),
                         ('description', '')):
        scalars[key] = check_value(key, data.get(key, default), FIELD_META[key], source)

    overrides: dict[str, Any] = {}
    for key, cls in OVERRIDE_KEYS.items():
        sub = data.get(key)
        if sub is None:
            overrides[key] = cls()
            continue
        if not isinstance(sub, dict):
            raise ConfigError(key, 'expected a mapping of ' + ', '.join(
                f.name for f in dataclasses.fields(cls)), source)
        for name in SWEPT_FIELDS.get(key, ()):
            if name in sub:
                top = {'method': 'methods', 'view': 'views'}.get(name, name)
                raise ConfigError(f'{key}.{name}', f'is swept: set it with the top-level '
                                  f'{top} key', source)
        overrides[key] = cls.from_mapping(sub, source, key + '.')
    base = SessionConfig(episodes=scalars['episodes'], sp_definition=scalars['sp_definition'],
                         **overrides)

    _check_size(grid, betas, scalars, source)
    combos: list[Combination] = []
    for method in grid['methods']:
        uses = USES[method]
        axes = {p: (grid[p] if p in uses else [None]) for p in PARAMS}
        views = grid['views'] if uses else [None]
        for world in grid['worlds']:
            for view in views:
                for beta in betas[world]:
                    for tau in axes['tau']:
                        for lam in axes['lam']:
                            for omega in axes['omega']:
                                for psi in axes['psi']:
                                    combos.append(Combination(method, world, view, beta, tau,
                                                              lam, omega, psi))
    resolved: dict[str, Any] = {k: grid[k] for k in GRID_KEYS if k != 'beta'}
    resolved['beta'] = betas
    resolved.update(scalars)
    resolved.update({k: overrides[k].to_mapping() for k in OVERRIDE_KEYS})
    return SweepPlan(combinations=tuple(combos), replications=scalars['replications'],
                     sessions=scalars['sessions'], seed=scalars['seed'], base=base,
                     mapping=_jsonable(resolved), source=source)


def load_sweep(path: str) -> SweepPlan:
    """Read, validate and expand a sweep file."""
    return parse_sweep(read_sweep_file(path), source=path)


def _jsonable(value: Any) -> Any:
    """The mapping with infinities spelled ``inf`` (JSON has no infinity)."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, float) and math.isinf(value):
        return 'inf'
    return value


def check_engine(engine: str) -> None:
    """Refuse an unknown engine, or numba while its kernels are not installed, before work."""
    if engine not in ENGINES:
        raise ConfigError('engine', f'got {engine!r}, allowed one of {", ".join(ENGINES)}')
    if engine == 'numba' and importlib.util.find_spec('ccrl_ros.engine.kernels') is None:
        raise ConfigError('engine', 'the numba engine (ccrl_ros.engine.kernels) is not '
                          'available; use --engine reference')


# --- chunks ----------------------------------------------------------------------------------

def plan_chunks(plan: SweepPlan, size: int) -> list[tuple[int, int]]:
    """The chunks of ``plan``: [start, stop) ranges of its task order (:meth:`SweepPlan.tasks`)
    of at most ``size`` sessions that never mix worlds (a batch shares one world size). Chunk
    ``i`` of a plan and size is always the same sessions, wherever and whenever it runs."""
    if size < 1:
        raise ValueError(f'chunk size: got {size}, allowed an integer in [1, inf)')
    per_combo = plan.replications * plan.sessions
    combos = plan.combinations
    out: list[tuple[int, int]] = []
    c = 0
    while c < len(combos):
        e = c + 1
        while e < len(combos) and combos[e].world == combos[c].world:
            e += 1
        stop = e * per_combo
        out.extend((a, min(a + size, stop)) for a in range(c * per_combo, stop, size))
        c = e
    return out


def chunk_tasks(plan: SweepPlan, start: int, stop: int
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """int64 (combination, replication, session) of the tasks start..stop-1, in output order."""
    task = np.arange(start, stop, dtype=np.int64)
    combo, rest = np.divmod(task, plan.replications * plan.sessions)
    rep, sess = np.divmod(rest, plan.sessions)
    return combo, rep, sess


_WORLD_DIGESTS: dict[str, str] = {}


def world_digest(world: str) -> str:
    """sha256 of a world's content (not of its file name), computed once per process."""
    if world not in _WORLD_DIGESTS:
        text = json.dumps(load_world(world).to_mapping(), sort_keys=True)
        _WORLD_DIGESTS[world] = hashlib.sha256(text.encode()).hexdigest()
    return _WORLD_DIGESTS[world]
