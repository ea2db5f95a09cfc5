"""The rule space of the fit: the choices the paper leaves open, as options on config fields.

A **dimension** is one open choice (``docs/choices.md`` names each); its **options** are the
alternatives to today's default, each a set of config-field changes (dotted names, e.g.
``learner.update``). A **rule set** takes at most one option per dimension; the empty rule set
is the default rules. ``sp`` (the SP definition) changes no session, only the measure, so a
rule set and its ``sp`` twin share one run (:func:`run_key`).

Some combinations are the same sessions under two names (``advised_update: q_learning`` with
the Q-learning learner is ``same``; ``collision_update`` is moot once collisions terminate;
``failed_cost`` matters only with them; ``convergence_sticky`` is moot without convergence):
:func:`run_key` normalises the effective config, so the search runs each distinct set of
sessions once.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any, Iterable, Mapping, Sequence

from ccrl_ros.config import SessionConfig


@dataclass(frozen=True, order=True)
class Option:
    """One alternative of a dimension: a name and the config changes it makes."""

    dimension: str
    name: str
    changes: tuple[tuple[str, Any], ...]

    @property
    def label(self) -> str:
        return f'{self.dimension}={self.name}'


def _opt(dimension: str, name: str, **changes: Any) -> Option:
    return Option(dimension, name, tuple(sorted((k.replace('__', '.'), v)
                                                for k, v in changes.items())))


SP_DIMENSION = 'sp'

DIMENSIONS: dict[str, tuple[Option, ...]] = {
    'collision_update': (_opt('collision_update', 'terminal', env__collision_update='terminal'),),
    'collision': (_opt('collision', 'terminate', env__collision='terminate'),
                  _opt('collision', 'terminate_steps', env__collision='terminate',
                       method__failed_cost='steps')),
    'wall': (_opt('wall', 'collide', env__wall='collide'),),
    'update': (_opt('update', 'sarsa', learner__update='sarsa'),),
    'advised': (_opt('advised', 'none', learner__advised_update='none'),
                _opt('advised', 'sarsa', learner__advised_update='sarsa'),
                _opt('advised', 'q_learning', learner__advised_update='q_learning')),
    'q_init': (_opt('q_init', 'optimistic', learner__q_init='optimistic',
                    learner__q_init_scale=1.5),
               _opt('q_init', 'pessimistic', learner__q_init='pessimistic',
                    learner__q_init_scale=1.0),
               _opt('q_init', 'noise', learner__q_init='noise', learner__q_init_scale=0.01)),
    'ia_width': (_opt('ia_width', 'tried', method__ia_width='tried'),),
    'mislead_reference': (_opt('mislead_reference', 'before_run',
                               method__mislead_reference='before_run'),),
    'mislead_compare': (_opt('mislead_compare', 'not_better',
                             method__mislead_compare='not_better'),),
    'mislead_needs_help': (_opt('mislead_needs_help', 'false',
                                method__mislead_needs_help=False),),
    'convergence': (_opt('convergence', 'literal', method__convergence='literal'),
                    _opt('convergence', 'off', method__convergence='off')),
    'convergence_sticky': (_opt('convergence_sticky', 'false',
                                method__convergence_sticky=False),),
    'warmup': (_opt('warmup', 'guided', method__warmup='guided'),),
    'fov': (_opt('fov', '0.5', env__fov_scale=0.5), _opt('fov', '1.5', env__fov_scale=1.5)),
    'gamma': (_opt('gamma', '0.8', learner__gamma=0.8), _opt('gamma', '0.95', learner__gamma=0.95),
              _opt('gamma', '0.99', learner__gamma=0.99)),
    'advisor_gamma': (_opt('advisor_gamma', '0.8', advisor__gamma=0.8),
                      _opt('advisor_gamma', '0.95', advisor__gamma=0.95),
                      _opt('advisor_gamma', '0.99', advisor__gamma=0.99)),
    'alpha': (_opt('alpha', '0.5', learner__alpha=0.5),),
    'temperature': (_opt('temperature', 'performed', learner__temperature_episode='performed'),),
    SP_DIMENSION: (_opt(SP_DIMENSION, 'greedy', sp_definition='greedy'),),
}
"""Every open choice searched, and its alternatives to the default (docs/choices.md)."""


@dataclass(frozen=True)
class RuleSet:
    """At most one option per dimension; the empty set is the default rules."""

    options: tuple[Option, ...] = ()

    def __post_init__(self) -> None:
        dims = [o.dimension for o in self.options]
        if len(dims) != len(set(dims)):
            raise ValueError(f'rule set: two options of one dimension in {self.label}')
        object.__setattr__(self, 'options', tuple(sorted(self.options)))

    @property
    def label(self) -> str:
        return ' + '.join(o.label for o in self.options) or 'default'

    @property
    def dimensions(self) -> set[str]:
        return {o.dimension for o in self.options}

    def with_option(self, option: Option | None, dimension: str | None = None) -> 'RuleSet':
        """This set with ``option`` in its dimension (None: that dimension's default)."""
        dim = option.dimension if option is not None else dimension
        kept = tuple(o for o in self.options if o.dimension != dim)
        return RuleSet(kept + ((option,) if option is not None else ()))

    def changes(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for o in self.options:
            out.update(dict(o.changes))
        return out

    @property
    def sp_definition(self) -> str:
        return str(self.changes().get('sp_definition', 'final_episode'))

    def session_overrides(self) -> dict[str, dict[str, Any]]:
        """The changes that reach the sessions, as nested SessionConfig sections."""
        out: dict[str, dict[str, Any]] = {}
        for name, value in self.changes().items():
            if name == 'sp_definition':
                continue
            section, _, leaf = name.partition('.')
            out.setdefault(section, {})[leaf] = value
        return out

    def to_json(self) -> list[str]:
        return [o.label for o in self.options]

    @classmethod
    def from_labels(cls, labels: Iterable[str]) -> 'RuleSet':
        """The rule set of option labels ``dimension=name`` (:meth:`to_json`)."""
        by_label = {o.label: o for opts in DIMENSIONS.values() for o in opts}
        chosen = []
        for label in labels:
            if label not in by_label:
                raise ValueError(f'rule set: unknown option {label!r}, allowed: '
                                 + ', '.join(sorted(by_label)))
            chosen.append(by_label[label])
        return cls(tuple(chosen))


def merge(base: Mapping[str, Any], overrides: Mapping[str, Mapping[str, Any]]
          ) -> dict[str, Any]:
    """``base`` (a SessionConfig mapping) with the sections of ``overrides`` merged in."""
    out = {k: (dict(v) if isinstance(v, dict) else v) for k, v in base.items()}
    for section, values in overrides.items():
        if isinstance(values, Mapping):
            out.setdefault(section, {}).update(values)
        else:
            out[section] = values
    return out


def _effective(overrides: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """The rule fields of the default config with ``overrides``, minus the combinations that
    change no session (module docstring)."""
    cfg = SessionConfig.from_mapping(merge({}, overrides))
    m = cfg.to_mapping()
    env, learner, method = m['env'], m['learner'], m['method']
    if learner['advised_update'] == learner['update']:
        learner['advised_update'] = 'same'
    if learner['q_init'] == 'zero':
        learner['q_init_scale'] = 1.0
    if env['collision'] == 'terminate':
        env['collision_update'] = 'bootstrap'
    else:
        method['failed_cost'] = 'max_steps'
    if method['convergence'] == 'off':
        method['convergence_sticky'] = True
    return {'env': env, 'learner': learner, 'advisor': m['advisor'], 'method': method}


def run_key(rules: RuleSet) -> str:
    """The key of the sessions a rule set runs: equal for rule sets that run equal sessions."""
    return json.dumps(_effective(rules.session_overrides()), sort_keys=True, default=str)


def all_options(skip: Sequence[str] = ()) -> list[Option]:
    """Every option of every dimension, in order, but those of the ``skip`` dimensions."""
    return [o for dim, opts in DIMENSIONS.items() if dim not in skip for o in opts]
