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

Sweep file keys (every grid key takes one value or a list of values):

    methods       autonomous, ccrl, ia, combined (required)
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
  the progress bar moves).
* Result files are written under temporary names and renamed at the end, so a sweep that was
  interrupted never leaves a ``sessions.parquet`` that looks complete. An existing result is
  not overwritten without ``--force``: a paper-size sweep takes an hour.
"""
from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import json
import math
import os
import shutil
import sys
import time
from dataclasses import dataclass
from typing import Any, Iterator, Mapping, Sequence

import numpy as np
import yaml

from ccrl_ros.config import (METHODS, AdvisorConfig, EnvConfig, LearnerConfig, MethodConfig,
                             SessionConfig, check_value, describe_range,
                             paper_beta)
from ccrl_ros.core import rng
from ccrl_ros.core.selftests import MODE_GUIDED
from ccrl_ros.core.world import load_world
from ccrl_ros.engine.batch import ENGINES, BatchResult, run_batch
from ccrl_ros.errors import CcrlError, ConfigError

GRID_KEYS = ('methods', 'worlds', 'views', 'tau', 'lam', 'omega', 'psi', 'beta')
SCALAR_KEYS = ('replications', 'sessions', 'episodes', 'seed', 'sp_definition', 'description')
OVERRIDE_KEYS = {'env': EnvConfig, 'learner': LearnerConfig, 'advisor': AdvisorConfig,
                 'method': MethodConfig}
ALL_KEYS = GRID_KEYS + SCALAR_KEYS + tuple(OVERRIDE_KEYS)

PARAMS = ('tau', 'lam', 'omega', 'psi')
"""The collaboration parameters, in the order of the combination columns."""
USES: dict[str, tuple[str, ...]] = {
    'autonomous': (),
    'ccrl': ('tau', 'lam', 'omega'),
    'ia': ('tau', 'psi'),
    'combined': ('tau', 'lam', 'omega', 'psi'),
}
"""Which collaboration parameters each method uses (and the sweep therefore expands)."""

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


def _count(doc: str, lo: int, hi: int) -> dict[str, Any]:
    """Metadata in the format of ccrl_ros.config for a sweep-only integer."""
    return {'doc': doc, 'kind': 'int', 'lo': lo, 'hi': hi, 'lo_open': False, 'hi_open': False,
            'inf_ok': False}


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
    'replications': _count('Replications per combination (paper: 5).', 1, 100000),
    'sessions': _count('Sessions per replication (paper: 100).', 1, 10000000),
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


class _UniqueKeyLoader(yaml.SafeLoader):
    """A safe loader that refuses duplicate mapping keys (PyYAML keeps the last silently)."""


def _construct_mapping(loader: yaml.SafeLoader, node: yaml.MappingNode) -> dict:
    seen: set = set()
    for key_node, _value in node.value:
        key = loader.construct_object(key_node)
        if key in seen:
            raise ConfigError(str(key), f'duplicate key at line {key_node.start_mark.line + 1}')
        seen.add(key)
    return loader.construct_mapping(node)


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG,
                                 _construct_mapping)


def read_sweep_file(path: str) -> dict[str, Any]:
    """The mapping of a sweep file; ConfigError (one line) when unreadable or malformed."""
    try:
        with open(path, encoding='utf-8') as fh:
            data = yaml.load(fh, Loader=_UniqueKeyLoader)  # noqa: S506 (a SafeLoader)
    except FileNotFoundError:
        raise ConfigError('sweep', f'no sweep file at {path}') from None
    except IsADirectoryError:
        raise ConfigError('sweep', f'{path} is a directory, expected a YAML file') from None
    except ConfigError as err:
        raise ConfigError(err.field, str(err).split(': ', 1)[-1], path) from None
    except yaml.YAMLError as err:
        mark = getattr(err, 'problem_mark', None)
        where = f' at line {mark.line + 1}, column {mark.column + 1}' if mark else ''
        problem = getattr(err, 'problem', None) or str(err).replace('\n', ' ')
        raise ConfigError('sweep', f'malformed YAML{where}: {problem}', path) from None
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
    for i, item in enumerate(items):
        name = f'{key}[{i}]' if isinstance(raw, list) else key
        value = check_value(name, item, meta, source)
        if value in out:
            raise ConfigError(name, f'duplicate value {item!r}', source)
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


def parse_sweep(data: Mapping[str, Any], source: str = '') -> SweepPlan:
    """Validate a sweep mapping and expand its grid; ConfigError names the first bad key."""
    if not isinstance(data, Mapping):
        raise ConfigError('sweep', 'expected a mapping of ' + ', '.join(ALL_KEYS), source)
    for key in data:
        if key not in ALL_KEYS:
            raise ConfigError(str(key), 'unknown key, allowed: ' + ', '.join(ALL_KEYS), source)
    if 'methods' not in data:
        raise ConfigError('methods', 'missing, allowed a list of ' + ', '.join(METHODS), source)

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
    """The measure columns of every session of a batch.

    They repeat the properties of :class:`ccrl_ros.core.session.SessionResult` on the batch
    arrays (and are tested against them): hs = steps executed on advice; ar = episodes in
    guided mode, or for IA (which asks per step) the episodes with at least one request;
    sp_final = the last episode reached the goal in the optimal number of steps; sp_greedy =
    the final greedy path is optimal; sp = whichever the session's sp_definition names.
    """
    optimal = res.optimal_length
    sp_final = res.reached[:, -1] & (res.steps[:, -1] == optimal)
    sp_greedy = res.greedy_length == optimal
    is_ia = np.array([c.method.method == 'ia' for c in res.configs])
    guided = (res.mode == MODE_GUIDED).sum(axis=1)
    asked = (res.requests > 0).sum(axis=1)
    greedy_def = np.array([c.sp_definition == 'greedy' for c in res.configs])
    return {
        'sp': np.where(greedy_def, sp_greedy, sp_final),
        'sp_final': sp_final,
        'sp_greedy': sp_greedy,
        'hs': res.helped.sum(axis=1, dtype=np.int64).astype(np.int32),
        'ar': np.where(is_ia, asked, guided).astype(np.int32),
        'requests': res.requests.sum(axis=1, dtype=np.int64).astype(np.int32),
        'final_steps': res.steps[:, -1].astype(np.int32),
        'greedy_length': res.greedy_length.astype(np.int32),
        'rejected_at': res.rejected_at.astype(np.int32),
        'converged_at': res.converged_at.astype(np.int32),
    }


# --- writing ---------------------------------------------------------------------------------

def _schema():
    import pyarrow as pa
    f64, i32 = pa.float64(), pa.int32()
    types = {'method': pa.string(), 'world': pa.string(), 'view': pa.string(), 'tau': f64,
             'lam': f64, 'omega': f64, 'psi': f64, 'beta': f64, 'replication': i32,
             'session': i32, 'seed': pa.int64(), 'sp': pa.bool_(), 'sp_final': pa.bool_(),
             'sp_greedy': pa.bool_()}
    return pa.schema([(name, types.get(name, i32)) for name in SESSION_COLUMNS])


class _ResultWriter:
    """Streams session rows to Parquet and CSV under temporary names; renamed on close."""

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
        combos = plan.combinations
        self.combo_cols = {
            'method': np.array([c.method for c in combos], dtype=object),
            'world': np.array([c.world for c in combos], dtype=object),
            'view': np.array([c.view for c in combos], dtype=object),
        }
        for name in ('tau', 'lam', 'omega', 'psi', 'beta'):
            self.combo_cols[name] = np.array([getattr(c, name) for c in combos], dtype=object)

    def write(self, combo: np.ndarray, rep: np.ndarray, sess: np.ndarray, seeds: np.ndarray,
              measures: Mapping[str, np.ndarray]) -> None:
        import pyarrow as pa
        columns: dict[str, Any] = {}
        for name in COMBO_COLUMNS:
            columns[name] = pa.array(self.combo_cols[name][combo].tolist(),
                                     type=self.schema.field(name).type)
        columns['replication'] = rep.astype(np.int32)
        columns['session'] = sess.astype(np.int32)
        columns['seed'] = seeds.astype(np.int64)
        columns.update(measures)
        table = pa.table(columns, schema=self.schema)
        self.parquet.write_table(table)
        self.csv.write_table(table)

    def close(self, commit: bool) -> None:
        self.parquet.close()
        self.csv.close()
        self.csv_file.close()
        for ext, tmp in self.tmp.items():
            if commit:
                os.replace(tmp, self.paths[ext])
            elif os.path.exists(tmp):
                os.remove(tmp)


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

    @property
    def steps_per_second(self) -> float:
        return self.agent_steps / self.run_seconds if self.run_seconds > 0 else math.nan


def _chunks(plan: SweepPlan, size: int) -> Iterator[np.ndarray]:
    """Task index arrays [n, 3] (combination, replication, session), never mixing worlds."""
    buf: list[tuple[int, int, int]] = []
    world = None
    for task in plan.tasks():
        w = plan.combinations[task[0]].world
        if buf and (len(buf) >= size or w != world):
            yield np.array(buf, dtype=np.int64)
            buf = []
        world = w
        buf.append(task)
    if buf:
        yield np.array(buf, dtype=np.int64)


def run_sweep(plan: SweepPlan, out_dir: str, engine: str = 'numba', chunk: int | None = None,
              progress: bool = True, report: bool = True, force: bool = False) -> SweepSummary:
    """Run every session of ``plan`` and write the result files (module docstring)."""
    check_engine(engine)
    if chunk is not None and chunk < 1:
        raise ConfigError('chunk', f'got {chunk!r}, allowed an integer in [1, inf)')
    size = chunk or (4096 if engine == 'numba' else 32)
    if os.path.exists(out_dir) and not os.path.isdir(out_dir):
        raise ConfigError('out', f'{out_dir} exists and is not a directory')
    os.makedirs(out_dir, exist_ok=True)
    if not force and os.path.exists(os.path.join(out_dir, 'sessions.parquet')):
        raise ConfigError('out', f'{out_dir} already holds sessions.parquet; use --force to '
                          'overwrite it')
    from tqdm import tqdm

    seeds = plan.seeds()
    n_combos, n_ep = len(plan.combinations), plan.episodes
    sums = {k: np.zeros((n_combos, n_ep), dtype=np.float64)
            for k in ('steps', 'helped', 'reached')}
    counts = np.zeros(n_combos, dtype=np.int64)
    agent_steps = 0
    writer = _ResultWriter(out_dir, plan)
    ok = False
    start = time.perf_counter()
    bar = tqdm(total=plan.n_sessions, unit='session', disable=not progress, file=sys.stderr,
               dynamic_ncols=True, desc='sweep')
    try:
        for tasks in _chunks(plan, size):
            combo, rep, sess = tasks[:, 0], tasks[:, 1], tasks[:, 2]
            chunk_seeds = seeds[rep, sess]
            configs = [plan.combinations[c].session_config(plan.base, int(s))
                       for c, s in zip(combo.tolist(), chunk_seeds.tolist())]
            res = run_batch(configs, engine=engine)
            writer.write(combo, rep, sess, chunk_seeds, session_measures(res))
            np.add.at(sums['steps'], combo, res.steps)
            np.add.at(sums['helped'], combo, res.helped)
            np.add.at(sums['reached'], combo, res.reached)
            np.add.at(counts, combo, 1)
            agent_steps += int(res.steps.sum(dtype=np.int64))
            bar.update(len(tasks))
            elapsed = time.perf_counter() - start
            bar.set_postfix_str(f'{agent_steps / max(elapsed, 1e-9) / 1e6:.2f} M steps/s')
        ok = True
    finally:
        bar.close()
        writer.close(commit=ok)
    run_seconds = time.perf_counter() - start
    _write_curves(os.path.join(out_dir, 'curves.npz'), plan, sums, counts)
    summary = SweepSummary(out_dir=out_dir, engine=engine, combinations=n_combos,
                           sessions=plan.n_sessions, agent_steps=agent_steps,
                           run_seconds=run_seconds)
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


def _write_run_json(plan: SweepPlan, summary: SweepSummary) -> None:
    info = {
        'sweep': plan.mapping, 'source': plan.source, 'engine': summary.engine,
        'combinations': summary.combinations, 'sessions': summary.sessions,
        'agent_steps': summary.agent_steps, 'run_seconds': round(summary.run_seconds, 3),
        'steps_per_second': round(summary.steps_per_second),
        'report_seconds': round(summary.report_seconds, 3),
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
                        help='sessions per batch (default 4096 numba, 32 reference)')
    parser.add_argument('--force', action='store_true', help='overwrite an existing result')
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
                            force=args.force)
    except CcrlError as err:
        print(f'ccrl sweep: error: {err}', file=sys.stderr)
        return 2
    print(f'{summary.sessions} sessions ({summary.combinations} combinations), '
          f'{summary.agent_steps / 1e6:.1f} M agent steps in {summary.run_seconds:.1f} s '
          f'({summary.steps_per_second / 1e6:.2f} M steps/s, engine {summary.engine}); '
          f'report {summary.report_seconds:.1f} s; results in {summary.out_dir}')
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='ccrl sweep', description=__doc__.split('\n')[0])
    add_arguments(parser)
    return run_cli(parser.parse_args(argv))


if __name__ == '__main__':
    sys.exit(main())
