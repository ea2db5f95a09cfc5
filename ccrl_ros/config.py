"""Typed configuration shared by the core, the engine, the ROS nodes and the analysis.

Every field carries its documentation and its allowed range as a
:class:`~ccrl_ros.fields.Field` in ``field(metadata=...)``; the string literal under each
field is the same text, for readers of the source. ``from_mapping`` builds a config from a
YAML mapping, refusing unknown keys and out-of-range values with a one-line
:class:`~ccrl_ros.errors.ConfigError` naming the key and the range.

Choices the paper leaves open (see ``docs/choices.md``) are fields here, with the default that
reproduces the paper best.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Mapping

from ccrl_ros import paper
from ccrl_ros.records import advisor_models, methods
# TAU_MIN, the lowest advisor temperature, is the advisor models' (re-exported here).
from ccrl_ros.records.advisor_models import TAU_MIN as TAU_MIN
from ccrl_ros.errors import ConfigError
from ccrl_ros.fields import (Field, check_value, choice, count, describe_range,
                             flag, number, text)

METHODS = methods.PAPER
"""The paper's methods (the traits of every method: :mod:`ccrl_ros.records.methods`)."""
ADVISING_METHODS = methods.BUDGETED
"""Action-advising baselines with an advice budget (Torrey & Taylor 2013; Amir et al. 2016)."""
ALL_METHODS = methods.NAMES
VIEWS = ('full', 'limited')
ADVISOR_MODELS = advisor_models.NAMES
"""The advisor models (the traits of each: :mod:`ccrl_ros.records.advisor_models`)."""
UPDATE_RULES = ('q_learning', 'sarsa')
"""The learner's backup of a move it chose (LearnerConfig.update)."""
ADVISED_UPDATES = ('same', 'q_learning', 'sarsa', 'none')
"""What an advised move teaches (LearnerConfig.advised_update)."""
Q_INITS = ('zero', 'optimistic', 'pessimistic', 'noise')
"""The initial Q table (LearnerConfig.q_init)."""
ASSESSMENTS = ('count', 'trust')
MAX_ADVISORS = 4
"""Most advisors one session may have (``SessionConfig.advisors``; a fixed size in the kernels)."""
MULTI_ADVISOR_METHODS = methods.MULTI_ADVISOR
"""Methods that accept several advisors (the budgeted baselines have one teacher)."""

# Numeric ranges: each field's range is one in which every computation of the core and the
# kernels is defined (finite), for every combination of the other fields' allowed values.
REWARD_BOUND = 1e6
"""Largest reward magnitude. Q values then stay finite whatever the other fields allow: a
Q-learning backup grows |Q| by at most one reward, and a session makes at most 1e6 episodes x
1e5 steps, so |Q| <= 1e17; value iteration (at most 1e5 sweeps) keeps |Q*| <= 1e11. An
unbounded reward (1e308) overflows Q to inf and the softmax to NaN."""


# The fields below spell the one field specification (ccrl_ros/fields.py) short.
_num = number
_choice = choice
_flag = flag
_text = text


def count_meta(doc: str, lo: int, hi: int) -> Field:
    """An integer in [lo, hi] that is not a config field (a sweep's ``replications``, ``ccrl
    run --seeds``), checked by :func:`check_value` like the fields."""
    return count(doc, lo, hi)


class _Checked:
    """Mixin: validate every field on construction, build from mappings."""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            meta = f.metadata
            if 'kind' in meta:
                object.__setattr__(self, f.name, check_value(f.name, getattr(self, f.name), meta))

    @classmethod
    def field_meta(cls, name: str) -> Mapping[str, Any]:
        """The metadata (documentation, kind, range) of the field ``name``."""
        for f in dataclasses.fields(cls):  # type: ignore[arg-type]
            if f.name == name:
                return f.metadata
        raise KeyError(name)

    @classmethod
    def field_docs(cls) -> dict[str, str]:
        """Field name → documentation, for parameter descriptors and ``--help``."""
        fields = dataclasses.fields(cls)  # type: ignore[arg-type]
        return {f.name: f.metadata.get('doc', '') for f in fields}

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any] | None, source: str = '', prefix: str = ''):
        """Build from a mapping, refusing unknown keys; nested configs are sub-mappings."""
        data = dict(data or {})
        if not isinstance(data, dict):
            raise ConfigError(prefix or cls.__name__, 'expected a mapping', source)
        kwargs: dict[str, Any] = {}
        fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
        for key, value in data.items():
            if key not in fields:
                raise ConfigError(prefix + str(key), 'unknown key, allowed: '
                                  + ', '.join(sorted(fields)), source)
            f = fields[key]
            sub = f.metadata.get('config')
            subs = f.metadata.get('configs')
            if subs is not None:
                if not isinstance(value, (list, tuple)):
                    raise ConfigError(prefix + key, 'expected a list of mappings', source)
                items = []
                for i, item in enumerate(value):
                    if not isinstance(item, dict):
                        raise ConfigError(f'{prefix}{key}[{i}]', 'expected a mapping', source)
                    items.append(subs.from_mapping(item, source, f'{prefix}{key}[{i}].'))
                kwargs[key] = tuple(items)
            elif sub is not None:
                if not isinstance(value, dict):
                    raise ConfigError(prefix + key, 'expected a mapping', source)
                kwargs[key] = sub.from_mapping(value, source, prefix + key + '.')
            else:
                kwargs[key] = check_value(prefix + key, value, f.metadata, source)
        try:
            return cls(**kwargs)
        except ConfigError as err:
            raise ConfigError(prefix + err.field, str(err).split(': ', 1)[-1], source) from None

    def to_mapping(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            value = getattr(self, f.name)
            if isinstance(value, tuple) and f.metadata.get('configs') is not None:
                out[f.name] = [item.to_mapping() for item in value]
            else:
                out[f.name] = value.to_mapping() if isinstance(value, _Checked) else value
        return out


@dataclass(frozen=True)
class EnvConfig(_Checked):
    """The grid-world dynamics (paper III.D) and the rules the paper leaves open."""

    collision: str = field(default='restart', metadata=_choice(
        'What a collision does: restart = the robot goes back to the start and the episode '
        'goes on (reproduces the paper); terminate = the episode ends.', ('restart', 'terminate')))
    """What a collision does: restart (paper-reproducing default) or terminate."""
    wall: str = field(default='stay', metadata=_choice(
        'What a move off the grid does: stay = the robot stays put (a plain step); '
        'collide = it counts as a collision.', ('stay', 'collide')))
    """What a move off the grid does: stay (default) or collide."""
    max_steps: int = field(default=200, metadata=_num(
        'Steps allowed per episode (paper: 200).', 1, 100000, integer=True))
    """Steps allowed per episode (paper: 200)."""
    reward_goal: float = field(default=1.5, metadata=_num(
        'Reward for reaching the goal; in [-1e6, 1e6] (REWARD_BOUND).', -REWARD_BOUND,
        REWARD_BOUND))
    """Reward for reaching the goal (paper: +1.5)."""
    reward_collision: float = field(default=-1.0, metadata=_num(
        'Reward for a collision; in [-1e6, 1e6].', -REWARD_BOUND, REWARD_BOUND))
    """Reward for a collision (paper: -1.0)."""
    reward_step: float = field(default=-0.1, metadata=_num(
        'Reward for any other step; in [-1e6, 1e6].', -REWARD_BOUND, REWARD_BOUND))
    """Reward for any other step (paper: -0.1)."""
    collision_update: str = field(default='bootstrap', metadata=_choice(
        'The backup of a collision move that does not end the episode (collision: restart): '
        'bootstrap = -1 + gamma max Q(start), the move leads to the start; terminal = -1 '
        "alone, no bootstrap. The learner and the advisor's Q* alike.",
        ('bootstrap', 'terminal')))
    """Collision backup: bootstrap from the start (default) or terminal (-1 alone)."""
    fov_scale: float = field(default=1.0, metadata=_num(
        "Size of the limited view: the distances of the world's field-of-view box faces from "
        "the goal cell are multiplied by this and rounded (1 = the world file's box; 0 = the "
        'goal cell only; clipped to the grid).', 0.0, 10.0))
    """Scale of the world's field-of-view box about the goal (1: as in the world file)."""


@dataclass(frozen=True)
class LearnerConfig(_Checked):
    """Q-learning with Boltzmann exploration T = 1/n^beta (paper eq. 7)."""

    alpha: float = field(default=1.0, metadata=_num(
        'Q-learning step size (paper: not given; 1 fits the paper best).', 0.0, 1.0,
        lo_open=True))
    """Q-learning step size (not in the paper; 1 fits its numbers best)."""
    gamma: float = field(default=0.9, metadata=_num(
        'Discount factor (paper: not given).', 0.0, 1.0))
    """Discount factor (not in the paper)."""
    beta: float = field(default=1.3, metadata=_num(
        'Temperature decay: T = 1/n^beta at episode n (paper: 1.3 world I, 0.7 world II); '
        'at most 10, so that n^beta stays a finite number for every allowed episode count.',
        0.0, 10.0, lo_open=True))
    """Temperature decay exponent (paper's best: 1.3 world I, 0.7 world II)."""
    update: str = field(default='q_learning', metadata=_choice(
        "The backup of a move: q_learning = r + gamma max Q(s'); sarsa = r + gamma Q(s', a') "
        "with a' the next move actually taken (applied once it is chosen; at the step limit, "
        "where no next move exists, max Q(s')).", UPDATE_RULES))
    """Q-learning (default) or SARSA backups."""
    advised_update: str = field(default='same', metadata=_choice(
        'What a move executed on advice teaches: same = the backup of `update`, as if the '
        'learner had chosen it (paper II.A); q_learning or sarsa = that backup; none = no '
        'update at all.', ADVISED_UPDATES))
    """The backup of an advised move: same as the learner's (default), q_learning, sarsa or
    none."""
    q_init: str = field(default='zero', metadata=_choice(
        'The initial Q table: zero; optimistic = +q_init_scale everywhere; pessimistic = '
        "-q_init_scale; noise = q_init_scale * (2u - 1), u from the session's Q-init stream "
        '(rng.STREAM_Q_INIT) at (state, action).', Q_INITS))
    """Initial Q values: zero (default), optimistic, pessimistic or seeded noise."""
    q_init_scale: float = field(default=1.0, metadata=_num(
        'The magnitude of q_init (unused for zero).', 0.0, 100.0))
    """Magnitude of the initial Q values."""
    temperature_episode: str = field(default='current', metadata=_choice(
        'n of T = 1/n^beta (eq. 7): current = the number of the current episode (1 for the '
        'first); performed = the episodes already performed (0 for the first: 1/T = 0, a '
        'uniformly random first episode).', ('current', 'performed')))
    """Whether eq. (7)'s n counts the current episode (default) or those performed before."""


@dataclass(frozen=True)
class AdvisorConfig(_Checked):
    """The simulated advisor: softmax over the optimal Q table at temperature tau (eq. 6)."""

    tau: float = field(default=0.01, metadata=advisor_models.FIELDS['tau'])
    """Advisor skill as softmax temperature over Q* (0.01 expert, 1 random)."""
    view: str = field(default='full', metadata=_choice(
        'full = the advisor answers everywhere; limited = only inside the field of view.',
        VIEWS))
    """full, or limited to the world's field of view."""
    gamma: float = field(default=0.9, metadata=_num(
        "Discount used by value iteration for the advisor's Q* table.", 0.0, 1.0))
    """Discount of the value iteration that gives the advisor's Q*."""
    model: str = field(default='softmax', metadata=_choice(advisor_models.MODEL_DOC,
                                                            ADVISOR_MODELS))
    """A record of ``records/advisor_models.py`` by name (softmax: the paper's); every model
    respects the view."""
    rho: float = field(default=0.8, metadata=advisor_models.FIELDS['rho'])
    """The reliable advisor's hit rate, or the adversarial advisor's attack rate."""
    tau_end: float = field(default=1.0, metadata=advisor_models.FIELDS['tau_end'])
    """The degrading advisor's final temperature."""


@dataclass(frozen=True)
class MethodConfig(_Checked):
    """Which method asks for advice, and the thresholds of its self-tests (eqs. 1-5)."""

    method: str = field(default='ccrl', metadata=_choice(
        'autonomous (never ask), ccrl (eqs. 1-4), ia (eq. 5), combined (both tests); '
        'action-advising baselines with an advice budget: early (the teacher advises every '
        'step until the budget is spent), importance (the teacher advises where its '
        'importance max Q* - min Q* exceeds importance), mistake (as importance, but only '
        "when the learner's own choice differs from the teacher's), ask_uncertain (the "
        'student asks where its Q range is below psi), ask_important (the student asks where '
        'its Q range exceeds student_importance).', ALL_METHODS))
    """autonomous, ccrl, ia, combined, or a budgeted baseline (early, importance, mistake,
    ask_uncertain, ask_important)."""
    lam: float = field(default=0.05, metadata=_num(
        'Lambda, the desired improvement rate: ask when IR < Lambda (eq. 2).', 0.0, 1.0,
        lo_open=True))
    """Lambda: request advice for the episode when IR < Lambda (eq. 2)."""
    omega: float = field(default=1.0, metadata=_num(
        'Omega, the misleads tolerated: refuse advice when ML > Omega (eq. 4); inf = no '
        'advice assessment.', 0.0, None, inf_ok=True))
    """Omega: refuse advice for good once ML > Omega (eq. 4); inf disables assessment."""
    psi: float = field(default=1.0, metadata=_num(
        'Psi, the IA width: ask when max Q - min Q < Psi in the current state (eq. 5).',
        0.0, None))
    """Psi: IA asks in a state whose Q range is narrower than Psi (eq. 5)."""
    ia_width: str = field(default='all', metadata=_choice(
        "The learner's Q range of eq. 5 (IA, combined, ask_uncertain, ask_important): all = "
        'max Q - min Q over the six actions; tried = over the actions whose Q has been updated '
        'in that state (0 while fewer than two).', ('all', 'tried')))
    """Width of eq. (5) over all actions (default) or over the actions tried in the state."""
    k: int = field(default=5, metadata=_num(
        'K, the moving-average window of eqs. 1 and 3 (paper: 5).', 1, 1000, integer=True))
    """K: window of the moving averages in eqs. (1) and (3) (paper: 5)."""
    warmup: str = field(default='autonomous', metadata=_choice(
        'What the first 2K episodes do, before IR is defined: autonomous or guided.',
        ('autonomous', 'guided')))
    """Mode of the first 2K episodes, when IR is undefined."""
    convergence: str = field(default='goal', metadata=_choice(
        'The convergence rule: goal = stop asking after 2K identical results that all reached '
        'the goal; literal = after any 2K identical results; off = never.',
        ('goal', 'literal', 'off')))
    """When the convergence rule fires (goal-reaching identical results by default)."""
    convergence_sticky: bool = field(default=True, metadata=_flag(
        'true = a converged learner never asks again; false = it may ask once its results '
        'change.'))
    """Whether convergence ends asking for the rest of the session."""
    mislead_needs_help: bool = field(default=True, metadata=_flag(
        'Count a mislead (eq. 3) only for guided episodes in which advice was actually '
        'executed at least once (matters for the limited view and combined).'))
    """Judge only guided episodes in which at least one step was advised."""
    mislead_reference: str = field(default='recent', metadata=_choice(
        'The reference of eq. 3: recent = the mean of the K episodes just before the judged '
        'one; before_run = the mean of the K episodes before the run of consecutive guided '
        'episodes it belongs to began ("the K episodes previous to the assisted episodes").',
        ('recent', 'before_run')))
    """Eq. (3)'s average: the K episodes before this one, or before its run of guided ones."""
    mislead_compare: str = field(default='worse', metadata=_choice(
        "Eq. 3's test: worse = a mislead when T_a exceeds the reference; not_better = also "
        'when it equals it.', ('worse', 'not_better')))
    """A mislead is a worse guided episode (default) or one that is no better."""
    failed_cost: str = field(default='max_steps', metadata=_choice(
        'T_i of an episode that missed the goal: max_steps (the step limit) or steps (the '
        'steps it took; differs only with collision=terminate).', ('max_steps', 'steps')))
    """T_i of an episode that did not reach the goal."""
    assessment: str = field(default='count', metadata=_choice(
        'Advice assessment of ccrl/combined: count = refuse for good once ML > omega (eq. 4); '
        'trust = a Beta posterior on "a judged guided episode is no worse than the recent '
        'average", with forgetting; advice is taken while its mean is at least '
        'trust_threshold, and probed every trust_probe episodes while it is not.',
        ASSESSMENTS))
    """count (the paper's ML > Omega) or trust (Beta posterior, see Supervisor)."""
    trust_a: float = field(default=1.0, metadata=_num(
        'trust: the prior a of the Beta posterior (pseudo-count of good advised episodes).',
        0.0, 1000.0, lo_open=True))
    """Prior pseudo-count of good advised episodes."""
    trust_b: float = field(default=1.0, metadata=_num(
        'trust: the prior b of the Beta posterior (pseudo-count of misleading episodes).',
        0.0, 1000.0, lo_open=True))
    """Prior pseudo-count of misleading advised episodes."""
    trust_forget: float = field(default=0.9, metadata=_num(
        'trust: forgetting factor lambda, (a, b) <- lambda (a, b) + outcome per judged '
        'episode (1 = no forgetting).', 0.0, 1.0, lo_open=True))
    """Forgetting factor of the trust posterior."""
    trust_threshold: float = field(default=0.25, metadata=_num(
        'trust: take advice while the posterior mean a / (a + b) is at least this.', 0.0, 1.0))
    """Posterior-mean threshold below which the advisor is distrusted."""
    trust_probe: int = field(default=10, metadata=_num(
        'trust: while distrusted, still run a guided episode when the last one is this many '
        'episodes ago (0 = never probe: distrust is then final).', 0, 100000, integer=True))
    """Probe period while distrusted (0: never)."""
    budget: int = field(default=300, metadata=_num(
        'Advice budget of the baselines (early ... ask_important): advised steps per '
        'session.', 0, 100000000, integer=True))
    """Advised steps allowed per session for the budgeted baselines."""
    importance: float = field(default=0.5, metadata=_num(
        'importance / mistake: the teacher advises where max Q* - min Q* exceeds this.',
        0.0, None))
    """Teacher-importance threshold on the advisor's Q* range."""
    student_importance: float = field(default=0.5, metadata=_num(
        'ask_important: the student asks where its own max Q - min Q exceeds this.',
        0.0, None))
    """Student-importance threshold on the learner's Q range."""


@dataclass(frozen=True)
class SessionConfig(_Checked):
    """One learning session: a world, a learner, an advisor and a method, from one seed."""

    world: str = field(default='I', metadata=_text(
        'World name (I, II) or path to a world YAML file.'))
    """World name (I, II) or the path of a world file."""
    episodes: int = field(default=200, metadata=_num(
        'Learning episodes per session (paper: 200).', 1, 1000000, integer=True))
    """Learning episodes per session (paper: 200)."""
    seed: int = field(default=0, metadata=_num(
        'Session seed; every random stream derives from it.', 0, 2 ** 63 - 1, integer=True))
    """The session seed: learner and advisor streams derive from it."""
    sp_definition: str = field(default='final_episode', metadata=_choice(
        'What counts as a success for SP: final_episode = the last episode took the optimal '
        'number of steps; greedy = the final greedy policy walks an optimal path.',
        ('final_episode', 'greedy')))
    """SP success: last episode optimal, or final greedy path optimal."""
    env: EnvConfig = field(default_factory=EnvConfig, metadata={
        'doc': 'Grid-world dynamics.', 'config': EnvConfig})
    """Grid-world dynamics."""
    learner: LearnerConfig = field(default_factory=LearnerConfig, metadata={
        'doc': 'The Q-learner.', 'config': LearnerConfig})
    """The Q-learner."""
    advisor: AdvisorConfig = field(default_factory=AdvisorConfig, metadata={
        'doc': 'The simulated advisor.', 'config': AdvisorConfig})
    """The simulated advisor (advisor 0; mirrors ``advisors[0]`` when ``advisors`` is given)."""
    advisors: tuple[AdvisorConfig, ...] = field(default=(), metadata={
        'doc': 'Several advisors (at most 4), each with its own skill, model and view, e.g. an '
               'expert in the field of view and a novice everywhere; empty = the one '
               '`advisor`. Each is assessed on its own (its own ML count or trust posterior) '
               'and the learner asks the one it trusts most that can answer (Supervisor). '
               'All share one gamma (one Q* table); methods autonomous, ccrl, ia, combined.',
        'configs': AdvisorConfig})
    """Several advisors (empty: the single ``advisor``); advisor 0 is ``advisor``."""
    method: MethodConfig = field(default_factory=MethodConfig, metadata={
        'doc': 'The advice-request method.', 'config': MethodConfig})
    """The advice-request method and its thresholds."""

    def __post_init__(self) -> None:
        super().__post_init__()
        advisors = self.advisors
        if isinstance(advisors, list):
            advisors = tuple(advisors)
        if not isinstance(advisors, tuple) or not all(
                isinstance(a, AdvisorConfig) for a in advisors):
            raise ConfigError('advisors', f'got {advisors!r}, allowed a list of advisor '
                              'configs')
        if len(advisors) > MAX_ADVISORS:
            raise ConfigError('advisors', f'got {len(advisors)} advisors, allowed at most '
                              f'{MAX_ADVISORS}')
        if advisors:
            if any(a.gamma != advisors[0].gamma for a in advisors):
                raise ConfigError('advisors', 'every advisor needs the same gamma (they share '
                                  'one Q* table)')
            if len(advisors) > 1 and self.method.method not in MULTI_ADVISOR_METHODS:
                raise ConfigError('advisors', f'method {self.method.method} takes one '
                                  'advisor; several need one of '
                                  + ', '.join(MULTI_ADVISOR_METHODS))
            object.__setattr__(self, 'advisor', advisors[0])
        object.__setattr__(self, 'advisors', advisors)

    @property
    def advisor_list(self) -> tuple[AdvisorConfig, ...]:
        """The session's advisors in index order: ``advisors``, or ``(advisor,)``."""
        return self.advisors or (self.advisor,)

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any] | None, source: str = '', prefix: str = ''):
        if isinstance(data, dict) and data.get('advisors') == []:
            data = {k: v for k, v in data.items() if k != 'advisors'}  # empty: one advisor
        if isinstance(data, dict) and 'advisor' in data and 'advisors' in data:
            raise ConfigError(prefix + 'advisors', 'give advisor or advisors, not both', source)
        return super().from_mapping(data, source, prefix)

    def to_mapping(self) -> dict[str, Any]:
        """The mapping ``from_mapping`` reads back: ``advisor``, or ``advisors`` when there are
        several (then ``advisor`` is only their first, and is left out)."""
        out = super().to_mapping()
        if self.advisors:
            del out['advisor']
        else:
            del out['advisors']
        return out

    def replace(self, **changes: Any) -> 'SessionConfig':
        return dataclasses.replace(self, **changes)


ADVISOR_SECTIONS = ('advisor',) + tuple(f'advisor_{i}' for i in range(1, MAX_ADVISORS))
"""The parameter sections of advisors 0..3 in a ROS parameter file (advisor 0 is ``advisor``)."""
N_ADVISORS_META = _num(
    'How many advisors the session has: advisor 0 is the section advisor, advisors 1..3 the '
    'sections advisor_1 .. advisor_3 (used only when n_advisors exceeds their index).',
    1, MAX_ADVISORS, integer=True)
"""The ``n_advisors`` parameter (ROS parameter files cannot hold a list of mappings)."""


def to_parameters(cfg: SessionConfig) -> dict[str, Any]:
    """``cfg`` as ROS parameters: ``to_mapping`` with ``advisors`` spelled as ``n_advisors`` and
    the sections ``advisor``, ``advisor_1``, ... (a parameter file cannot hold a list of
    mappings). :func:`from_parameters` reads it back."""
    out = cfg.to_mapping()
    out.pop('advisors', None)
    advisors = cfg.advisor_list
    out['advisor'] = advisors[0].to_mapping()
    out['n_advisors'] = len(advisors)
    for i, a in enumerate(advisors[1:], start=1):
        out[ADVISOR_SECTIONS[i]] = a.to_mapping()
    return out


def from_parameters(data: Mapping[str, Any], source: str = '') -> SessionConfig:
    """The SessionConfig of ROS parameters (:func:`to_parameters`); sections of advisors beyond
    ``n_advisors`` are ignored (a node declares all of them)."""
    data = dict(data)
    n = data.pop('n_advisors', 1)
    n = check_value('n_advisors', n, N_ADVISORS_META, source)
    extra = [data.pop(name, None) for name in ADVISOR_SECTIONS[1:]]
    if n > 1:
        sections = [data.pop('advisor', {})] + extra[:n - 1]
        data['advisors'] = [s if s is not None else {} for s in sections]
    return SessionConfig.from_mapping(data, source)


def paper_beta(world: str, field: str = 'learner.beta', source: str = '') -> float:
    """The paper's best autonomous temperature decay for world I or II (``paper.WORLDS``).
    Any other world (a world file of one's own) has none: a ConfigError naming ``field``,
    the missing beta, rather than a silent guess (docs/choices.md)."""
    known = paper.WORLDS.get(world)
    if known is None:
        allowed = describe_range(LearnerConfig.field_meta('beta'))
        raise ConfigError(field, f"missing, and world {world!r} is not one of the paper's "
                          f"worlds ({', '.join(paper.WORLDS)}), so it has no paper beta: "
                          f'give beta, {allowed}', source)
    return known.beta
