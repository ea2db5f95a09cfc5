"""Sweep plans: a sweep file (YAML) -> a validated grid of combinations -> chunks.

:func:`load_sweep` reads and validates a sweep file (every value against the config fields'
own metadata) and expands its grid (methods x parameters, or named ``variants`` x
``advisors``) into a :class:`SweepPlan`; :func:`count_combinations`
sizes it by arithmetic first; :func:`plan_chunks` cuts its sessions into chunks that never mix
worlds. The sweep file's keys and the choices behind them: ``docs/sweeps.md``.
"""
from __future__ import annotations

import dataclasses
import hashlib
import importlib.util
import json
import math
import re
from dataclasses import dataclass
from typing import Any, Iterator, Mapping, Sequence

import numpy as np

from ccrl_ros.config import (ALL_METHODS, MAX_ADVISORS, METHODS, AdvisorConfig,  # noqa: F401
                             EnvConfig, LearnerConfig, MethodConfig, SessionConfig,
                             check_value, count_meta, describe_range, paper_beta)
from ccrl_ros.core import measures as core_measures
from ccrl_ros.core import rng
from ccrl_ros.records import methods
from ccrl_ros.core.world import load_world
from ccrl_ros.engine.batch import ENGINES
from ccrl_ros.errors import ConfigError, short_repr
from ccrl_ros.fields import check_keys, check_values
from ccrl_ros.yaml_input import read_yaml

GRID_KEYS = ('methods', 'worlds', 'views', 'tau', 'lam', 'omega', 'psi', 'beta')
SCALAR_KEYS = ('replications', 'sessions', 'episodes', 'seed', 'sp_definition', 'description')
OVERRIDE_KEYS: dict[str, Any] = {'env': EnvConfig, 'learner': LearnerConfig,
                                 'advisor': AdvisorConfig, 'method': MethodConfig}
VARIANT_KEYS = ('variants', 'advisors')
"""Named method variants and advisor settings, instead of the grid's methods and skills."""
ALL_KEYS = GRID_KEYS + SCALAR_KEYS + tuple(OVERRIDE_KEYS) + VARIANT_KEYS
VARIANT_ENTRY_KEYS = ('label', 'method', 'grid', 'same')
"""The keys of one entry of ``variants``."""

PARAMS = methods.PARAMS
"""The collaboration parameters, in the order of the combination columns."""
USES: dict[str, tuple[str, ...]] = {m.name: m.uses for m in methods.ALL}
"""Which collaboration parameters each method uses (``Method.uses``; the sweep expands
them)."""

# Fields the grid sets: an override of one of them would contradict the grid.
SWEPT_FIELDS = {'learner': ('beta',), 'advisor': ('tau', 'view'),
                'method': ('method', 'lam', 'omega', 'psi')}

COMBO_COLUMNS = ('method', 'world', 'view', 'tau', 'lam', 'omega', 'psi', 'beta', 'variant',
                 'advisor')
ADVISOR_COLUMNS = tuple(f'{name}_a{k}' for k in range(MAX_ADVISORS)
                        for name in ('hs', 'refused', 'distrusted_at'))
"""Per advisor k of a session with several advisors (``SessionConfig.advisors``): helped
steps, refused at the end, first distrusted episode (empty for the other sessions)."""
INDEX_COLUMNS = ('replication', 'session', 'seed')
"""The columns that place a session in the sweep, after the combination's."""


def session_columns() -> tuple[str, ...]:
    """The columns of sessions.csv / sessions.parquet, in order (``docs/sweeps.md``): the
    combination, the index, the stored measures of the table (``core.measures``), then
    :data:`ADVISOR_COLUMNS`."""
    return (COMBO_COLUMNS + INDEX_COLUMNS + tuple(m.name for m in core_measures.stored())
            + ADVISOR_COLUMNS)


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
    variant: str | None = None
    """The label of its entry of ``variants`` (None: the classic grid)."""
    advisor: str | None = None
    """The label of its entry of ``advisors`` (None: the classic grid or a ``tau`` value)."""
    method_fields: tuple[tuple[str, Any], ...] = ()
    """A variant's MethodConfig fields (over the file's ``method`` override)."""
    advisor_fields: tuple[tuple[str, Any], ...] = ()
    """A variant's AdvisorConfig fields of its one advisor (over the ``advisor`` override)."""
    team: tuple[tuple[tuple[str, Any], ...], ...] = ()
    """A variant's several advisors (``SessionConfig.advisors``), each as AdvisorConfig
    fields over the ``advisor`` override; empty: one advisor."""

    def session_config(self, base: SessionConfig, seed: int) -> SessionConfig:
        """The session of this combination with ``seed``; unused fields keep ``base``'s."""
        if self.variant is not None:
            return self._variant_config(base, seed)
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

    def _variant_config(self, base: SessionConfig, seed: int) -> SessionConfig:
        method = dataclasses.replace(base.method, **dict(self.method_fields))
        learner = dataclasses.replace(base.learner, beta=self.beta)
        if self.team:
            advisors = tuple(dataclasses.replace(base.advisor, **dict(a)) for a in self.team)
            return base.replace(world=self.world, seed=seed, advisors=advisors,
                                learner=learner, method=method)
        advisor = base.advisor
        if self.view is not None:
            advisor = dataclasses.replace(advisor, view=self.view)
        advisor = dataclasses.replace(advisor, **dict(self.advisor_fields))
        return base.replace(world=self.world, seed=seed, advisor=advisor, learner=learner,
                            method=method)

    def label(self) -> str:
        if self.variant is not None:
            parts = [self.variant, f'world {self.world}']
            if self.view is not None:
                parts.append(f'{self.view} view')
            if self.advisor is not None:
                parts.append(f'advisor {self.advisor}')
            elif self.tau is not None:
                parts.append(f'tau={self.tau:g}')
            return ', '.join(parts + [f'beta={self.beta:g}'])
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
                out[w] = check_values(f'beta.{w}', given[w], FIELD_META['beta'], source)
        return out
    if isinstance(raw, str):
        allowed = describe_range(FIELD_META['beta'])
        raise ConfigError('beta', f'got {raw!r}, allowed paper, {allowed}, a list of those or '
                          'a mapping world -> beta', source)
    values = check_values('beta', raw, FIELD_META['beta'], source)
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
    _check_totals(count_combinations(grid, betas), scalars, source)


def _check_totals(combos: int, scalars: Mapping[str, Any], source: str) -> None:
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


GRID_DEFAULTS: dict[str, Any] = {
    'worlds': 'I', 'views': 'full', 'tau': AdvisorConfig.tau, 'lam': MethodConfig.lam,
    'omega': MethodConfig.omega, 'psi': MethodConfig.psi}
"""The value of a grid key the file leaves out (``methods`` has none: it is required)."""
SCALAR_DEFAULTS: dict[str, Any] = {
    'replications': 5, 'sessions': 100, 'episodes': 200, 'seed': 0,
    'sp_definition': SessionConfig.sp_definition, 'description': ''}
"""The value of a scalar key the file leaves out."""
EXCLUSIVE: tuple[tuple[str, str], ...] = (
    ('methods', 'variants'), ('lam', 'variants'), ('omega', 'variants'), ('psi', 'variants'),
    ('tau', 'advisors'))
"""Keys a sweep with ``variants`` (and ``advisors``) may not give: a variant sets its
method's fields, an advisor setting its tau."""
SWEPT_BY = {'method': 'methods', 'view': 'views'}
"""The top-level key of a swept override field whose name differs from it."""


def parse_sweep(data: Mapping[str, Any], source: str = '') -> SweepPlan:
    """Validate a sweep mapping and expand its grid; ConfigError names the first bad key.

    Every key is read by its field (:data:`FIELD_META`, through :mod:`ccrl_ros.fields`), with
    the defaults :data:`GRID_DEFAULTS` and :data:`SCALAR_DEFAULTS`; the form rules (which
    keys go together) are :func:`_check_form`'s."""
    data = check_keys(data, ALL_KEYS, 'sweep', source)
    with_variants = _check_form(data, source)
    grid = {key: check_values(key, data.get(key, GRID_DEFAULTS.get(key)), FIELD_META[key],
                              source) for key in _grid_keys(data)}
    _check_worlds(grid['worlds'], isinstance(data.get('worlds'), list), source)
    betas = _betas(data.get('beta', 'paper'), grid['worlds'], source)
    scalars = {key: check_value(key, data.get(key, default), FIELD_META[key], source)
               for key, default in SCALAR_DEFAULTS.items()}
    overrides = {key: _override(key, cls, data.get(key), with_variants, source)
                 for key, cls in OVERRIDE_KEYS.items()}
    base = SessionConfig(episodes=scalars['episodes'], sp_definition=scalars['sp_definition'],
                         **overrides)
    resolved: dict[str, Any] = {**grid, 'beta': betas, **scalars,
                                **{k: overrides[k].to_mapping() for k in OVERRIDE_KEYS}}
    if with_variants:
        combos = _variant_plan(data, grid, betas, scalars, base, resolved, source)
    else:
        _check_size(grid, betas, scalars, source)
        combos = _grid_combinations(grid, betas)
    return SweepPlan(combinations=tuple(combos), replications=scalars['replications'],
                     sessions=scalars['sessions'], seed=scalars['seed'], base=base,
                     mapping=_jsonable(resolved), source=source)


def _check_form(data: Mapping[str, Any], source: str) -> bool:
    """Refuse keys that do not go together (:data:`EXCLUSIVE`); whether it has variants."""
    if 'variants' in data:
        for key, other in EXCLUSIVE:
            if key in data and other in data:
                raise ConfigError(key, f'give {key} or {other}, not both (a variant sets its '
                                  "method's fields, an advisor setting its tau)", source)
        return True
    if 'advisors' in data:
        raise ConfigError('advisors', 'needs variants (the grid of methods takes its advisor '
                          'skills from tau)', source)
    if 'methods' not in data:
        raise ConfigError('methods', 'missing, allowed a list of ' + ', '.join(ALL_METHODS),
                          source)
    return False


def _grid_keys(data: Mapping[str, Any]) -> tuple[str, ...]:
    """The grid keys the sweep expands: beta aside (:func:`_betas`), and those its variants
    or advisor settings give instead (:data:`EXCLUSIVE`)."""
    instead = {key for key, other in EXCLUSIVE if other in data}
    return tuple(k for k in GRID_KEYS if k != 'beta' and k not in instead)


def _check_worlds(worlds: Sequence[str], listed: bool, source: str) -> None:
    """Refuse a world that cannot be loaded, named as the ``worlds`` entry."""
    for i, world in enumerate(worlds):
        try:
            load_world(world)
        except ConfigError as err:
            raise ConfigError(f'worlds[{i}]' if listed else 'worlds',
                              str(err).split(': ', 1)[-1], source) from None


def _override(key: str, cls: Any, sub: Any, with_variants: bool, source: str) -> Any:
    """The config of an override section (``env``, ``learner``, ``advisor``, ``method``),
    refusing a field the grid sweeps (:data:`SWEPT_FIELDS`)."""
    if sub is None:
        return cls()
    if not isinstance(sub, dict):
        raise ConfigError(key, 'expected a mapping of ' + ', '.join(
            f.name for f in dataclasses.fields(cls)), source)
    for name in SWEPT_FIELDS.get(key, ()):
        if name in sub:
            top = 'variants' if with_variants and key == 'method' else SWEPT_BY.get(name, name)
            raise ConfigError(f'{key}.{name}', f'is swept: set it with the top-level {top} '
                              'key', source)
    return cls.from_mapping(sub, source, key + '.')


def _variant_plan(data: Mapping[str, Any], grid: Mapping[str, Sequence[Any]],
                  betas: Mapping[str, Sequence[float]], scalars: Mapping[str, Any],
                  base: SessionConfig, resolved: dict[str, Any],
                  source: str) -> list[Combination]:
    """The combinations of a sweep with ``variants`` (recorded in ``resolved``)."""
    variants = _variants(data['variants'], base.method, source)
    settings = (_advisor_settings(data['advisors'], base.advisor, source)
                if 'advisors' in data else
                [AdvisorSetting(None, (('tau', t),)) for t in grid['tau']])
    _check_variant_size(variants, settings, grid, betas, scalars, source)
    combos = _variant_combinations(variants, settings, grid, betas, base, source)
    resolved['variants'] = [v.to_mapping() for v in variants]
    if 'advisors' in data:
        resolved['advisors'] = [a.to_mapping() for a in settings]
    return combos


def _grid_combinations(grid: Mapping[str, Sequence[Any]],
                       betas: Mapping[str, Sequence[float]]) -> list[Combination]:
    """The classic grid: per method, worlds x views x beta x the parameters it uses."""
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
    return combos


# --- named variants and advisor settings -----------------------------------------------------

@dataclass(frozen=True)
class Variant:
    """One method variant of ``variants``: a label and MethodConfig fields (validated)."""

    label: str
    family: str
    """The entry's label as written (with its placeholders): the variants one entry's grid
    expanded to share it."""
    fields: tuple[tuple[str, Any], ...]

    @property
    def method(self) -> str:
        return str(dict(self.fields)['method'])

    def to_mapping(self) -> dict[str, Any]:
        return {'label': self.label, 'family': self.family, 'method': dict(self.fields)}


@dataclass(frozen=True)
class AdvisorSetting:
    """One entry of ``advisors``: one advisor's fields, or several advisors (``team``)."""

    label: str | None
    fields: tuple[tuple[str, Any], ...] = ()
    team: tuple[tuple[tuple[str, Any], ...], ...] = ()

    def to_mapping(self) -> dict[str, Any]:
        if self.team:
            return {'label': self.label, 'team': [dict(a) for a in self.team]}
        return {'label': self.label, **dict(self.fields)}


def _field_names(cls: type) -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(cls))


def _label(raw: Any, where: str, source: str) -> str:
    if not isinstance(raw, str) or not raw.strip():
        raise ConfigError(f'{where}.label', f'got {short_repr(raw)}, allowed a non-empty text '
                          'naming the entry', source)
    return raw


def _variants(raw: Any, base: MethodConfig, source: str) -> list[Variant]:
    """The entries of ``variants``, each ``grid`` expanded (product of its lists, in order)."""
    if not isinstance(raw, list) or not raw:
        raise ConfigError('variants', 'expected a non-empty list of mappings of '
                          + ', '.join(VARIANT_ENTRY_KEYS), source)
    names = _field_names(MethodConfig)
    out: list[Variant] = []
    seen: set[str] = set()
    for i, entry in enumerate(raw):
        where = f'variants[{i}]'
        check_keys(entry, VARIANT_ENTRY_KEYS, where, source, where + '.')
        label = _label(entry.get('label'), where, source)
        fixed = entry.get('method')
        if not isinstance(fixed, dict) or 'method' not in fixed:
            raise ConfigError(f'{where}.method', 'expected a mapping of MethodConfig fields '
                              'with at least method: ' + ', '.join(ALL_METHODS), source)
        axes = _variant_grid(entry.get('grid', {}), fixed, names, where, source)
        same = _variant_same(entry.get('same', {}), fixed, axes, names, where, source)
        for values in _product([tuple(v) for v in axes.values()]):
            fields = {**fixed, **dict(zip(axes, values))}
            for dst, src in same.items():
                fields[dst] = fields[src]
            cfg = MethodConfig.from_mapping({**base.to_mapping(), **fields}, source,
                                            f'{where}.method.')
            checked = {k: getattr(cfg, k) for k in fields}
            try:
                text = label.format(**checked)
            except (KeyError, IndexError, ValueError) as err:
                raise ConfigError(f'{where}.label', f'cannot fill {short_repr(label)}: {err} '
                                  "(placeholders name the variant's method fields)",
                                  source) from None
            if text in seen:
                raise ConfigError(f'{where}.label', f'{short_repr(text)} names two variants: '
                                  'give each its own label ({field} placeholders for the '
                                  'grid fields)', source)
            seen.add(text)
            out.append(Variant(text, label, tuple(checked.items())))
    return out


def _variant_same(same: Any, fixed: Mapping[str, Any], axes: Mapping[str, Any],
                  names: Sequence[str], where: str, source: str) -> dict[str, str]:
    """A variant's ``same``: MethodConfig field -> the field (of method or grid) it copies."""
    if not isinstance(same, dict):
        raise ConfigError(f'{where}.same', 'expected a mapping field -> field whose value '
                          'it takes (e.g. trust_b: trust_a)', source)
    for dst, src in same.items():
        if dst not in names or src not in names:
            bad = dst if dst not in names else src
            raise ConfigError(f'{where}.same.{dst}', f'{bad!r} is not a MethodConfig '
                              'field, allowed: ' + ', '.join(names), source)
        if dst in fixed or dst in axes:
            raise ConfigError(f'{where}.same.{dst}', 'is also given in method or grid: '
                              'give it in one place', source)
        if src not in fixed and src not in axes:
            raise ConfigError(f'{where}.same.{dst}', f'takes {src}, which neither method '
                              'nor grid gives', source)
    return same


def _variant_grid(raw: Any, fixed: Mapping[str, Any], names: Sequence[str], where: str,
                  source: str) -> dict[str, list[Any]]:
    """A variant's ``grid``: MethodConfig field -> its values, each checked."""
    if not isinstance(raw, dict):
        raise ConfigError(f'{where}.grid', 'expected a mapping of MethodConfig fields -> '
                          'lists of values', source)
    out: dict[str, list[Any]] = {}
    count = 1
    check_keys(raw, names, f'{where}.grid', source, f'{where}.grid.')
    for name, values in raw.items():
        if name in fixed:
            raise ConfigError(f'{where}.grid.{name}', 'is also given in method: give it in '
                              'one place', source)
        out[name] = check_values(f'{where}.grid.{name}', values, _meta(MethodConfig, name),
                                 source)
        count *= len(out[name])
        if count > MAX_COMBINATIONS:
            raise ConfigError(f'{where}.grid', f'expands to more than {MAX_COMBINATIONS} '
                              'variants: give fewer values', source)
    return out


def _advisor_settings(raw: Any, base: AdvisorConfig, source: str) -> list[AdvisorSetting]:
    """The entries of ``advisors``: label and AdvisorConfig fields, or label and team."""
    if not isinstance(raw, list) or not raw:
        raise ConfigError('advisors', 'expected a non-empty list of mappings of label and '
                          'AdvisorConfig fields (or label and team: a list of those)', source)
    names = _field_names(AdvisorConfig)
    out: list[AdvisorSetting] = []
    seen: set[str] = set()
    for i, entry in enumerate(raw):
        where = f'advisors[{i}]'
        if not isinstance(entry, dict):
            raise ConfigError(where, 'expected a mapping of label and AdvisorConfig fields, '
                              'or of label and team', source)
        label = _label(entry.get('label'), where, source)
        if label in seen:
            raise ConfigError(f'{where}.label', f'{short_repr(label)} names two advisor '
                              'settings: give each its own', source)
        seen.add(label)
        fields = {k: v for k, v in entry.items() if k != 'label'}
        if 'team' in fields:
            team = fields.pop('team')
            if fields:
                raise ConfigError(f'{where}.{next(iter(fields))}', 'a team gives its fields '
                                  'per member: allowed label and team only', source)
            if not isinstance(team, list) or not 1 <= len(team) <= MAX_ADVISORS:
                raise ConfigError(f'{where}.team', 'expected a list of 1 to '
                                  f'{MAX_ADVISORS} mappings of AdvisorConfig fields', source)
            members = []
            for k, member in enumerate(team):
                if not isinstance(member, dict):
                    raise ConfigError(f'{where}.team[{k}]', 'expected a mapping of '
                                      'AdvisorConfig fields: ' + ', '.join(names), source)
                cfg = AdvisorConfig.from_mapping({**base.to_mapping(), **member}, source,
                                                 f'{where}.team[{k}].')
                members.append(tuple((n, getattr(cfg, n)) for n in member))
            out.append(AdvisorSetting(label, team=tuple(members)))
            continue
        if 'view' in fields:
            raise ConfigError(f'{where}.view', 'is swept: set it with the top-level views key '
                              "(a team's members give their own)", source)
        cfg = AdvisorConfig.from_mapping({**base.to_mapping(), **fields}, source, where + '.')
        out.append(AdvisorSetting(label, tuple((n, getattr(cfg, n)) for n in fields)))
    return out


def _check_variant_size(variants: Sequence[Variant], settings: Sequence[AdvisorSetting],
                        grid: Mapping[str, Sequence[Any]],
                        betas: Mapping[str, Sequence[float]], scalars: Mapping[str, Any],
                        source: str) -> None:
    """:func:`_check_size` for variants: per variant, worlds' betas x (its advisor
    settings, the single ones per view; one combination for a method without advisor)."""
    per_world = sum(len(betas[w]) for w in grid['worlds'])
    asking = sum(1 if s.team else len(grid['views']) for s in settings)
    combos = sum(per_world * (asking if USES[v.method] else 1) for v in variants)
    _check_totals(combos, scalars, source)


def _variant_combinations(variants: Sequence[Variant], settings: Sequence[AdvisorSetting],
                          grid: Mapping[str, Sequence[Any]],
                          betas: Mapping[str, Sequence[float]], base: SessionConfig,
                          source: str) -> list[Combination]:
    """World-major: per world, variant, advisor setting (a single advisor once per view, a
    team once) and beta; a method without advisor (autonomous) once per world and beta."""
    combos: list[Combination] = []
    for world in grid['worlds']:
        for i, v in enumerate(variants):
            uses = USES[v.method]
            cells: list[tuple[str | None, AdvisorSetting | None]] = []
            if not uses:
                cells = [(None, None)]
            else:
                for setting in settings:
                    cells += ([(None, setting)] if setting.team else
                              [(view, setting) for view in grid['views']])
            for view, s in cells:
                for beta in betas[world]:
                    c = Combination(
                        v.method, world, view, beta, variant=v.label,
                        advisor=None if s is None else s.label, method_fields=v.fields,
                        advisor_fields=() if s is None else s.fields,
                        team=() if s is None else s.team)
                    try:
                        cfg = c.session_config(base, 0)
                    except ConfigError as err:
                        where = f'variants[{i}]' + ('' if s is None or s.label is None
                                                    else f' with advisors {s.label!r}')
                        raise ConfigError(where, str(err), source) from None
                    tau = None if c.team or s is None else cfg.advisor.tau
                    combos.append(dataclasses.replace(
                        c, tau=tau if 'tau' in uses else None,
                        lam=cfg.method.lam if 'lam' in uses else None,
                        omega=cfg.method.omega if 'omega' in uses else None,
                        psi=cfg.method.psi if 'psi' in uses else None))
    return combos


def _product(axes: Sequence[tuple[Any, ...]]) -> list[tuple[Any, ...]]:
    """Every combination of the values of ``axes``, the last varying fastest."""
    out: list[tuple[Any, ...]] = [()]
    for values in axes:
        out = [p + (v,) for p in out for v in values]
    return out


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
    """Refuse an unknown engine, numba while its kernels are not installed, or fast without a
    C compiler, before work."""
    if engine not in ENGINES:
        raise ConfigError('engine', f'got {engine!r}, allowed one of {", ".join(ENGINES)}')
    if engine == 'fast':
        from ccrl_ros.engine import native
        native.compiler()
    if engine == 'numba' and importlib.util.find_spec('ccrl_ros.engine.kernels') is None:
        raise ConfigError('engine', 'the numba engine (ccrl_ros.engine.kernels) is not '
                          'available; use --engine reference')


SCHEDULER_PROTOCOLS = ('tcp', 'tls', 'ws', 'wss', 'ucx')
"""The Dask comm protocols an address may name (none: tcp)."""
_ADDRESS = re.compile(r'(?:(?P<proto>[a-z]+)://)?(?P<host>\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+)'
                      r':(?P<port>[0-9]{1,5})/?')


def check_scheduler(address: str) -> None:
    """Refuse a malformed Dask scheduler address at once, before any work (given to the Dask
    client, a malformed one fails and then hangs for a minute in its clean-up)."""
    m = _ADDRESS.fullmatch(address) if isinstance(address, str) else None
    if (m is None or (m['proto'] or 'tcp') not in SCHEDULER_PROTOCOLS
            or not 1 <= int(m['port']) <= 65535):
        raise ConfigError('scheduler', f'got {short_repr(address)}, allowed PROTOCOL://HOST:PORT '
                          f'with PROTOCOL one of {", ".join(SCHEDULER_PROTOCOLS)} (or HOST:PORT, '
                          'tcp), PORT in [1, 65535], e.g. tcp://127.0.0.1:8786')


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
