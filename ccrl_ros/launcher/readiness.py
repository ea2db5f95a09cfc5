"""When a session of ``ccrl launch`` may start: every node up, the recorders subscribed to
every topic, then each learner's ``~/start`` (msg_docs/control.md has both services).

No message of a session is published before its bag can take it: the learners are started
only once each recorder's ``recorder/status`` lists every topic it must record as matched
(and the advice events have all their publishers). A call unanswered for CALL_RETRY seconds
is sent again: the first may have gone to the ghost of a killed process, whose endpoints
outlive it until their DDS lease expires (docs/reliability.md).
"""
from __future__ import annotations

import time
from typing import Any, Protocol

from ccrl_ros import protocol
from ccrl_ros.errors import ProtocolError
from ccrl_ros.launcher.system import resolve

CALL_RETRY = 1.0
"""Seconds before an unanswered ~/start or recorder/status call is sent again."""
SPIN = 0.05
"""Seconds of one spin of the launcher's node while it waits."""
RECORDER_POLL = 0.1
"""Seconds between two rounds of recorder/status calls."""
NAMED = 4
"""Topics named in the readiness message at most (then 'and N more')."""


class Session(Protocol):
    """What readiness needs of a launch (``sessions.Launch``)."""

    record: bool
    asks: bool

    def check_alive(self, running: bool = False) -> None: ...
    def recorder_topics(self) -> dict[str, tuple[str, list[str]]]: ...
    def events_topics(self) -> list[str]: ...
    def events_needed(self) -> int: ...
    def say(self, text: str) -> None: ...


class Calls:
    """std_srvs/Trigger calls to a few servers (key -> absolute service name), one at a time
    per server, each sent again when unanswered for CALL_RETRY seconds."""

    def __init__(self, node: Any, services: dict[str, str]) -> None:
        from std_srvs.srv import Trigger
        self.node, self.request = node, Trigger.Request
        self.clients = {key: node.create_client(Trigger, name) for key, name in services.items()}
        self.futures: dict[str, tuple[Any, float]] = {}

    def expire(self) -> None:
        """Drop the calls unanswered for CALL_RETRY seconds (the next reply() sends anew)."""
        now = time.monotonic()
        for key, (future, sent) in list(self.futures.items()):
            if not future.done() and now - sent > CALL_RETRY:
                self.clients[key].remove_pending_request(future)
                del self.futures[key]

    def reply(self, key: str) -> Any:
        """The reply of the call to ``key`` if it came (a call is sent if none is under way);
        None while waiting."""
        entry = self.futures.get(key)
        if entry is None:
            client = self.clients[key]
            if client.service_is_ready():
                self.futures[key] = (client.call_async(self.request()), time.monotonic())
            return None
        if not entry[0].done():
            return None
        del self.futures[key]
        return entry[0].result()

    def close(self) -> None:
        for client in self.clients.values():
            self.node.destroy_client(client)


class Readiness:
    """One wait until a session may start (:meth:`wait`): first every recorder, then every
    learner of ``learners`` (a restarted learner alone, while the session runs)."""

    def __init__(self, launch: Session, node: Any, learners: list[Any], running: bool,
                 timeout: float) -> None:
        self.launch, self.node, self.running, self.timeout = launch, node, running, timeout
        self.recorders = launch.recorder_topics()
        self.pending = set(self.recorders)
        """Recorders not yet subscribed to everything."""
        self.waiting = {p.name for p in learners}
        """Learners not yet started."""
        self.status = Calls(node, {name: resolve(ns, protocol.RECORDER_STATUS)
                                   for name, (ns, _topics) in self.recorders.items()})
        self.start = Calls(node, {p.name: resolve(p.robot, protocol.LEARNER_START)
                                  for p in learners})
        self.last_missing = ''
        self.phase = 'recorder' if launch.record else 'learner'

    def wait(self) -> None:
        """Return once every learner started; ProtocolError after the timeout (naming what is
        missing), NodeFailed if a node dies."""
        import rclpy
        deadline = time.monotonic() + self.timeout
        try:
            while True:
                self.launch.check_alive(self.running)
                if time.monotonic() > deadline:
                    raise ProtocolError(f'not ready after {self.timeout:g} s: '
                                        f'{self.last_missing or self.phase}')
                rclpy.spin_once(self.node, timeout_sec=SPIN)
                self.status.expire()
                self.start.expire()
                if self.phase == 'recorder':
                    self.poll_recorders()
                elif self.start_learners():
                    return
        finally:
            self.status.close()
            self.start.close()

    def poll_recorders(self) -> None:
        for name in sorted(self.pending):
            reply = self.status.reply(name)
            if reply is None:
                continue
            missing = self.recorder_missing(name, reply)
            if not missing:
                self.pending.discard(name)
            else:
                more = len(missing) - NAMED
                self.last_missing = f'{name} waiting for ' + ', '.join(missing[:NAMED]) + (
                    f' and {more} more' if more > 0 else '')
        if not self.pending:
            self.phase = 'learner'
            self.launch.say('recorder subscribed to every topic' if len(self.recorders) == 1
                            else f'{len(self.recorders)} recorders subscribed to every topic')
        else:
            time.sleep(RECORDER_POLL)

    def recorder_missing(self, name: str, reply: Any) -> list[str]:
        """What recorder ``name`` still lacks according to its status ``reply``."""
        topics = self.recorders[name][1]
        have = protocol.decode_matched(reply.success, reply.message)
        missing = [t for t in topics if t not in have]
        needed = self.launch.events_needed()
        for topic in self.launch.events_topics() if self.launch.asks else []:
            if topic not in topics:
                continue
            # The learners' clients and the advisor's server each publish events: wait until
            # all those publishers exist, so "matched" covers them.
            events = self.node.count_publishers(topic)
            if events < needed:
                missing.append(f'{topic} publishers ({events}/{needed})')
        return missing

    def start_learners(self) -> bool:
        """Call each learner's ~/start; whether all of them started."""
        for name in sorted(self.waiting):
            reply = self.start.reply(name)
            if reply is None:
                continue
            if reply.success:
                self.waiting.discard(name)
            else:
                self.last_missing = f'{name}: {reply.message}'
        if not self.waiting:
            return True
        time.sleep(SPIN)
        return False
