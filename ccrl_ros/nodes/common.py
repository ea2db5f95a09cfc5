"""What every ccrl_ros node shares: QoS profiles, parameters from typed fields, the node base
and the canonical ``main()`` wrapper (rclpy; the wire itself is ``ccrl_ros/protocol/``).

docs/nodes.md says how a node takes its parameters -- the SessionConfig fields it needs and
its own, each a ROS parameter with its field's documentation and range, checked before and
after rcl, refused in one line with exit code 2, read-only unless ``dynamic`` -- and how it
stops on a signal between two callbacks, after its last messages are acknowledged. The QoS of
each channel is in msg_docs/README.md.
"""
from __future__ import annotations

import faulthandler
import math
import os
import signal
import sys
import threading
import time
from typing import Any, Callable, Iterable, Mapping, Sequence

import rclpy
from diagnostic_msgs.msg import DiagnosticStatus
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, SetParametersResult)
from rclpy.duration import Duration
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from ccrl_ros.config import (ADVISOR_SECTIONS, N_ADVISORS_META, AdvisorConfig, SessionConfig,
                             check_value, describe_range, from_parameters)
from ccrl_ros import exit_timer, fields, protocol, ros_params
from ccrl_ros.core.world import world_beta
from ccrl_ros.dds import RECORDER_LEASE, use_profile
from ccrl_ros.errors import CcrlError, ConfigError
from ccrl_ros.procwatch import ParentWatch

# --- QoS -----------------------------------------------------------------------------------

LOCKSTEP = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
"""action / observation / episode_summary: every message delivered, in order, none kept for
late joiners (a late recorder would record a step out of its context)."""

LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""world / world_markers / session_config: the last value, also for late joiners (RViz)."""

DECISIONS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""mode: every decision. Transient-local so the decision for episode 1, published when the
supervisor starts, reaches a learner (and a recorder) that subscribes later; deep enough that a
reliable reader never loses a decision to history overwrite (a recorder stalled for seconds, a
restarted supervisor deciding the replayed episodes in a burst). So a late joiner receives up
to 1000 past decisions, oldest first: ``mode/current`` (CURRENT) holds the latest alone."""

CURRENT = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""mode/current: the supervisor's latest decision only, for late joiners (``ros2 topic echo
--once``); ``mode`` keeps every decision (see DECISIONS)."""

DIAGNOSTICS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)

MARKER = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                    reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.VOLATILE)

TELEOP = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                    reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.VOLATILE)
"""cmd_vel: what teleop_twist_keyboard and joy_teleop publish with (reliable, depth 10)."""

ADVICE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                    reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.VOLATILE)
"""request_advice (both sides): the services default keeps 10 samples, and every client of a
shared advisor receives (and must acknowledge) every reply; a learner starved of CPU for ten
replies to the other robots of a fleet lost its own (measured, N = 3). Depth only changes the
local history: clients and servers with the default profile still match."""

INTROSPECTION = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.VOLATILE)
"""request_advice/_service_event: the default profile lost events under load (FINDINGS 2)."""


EXIT_DONE, EXIT_FAILED, EXIT_REFUSED = 0, 1, 2
"""A node's exit codes: done (or stopped by a signal), failed, refused configuration."""


# --- parameters ----------------------------------------------------------------------------

def config_fields(sections: Iterable[str]) -> list[tuple[str, Any, Mapping[str, Any]]]:
    """(dotted name, default, metadata) of the SessionConfig fields named by ``sections``.

    A section is a top-level scalar field (``world``, ``seed``, ``episodes``), a nested
    section (``env``, ``learner``, ``advisor``, ``method``: all its fields), one dotted
    field (``env.max_steps``), or ``advisors``: ``n_advisors`` and the sections
    ``advisor_1`` .. ``advisor_3`` of several advisors (:func:`ccrl_ros.config.to_parameters`).
    """
    import dataclasses
    default = SessionConfig()
    top = {f.name: f for f in dataclasses.fields(SessionConfig)}
    out: list[tuple[str, Any, Mapping[str, Any]]] = []
    for section in sections:
        if section == 'advisors':
            # Several advisors: n_advisors and the sections advisor_1 .. advisor_3, each with
            # every AdvisorConfig field (config.to_parameters writes them).
            out.append(('n_advisors', 1, N_ADVISORS_META))
            for name in ADVISOR_SECTIONS[1:]:
                for g in dataclasses.fields(AdvisorConfig):
                    out.append((f'{name}.{g.name}', getattr(default.advisor, g.name),
                                g.metadata))
            continue
        head, _, leaf = section.partition('.')
        f = top[head]
        sub = f.metadata.get('config')
        if sub is None:
            out.append((head, getattr(default, head), f.metadata))
            continue
        sub_default = getattr(default, head)
        for g in dataclasses.fields(sub):
            if leaf and g.name != leaf:
                continue
            out.append((f'{head}.{g.name}', getattr(sub_default, g.name), g.metadata))
    return out


READ_ONLY_NOTE = 'read-only: read once at start (restart the node with -p {name}:=<value>)'


def descriptor(name: str, meta: Mapping[str, Any], default: Any) -> ParameterDescriptor:
    """A ParameterDescriptor with the field's documentation, type and (closed) range;
    ``read_only`` unless the node uses new values while it runs (``meta['dynamic']``)."""
    kind = meta['kind']
    dynamic = bool(meta.get('dynamic'))
    d = ParameterDescriptor(name=name, description=meta.get('doc', ''),
                            additional_constraints='allowed: ' + describe_range(meta)
                            + ('' if dynamic else '; ' + READ_ONLY_NOTE.format(name=name)),
                            read_only=not dynamic)
    d.type = {'int': ParameterType.PARAMETER_INTEGER, 'float': ParameterType.PARAMETER_DOUBLE,
              'bool': ParameterType.PARAMETER_BOOL}.get(kind, ParameterType.PARAMETER_STRING)
    lo, hi = meta.get('lo'), meta.get('hi')
    # ROS ranges are closed and finite: give one only when it says exactly what is allowed;
    # open bounds and half-lines are left to check_value (the constraint text names them).
    if kind == 'int' and lo is not None and hi is not None:
        d.integer_range = [IntegerRange(from_value=int(lo) + int(meta.get('lo_open', False)),
                                        to_value=int(hi), step=1)]
    elif (kind == 'float' and lo is not None and hi is not None and not meta.get('lo_open')
          and not meta.get('hi_open') and not meta.get('inf_ok')):
        d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi),
                                                     step=0.0)]
    return d


_KIND_OF_TYPE = {int: 'an integer', float: 'a double', bool: 'a bool', str: 'a string'}


def check_typed(name: str, value: Any, meta: Mapping[str, Any], origin: str = '') -> Any:
    """``value`` checked as ROS gives it (its type is the parameter's type: YAML and ``ros2
    param set`` read ``1`` as an integer, ``1.0`` as a double) and against the field's
    range; ConfigError with the one-line reason otherwise. ``origin`` says where the value
    came from (e.g. ``-p episodes:=abc``)."""
    kind = meta['kind']
    want = {'int': int, 'float': float, 'bool': bool}.get(kind, str)
    if type(value) is not want:
        where = f', from {origin}' if origin else ''
        what = _KIND_OF_TYPE.get(type(value), 'an array' if isinstance(value, (list, tuple))
                                 else type(value).__name__)
        hint = ''
        if kind == 'float' and type(value) is int:
            hint = f' (write {float(value)!r}: YAML reads {value} as an integer)'
        raise ConfigError(name, f'got {value!r} ({what}{where}), allowed '
                          f'{describe_range(meta)}{hint}')
    try:
        return check_value(name, value, meta)
    except ConfigError:
        if not origin:
            raise
        raise ConfigError(name, f'got {value!r} (from {origin}), allowed '
                          f'{describe_range(meta)}') from None


def _refusal(node: Node, name: str, meta: Mapping[str, Any], err: Exception) -> ConfigError:
    """A one-line ConfigError for a parameter ROS itself refused (type or range): the value
    given (a ``-p`` array, or a parameter file's value) checked as at start."""
    for prefix, rule_name, raw in reversed(_COMMAND_LINE):
        if rule_name == name and _applies(node, prefix) and raw.lstrip().startswith('['):
            given: tuple[bool, Any] = (True, ros_params.rcl_array(raw))
            break
    else:
        given = ros_params.file_value(_ARGV, node.get_fully_qualified_name(), name)
    if given[0]:
        try:
            check_typed(name, given[1], meta)
        except ConfigError as refused:
            return refused
    return ConfigError(name, f'{type(err).__name__}: {err}')


# --- parameters given on the command line --------------------------------------------------

_COMMAND_LINE: list[tuple[str, str, str]] = []
"""The ``-p`` rules of this process's command line (run_node sets them): rcl keeps only one
value per parameter and type, and a later value of another type than the file's is dropped
without a word (``-p episodes:=abc`` after a file saying ``episodes: 40`` ran with 40), so
each node checks the rules itself."""
_ARGV: list[str] = []
"""This process's command line (for the hints that name the other nodes' command lines)."""


def launch_argv() -> list[str]:
    """This process's command line, as run_node received it."""
    return list(_ARGV)


def command_line() -> list[tuple[str, str, str]]:
    """The ``-p`` rules of this process's command line: (node prefix, name, raw value)."""
    return list(_COMMAND_LINE)


def rule_applies(node: Node, prefix: str) -> bool:
    """Whether a ``-p`` rule with node ``prefix`` ('' none) applies to ``node``."""
    return _applies(node, prefix)


def _applies(node: Node, prefix: str) -> bool:
    if prefix in ('', '/**', '**', '*'):
        return True
    name, fqn = node.get_name(), node.get_fully_qualified_name()
    return prefix in (name, fqn, fqn.lstrip('/'), '/**/' + name)


def declare(node: Node, name: str, default: Any, meta: Mapping[str, Any]) -> Any:
    """Declare one parameter from its metadata and return its checked value. A value given
    on the command line is checked too, whatever rcl made of it."""
    if isinstance(default, float) and math.isinf(default):
        default = float(default)
    for prefix, rule_name, raw in _COMMAND_LINE:
        if rule_name == name and _applies(node, prefix) and not raw.lstrip().startswith('['):
            rule = f'{prefix}:{rule_name}' if prefix else rule_name
            check_typed(name, ros_params.rcl_scalar(raw), meta, f'-p {rule}:={raw}')
    try:
        value = node.declare_parameter(name, default, descriptor(name, meta, default)).value
    except ParameterException as err:
        raise _refusal(node, name, meta, err) from None
    value = check_value(name, value, meta)
    if isinstance(node, CcrlNode):
        node.parameter_meta[name] = meta
    return value


def given(node: Node, name: str) -> bool:
    """Whether the parameter file or a ``-p`` gives ``name`` to ``node``: rclpy keeps both in
    the node's parameter overrides and has no public query for them."""
    return name in getattr(node, '_parameter_overrides', {})


def declare_session(node: Node, sections: Iterable[str]) -> SessionConfig:
    """Declare the SessionConfig fields of ``sections`` and build the config from them.

    Fields not declared keep their defaults: a node only depends on what it uses. A
    ``learner.beta`` neither the file nor a ``-p`` gives is the paper's for the world
    (:func:`ccrl_ros.core.world.world_beta`: 0.7 for world II; a world file must give one).
    """
    data: dict[str, Any] = {}
    for name, default, meta in config_fields(sections):
        if name == 'learner.beta' and not given(node, name):
            # As ccrl run and ccrl launch: the paper's beta for the session's world (declared
            # before the learner's section), and none for a world of one's own.
            default = world_beta(str(data.get('world', SessionConfig().world)), name)
        value = declare(node, name, default, meta)
        head, _, leaf = name.partition('.')
        if leaf:
            data.setdefault(head, {})[leaf] = value
        else:
            data[head] = value
    return from_parameters(data)


def declare_extras(node: Node, extras: Mapping[str, tuple[Any, Mapping[str, Any]]]
                   ) -> dict[str, Any]:
    """Declare node-only parameters ``name -> (default, metadata)``; return their values (the
    dict a dynamic parameter's new value is written into, see ``CcrlNode.parameters_set``)."""
    values = {name: declare(node, name, default, meta)
              for name, (default, meta) in extras.items()}
    if isinstance(node, CcrlNode):
        node.live_values.append(values)
    return values


# --- --help -------------------------------------------------------------------------------

HELP_FLAGS = ('-h', '--help')
WATCH_PARAMETER = ('exit_after_session', True, fields.flag(
    'Exit (code 0) once the session this node served is over (the learner says so on '
    'session_status); false: keep serving the next session. ccrl launch sets false and stops '
    'the nodes itself.'))
"""The parameter every node but the learner declares (:meth:`CcrlNode.watch_session`)."""


def help_requested(argv: Sequence[str]) -> bool:
    """Whether ``-h`` / ``--help`` is among the node's own arguments (before ``--ros-args``:
    after it the arguments are rcl's)."""
    end = list(argv).index('--ros-args') if '--ros-args' in argv else len(argv)
    return any(a in HELP_FLAGS for a in list(argv)[1:end])


def usage(prog: str, doc: str | None, parameters: Iterable[tuple[str, Any, Mapping[str, Any]]],
          flags: str = '') -> str:
    """The text of ``<node> --help``: how to start it, the shipped parameter file, and each
    parameter with its default, allowed values and documentation (read from the fields the
    node declares, so it cannot drift from what the node checks)."""
    import textwrap
    from ccrl_ros.resources import config_path
    shipped = config_path('ccrl_nodes.yaml')
    head = (doc or '').strip().splitlines()[0] if (doc or '').strip() else ''
    lines = [f'usage: ros2 run ccrl_ros {prog} {flags + " " if flags else ""}[-h] '
             '[--ros-args [--params-file FILE] [-p NAME:=VALUE ...] [-r __ns:=/NS]]', '',
             head, '',
             'Every node of a session reads the same parameter file, the shipped one:',
             f'  {shipped}',
             f'  ros2 run ccrl_ros {prog} --ros-args --params-file {shipped}',
             'A -p after it wins. Without a file a node runs the built-in defaults below, '
             "which are not the shipped file's session.", '',
             'parameters (default; allowed values; read-only while running unless marked):']
    for name, default, meta in parameters:
        shown = ('.inf' if default == math.inf else repr(default)
                 if isinstance(default, str) else str(default).lower()
                 if isinstance(default, bool) else default)
        settable = '; settable while running' if meta.get('dynamic') else ''
        lines.append(f'  {name} = {shown}  ({describe_range(meta)}{settable})')
        lines += textwrap.wrap(meta.get('doc', ''), 95, initial_indent=' ' * 6,
                               subsequent_indent=' ' * 6)
    return '\n'.join(lines)


def node_parameters(sections: Iterable[str] = (),
                    extras: Mapping[str, tuple[Any, Mapping[str, Any]]] | None = None,
                    watches: bool = True) -> list[tuple[str, Any, Mapping[str, Any]]]:
    """(name, default, metadata) of every parameter a node declares, for :func:`usage`."""
    out = config_fields(sections)
    out += [(name, default, meta) for name, (default, meta) in (extras or {}).items()]
    return out + ([WATCH_PARAMETER] if watches else [])


# --- diagnostic key/values -----------------------------------------------------------------

def key_values(values: Mapping[str, Any]) -> list:
    from diagnostic_msgs.msg import KeyValue
    return [KeyValue(key=k, value=protocol.kv_text(v)) for k, v in values.items()]


def kv_dict(pairs: Iterable[Any]) -> dict[str, str]:
    return {p.key: p.value for p in pairs}


# --- process plumbing ----------------------------------------------------------------------

SIM_TIME = 'use_sim_time'
SIM_TIME_REFUSAL = ('false only: the ccrl_ros nodes run on wall time (the lockstep paces a '
                    'session, its time-outs are wall seconds); on simulated time their timers '
                    'would wait for a /clock that nothing publishes, and the session would '
                    'freeze')
"""Why ``use_sim_time`` true is refused, at start and when set while running."""


class CcrlNode(Node):
    """Base of the ccrl_ros nodes: ``finished`` / ``exit_code`` end the main loop, and
    ``flush_publishers`` lists the publishers to drain on exit.

    Parameters set while the node runs (``ros2 param set``, the ``set_parameters`` services):
    a read-only one is refused with the reason (it is read once at start), a dynamic one is
    checked as at start (type and range, the same one-line reason) and, once set, written
    into the dicts :func:`declare_extras` returned, where the node reads it when it uses it.
    """

    finished = False
    exit_code = EXIT_DONE
    drain_timeout = 1.0
    """Seconds to wait at exit for reliable readers to acknowledge what was published."""
    linger = 0.25
    """Seconds to keep the node (and so its DDS writers) alive after the drain: a reader that
    acknowledged samples but has not taken them yet (a recorder busy with a fleet's other
    robots) loses them when the writer disappears (measured: the last ~200 actions of a
    learner that finished first)."""
    teardown_timeout = 15.0
    """Seconds rclpy's teardown (executor, node, context) may take once the node's work is
    done and acknowledged; then the process exits with its code anyway (guard_teardown)."""

    def __init__(self, name: str, **kwargs: Any) -> None:
        super().__init__(name, **kwargs)
        if self.get_parameter(SIM_TIME).value is True:
            raise ConfigError(SIM_TIME, f'got true (from the command line or a parameter '
                              f'file), allowed {SIM_TIME_REFUSAL}')
        self.flush_publishers: list = []
        self.parameter_meta: dict[str, Mapping[str, Any]] = {}
        """Metadata of the parameters this node declared (name -> config metadata)."""
        self.live_values: list[dict[str, Any]] = []
        self.session_tracker: protocol.SessionTracker | None = None
        """Set by watch_session (the learner's own ``session`` is its LearnerSession)."""
        self.exit_after_session = True
        self.add_on_set_parameters_callback(self._check_set)
        self.add_post_set_parameters_callback(self._apply_set)

    # -- parameters set while running ------------------------------------------------------

    def refuse_set(self, parameters: Iterable[Any]) -> SetParametersResult | None:
        """The failure result for the first parameter that may not take its new value."""
        for p in parameters:
            if p.name == SIM_TIME and p.value is True:
                return SetParametersResult(successful=False,
                                           reason=f'{SIM_TIME}: allowed {SIM_TIME_REFUSAL}')
            meta = self.parameter_meta.get(p.name)
            if meta is None:
                continue  # not ours (use_sim_time false) or being declared: rclpy decides
            if not meta.get('dynamic'):
                return SetParametersResult(successful=False, reason=f'{p.name}: '
                                           + READ_ONLY_NOTE.format(name=p.name))
            try:
                check_typed(p.name, p.value, meta)
            except ConfigError as err:
                return SetParametersResult(successful=False, reason=str(err))
        return None

    def set_parameters(self, parameter_list: list) -> list:
        # Checked before rclpy's own descriptor checks, so a refusal gives the reason of the
        # start-up check (rclpy's would be "Wrong parameter type ..." or "read-only").
        return [self.refuse_set([p]) or super(CcrlNode, self).set_parameters([p])[0]
                for p in parameter_list]

    def set_parameters_atomically(self, parameter_list: list) -> SetParametersResult:
        return self.refuse_set(parameter_list) or super().set_parameters_atomically(
            parameter_list)

    def _check_set(self, parameters: list) -> SetParametersResult:
        """The on-set callback (every way of setting a parameter passes here)."""
        return self.refuse_set(parameters) or SetParametersResult(successful=True)

    def _apply_set(self, parameters: list) -> None:
        changed = []
        for p in parameters:
            if p.name not in self.parameter_meta:
                continue
            for values in self.live_values:
                if p.name in values:
                    values[p.name] = check_value(p.name, p.value, self.parameter_meta[p.name])
                    changed.append(p.name)
        if changed:
            self.get_logger().info('parameters set: ' + ', '.join(
                f'{n} = {self.get_parameter(n).value!r}' for n in changed))
            self.parameters_set(changed)

    def parameters_set(self, names: list[str]) -> None:
        """Hook: dynamic parameters ``names`` took new values (already in the live dicts)."""

    # -- the session's end, on the wire ----------------------------------------------------

    def watch_session(self) -> None:
        """Follow the learner's ``session_status``: when the session this node serves is over,
        the node ends (exit 0), unless ``exit_after_session`` is false."""
        self.exit_after_session = declare(self, *WATCH_PARAMETER)
        self.session_tracker = protocol.SessionTracker(time.time_ns())
        self.create_subscription(DiagnosticStatus, protocol.SESSION_STATUS,
                                 self._on_session_status, LATCHED)

    def _on_session_status(self, msg: Any) -> None:
        try:
            status = protocol.SessionStatus.from_values(kv_dict(msg.values))
        except ValueError as err:
            self.get_logger().error(f'malformed session_status ignored: {err}',
                                    throttle_duration_sec=5.0)
            return
        assert self.session_tracker is not None
        event = self.session_tracker.take(status)
        if event == 'begin':
            self.session_begun(status)
        elif event == 'end':
            self.session_ended(status)

    def session_begun(self, status: protocol.SessionStatus) -> None:
        """Hook: a (new) session to serve began."""
        self.get_logger().info(f'serving session {status.session} ({status.state})')

    def session_ended(self, status: protocol.SessionStatus) -> None:
        """The session served is over: exit 0 (after the writers' last messages are
        acknowledged, up to the recorder's lease), or stay for the next one."""
        how = f'session {status.session} is over (learner: {status.state} after ' \
              f'{status.episodes_done} of {status.episodes} episodes' + (
                  f': {status.reason}' if status.reason else '') + ')'
        if not self.exit_after_session:
            self.get_logger().info(f'{how}; serving the next session (exit_after_session '
                                   'false)')
            return
        self.get_logger().info(f'{how}: exiting')
        self.drain_timeout = max(self.drain_timeout, float(RECORDER_LEASE))
        self.finished = True
        # From here the node only drains and tears down: bounded as a whole, so that not
        # even a spin that never returns keeps it (run_node arms the teardown's own guard).
        guard_teardown(self.get_name(), EXIT_DONE,
                       self.drain_timeout + self.linger + self.teardown_timeout + 5.0)

    # -- executor, exit ----------------------------------------------------------------------

    def make_executor(self):
        """rclpy's C++ EventsExecutor where there is one: 2-4x the lockstep rate of the
        Python SingleThreadedExecutor here, the same results. ``CCRL_EXECUTOR=single``
        selects the classic executor."""
        if os.environ.get('CCRL_EXECUTOR', 'events') == 'events':
            try:
                from rclpy.experimental import EventsExecutor
            except ImportError:  # rclpy before the Jazzy backport
                return SingleThreadedExecutor()
            return EventsExecutor()
        return SingleThreadedExecutor()

    def acked(self, publishers: Iterable[Any] | None = None) -> bool:
        """Whether every reliable reader acknowledged what ``publishers`` (default: the
        flush publishers) published (no waiting)."""
        for pub in self.flush_publishers if publishers is None else publishers:
            try:
                if not pub.wait_for_all_acked(Duration(nanoseconds=0)):
                    return False
            except Exception:  # noqa: BLE001 - a publisher being destroyed: nothing to wait for
                continue
        return True

    def drain(self, timeout: float = 1.0) -> None:
        """Wait (bounded) until reliable readers acknowledged what we published."""
        deadline = time.monotonic() + timeout
        for pub in self.flush_publishers:
            left = deadline - time.monotonic()
            if left <= 0:
                break
            try:
                pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))
            except Exception:  # noqa: BLE001 - exiting anyway; never mask the real exit
                pass

    def publish(self, pub: Any, msg: Any, retry_for: float = 10.0) -> bool:
        """``pub.publish(msg)``, retried while the writer refuses (a reliable keep-all
        writer whose history is full because a reader died and its DDS lease has not expired
        yet); False, with an error line, if it still refuses after ``retry_for`` seconds."""
        deadline = time.monotonic() + retry_for
        warned = False
        while True:
            try:
                pub.publish(msg)
                return True
            except RuntimeError as err:
                if not rcl_refused(err):
                    raise
                if time.monotonic() > deadline:
                    self.get_logger().error(f'cannot publish on {pub.topic_name}: {err}')
                    return False
                if not warned:
                    warned = True
                    self.get_logger().warning(f'{pub.topic_name}: the writer refuses ({err}); '
                                              'retrying (a dead reader not yet timed out?)')
                time.sleep(0.05)

    def on_exit(self) -> None:
        """Hook run in ``finally`` with the context still valid."""

    def after_spin(self) -> None:
        """Hook run after every ``spin_once`` of the main loop."""


def rcl_refused(err: RuntimeError) -> bool:
    """Whether an rclpy call failed in rcl (an ``RCLError``, e.g. a writer refusing a sample):
    rclpy has no public name for that class, so it is told by its name; other RuntimeErrors
    (a destroyed handle) are not refusals."""
    return type(err).__name__ == 'RCLError'


def every_reader_matched(node: Node, publisher: Any, at_least: int = 1) -> bool:
    """Whether ``publisher``'s writer has matched at least ``at_least`` readers and every
    reader the graph knows of on its topic. A reader can be matched on its own side before
    this writer matched it (discovery is asymmetric): a volatile sample published then would
    not reach it. A reader only the graph knows of (the writer has not matched it yet) is
    waited for too."""
    matched = publisher.get_subscription_count()
    known = len(node.get_subscriptions_info_by_topic(publisher.topic_name))
    return matched >= max(at_least, known)


_STOP: list[int] = []
"""Signals received; the main loop ends within one spin period of the first."""


def _on_signal(signum: int, _frame: Any) -> None:
    # No exception from the handler: raising KeyboardInterrupt could cut a callback in half
    # (a Q update done, its action not published). The flag ends the loop between callbacks.
    _STOP.append(signum)


class SavedSignals:
    """The Python handlers of ``signals`` and the blocked mask when a node's main began.
    :meth:`take` installs the main's handler and unblocks the signals: a node stops on
    SIGINT and SIGTERM whatever its parent left ignored or blocked (both are inherited across
    exec; subprocess's ``restore_signals`` resets only SIGPIPE, SIGXFZ and SIGXFSZ)."""

    def __init__(self, signals: Sequence[int]) -> None:
        self.handlers = {sig: signal.getsignal(sig) for sig in signals}
        self.mask = signal.pthread_sigmask(signal.SIG_BLOCK, [])

    def take(self, handler: Callable[[int, Any], None]) -> None:
        for sig in self.handlers:
            signal.signal(sig, handler)
        signal.pthread_sigmask(signal.SIG_UNBLOCK, list(self.handlers))

    def end(self, own_process: bool) -> None:
        """At the main's end. The process's own main is exiting: ignore the signals (one
        during the interpreter's teardown, DDS participants take a while to go, would meet the
        default handler Python restores there and end the process with -SIGINT instead of its
        exit code). A main run inside another program (a test, an embedding) puts back what
        it found: an ignored SIGINT would leave that program deaf to Ctrl-C, and every child it
        starts too (a pytest worker's later ``ccrl launch`` would be)."""
        for sig, handler in self.handlers.items():
            if own_process:
                signal.signal(sig, signal.SIG_IGN)
            elif handler is not None:  # None: set outside Python, nothing to put back
                signal.signal(sig, handler)
        if not own_process:
            signal.pthread_sigmask(signal.SIG_SETMASK, self.mask)


def guard_teardown(prog: str, code: int, timeout: float) -> Callable[[], None]:
    """Exit with ``code`` if this process is still alive ``timeout`` seconds from now; the
    function returned disarms the guard (for a process with more to do after the teardown).

    Why: the teardown of rclpy and of the DDS participant can hang (seen here once: a
    supervisor that had logged 'exiting' was still alive 170 s later; rclpy has open reports
    of shutdown deadlocks). The node's work is saved by then, so a hang there must not keep
    a session's node alive. The stacks are printed first, to say where it hung. Should the
    hang hold the interpreter's lock (seen: rclpy's ``destroy_node``), no Python thread can
    run: faulthandler's thread then prints the stacks ("Timeout") half a second later and
    libc's timer (ccrl_ros.exit_timer) exits with ``code`` a second later; where that timer
    cannot be made, faulthandler's thread exits (code 1) 10 s later.
    """
    def force_exit() -> None:
        print(f'{prog}: rclpy teardown still running after {timeout:g} s: exiting with code '
              f'{code}; where it hung:', file=sys.stderr, flush=True)
        faulthandler.dump_traceback(file=sys.stderr, all_threads=True)
        sys.stderr.flush()
        os._exit(code)

    timer = threading.Timer(timeout, force_exit)
    timer.daemon = True
    timer.start()
    exit_later = exit_timer.arm(code, timeout + 1.0)
    if exit_later is None:
        faulthandler.dump_traceback_later(timeout + 10.0, exit=True)
    else:
        faulthandler.dump_traceback_later(timeout + 0.5, exit=False)

    def disarm() -> None:
        timer.cancel()
        faulthandler.cancel_dump_traceback_later()
        if exit_later is not None:
            exit_later()
    return disarm


def refuse(prog: str, err: BaseException | str) -> int:
    print(f'{prog}: error: {err}', file=sys.stderr, flush=True)
    return EXIT_REFUSED


def use_command_line(argv: Sequence[str]) -> str:
    """Take this process's command line (the ``-p`` rules each declare checks); why a
    ``--params-file`` is unusable ('' if none is)."""
    bad = ros_params.check_params_files(argv)
    _ARGV[:] = list(argv)
    _COMMAND_LINE[:] = ros_params.command_line_parameters(argv)
    return bad


def run_node(prog: str, factory: Callable[[], CcrlNode], args: list[str] | None = None,
             spin_period: float = 0.1, help_text: Callable[[], str] | None = None,
             own_process: bool | None = None) -> int:
    """Init rclpy, build the node, spin until it finishes or a signal arrives; the exit code.
    With ``-h`` / ``--help`` (and ``help_text``): print the usage and return 0, no node.
    ``own_process`` (default: ``args is None``, the process's own command line): the node is
    the process's main, which ignores SIGINT and SIGTERM once done; otherwise the handlers
    found are put back (:class:`SavedSignals`).

    Exit codes: 0 done or stopped by a signal, 1 the node failed (``exit_code``), 2 refused
    configuration (bad parameter, parameter file or world file).
    """
    argv = sys.argv if args is None else args
    if help_text is not None and help_requested(argv):
        print(help_text(), flush=True)
        return EXIT_DONE
    bad = use_command_line(argv)
    if bad:
        return refuse(prog, bad)
    use_profile()  # the short lease and fast heartbeat of ccrl launch, however started
    try:
        rclpy.init(args=argv,
                   signal_handler_options=SignalHandlerOptions.NO)
    except Exception as err:  # noqa: BLE001 - rcl reports a bad --params-file as RCLError
        rclpy.try_shutdown()
        return refuse(prog, str(err).strip().splitlines()[0] if str(err).strip() else err)
    saved = SavedSignals((signal.SIGINT, signal.SIGTERM))
    saved.take(_on_signal)
    node: CcrlNode | None = None
    executor = None
    refused = EXIT_DONE
    own = args is None if own_process is None else own_process
    try:
        try:
            node = factory()
        except (CcrlError, ParameterException) as err:
            refused = refuse(prog, err)
            return refused
        for prefix, name, raw in _COMMAND_LINE:
            if _applies(node, prefix) and not node.has_parameter(name):
                node.get_logger().warning(f'-p {name}:={raw}: this node has no parameter '
                                          f'{name} (ignored)')
        executor = node.make_executor()
        executor.add_node(node)
        parent = ParentWatch()
        while rclpy.ok() and not node.finished and not _STOP:
            executor.spin_once(timeout_sec=spin_period)
            node.after_spin()
            if parent.gone():
                node.get_logger().warning(f'the launcher (pid {parent.pid}) is gone: stopping')
                break
        if _STOP and not node.finished:
            node.get_logger().info(f'stopping on signal {signal.Signals(_STOP[0]).name}')
        return node.exit_code
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    finally:
        if node is not None:
            try:
                node.on_exit()
                node.drain(node.drain_timeout)
                if node.exit_code == EXIT_DONE and node.linger > 0:
                    time.sleep(node.linger)
            except (KeyboardInterrupt, ExternalShutdownException):
                pass
            disarm = guard_teardown(prog, node.exit_code, node.teardown_timeout)
            if executor is not None:
                executor.shutdown(timeout_sec=1.0)
            node.destroy_node()
        else:
            # A refused node's context is shut down too, and can hang as a teardown can (a
            # learner refusing a bad -p ran on 180 s in a fresh-clone run): bounded alike.
            disarm = guard_teardown(prog, refused, CcrlNode.teardown_timeout)
        rclpy.try_shutdown()
        if not own:
            disarm()  # the program that ran this main goes on: its exit is not ours
        saved.end(own)
