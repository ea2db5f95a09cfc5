"""The per-episode record of a run, extracted from its bag (rosbags only, no rclpy).

:func:`load_run` reads one ROS run recorded by ``ccrl launch`` (or any recorder of the same
topics, under one namespace) and returns a :class:`RecordedRun`: the session's configuration,
the world and rules the simulator ran, every decision, summary, move with its observation and
advice call, each message decoded by ``ccrl_ros/protocol/``. A resumed session's
continuation bags are read with it; a bag missing messages is read for every complete episode,
saying exactly what is missing; a bag holding a later session too is read for its first.
docs/analysis.md ("A run, from its bag") says what a bag must hold, when an episode is
complete and what each column of ``episodes.csv`` (:class:`EpisodeRow`) means.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterable

import numpy as np

from ccrl_ros import protocol
from ccrl_ros.config import EnvConfig, SessionConfig
from ccrl_ros.core.learner import greedy_action, q_update
from ccrl_ros.core.selftests import MODE_GUIDED, MODE_NAMES, MODE_REJECTED
from ccrl_ros.core.world import EVENT_GOAL, GridWorld, Transitions
from ccrl_ros.errors import BagError, CcrlError
from ccrl_ros.protocol import (ADVICE_EVENT, ADVICE_EVENTS, LOG, REQUIRED, STATUS,
                               STATUS_ARRAY, Action, Observation, decode_advice_reply,
                               get_bool, get_float, get_int, split_importance)

if TYPE_CHECKING:
    from ccrl_ros.bag.salvage import SalvageReport

Cell = tuple[int, int, int]
PARAMETER_STRING = 4
"""``rcl_interfaces/msg/ParameterType`` of a string (a request's ``requester``)."""

CSV_COLUMNS = ('episode', 'steps', 'reached', 'mode', 'mode_name', 'guided', 'helped',
               'requests', 'advice_answered', 'advice_unavailable', 'advice_ignored',
               'advice_rejected', 'ir', 't_c', 't_p', 'ml', 'ml_after', 'helped_by', 'order')


@dataclass
class Move:
    """One recorded move: the action and the observation that answered it."""

    step: int
    """Index of the move in its episode (0 for the first), as in the action."""
    state: int
    """The robot's state before the move."""
    action: int
    obs: Observation
    """The observation that answered the move."""
    next_state: int
    """The state the observation reports."""

    @property
    def reward(self) -> float:
        return float(self.obs.reward)

    @property
    def event(self) -> int:
        return int(self.obs.event)

    @property
    def terminal(self) -> bool:
        return self.obs.is_terminal

    @property
    def done(self) -> bool:
        return self.obs.ended


@dataclass
class AdviceCall:
    """One request_advice call as the introspection events recorded it."""

    request_id: int
    episode: int
    step: int
    cell: tuple[int, int, int]
    replied: bool = False
    successful: bool = False
    reason: str = ''
    move: int | None = None
    """The move the reply carried (None: no advice, a bad reply, or no reply recorded)."""
    advisor: int = 0
    """Index of the advisor called (from the service's name)."""
    importance: float | None = None
    """The teacher's importance of the state the reply carried (None: none)."""
    stamps: dict[int, int] = field(default_factory=dict)
    """``info.stamp`` (ns) of its events by event type (0 sent, 1 received, 2 replied, 3 reply
    received), as recorded."""


@dataclass
class Episode:
    """Everything recorded about one episode."""

    episode: int
    decision: dict[str, str] | None = None
    summary: dict[str, str] | None = None
    actions: list[Action] = field(default_factory=list)
    observations: list[Observation] = field(default_factory=list)
    moves: list[Move] = field(default_factory=list)
    calls: dict[int, list[AdviceCall]] = field(default_factory=dict)
    """Advice calls of this episode by step, in the order they were made (several advisors:
    the next is called when one has no advice)."""

    def answer(self, step: int) -> AdviceCall | None:
        """The call of ``step`` whose move the learner could execute: the first that carried
        a move (None: none did, or no call)."""
        return next((c for c in self.calls.get(step, ()) if c.move is not None), None)

    def helped_counts(self, n: int) -> tuple[int, ...]:
        """Helped steps per advisor (the summary's ``helped_by``; without it: all to advisor
        0)."""
        return protocol.recorded_counts(self.summary or {}, n)

    @property
    def recorded_steps(self) -> int | None:
        """The episode's length in moves as its summary says (None without a summary)."""
        if self.summary is None or 'steps' not in self.summary:
            return None
        return get_int(self.summary, 'steps')

    def by_step(self) -> tuple[dict[int, Action], dict[int, Observation]]:
        """The recorded actions and observations by position: 0 the reset and the start cell
        it answered, k the move of step k-1 and the observation of step k."""
        actions: dict[int, Action] = {}
        for act in map(Action.of, self.actions):
            actions.setdefault(0 if act.is_reset else act.step + 1, act)
        observations: dict[int, Observation] = {}
        for obs in map(Observation.of, self.observations):
            observations.setdefault(int(obs.step), obs)
        return actions, observations

    def gaps(self) -> str:
        """Exactly what the bag lacks of this (incomplete) episode, e.g. ``first 173 of 201
        actions not recorded; no episode_summary`` ('' if nothing is missing)."""
        parts = []
        if self.decision is None:
            parts.append('no decision on mode recorded')
        actions, observations = self.by_step()
        steps = self.recorded_steps
        ended = [k for k, o in observations.items() if o.ended]
        if steps is None and ended:
            steps = min(ended)
        if steps is not None:
            total: int | None = steps + 1
            end = steps + 1
        else:
            last = max(list(actions) + list(observations), default=-1)
            parts.append(f'not recorded after move {last}' if last > 0 else
                         'not recorded after its reset' if last == 0 else 'no move recorded')
            total, end = None, last + 1
        missing_a = [k for k in range(end) if k not in actions]
        missing_o = [k for k in range(end) if k not in observations]
        if missing_a and missing_a == missing_o:
            parts.append(describe_missing(missing_a, total, 'action', 'observation'))
        else:
            for noun, missing in (('action', missing_a), ('observation', missing_o)):
                if missing:
                    parts.append(describe_missing(missing, total, noun))
        if self.summary is None:
            parts.append('no episode_summary recorded')
        if not parts:
            return self.missing()
        return '; '.join(parts)

    def missing(self) -> str:
        """Why this episode is not complete ('' if it is)."""
        if self.decision is None:
            return 'no decision on mode'
        if not self.observations or not self.actions:
            return 'no reset recorded'
        if not self.moves or not self.moves[-1].done:
            return f'{len(self.moves)} moves recorded, the episode did not end'
        if len(self.actions) != len(self.observations):
            return f'{len(self.actions)} actions but {len(self.observations)} observations'
        actions, observations = self.by_step()
        end = min(k for k, o in observations.items() if o.ended) if any(
            o.ended for o in observations.values()) else len(self.moves)
        if any(k not in actions or k not in observations for k in range(end + 1)):
            return self.gaps()
        if self.summary is None:
            return 'no episode_summary'
        return ''


@dataclass
class EpisodeRow:
    """One line of ``episodes.csv`` (see the module docstring)."""

    episode: int
    steps: int
    reached: bool
    mode: int
    helped: int
    requests: int
    advice_answered: int | None
    advice_unavailable: int
    advice_ignored: int | None
    ir: float
    t_c: float
    t_p: float
    ml: int
    ml_after: int | None
    helped_by: str = ''
    order: str = ''

    @property
    def mode_name(self) -> str:
        return MODE_NAMES[self.mode] if 0 <= self.mode < len(MODE_NAMES) else str(self.mode)

    @property
    def guided(self) -> bool:
        return self.mode == MODE_GUIDED

    @property
    def advice_rejected(self) -> bool:
        return self.mode == MODE_REJECTED

    def as_dict(self) -> dict[str, Any]:
        return {name: getattr(self, name) for name in CSV_COLUMNS}


@dataclass
class RecordedRun:
    """A run read from a bag; ``episodes`` are the complete ones, in order (with gaps where
    the bag lacks messages: ``incomplete``, ``absent``)."""

    path: Path
    namespace: str
    config: SessionConfig
    world: GridWorld
    env: EnvConfig
    """The rules the simulator published (the audit compares them with ``config.env``)."""
    world_doc: dict[str, Any]
    episodes: list[Episode]
    partial: Episode | None
    """The first episode that is not complete, if the bag holds any of it."""
    warnings: list[str]
    has_advice_events: bool
    final_status: dict[str, str] | None
    """The supervisor's last /diagnostics status ('session over ...'), if recorded."""
    decisions: dict[int, list[dict[str, str]]] = field(default_factory=dict)
    """Every recorded decision by episode (several if the supervisor repeated one)."""
    summaries: dict[int, list[dict[str, str]]] = field(default_factory=dict)
    message_counts: dict[str, int] = field(default_factory=dict)
    logs: list[tuple[str, str]] = field(default_factory=list)
    """``(logger name, text)`` of every /rosout line (bag_integrity compares the nodes' start
    lines with the session_config)."""
    incomplete: dict[int, Episode] = field(default_factory=dict)
    """The episodes the bag holds in part, by number (``Episode.gaps`` says what is
    missing)."""
    absent: list[int] = field(default_factory=list)
    """Episodes of the session of which the bag holds nothing."""
    session: str = ''
    """The session's identity (msg_docs/session_status.md; '' in older bags)."""
    config_episodes: int | None = None
    """The episode count session_config gives, when the run is read for another one (the
    count the rest of the recording states: ``load_run(episodes=...)``); None otherwise."""

    # -- derived ---------------------------------------------------------------------------

    @property
    def label(self) -> str:
        return run_label(self.path)

    @property
    def complete(self) -> bool:
        return len(self.episodes) == self.config.episodes

    @property
    def numbers(self) -> list[int]:
        """The numbers of the complete episodes."""
        return [ep.episode for ep in self.episodes]

    def missing_text(self) -> str:
        """What the bag lacks of the session, e.g. ``episode 1 incomplete (first 173 of 201
        actions not recorded)`` ('' if nothing)."""
        parts = [f'episode {n} incomplete ({ep.gaps()})'
                 for n, ep in sorted(self.incomplete.items())]
        if self.absent:
            many = len(self.absent) > 1
            parts.append(f'episode{"s" if many else ""} {ranges(self.absent)} not recorded')
        return '; '.join(parts)

    def transitions(self) -> Transitions:
        return self.world.compile(self.env)

    def rows(self) -> list[EpisodeRow]:
        rows = []
        for i, ep in enumerate(self.episodes):
            s, d = ep.summary or {}, ep.decision or {}
            helped = get_int(s, 'helped')
            answered = (sum(1 for cs in ep.calls.values() for c in cs if c.move is not None)
                        if self.has_advice_events else None)
            nxt = self.decisions.get(ep.episode + 1)
            if nxt:
                ml_after: int | None = get_int(nxt[0], 'ml')
            elif ep.episode == self.config.episodes:
                ml_after = self.final_ml()
            else:
                ml_after = None
            rows.append(EpisodeRow(
                episode=ep.episode, steps=get_int(s, 'steps'), reached=get_bool(s, 'reached'),
                mode=get_int(s, 'mode'), helped=helped, requests=get_int(s, 'requests'),
                advice_answered=answered, advice_unavailable=get_int(s, 'unavailable'),
                advice_ignored=None if answered is None else max(answered - helped, 0),
                ir=get_float(d, 'ir'), t_c=get_float(d, 't_c'), t_p=get_float(d, 't_p'),
                ml=get_int(d, 'ml'), ml_after=ml_after,
                helped_by=s.get('helped_by', str(helped)).replace(',', ';'),
                order=d.get('order', '').replace(',', ';')))
        return rows

    @property
    def n_advisors(self) -> int:
        return len(self.config.advisor_list)

    def helped_by(self) -> list[tuple[int, ...]]:
        """Helped steps per advisor of each complete episode (the summaries' ``helped_by``;
        a summary without it: all helped steps to advisor 0)."""
        return [ep.helped_counts(self.n_advisors) for ep in self.episodes]

    def final_ml(self) -> int | None:
        """ML after the session's last episode: the final status's (its message ends
        ``ML=m``), else unknown."""
        if self.final_status is not None and self.complete:
            return protocol.final_ml(self.final_status)
        return None

    def replay_q(self) -> np.ndarray:
        """The learner's Q table after the complete episodes: every recorded transition
        replayed through the core's Q-learning update with the session's alpha and gamma
        (the learner's own table only if the bag misses no episode: ``complete``)."""
        q = np.zeros((self.world.n_states, 6), dtype=np.float64)
        alpha, gamma = self.config.learner.alpha, self.config.learner.gamma
        for ep in self.episodes:
            for m in ep.moves:
                q_update(q, m.state, m.action, m.reward, m.next_state, m.terminal, alpha, gamma)
        return q

    def greedy_path(self, q: np.ndarray | None = None) -> tuple[list[Cell], int]:
        """Cells of the final greedy path (argmax Q from the start, ties to the lowest move)
        and its length in steps (-1 if it does not reach the goal within the step limit)."""
        q = self.replay_q() if q is None else q
        trans = self.transitions()
        s = trans.start
        cells = [self.world.cell(s)]
        seen = {s}
        for t in range(trans.max_steps):
            a = greedy_action(q[s])
            s2 = int(trans.next_state[s, a])
            if trans.event[s, a] == EVENT_GOAL:
                cells.append(self.world.cell(s2))
                return cells, t + 1
            if trans.terminal[s, a]:
                return cells, -1
            cells.append(self.world.cell(s2))
            if s2 in seen:       # a loop: the greedy policy never arrives
                return cells, -1
            seen.add(s2)
            s = s2
        return cells, -1


# -- reading ---------------------------------------------------------------------------------

def ranges(numbers: Iterable[int]) -> str:
    """``1-3, 7, 9-12``: sorted numbers as ranges."""
    out: list[str] = []
    run: list[int] = []
    for n in sorted(set(numbers)):
        if run and n == run[-1] + 1:
            run.append(n)
            continue
        if run:
            out.append(f'{run[0]}-{run[-1]}' if len(run) > 1 else str(run[0]))
        run = [n]
    if run:
        out.append(f'{run[0]}-{run[-1]}' if len(run) > 1 else str(run[0]))
    return ', '.join(out)


def describe_missing(missing: list[int], total: int | None, noun: str, also: str = '') -> str:
    """``first 173 of 201 actions not recorded`` (positions 0 .. total-1 of the episode's
    messages, 0 the reset and the start cell, k the k-th move and its observation); ``also``:
    a second kind of message missing at the same positions."""
    k = len(missing)
    plural = noun + ('s' if k != 1 else '') + (f' and {also}s' if also else '')
    of = f' of {total}' if total is not None else ''
    if total is not None and k == total:
        return f'none of its {total} {plural} recorded'
    if missing == list(range(k)):
        return f'first {k}{of} {plural} not recorded'
    if total is not None and missing == list(range(total - k, total)):
        return f'last {k}{of} {plural} not recorded'
    moves = [m for m in missing if m]
    where = (f'move{"s" if len(moves) > 1 else ""} {ranges(moves)}' if moves else '') + (
        (' and ' if moves else '') + 'the reset' if 0 in missing else '')
    return f'{k}{of} {plural} not recorded ({where})'


def run_label(path: Path | str) -> str:
    """A short name for a bag: its folder, or the session folder for launcher bags (whose
    folder is called ``bag``)."""
    p = Path(path).resolve()
    if p.suffix == '.mcap':
        p = p.parent
    return (p.parent.name if p.name == 'bag' and p.parent.name else p.name) or 'bag'


def _nanoseconds(stamp: Any) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _kv(msg: Any) -> dict[str, str]:
    out = {str(p.key): str(p.value) for p in msg.values}
    out['__message__'] = str(msg.message)
    return out


def parse_reply(successful: bool, reason: str) -> tuple[int | None, int | None]:
    """(request id, move or None) of a request_advice reply ``reason`` (msg_docs)."""
    rid, move, _text = decode_advice_reply(successful, reason)
    return rid, move


def _params(request: Any) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for p in request.parameters:
        v = p.value
        out[str(p.name)] = (v.string_value if int(v.type) == PARAMETER_STRING
                            else int(v.integer_value))
    return out


def pick_namespace(path: Path, topics: Iterable[str], namespace: str | None) -> str:
    """The namespace of the run to read: ``namespace`` if given, else the only one whose
    topics include every required one."""
    have = set(topics)
    if namespace is not None:
        ns = '/' + namespace.strip('/') if namespace.strip('/') else ''
        missing = [t for t in REQUIRED if f'{ns}/{t}' not in have]
        if missing:
            raise BagError(f'{path}: no run under namespace {ns or "/"} (missing '
                           f'{", ".join(f"{ns}/{t}" for t in missing)})')
        return ns
    candidates = sorted(t[:-len('/action')] for t in have if t.endswith('/action'))
    full = [ns for ns in candidates if all(f'{ns}/{t}' in have for t in REQUIRED)]
    if len(full) > 1:
        raise BagError(f'{path}: the bag holds {len(full)} runs (namespaces '
                       f'{", ".join(n or "/" for n in full)}); choose one with --namespace')
    if not full:
        missing = sorted({t for t in REQUIRED if not any(x == '/' + t or x.endswith('/' + t)
                                                         for x in have)})
        if missing:
            raise BagError(f'{path}: not a ccrl_ros run: missing topic(s) '
                           f'{", ".join(missing)} (the bag has: {", ".join(sorted(have))})')
        raise BagError(f'{path}: not a ccrl_ros run: no namespace holds all of '
                       f'{", ".join(REQUIRED)}')
    return full[0]


def continuation_bags(path: Path) -> list[Path]:
    """The bags of a session resumed by ``ccrl launch --resume``: ``bag_2``, ``bag_3``, ...
    beside a bag folder called ``bag``, in order (none for any other bag)."""
    if path.name != 'bag' or not path.is_dir():
        return []
    out = []
    n = 2
    while (path.parent / f'bag_{n}').is_dir():
        out.append(path.parent / f'bag_{n}')
        n += 1
    return out


def lost_data(salvage: Any) -> bool:
    """Whether a bag's salvage report (None for an intact bag) says messages were lost: damage
    that dropped data, messages short of its metadata's count, or an incomplete tail."""
    if salvage is None:
        return False
    return bool(salvage.problems or (salvage.lost_messages or 0) > 0 or salvage.bytes_lost)


def load_run(path: Path | str, namespace: str | None = None,
             episodes: int | None = None) -> RecordedRun:
    """Read the run in the bag at ``path`` (see the module docstring), with its continuation
    bags if the session was resumed; ``BagError`` lines for what cannot be analysed, warnings
    for what is missing. ``episodes``: read the session as one of that many episodes instead
    of session_config's count (a recording that disagrees with itself, bag_integrity)."""
    import warnings as _warnings

    from ccrl_ros.bag.reader import BagWarning, open_bag
    path = Path(path)
    reader: _Collector | None = None
    warnings: list[str] = []
    counts: dict[str, int] = {}
    has_events = False
    lost = False     # some part's salvage lost messages (a warning alone need not: an index)
    ns = ''
    for part in [path] + continuation_bags(path):
        with _warnings.catch_warnings():
            _warnings.simplefilter('ignore', BagWarning)  # collected in run.warnings instead
            bag = open_bag(part)
        with bag:
            if reader is None:
                try:
                    ns = pick_namespace(path, bag.topics, namespace)
                except BagError as err:
                    raise _not_a_run(part, bag.salvage, err) from None
                reader = _Collector(path, ns)
            wanted = {f'{ns}/{t}': ty for t, ty in REQUIRED.items()}
            events = [f'{ns}/{t}' for t in ADVICE_EVENTS if f'{ns}/{t}' in bag.topics]
            for t in events:
                wanted[t] = ADVICE_EVENT
            has_events = has_events or bool(events)
            status_topic = f'{ns}/{protocol.SESSION_STATUS}'
            if bag.topics.get(status_topic) == STATUS:
                wanted[status_topic] = STATUS
            if bag.topics.get(protocol.DIAGNOSTICS) == STATUS_ARRAY:
                wanted[protocol.DIAGNOSTICS] = STATUS_ARRAY
            if bag.topics.get(protocol.ROSOUT) == LOG:
                wanted[protocol.ROSOUT] = LOG
            bag.check(wanted)
            for topic, _stamp, msg in bag.messages(list(wanted)):
                own = topic in (protocol.DIAGNOSTICS, protocol.ROSOUT)
                reader.take(topic if own else topic[len(ns):], msg)
            warnings += list(bag.warnings)
            lost = lost or lost_data(bag.salvage)
            for t in wanted:
                counts[t] = counts.get(t, 0) + bag.counts.get(t, 0)
    assert reader is not None
    try:
        return reader.finish(warnings, has_events, counts, episodes, lost=lost)
    except BagError as err:
        if not warnings:
            raise
        # Say why the bag lacks what the analysis needs (a dropped chunk, a lost tail).
        why = '; '.join(w.removeprefix(f'{path}: ') for w in warnings)
        raise BagError(f'{err.args[0] if err.args else err} ({why})') from None


def _not_a_run(path: Path, report: SalvageReport | None, err: BagError) -> BagError:
    """Why the bag at ``path`` holds no run: ``err``, unless it was read from a salvaged copy
    (then it is damage, and what the salvage found is said instead)."""
    if report is None:
        return err
    if report.messages:
        return BagError(f'{err} (the bag is damaged: {report.summary()})')
    what = 'a ccrl_ros recording' if report.recording_id else 'the bag'
    expected = (f'; metadata.yaml counts {report.expected_messages}'
                if report.expected_messages else '')
    files = ', '.join(report.files)
    if report.truncated:
        return BagError(f'{path}: {what} is truncated before its first chunk: {files} holds '
                        f'{report.bytes_total} bytes and none of its messages{expected} '
                        f'({"; ".join(report.problems) or "no record after the header"})')
    return BagError(f'{path}: {what} is damaged: none of its messages can be read{expected} '
                    f'({"; ".join(report.problems) or report.summary()})')


class _Collector:
    """Builds a RecordedRun from the messages of one pass over the bag."""

    def __init__(self, path: Path, ns: str) -> None:
        self.path = path
        self.ns = ns
        self.config_text: str | None = None
        self.world_text: str | None = None
        self.decisions: dict[int, list[dict[str, str]]] = {}
        self.summaries: dict[int, list[dict[str, str]]] = {}
        self.actions: dict[int, list[Action]] = {}
        self.observations: dict[int, list[Observation]] = {}
        self.requests: dict[int, AdviceCall] = {}
        self.server_requests: dict[int, AdviceCall] = {}
        self.replies: dict[int, tuple[bool, str]] = {}
        self.server_replies: dict[int, tuple[bool, str]] = {}
        self.stamps: dict[tuple[int, int], int] = {}
        self.final_status: dict[str, str] | None = None
        self.logs: list[tuple[str, str]] = []
        self.session = ''
        """The session read (the first one the bag names)."""
        self.others: list[str] = []
        """Later sessions the bag also holds (not read: see the module docstring)."""

    def same_session(self, values: dict[str, str]) -> bool:
        """Whether tagged values belong to the session read (the first tag seen sets it)."""
        sid = values.get('session', '')
        if not sid:
            return True
        if not self.session:
            self.session = sid
        return sid == self.session

    def take(self, topic: str, msg: Any) -> None:
        rel = topic[1:]
        if rel == protocol.SESSION_STATUS:
            values = _kv(msg)
            if not self.same_session(values) and values['session'] not in self.others:
                self.others.append(values['session'])
            return
        if self.others:
            return  # the next session began: the rest of the bag is not this run's
        advisor = protocol.event_advisor(rel)
        if topic == protocol.ROSOUT:
            self.logs.append((str(msg.name), str(msg.msg)))
        elif rel == protocol.ACTION:
            act = protocol.decode_action(msg.data)
            if act is not None:
                if act.is_reset and self.actions.get(act.episode):
                    # The episode again from its start: a resumed learner re-runs the episode
                    # it was killed in (the first run's part is in the bag before).
                    self.actions[act.episode] = []
                self.actions.setdefault(act.episode, []).append(act)
        elif rel == protocol.OBSERVATION:
            obs = protocol.decode_observation(msg.data)
            if obs is not None:
                episode = int(obs.episode)
                if obs.step == 0 and self.observations.get(episode):
                    # The re-run's start (the reset's reply), found in the observations'
                    # own order: the recorder can take the simulator's reply before the
                    # learner's reset it answers (two writers; seen in a resumed run, whose
                    # reset then cleared its own first observation).
                    self.observations[episode] = []
                self.observations.setdefault(episode, []).append(obs)
        elif advisor is not None:
            self.take_event(msg, advisor)
        elif rel == protocol.MODE:
            values = _kv(msg)
            # A supervisor's history of an earlier session is not this run's.
            if 'episode' in values and values.get('session', '') in ('', self.session):
                self.decisions.setdefault(get_int(values, 'episode'), []).append(values)
        elif rel == protocol.EPISODE_SUMMARY:
            values = _kv(msg)
            if not self.same_session(values):
                if values['session'] not in self.others:
                    self.others.append(values['session'])
                return
            # A replay (republished for a restarted supervisor) repeats a recorded summary.
            if 'episode' in values and not get_bool(values, 'replay'):
                self.summaries.setdefault(get_int(values, 'episode'), []).append(values)
        elif rel == protocol.SESSION_CONFIG:
            self.config_text = str(msg.data)
        elif rel == protocol.WORLD:
            self.world_text = str(msg.data)
        elif topic == protocol.DIAGNOSTICS:
            for status in msg.status:
                if str(status.hardware_id) in (self.ns, self.ns or '/'):
                    values = _kv(status)
                    if 'episode' not in values and 'episodes_done' in values:
                        self.final_status = values

    def take_event(self, msg: Any, advisor: int) -> None:
        kind = int(msg.info.event_type)
        if kind in (protocol.REQUEST_SENT, protocol.REQUEST_RECEIVED) and msg.request:
            p = _params(msg.request[0])
            try:
                call = AdviceCall(request_id=int(p['request_id']), episode=int(p['episode']),
                                  step=int(p['step']),
                                  cell=(int(p['x']), int(p['y']), int(p['z'])),
                                  advisor=advisor)
            except (KeyError, TypeError, ValueError):
                return
            (self.requests if kind == protocol.REQUEST_SENT else self.server_requests).setdefault(
                call.request_id, call)
            self.stamps.setdefault((call.request_id, kind), _nanoseconds(msg.info.stamp))
        elif kind in (protocol.RESPONSE_SENT, protocol.RESPONSE_RECEIVED) and msg.response \
                and msg.response[0].results:
            result = msg.response[0].results[0]
            rid, _move = parse_reply(bool(result.successful), str(result.reason))
            if rid is not None:
                (self.replies if kind == protocol.RESPONSE_RECEIVED
                 else self.server_replies).setdefault(
                    rid, (bool(result.successful), str(result.reason)))
                self.stamps.setdefault((rid, kind), _nanoseconds(msg.info.stamp))

    def _load_config(self) -> SessionConfig:
        if self.config_text is None:
            raise BagError(f"{self.path}: no session_config message: the run's configuration "
                           'is unknown')
        try:
            return protocol.decode_session_config(self.config_text)
        except (CcrlError, TypeError, ValueError) as err:
            raise BagError(f'{self.path}: unreadable session_config: '
                           f'{" ".join(str(err).split())}') from None

    def _load_world(self) -> tuple[dict[str, Any], GridWorld, EnvConfig]:
        if self.world_text is None:
            raise BagError(f'{self.path}: no world message: the world the run used is unknown')
        try:
            doc, world, env = protocol.decode_world(self.world_text)
        except (CcrlError, TypeError, ValueError) as err:
            raise BagError(f'{self.path}: unreadable world message: '
                           f'{" ".join(str(err).split())}') from None
        return doc, world, env

    def finish(self, warnings: list[str], has_events: bool, counts: dict[str, int],
               n_episodes: int | None = None, lost: bool = False) -> RecordedRun:
        """``lost``: the bag's salvage lost messages (only then are missing episodes blamed on
        its damage; a rebuilt index, say, loses nothing)."""
        config = self._load_config()
        config_episodes = None
        if n_episodes is not None and n_episodes != config.episodes:
            config_episodes, config = config.episodes, config.replace(episodes=n_episodes)
        doc, world, env = self._load_world()
        calls: dict[int, AdviceCall] = {}
        for rid in set(self.requests) | set(self.server_requests):
            call = self.requests.get(rid) or self.server_requests[rid]
            reply = self.replies.get(rid) or self.server_replies.get(rid)
            if reply is not None:
                call.replied = True
                call.successful, call.reason = reply
                call.move = parse_reply(*reply)[1]
                call.importance = split_importance(call.reason)[1]
            call.stamps = {k: self.stamps[(rid, k)] for k in range(4) if (rid, k) in self.stamps}
            calls[rid] = call
        by_step: dict[tuple[int, int], list[AdviceCall]] = {}
        for rid in sorted(calls):
            c = calls[rid]
            by_step.setdefault((c.episode, c.step), []).append(c)

        episodes: list[Episode] = []
        incomplete: dict[int, Episode] = {}
        absent: list[int] = []
        for n in range(1, config.episodes + 1):
            ep = Episode(episode=n)
            if self.decisions.get(n):
                ep.decision = self.decisions[n][0]
            if self.summaries.get(n):
                ep.summary = self.summaries[n][0]
            ep.actions = self.actions.get(n, [])
            ep.observations = self.observations.get(n, [])
            state = None
            for act, obs in zip(ep.actions, ep.observations):
                s2 = world.index(obs.cell)
                if not act.is_reset and state is not None:
                    ep.moves.append(Move(step=act.step, state=state, action=act.move, obs=obs,
                                         next_state=s2))
                state = s2
            ep.calls = {step: c for (e, step), c in by_step.items() if e == n}
            if not ep.missing():
                episodes.append(ep)
            elif ep.actions or ep.observations or ep.decision or ep.summary or ep.calls:
                incomplete[n] = ep
            else:
                absent.append(n)
        partial = incomplete[min(incomplete)] if incomplete else None
        if not episodes:
            first = min(incomplete) if incomplete else 1
            raise BagError(f'{self.path}: no complete episode recorded'
                           + (f' (episode {first}: {incomplete[first].gaps()})'
                              if incomplete else ''))
        if len(episodes) < config.episodes:
            done = [ep.episode for ep in episodes]
            text = f'{self.path}: analysed episodes {ranges(done)} of {config.episodes}'
            for n, ep in sorted(incomplete.items()):
                text += f'; episode {n} is incomplete ({ep.gaps()})'
            tail = [n for n in absent if n > max(done + list(incomplete))]
            inner = [n for n in absent if n not in tail]
            if inner:
                text += (f'; episode{"s" if len(inner) > 1 else ""} {ranges(inner)} not in '
                         'the bag')
                if lost:
                    text += (' (lost where the bag is damaged: the warning on its salvaged '
                             'copy says where)')
            if tail:
                text += f'; {len(tail)} more episode{"s" if len(tail) != 1 else ""} not in ' \
                        'the bag'
            warnings.append(text)
        if self.others:
            warnings.append(f'{self.path}: the bag also holds session'
                            f'{"s" if len(self.others) > 1 else ""} '
                            f'{", ".join(self.others)} after session {self.session}: only the '
                            'first session is analysed')
        return RecordedRun(path=self.path, namespace=self.ns, config=config, world=world,
                           env=env, world_doc=doc, episodes=episodes, partial=partial,
                           warnings=warnings, has_advice_events=has_events,
                           final_status=self.final_status, decisions=self.decisions,
                           summaries=self.summaries, message_counts=counts,
                           incomplete=incomplete, absent=absent, session=self.session,
                           logs=self.logs, config_episodes=config_episodes)
