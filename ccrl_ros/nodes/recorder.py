"""The recorder node: every topic of the running system, raw, into one rosbag2 MCAP bag.

Topics are discovered at run time and subscribed raw (the CDR bytes go to the bag untouched)
with the QoS their publishers offer; ``recorder/status`` lists the topics matched with every
publisher (msg_docs/control.md); the bag is flushed after every ``episode_summary`` and closed
once the session is over and its other nodes are gone, or on SIGINT / SIGTERM after draining.
docs/nodes.md ("The recorder") describes its parameters and behaviour in full; the bag layer is
``ccrl_ros/bag/`` and what a killed recorder leaves, docs/reliability.md.
"""
from __future__ import annotations

import importlib
import os
import re
import signal
import sys
import time
from dataclasses import dataclass
from typing import Any

import rclpy
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.exceptions import ParameterException, ParameterUninitializedException
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.subscription import Subscription
from rclpy.task import Future
from rclpy.topic_endpoint_info import TopicEndpointInfo
from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness, QosReliability,
                                QosTime)
from std_srvs.srv import Trigger

from ccrl_ros.bag.writer import BagWriter, check_new_bag_path
from ccrl_ros.dds import RECORDER_LEASE, use_profile
from ccrl_ros.errors import CcrlError
from ccrl_ros import fields, protocol
from ccrl_ros.nodes import common
from ccrl_ros.procwatch import ParentWatch

DRAIN_QUIET = 0.2      # s without a message that ends the draining after a stop signal
DRAIN_MAX = 2.0        # s of draining at most
SUBSCRIPTION_DEPTH = 1000   # for best-effort topics, which cannot be lossless anyway
TAKE_BATCH = 64        # messages a callback takes at most under single_threaded, see _Sink
SPIN_SLICE = 0.1       # s the events executor runs before the main loop looks at its flags
POLL_PERIOD = 0.01     # s between two takes of every queue with take: poll
POLL_BATCH = 1000      # messages taken per subscription and poll at most
TAKES = ('callback', 'poll')
EXECUTORS = ('events', 'single_threaded')


def import_type(msgtype: str) -> Any:
    """The Python class of ``pkg/msg/Name`` or ``pkg/srv/Name_{Request,Response,Event}``."""
    pkg, kind, name = msgtype.split('/')
    module = importlib.import_module(f'{pkg}.{kind}')
    if kind == 'srv':
        match = re.match(r'(.*)_(Request|Response|Event)$', name)
        if match is None:
            raise ImportError(f'{msgtype} is a service, not a message type')
        return getattr(getattr(module, match.group(1)), match.group(2))
    return getattr(module, name)


@dataclass(frozen=True)
class QosChoice:
    reliable: bool
    latched: bool

    @classmethod
    def for_publishers(cls, pubs: list[TopicEndpointInfo]) -> QosChoice:
        # A subscription's request must not exceed any publisher's offer, or they never
        # match: reliable only if all are reliable, transient-local only if all are.
        return cls(
            reliable=all(p.qos_profile.reliability == ReliabilityPolicy.RELIABLE
                         for p in pubs),
            latched=all(p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                        for p in pubs))

    def covers(self, other: QosChoice) -> bool:
        """True if a subscription with this QoS also matches publishers needing ``other``."""
        return (other.reliable or not self.reliable) and (other.latched or not self.latched)

    def profile(self) -> QoSProfile:
        return QoSProfile(
            history=HistoryPolicy.KEEP_ALL if self.reliable else HistoryPolicy.KEEP_LAST,
            depth=SUBSCRIPTION_DEPTH,
            reliability=(ReliabilityPolicy.RELIABLE if self.reliable
                         else ReliabilityPolicy.BEST_EFFORT),
            durability=(DurabilityPolicy.TRANSIENT_LOCAL if self.latched
                        else DurabilityPolicy.VOLATILE))

    def describe(self) -> str:
        return (f'{"reliable keep-all" if self.reliable else "best-effort"}, '
                f'{"transient-local" if self.latched else "volatile"}')


def _qos_time(duration: Any) -> QosTime:
    # rmw's split of a duration; "infinite" (2**63-1 ns) becomes 9223372036 s 854775807 ns,
    # the same numbers ros2 bag writes.
    sec, nsec = divmod(int(duration.nanoseconds), 10**9)
    return QosTime(sec, nsec)


def offered_qos(pub: TopicEndpointInfo) -> Qos:
    """A publisher's QoS in rosbags' form, stored in the bag for ``ros2 bag play``."""
    q = pub.qos_profile

    def enum(cls: Any, value: Any) -> Any:
        try:
            return cls(int(value))
        except ValueError:
            return cls.UNKNOWN
    return Qos(enum(QosHistory, q.history), int(q.depth), enum(QosReliability, q.reliability),
               enum(QosDurability, q.durability), _qos_time(q.deadline), _qos_time(q.lifespan),
               enum(QosLiveliness, q.liveliness), _qos_time(q.liveliness_lease_duration),
               bool(q.avoid_ros_namespace_conventions))


class _Sink:
    """The raw callback of one subscription: writes the message, then takes and writes what
    else is already queued on that subscription (up to the ``take_batch`` parameter).

    Why: the SingleThreadedExecutor costs a few hundred microseconds per callback (it
    rebuilds its wait set), which capped the recorder at about 3,400 messages/s; taking the
    queued messages directly from the subscription handle raises that to about 16,000/s on
    this machine. The batch is bounded so that one busy topic does not starve the others or
    the timers. The EventsExecutor needs none of it (``take_batch`` 0, its default there): it
    is told how many messages arrived and takes them all in one event, so a take here finds
    nothing in the lockstep (one message at a time) and only costs time, and in a backlog
    it steals what the executor would take next, whose takes then find nothing. Messages
    taken this way leave stale events in the executor's queue, queued ahead of other
    topics' events: while stopping, ``Recorder.take_queued`` takes from every subscription
    instead of waiting for those events.
    """

    def __init__(self, node: Recorder, conn: Any, flush: bool) -> None:
        self.node = node
        self.conn = conn
        self.flush = flush
        self.subscription: Subscription | None = None
        self._write = node.writer.write
        self._batch = node.take_batch

    def __call__(self, data: bytes) -> None:
        write, conn, clock = self._write, self.conn, time.time_ns
        write(conn, clock(), data)
        sub = self.subscription
        if sub is not None and self._batch:
            with sub.handle:
                for _ in range(self._batch):
                    taken = sub.handle.take_message(sub.msg_type, True)
                    if taken is None:
                        break
                    write(conn, clock(), taken[0])
        if self.flush:
            self.node.writer.flush()
        self.node.last_message = time.monotonic()


@dataclass
class Recording:
    topic: str
    msgtype: str
    qos: QosChoice
    subscription: Subscription
    conn: Any
    flush: bool = False
    """Flush the bag after a poll that took a message of this topic (``flush_on``)."""


def _never_called(_data: bytes) -> None:
    """The callback of a subscription with ``take: poll``: no executor sees its node."""


def _stamp(item: tuple[int, Recording, bytes]) -> int:
    return item[0]


def default_bag_path(now: float | None = None) -> str:
    """The folder ``ros2 bag record`` creates without ``-o``: ``rosbag2_YYYY_MM_DD-HH_MM_SS``
    in the working directory."""
    return time.strftime('rosbag2_%Y_%m_%d-%H_%M_%S',
                         time.localtime(time.time() if now is None else now))


PARAMETERS = {
    'bag_path': ('', fields.text(
        'The rosbag2 folder to create (must not exist or be empty); empty: '
        'rosbag2_YYYY_MM_DD-HH_MM_SS in the working directory, as ros2 bag record does.')),
    'flush_period': (1.0, fields.number(
        'Seconds a message stays in memory at most before it is flushed to disk.',
        0.01, 3600.0)),
    'discovery_period': (0.5, fields.number('Seconds between two topic discoveries.',
                                            0.05, 60.0)),
    'fsync': (False, fields.flag('fsync the bag on every flush (power-loss safety).')),
    'executor': ('events', fields.choice(
        'events (default, light on CPU) or single_threaded.', EXECUTORS)),
    'take': ('poll', fields.choice(
        f'poll (default): no executor sees the subscriptions, every {POLL_PERIOD * 1000:g} ms '
        "the recorder takes whatever is queued (log time: DDS's reception time); callback: "
        'the executor calls the recorder for every message.', TAKES)),
    'take_batch': (-1, fields.number(
        "Messages a callback takes at most from its subscription's queue after the one it was "
        f'called with; -1: by executor (0 with events, which takes them itself; {TAKE_BATCH} '
        'with single_threaded).', -1, 100000, integer=True)),
    'close_timeout': (10.0, fields.number(
        'Seconds the recorder waits, once the learner says the session is over, for the '
        "session's other nodes to exit (their last messages acknowledged) before it closes "
        'the bag anyway (a node kept running with exit_after_session false).', 0.0, 3600.0)),
}


class Recorder(common.CcrlNode):
    """See the module docstring."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('recorder', **kwargs)
        opts = common.declare_extras(self, PARAMETERS)
        topics = self._string_array('topics', 'topics to record; empty: every topic')
        self.flush_on = self._string_array('flush_on', 'flush after each message of these '
                                           'topics (relative: any namespace)',
                                           [protocol.EPISODE_SUMMARY])
        self.executor_kind = opts['executor']
        self.take_mode = opts['take']
        batch = int(opts['take_batch'])
        self.take_batch = batch if batch >= 0 else (
            0 if self.executor_kind == 'events' else TAKE_BATCH)
        self.close_timeout = opts['close_timeout']
        bag_path = opts['bag_path'] or default_bag_path()
        self.selected = {self.resolve_topic_name(t) for t in topics} if topics else None
        self.writer = BagWriter(check_new_bag_path(bag_path), flush_period=opts[
            'flush_period'], fsync=opts['fsync'])
        self.writer.open()
        # take: poll -- the subscriptions live on a node no executor spins, so nothing
        # wakes up per message (no global arguments: a __node:= would give it our name).
        self.collector = Node(f'{self.get_name()}_subscriptions',
                              namespace=self.get_namespace(), context=self.context,
                              use_global_arguments=False, start_parameter_services=False,
                              enable_rosout=False) if self.take_mode == 'poll' else None
        self.recordings: dict[tuple[str, str], Recording] = {}
        self._skipped: set[tuple[str, str]] = set()
        self.last_message = time.monotonic()
        self.closing_since = 0.0
        """When the session's end was heard (0: not yet)."""
        self.create_service(Trigger, protocol.RECORDER_STATUS, self._on_status)
        self._discovery_timer = self.create_timer(opts['discovery_period'], self.discover)
        self._flush_timer = self.create_timer(opts['flush_period'], self.writer.maybe_flush)
        if self.collector is not None:
            self._poll_timer = self.create_timer(POLL_PERIOD, self.take_queued)
        self.get_logger().info(f'recording into {bag_path}')
        self.watch_session()
        self.discover()

    # -- parameters ----------------------------------------------------------------------

    def _string_array(self, name: str, description: str,
                      default: list[str] | None = None) -> list[str]:
        # A literal [] default would be typed BYTE_ARRAY by rclpy; declare the type instead.
        self.declare_parameter(name, Parameter.Type.STRING_ARRAY, ParameterDescriptor(
            description=description, read_only=True,
            additional_constraints='a list of topic names; '
            + common.READ_ONLY_NOTE.format(name=name)))
        self.parameter_meta[name] = fields.text_list(description)  # read-only: see refuse_set
        try:
            value = self.get_parameter(name).value
        except ParameterUninitializedException:
            return list(default or [])
        return [str(v) for v in value if str(v)]

    # -- the session's end -----------------------------------------------------------------

    def session_ended(self, status: Any) -> None:
        if not self.exit_after_session:
            self.get_logger().info(f'session {status.session} is over; recording on '
                                   '(exit_after_session false)')
            return
        self.get_logger().info(f'session {status.session} is over ({status.state}): closing '
                               'the bag once its nodes are gone (at most '
                               f'{self.close_timeout:g} s)')
        self.closing_since = time.monotonic()

    def session_writers(self) -> list[str]:
        """Nodes other than this one still publishing on the session's topics (those of
        protocol.SESSION_TOPICS and the advice events in this namespace). Each drains its
        writers before it exits, so once none is left the bag holds everything they sent."""
        mine = (self.get_namespace(), self.get_name())
        prefix = self.get_namespace().rstrip('/') + '/'
        topics = {self.resolve_topic_name(t) for t in protocol.SESSION_TOPICS}
        left = set()
        for topic, _types in self.get_topic_names_and_types():
            if topic in topics or (topic.startswith(prefix)
                                   and topic.endswith('/' + protocol.SERVICE_EVENTS)):
                for pub in self.get_publishers_info_by_topic(topic):
                    if (pub.node_namespace, pub.node_name) != mine:
                        left.add(f'{pub.node_namespace.rstrip("/")}/{pub.node_name}')
        return sorted(left)

    def after_spin(self) -> None:
        if not self.closing_since or self.finished:
            return
        left = self.session_writers()
        waited = time.monotonic() - self.closing_since
        if left and waited < self.close_timeout:
            return
        if left:
            self.get_logger().warning(f'closing the bag although {", ".join(left)} still '
                                      f'publish{"es" if len(left) == 1 else ""} after '
                                      f'{waited:.1f} s')
        self.finished = True

    # -- discovery -------------------------------------------------------------------------

    def _wanted(self, topic: str) -> bool:
        return self.selected is None or topic in self.selected

    def _flushes(self, topic: str) -> bool:
        for name in self.flush_on:
            if name.startswith('/'):
                if topic == name:
                    return True
            elif topic == '/' + name.strip('/') or topic.endswith('/' + name.strip('/')):
                return True
        return False

    def discover(self) -> None:
        if not self.writer.is_open:
            return
        for topic, types in self.get_topic_names_and_types():
            if not self._wanted(topic):
                continue
            pubs = self.get_publishers_info_by_topic(topic)
            for msgtype in types:
                mine = [p for p in pubs if p.topic_type == msgtype]
                if mine:
                    self._ensure(topic, msgtype, mine)

    def _ensure(self, topic: str, msgtype: str, pubs: list[TopicEndpointInfo]) -> None:
        key = (topic, msgtype)
        if key in self._skipped:
            return
        want = QosChoice.for_publishers(pubs)
        rec = self.recordings.get(key)
        if rec is not None and rec.qos.covers(want):
            return
        try:
            cls = import_type(msgtype)
            conn = rec.conn if rec else self.writer.add_connection(
                topic, msgtype, qos=[offered_qos(p) for p in pubs])
        except (ImportError, AttributeError, ValueError, CcrlError) as err:
            self._skipped.add(key)
            self.get_logger().warning(f'cannot record {topic} [{msgtype}]: {err}')
            return
        # The new subscription exists before the old one goes, so nothing falls between
        # them; at worst a message in flight is recorded twice.
        if self.collector is not None:
            sub = self.collector.create_subscription(cls, topic, _never_called,
                                                     want.profile(), raw=True)
        else:
            sink = _Sink(self, conn, flush=self._flushes(topic))
            sub = self.create_subscription(cls, topic, sink, want.profile(), raw=True)
            sink.subscription = sub
        if rec is not None:
            if self.collector is not None:
                self.take_queued()  # what the old subscription holds goes into the bag
                self.collector.destroy_subscription(rec.subscription)
            else:
                self.destroy_subscription(rec.subscription)
            self.get_logger().warning(
                f'{topic}: a publisher needs weaker QoS, resubscribed {want.describe()}')
        else:
            self.get_logger().info(f'recording {topic} [{msgtype}] {want.describe()}')
        self.recordings[key] = Recording(topic, msgtype, want, sub, conn,
                                         self._flushes(topic))

    # -- status ------------------------------------------------------------------------------

    def ready_topics(self) -> list[str]:
        """Topics whose subscriptions are matched with every known publisher."""
        by_topic: dict[str, bool] = {}
        pubs_cache: dict[str, list[TopicEndpointInfo]] = {}
        for (topic, msgtype), rec in self.recordings.items():
            if topic not in pubs_cache:
                pubs_cache[topic] = self.get_publishers_info_by_topic(topic)
            known = sum(1 for p in pubs_cache[topic] if p.topic_type == msgtype)
            matched = rec.subscription.get_publisher_count() >= max(known, 1)
            by_topic[topic] = by_topic.get(topic, True) and matched
        return sorted(t for t, ok in by_topic.items() if ok)

    def _on_status(self, _request: Trigger.Request, response: Trigger.Response
                   ) -> Trigger.Response:
        response.success = self.writer.is_open
        response.message = protocol.encode_matched(self.ready_topics())
        return response

    # -- stopping ----------------------------------------------------------------------------

    def stop_discovery(self) -> None:
        self._discovery_timer.cancel()

    def take_queued(self, limit: int = POLL_BATCH) -> int:
        """Take and write up to ``limit`` queued messages of every subscription; how many.

        With ``take: poll`` this is the poll: the messages of all subscriptions are written
        in the order DDS received them, stamped with that time (the message info's
        ``received_timestamp``), and the bag is flushed if a ``flush_on`` topic was among
        them. Otherwise (draining after a stop signal) they are stamped when taken."""
        writer = self.writer
        if not writer.is_open:
            return 0
        by_reception = self.collector is not None
        batch: list[tuple[int, Recording, bytes]] = []
        for rec in list(self.recordings.values()):
            sub = rec.subscription
            with sub.handle:
                for _ in range(limit):
                    message = sub.handle.take_message(sub.msg_type, True)
                    if message is None:
                        break
                    data, info = message
                    stamp = (info.get('received_timestamp') if by_reception else 0)
                    batch.append((stamp or time.time_ns(), rec, data))
        if not batch:
            return 0
        if by_reception:
            batch.sort(key=_stamp)
        flush = False
        for stamp, rec, data in batch:
            writer.write(rec.conn, stamp, data)
            flush = flush or rec.flush
        if flush and by_reception:
            writer.flush()
        self.last_message = time.monotonic()
        return len(batch)

    def destroy_node(self) -> None:
        if self.collector is not None:
            self.collector.destroy_node()
        super().destroy_node()

    def close_bag(self) -> str:
        writer = self.writer
        was_open = writer.is_open
        writer.close()
        if not was_open:
            return ''
        return (f'closed {writer.path}: {writer.message_count} messages on '
                f'{len(writer.counts)} topics')


def make_executor(kind: str) -> Any:
    """The executor for the recorder's single node.

    ``events`` (rclpy's experimental C++ EventsExecutor) is the default because it costs a
    fifth of the CPU time of the SingleThreadedExecutor here: 8 % instead of 41 % of a core
    at 2,000 messages/s, which matters on a 2-core machine that also runs the simulator and
    the learner. ``single_threaded`` is the fallback if it is missing or misbehaves.
    """
    if kind == 'events':
        try:
            from rclpy.experimental import EventsExecutor
        except ImportError:
            return SingleThreadedExecutor()
        return EventsExecutor()
    return SingleThreadedExecutor()


def spin_slice(executor: Any) -> None:
    """Run the executor for up to SPIN_SLICE seconds.

    ``spin_once`` returns after every message, and the main loop then checks its flags, the
    context and the parent process: in the lockstep that is a round of Python per message.
    Spinning until a future that never completes, with a timeout, keeps the EventsExecutor
    in C++ for the whole slice (a signal's flag is seen within SPIN_SLICE: the handler only
    counts, see _Stop)."""
    if os.environ.get('CCRL_RECORDER_SPIN') == 'once':  # measurement switch, see perf docs
        executor.spin_once(timeout_sec=SPIN_SLICE)
        return
    executor.spin_until_future_complete(Future(), timeout_sec=SPIN_SLICE)


class _Stop:
    """Signal handlers that only set a flag: raising from a handler could interrupt a write
    half-way and corrupt the bag that is about to be closed."""

    def __init__(self) -> None:
        self.count = 0

    def __call__(self, signum: int, _frame: Any) -> None:
        self.count += 1


def help_text() -> str:
    """``recorder --help``."""
    lists = [(name, default, fields.text_list(doc)) for name, default, doc in (
        ('topics', [], 'topics to record; empty: every topic'),
        ('flush_on', [protocol.EPISODE_SUMMARY], 'flush after each message of these topics '
         '(relative: any namespace)'))]
    return common.usage('recorder', __doc__, common.node_parameters((), PARAMETERS)[:-1]
                        + lists + [common.WATCH_PARAMETER])


_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


def main(args: list[str] | None = None) -> int:
    """The recorder on ``args`` (default: the process's own command line); the exit code.
    Run as the process's main (``args`` None) it ignores its signals once the bag is closed;
    run inside another program it puts back the handlers it found (common.SavedSignals)."""
    saved = common.SavedSignals(_SIGNALS)
    try:
        return _run(args, saved)
    finally:
        # The bag is closed and, as the process's main, we are exiting: a signal now (ros2
        # launch's SIGINT to a recorder that ends after the learner) would meet the default
        # handler Python restores at its teardown and end the process with -SIGINT instead of
        # 0 (seen under ros2 launch: 'required node recorder was killed by SIGINT while the
        # launch was stopping').
        saved.end(own_process=args is None)


def _run(args: list[str] | None, saved: common.SavedSignals) -> int:
    if common.help_requested(list(sys.argv if args is None else args)):
        print(help_text(), flush=True)
        return common.EXIT_DONE
    stop = _Stop()
    saved.take(stop)
    # A long lease: through a stall the other nodes keep what the recorder has not taken
    # (dds.RECORDER_LEASE), unless the user set a Fast DDS profile of their own.
    use_profile(RECORDER_LEASE)
    argv = list(sys.argv if args is None else args)
    bad = common.use_command_line(argv)
    if bad:
        print(f'recorder: error: {bad}', file=sys.stderr)
        return common.EXIT_REFUSED
    # Our own handlers, not rclpy's: rclpy's shut the context down at once, and the bag
    # must still be written after the signal.
    try:
        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as err:  # noqa: BLE001 - rcl reports bad --ros-args as RCLError
        rclpy.try_shutdown()
        text = str(err).strip()
        print(f'recorder: error: {text.splitlines()[0] if text else err}', file=sys.stderr)
        return common.EXIT_REFUSED
    node = None
    executor = None
    try:
        try:
            node = Recorder()
        except (ParameterException, CcrlError) as err:
            print(f'recorder: error: {err}', file=sys.stderr)
            return common.EXIT_REFUSED
        executor = make_executor(node.executor_kind)
        executor.add_node(node)
        parent = ParentWatch()
        while not stop.count and rclpy.ok() and not node.finished:
            spin_slice(executor)
            node.after_spin()
            if parent.gone():
                node.get_logger().warning(f'the launcher (pid {parent.pid}) is gone: '
                                          'closing the bag')
                break
        node.stop_discovery()
        deadline = time.monotonic() + DRAIN_MAX
        node.last_message = time.monotonic()
        while (stop.count < 2 and rclpy.ok() and time.monotonic() < deadline
               and time.monotonic() - node.last_message < DRAIN_QUIET):
            if not node.take_queued():
                executor.spin_once(timeout_sec=0.02)
        summary = node.close_bag()
        if summary:
            node.get_logger().info(summary)
        return 0
    finally:
        if node is not None:
            node.close_bag()  # a no-op unless an exception skipped the normal close
            # The bag is closed: a hang in rclpy's teardown must not keep the process.
            failing = sys.exc_info()[0] is not None
            common.guard_teardown('recorder', common.EXIT_FAILED if failing else 0,
                                  node.teardown_timeout)
            if executor is not None:
                executor.shutdown()
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    sys.exit(main())
