"""The learner node's start: which peers it still waits for, and how to start them (rclpy).

A session starts only once its peers are there (msg_docs/README.md, "Start"): the simulator
and the supervisor matched on the lockstep topics, the advisors' services when the method
asks, and, with ``record``, the recorder -- its ``recorder/status`` lists every topic of the
session as matched (msg_docs/control.md) and the learner's writers matched every reader the
graph knows of -- so under ``ros2 run`` the nodes may start in any order and the bag misses
nothing. While it waits, the learner says which nodes are missing and the ``ros2 run`` line of
each (with its own parameter files and namespace).
"""
from __future__ import annotations

import math
import os
import time
from typing import Any

from std_srvs.srv import Trigger

from ccrl_ros import protocol, ros_params
from ccrl_ros.nodes import common

READER_GRACE = 3.0
"""Seconds the session waits for a reader only the graph knows of (see writer_ready)."""
PEER_REPORT = 5.0
"""Seconds between two reports of the peers still missing at start."""
CALL_RETRY = 1.0
"""Seconds before an unanswered recorder/status call is sent again (the first may have gone
to the ghost of a killed recorder)."""
SERVER_AND_CLIENT = 2
"""Publishers of an advice events topic: the learner's client and the advisor's server."""


class Peers:
    """The peers of a learner node (its publishers, subscriptions, clients) and its recorder."""

    def __init__(self, node: Any, asks: bool, record: bool) -> None:
        self.node, self.asks, self.record = node, asks, record
        self.n_advisors = len(node.advice_clients)
        self.recorder_client = (node.create_client(Trigger, protocol.RECORDER_STATUS)
                                if record else None)
        self.recorder_call: tuple[Any, float] | None = None
        self.recorder_missing: list[str] = ['recorder']
        """What the recorder lacks (its status reply), ['recorder'] while it is not there."""
        self.last_report = -math.inf
        self.unmatched_since: dict[str, float] = {}
        self.created = time.monotonic()

    def peers_missing(self) -> list[tuple[str, str]]:
        """(node to start, what is missing) for every peer the session still waits for; the
        node is 'simulator', 'supervisor', 'advisor <i>' or 'recorder'."""
        missing = []
        readers = self.node.opts['readers']
        if not self.writer_ready(self.node.action_pub, readers):
            missing.append(('simulator', 'simulator (action)' if readers == 1 else
                            f'{readers} readers of action (simulator, recorder)'))
        if self.node.obs_sub.get_publisher_count() < 1:
            missing.append(('simulator', 'simulator (observation)'))
        if not self.writer_ready(self.node.summary_pub, readers):
            missing.append(('supervisor', 'supervisor (episode_summary)' if readers == 1 else
                            f'{readers} readers of episode_summary (supervisor, recorder)'))
        if self.node.mode_sub.get_publisher_count() < 1:
            missing.append(('supervisor', 'supervisor (mode)'))
        if self.asks:
            missing += [(f'advisor {i}', f'advisor ({c.srv_name})')
                        for i, c in enumerate(self.node.advice_clients)
                        if not c.service_is_ready()]
        if self.record:
            missing += [('recorder', what) for what in self.recorder_missing]
        return missing

    def writer_ready(self, pub: Any, readers: int) -> bool:
        """At least ``readers`` readers matched, and every reader the graph knows of, but
        for READER_GRACE seconds at most: a reader that never matches (its QoS incompatible,
        e.g. a transient-local ``ros2 topic echo``) must not hold the session."""
        if pub.get_subscription_count() < readers:
            return False
        if common.every_reader_matched(self.node, pub, readers):
            self.unmatched_since.pop(pub.topic_name, None)
            return True
        now = time.monotonic()
        since = self.unmatched_since.setdefault(pub.topic_name, now)
        if now - since < READER_GRACE:
            return False
        if since > 0:
            self.node.get_logger().warning(
                f'{pub.topic_name}: a reader the graph knows of has not matched for '
                f'{READER_GRACE:g} s (incompatible QoS?): not waiting for it')
            self.unmatched_since[pub.topic_name] = -math.inf
        return True

    def missing_peers(self) -> list[str]:
        return list(dict.fromkeys(what for _node, what in self.peers_missing()))

    def recorder_needs(self) -> list[str]:
        """The topics the recorder must have matched (with every publisher) before the
        session starts."""
        topics = [self.node.resolve_topic_name(t) for t in protocol.LEARNER_RECORDED]
        if self.asks:
            topics += [self.events_topic(c) for c in self.node.advice_clients]
        return topics

    def events_topic(self, client: Any) -> str:
        """The (absolute) topic of the introspection events of an advice client."""
        return protocol.events_topic(self.node.resolve_service_name(client.srv_name))

    def poll_recorder(self, now: float) -> None:
        """Ask the recorder (recorder/status, asynchronously) what it has matched."""
        client = self.recorder_client
        if client is None:
            return
        if self.recorder_call is not None:
            future, sent = self.recorder_call
            if not future.done():
                if now - sent > CALL_RETRY:
                    client.remove_pending_request(future)
                    self.recorder_call = None
                return
            self.recorder_call = None
            try:
                reply = future.result()
            except Exception as err:  # noqa: BLE001 - a failed call: ask again
                self.recorder_missing = [f'recorder (status call failed: {err})']
                return
            if not reply.success:
                self.recorder_missing = ['recorder (its bag is not open)']
                return
            have = protocol.decode_matched(True, reply.message)
            lacking = [t for t in self.recorder_needs() if t not in have]
            for client_ in self.node.advice_clients if self.asks else []:
                # The learner's client and the advisor's server both publish the events:
                # both must exist for "matched with every publisher" to cover them.
                topic = self.events_topic(client_)
                if topic not in lacking and self.node.count_publishers(topic) < SERVER_AND_CLIENT:
                    lacking.append(topic)
            self.recorder_missing = ([f'recorder (not yet subscribed to {", ".join(lacking)})']
                                     if lacking else [])
            return
        if not client.service_is_ready():
            self.recorder_missing = ['recorder']
            return
        self.recorder_call = (client.call_async(Trigger.Request()), now)

    def run_line(self, node: str) -> str:
        """The command line that starts ``node`` ('simulator', 'advisor 1', ...) with this
        learner's parameter files and namespace."""
        from ccrl_ros.resources import config_path
        executable, _, index = node.partition(' ')
        argv = common.launch_argv()
        files = [os.path.abspath(f) for f in ros_params.params_files(argv)] or [
            config_path('ccrl_nodes.yaml')]
        parts = ['ros2 run ccrl_ros', executable, '--ros-args']
        parts += [f'--params-file {f}' for f in files]
        if self.node.get_namespace() != '/':
            parts.append(f'-r __ns:={self.node.get_namespace()}')
        if index and self.n_advisors > 1:
            parts.append(f'-r __node:=advisor_{index} -p index:={index}')
        return ' '.join(parts)

    def report_peers(self, now: float, missing: list[tuple[str, str]]) -> None:
        """Say which peers are missing and how to start them: at once, then every
        PEER_REPORT seconds."""
        if now - self.last_report < PEER_REPORT:
            return
        self.last_report = now
        waited = now - self.created
        nodes = list(dict.fromkeys(n for n, _w in missing))
        # A node is named; one that is there but not ready yet says what it lacks.
        running = {n: w for n, w in missing if n == 'recorder' and w != 'recorder'}
        what = ', '.join(running.get(n, 'advisor' if n.startswith('advisor') and
                                     self.n_advisors == 1 else n) for n in nodes)
        lines = [f'waiting for {what} ({waited:.0f} s of {self.node.opts["peer_timeout"]:g} s)'
                 + ('; start in a terminal each:' if set(nodes) - set(running) else '')]
        for node in nodes:
            if node in running:
                continue
            line = '  ' + self.run_line(node)
            if node.startswith('advisor'):
                line += '   (a person advising: teleop_advisor instead of advisor)'
            elif node == 'recorder':
                line += '   (or no bag: restart this learner with -p record:=false)'
            lines.append(line)
        lines.append('  or stop this learner and start the whole system with: '
                     'ros2 launch ccrl_ros ccrl.launch.py')
        self.node.get_logger().info('\n'.join(lines))
