"""Text encodings shared by the nodes and the bag analysis (no rclpy here).

The ROS system uses standard interfaces only, so a few values travel as text: numbers in
``diagnostic_msgs/KeyValue`` and the reply of ``request_advice`` (msg_docs/request_advice.md):
``request_id=<id> action=<move>`` for advice, ``request_id=<id> <why>`` for none, where a why
that starts with ``no advice:`` means the advisor has no advice for this state (the simulated
advisor cannot see the robot; a person sent none): not a fault, and a learner with several
advisors then asks the next one. Either may end with
`` importance=<x>``, the teacher's importance of the state (max Q* - min Q*, repr-exact), which
the teacher-initiated baselines need. The nodes
write and read them through these functions, and the offline analysis reads the recorded
messages with the same ones, so the two can never disagree.
"""
from __future__ import annotations

from typing import Any

N_MOVES = 6
REQUEST_ADVICE = 'request_advice'


def advice_service(index: int, n_advisors: int) -> str:
    """The (relative) name of advisor ``index``'s service: ``request_advice`` when the session
    has one advisor, ``advisor_<index>/request_advice`` when it has several."""
    return REQUEST_ADVICE if n_advisors == 1 else f'advisor_{index}/{REQUEST_ADVICE}'


def kv_text(value: Any) -> str:
    """A KeyValue value: ints as digits, floats round-trip exact (repr), bools lower-case."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return repr(value)
    return str(value)


UNSEEN = 'no advice:'
"""How the why of a reply starts when the advisor has no advice for the state."""
IMPORTANCE = 'importance='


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


# --- the session's status (msg_docs/session_status.md) ---------------------------------------

SESSION_STATUS = 'session_status'
"""The learner's latched ``diagnostic_msgs/DiagnosticStatus``: which session runs, and when it
is over (the wire signal that ends the other nodes under ``ros2 run``)."""
WAITING, RUNNING, DONE, FAILED, STOPPED = 'waiting', 'running', 'done', 'failed', 'stopped'
SESSION_STATES = (WAITING, RUNNING, DONE, FAILED, STOPPED)
BEGUN = (WAITING, RUNNING)
"""States of a session that has not ended."""
ENDED = (DONE, FAILED)
"""States that end a session for the nodes that served it. ``stopped`` (the learner got a
signal) does not: it may be resumed from its checkpoint, into the same session."""


def new_session_id() -> str:
    """A fresh session identity: 12 random hex digits."""
    import uuid
    return uuid.uuid4().hex[:12]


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

    @classmethod
    def from_values(cls, values: dict[str, str]) -> SessionStatus:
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
    it receives (no rclpy: the nodes and the recorder share it, the tests drive it directly).

    A node serves the last session it saw begin (``waiting`` or ``running``: a learner
    restarted without ``--resume`` is a new session). Its end (``done`` or ``failed``) ends
    the node's session. A node that never saw its session begin (it started while the learner
    was already finishing, or missed the begin) takes an end as its own only if the end was
    stamped after the node started: the end of a session that was over before the node
    started -- a learner still lingering, a bag played back -- is an old session's end, never
    this node's.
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
