"""The advisor station's desk: the requests waiting for the person and what the pages show.

Pure Python (no rclpy, no web library): the station node opens a request when
``request_advice`` arrives and closes it when its service callback returns; the pages answer
with a message ``{request_id, key, move}`` that :meth:`Desk.answer` checks. Only the answer
to a request still waiting, carrying the key that request was shown with and a move 0..5 or
``none``, is taken; every other message (old or unknown request, forged key, replay,
out-of-range move, malformed) is refused with a one-line reason the node logs. All methods
are thread-safe: the ROS executor threads and the web server's thread call them.
msg_docs/station.md documents the messages.
"""
from __future__ import annotations

import secrets
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

from ccrl_ros import protocol
from ccrl_ros.core.world import ACTION_NAMES, N_ACTIONS

NONE = 'none'
"""The ``move`` of a "no advice" answer (``data-move="none"`` on the page)."""
KEYS = ('w', 's', 'a', 'd', 'e', 'q')
"""The page's key of each move 0..5 (n: no advice); documented on the page and in
msg_docs/station.md."""
NO_ADVICE_KEY = 'n'
SIGNS = ('+x', '-x', '+y', '-y', '+z', '-z')
DECLINED = protocol.no_advice(protocol.ZERO_COMMAND)
"""The reply when the person answers "no advice": the teleop advisor's zero command, so that
``ccrl analyze`` counts it as declined, unchanged."""
HISTORY = 200
"""Closed requests the desk remembers (to tell an old request from an unknown one)."""


@dataclass
class Request:
    """One request: what the page shows and, once answered, the answer."""

    rid: int
    requester: str
    episode: int
    step: int
    cell: tuple[int, int, int]
    moves: list[str]
    timeout: float
    key: str = field(default_factory=lambda: secrets.token_hex(8))
    arrived: float = field(default_factory=time.time)
    deadline: float = 0.0
    event: threading.Event = field(default_factory=threading.Event)
    move: int | None = None
    why: str = ''
    by: str = ''
    answered_at: float = 0.0

    def __post_init__(self) -> None:
        self.deadline = self.arrived + self.timeout

    def view(self) -> dict[str, Any]:
        """What a page shows of it (JSON-ready)."""
        return {'request_id': self.rid, 'key': self.key, 'requester': self.requester,
                'episode': self.episode, 'step': self.step, 'cell': list(self.cell),
                'moves': list(self.moves), 'deadline': self.deadline,
                'arrived': self.arrived}


@dataclass
class Tally:
    """The person's answers so far (the experimenter's page)."""

    advised: int = 0
    declined: int = 0
    timed_out: int = 0
    superseded: int = 0
    outside_view: int = 0
    unanswered: int = 0
    refused_messages: int = 0
    response_times: list[float] = field(default_factory=list)
    """Seconds from a request's arrival to the person's answer, per answer (move or none)."""


class Desk:
    """The requests waiting, the robot's position and path, the tally (see the module doc)."""

    def __init__(self, log: Callable[[str], None]) -> None:
        # Reentrant: answer() asks current() while holding it.
        self.lock = threading.RLock()
        self.log = log
        self.waiting: deque[Request] = deque()
        self.closed: deque[Request] = deque(maxlen=HISTORY)
        self.tally = Tally()
        self.last_outcome = ''
        self.version = 0
        self.listeners: list[Callable[[], None]] = []
        self.robot: dict[str, Any] = {'episode': 0, 'step': 0, 'cell': None, 'path': []}
        self.session: dict[str, Any] = {'mode': None, 'episodes': []}

    # --- changes ---------------------------------------------------------------------------

    def changed(self) -> None:
        """Bump the version and tell the listeners (the web server's pages)."""
        with self.lock:
            self.version += 1
            listeners = list(self.listeners)
        for listener in listeners:
            listener()

    def current(self) -> Request | None:
        """The request the person answers now: the oldest still waiting."""
        with self.lock:
            return next((r for r in self.waiting if not r.event.is_set()), None)

    def open(self, req: Request) -> None:
        """A new request: it supersedes the waiting ones of the same requester."""
        with self.lock:
            for old in self.waiting:
                if old.requester == req.requester and not old.event.is_set():
                    old.why = protocol.superseded(req.rid)
                    old.by = 'superseded'
                    old.event.set()
            self.waiting.append(req)
        self.changed()

    def answer(self, msg: Any, page: str) -> tuple[bool, str]:
        """Take a page's answer, or refuse it: (taken, what happened, in one line)."""
        ok, text = self._answer(msg, page)
        if not ok:
            with self.lock:
                self.tally.refused_messages += 1
            self.log(f'answer from {page} refused: {text}')
        else:
            self.changed()
        return ok, text

    def _answer(self, msg: Any, page: str) -> tuple[bool, str]:
        if not isinstance(msg, Mapping):
            return False, f'malformed message {str(msg)[:60]!r}: expected an object'
        rid, key, move = msg.get('request_id'), msg.get('key'), msg.get('move')
        if isinstance(rid, str) and rid.isdigit():
            rid = int(rid)
        if isinstance(rid, bool) or not isinstance(rid, int):
            return False, f'request_id: got {str(rid)[:40]!r}, expected an integer'
        if not isinstance(key, str):
            return False, f"key: got {str(key)[:40]!r}, expected the request's key"
        if isinstance(move, str) and move.isdigit():
            move = int(move)
        if move != NONE and (isinstance(move, bool) or not isinstance(move, int)):
            return False, f'move: got {str(move)[:40]!r}, expected 0..{N_ACTIONS - 1} or none'
        if move != NONE and not 0 <= move < N_ACTIONS:
            return False, f'move: got {move}, expected 0..{N_ACTIONS - 1} or none'
        with self.lock:
            req = next((r for r in self.waiting if r.rid == rid and r.key == key), None)
            if req is None:
                old = next((r for r in list(self.waiting) + list(self.closed)
                            if r.rid == rid), None)
                if old is None:
                    return False, f'request {rid}: unknown request'
                if old.key != key:
                    return False, f'request {rid}: wrong key (a forged or stale answer)'
                return False, f'request {rid}: already closed ({old.why or "answered"})'
            if req.event.is_set():
                return False, f'request {rid}: already answered ({req.by or req.why})'
            if self.current() is not req:
                return False, f'request {rid}: not the request waiting now'
            req.move = None if move == NONE else int(move)
            req.why = DECLINED if move == NONE else ''
            req.by = page
            req.answered_at = time.time()
            req.event.set()
        return True, f'request {rid}: {describe_answer(req.move)} from {page}'

    def close(self, req: Request, closing: bool) -> str:
        """The request's wait is over (answered, timed out, superseded or shutting down):
        its reply text, and the tally updated."""
        with self.lock:
            answered = req.event.is_set()
            if not answered:
                req.event.set()
                req.by = 'shutdown' if closing else 'timeout'
                req.why = (protocol.no_advice(protocol.SHUTTING_DOWN) if closing else
                           protocol.no_command_within(req.timeout))
            if req in self.waiting:
                self.waiting.remove(req)
            self.closed.append(req)
            t = self.tally
            if req.move is not None:
                t.advised += 1
            elif req.by == 'superseded':
                t.superseded += 1
            elif req.by == 'timeout':
                t.timed_out += 1
            elif req.by == 'shutdown':
                t.unanswered += 1
            elif req.by == 'view':
                t.outside_view += 1
            else:
                t.declined += 1
            if req.by not in ('superseded', 'timeout', 'shutdown', 'view'):
                t.response_times.append(req.answered_at - req.arrived)
            text = (protocol.advice_text(req.move) if req.move is not None else req.why)
            self.last_outcome = f'request {req.rid}: {outcome_text(req)}'
        self.changed()
        return text

    def outside(self, req: Request) -> str:
        """A request for a cell outside a limited view: answered at once, as the simulated
        advisor does; the reply text."""
        req.why = protocol.no_advice(protocol.OUTSIDE_VIEW)
        req.by = 'view'
        req.event.set()
        with self.lock:
            self.waiting.append(req)
        return self.close(req, closing=False)

    def robot_at(self, episode: int, step: int, cell: tuple[int, int, int]) -> None:
        """The robot's cell after a step (the observation); a new episode clears the path."""
        with self.lock:
            r = self.robot
            if episode != r['episode'] or step == 0:
                r['path'] = []
            r['episode'], r['step'], r['cell'] = episode, step, list(cell)
            if not r['path'] or r['path'][-1] != list(cell):
                r['path'].append(list(cell))

    # --- what the pages show -----------------------------------------------------------------

    def snapshot(self) -> dict[str, Any]:
        """Everything a page shows, JSON-ready."""
        req = self.current()
        with self.lock:
            t = self.tally
            return {'version': self.version, 'request': req.view() if req else None,
                    'last_outcome': self.last_outcome,
                    'robot': {k: (list(v) if isinstance(v, list) else v)
                              for k, v in self.robot.items()},
                    'tally': {'advised': t.advised, 'declined': t.declined,
                              'timed_out': t.timed_out, 'superseded': t.superseded,
                              'outside_view': t.outside_view, 'unanswered': t.unanswered,
                              'refused_messages': t.refused_messages},
                    'response_times': list(t.response_times),
                    'session': {'mode': self.session['mode'],
                                'episodes': list(self.session['episodes'])}}


def describe_answer(move: int | None) -> str:
    if move is None:
        return 'no advice'
    return f'advice {ACTION_NAMES[move]} ({move})'


def outcome_text(req: Request) -> str:
    if req.move is not None:
        return describe_answer(req.move) + (f' (by {req.by})' if req.by else '')
    return req.why
