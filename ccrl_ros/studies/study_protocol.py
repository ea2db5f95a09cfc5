"""The protocol of a study (``ccrl study PROTOCOL.yaml``): its schema, orders and sessions.

A protocol names the study, the session every condition shares, the conditions (each one a
method section), how their order is counterbalanced and the participants (a person, or a
simulated stand-in with an advisor model). :func:`load_protocol` checks a file against the
field specification (``fields.py``, through ``yaml_input``) and refuses it in one line naming
the field; :func:`orders` and :func:`plan` give every participant's order and the sessions, in
the order they run. docs/study.md is the user's description; no ROS here.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from ccrl_ros import protocol
from ccrl_ros.config import AdvisorConfig, MethodConfig, SessionConfig
from ccrl_ros.core.world import world_beta
from ccrl_ros.records import methods
from ccrl_ros.errors import CcrlError, ConfigError
from ccrl_ros.fields import check_value, choice, number, text
from ccrl_ros.yaml_input import read_yaml_mapping

ORDERS = ('latin', 'random', 'as_listed')
PERSON_ADVISORS = ('station', 'teleop')
"""How a person advises: at the web station (``ccrl launch --advisor station``) or through
the teleop advisor (a teleop client publishing cmd_vel)."""
TOP_KEYS = ('study', 'session', 'system', 'conditions', 'order', 'participants')
SYSTEM_KEYS = ('nodes', 'ready_timeout', 'session_timeout', 'restart', 'max_restarts',
               'discovery', 'static_peers', 'namespace')
"""System-file keys a protocol may set for every session (the study sets the others)."""
MAX_PARTICIPANTS = 1000
MAX_CONDITIONS = 100
SEED_STRIDE = 1000
"""Seeds between two participants' sessions (more than MAX_CONDITIONS)."""


@dataclass(frozen=True)
class StudyInfo:
    """The ``study`` section."""

    name: str = field(metadata=text(
        'The study: a safe file name (letters, digits, _ . -), recorded in every bag.'))
    seed: int = field(default=0, metadata=number(
        "The study's seed: participant i (from 0) in condition c (from 1) has session seed "
        'seed + 1000 i + c; the random order draws from it.', 0, 2 ** 62, integer=True))
    person: str = field(default='station', metadata=choice(
        'How a person participant advises: station (the web station) or teleop (the teleop '
        'advisor and a teleop client).', PERSON_ADVISORS))


@dataclass(frozen=True)
class Condition:
    """One condition: a method section of the session."""

    number: int
    """Its place in the protocol's list, from 1."""
    method: MethodConfig
    given: dict[str, Any]
    """The fields the protocol gave (the report's parameters)."""

    @property
    def label(self) -> str:
        params = ', '.join(f'{k} {v:g}' if isinstance(v, float) else f'{k} {v}'
                           for k, v in self.given.items() if k != 'method')
        return f'{self.method.method}' + (f' ({params})' if params else '')


@dataclass(frozen=True)
class Participant:
    """A person at the station, or a simulated stand-in (``simulated``: its advisor)."""

    id: str
    index: int
    """Its place in the protocol's list, from 0 (:meth:`Protocol.seed`)."""
    simulated: dict[str, Any] | None = None
    """The advisor fields of a simulated participant, as given (None: a person)."""

    @property
    def kind(self) -> str:
        return 'simulated' if self.simulated is not None else 'person'


@dataclass(frozen=True)
class Protocol:
    """A checked protocol file."""

    info: StudyInfo
    session: dict[str, Any]
    """The session mapping every condition shares (SessionConfig fields, no method)."""
    system: dict[str, Any]
    conditions: tuple[Condition, ...]
    order: str
    participants: tuple[Participant, ...]
    source: str = ''

    def seed(self, participant: Participant, condition: Condition) -> int:
        """The session seed: study seed + 1000 x participant index + condition number, its
        own for every session (a participant's answers in two conditions are two draws, not
        one counted twice), whatever the order."""
        return self.info.seed + SEED_STRIDE * participant.index + condition.number

    def config(self, participant: Participant, condition: Condition) -> SessionConfig:
        """The session of one participant in one condition."""
        data = dict(self.session, seed=self.seed(participant, condition),
                    method=dict(condition.given))
        if participant.simulated is not None:
            data['advisor'] = dict(data.get('advisor') or {}, **participant.simulated)
        prefix = f'participants[{participant.index}].' if participant.simulated is not None else ''
        return SessionConfig.from_mapping(data, self.source, prefix)


@dataclass(frozen=True)
class Slot:
    """One session of the study: a participant in a condition at a place of its order."""

    participant: Participant
    condition: Condition
    position: int
    """From 1."""
    of: int

    @property
    def folder(self) -> str:
        """Its folder in the study folder."""
        return f'sessions/{self.participant.id}/{self.position}-{self.condition.method.method}'

    def study_fields(self, name: str) -> dict[str, Any]:
        """What its bag records (``protocol.STUDY_KEYS``)."""
        return {'name': name, 'participant': self.participant.id,
                'condition': self.condition.number, 'method': self.condition.method.method,
                'position': self.position, 'of': self.of}


def _fail(key: str, message: str, source: str) -> ConfigError:
    return ConfigError(key, message, source)


def _mapping(value: Any, key: str, source: str) -> dict[str, Any]:
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise _fail(key, f'expected a mapping, got {type(value).__name__}', source)
    return dict(value)


def _info(data: Any, source: str) -> StudyInfo:
    data = _mapping(data, 'study', source)
    fields = {f.name: f for f in dataclasses.fields(StudyInfo)}
    for key in data:
        if key not in fields:
            raise _fail(f'study.{key}', 'unknown key, allowed: ' + ', '.join(fields), source)
    if 'name' not in data:
        raise _fail('study.name', 'missing: the study needs a name (a safe file name)', source)
    values = {k: check_value(f'study.{k}', data.get(k, f.default), f.metadata, source)
              for k, f in fields.items()}
    if not protocol.is_safe_name(values['name']):
        raise _fail('study.name', f'got {values["name"]!r}, allowed a safe file name (letters, '
                    'digits, _ . -; at most 64, not starting with . _ -)', source)
    return StudyInfo(**values)


def _session(data: Any, source: str) -> dict[str, Any]:
    session = _mapping(data, 'session', source)
    for key, why in (('method', 'each condition is a method section'),
                     ('seed', "the study's seed gives each participant's"),
                     ('advisors', 'a study has one advisor: the participant')):
        if key in session:
            raise _fail(f'session.{key}', f'set by the study ({why})', source)
    if 'view' in session:    # the advisor's view, said short (docs/study.md)
        view = session.pop('view')
        advisor = _mapping(session.get('advisor'), 'session.advisor', source)
        if 'view' in advisor:
            raise _fail('session.view', 'given twice (also as session.advisor.view)', source)
        session['advisor'] = dict(advisor, view=view)
    learner = _mapping(session.get('learner'), 'session.learner', source)
    if 'beta' not in learner:   # the same default as ccrl launch: the paper's best decay
        world = str(session.get('world', 'I'))
        _check_world(world, source)     # an unknown world is named as such, before its beta
        session['learner'] = dict(learner, beta=world_beta(world, 'session.learner.beta',
                                                           source))
    SessionConfig.from_mapping(session, source, 'session.')
    return session


def _conditions(data: Any, source: str) -> tuple[Condition, ...]:
    if not isinstance(data, list) or not data:
        raise _fail('conditions', 'expected a list of at least one condition (a method '
                    'section each, e.g. {method: ccrl, lam: 0.9, omega: 3})', source)
    if len(data) > MAX_CONDITIONS:
        raise _fail('conditions', f'got {len(data)}, allowed at most {MAX_CONDITIONS}', source)
    out = []
    for i, item in enumerate(data):
        key = f'conditions[{i}]'
        given = _mapping(item, key, source)
        if 'method' not in given:
            raise _fail(f'{key}.method', 'missing, allowed one of ' + ', '.join(methods.NAMES),
                        source)
        method = MethodConfig.from_mapping(given, source, f'{key}.')
        out.append(Condition(number=i + 1, method=method, given=given))
    return tuple(out)


def _participants(data: Any, source: str) -> tuple[Participant, ...]:
    if not isinstance(data, list) or not data:
        raise _fail('participants', 'expected a list of at least one participant (an id, or '
                    '{id: ..., simulated: {model: ..., ...}})', source)
    if len(data) > MAX_PARTICIPANTS:
        raise _fail('participants', f'got {len(data)}, allowed at most {MAX_PARTICIPANTS}',
                    source)
    out: list[Participant] = []
    seen: dict[str, int] = {}
    for i, item in enumerate(data):
        key = f'participants[{i}]'
        entry = {'id': item} if isinstance(item, str) else _mapping(item, key, source)
        unknown = [k for k in entry if k not in ('id', 'simulated')]
        if unknown:
            raise _fail(f'{key}.{unknown[0]}', 'unknown key, allowed: id, simulated', source)
        pid = entry.get('id')
        if not isinstance(pid, str) or not protocol.is_safe_name(pid):
            raise _fail(f'{key}.id', f'got {pid!r}, allowed a safe file name (letters, digits, '
                        '_ . -; at most 64, not starting with . _ -)', source)
        if pid in seen:
            raise _fail(f'{key}.id', f'{pid!r} again (also participants[{seen[pid]}]): each '
                        'participant needs an id of its own', source)
        seen[pid] = i
        simulated = entry.get('simulated')
        if simulated is not None:
            simulated = _mapping(simulated, f'{key}.simulated', source)
            AdvisorConfig.from_mapping(simulated, source, f'{key}.simulated.')
        out.append(Participant(id=pid, index=i, simulated=simulated))
    return tuple(out)


def check_protocol(data: Mapping[str, Any], source: str = '') -> Protocol:
    """A protocol from its mapping; ConfigError (one line, naming the field) if it is not
    one: an unknown key or condition field, no conditions, an id that is not a safe file
    name or given twice, a session a node would refuse."""
    for key in data:
        if key not in TOP_KEYS:
            raise _fail(str(key), 'unknown key, allowed: ' + ', '.join(TOP_KEYS), source)
    if 'study' not in data:
        raise _fail('study', 'missing: {name: ..., seed: ...}', source)
    info = _info(data['study'], source)
    session = _session(data.get('session'), source)
    system = _mapping(data.get('system'), 'system', source)
    for key in system:
        if key not in SYSTEM_KEYS:
            raise _fail(f'system.{key}', 'not set by a protocol (the study sets it per '
                        'session); allowed: ' + ', '.join(SYSTEM_KEYS), source)
    nodes = _mapping(system.get('nodes'), 'system.nodes', source)
    if 'study' in _mapping(nodes.get('learner'), 'system.nodes.learner', source):
        raise _fail('system.nodes.learner.study', "set by the study (each session's place)",
                    source)
    conditions = _conditions(data.get('conditions'), source)
    order = check_value('order', data.get('order', 'latin'),
                        choice('How the orders are counterbalanced.', ORDERS), source)
    participants = _participants(data.get('participants'), source)
    proto = Protocol(info=info, session=session, system=system, conditions=conditions,
                     order=order, participants=participants, source=source)
    for p in participants:
        for c in conditions:
            if p.simulated is None and methods.method(c.method.method).watches:
                raise _fail(f'conditions[{c.number - 1}].method', f'{c.method.method} shows '
                            'the teacher every state and needs its importance, which a person '
                            f'does not send (participant {p.id})', source)
            proto.config(p, c)
    _check_world(str(session.get('world', 'I')), source)
    return proto


def _check_world(world: str, source: str) -> None:
    from ccrl_ros.core.world import load_world
    try:
        load_world(world)
    except CcrlError as err:
        raise _fail('session.world', str(err).split(': ', 1)[-1], source) from None


def load_protocol(path: str) -> Protocol:
    """Read and check a protocol file (:func:`check_protocol`)."""
    return check_protocol(read_yaml_mapping(path, 'study protocol'), path)


# -- the orders ------------------------------------------------------------------------------

def williams_square(n: int) -> list[list[int]]:
    """A balanced Latin square of ``n`` conditions (Williams 1949): every row a permutation,
    every condition once in each column of the first ``n`` rows, and every ordered pair of
    different conditions adjacent equally often over all rows (``n`` rows for even ``n``;
    for odd ``n`` the ``n`` reversed rows follow, ``2n`` in all)."""
    first, lo, hi = [0], 1, n - 1
    while len(first) < n:
        first.append(lo)
        lo += 1
        if len(first) < n:
            first.append(hi)
            hi -= 1
    rows = [[(x + r) % n for x in first] for r in range(n)]
    return rows if n % 2 == 0 or n == 1 else rows + [row[::-1] for row in rows]


def orders(proto: Protocol) -> dict[str, list[int]]:
    """Participant id -> its conditions (numbers from 1) in the order it runs them: latin
    (participant i takes row i of :func:`williams_square`, cyclically), random (a
    permutation each, drawn from the study's seed) or as_listed."""
    n = len(proto.conditions)
    out: dict[str, list[int]] = {}
    if proto.order == 'latin':
        rows = williams_square(n)
        for p in proto.participants:
            out[p.id] = [c + 1 for c in rows[p.index % len(rows)]]
    elif proto.order == 'random':
        rng = np.random.default_rng([proto.info.seed, 23])
        for p in proto.participants:
            out[p.id] = [int(c) + 1 for c in rng.permutation(n)]
    else:
        for p in proto.participants:
            out[p.id] = list(range(1, n + 1))
    return out


def plan(proto: Protocol) -> list[Slot]:
    """Every session of the study in the order it runs: participant by participant, each
    through its order."""
    order = orders(proto)
    n = len(proto.conditions)
    return [Slot(participant=p, condition=proto.conditions[c - 1], position=k, of=n)
            for p in proto.participants for k, c in enumerate(order[p.id], start=1)]
