"""What every ccrl_ros node shares: QoS profiles, parameters from the config dataclasses,
message helpers and the canonical ``main()`` wrapper.

Parameters. Each node declares the :class:`~ccrl_ros.config.SessionConfig` fields it needs as
ROS parameters with the same names (nested sections dotted: ``method.lam``, ``advisor.tau``),
each with the field's documentation and range in its ``ParameterDescriptor``, so
``ros2 param describe`` shows what the code checks. One parameter file
(``config/ccrl_nodes.yaml``, keyed ``/**``) then configures the whole system consistently.
The values are validated twice: by ROS against the descriptor's type and closed range, then by
``SessionConfig.from_mapping`` (open bounds, choices, NaN). Either way a bad value is refused
with a one-line reason and exit code 2, never a traceback.

Signals. The nodes initialise rclpy *without* its signal handlers and install Python ones
that only set a flag; the main loop (``spin_once`` with a short timeout) ends between two
callbacks, so a step is never cut in half, and the context is still valid afterwards: a node
can wait there (bounded) until its reliable publishers' last messages are acknowledged, which
is what keeps the recorder from missing the final step. SIGINT and SIGTERM mean the same.
"""
from __future__ import annotations

import math
import os
import signal
import sys
import time
from typing import Any, Callable, Iterable, Mapping, Sequence

import rclpy
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType)
from rclpy.duration import Duration
from rclpy._rclpy_pybind11 import RCLError
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from ccrl_ros.config import (ADVISOR_SECTIONS, N_ADVISORS_META, AdvisorConfig, SessionConfig,
                             check_value, describe_range, from_parameters)
from ccrl_ros.errors import CcrlError, ConfigError
from ccrl_ros import protocol
from ccrl_ros.dds import use_profile
from ccrl_ros.procwatch import ParentWatch
from ccrl_ros.protocol import decode_advice_reply, kv_text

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
"""mode: transient-local so the decision for episode 1, published when the supervisor starts,
reaches a learner (and a recorder) that subscribes later; deep enough that a reliable reader
never loses a decision to history overwrite."""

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

# --- channel names and layouts (msg_docs/ documents them) -----------------------------------

ACTION = 'action'
OBSERVATION = 'observation'
MODE = 'mode'
EPISODE_SUMMARY = 'episode_summary'
SESSION_CONFIG = 'session_config'
WORLD = 'world'
WORLD_MARKERS = 'world_markers'
ROBOT_MARKER = 'robot_marker'
REQUEST_ADVICE = protocol.REQUEST_ADVICE
advice_service = protocol.advice_service
SELF_TEST = 'self_test'
FRAME = 'grid'

RESET = -1
"""The move value of an ``action`` that resets the world for a new episode."""
ACTION_FIELDS = ('episode', 'step', 'move')
OBSERVATION_FIELDS = ('episode', 'step', 'x', 'y', 'z', 'reward', 'event', 'terminal', 'done')

REQUEST_FIELDS = ('episode', 'step', 'x', 'y', 'z', 'requester', 'request_id', 'seed')
"""Named parameters of a request_advice request, in this order (``seed`` is optional for an
advisor: the requesting learner's session seed)."""


def advice_reason(request_id: int, text: str) -> str:
    """The reply's ``reason``: ``request_id=<id> action=<k>`` or ``request_id=<id> <why>``."""
    return f'request_id={request_id} {text}'


def parse_advice_reply(successful: bool, reason: str, request_id: int
                       ) -> tuple[bool, int | None, str]:
    """(is this the reply to ``request_id``, the move or None, the text) of a reply."""
    if reason.partition(' ')[0] != f'request_id={request_id}':
        return False, None, reason
    _rid, move, text = decode_advice_reply(successful, reason)
    return True, move, text


# --- parameters ----------------------------------------------------------------------------

def number(doc: str, lo: float | None = None, hi: float | None = None, integer: bool = False,
           lo_open: bool = False) -> dict:
    """Metadata of a node-only numeric parameter, in the config dataclasses' format."""
    return {'doc': doc, 'kind': 'int' if integer else 'float', 'lo': lo, 'hi': hi,
            'lo_open': lo_open, 'hi_open': False, 'inf_ok': False}


def choice(doc: str, choices: Sequence[str]) -> dict:
    return {'doc': doc, 'kind': 'choice', 'choices': tuple(choices)}


def flag(doc: str) -> dict:
    return {'doc': doc, 'kind': 'bool'}


def text(doc: str) -> dict:
    return {'doc': doc, 'kind': 'str'}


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


def descriptor(name: str, meta: Mapping[str, Any], default: Any) -> ParameterDescriptor:
    """A ParameterDescriptor with the field's documentation, type and (closed) range."""
    kind = meta['kind']
    d = ParameterDescriptor(name=name, description=meta.get('doc', ''),
                            additional_constraints='allowed: ' + describe_range(meta))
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


def _refusal(node: Node, name: str, meta: Mapping[str, Any], err: Exception) -> ConfigError:
    """A one-line ConfigError for a parameter ROS itself refused (type or range)."""
    from rclpy.parameter import Parameter
    given = getattr(node, '_parameter_overrides', {}).get(name)
    if given is not None:
        kinds = {Parameter.Type.INTEGER: 'an integer', Parameter.Type.DOUBLE: 'a double',
                 Parameter.Type.BOOL: 'a bool', Parameter.Type.STRING: 'a string'}
        got = f'got {given.value!r} ({kinds.get(given.type_, given.type_.name.lower())})'
        hint = ''
        if meta['kind'] == 'float' and given.type_ == Parameter.Type.INTEGER:
            hint = f' (write {float(given.value)!r}: YAML reads {given.value} as an integer)'
        return ConfigError(name, f'{got}, allowed {describe_range(meta)}{hint}')
    return ConfigError(name, f'{type(err).__name__}: {err}')


def declare(node: Node, name: str, default: Any, meta: Mapping[str, Any]) -> Any:
    """Declare one parameter from its metadata and return its checked value."""
    if isinstance(default, float) and math.isinf(default):
        default = float(default)
    try:
        value = node.declare_parameter(name, default, descriptor(name, meta, default)).value
    except ParameterException as err:
        raise _refusal(node, name, meta, err) from None
    return check_value(name, value, meta)


def declare_session(node: Node, sections: Iterable[str]) -> SessionConfig:
    """Declare the SessionConfig fields of ``sections`` and build the config from them.

    Fields not declared keep their defaults: a node only depends on what it uses.
    """
    data: dict[str, Any] = {}
    for name, default, meta in config_fields(sections):
        value = declare(node, name, default, meta)
        head, _, leaf = name.partition('.')
        if leaf:
            data.setdefault(head, {})[leaf] = value
        else:
            data[head] = value
    return from_parameters(data)


def declare_extras(node: Node, extras: Mapping[str, tuple[Any, Mapping[str, Any]]]
                   ) -> dict[str, Any]:
    """Declare node-only parameters ``name -> (default, metadata)``; return their values."""
    return {name: declare(node, name, default, meta) for name, (default, meta) in extras.items()}


# --- diagnostic key/values -----------------------------------------------------------------

def key_values(values: Mapping[str, Any]) -> list:
    from diagnostic_msgs.msg import KeyValue
    return [KeyValue(key=k, value=kv_text(v)) for k, v in values.items()]


def kv_dict(pairs: Iterable[Any]) -> dict[str, str]:
    return {p.key: p.value for p in pairs}


def kv_bool(value: str) -> bool:
    return value.strip().lower() in ('true', '1', 'yes')


# --- process plumbing ----------------------------------------------------------------------

class CcrlNode(Node):
    """Base of the ccrl_ros nodes: ``finished`` / ``exit_code`` end the main loop, and
    ``flush_publishers`` lists the publishers to drain on exit."""

    finished = False
    exit_code = 0
    drain_timeout = 1.0
    """Seconds to wait at exit for reliable readers to acknowledge what was published."""
    linger = 0.25
    """Seconds to keep the node (and so its DDS writers) alive after the drain: a reader that
    acknowledged samples but has not taken them yet (a recorder busy with a fleet's other
    robots) loses them when the writer disappears (measured: the last ~200 actions of a
    learner that finished first)."""

    def __init__(self, name: str, **kwargs: Any) -> None:
        super().__init__(name, **kwargs)
        self.flush_publishers: list = []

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
            except RCLError as err:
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


_STOP: list[int] = []
"""Signals received; the main loop ends within one spin period of the first."""


def _on_signal(signum: int, _frame: Any) -> None:
    # No exception from the handler: raising KeyboardInterrupt could cut a callback in half
    # (a Q update done, its action not published). The flag ends the loop between callbacks.
    _STOP.append(signum)


def refuse(prog: str, err: BaseException) -> int:
    print(f'{prog}: error: {err}', file=sys.stderr, flush=True)
    return 2


def check_params_files(argv: Sequence[str]) -> str:
    """Why a ``--params-file`` argument is unusable ('' if none is): checked before rcl sees
    it, because rcl reports it in several log lines of its own."""
    from ccrl_ros.yaml_input import read_yaml
    for i, arg in enumerate(argv):
        if arg != '--params-file':
            continue
        if i + 1 >= len(argv):
            return '--params-file: missing the file name'
        path = argv[i + 1]
        try:  # the one reader, also refusing what rcl would read otherwise (yes, 010, ~)
            data = read_yaml(path, 'parameter', ros_params=True)
        except ConfigError as err:
            return f'--params-file: {err}'
        if not isinstance(data, dict) or not all(
                isinstance(v, dict) and 'ros__parameters' in v for v in data.values()):
            return (f'--params-file: {path} is not a ROS parameter file (expected '
                    '<node or /**>: {ros__parameters: {...}})')
    return ''


def run_node(prog: str, factory: Callable[[], CcrlNode], args: list[str] | None = None,
             spin_period: float = 0.1) -> int:
    """Init rclpy, build the node, spin until it finishes or a signal arrives; the exit code.

    Exit codes: 0 done or stopped by a signal, 1 the node failed (``exit_code``), 2 refused
    configuration (bad parameter, parameter file or world file).
    """
    argv = sys.argv if args is None else args
    bad = check_params_files(argv)
    if bad:
        return refuse(prog, bad)
    use_profile()  # the short lease and fast heartbeat of ccrl launch, however started
    try:
        rclpy.init(args=argv,
                   signal_handler_options=SignalHandlerOptions.NO)
    except Exception as err:  # noqa: BLE001 - rcl reports a bad --params-file as RCLError
        rclpy.try_shutdown()
        return refuse(prog, str(err).strip().splitlines()[0] if str(err).strip() else err)
    signal.signal(signal.SIGINT, _on_signal)
    signal.signal(signal.SIGTERM, _on_signal)
    node: CcrlNode | None = None
    executor = None
    try:
        try:
            node = factory()
        except (CcrlError, ParameterException) as err:
            return refuse(prog, err)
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
                if node.exit_code == 0 and node.linger > 0:
                    time.sleep(node.linger)
            except (KeyboardInterrupt, ExternalShutdownException):
                pass
            if executor is not None:
                executor.shutdown(timeout_sec=1.0)
            node.destroy_node()
        rclpy.try_shutdown()
        # We are exiting: a signal during the interpreter's teardown (DDS participants take
        # a while to go) would otherwise meet the default handler Python restores there and
        # end the process with -SIGINT instead of our exit code.
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, signal.SIG_IGN)
