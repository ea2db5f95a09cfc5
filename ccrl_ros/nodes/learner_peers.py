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

from rcl_interfaces.srv import GetParameters, ListParameters
from rclpy.parameter import parameter_value_to_python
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

    def own_file(self) -> bool:
        """Whether this learner was given a parameter file (else: its built-in defaults)."""
        return bool(ros_params.params_files(common.launch_argv()))

    def session_rules(self) -> list[str]:
        """This learner's ``-p`` rules of session parameters, as ``-p name:=value`` for any
        node (a rule given to this learner alone, ``learner:name:=...``, too)."""
        import shlex
        own = self.node.settings.own
        return [f'-p {name}:={shlex.quote(raw)}' for prefix, name, raw in common.command_line()
                if name in own and common.rule_applies(self.node, prefix)]

    def session_args(self) -> list[str]:
        """The ``--ros-args`` of this learner's session: its parameter files (the shipped one
        if it has none) and its session ``-p`` rules."""
        from ccrl_ros.resources import config_path
        files = [os.path.abspath(f) for f in ros_params.params_files(common.launch_argv())] or [
            config_path('ccrl_nodes.yaml')]
        return ['--ros-args'] + [f'--params-file {f}' for f in files] + self.session_rules()

    def run_line(self, node: str) -> str:
        """The command line that starts ``node`` ('simulator', 'advisor 1', 'learner', ...)
        for this learner's session (:meth:`session_args`) in its namespace."""
        executable, _, index = node.partition(' ')
        parts = ['ros2 run ccrl_ros', executable] + self.session_args()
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
        by_hand = set(nodes) - set(running)
        launched = self.node.opts['launched_by']
        head = f'waiting for {what} ({waited:.0f} s of {self.node.opts["peer_timeout"]:g} s)'
        if launched:
            # The launch starts the nodes: no advice to start them by hand.
            self.node.get_logger().info(f'{head}; {launched} starts them')
            return
        if by_hand and not self.own_file():
            # Built-in defaults are not the shipped file's session: the nodes started as the
            # lines below say would run another one (200 episodes against 40).
            lines = [f'{head}; this learner has no parameter file and runs its built-in '
                     'defaults: stop it and start it, and each node below, in a terminal '
                     'each, with the shipped one:', '  ' + self.run_line('learner')]
        else:
            lines = [head + ('; start in a terminal each:' if by_hand else '')]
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


# --- the peers' settings, checked before the first episode ---------------------------------

CHECK_TIMEOUT = 10.0
"""Seconds a peer's parameter services have to answer; then its settings are not checked (with
a warning): a node that serves no parameters (another implementation) must not hold the
session."""
UNKNOWN_NODE_NAME = '_NODE_NAME_UNKNOWN_'
"""The name rmw gives a graph endpoint whose node it does not know yet (rmw_dds_common)."""
ADOPTED = frozenset({'seed'})
"""Settings the learner gives to its peers, so a peer's own value is not compared: every advice
request carries the learner's seed, and the advisor answers with that seed's streams (a fleet
shares one advisor). docs/choices.md, "One session, one set of settings"."""


def shown(value: Any) -> str:
    """A parameter value as a parameter file writes it."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float) and math.isinf(value):
        return '.inf' if value > 0 else '-.inf'
    return str(list(value)) if isinstance(value, (list, tuple)) else str(value)


def mismatch_line(own: dict[str, Any], peers: dict[str, dict[str, Any]]) -> str:
    """'' if every peer runs this learner's settings (those both declare, ADOPTED aside), else
    each differing setting with the learner's value and each differing node's, in one line."""
    diffs = []
    for name, mine in own.items():
        if name in ADOPTED:
            continue
        theirs = [f'{node} {shown(values[name])}' for node, values in sorted(peers.items())
                  if name in values and values[name] != mine]
        if theirs:
            diffs.append(f'{name}: learner {shown(mine)}, ' + ', '.join(theirs))
    return '; '.join(diffs)


class SettingsCheck:
    """The session settings of the learner's peers against its own, before the first episode.

    Each peer (the publishers of ``observation`` and ``mode``, the servers of the advice
    services when the method asks) is asked, through its standard parameter services
    (``list_parameters``, then ``get_parameters``), for the session parameters it declared:
    exactly those it uses. :meth:`poll` is called from the tick and never blocks.
    """

    def __init__(self, node: Any, asks: bool, own: dict[str, Any]) -> None:
        self.node, self.asks, self.own = node, asks, own
        self.started = 0.0
        self.first_seen = 0.0
        self.pending: dict[str, tuple[str, Any, Any]] = {}
        """Peer -> (stage 'list' | 'get', client, future or None)."""
        self.values: dict[str, dict[str, Any]] = {}
        self.asked: dict[str, list[str]] = {}
        """Peer -> the session parameters it declared."""
        self.verdict: str | None = None
        """None while checking, '' passed, else the mismatch line."""

    def peers(self) -> tuple[list[str], bool]:
        """The fully qualified names of the peer nodes the graph knows now, and whether it
        lists every kind of peer yet (a publisher of each of ``observation`` and ``mode``,
        and a server of an advice service when the method asks)."""
        node, me = self.node, self.node.get_fully_qualified_name()
        found, complete = [], True
        for topic in (protocol.OBSERVATION, protocol.MODE):
            infos = node.get_publishers_info_by_topic(node.resolve_topic_name(topic))
            named = [info for info in infos if info.node_name != UNKNOWN_NODE_NAME]
            # An endpoint the graph knows before it knows its node (the peer's node
            # information not yet received) is listed under rmw's placeholder name, which has
            # no parameter services: the check waits for its name (the supervisor's settings
            # were once left out so, under load).
            complete = complete and bool(named) and len(named) == len(infos)
            for info in named:
                found.append(_fqn(info.node_namespace, info.node_name))
        if self.asks:
            services = {node.resolve_service_name(c.srv_name) for c in node.advice_clients}
            advisors = 0
            for name, ns in node.get_node_names_and_namespaces():
                try:
                    served = node.get_service_names_and_types_by_node(name, ns)
                except Exception:  # noqa: BLE001 - a node gone since the listing
                    continue
                if services & {s for s, _types in served}:
                    found.append(_fqn(ns, name))
                    advisors += 1
            complete = complete and advisors > 0
        return [p for p in dict.fromkeys(found) if p != me], complete

    def poll(self, now: float) -> str | None:
        """None while the answers are due, then the verdict ('' or the mismatch line)."""
        if self.verdict is not None:
            return self.verdict
        if not self.started:
            found, complete = self.peers()
            # The learner's readers and clients may match a peer before the graph lists that
            # peer's node: wait until it lists every kind of peer (at most CHECK_TIMEOUT), so
            # that no peer's settings are left out of the check (the advisor, then the
            # supervisor were, under load).
            self.first_seen = self.first_seen or now
            if not complete and now - self.first_seen < CHECK_TIMEOUT:
                return None
            self.started = now
            for peer in found:
                client = self.node.create_client(ListParameters, f'{peer}/list_parameters')
                self.pending[peer] = ('list', client, None)
        for peer, (stage, client, future) in list(self.pending.items()):
            self.advance(peer, stage, client, future)
        if self.pending and now - self.started < CHECK_TIMEOUT:
            return None
        for peer, (_stage, client, _future) in self.pending.items():
            self.node.get_logger().warning(
                f"{peer}: no reply from its parameter services within {CHECK_TIMEOUT:g} s: "
                "its settings are not checked against this learner's")
            self.node.destroy_client(client)
        self.pending.clear()
        self.verdict = mismatch_line(self.own, self.values)
        return self.verdict

    def advance(self, peer: str, stage: str, client: Any, future: Any) -> None:
        """Send the next call of ``peer``, or take its reply."""
        if future is None:
            if client.service_is_ready():
                request = (ListParameters.Request() if stage == 'list' else
                           GetParameters.Request(names=self.asked[peer]))
                self.pending[peer] = (stage, client, client.call_async(request))
            return
        if not future.done():
            return
        try:
            reply = future.result()
        except Exception:  # noqa: BLE001 - a failed call: ask again
            self.pending[peer] = (stage, client, None)
            return
        self.node.destroy_client(client)
        if stage == 'list':
            names = [n for n in reply.result.names if n in self.own]
            if not names:
                del self.pending[peer]
                self.values[peer] = {}
                return
            self.asked[peer] = names
            get = self.node.create_client(GetParameters, f'{peer}/get_parameters')
            self.pending[peer] = ('get', get, None)
            return
        del self.pending[peer]
        names = self.asked[peer]
        if len(reply.values) == len(names):
            self.values[peer] = {n: parameter_value_to_python(v)
                                 for n, v in zip(names, reply.values)}
        else:  # a parameter undeclared since it was listed: rclpy then answers none
            self.node.get_logger().warning(f'{peer}: get_parameters answered {len(reply.values)}'
                                           f' of {len(names)} values: its settings are not '
                                           "checked against this learner's")


def _fqn(namespace: str, name: str) -> str:
    return ('' if namespace == '/' else namespace.rstrip('/')) + '/' + name
