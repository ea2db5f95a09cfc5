"""Parameter sweeps: a sweep file (YAML) -> a validated grid -> sessions -> result files.

``ccrl sweep CONFIG.yaml --out DIR [--engine numba|reference]`` (or ``python -m
ccrl_ros.engine.sweep CONFIG.yaml --out DIR``) runs every session of the grid through
:func:`ccrl_ros.engine.batch.run_batch` in chunks and writes

``DIR/sessions.parquet`` and ``DIR/sessions.csv``
    one row per session (:data:`SESSION_COLUMNS`): the combination (method, world, view, tau,
    lam, omega, psi, beta; empty where the method does not use the parameter, Omega = infinity
    written ``inf``), the replication and session numbers, the session seed and the measures
    (sp, sp_final, sp_greedy, hs, ar, requests, final_steps, greedy_length, rejected_at,
    converged_at).
``DIR/curves.npz``
    the mean learning curve of every combination (mean steps, helped steps and goal-reaching
    fraction per episode), with the combination columns, for the plots.
``DIR/run.json``
    the resolved sweep, the engine, the number of sessions and agent steps and the timings.
``DIR/sweep.yaml``
    a copy of the sweep file as given.

and then, unless ``--no-report``, the Tables I/II analogues (``DIR/tables.md``, see
:mod:`ccrl_ros.analysis.tables`) and the figures (:mod:`ccrl_ros.analysis.plots`).

Chunks, streaming and resuming:

* The sessions are cut into chunks (:func:`plan_chunks`): ranges of the task order of at most
  ``--chunk`` sessions. A chunk's rows are a pure function of the plan and its range
  (:func:`compute_chunk`), so this process, a Dask worker and a resumed run all give the same
  rows, and the result files do not depend on where or in which order chunks ran.
* Every finished chunk is written at once to ``DIR/parts/chunk-NNNNNN.parquet`` (its rows;
  ``DIR/parts`` reads as a Parquet dataset while the sweep runs) and
  ``DIR/parts/_curves/chunk-NNNNNN.npz`` (its learning-curve sums), each under a temporary
  name and renamed; ``DIR/parts/_manifest.json`` names the sweep (a fingerprint of the
  resolved sweep and of the worlds' content), the chunk size and the engine. The rows are
  also appended, in task order, to the final sessions files as soon as every earlier chunk
  is in (a chunk that arrives early waits on disk, not in memory); sessions.parquet gets row
  groups of about 131 k rows (its analysis columns read in well under a second at the
  paper's 4.5 M sessions). After the last chunk the files are renamed into place and
  ``DIR/parts`` is removed.
* ``--resume`` continues an interrupted sweep in DIR: the chunks whose part files are intact
  are read back, not run; the others run. The sweep, chunk size and engine must be those of
  the manifest (a resume without ``--chunk`` takes the manifest's). Without ``--resume`` or
  ``--force`` an interrupted sweep in DIR is refused, so an hour of chunks is never lost to a
  repeated command.
* ``--scheduler tcp://HOST:8786`` runs the chunks on a Dask distributed cluster (the package
  ``distributed`` is imported only then): the plan is sent once, at most two chunks per worker
  thread are in flight, and results are written here as they arrive. Every worker needs the
  same ccrl_ros (and world files) as this machine: a worker checks the content of each world
  it runs against the client's. Each worker compiles (or loads from numba's cache) the kernels
  once. A resume may use either path, whichever the interrupted run used.

Sweep file keys (every grid key takes one value or a list of values):

    methods       autonomous, ccrl, ia, combined, or the budgeted baselines early,
                  importance, mistake, ask_uncertain, ask_important (required)
    worlds        I, II or world-file paths (default [I])
    views         full, limited (default [full])
    tau           advisor softmax temperatures          (default: AdvisorConfig.tau)
    lam           Lambda, eq. 2                          (default: MethodConfig.lam)
    omega         Omega, eq. 4; ``inf`` = no assessment (default: MethodConfig.omega)
    psi           Psi, eq. 5                             (default: MethodConfig.psi)
    beta          learner decay, eq. 7: a number, a list, ``paper`` (1.3 world I, 0.7 world
                  II, 1.3 for a world file) or a mapping world -> number, list or ``paper``
                  (default: paper)
    replications  replications per combination (default 5)
    sessions      sessions per replication (default 100)
    episodes      episodes per session (default 200)
    seed          the sweep's base seed (default 0)
    sp_definition what the ``sp`` column counts (SessionConfig.sp_definition)
    description   free text
    env, learner, advisor, method
                  overrides of the other fields of the config dataclasses

Choices (collected into docs/choices.md):

* Only the parameters a method uses are expanded: autonomous uses none of tau, lam, omega, psi
  and not the view either (its advisor is never consulted, so its sessions are the same in
  both views), ccrl uses tau, lam, omega, ia uses tau and psi, combined all four. beta is a
  learner parameter and is expanded for every method. An unused parameter keeps the config
  default in the session (it cannot influence the session) and is written as an empty field.
* Every value is validated with the config dataclasses' own field metadata
  (:func:`ccrl_ros.config.check_value`) before any session runs, so the ranges live in one
  place. Duplicate values in a list, duplicate YAML keys and overrides of a swept field
  (e.g. ``method: {lam: 0.1}``) are refused as well: each would silently change the design.
* Session seeds are ``rng.session_seed(seed, replication, session)`` with replication and
  session numbered from 0: every combination of every method meets the same seeds (common
  random numbers), which makes the comparisons between methods and parameters paired and
  lowers the variance of their differences.
* Chunks never mix worlds (a batch shares one world size) and default to 4096 sessions with
  the numba engine (large batches keep both cores busy) and 32 with the reference engine (so
  the progress bar moves), fewer for long sessions: a chunk holds at most
  :data:`BATCH_CELLS` session-episodes (``--chunk`` too), so its result arrays stay near
  200 MB whatever the episode count.
* A sweep is sized by arithmetic before anything is built (:func:`count_combinations`): more
  than :data:`MAX_COMBINATIONS` combinations, :data:`MAX_SESSIONS` sessions or
  :data:`MAX_CURVE_CELLS` combinations x episodes (the learning-curve sums it holds) is
  refused at once, with the count.
* Result files are written under temporary names and renamed at the end, so a sweep that was
  interrupted never leaves a ``sessions.parquet`` that looks complete (its finished chunks stay
  in ``DIR/parts`` for ``--resume``). An existing result is not overwritten without
  ``--force``: a paper-size sweep takes an hour.
"""
from __future__ import annotations

import argparse
import dataclasses
import hashlib
import importlib.util
import json
import math
import os
import shutil
import sys
import time
import uuid
from dataclasses import dataclass
from typing import Any, Iterator, Mapping, Sequence

import numpy as np

from ccrl_ros.config import (ALL_METHODS, METHODS, AdvisorConfig,  # noqa: F401
                             EnvConfig, LearnerConfig, MethodConfig, SessionConfig,
                             check_value, count_meta, describe_range, paper_beta)
from ccrl_ros.core import measures as core_measures
from ccrl_ros.core import methods, rng
from ccrl_ros.core.world import load_world
from ccrl_ros.engine.batch import ENGINES, BatchResult, run_batch
from ccrl_ros.errors import CcrlError, ConfigError, short_repr
from ccrl_ros.yaml_input import read_yaml

GRID_KEYS = ('methods', 'worlds', 'views', 'tau', 'lam', 'omega', 'psi', 'beta')
SCALAR_KEYS = ('replications', 'sessions', 'episodes', 'seed', 'sp_definition', 'description')
OVERRIDE_KEYS = {'env': EnvConfig, 'learner': LearnerConfig, 'advisor': AdvisorConfig,
                 'method': MethodConfig}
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
                raise ConfigError(f'beta.{key}', 'is not one of the sweep\'s worlds: '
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
    resolved = {k: grid[k] for k in GRID_KEYS if k != 'beta'}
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


# --- per-session measures --------------------------------------------------------------------

def session_measures(res: BatchResult) -> dict[str, np.ndarray]:
    """The measure columns of every session of a batch (:data:`SESSION_COLUMNS`' int32
    and bool): :func:`ccrl_ros.core.measures.session_measures` on the batch arrays, with the
    greedy length and the rejection and convergence episodes."""
    m = core_measures.session_measures(
        res.steps, res.reached, res.mode, res.helped, res.requests,
        per_step=np.array([methods.method(c.method.method).per_step for c in res.configs]),
        optimal_length=res.optimal_length, greedy_length=res.greedy_length,
        greedy_sp=np.array([c.sp_definition == 'greedy' for c in res.configs]))
    out = {k: (v if v.dtype == np.bool_ else v.astype(np.int32)) for k, v in m.items()}
    out.update(greedy_length=res.greedy_length.astype(np.int32),
               rejected_at=res.rejected_at.astype(np.int32),
               converged_at=res.converged_at.astype(np.int32))
    return out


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


def plan_fingerprint(plan: SweepPlan) -> str:
    """What a chunk's rows depend on: the resolved sweep (without its description) and the
    content of its worlds. A resumed sweep must have the same fingerprint."""
    sweep_doc = {k: v for k, v in plan.mapping.items() if k != 'description'}
    worlds = sorted({c.world for c in plan.combinations})
    doc = {'format': PARTS_FORMAT, 'sweep': sweep_doc,
           'worlds': {w: world_digest(w) for w in worlds}}
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


@dataclass
class ChunkResult:
    """The rows and the learning-curve sums of one chunk (what a worker sends back)."""

    start: int
    stop: int
    combo: np.ndarray
    """int64 [n]: combination index of each session."""
    replication: np.ndarray
    session: np.ndarray
    seed: np.ndarray
    """int64 [n]: the session seeds."""
    measures: dict[str, np.ndarray]
    """The measure columns (:func:`session_measures`)."""
    first_combo: int
    """The combinations of the chunk are first_combo .. first_combo + k - 1."""
    counts: np.ndarray
    """int64 [k]: sessions of each of those combinations in the chunk."""
    steps: np.ndarray
    """int64 [k, E]: per combination, the sum over its sessions of the steps per episode."""
    helped: np.ndarray
    """int64 [k, E]: the same for the helped steps."""
    reached: np.ndarray
    """int64 [k, E]: the same for the episodes that reached the goal."""
    agent_steps: int


def compute_chunk(plan: SweepPlan, start: int, stop: int, engine: str = 'numba',
                  world_digests: Mapping[str, str] | None = None) -> ChunkResult:
    """Run the sessions start..stop-1 of ``plan``: a pure function of its arguments, run in
    this process by the local path and on the workers by the Dask path. ``world_digests``
    (the client's :func:`world_digest` values) makes a worker refuse to run a chunk on a
    world that differs from the client's."""
    combo, rep, sess = chunk_tasks(plan, start, stop)
    if world_digests is not None:
        for c in np.unique(combo).tolist():
            world = plan.combinations[c].world
            if world_digest(world) != world_digests[world]:
                raise ConfigError('worlds', f'world {world!r} on this worker differs from '
                                  'the client\'s: install the same ccrl_ros and world files '
                                  'on every machine')
    flat = rep * plan.sessions + sess
    uniq, inverse = np.unique(flat, return_inverse=True)
    uniq_seeds = [rng.session_seed(plan.seed, int(u) // plan.sessions, int(u) % plan.sessions)
                  for u in uniq.tolist()]
    seeds = np.array(uniq_seeds, dtype=np.int64)[inverse]
    # One validated config per combination; its sessions differ only in the seed.
    per_combo = {c: plan.combinations[c].session_config(plan.base, 0)
                 for c in np.unique(combo).tolist()}
    configs = [dataclasses.replace(per_combo[c], seed=s)
               for c, s in zip(combo.tolist(), seeds.tolist())]
    res = run_batch(configs, engine=engine)
    # Tasks are in combination-major order, so the chunk's combinations are contiguous and
    # each one's sessions form one run: sum them with reduceat (integers: exact).
    first = int(combo[0])
    offsets = np.flatnonzero(np.r_[True, combo[1:] != combo[:-1]])
    counts = np.diff(np.r_[offsets, len(combo)]).astype(np.int64)

    def sums(values: np.ndarray) -> np.ndarray:
        return np.add.reduceat(values.astype(np.int64), offsets, axis=0)

    return ChunkResult(start=start, stop=stop, combo=combo, replication=rep, session=sess,
                       seed=seeds, measures=session_measures(res), first_combo=first,
                       counts=counts, steps=sums(res.steps), helped=sums(res.helped),
                       reached=sums(res.reached),
                       agent_steps=int(res.steps.sum(dtype=np.int64)))


# --- writing ---------------------------------------------------------------------------------

PARTS_DIR = 'parts'
PARTS_FORMAT = 1
"""Version of the DIR/parts layout; a resume refuses parts of another format."""
ROW_GROUP_ROWS = 1 << 17
"""Rows per row group of sessions.parquet (small chunks are coalesced: fewer, larger row
groups read faster)."""


def _schema():
    import pyarrow as pa
    f64, i32 = pa.float64(), pa.int32()
    types = {'method': pa.string(), 'world': pa.string(), 'view': pa.string(), 'tau': f64,
             'lam': f64, 'omega': f64, 'psi': f64, 'beta': f64, 'replication': i32,
             'session': i32, 'seed': pa.int64(), 'sp': pa.bool_(), 'sp_final': pa.bool_(),
             'sp_greedy': pa.bool_()}
    return pa.schema([(name, types.get(name, i32)) for name in SESSION_COLUMNS])


class _ResultWriter:
    """Streams session rows, in order, to Parquet and CSV under temporary names; renamed on
    close(commit=True), removed on close(commit=False)."""

    def __init__(self, out_dir: str, plan: SweepPlan) -> None:
        import pyarrow.csv as pacsv
        import pyarrow.parquet as pq
        self.out_dir = out_dir
        self.schema = _schema()
        self.plan = plan
        self.paths = {ext: os.path.join(out_dir, f'sessions.{ext}') for ext in ('parquet', 'csv')}
        self.tmp = {ext: os.path.join(out_dir, f'.sessions.{ext}.partial') for ext in self.paths}
        self.parquet = pq.ParquetWriter(self.tmp['parquet'], self.schema, compression='zstd')
        # Unquoted CSV reads best; quote only if a world path would need it.
        needs_quotes = any(any(ch in c.world for ch in ',"\n\r') for c in plan.combinations)
        # pyarrow always quotes the header, so it is written here and the rows appended.
        self.csv_file = open(self.tmp['csv'], 'wb')
        self.csv_file.write((','.join(SESSION_COLUMNS) + '\n').encode())
        self.csv = pacsv.CSVWriter(self.csv_file, self.schema, write_options=pacsv.WriteOptions(
            include_header=False, quoting_style='needed' if needs_quotes else 'none'))
        self.pending: list[Any] = []
        self.pending_rows = 0
        # The combination columns once per combination (None: null), taken per row.
        import pyarrow as pa
        self.combo_cols = {name: pa.array([getattr(c, name) for c in plan.combinations],
                                          type=self.schema.field(name).type)
                           for name in COMBO_COLUMNS}

    def table(self, res: ChunkResult):
        """The rows of a chunk as an Arrow table of :data:`SESSION_COLUMNS`."""
        import pyarrow as pa
        columns: dict[str, Any] = {}
        index = pa.array(res.combo, type=pa.int64())
        for name in COMBO_COLUMNS:
            columns[name] = self.combo_cols[name].take(index)
        columns['replication'] = res.replication.astype(np.int32)
        columns['session'] = res.session.astype(np.int32)
        columns['seed'] = res.seed.astype(np.int64)
        columns.update(res.measures)
        return pa.table(columns, schema=self.schema)

    def write(self, table) -> None:
        """Append the next rows (CSV at once, Parquet in row groups of ROW_GROUP_ROWS)."""
        self.csv.write_table(table)
        self.pending.append(table)
        self.pending_rows += table.num_rows
        if self.pending_rows >= ROW_GROUP_ROWS:
            self._flush()

    def _flush(self) -> None:
        import pyarrow as pa
        if self.pending:
            self.parquet.write_table(pa.concat_tables(self.pending),
                                     row_group_size=max(self.pending_rows, 1))
        self.pending, self.pending_rows = [], 0

    def close(self, commit: bool) -> None:
        if commit:
            self._flush()
        self.parquet.close()
        self.csv.close()
        self.csv_file.close()
        for ext, tmp in self.tmp.items():
            if commit:
                os.replace(tmp, self.paths[ext])
            elif os.path.exists(tmp):
                os.remove(tmp)


class _Parts:
    """DIR/parts: every finished chunk as ``chunk-NNNNNN.parquet`` (its rows) and
    ``_curves/chunk-NNNNNN.npz`` (its curve sums), both written under a temporary name and
    renamed, the Parquet file last: a chunk is finished when both exist and read back.
    ``_manifest.json`` says which sweep, chunk size and engine the parts belong to. Names
    starting with ``_`` or ``.`` are skipped by pyarrow, so DIR/parts is a Parquet dataset."""

    def __init__(self, out_dir: str) -> None:
        self.dir = os.path.join(out_dir, PARTS_DIR)
        self.curves_dir = os.path.join(self.dir, '_curves')
        self.manifest_path = os.path.join(self.dir, '_manifest.json')

    def path(self, index: int, ext: str) -> str:
        folder = self.curves_dir if ext == 'npz' else self.dir
        return os.path.join(folder, f'chunk-{index:06d}.{ext}')

    def read_manifest(self) -> dict[str, Any] | None:
        try:
            with open(self.manifest_path, encoding='utf-8') as fh:
                data = json.load(fh)
        except (OSError, ValueError):
            return None
        return data if isinstance(data, dict) else None

    def start(self, manifest: Mapping[str, Any]) -> None:
        """A fresh, empty parts directory with ``manifest``."""
        if os.path.isdir(self.dir):
            shutil.rmtree(self.dir)
        os.makedirs(self.curves_dir)
        tmp = self.manifest_path + '.partial'
        with open(tmp, 'w', encoding='utf-8') as fh:
            json.dump(manifest, fh, indent=2)
            fh.write('\n')
        os.replace(tmp, self.manifest_path)

    def finished(self, bounds: Sequence[tuple[int, int]]) -> set[int]:
        """The chunks whose two files exist and are intact (the others are recomputed)."""
        import pyarrow.parquet as pq
        if not os.path.isdir(self.curves_dir):
            return set()
        tables, curves = set(os.listdir(self.dir)), set(os.listdir(self.curves_dir))
        done: set[int] = set()
        for i, (a, b) in enumerate(bounds):
            name = f'chunk-{i:06d}'
            if name + '.parquet' not in tables or name + '.npz' not in curves:
                continue
            try:
                rows = pq.read_metadata(self.path(i, 'parquet')).num_rows
                with np.load(self.path(i, 'npz')) as npz:
                    span = (int(npz['start']), int(npz['stop']))
            except Exception:  # noqa: BLE001 (any unreadable part is simply redone)
                continue
            if rows == b - a and span == (a, b):
                done.add(i)
        return done

    def write(self, index: int, table, res: ChunkResult) -> None:
        import pyarrow.parquet as pq
        npz, parquet = self.path(index, 'npz'), self.path(index, 'parquet')
        # Hidden temporary names: never taken for a part, nor read as one by pyarrow.
        tmp_npz, tmp_parquet = (os.path.join(os.path.dirname(p), '.' + os.path.basename(p)
                                             + '.partial') for p in (npz, parquet))
        with open(tmp_npz, 'wb') as fh:
            np.savez(fh, start=res.start, stop=res.stop, first_combo=res.first_combo,
                     counts=res.counts, steps=res.steps, helped=res.helped,
                     reached=res.reached, agent_steps=res.agent_steps)
        os.replace(tmp_npz, npz)
        pq.write_table(table, tmp_parquet, compression='zstd')
        os.replace(tmp_parquet, parquet)

    def read_rows(self, index: int, schema):
        import pyarrow.parquet as pq
        return pq.read_table(self.path(index, 'parquet'), schema=schema)

    def read_curves(self, index: int) -> dict[str, Any]:
        with np.load(self.path(index, 'npz')) as npz:
            return {name: npz[name] for name in npz.files}

    def remove(self) -> None:
        shutil.rmtree(self.dir, ignore_errors=True)


class _Assembler:
    """Collects finished chunks in any order: adds their curve sums at once and appends their
    rows to the result files as soon as every earlier chunk is there (rows stay in task order;
    a chunk that arrives early waits in DIR/parts, not in memory)."""

    def __init__(self, plan: SweepPlan, writer: _ResultWriter, parts: _Parts) -> None:
        self.writer, self.parts = writer, parts
        shape = (len(plan.combinations), plan.episodes)
        self.sums = {k: np.zeros(shape, dtype=np.int64) for k in ('steps', 'helped', 'reached')}
        self.counts = np.zeros(shape[0], dtype=np.int64)
        self.agent_steps = 0
        self.ready: set[int] = set()
        self.next = 0

    def add(self, index: int, curves: Mapping[str, Any], table=None) -> None:
        first = int(curves['first_combo'])
        k = len(curves['counts'])
        for name, total in self.sums.items():
            total[first:first + k] += curves[name]
        self.counts[first:first + k] += curves['counts']
        self.agent_steps += int(curves['agent_steps'])
        self.ready.add(index)
        while self.next in self.ready:
            if index == self.next and table is not None:
                rows = table
            else:
                rows = self.parts.read_rows(self.next, self.writer.schema)
            self.writer.write(rows)
            self.ready.discard(self.next)
            self.next += 1


def _write_curves(path: str, plan: SweepPlan, sums: Mapping[str, np.ndarray],
                  counts: np.ndarray) -> None:
    """Mean learning curves per combination, with NaN for the parameters a method lacks."""
    combos = plan.combinations
    n = np.maximum(counts, 1)[:, None]

    def num(name: str) -> np.ndarray:
        return np.array([math.nan if getattr(c, name) is None else getattr(c, name)
                         for c in combos], dtype=np.float64)

    tmp = path + '.partial.npz'
    np.savez_compressed(
        tmp,
        method=np.array([c.method for c in combos]), world=np.array([c.world for c in combos]),
        view=np.array([c.view or '' for c in combos]),
        tau=num('tau'), lam=num('lam'), omega=num('omega'), psi=num('psi'), beta=num('beta'),
        sessions=counts.astype(np.int64),
        steps_mean=sums['steps'] / n, helped_mean=sums['helped'] / n,
        reached_mean=sums['reached'] / n)
    os.replace(tmp, path)


@dataclass
class SweepSummary:
    """What a sweep did, as written to run.json."""

    out_dir: str
    engine: str
    combinations: int
    sessions: int
    agent_steps: int
    run_seconds: float
    report_seconds: float = 0.0
    chunks: int = 0
    chunk_size: int = 0
    chunks_resumed: int = 0
    """Chunks found finished in DIR/parts and not run again (--resume)."""
    computed_steps: int = 0
    """Agent steps computed by this run (agent_steps less those of the resumed chunks)."""
    scheduler: str = ''
    """The Dask scheduler's address; empty for the local path."""

    @property
    def steps_per_second(self) -> float:
        return self.computed_steps / self.run_seconds if self.run_seconds > 0 else math.nan


def _prepare_parts(plan: SweepPlan, out_dir: str, engine: str, chunk: int | None,
                   resume: bool, force: bool) -> tuple[_Parts, int]:
    """Check the output directory and open the parts store; it and the chunk size."""
    if resume and force:
        raise ConfigError('resume', '--resume continues an interrupted sweep, --force starts '
                          'it over: give one of them')
    if os.path.exists(out_dir) and not os.path.isdir(out_dir):
        raise ConfigError('out', f'{out_dir} exists and is not a directory')
    os.makedirs(out_dir, exist_ok=True)
    parts = _Parts(out_dir)
    if not force and os.path.exists(os.path.join(out_dir, 'sessions.parquet')):
        if resume:
            raise ConfigError('resume', f'{out_dir} already holds a finished sweep '
                              '(sessions.parquet), nothing to resume; use --force to run it '
                              'again')
        raise ConfigError('out', f'{out_dir} already holds sessions.parquet; use --force to '
                          'overwrite it')
    if force:
        # Starting over: an interrupted forced run must not leave the old result looking
        # complete next to the new run's parts.
        for name in ('sessions.parquet', 'sessions.csv', 'curves.npz'):
            path = os.path.join(out_dir, name)
            if os.path.exists(path):
                os.remove(path)
    old = None if force else parts.read_manifest()
    if old is not None and not resume:
        done = len([n for n in os.listdir(parts.dir) if n.endswith('.parquet')])
        if done:
            raise ConfigError('out', f'{out_dir} holds an interrupted sweep ({done} of '
                              f'{old.get("chunks", "?")} chunks finished); use --resume to '
                              'continue it or --force to start over')
        old = None  # stopped before its first chunk: nothing to keep
    size = chunk or (old or {}).get('chunk') or sessions_per_batch(
        plan.episodes, 4096 if engine == 'numba' else 32)
    manifest = {'format': PARTS_FORMAT, 'fingerprint': plan_fingerprint(plan), 'chunk': size,
                'chunks': len(plan_chunks(plan, size)), 'sessions': plan.n_sessions,
                'engine': engine}
    if old is not None:
        for key, what in (('format', 'the parts format'), ('fingerprint', 'the sweep'),
                          ('chunk', 'the chunk size'), ('engine', 'the engine')):
            if old.get(key) != manifest[key]:
                mine = f' ({manifest[key]})' if key in ('chunk', 'engine') else ''
                theirs = f' ({old.get(key)})' if key in ('chunk', 'engine') else ''
                raise ConfigError('resume', f'{what}{mine} differs from the interrupted '
                                  f'run\'s{theirs} in {parts.dir}; use --force to start over')
    else:
        parts.start(manifest)
    return parts, size


def run_sweep(plan: SweepPlan, out_dir: str, engine: str = 'numba', chunk: int | None = None,
              progress: bool = True, report: bool = True, force: bool = False,
              scheduler: str | None = None, resume: bool = False) -> SweepSummary:
    """Run every session of ``plan`` and write the result files (module docstring).

    ``scheduler`` (a Dask scheduler address such as ``tcp://host:8786``) runs the chunks on
    that cluster instead of in this process; ``resume`` continues the interrupted sweep in
    ``out_dir``, running only the chunks it had not finished.
    """
    check_engine(engine)
    if chunk is not None:
        check_value('chunk', chunk, count_meta(
            f'Sessions per batch (at most {BATCH_CELLS} session-episodes).', 1,
            sessions_per_batch(plan.episodes, BATCH_CELLS)))
    parts, size = _prepare_parts(plan, out_dir, engine, chunk, resume, force)
    bounds = plan_chunks(plan, size)
    done = parts.finished(bounds)
    from tqdm import tqdm

    writer = _ResultWriter(out_dir, plan)
    assembler = _Assembler(plan, writer, parts)
    ok = False
    start = time.perf_counter()
    bar = tqdm(total=plan.n_sessions, unit='session', disable=not progress, file=sys.stderr,
               dynamic_ncols=True, desc='sweep')
    computed = [0]

    def deliver(index: int, res: ChunkResult) -> None:
        """A chunk has been computed (here or on a worker): store it, then assemble it."""
        table = writer.table(res)
        parts.write(index, table, res)
        curves = {'first_combo': res.first_combo, 'counts': res.counts, 'steps': res.steps,
                  'helped': res.helped, 'reached': res.reached,
                  'agent_steps': res.agent_steps}
        assembler.add(index, curves, table)
        computed[0] += res.agent_steps
        bar.update(res.stop - res.start)
        elapsed = time.perf_counter() - start
        bar.set_postfix_str(f'{computed[0] / max(elapsed, 1e-9) / 1e6:.2f} M steps/s')

    try:
        for i in sorted(done):
            assembler.add(i, parts.read_curves(i))
            bar.update(bounds[i][1] - bounds[i][0])
        todo = [i for i in range(len(bounds)) if i not in done]
        if scheduler:
            _run_on_dask(scheduler, plan, bounds, todo, engine, deliver)
        else:
            for i in todo:
                deliver(i, compute_chunk(plan, bounds[i][0], bounds[i][1], engine))
        if assembler.next != len(bounds):
            raise RuntimeError(f'sweep: {assembler.next} of {len(bounds)} chunks assembled')
        ok = True
    finally:
        bar.close()
        if not ok:
            writer.close(commit=False)
    run_seconds = time.perf_counter() - start
    _write_curves(os.path.join(out_dir, 'curves.npz'), plan, assembler.sums, assembler.counts)
    writer.close(commit=True)
    parts.remove()
    summary = SweepSummary(out_dir=out_dir, engine=engine, combinations=len(plan.combinations),
                           sessions=plan.n_sessions, agent_steps=assembler.agent_steps,
                           run_seconds=run_seconds, chunks=len(bounds), chunk_size=size,
                           chunks_resumed=len(done), computed_steps=computed[0],
                           scheduler=scheduler or '')
    _write_run_json(plan, summary)
    if plan.source and os.path.isfile(plan.source):
        try:
            shutil.copyfile(plan.source, os.path.join(out_dir, 'sweep.yaml'))
        except shutil.SameFileError:
            pass  # the sweep was run from DIR/sweep.yaml itself
    if report:
        t0 = time.perf_counter()
        from ccrl_ros.analysis import tables
        tables.write_report(out_dir)
        summary.report_seconds = time.perf_counter() - t0
        _write_run_json(plan, summary)
    return summary


CONNECT_TIMEOUT = 30.0
"""Seconds to wait for the Dask scheduler."""
WORKER_WAIT = 600.0
"""Seconds to wait for the first worker of a cluster that has none yet."""


def _run_on_dask(scheduler: str, plan: SweepPlan, bounds: Sequence[tuple[int, int]],
                 todo: Sequence[int], engine: str, deliver) -> None:
    """Run the chunks ``todo`` on a Dask cluster, handing each result to ``deliver`` as it
    arrives. At most two chunks per worker thread are in flight (results do not pile up on
    the workers); the plan is sent to the cluster once. Closing the client on an error or
    Ctrl-C cancels the chunks still running."""
    try:
        import distributed
    except ImportError:
        raise ConfigError('scheduler', 'the Dask path needs the distributed package: pip '
                          'install distributed') from None
    try:
        client = distributed.Client(scheduler, timeout=CONNECT_TIMEOUT, set_as_default=False)
    except (OSError, TimeoutError, ValueError, TypeError) as err:
        reason = str(err).split('\n')[0] or type(err).__name__
        raise ConfigError('scheduler', f'cannot connect to {scheduler!r}: {reason}') from None
    try:
        digests = {w: world_digest(w) for w in sorted({c.world for c in plan.combinations})}
        if not client.nthreads():
            print(f'ccrl sweep: waiting for a worker to join {scheduler}', file=sys.stderr)
            try:
                client.wait_for_workers(1, timeout=WORKER_WAIT)
            except TimeoutError:
                raise ConfigError('scheduler', f'no worker joined {scheduler} within '
                                  f'{WORKER_WAIT:g} s') from None
        # On every worker (a copy survives a worker that leaves); later ones fetch a copy.
        plan_future = client.scatter(plan, hash=False, broadcast=True)
        token = uuid.uuid4().hex[:12]
        queue = iter(todo)
        running = distributed.as_completed(loop=client.loop)
        index: dict[str, int] = {}

        def window() -> int:
            return max(4, 2 * sum(client.nthreads().values()))

        def fill() -> None:
            limit = window()
            while len(index) < limit:
                i = next(queue, None)
                if i is None:
                    return
                future = client.submit(compute_chunk, plan_future, bounds[i][0], bounds[i][1],
                                       engine, digests, key=f'ccrl-chunk-{i}-{token}')
                index[future.key] = i
                running.add(future)

        fill()
        for future in running:
            i = index.pop(future.key)
            try:
                res = future.result()
            except ModuleNotFoundError as err:
                raise ConfigError('scheduler', f'a worker cannot import {err.name}: install '
                                  'ccrl_ros on every worker') from None
            future.release()
            deliver(i, res)
            fill()
    finally:
        client.close()


def _write_run_json(plan: SweepPlan, summary: SweepSummary) -> None:
    info = {
        'sweep': plan.mapping, 'source': plan.source, 'engine': summary.engine,
        'combinations': summary.combinations, 'sessions': summary.sessions,
        'agent_steps': summary.agent_steps, 'run_seconds': round(summary.run_seconds, 3),
        'steps_per_second': round(summary.steps_per_second),
        'report_seconds': round(summary.report_seconds, 3),
        'chunks': summary.chunks, 'chunk_size': summary.chunk_size,
        'chunks_resumed': summary.chunks_resumed, 'scheduler': summary.scheduler,
    }
    with open(os.path.join(summary.out_dir, 'run.json'), 'w', encoding='utf-8') as fh:
        json.dump(info, fh, indent=2)
        fh.write('\n')


# --- command line ----------------------------------------------------------------------------

def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments of ``ccrl sweep``."""
    parser.add_argument('config', metavar='CONFIG.yaml', help='the sweep file (see '
                        'config/sweeps/*.yaml)')
    parser.add_argument('--out', metavar='DIR',
                        help='directory for sessions.parquet/.csv, curves.npz, tables, plots '
                        '(required unless --dry-run)')
    parser.add_argument('--engine', choices=ENGINES, default='numba',
                        help='numba (compiled, default) or reference (the readable core loop, '
                        'slow)')
    parser.add_argument('--chunk', type=int, default=None, metavar='N',
                        help='sessions per batch (default 4096 numba, 32 reference; a resumed '
                        'sweep keeps its own)')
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
    parser = argparse.ArgumentParser(prog='ccrl sweep', description=__doc__.split('\n')[0])
    add_arguments(parser)
    return run_cli(parser.parse_args(argv))


if __name__ == '__main__':
    sys.exit(main())
