"""The wire protocol of the node system: every name, layout and encoding (no rclpy here).

Every topic and service of a session is named here with its standard message type, and every
channel's payload is written and read here: by the nodes that send and receive it, by
``ccrl launch`` and the launch file, and by the bag analysis that reads the recorded messages
back, so the two sides can never disagree. Numbers travel as text in
``diagnostic_msgs/KeyValue`` (:func:`kv_text`); ``action`` and ``observation`` are arrays whose
positions only this module knows. ``msg_docs/`` documents each channel field by field
(``msg_docs/README.md`` lists them and their QoS); docs/reliability.md says what a node does
with a malformed message. The mode numbers are the supervisor's (``core/selftests.py``), the
cell numbering the world's (``GridWorld.index``): the wire carries cells, never states.
"""
from __future__ import annotations

import math
import re
import uuid
from dataclasses import dataclass
from typing import Any, Iterable, Mapping, NamedTuple, Sequence

from ccrl_ros.config import MAX_ADVISORS
from ccrl_ros.core.learner_session import FAULTS
from ccrl_ros.core.selftests import MODE_NAMES
from ccrl_ros.core.world import EVENT_COLLISION, EVENT_GOAL, EVENT_STEP, N_ACTIONS
from ccrl_ros.errors import AdviceError

N_MOVES = N_ACTIONS

# --- names: relative to the session's namespace unless they start with / ----------------

ACTION = 'action'
OBSERVATION = 'observation'
MODE = 'mode'
MODE_CURRENT = 'mode/current'
EPISODE_SUMMARY = 'episode_summary'
SESSION_CONFIG = 'session_config'
SESSION_STATUS = 'session_status'
WORLD = 'world'
WORLD_MARKERS = 'world_markers'
ROBOT_MARKER = 'robot_marker'
DIAGNOSTICS = '/diagnostics'
ROSOUT = '/rosout'
REQUEST_ADVICE = 'request_advice'
SERVICE_EVENTS = '_service_event'
"""The last part of a service's introspection topic (``<service>/_service_event``)."""
SELF_TEST = 'self_test'
RECORDER_STATUS = 'recorder/status'
START = '~/start'
"""The learner's start service (private name); from outside: :data:`LEARNER_START`."""
LEARNER_START = 'learner/start'
ADVICE_PROMPT = 'advice_prompt'
ADVICE_PROMPT_MARKER = 'advice_prompt_marker'
CMD_VEL = 'cmd_vel'
FRAME = 'grid'
"""The frame of every marker: one cell = 1 m, cell (x, y, z) the unit cube at its corner."""

STRING = 'std_msgs/msg/String'
STATUS = 'diagnostic_msgs/msg/DiagnosticStatus'
STATUS_ARRAY = 'diagnostic_msgs/msg/DiagnosticArray'
INT_ARRAY = 'std_msgs/msg/Int32MultiArray'
FLOAT_ARRAY = 'std_msgs/msg/Float64MultiArray'
ADVICE_EVENT = 'rcl_interfaces/srv/SetParameters_Event'
LOG = 'rcl_interfaces/msg/Log'

TYPES = {ACTION: INT_ARRAY, OBSERVATION: FLOAT_ARRAY, MODE: STATUS, MODE_CURRENT: STATUS,
         EPISODE_SUMMARY: STATUS, SESSION_CONFIG: STRING, SESSION_STATUS: STATUS,
         WORLD: STRING, WORLD_MARKERS: 'visualization_msgs/msg/MarkerArray',
         ROBOT_MARKER: 'visualization_msgs/msg/Marker', DIAGNOSTICS: STATUS_ARRAY,
         ROSOUT: LOG}
"""Topic -> message type of every topic a session publishes (besides the advice events)."""

ROBOT_TOPICS = (ACTION, OBSERVATION, MODE, EPISODE_SUMMARY, SESSION_CONFIG, WORLD,
                WORLD_MARKERS, ROBOT_MARKER)
"""One robot's topics that ``ccrl launch`` records (a fleet: the robot's own recorder) and
waits for the recorder to have matched before the session starts."""
SESSION_TOPICS = (ACTION, OBSERVATION, MODE, MODE_CURRENT, EPISODE_SUMMARY, SESSION_CONFIG,
                  SESSION_STATUS, WORLD, WORLD_MARKERS, ROBOT_MARKER)
"""Every topic of one session (the recorder closes once nobody publishes on them)."""
LEARNER_RECORDED = ROBOT_TOPICS[:5] + (SESSION_STATUS,) + ROBOT_TOPICS[5:] + (DIAGNOSTICS,)
"""What a learner with ``record`` waits for the recorder to have matched (besides the advice
events): the robot's topics, its session_status and /diagnostics."""
LAUNCH_RECORDED = ROBOT_TOPICS + (DIAGNOSTICS,)
"""What ``ccrl launch`` waits for one robot's recorder to have matched (besides the events)."""
ANALYSED = (SESSION_CONFIG, WORLD, MODE, EPISODE_SUMMARY, ACTION, OBSERVATION)
"""The topics every bag the analysis reads must hold."""
REQUIRED = {t: TYPES[t] for t in ANALYSED}


def advice_service(index: int, n_advisors: int) -> str:
    """The (relative) name of advisor ``index``'s service: ``request_advice`` when the session
    has one advisor, ``advisor_<index>/request_advice`` when it has several."""
    return REQUEST_ADVICE if n_advisors == 1 else f'advisor_{index}/{REQUEST_ADVICE}'


def events_topic(service: str) -> str:
    """The introspection topic of ``service``."""
    return f'{service}/{SERVICE_EVENTS}'


ADVICE_EVENTS = tuple([events_topic(REQUEST_ADVICE)] + [
    events_topic(advice_service(i, MAX_ADVISORS)) for i in range(MAX_ADVISORS)])
"""Relative topics of the advice events: one advisor's, then those of advisors 0..3 of a
session with several (advisor index = position - 1)."""
REQUEST_SENT, REQUEST_RECEIVED, RESPONSE_SENT, RESPONSE_RECEIVED = range(4)
"""``info.event_type`` of a service event (service_msgs/msg/ServiceEventInfo)."""


def event_advisor(topic: str) -> int | None:
    """The advisor index of a relative advice events topic (None: not one)."""
    if topic not in ADVICE_EVENTS:
        return None
    return max(ADVICE_EVENTS.index(topic) - 1, 0)


# --- KeyValue text --------------------------------------------------------------------------

def kv_text(value: Any) -> str:
    """A KeyValue value: ints as digits, floats round-trip exact (repr), bools lower-case."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return repr(value)
    return str(value)


def kv_bool(value: str) -> bool:
    """A KeyValue bool, as the nodes read it: ``true``, ``1`` or ``yes`` (any case)."""
    return value.strip().lower() in ('true', '1', 'yes')


def join_numbers(values: Iterable[Any]) -> str:
    """``'1,0'``: numbers as one KeyValue value (floats repr-exact)."""
    return ','.join(kv_text(v) for v in values)


def get_int(values: Mapping[str, str], key: str, default: Any = 0) -> Any:
    """``values[key]`` as an int; ``default`` if missing or unreadable (the analysis reads
    recorded messages leniently: a bad value is a finding, not a crash)."""
    try:
        return int(values[key])
    except (KeyError, ValueError):
        return default


def get_float(values: Mapping[str, str], key: str) -> float:
    """``values[key]`` as a float; NaN if missing or unreadable."""
    try:
        return float(values[key])
    except (KeyError, ValueError):
        return math.nan


def get_bool(values: Mapping[str, str], key: str) -> bool:
    """``values[key]`` as a bool (:func:`kv_bool`); false if missing."""
    return kv_bool(values.get(key, ''))


# --- action and observation (msg_docs/action.md, observation.md) --------------------------

RESET = -1
"""The move of an ``action`` that resets the world for a new episode."""
ACTION_FIELDS = ('episode', 'step', 'move')
OBSERVATION_FIELDS = ('episode', 'step', 'x', 'y', 'z', 'reward', 'event', 'terminal', 'done')
EVENTS = (EVENT_STEP, EVENT_GOAL, EVENT_COLLISION)


class Action(NamedTuple):
    """One ``action``: move ``move`` as step ``step`` of ``episode`` (RESET: the reset)."""

    episode: int
    step: int
    move: int

    @classmethod
    def of(cls, data: Sequence[Any]) -> Action:
        """The action of an array's three values (an Action is returned as it is)."""
        return data if isinstance(data, Action) else cls(*(int(v) for v in data))

    @property
    def is_reset(self) -> bool:
        return self.move == RESET


def action_data(episode: int, step: int, move: int) -> list[int]:
    """The ``data`` of an action message."""
    return [episode, step, move]


def decode_action(data: Sequence[Any]) -> Action | None:
    """The action of an array (None if it does not hold the three values)."""
    return Action.of(data) if len(data) == len(ACTION_FIELDS) else None


class Observation(NamedTuple):
    """One ``observation``: the values as sent (floats); equal to the plain tuple of them."""

    episode: float
    step: float
    x: float
    y: float
    z: float
    reward: float
    event: float
    terminal: float
    done: float

    @classmethod
    def of(cls, data: Sequence[Any]) -> Observation:
        """The observation of an array's nine values (an Observation is returned as it is)."""
        return data if isinstance(data, Observation) else cls(*(float(v) for v in data))

    @property
    def cell(self) -> tuple[int, int, int]:
        return (int(self.x), int(self.y), int(self.z))

    @property
    def ended(self) -> bool:
        """Whether the move this answers ended the episode (``done``)."""
        return self.done != 0.0

    @property
    def is_terminal(self) -> bool:
        return self.terminal != 0.0

    def describe(self) -> str:
        return (f'cell [{self.x:g}, {self.y:g}, {self.z:g}], step {self.step:g}, reward '
                f'{self.reward!r}, event {self.event:g}, terminal {self.terminal:g}, done '
                f'{self.done:g}')


def observation(episode: int, step: int, cell: Sequence[int], reward: float = 0.0,
                event: int = EVENT_STEP, terminal: bool = False, done: bool = False
                ) -> Observation:
    """The observation of ``cell`` at ``step`` (defaults: the reset's, the start cell)."""
    return Observation(float(episode), float(step), float(cell[0]), float(cell[1]),
                       float(cell[2]), float(reward), float(event), float(terminal),
                       float(done))


def write_observation(data: Any, episode: int, step: int, cell: Sequence[int],
                      reward: float = 0.0, event: int = EVENT_STEP, terminal: bool = False,
                      done: bool = False) -> None:
    """Write an observation into a message's ``data`` of nine values in place (the simulator
    reuses one message: no allocation per step)."""
    data[0], data[1] = float(episode), float(step)
    data[2], data[3], data[4] = float(cell[0]), float(cell[1]), float(cell[2])
    data[5], data[6], data[7], data[8] = (float(reward), float(event), float(terminal),
                                          float(done))


def decode_observation(data: Sequence[Any]) -> Observation | None:
    """The observation of an array (None if it does not hold the nine values)."""
    return Observation.of(data) if len(data) == len(OBSERVATION_FIELDS) else None


def observation_problem(data: Sequence[Any], size: int) -> str:
    """Why an observation array is malformed for a grid of ``size`` ('' if it is not)."""
    if len(data) != len(OBSERVATION_FIELDS):
        return f'expected {len(OBSERVATION_FIELDS)} values, got {len(data)}'
    values = [float(v) for v in data]
    for name, v in zip(OBSERVATION_FIELDS, values):
        if not math.isfinite(v):
            return f'{name} is {v!r}'
        if name != 'reward' and v != int(v):
            return f'{name} is {v!r}, expected an integer'
    obs = Observation(*values)
    if obs.episode < 1 or obs.step < 0:
        return f'episode {obs.episode:g}, step {obs.step:g}'
    if not all(0 <= c < size for c in (obs.x, obs.y, obs.z)):
        return f'cell [{obs.x:g}, {obs.y:g}, {obs.z:g}] outside the grid [0, {size - 1}]^3'
    if obs.event not in EVENTS:
        return f'unknown event {obs.event:g}'
    if obs.terminal not in (0.0, 1.0) or obs.done not in (0.0, 1.0):
        return 'terminal and done must be 0 or 1'
    return ''


# --- mode and mode/current (msg_docs/mode.md) -----------------------------------------------

MODE_STATUS = 'ccrl supervisor: mode'
SUPERVISOR_CONFIGURATION = 'ccrl supervisor: configuration'
SUPERVISOR_SELF_TEST = 'ccrl supervisor: self test'


def decision_values(decision: Any | None, *, session: str, rejected_at: int,
                    converged_at: int, episodes_done: int, instance: str,
                    advisor_ml: Iterable[int], advisor_refused: Iterable[bool],
                    advisor_trust: Iterable[float] | None = None) -> dict[str, Any]:
    """The values of a supervisor status: the decision (a ``core.selftests.Decision``, None at
    the session's end) and the supervisor's state."""
    values: dict[str, Any] = {}
    if decision is not None:
        values.update({'episode': decision.episode, 'mode': decision.mode,
                       'mode_name': decision.mode_name, 'ir': decision.ir,
                       't_c': decision.t_c, 't_p': decision.t_p, 'ml': decision.ml,
                       'order': join_numbers(decision.order)})
    if session:
        values['session'] = session
    values.update({'rejected_at': rejected_at, 'converged_at': converged_at,
                   'episodes_done': episodes_done, 'instance': instance,
                   'advisor_ml': join_numbers(advisor_ml),
                   'advisor_refused': join_numbers(advisor_refused)})
    if advisor_trust is not None:
        values['advisor_trust'] = join_numbers(advisor_trust)
    return values


def decision_message(decision: Any | None, episodes_done: int, ml: int) -> str:
    """The status line of a decision (None: the session is over)."""
    if decision is None:
        return f'session over after {episodes_done} episodes, ML={ml}'
    ir = 'undefined' if math.isnan(decision.ir) else f'{decision.ir:.3f}'
    return f'episode {decision.episode}: {decision.mode_name} (IR {ir}, ML {decision.ml})'


def parse_decision(values: Mapping[str, str]) -> tuple[int, int, int, str]:
    """(episode, mode, episodes_done, instance) of a mode message; KeyError or ValueError if
    malformed."""
    episode = int(values['episode'])
    mode = int(values['mode'])
    if not 0 <= mode < len(MODE_NAMES):
        raise ValueError(f'mode {mode} outside 0..{len(MODE_NAMES) - 1}')
    done = int(values.get('episodes_done', episode - 1))
    if done != episode - 1:
        raise ValueError(f'episodes_done {done} does not precede episode {episode}')
    return episode, mode, done, values.get('instance', '')


def parse_order(values: Mapping[str, str], n_advisors: int) -> tuple[int, ...]:
    """The ranking of a mode message (``order``: ``'1,0'``, most trusted first); all advisors
    by index when it has none (a fallback episode, a supervisor of one advisor). ValueError if
    it names an advisor twice or one outside 0..n_advisors-1."""
    text = values.get('order')
    if text is None:
        return tuple(range(n_advisors))
    order = tuple(int(p) for p in text.split(',')) if text.strip() else ()
    if len(set(order)) != len(order) or not all(0 <= i < n_advisors for i in order):
        raise ValueError(f'order {text!r}: expected distinct advisors in 0..{n_advisors - 1}')
    return order


def recorded_order(values: Mapping[str, str]) -> tuple[int, ...] | None:
    """The ranking a recorded decision carries (None: none recorded, or unreadable)."""
    text = values.get('order')
    if text is None:
        return None
    try:
        return tuple(int(x) for x in text.split(',')) if text.strip() else ()
    except ValueError:
        return None


def final_ml(values: Mapping[str, str]) -> int | None:
    """ML after the session from the supervisor's final status (``ml``, or its message's
    ``ML=m``); None if it does not say."""
    if 'ml' in values:
        return get_int(values, 'ml')
    msg = values.get('__message__', '')
    if 'ML=' in msg:
        try:
            return int(msg.rsplit('ML=', 1)[1].split()[0].rstrip(','))
        except ValueError:
            return None
    return None


# --- episode_summary (msg_docs/episode_summary.md) ------------------------------------------

EPISODE_STATUS = 'learner: episode'


def summary_values(row: Mapping[str, Any], session: str, replay: bool = False
                   ) -> dict[str, Any]:
    """The values of the summary of the learner's episode record ``row``."""
    values = {k: row[k] for k in ('episode', 'steps', 'reached', 'mode', 'helped',
                                  'requests', 'unavailable')}
    values['helped_by'] = join_numbers(row.get('helped_by', [row['helped']]))
    values.update({k: row.get(k, 0) for k in FAULTS})
    values['fallback'] = bool(row.get('fallback'))
    values['session'] = session
    if replay:
        values['replay'] = True
    return values


def summary_message(row: Mapping[str, Any], replay: bool = False) -> str:
    return (f'episode {row["episode"]}: {row["steps"]} steps, '
            f'{"goal" if row["reached"] else "no goal"}, {MODE_NAMES[row["mode"]]}'
            + (' (fallback)' if row.get('fallback') else '') + (' (replay)' if replay else ''))


def parse_counts(text: str, n: int) -> tuple[int, ...]:
    """The per-advisor counts ``'3,0'`` of a summary's ``helped_by``; ValueError if malformed."""
    parts = [p for p in text.split(',')] if text.strip() else []
    if len(parts) != n:
        raise ValueError(f'helped_by {text!r}: expected {n} comma-separated counts')
    counts = tuple(int(p) for p in parts)
    if any(c < 0 for c in counts):
        raise ValueError(f'helped_by {text!r}: negative count')
    return counts


@dataclass(frozen=True)
class Summary:
    """An episode summary as the supervisor takes it (:meth:`parse`)."""

    episode: int
    steps: int
    reached: bool
    helped: int
    mode: int | None
    fallback: bool
    helped_by: tuple[int, ...]

    @classmethod
    def parse(cls, values: Mapping[str, str], n_advisors: int) -> Summary:
        """KeyError, ValueError or AttributeError if a value is missing or malformed."""
        episode = int(values['episode'])
        steps = int(values['steps'])
        reached = values['reached'].strip().lower()
        if reached not in ('true', 'false', '1', '0'):
            raise ValueError(f'reached {values["reached"]!r}')
        helped = int(values['helped'])
        mode = int(values['mode']) if 'mode' in values else None
        fallback = kv_bool(values.get('fallback', 'false'))
        if 'helped_by' in values or n_advisors > 1:
            helped_by = parse_counts(values['helped_by'], n_advisors)
            if sum(helped_by) != helped:
                raise ValueError(f'helped_by {values["helped_by"]!r} does not add up to '
                                 f'helped {helped}')
        else:
            helped_by = (helped,)
        return cls(episode, steps, reached in ('true', '1'), helped, mode, fallback, helped_by)


def recorded_counts(values: Mapping[str, str], n: int) -> tuple[int, ...]:
    """Helped steps per advisor of a recorded summary (its ``helped_by``; without a readable
    one: all to advisor 0)."""
    helped = get_int(values, 'helped')
    try:
        counts = tuple(int(x) for x in values['helped_by'].split(','))
    except (KeyError, ValueError):
        counts = ()
    return counts if len(counts) == n else (helped,) + (0,) * (n - 1)


# --- session_config and world (msg_docs/session_config.md, world.md) -----------------------

def encode_session_config(cfg: Any) -> str:
    """The ``session_config`` text of a SessionConfig: its mapping as YAML."""
    import yaml
    return yaml.safe_dump(cfg.to_mapping(), sort_keys=False)


def decode_session_config(text: str, source: str = SESSION_CONFIG) -> Any:
    """The SessionConfig of a ``session_config`` text; CcrlError, TypeError or ValueError
    if it is none (errors name ``source``)."""
    from ccrl_ros.config import SessionConfig
    from ccrl_ros.yaml_input import read_yaml_text
    data = read_yaml_text(text, 'session_config')
    if not isinstance(data, dict):
        raise TypeError(f'expected a mapping, got {type(data).__name__}')
    return SessionConfig.from_mapping(data, source=source)


MOVE_NAMES = ('+x forward', '-x backward', '+y left', '-y right', '+z up', '-z down')
STATE_INDEX = '(x * size + y) * size + z'
"""How the world numbers the cells (``GridWorld.index``), as the ``world`` message says."""


def encode_world(world: Any, env: Any) -> str:
    """The ``world`` text: the world and the rules the simulator runs, as YAML."""
    import yaml
    doc = {'world': world.to_mapping(), 'env': env.to_mapping(), 'frame_id': FRAME,
           'state_index': STATE_INDEX, 'moves': list(MOVE_NAMES)}
    return yaml.safe_dump(doc, sort_keys=False)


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


# --- request_advice (msg_docs/request_advice.md, teleop.md) ---------------------------------

REQUEST_FIELDS = ('episode', 'step', 'x', 'y', 'z', 'requester', 'request_id', 'seed')
"""Named parameters of a request_advice request, in this order (``seed`` is optional for an
advisor: the requesting learner's session seed)."""
MAX_NAME = 256
"""Longest requester name accepted."""


def request_fields(episode: int, step: int, cell: Sequence[int], requester: str,
                   request_id: int, seed: int) -> dict[str, Any]:
    """The named parameters of a request, in :data:`REQUEST_FIELDS` order."""
    return dict(zip(REQUEST_FIELDS, (episode, step, int(cell[0]), int(cell[1]), int(cell[2]),
                                     requester, request_id, seed)))


def check_request(fields: Mapping[str, Any], size: int) -> dict[str, Any]:
    """A request's fields (name -> Python value), checked for a grid of ``size``: AdviceError
    names the first bad one. ``request_id`` defaults to 0, ``requester`` to ''."""
    out = dict(fields)
    for name in ('episode', 'step', 'x', 'y', 'z'):
        value = out.get(name)
        if isinstance(value, bool) or not isinstance(value, int):
            raise AdviceError(f'{name}: got {value!r}, expected an integer')
    if out['episode'] < 1 or out['step'] < 0:
        raise AdviceError(f'episode {out["episode"]}, step {out["step"]}: expected '
                          'episode >= 1 and step >= 0')
    cell = (out['x'], out['y'], out['z'])
    if not all(0 <= c < size for c in cell):
        raise AdviceError(f'cell {list(cell)} is outside the grid [0, {size - 1}]^3')
    rid = out.get('request_id', 0)
    if isinstance(rid, bool) or not isinstance(rid, int):
        raise AdviceError(f'request_id: got {rid!r}, expected an integer')
    out['request_id'] = rid
    requester = out.get('requester', '')
    if not isinstance(requester, str) or len(requester) > MAX_NAME:
        raise AdviceError(f'requester: got {str(requester)[:40]!r}, expected a name of at most '
                          f'{MAX_NAME} characters')
    seed = out.get('seed')
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int)
                             or not 0 <= seed < 2 ** 63):
        raise AdviceError(f'seed: got {seed!r}, expected an integer in [0, 2^63)')
    return out


def request_cell(fields: Mapping[str, Any]) -> tuple[int, int, int]:
    """The cell a request asks about (KeyError, TypeError or ValueError if it has none)."""
    return (int(fields['x']), int(fields['y']), int(fields['z']))


UNSEEN = 'no advice:'
"""How the why of a reply starts when the advisor has no advice for the state."""
IMPORTANCE = 'importance='
BAD_REQUEST = 'bad request:'
OUTSIDE_VIEW = 'the robot is outside the field of view'
ZERO_COMMAND = 'the operator sent a zero command'
SHUTTING_DOWN = 'the advisor is shutting down'
NO_ADVICE_KINDS = (('declined', 'zero command'), ('outside the view', 'field of view'),
                   ('superseded', 'superseded'), ('shutting down', 'shutting down'),
                   ('timed out', 'no command within'))
"""The kinds of "no advice" a reply gives, by a phrase of its text (the texts below)."""


def advice_reason(request_id: int, text: str) -> str:
    """The reply's ``reason``: ``request_id=<id> action=<k>`` or ``request_id=<id> <why>``."""
    return f'request_id={request_id} {text}'


def advice_text(move: int) -> str:
    """The text of a reply that carries ``move``."""
    return f'action={move}'


def no_advice(why: str) -> str:
    """The text of a reply without advice for the state (not a fault)."""
    return f'{UNSEEN} {why}'


def superseded(request_id: int) -> str:
    return no_advice(f'superseded by request {request_id}')


def no_command_within(timeout: float) -> str:
    return no_advice(f'no command within {timeout:g} s')


def bad_request(err: Any) -> str:
    return f'{BAD_REQUEST} {err}'


def no_advice_kind(text: str) -> str:
    """The kind of a "no advice" text (a key of :data:`NO_ADVICE_KINDS`, else 'no advice')."""
    return next((kind for kind, phrase in NO_ADVICE_KINDS if phrase in text), 'no advice')


def with_importance(text: str, importance: float | None) -> str:
    """``text`` with the `` importance=<x>`` tail (none for None)."""
    return text if importance is None else f'{text} {IMPORTANCE}{float(importance)!r}'


def split_importance(reason: str) -> tuple[str, float | None]:
    """(``reason`` without its importance tail, the importance or None if absent/unreadable)."""
    head, sep, tail = reason.rpartition(' ' + IMPORTANCE)
    if not sep or ' ' in tail:
        return reason, None
    try:
        value = float(tail)
    except ValueError:
        return reason, None
    return head, value if value == value and value >= 0.0 else None


def is_unseen(text: str) -> bool:
    """Whether the why of a reply without advice says the advisor has none for the state
    (rather than a bad request)."""
    return text.startswith(UNSEEN)


def decode_advice_reply(successful: bool, reason: str) -> tuple[int | None, int | None, str]:
    """(request id or None, the move or None, the text) of a ``request_advice`` reply; the
    importance tail is not part of the text (:func:`split_importance` reads it)."""
    reason, _importance = split_importance(reason)
    head, _, rest = reason.partition(' ')
    rid: int | None = None
    if head.startswith('request_id='):
        try:
            rid = int(head.split('=', 1)[1])
        except ValueError:
            rid = None
    if not successful:
        return rid, None, rest
    key, _, value = rest.partition('=')
    if key != 'action':
        return rid, None, f'malformed reply {rest!r}'
    try:
        move = int(value)
    except ValueError:
        return rid, None, f'malformed move {value!r}'
    if not 0 <= move < N_MOVES:
        return rid, None, f'move {move} outside 0..{N_MOVES - 1}'
    return rid, move, rest


def parse_advice_reply(successful: bool, reason: str, request_id: int
                       ) -> tuple[bool, int | None, str]:
    """(is this the reply to ``request_id``, the move or None, the text) of a reply."""
    if reason.partition(' ')[0] != f'request_id={request_id}':
        return False, None, reason
    _rid, move, text = decode_advice_reply(successful, reason)
    return True, move, text


# --- the teleop prompt (msg_docs/teleop.md) --------------------------------------------------

PROMPT_IDLE = 'no request waiting'
PROMPT_STOPPED = 'teleop advisor stopped'


def prompt_head(request_id: int, requester: str, episode: int, step: int) -> str:
    return (f'ADVICE WANTED: request {request_id} from {requester} (episode {episode}, step '
            f'{step})')


def prompt_time_left(block: str, seconds: int) -> str:
    """``advice_prompt`` while a request waits: its block and the seconds left."""
    return f'{block}\ntime left: {seconds} s'


def prompt_outcome(request_id: int, text: str, still_waiting: bool) -> str:
    """``advice_prompt`` once a request is answered (``text``: the advice or the why)."""
    return f'request {request_id}: {text}' + ('' if still_waiting else f'\n{PROMPT_IDLE}')


def prompt_marker_text(request_id: int, seconds: int) -> str:
    return f'ADVICE WANTED (request {request_id})\n{seconds} s left'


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
                 'exit_code')

    def __init__(self, session: str, state: str, stamp_ns: int, episodes: int = 0,
                 episodes_done: int = 0, record: bool = False, exit_code: int = 0) -> None:
        self.session, self.state, self.stamp_ns = session, state, stamp_ns
        self.episodes, self.episodes_done = episodes, episodes_done
        self.record, self.exit_code = record, exit_code

    def values(self) -> dict[str, Any]:
        return {'session': self.session, 'state': self.state, 'stamp_ns': self.stamp_ns,
                'episodes': self.episodes, 'episodes_done': self.episodes_done,
                'record': self.record, 'exit_code': self.exit_code}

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
                   integer('exit_code'))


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


# --- the nodes' start and end lines on /rosout (checked by analysis/bag_integrity) ----------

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
