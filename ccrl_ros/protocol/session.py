"""``session_status``, ``recorder/status``, the ``session_config`` and ``world`` texts
(msg_docs/session_status.md, control.md, session_config.md, world.md), and the nodes' start
and end lines on /rosout."""
from __future__ import annotations

import re
import uuid
from typing import Any, Iterable, Mapping

from ccrl_ros import yaml_input
from ccrl_ros.protocol.names import FRAME, SESSION_CONFIG


# --- session_config and world (msg_docs/session_config.md, world.md) -----------------------

STUDY = 'study'
"""The key of the session's place in a study in a ``session_config`` text (msg_docs)."""
STUDY_KEYS = ('name', 'participant', 'condition', 'method', 'position', 'of')
"""The fields of that place: the study's name, the participant's id, the condition's number
in the protocol (from 1) and its method, its place in the participant's order (from 1) and
the length of that order."""
SAFE_NAME = re.compile(r'[A-Za-z0-9][A-Za-z0-9_.-]{0,63}\Z')
"""A study name or participant id: a safe file name (letters, digits, ``_ . -``)."""


def is_safe_name(text: Any) -> bool:
    return isinstance(text, str) and SAFE_NAME.match(text) is not None


def check_study(data: Any) -> dict[str, Any]:
    """The study fields of ``data`` (a mapping of :data:`STUDY_KEYS`), checked; ValueError
    naming the field otherwise."""
    if not isinstance(data, dict):
        raise ValueError(f'study: expected a mapping of {", ".join(STUDY_KEYS)}')
    unknown = sorted(str(k) for k in data if k not in STUDY_KEYS)
    if unknown:
        raise ValueError(f'study.{unknown[0]}: unknown key, allowed: ' + ', '.join(STUDY_KEYS))
    out: dict[str, Any] = {}
    for key in STUDY_KEYS:
        value = data.get(key)
        if key in ('name', 'participant'):
            ok = is_safe_name(value)
            allowed = 'a safe file name (letters, digits, _ . -; at most 64)'
        elif key == 'method':
            ok, allowed = isinstance(value, str) and value.isidentifier(), 'a method name'
        else:
            ok = isinstance(value, int) and not isinstance(value, bool) and 1 <= value <= 10000
            allowed = 'an integer in [1, 10000]'
        if not ok:
            raise ValueError(f'study.{key}: got {value!r}, allowed {allowed}')
        out[key] = value
    if out['position'] > out['of']:
        raise ValueError(f'study.position: got {out["position"]}, allowed at most of '
                         f'({out["of"]})')
    return out


def encode_study(study: Mapping[str, Any]) -> str:
    """The learner's ``study`` parameter: the checked fields as one YAML flow mapping."""
    return yaml_input.dump(check_study(dict(study)), default_flow_style=True,
                           sort_keys=False).strip()


def decode_study(text: str) -> dict[str, Any] | None:
    """The study fields of the learner's ``study`` parameter ('' = none); ValueError."""
    if not text.strip():
        return None
    from ccrl_ros.yaml_input import read_yaml_text
    return check_study(read_yaml_text(text, 'study'))


def encode_session_config(cfg: Any, study: Mapping[str, Any] | None = None) -> str:
    """The ``session_config`` text of a SessionConfig: its mapping as YAML, with the
    session's place in a study (``study``, :data:`STUDY_KEYS`) when it has one."""
    doc = cfg.to_mapping()
    if study:
        doc[STUDY] = check_study(dict(study))
    return yaml_input.dump(doc, sort_keys=False)


def _config_mapping(text: str) -> dict[str, Any]:
    from ccrl_ros.yaml_input import read_yaml_text
    data = read_yaml_text(text, 'session_config')
    if not isinstance(data, dict):
        raise TypeError(f'expected a mapping, got {type(data).__name__}')
    return data


def decode_session_config(text: str, source: str = SESSION_CONFIG) -> Any:
    """The SessionConfig of a ``session_config`` text (its ``study`` fields apart:
    :func:`session_config_study`); CcrlError, TypeError or ValueError if it is none (errors
    name ``source``)."""
    from ccrl_ros.config import SessionConfig
    data = _config_mapping(text)
    data.pop(STUDY, None)
    return SessionConfig.from_mapping(data, source=source)


def session_config_study(text: str) -> dict[str, Any] | None:
    """The study fields of a ``session_config`` text (None: not part of a study);
    CcrlError, TypeError or ValueError if they are malformed."""
    data = _config_mapping(text)
    return check_study(data[STUDY]) if STUDY in data else None


MOVE_NAMES = ('+x forward', '-x backward', '+y left', '-y right', '+z up', '-z down')
STATE_INDEX = '(x * size + y) * size + z'
"""How the world numbers the cells (``GridWorld.index``), as the ``world`` message says."""


def encode_world(world: Any, env: Any) -> str:
    """The ``world`` text: the world and the rules the simulator runs, as YAML."""
    doc = {'world': world.to_mapping(), 'env': env.to_mapping(), 'frame_id': FRAME,
           'state_index': STATE_INDEX, 'moves': list(MOVE_NAMES)}
    return yaml_input.dump(doc, sort_keys=False)


def decode_world(text: str) -> tuple[dict[str, Any], Any, Any]:
    """(the document, the GridWorld, the EnvConfig) of a ``world`` text; CcrlError,
    TypeError or ValueError if it is none."""
    from ccrl_ros.config import EnvConfig
    from ccrl_ros.core.world import GridWorld
    from ccrl_ros.yaml_input import read_yaml_text
    doc = read_yaml_text(text, 'world message')
    if not isinstance(doc, dict) or 'world' not in doc:
        raise ValueError('expected a mapping with world and env')
    world = GridWorld.from_mapping(doc['world'], source='world message')
    env = EnvConfig.from_mapping(doc.get('env') or {}, source='world message', prefix='env.')
    return doc, world, env


# --- recorder/status and ~/start (msg_docs/control.md) --------------------------------------

def encode_matched(topics: Iterable[str]) -> str:
    """The ``recorder/status`` message: the topics matched with every publisher, one a line."""
    return '\n'.join(topics)


def decode_matched(success: bool, message: str) -> set[str]:
    """The topics a ``recorder/status`` reply lists (none while its bag is not open)."""
    return set(message.split('\n')) if success else set()


# --- session_status (msg_docs/session_status.md) --------------------------------------------

SESSION_STATUS_NAME = 'ccrl learner: session'
LEARNER_ADVICE = 'ccrl learner: advice'
LEARNER_SUPERVISOR = 'ccrl learner: supervisor'
"""The names of the learner's /diagnostics statuses (msg_docs/diagnostics.md)."""
WAITING, RUNNING, DONE, FAILED, STOPPED = 'waiting', 'running', 'done', 'failed', 'stopped'
SESSION_STATES = (WAITING, RUNNING, DONE, FAILED, STOPPED)
BEGUN = (WAITING, RUNNING)
"""States of a session that has not ended."""
ENDED = (DONE, FAILED)
"""States that end a session for the nodes that served it. ``stopped`` (the learner got a
signal) does not: it may be resumed from its checkpoint, into the same session."""


def new_session_id() -> str:
    """A fresh session identity: 12 random hex digits."""
    return uuid.uuid4().hex[:12]


def is_session_id(text: Any) -> bool:
    return isinstance(text, str) and text.isalnum() and 0 < len(text) <= 64


class SessionStatus:
    """One ``session_status`` message, as values (``key_values`` of the node writes them)."""

    __slots__ = ('session', 'state', 'stamp_ns', 'episodes', 'episodes_done', 'record',
                 'exit_code', 'reason')

    def __init__(self, session: str, state: str, stamp_ns: int, episodes: int = 0,
                 episodes_done: int = 0, record: bool = False, exit_code: int = 0,
                 reason: str = '') -> None:
        self.session, self.state, self.stamp_ns = session, state, stamp_ns
        self.episodes, self.episodes_done = episodes, episodes_done
        self.record, self.exit_code = record, exit_code
        self.reason = reason
        """Why the session failed (the learner's error line); '' otherwise."""

    def values(self) -> dict[str, Any]:
        values = {'session': self.session, 'state': self.state, 'stamp_ns': self.stamp_ns,
                  'episodes': self.episodes, 'episodes_done': self.episodes_done,
                  'record': self.record, 'exit_code': self.exit_code}
        return dict(values, reason=self.reason) if self.reason else values

    def message(self) -> str:
        return (f'session {self.session}: {self.state}, {self.episodes_done} of '
                f'{self.episodes} episodes')

    @classmethod
    def from_values(cls, values: Mapping[str, str]) -> SessionStatus:
        """ValueError (naming the key) if a value is missing or malformed."""
        try:
            session, state = values['session'].strip(), values['state'].strip()
            stamp = int(values['stamp_ns'])
        except KeyError as err:
            raise ValueError(f'no {err.args[0]}') from None
        except ValueError:
            raise ValueError(f'stamp_ns {values.get("stamp_ns")!r}') from None
        if not session or len(session) > 64 or not session.isalnum():
            raise ValueError(f'session {session[:70]!r}')
        if state not in SESSION_STATES:
            raise ValueError(f'state {state[:40]!r}, expected one of {", ".join(SESSION_STATES)}')

        def integer(key: str) -> int:
            try:
                return int(values.get(key, '0'))
            except ValueError:
                raise ValueError(f'{key} {values.get(key)!r}') from None
        return cls(session, state, stamp, integer('episodes'), integer('episodes_done'),
                   values.get('record', 'false').strip().lower() == 'true',
                   integer('exit_code'), ' '.join(values.get('reason', '').split())[:2000])


class SessionTracker:
    """Which session a node serves, and when it is over, from the ``session_status`` messages
    it receives (the nodes and the recorder share it, the tests drive it directly).

    A node serves the last session it saw begin (a learner restarted without ``--resume`` is a
    new session); its end ends the node's session. A node that never saw its session begin
    takes an end as its own only if it was stamped after the node started: an older end (a
    learner still lingering, a bag played back) is never this node's.
    """

    def __init__(self, started_ns: int) -> None:
        self.started_ns = started_ns
        self.session = ''
        """The session served ('' none yet)."""
        self.ended = False

    def take(self, status: SessionStatus) -> str:
        """``'begin'`` (a new session to serve), ``'end'`` (the session served is over) or
        ``''`` (nothing changes)."""
        if status.state in BEGUN:
            if status.session == self.session:
                return ''
            self.session, self.ended = status.session, False
            return 'begin'
        if status.state not in ENDED:
            return ''
        if status.session == self.session:
            if self.ended:
                return ''
            self.ended = True
            return 'end'
        if (not self.session or self.ended) and status.stamp_ns >= self.started_ns:
            self.session, self.ended = status.session, True
            return 'end'
        return ''


# --- the nodes' start and end lines on /rosout (checked by analysis/runs/bag_integrity) ---

def learner_ready_line(world: str, method: str, episodes: int, seed: int, where: str) -> str:
    return f'learner ready: world {world}, method {method}, {episodes} episodes, seed {seed}; ' \
           f'{where}'


def session_done_line(episodes: int, steps: int, elapsed: float, rate: float, helped: int,
                      extra: str = '') -> str:
    return (f'session done: {episodes} episodes, {steps} steps in {elapsed:.2f} s '
            f'({rate:.0f} steps/s), {helped} helped steps{extra}')


def supervisor_ready_line(method: Any, episodes: int, n_advisors: int) -> str:
    """``method``: the session's MethodConfig."""
    return (f'supervisor ready: method {method.method}, Lambda={method.lam:g}, '
            f'Omega={method.omega:g}, K={method.k}, {episodes} episodes, assessment '
            f'{method.assessment}, {n_advisors} advisor{"s" if n_advisors > 1 else ""}')


def simulator_ready_line(world: Any, env: Any) -> str:
    return (f'simulator ready: world {world.name} ({world.size}^3, {len(world.obstacles)} '
            f'obstacles), collision={env.collision}, max_steps={env.max_steps}')


def advisor_ready_line(index: int, service: str, advisor: Any, seed: int, world: str) -> str:
    """``advisor``: the advisor's AdvisorConfig."""
    return (f'advisor {index} ready on {service}: {advisor.model} tau={advisor.tau:g}, '
            f'view={advisor.view}, seed {seed}, world {world}')


START_LINES: dict[str, tuple[re.Pattern[str], tuple[str, ...]]] = {
    'supervisor': (re.compile(
        r'supervisor ready: method (\S+), Lambda=(\S+), Omega=(\S+), K=(\d+), (\d+) episodes'),
        ('method', 'lam', 'omega', 'k', 'episodes')),
    'learner': (re.compile(r'learner ready: world (\S+), method (\S+), (\d+) episodes, '
                           r'seed (\d+)'), ('world', 'method', 'episodes', 'seed')),
    'learner_done': (re.compile(r'session done: (\d+) episodes'), ('episodes',)),
    'simulator': (re.compile(r'simulator ready: world (\S+) .*collision=(\S+), '
                             r'max_steps=(\d+)'), ('world', 'collision', 'max_steps')),
    'advisor': (re.compile(r'advisor (\d+) ready on \S+ (\S+) tau=(\S+), view=(\S+), '
                           r'seed (\d+), world (\S+)'),
                ('index', 'model', 'tau', 'view', 'seed', 'world')),
}
"""The patterns of the lines above: kind -> (pattern, the keys of its groups)."""


__all__ = ['STUDY', 'STUDY_KEYS', 'SAFE_NAME', 'is_safe_name', 'check_study', 'encode_study',
           'decode_study', 'session_config_study', 'encode_session_config',
           'decode_session_config', 'MOVE_NAMES', 'STATE_INDEX',
           'encode_world', 'decode_world', 'encode_matched', 'decode_matched',
           'SESSION_STATUS_NAME', 'LEARNER_ADVICE', 'LEARNER_SUPERVISOR', 'WAITING', 'RUNNING',
           'DONE', 'FAILED', 'STOPPED', 'SESSION_STATES', 'BEGUN', 'ENDED', 'new_session_id',
           'is_session_id', 'SessionStatus', 'SessionTracker', 'learner_ready_line',
           'session_done_line', 'supervisor_ready_line', 'simulator_ready_line',
           'advisor_ready_line', 'START_LINES']
