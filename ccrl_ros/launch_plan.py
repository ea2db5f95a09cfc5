"""What ``ros2 launch ccrl_ros ccrl.launch.py`` starts, and what a node's exit means (no rclpy,
no ``launch`` here: the launch file only turns this plan into launch actions).

:func:`plan_launch` reads the launch arguments and the parameter file (rcl's rules:
``ccrl_ros/ros_params.py``), checks the session the nodes will read from it (one line naming
the field and the allowed range, before any node starts), and lists the nodes with the
parameters the launch adds on top of the file. :class:`ExitWatch` decides what a node's exit
means: every node is required, so the learner's exit 0 ends the launch with 0 and any other
loss fails it (exit 1). docs/ros2.md ("ros2 launch") says why it must raise to exit 1 and what
was run with the real clients.
"""
from __future__ import annotations

import dataclasses
import os
import signal
import time
from dataclasses import dataclass, field
from typing import Any, Mapping

from ccrl_ros.config import ADVISOR_SECTIONS, MAX_ADVISORS, SessionConfig, from_parameters
from ccrl_ros.records import methods
from ccrl_ros.dds import DISCOVERY
from ccrl_ros.errors import CcrlError, ConfigError
from ccrl_ros.fields import Field, choice, count, flag, from_text, number, text
from ccrl_ros.protocol import advice_service
from ccrl_ros.ros_params import node_parameters
from ccrl_ros.yaml_input import read_yaml

PROG = 'ccrl.launch.py'
ADVISOR_KINDS = ('simulated', 'teleop', 'station')
SECONDS = 3600.0
"""Longest delay or grace a launch argument may give (an hour)."""
ARGUMENT_FIELDS: dict[str, Field] = {
    'params_file': text('node parameter file (ros__parameters of the nodes)'),
    'ns': text('namespace of every node'),
    'seed': number("session seed (default: the parameter file's)", 0, 2 ** 63 - 1,
                   integer=True),
    'advisor': choice('simulated, teleop (a person at a teleop station) or station (a person '
                      'at the web station, one per advisor)', ADVISOR_KINDS),
    'advisors': count('simulated advisor nodes, 1..4 (default: n_advisors of the parameter '
                      'file); sections advisor_1 .. missing from the file are the default '
                      'advisor', 1, MAX_ADVISORS),
    'record': flag('start the recorder (true or false)'),
    'bag_path': text('rosbag2 folder the recorder creates; must not exist (default: a new '
                     'ccrl_bag_<date>-<time> in the current folder)'),
    'learner_delay': number('seconds before the learner starts (it waits for its peers, and '
                            'for the recorder when recording, on its own)', 0.0, SECONDS),
    'end_grace': number('seconds the learner may take to finish after another node exited '
                        'with code 0; then that node was lost mid-session and the launch '
                        'fails', 0.0, SECONDS),
    'discovery': choice('DDS discovery of every node: localhost or subnet (default: '
                        'ROS_AUTOMATIC_DISCOVERY_RANGE if set, else localhost); see '
                        'docs/reliability.md', tuple(DISCOVERY)),
    'static_peers': text("ROS_STATIC_PEERS of every node: addresses separated by ; "
                         "(default: the environment's)"),
}
"""Every launch argument as a field (:mod:`ccrl_ros.fields`): its documentation and the values
it may take, read from its text by :func:`ccrl_ros.fields.from_text`."""
DEFAULTS = {'ns': 'ccrl', 'advisor': 'simulated', 'record': 'true', 'learner_delay': '0.0',
            'end_grace': '20.0'}
"""The text of each launch argument not given ('' for the others: the default is computed)."""
ARGUMENTS: tuple[tuple[str, str, str], ...] = tuple(
    (name, DEFAULTS.get(name, ''), f.doc) for name, f in ARGUMENT_FIELDS.items())
"""(name, default, description) of each launch argument."""
SESSION_KEYS = frozenset(
    [f.name for f in dataclasses.fields(SessionConfig) if f.name != 'advisors']
    + ['n_advisors'] + list(ADVISOR_SECTIONS[1:]))
"""Parameter names that belong to the session (the rest are node-only parameters)."""


@dataclass
class NodeSpec:
    """One node of the launch: ``parameters`` go after the parameter file (they win)."""

    executable: str
    name: str
    parameters: dict[str, Any] = field(default_factory=dict)


@dataclass
class LaunchPlan:
    """Everything the launch file needs, checked."""

    params_file: str
    namespace: str
    nodes: list[NodeSpec]
    session: SessionConfig
    bag_path: str = ''
    learner_delay: float = 0.0
    end_grace: float = 20.0
    env: dict[str, str] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)


def _refuse(name: str, message: str) -> ConfigError:
    return ConfigError(name, message, PROG)


def read_params_file(path: str) -> dict[str, Any]:
    """The parameter file as a mapping, read by the one YAML reader with rcl's rules
    (:func:`ccrl_ros.yaml_input.read_yaml`, ``ros_params``: what rcl reads otherwise, such as
    ``yes`` or ``010``, is refused as the nodes refuse it); ConfigError in one line."""
    try:
        doc = read_yaml(path, 'parameter', ros_params=True)
    except ConfigError as err:
        where = f'{err.source}: ' if err.source else ''
        raise _refuse('params_file', f'{where}{err.reason}') from None
    if not isinstance(doc, dict) or not all(isinstance(v, dict) and 'ros__parameters' in v
                                            for v in doc.values()):
        raise _refuse('params_file', f'{path!r} is not a ROS parameter file (expected '
                      '"<node>: {ros__parameters: {...}}" sections)')
    return doc


def _argument(name: str, given: Mapping[str, str]) -> Any:
    """The checked value of launch argument ``name`` (its field: :data:`ARGUMENT_FIELDS`)."""
    return from_text(name, given[name], ARGUMENT_FIELDS[name], PROG)


def default_bag_path(now: float | None = None) -> str:
    """A new time-stamped bag folder in the current folder, named like ``ros2 bag record``'s
    (``rosbag2_<date>-<time>``)."""
    stamp = time.strftime('%Y_%m_%d-%H_%M_%S', time.localtime(now))
    return os.path.abspath(f'ccrl_bag_{stamp}')


def plan_launch(args: Mapping[str, str], default_params: str) -> LaunchPlan:
    """The checked plan of a launch with arguments ``args`` (names of :data:`ARGUMENTS`;
    missing ones take their defaults); ``default_params`` is the installed parameter file.
    Raises ConfigError (one line, naming the argument or parameter) for anything a node
    would refuse or that would lose data."""
    a = {name: default for name, default, _ in ARGUMENTS}
    a.update({k: str(v) for k, v in args.items()})
    params_file = os.path.abspath(a['params_file'] or default_params)
    ns = a['ns'].strip('/')
    learner_fqn = f'/{ns}/learner' if ns else '/learner'
    doc = read_params_file(params_file)
    file_session = {k: v for k, v in node_parameters(doc, learner_fqn).items()
                    if k in SESSION_KEYS}
    overrides: dict[str, Any] = {}
    notes: list[str] = []
    if a['seed'].strip():
        overrides['seed'] = _argument('seed', a)
    advisor = _argument('advisor', a)
    n_file = file_session.get('n_advisors', 1)
    if a['advisors'].strip():
        n = _argument('advisors', a)
        if n != n_file:
            overrides['n_advisors'] = n
            missing = [ADVISOR_SECTIONS[i] for i in range(1, n)
                       if not isinstance(file_session.get(ADVISOR_SECTIONS[i]), dict)]
            if missing:
                notes.append(f'advisors:={n}: {", ".join(missing)} not in {params_file}: '
                             'the default advisor (softmax, tau 0.01, full view)')
    else:
        n = n_file if isinstance(n_file, int) and not isinstance(n_file, bool) else 1
    # The session every node will read: what a node would refuse is refused here, at once.
    session = from_parameters(dict(file_session, **overrides), params_file)
    n = len(session.advisor_list)
    if advisor == 'teleop' and n > 1:
        raise _refuse('advisor', f'got teleop, but the session has {n} advisors: only '
                      'simulated advisors can be started as several')
    if advisor != 'simulated' and methods.method(session.method.method).watches:
        raise _refuse('advisor', f'got {advisor}, but method {session.method.method} shows the '
                      'teacher every state and needs its importance (max Q* - min Q*), which '
                      'a person does not send (use the simulated advisor)')
    record = _argument('record', a)
    common = dict(overrides)
    nodes = [NodeSpec('simulator', 'simulator', dict(common)),
             NodeSpec('supervisor', 'supervisor', dict(common)),
             *_advisor_nodes(advisor, n, common, notes)]
    # The learner waits for a recorder only when one is started (the shipped file says
    # record: true, for ros2 run).
    # launched_by: while the learner waits, it names what it waits for without advising to
    # start the nodes by hand (this launch starts them).
    learner = NodeSpec('learner', 'learner', dict(common, record=record, launched_by=PROG))
    bag_path = ''
    if record:
        bag_path = _new_bag_path(a['bag_path'])
        nodes.append(NodeSpec('recorder', 'recorder', {'bag_path': bag_path}))
        # The first step waits until the recorder is matched on the writers' side too
        # (discovery is asymmetric), as under ccrl launch: a complete bag from step 0.
        learner.parameters['readers'] = 2
        nodes[0].parameters['observation_readers'] = 2
    nodes.append(learner)
    return LaunchPlan(params_file=params_file, namespace=ns, nodes=nodes, session=session,
                      bag_path=bag_path,
                      learner_delay=_argument('learner_delay', a),
                      end_grace=_argument('end_grace', a),
                      env=_discovery_env(a), notes=notes)


def _advisor_nodes(advisor: str, n: int, common: dict[str, Any], notes: list[str]
                   ) -> list[NodeSpec]:
    """The advisor nodes: one teleop advisor, one simulated advisor or station, or ``n`` of
    them (each on its own service, named in ``notes``)."""
    if advisor == 'teleop':
        return [NodeSpec('teleop_advisor', 'teleop_advisor', dict(common))]
    if advisor == 'station':
        if n == 1:
            return [NodeSpec('station', 'station', dict(common))]
        notes.append(f'{n} stations: ' + ', '.join(
            f'station_{i} on {advice_service(i, n)}' for i in range(n)))
        return [NodeSpec('station', f'station_{i}', dict(common, index=i)) for i in range(n)]
    if n == 1:
        return [NodeSpec('advisor', 'advisor', dict(common))]
    notes.append(f'{n} advisors: ' + ', '.join(
        f'advisor_{i} on {advice_service(i, n)}' for i in range(n)))
    return [NodeSpec('advisor', f'advisor_{i}', dict(common, index=i)) for i in range(n)]


def _new_bag_path(given: str) -> str:
    """The recorder's bag folder: ``given`` (absolute) or a new time-stamped one; an
    existing folder that is not empty is refused (a recording is never overwritten)."""
    bag_path = os.path.abspath(given) if given.strip() else default_bag_path()
    if os.path.exists(bag_path) and (not os.path.isdir(bag_path) or os.listdir(bag_path)):
        what = 'is not empty' if os.path.isdir(bag_path) else 'is not a folder'
        raise _refuse('bag_path', f'{bag_path!r} exists and {what} (a recording is never '
                      'overwritten): give another bag_path:=, or none for a new '
                      'time-stamped folder')
    return bag_path


def _discovery_env(a: Mapping[str, str]) -> dict[str, str]:
    """The environment the ``discovery`` and ``static_peers`` arguments ask for."""
    env = {}
    if a['discovery'].strip():
        discovery = _argument('discovery', dict(a, discovery=a['discovery'].lower()))
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = DISCOVERY[discovery]
    if a['static_peers'].strip():
        env['ROS_STATIC_PEERS'] = a['static_peers'].strip()
    return env


def signal_name(number: int) -> str:
    """``SIGKILL`` for 9."""
    try:
        return signal.Signals(number).name
    except ValueError:
        return f'signal {number}'


class ExitWatch:
    """What each node's exit means for the launch (see the module docstring).

    :meth:`exited` answers ``('finish', reason)`` (shut the launch down, success),
    ``('fail', message)`` (raise: the launch stops everything and exits 1), ``('wait', '')``
    (call :meth:`grace_over` after ``end_grace`` seconds), ``('log', message)`` or
    ``('ignore', '')``. A node that exits 0 before the learner is not reported at once: on
    Ctrl-C every node does, and the launch may not have been told (a launch started in the
    background ignores SIGINT); only a learner still running ``end_grace`` later is.
    """

    def __init__(self, learner: str = 'learner', end_grace: float = 20.0,
                 bag_path: str = '') -> None:
        self.learner = learner
        self.end_grace = end_grace
        self.bag_path = bag_path
        self.learner_rc: int | None = None
        self.stopping = ''
        self.interrupted = False
        self.failure = ''

    def shutdown(self, reason: str, due_to_sigint: bool) -> None:
        """The launch is shutting down (for ``reason``)."""
        if not self.stopping:
            self.stopping = reason or 'shutdown'
            self.interrupted = bool(due_to_sigint)

    def _fail(self, message: str) -> tuple[str, str]:
        self.failure = f'{PROG}: {message}'
        return 'fail', self.failure

    def unclosed_bag(self, name: str, returncode: int) -> str:
        """For a recorder that did not close its bag (no metadata.yaml): what to do, else ''."""
        bag = self.bag_path
        if name != 'recorder' or returncode == 0 or not bag or not os.path.isdir(bag) or \
                os.path.exists(os.path.join(bag, 'metadata.yaml')):
            return ''
        return (f'its bag {bag} was left without metadata.yaml: ccrl bag-repair {bag} '
                'recovers every message it flushed')

    def exited(self, name: str, returncode: int) -> tuple[str, str]:
        if name == self.learner:
            self.learner_rc = returncode
        unclosed = self.unclosed_bag(name, returncode)
        if self.interrupted or self.failure:
            return ('log', f'{PROG}: recorder {unclosed}') if unclosed else ('ignore', '')
        if returncode != 0:
            when = (' while the launch was stopping' if self.stopping else
                    '' if name == self.learner else ' mid-session')
            how = (f'was killed by {signal_name(-returncode)}' if returncode < 0 else
                   f'exited with code {returncode} (its log above says why)')
            return self._fail(f'required node {name} {how}{when}; the session is not '
                              'complete' + (f'; {unclosed}' if unclosed else '')
                              + ': stopping every node')
        if name == self.learner:
            return ('ignore', '') if self.stopping else ('finish', 'session finished')
        if self.stopping or self.learner_rc is not None:
            return 'ignore', ''
        return 'wait', ''

    def grace_over(self, name: str) -> str:
        """'' if the session ended in time, else the failure message."""
        if self.learner_rc is not None or self.stopping or self.failure or self.interrupted:
            return ''
        return self._fail(f'required node {name} exited (code 0) and the learner has not '
                          f'finished {self.end_grace:g} s later: {name} was stopped '
                          'mid-session; stopping every node')[1]


def refusal(err: CcrlError) -> str:
    """The one line the launch logs when it refuses to start."""
    text = ' '.join(str(err).split())
    return text if text.startswith(PROG) else f'{PROG}: {text}'
