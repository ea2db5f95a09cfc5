"""``ccrl launch [SYSTEM.yaml]``: the ROS 2 node system as separate processes, session by session.

A system file (default: the packaged ``config/system.yaml``) names the session (SessionConfig
fields, as for ``ccrl run --config``), how many seeds to run, the advisor (simulated or
teleop or external), whether to record, where the output goes, how many robots, whether to
restart dead nodes, and node-only parameters. For each session
(seed, seed+1, ...) the launcher:

1. writes ``<out>/<session>/params.yaml`` (``/**`` keyed: every node reads the same session)
   and starts simulator, advisor (or teleop_advisor), supervisor, recorder and learner, each
   a process of its own under the namespace (default ``/ccrl``), with one ``ROS_DOMAIN_ID``
   (``--domain-id``, else the environment's, else one derived from the launcher's pid) and
   loopback discovery (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, no ``ROS_STATIC_PEERS``)
   unless the system says otherwise (``discovery: subnet``, ``static_peers``, or
   ``--discovery`` / ``--static-peers``; docs/reliability.md says what that opens);
2. waits until every node is up, the recorder's ``recorder/status`` lists every topic of the
   system as matched, and then calls the learner's ``~/start``, which succeeds once the
   learner sees its peers: no message of the session is published before the bag can take
   it;
3. waits for the learner to finish the session (it exits 0), then stops the other nodes with
   SIGINT (then SIGTERM, then SIGKILL, each after a few seconds), the recorder last so that
   it drains and closes the bag.

One session = one set of processes = one bag: ``<out>/<session>/bag`` (rosbag2, MCAP), beside
``results.json`` (the learner's per-episode results), ``params.yaml`` and ``logs/<node>.log``.
Ctrl-C (or SIGTERM) stops every process in the same order within seconds and leaves the bag
of the interrupted session closed and readable. Exit codes: 0 done, 1 a node failed, 2 bad
configuration, 130 interrupted.

Faults (docs/reliability.md). While the session runs, a dead advisor, teleop_advisor or
supervisor is restarted, and a dead learner is restarted with ``--resume`` (it continues from
its checkpoint ``<session>/checkpoint.bin`` after the launcher's readiness check and
``~/start`` again), each at most ``max_restarts`` times and never after exit code 2
(``restart: false`` / ``--no-restart``: any death ends the session). A dead simulator or
recorder ends the session (exit 1). A launcher killed outright (SIGKILL) takes the nodes with
it: each watches that the launcher is still its parent (``procwatch.py``) and stops as on
SIGINT within a second; ``ccrl launch --resume <session folder>`` then continues that session
(its ``system.yaml``, the learners from their checkpoints, the recording in ``bag_2``, ...,
which the analysis reads together with ``bag``). Every process gets a Fast DDS profile with a 3 s
participant lease and a 100 ms writer heartbeat (:data:`DDS_PROFILE`) unless
``FASTRTPS_DEFAULT_PROFILES_FILE`` is set.

Fleets. ``robots: N`` (``--robots N``) runs N robots in one session: namespaces ``/robot_1``
.. ``/robot_N``, each with its simulator, supervisor, learner (seed ``seed + i - 1``) and
recorder (``<session>/robot_<i>/``: bag, results.json, params.yaml, checkpoint.bin); one
advisor at ``/fleet/request_advice`` (``advisor_service``) for all, every learner's
``request_advice`` remapped to it; one more recorder for the shared topics
(``<session>/bag``). ``advisor: external`` starts no advisor: someone else serves
``advisor_service``.

This module imports rclpy only inside :func:`run_cli` (``ccrl`` imports every sub-command).
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import math
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from typing import Any, Mapping

import yaml

from ccrl_ros.config import SessionConfig, paper_beta, to_parameters
from ccrl_ros.dds import (DDS_PROFILE, DEFAULT_LEASE, RECORDER_LEASE,  # noqa: F401
                          dds_profile_path, profile_for)
from ccrl_ros.errors import ConfigError, ProtocolError
from ccrl_ros.procwatch import PARENT_VARIABLE
from ccrl_ros import protocol
from ccrl_ros.core.selftests import MODE_GUIDED
from ccrl_ros.protocol import advice_service
from ccrl_ros.resources import config_path
from ccrl_ros.yaml_input import read_yaml_mapping

NODE_MODULES = {
    'simulator': 'ccrl_ros.nodes.simulator',
    'learner': 'ccrl_ros.nodes.learner',
    'advisor': 'ccrl_ros.nodes.advisor',
    'teleop_advisor': 'ccrl_ros.nodes.teleop_advisor',
    'supervisor': 'ccrl_ros.nodes.supervisor',
    'recorder': 'ccrl_ros.nodes.recorder',
}
ADVISORS = {'simulated': 'advisor', 'teleop': 'teleop_advisor', 'external': ''}
SYSTEM_KEYS = {'session', 'seeds', 'advisor', 'record', 'out_dir', 'namespace', 'nodes',
               'ready_timeout', 'session_timeout', 'robots', 'advisor_service', 'restart',
               'max_restarts', 'discovery', 'static_peers'}
STOP_ORDER = (('learner',), ('supervisor', 'advisor', 'teleop_advisor', 'simulator'),
              ('recorder',))
"""Stopped wave by wave: the learners first (no new step), the recorder last (it drains)."""
RESTARTABLE = ('advisor', 'teleop_advisor', 'supervisor', 'learner')
"""Nodes the launcher restarts when they die mid-session (the learner with --resume); a dead
simulator or recorder ends the session (exit 1)."""
FLEET_NAMESPACE = '/fleet'
DISCOVERY = {'localhost': 'LOCALHOST', 'subnet': 'SUBNET'}
"""``discovery`` -> ROS_AUTOMATIC_DISCOVERY_RANGE of every process (rcl, REP 2020s' Jazzy)."""
CALL_RETRY = 1.0
"""Seconds before an unanswered ~/start or recorder/status call is sent again."""
"""Namespace of a fleet's shared advisor and of its recorder."""


@dataclass
class SystemConfig:
    """A validated system file."""

    session: SessionConfig
    seeds: int = 1
    advisor: str = 'simulated'
    record: bool = True
    out_dir: str = 'ccrl_runs'
    namespace: str = '/ccrl'
    nodes: dict[str, dict[str, Any]] = field(default_factory=dict)
    ready_timeout: float = 60.0
    session_timeout: float = math.inf
    robots: int = 1
    advisor_service: str = ''
    restart: bool = True
    max_restarts: int = 3
    discovery: str = 'localhost'
    static_peers: tuple[str, ...] = ()
    source: str = ''

    def namespaces(self) -> list[str]:
        """One namespace per robot: the system's for one robot, /robot_1.. for a fleet."""
        if self.robots == 1:
            return [self.namespace]
        return [f'/robot_{i}' for i in range(1, self.robots + 1)]

    def service(self) -> str:
        """The absolute name of the advice service the learners call (advisor 0's)."""
        return self.services()[0]

    def services(self) -> list[str]:
        """The absolute names of the advice services, advisor by advisor."""
        if self.advisor_service:
            return [self.advisor_service]
        ns = self.namespace if self.robots == 1 else FLEET_NAMESPACE
        n = len(self.session.advisor_list)
        return [resolve(ns, advice_service(i, n)) for i in range(n)]

    def shared_namespace(self) -> str:
        """Where the recorder (and a shared advisor) run."""
        return self.namespace if self.robots == 1 else FLEET_NAMESPACE


def _check(cond: bool, key: str, message: str, source: str) -> None:
    if not cond:
        raise ConfigError(key, message, source)


def _is_ros_name(name: str) -> bool:
    return name.startswith('/') and all(p.isidentifier() for p in name.strip('/').split('/')
                                        if p) and '//' not in name


def load_system(path: str | None, overrides: Mapping[str, Any] | None = None) -> SystemConfig:
    """Read and check a system file (None: the packaged default); ``overrides`` on top."""
    source = path or config_path('system.yaml')
    data = read_yaml_mapping(source, 'system')
    for key in data:
        _check(key in SYSTEM_KEYS, str(key), 'unknown key, allowed: '
               + ', '.join(sorted(SYSTEM_KEYS)), source)
    _check(isinstance(data.get('session', {}) or {}, dict), 'session', 'expected a mapping',
           source)
    session = dict(data.get('session') or {})
    for key, value in (overrides or {}).items():
        if value is None:
            continue
        if key in ('seed', 'episodes', 'world'):
            session[key] = value
        elif key == 'method':
            method = session.get('method')
            session['method'] = dict(method if isinstance(method, dict) else {}, method=value)
        else:
            data[key] = value
    learner = session.get('learner') or {}
    if isinstance(learner, dict) and 'beta' not in learner:
        # Same default as ``ccrl run``: the paper's best decay for the world.
        session['learner'] = dict(learner, beta=paper_beta(str(session.get('world', 'I'))))
    cfg = SessionConfig.from_mapping(session, source, prefix='session.')

    def integer(key: str, default: int, lo: int, hi: int) -> int:
        value = data.get(key, default)
        _check(isinstance(value, int) and not isinstance(value, bool) and lo <= value <= hi,
               key, f'got {value!r}, allowed an integer in [{lo}, {hi}]', source)
        return value

    seeds = integer('seeds', 1, 1, 10000)
    robots = integer('robots', 1, 1, 64)
    max_restarts = integer('max_restarts', 3, 0, 100)
    advisor = data.get('advisor', 'simulated')
    _check(isinstance(advisor, str) and advisor in ADVISORS, 'advisor',
           f'got {advisor!r}, allowed one of ' + ', '.join(ADVISORS), source)
    for key in ('record', 'restart'):
        value = data.get(key, True)
        _check(isinstance(value, bool), key, f'got {value!r}, allowed true or false', source)
    out_dir = data.get('out_dir', 'ccrl_runs')
    _check(isinstance(out_dir, str) and out_dir != '', 'out_dir', 'expected a folder path',
           source)
    namespace = data.get('namespace', '/ccrl')
    _check(isinstance(namespace, str) and (namespace == '/' or _is_ros_name(namespace)),
           'namespace', f'got {namespace!r}, expected an absolute ROS namespace like /ccrl',
           source)
    service = data.get('advisor_service', '') or ''
    _check(isinstance(service, str) and (service == '' or _is_ros_name(service)),
           'advisor_service', f'got {service!r}, expected an absolute service name like '
           '/fleet/request_advice', source)
    _check(advisor != 'external' or service != '', 'advisor_service',
           'required with advisor: external (the service someone else serves)', source)
    _check(advisor != 'teleop' or cfg.method.method not in ('importance', 'mistake'),
           'advisor', f'got {advisor!r}, but method {cfg.method.method} shows the teacher every '
           'state and needs its importance (max Q* - min Q*), which a person does not send '
           '(use the simulated advisor)', source)
    several = len(cfg.advisor_list)
    _check(several == 1 or advisor == 'simulated', 'advisor',
           f'got {advisor!r}, but the session has {several} advisors: only simulated advisors '
           'can be started as several (one advisor node per index)', source)
    _check(several == 1 or service == '', 'advisor_service',
           f'names one service, but the session has {several} advisors (they serve '
           'advisor_<i>/request_advice in the robot\'s namespace, or /fleet for a fleet)',
           source)
    discovery = data.get('discovery', 'localhost')
    _check(isinstance(discovery, str) and discovery in DISCOVERY, 'discovery',
           f'got {discovery!r}, allowed localhost or subnet', source)
    peers = data.get('static_peers') or []
    if isinstance(peers, str):
        peers = [p for p in peers.replace(',', ';').split(';') if p.strip()]
    _check(isinstance(peers, list) and all(
        isinstance(p, str) and p.strip() and not any(c.isspace() or c == ';' for c in p.strip())
        for p in peers), 'static_peers', f'got {peers!r}, expected host names or addresses '
        '(a list, or one string separated by ;)', source)
    nodes = data.get('nodes') or {}
    _check(isinstance(nodes, dict), 'nodes', 'expected a mapping node -> parameters', source)
    for name, params in nodes.items():
        _check(name in NODE_MODULES, f'nodes.{name}', 'unknown node, allowed: '
               + ', '.join(NODE_MODULES), source)
        _check(isinstance(params, dict), f'nodes.{name}', 'expected a mapping of parameters',
               source)
    timeouts = {}
    for key, default in (('ready_timeout', 60.0), ('session_timeout', math.inf)):
        value = data.get(key, default)
        if isinstance(value, str) and value.strip().lower() in ('inf', '.inf'):
            value = math.inf
        _check(isinstance(value, (int, float)) and not isinstance(value, bool) and value > 0
               and not math.isnan(value), key,
               f'got {value!r}, allowed a number of seconds > 0 or inf', source)
        timeouts[key] = float(value)
    return SystemConfig(session=cfg, seeds=seeds, advisor=advisor, record=data.get(
        'record', True), out_dir=out_dir, namespace=namespace.rstrip('/') or '/',
        nodes={k: dict(v) for k, v in nodes.items()}, source=source, robots=robots,
        advisor_service=service.rstrip('/'), restart=data.get('restart', True),
        max_restarts=max_restarts, discovery=discovery,
        static_peers=tuple(p.strip() for p in peers), **timeouts)


def node_params(system: SystemConfig, cfg: SessionConfig, session_dir: str) -> dict[str, Any]:
    """The parameter file of one robot's session: the session for every node, then per-node
    extras. ``session_dir`` is the robot's folder (results.json, checkpoint.bin)."""
    # The launcher stops the nodes itself, in order (the recorder last): they must not end on
    # their own when the learner announces the session's end (session_status).
    doc: dict[str, Any] = {'/**': {'ros__parameters': dict(to_parameters(cfg),
                                                           exit_after_session=False)}}
    extras = {name: dict(params) for name, params in system.nodes.items()}
    learner = extras.setdefault('learner', {})
    learner.setdefault('wait_for_start', True)
    learner['results_path'] = os.path.join(session_dir, 'results.json')
    learner.setdefault('checkpoint_path', os.path.join(session_dir, 'checkpoint.bin'))
    if system.record:
        # The recorder must be matched on the writers' side too before the first message
        # (its own "matched" is the reader's side; discovery is asymmetric).
        learner.setdefault('readers', 2)
        extras.setdefault('simulator', {}).setdefault('observation_readers', 2)
    if system.advisor == 'teleop':
        teleop_timeout = float(extras.get('teleop_advisor', {}).get('timeout', 30.0))
        learner.setdefault('advice_timeout', teleop_timeout + 10.0)
    else:
        # A simulated advisor answers in milliseconds: a few seconds means it is gone or hung.
        learner.setdefault('advice_timeout', 5.0)
    for name, params in extras.items():
        if name == 'recorder':
            continue  # given on its command line: bag_path must not come from a shared file
        doc[f'/**/{name}'] = {'ros__parameters': params}
    return doc


def default_domain_id() -> int:
    env = os.environ.get('ROS_DOMAIN_ID', '').strip()
    if env:
        try:
            value = int(env)
        except ValueError:
            raise ConfigError('ROS_DOMAIN_ID', f'got {env!r}, allowed an integer in [0, 232]'
                              ) from None
        if not 0 <= value <= 232:
            raise ConfigError('ROS_DOMAIN_ID', f'got {value}, allowed an integer in [0, 232]')
        return value
    return 1 + os.getpid() % 100


def ros_env(domain_id: int, lease: int = DEFAULT_LEASE, discovery: str = 'localhost',
            static_peers: tuple[str, ...] = ()) -> dict[str, str]:
    """The environment of a node process (``lease``: its DDS participant lease, see dds.py;
    the recorder's is RECORDER_LEASE). Discovery is exactly what the system says: the
    environment's own ROS_AUTOMATIC_DISCOVERY_RANGE / ROS_STATIC_PEERS never open it."""
    env = dict(os.environ)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = DISCOVERY[discovery]
    env.pop('ROS_LOCALHOST_ONLY', None)  # deprecated in Jazzy; the range above decides
    if static_peers:
        env['ROS_STATIC_PEERS'] = ';'.join(static_peers)
    else:
        env.pop('ROS_STATIC_PEERS', None)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['PYTHONUNBUFFERED'] = '1'
    # The nodes stop if this process dies without stopping them (procwatch.py).
    env[PARENT_VARIABLE] = str(os.getpid())
    # A user's own Fast DDS profile wins; otherwise ours (see dds.py) with this lease.
    env['FASTRTPS_DEFAULT_PROFILES_FILE'] = profile_for(env, lease)
    # The nodes run as ``python -m ccrl_ros.nodes.X``: make them import the very ccrl_ros the
    # launcher runs (a source checkout works without an install).
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env['PYTHONPATH'] = os.pathsep.join([root] + [p for p in env.get('PYTHONPATH', '').split(
        os.pathsep) if p and p != root])
    return env


class Proc:
    """One node process with its log file; ``restart`` starts it again with the same log."""

    def __init__(self, name: str, kind: str, argv: list[str], env: dict[str, str],
                 log_path: str | None, robot: str = '', append: bool = False) -> None:
        self.name, self.kind, self.robot = name, kind, robot
        self.argv, self.env = argv, env
        self.log_path = log_path
        self.log = None
        self.restarts = 0
        self.popen = self._spawn(argv, 'a' if append else 'w')

    def _spawn(self, argv: list[str], mode: str) -> subprocess.Popen:
        if self.log_path:
            self.log = open(self.log_path, mode, encoding='utf-8')
        # A session of its own: Ctrl-C in the terminal reaches only the launcher, which then
        # stops the nodes in order (recorder last) instead of all at once.
        return subprocess.Popen(argv, env=self.env, stdin=subprocess.DEVNULL,
                                stdout=self.log, stderr=subprocess.STDOUT if self.log
                                else None, start_new_session=True)

    def restart(self, extra: list[str] | None = None) -> None:
        if self.log:
            self.log.close()
        self.restarts += 1
        argv = self.argv[:3] + (extra or []) + self.argv[3:]
        self.popen = self._spawn(argv, 'a')

    @property
    def pid(self) -> int:
        return self.popen.pid

    def poll(self) -> int | None:
        return self.popen.poll()

    def tail(self, lines: int = 3) -> str:
        if not self.log_path:
            return ''
        try:
            with open(self.log_path, encoding='utf-8', errors='replace') as fh:
                text = [line.rstrip() for line in fh if line.strip()]
        except OSError:
            return ''
        return ' | '.join(text[-lines:])

    def signal(self, sig: int) -> None:
        if self.popen.poll() is None:
            try:
                self.popen.send_signal(sig)
            except ProcessLookupError:
                pass

    def close(self) -> None:
        if self.log:
            self.log.close()
            self.log = None

    def stop(self, grace: float = 3.0) -> int | None:
        """SIGINT, then SIGTERM, then SIGKILL, each after ``grace`` seconds at most."""
        return stop_all([self], grace)[self.name]


def stop_all(procs: list[Proc], grace: float) -> dict[str, int | None]:
    """Stop ``procs`` together: SIGINT to all, then SIGTERM, then SIGKILL to those left, each
    after ``grace`` seconds at most (a fleet's eight learners stop in one grace, not eight)."""
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
        left = [p for p in procs if p.poll() is None]
        if not left:
            break
        for p in left:
            p.signal(sig)
        deadline = time.monotonic() + grace
        for p in left:
            try:
                p.popen.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
    codes = {}
    for p in procs:
        p.close()
        codes[p.name] = p.poll()
    return codes


def node_argv(name: str, params_file: str, namespace: str, extra: list[str] | None = None,
              node_name: str = '') -> list[str]:
    return [sys.executable, '-m', NODE_MODULES[name], '--ros-args', '--params-file',
            params_file, '-r', f'__ns:={namespace}', '-r', f'__node:={node_name or name}'
            ] + (extra or [])


def resolve(namespace: str, name: str) -> str:
    if name.startswith('/'):
        return name
    return (namespace.rstrip('/') + '/' + name) if namespace != '/' else '/' + name


@dataclass
class Robot:
    """One robot of a session: its namespace, session and folder."""

    index: int
    namespace: str
    cfg: SessionConfig
    dir: str
    params: str = ''

    @property
    def label(self) -> str:
        return f'robot_{self.index}'


class Launch:
    """One session's processes (one robot, or a fleet sharing an advisor) and the
    launcher's own ROS node that watches them."""

    def __init__(self, system: SystemConfig, cfg: SessionConfig, session_dir: str,
                 domain_id: int, say, resume: bool = False) -> None:
        self.system, self.cfg, self.dir = system, cfg, session_dir
        self.resume = resume
        self.bag_name = next_bag_name(session_dir, system.robots) if resume else 'bag'
        """The bag folder of this launch: ``bag``, or ``bag_2``, ... for a resumed session
        (the continuation of the bags before it; ``ccrl analyze`` reads them as one)."""
        self.domain_id, self.say = domain_id, say
        self.procs: dict[str, Proc] = {}
        self.record = system.record
        self.advisor = ADVISORS[system.advisor]
        self.asks = cfg.method.method != 'autonomous'
        self.fleet = system.robots > 1
        self.robots = []
        for i, ns in enumerate(system.namespaces(), start=1):
            robot_cfg = cfg.replace(seed=cfg.seed + i - 1)
            folder = os.path.join(session_dir, f'robot_{i}') if self.fleet else session_dir
            self.robots.append(Robot(i, ns, robot_cfg, folder))
        self.services = system.services()
        self.restarted: list[Proc] = []

    def proc_name(self, robot: Robot | None, name: str) -> str:
        return f'{robot.label}/{name}' if robot is not None and self.fleet else name

    def start(self, node: Any) -> None:
        os.makedirs(os.path.join(self.dir, 'logs'), exist_ok=True)
        env = ros_env(self.domain_id, discovery=self.system.discovery,
                      static_peers=self.system.static_peers)
        # The recorder's long lease: a stalled recorder is waited for, not dropped (dds.py).
        rec_env = ros_env(self.domain_id, RECORDER_LEASE, self.system.discovery,
                          self.system.static_peers)
        n = len(self.cfg.advisor_list)
        # Each learner's client(s) to the advisors' absolute services (a fleet's are shared).
        remap = []
        for i, service in enumerate(self.services):
            remap += ['-r', f'{advice_service(i, n)}:={service}']
        for robot in self.robots:
            os.makedirs(robot.dir, exist_ok=True)
            robot.params = os.path.join(robot.dir, 'params.yaml')
            with open(robot.params, 'w', encoding='utf-8') as fh:
                yaml.safe_dump(node_params(self.system, robot.cfg, robot.dir), fh,
                               sort_keys=False)
        shared = self.system.shared_namespace()
        first = self.robots[0]
        if self.record:
            # One robot: one recorder, every topic. A fleet: one recorder per robot (its own
            # namespace's topics, robot_<i>/bag) and one for the shared topics (bag): a single
            # Python recorder among 26 processes on two cores fell ~10 s behind, and the
            # samples it had not taken yet were lost when their learner exited.
            own = []
            for key, value in self.system.nodes.get('recorder', {}).items():
                if key not in ('bag_path', 'topics'):  # on its command line, see node_params
                    text = yaml.safe_dump(value, default_flow_style=True).splitlines()[0]
                    own += ['-p', f'{key}:={text}']
            if self.fleet:
                shared_topics = [protocol.DIAGNOSTICS, protocol.ROSOUT] + self.events_topics()
                self.add('recorder', None, node_argv('recorder', first.params, shared, own + [
                    '-p', f'bag_path:={os.path.join(self.dir, self.bag_name)}', '-p',
                    f'topics:=[{", ".join(shared_topics)}]']), rec_env)
                for robot in self.robots:
                    args = own + ['-p', f'bag_path:={os.path.join(robot.dir, self.bag_name)}',
                                  '-p',
                                  f'topics:=[{", ".join(protocol.ROBOT_TOPICS)}]']
                    self.add('recorder', robot, node_argv('recorder', robot.params,
                                                          robot.namespace, args), rec_env)
            else:
                self.add('recorder', None, node_argv('recorder', first.params, shared, own + [
                    '-p', f'bag_path:={os.path.join(self.dir, self.bag_name)}']), rec_env)
        for robot in self.robots:
            for name in ('simulator', 'supervisor'):
                self.add(name, robot, node_argv(name, robot.params, robot.namespace), env)
        if self.advisor:
            # The advisor serves the one service every learner calls: in the robot's
            # namespace for one robot, at /fleet/request_advice for a fleet. Several
            # advisors: one node each (advisor_<i>, index i), on advisor_<i>/request_advice.
            for i in range(n):
                key = self.advisor if n == 1 else f'advisor_{i}'
                argv = node_argv(self.advisor, first.params, shared, remap, node_name=key)
                if n > 1:
                    argv += ['-p', f'index:={i}']
                self.add(self.advisor, None, argv, env, log=self.advisor != 'teleop_advisor',
                         key=key)
        for robot in self.robots:
            argv = node_argv('learner', robot.params, robot.namespace, remap)
            if self.resume:
                argv[3:3] = ['--resume']  # from its checkpoint (before --ros-args)
            self.add('learner', robot, argv, env)

    def add(self, name: str, robot: Robot | None, argv: list[str], env: dict[str, str],
            log: bool = True, key: str = '') -> None:
        key = self.proc_name(robot, key or name)
        # The teleop advisor talks to a person: its log goes to the terminal too.
        path = os.path.join(self.dir, 'logs', key.replace('/', '_') + '.log') if log else None
        self.procs[key] = Proc(key, name, argv, env, path,
                               robot=robot.namespace if robot is not None else '',
                               append=self.resume)  # a resumed session continues its logs

    def learners(self) -> list[Proc]:
        return [p for p in self.procs.values() if p.kind == 'learner']

    def recover(self, proc: Proc, rc: int) -> bool:
        """Restart a dead restartable node; False if it may not be restarted."""
        system = self.system
        if not system.restart or proc.kind not in RESTARTABLE \
                or proc.restarts >= system.max_restarts or rc == 2:
            return False  # exit 2: a refused configuration, the same again on a restart
        extra = ['--resume'] if proc.kind == 'learner' else []
        print(f'ccrl launch: warning: {proc.name} exited with code {rc}; restarting it '
              f'({proc.restarts + 1}/{system.max_restarts}'
              f'{", resuming from its checkpoint" if extra else ""})', file=sys.stderr,
              flush=True)
        proc.restart(extra)
        if proc.kind == 'learner':
            self.restarted.append(proc)
        return True

    def check_alive(self, running: bool = False) -> None:
        """Raise NodeFailed for a dead node; once the session is ``running``, a learner that
        finished is fine and a restartable node is restarted instead."""
        for proc in self.procs.values():
            rc = proc.poll()
            if rc is None or (running and proc.kind == 'learner' and rc == 0):
                continue
            if running and self.recover(proc, rc):
                continue
            raise NodeFailed(proc.name, rc, proc.tail())

    def recorder_topics(self) -> dict[str, tuple[str, list[str]]]:
        """Recorder process -> (its namespace, the topics it must have matched)."""
        if not self.record:
            return {}
        events = self.events_topics() if self.asks else []
        if not self.fleet:
            robot = self.robots[0]
            return {'recorder': (robot.namespace, [resolve(robot.namespace, t) for t in
                                                   protocol.LAUNCH_RECORDED] + events)}
        out = {'recorder': (self.system.shared_namespace(), [protocol.DIAGNOSTICS] + events)}
        for robot in self.robots:
            out[self.proc_name(robot, 'recorder')] = (robot.namespace, [
                resolve(robot.namespace, t) for t in protocol.ROBOT_TOPICS])
        return out

    def events_topics(self) -> list[str]:
        return [protocol.events_topic(service) for service in self.services]

    def events_needed(self) -> int:
        """Introspection publishers on each advice events topic: each learner's client and
        the advisor's server (an external advisor may have none)."""
        return len(self.robots) + (1 if self.advisor else 0)

    def wait_ready(self, node: Any, learners: list[Proc] | None = None) -> None:
        """Nodes up, the recorder matched on every topic, then each learner's ~/start
        (``learners``: only these, restarted while the session runs)."""
        import rclpy
        from std_srvs.srv import Trigger
        running = learners is not None
        learners = learners if learners is not None else self.learners()
        timeout = self.system.ready_timeout
        deadline = time.monotonic() + timeout
        recorders = self.recorder_topics()
        status_clis = {name: node.create_client(Trigger, resolve(ns, protocol.RECORDER_STATUS))
                       for name, (ns, _topics) in recorders.items()}
        start_clis = {p.name: node.create_client(Trigger,
                                                 resolve(p.robot, protocol.LEARNER_START))
                      for p in learners}
        pending_recorders = set(recorders)
        last_missing = ''
        phase = 'recorder' if self.record else 'learner'
        waiting = set(start_clis)
        futures: dict[str, Any] = {}
        try:
            while True:
                self.check_alive(running)
                if time.monotonic() > deadline:
                    raise ProtocolError(f'not ready after {timeout:g} s: '
                                        f'{last_missing or phase}')
                rclpy.spin_once(node, timeout_sec=0.05)
                # A call is sent again if unanswered for CALL_RETRY s: the first one may have
                # gone to the ghost of a killed process (its endpoints outlive it until their
                # DDS lease expires) before the new server existed.
                for key, (future, sent, cli) in list(futures.items()):
                    if not future.done() and time.monotonic() - sent > CALL_RETRY:
                        cli.remove_pending_request(future)
                        del futures[key]
                if phase == 'recorder':
                    for name in sorted(pending_recorders):
                        reply = self._reply(futures, name, status_clis[name])
                        if reply is None:
                            continue
                        have = protocol.decode_matched(reply.success, reply.message)
                        missing = [t for t in recorders[name][1] if t not in have]
                        for topic in self.events_topics() if self.asks else []:
                            if topic not in recorders[name][1]:
                                continue
                            # The learners' clients and the advisor's server each publish
                            # events: wait until all those publishers exist, so "matched"
                            # covers them.
                            events = node.count_publishers(topic)
                            if events < self.events_needed():
                                missing.append(f'{topic} publishers '
                                               f'({events}/{self.events_needed()})')
                        if not missing:
                            pending_recorders.discard(name)
                        else:
                            last_missing = f'{name} waiting for ' + ', '.join(missing[:4]) + (
                                f' and {len(missing) - 4} more' if len(missing) > 4 else '')
                    if not pending_recorders:
                        phase = 'learner'
                        self.say('recorder subscribed to every topic' if len(recorders) == 1
                                 else f'{len(recorders)} recorders subscribed to every topic')
                    else:
                        time.sleep(0.1)
                    continue
                for name in sorted(waiting):
                    reply = self._reply(futures, name, start_clis[name])
                    if reply is None:
                        continue
                    if reply.success:
                        waiting.discard(name)
                    else:
                        last_missing = f'{name}: {reply.message}'
                if not waiting:
                    return
                time.sleep(0.05)
        finally:
            for cli in status_clis.values():
                node.destroy_client(cli)
            for cli in start_clis.values():
                node.destroy_client(cli)

    @staticmethod
    def _reply(futures: dict[str, Any], key: str, cli: Any) -> Any:
        """The reply of the call ``key`` if it came (a new call is sent if none is under way);
        None while waiting."""
        from std_srvs.srv import Trigger
        entry = futures.get(key)
        if entry is None:
            if cli.service_is_ready():
                futures[key] = (cli.call_async(Trigger.Request()), time.monotonic(), cli)
            return None
        if not entry[0].done():
            return None
        del futures[key]
        return entry[0].result()

    def wait_done(self, node: Any) -> int:
        timeout = self.system.session_timeout
        deadline = time.monotonic() + timeout if math.isfinite(timeout) else math.inf
        while any(p.poll() != 0 for p in self.learners()):
            self.check_alive(running=True)
            while self.restarted:
                # A resumed learner waits for ~/start like the first: the recorder must have
                # matched its publishers before it goes on.
                restarted, self.restarted = self.restarted, []
                self.wait_ready(node, restarted)
                for proc in restarted:
                    self.say(f'{proc.name} resumed')
            if time.monotonic() > deadline:
                raise ProtocolError(f'session not finished after {timeout:g} s')
            time.sleep(0.05)
        return 0

    def stop(self) -> dict[str, int | None]:
        codes: dict[str, int | None] = {}
        for kinds in STOP_ORDER:
            group = [p for p in self.procs.values() if p.kind in kinds]
            if group:
                codes.update(stop_all(group, grace=5.0 if 'recorder' in kinds else 3.0))
        return codes


class NodeFailed(ProtocolError):
    def __init__(self, name: str, rc: int, detail: str) -> None:
        self.name, self.rc = name, rc
        super().__init__(f'{name} exited with code {rc}' + (f': {detail}' if detail else ''))


SESSION_SYSTEM = 'system.yaml'
"""The system file of one session, written into its folder (what ``--resume`` reads)."""


def session_system(system: SystemConfig, cfg: SessionConfig, out_dir: str) -> dict[str, Any]:
    """A system-file mapping that runs exactly this one session again."""
    return {'session': cfg.to_mapping(), 'seeds': 1, 'robots': system.robots,
            'advisor': system.advisor, 'advisor_service': system.advisor_service,
            'record': system.record, 'out_dir': out_dir, 'namespace': system.namespace,
            'nodes': system.nodes, 'ready_timeout': system.ready_timeout,
            'session_timeout': system.session_timeout, 'restart': system.restart,
            'max_restarts': system.max_restarts, 'discovery': system.discovery,
            'static_peers': list(system.static_peers)}


def next_bag_name(session_dir: str, robots: int = 1) -> str:
    """``bag_<n>``: the first continuation bag name free in the session (and its robots)."""
    folders = [session_dir] + [os.path.join(session_dir, f'robot_{i}')
                               for i in range(1, robots + 1) if robots > 1]
    n = 2
    while any(os.path.exists(os.path.join(f, f'bag_{n}')) for f in folders):
        n += 1
    return f'bag_{n}'


def session_name(cfg: SessionConfig, robots: int = 1) -> str:
    world = os.path.splitext(os.path.basename(cfg.world))[0]
    fleet = f'fleet{robots}_' if robots > 1 else ''
    return f'{fleet}{world}_{cfg.method.method}_seed{cfg.seed}_{time.strftime("%Y%m%d-%H%M%S")}'


def summarize(results_path: str) -> dict[str, Any]:
    with open(results_path, encoding='utf-8') as fh:
        doc = json.load(fh)
    modes = doc['modes']
    faults = doc.get('advice_faults') or {}
    return {'episodes': len(doc['steps']), 'total_steps': doc['total_steps'],
            'steps_per_s': doc.get('steps_per_s'),
            'guided': sum(1 for m in modes if m == MODE_GUIDED),
            'helped': sum(doc['helped']), 'rejected_at': doc['rejected_at'],
            'helped_by': [int(sum(col)) for col in zip(*doc.get('helped_by') or [[]])],
            'final_steps': doc['steps'][-1] if doc['steps'] else 0,
            'requests': sum(e.get('requests', 0) for e in doc['episodes']),
            'unavailable': sum(e.get('unavailable', 0) for e in doc['episodes']),
            'advice_faults': sum(faults.values()),
            'fallback_episodes': doc.get('fallback_episodes', 0),
            'resumed_from': doc.get('resumed_from', 0)}


def run_system(system: SystemConfig, domain_id: int, say=lambda text: None,
               resume_dir: str = '') -> tuple[int, list[dict[str, Any]]]:
    """Run every session of ``system``; (exit code, one summary per finished robot session).

    Each summary has ``seed``, ``robot`` (its namespace), ``episodes``, ``total_steps``,
    ``steps_per_s``, ``guided``, ``helped``, ``requests``, ``unavailable``,
    ``advice_faults``, ``fallback_episodes``, ``resumed_from``, ``rejected_at``,
    ``final_steps``, ``dir`` (the robot's folder) and ``bag`` (the session's rosbag2 folder,
    '' without recording). Sets this process's ROS environment (LOCALHOST discovery,
    ``domain_id``) for the launcher's own node.
    """
    if system.record and importlib.util.find_spec(NODE_MODULES['recorder']) is None:
        print('ccrl launch: warning: no recorder in this build, running without a bag',
              file=sys.stderr)
        system.record = False
    # The launcher's own node (readiness, ~/start) lives on the same domain and loopback.
    for note in discovery_notes(system, os.environ):
        print(f'ccrl launch: {note}', file=sys.stderr, flush=True)
    os.environ.update(ros_env(domain_id, discovery=system.discovery,
                              static_peers=system.static_peers))
    if not system.static_peers:
        os.environ.pop('ROS_STATIC_PEERS', None)
    os.environ.pop('ROS_LOCALHOST_ONLY', None)
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    def on_term(_signum: int, _frame: Any) -> None:
        raise KeyboardInterrupt

    old_term = signal.signal(signal.SIGTERM, on_term)
    rclpy.init(args=['ccrl_launch'], signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('ccrl_launch', namespace=system.shared_namespace(),
                             start_parameter_services=False)
    summaries = []
    rc = 0
    launch = None
    try:
        for i in range(system.seeds):
            cfg = system.session.replace(seed=system.session.seed + i * system.robots)
            if resume_dir:
                session_dir = os.path.abspath(resume_dir)
            else:
                session_dir = os.path.abspath(os.path.join(system.out_dir,
                                                           session_name(cfg, system.robots)))
                base, n = session_dir, 1
                while os.path.exists(session_dir):  # the same seed again within a second
                    n += 1
                    session_dir = f'{base}-{n}'
                os.makedirs(session_dir)
                with open(os.path.join(session_dir, SESSION_SYSTEM), 'w',
                          encoding='utf-8') as fh:
                    yaml.safe_dump(session_system(system, cfg, system.out_dir), fh,
                                   sort_keys=False)
            launch = Launch(system, cfg, session_dir, domain_id, say, resume=bool(resume_dir))
            fleet = (f', {system.robots} robots (seeds {cfg.seed}..'
                     f'{cfg.seed + system.robots - 1})' if system.robots > 1 else '')
            say(f'session {i + 1}/{system.seeds}: seed {cfg.seed}{fleet}, {cfg.episodes} '
                f'episodes, {cfg.method.method}, domain {domain_id} -> {session_dir}')
            t0 = time.monotonic()
            try:
                launch.start(node)
                launch.wait_ready(node)
                say(f'all nodes ready after {time.monotonic() - t0:.1f} s; session running')
                launch.wait_done(node)
            except ProtocolError as err:
                print(f'ccrl launch: error: {err}', file=sys.stderr, flush=True)
                rc = 2 if isinstance(err, NodeFailed) and err.rc == 2 else 1
            finally:
                codes = launch.stop()
            bad = {n: c for n, c in codes.items() if c not in (0, None)
                   and not n.endswith('learner')}
            if bad and rc == 0:
                print(f'ccrl launch: warning: nodes exited with {bad}', file=sys.stderr)
            if rc:
                break
            for robot in launch.robots:
                summary = summarize(os.path.join(robot.dir, 'results.json'))
                summary.update(seed=robot.cfg.seed, robot=robot.namespace, dir=robot.dir,
                               bag=os.path.join(robot.dir, launch.bag_name)
                               if system.record else '',
                               shared_bag=os.path.join(session_dir, launch.bag_name)
                               if system.record and launch.fleet else '')
                summaries.append(summary)
                rate = summary['steps_per_s'] or 0.0
                who = f'{robot.namespace} ' if launch.fleet else ''
                say(f'{who}seed {robot.cfg.seed}: {summary["episodes"]} episodes, '
                    f'{summary["total_steps"]} steps ({rate:.0f} steps/s), {summary["guided"]} '
                    f'guided, {summary["helped"]} helped steps'
                    + (' (' + ', '.join(f'advisor {i}: {h}' for i, h in
                                        enumerate(summary['helped_by'])) + ')'
                       if len(summary['helped_by']) > 1 else '')
                    + ', rejected at '
                    f'{summary["rejected_at"] or "-"}, final episode {summary["final_steps"]} '
                    'steps' + (f', {summary["advice_faults"]} advice faults'
                               if summary['advice_faults'] else '')
                    + (f', {summary["fallback_episodes"]} episodes without supervisor'
                       if summary['fallback_episodes'] else ''))
    except KeyboardInterrupt:
        print('ccrl launch: interrupted, stopping the nodes', file=sys.stderr, flush=True)
        if launch is not None:
            launch.stop()
        rc = 130
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        signal.signal(signal.SIGTERM, old_term)
    return rc, summaries


def discovery_notes(system: SystemConfig, environ: Mapping[str, str]) -> list[str]:
    """What ``ccrl launch`` says about discovery: the environment's settings it does not use,
    and what a non-loopback discovery opens."""
    notes = []
    want = DISCOVERY[system.discovery]
    have = environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', '')
    if have and have.upper() != want:
        notes.append(f'note: ROS_AUTOMATIC_DISCOVERY_RANGE={have} of the environment not '
                     f'used: discovery is {system.discovery} (--discovery to choose)')
    if environ.get('ROS_STATIC_PEERS', '') and not system.static_peers:
        notes.append(f'note: ROS_STATIC_PEERS={environ["ROS_STATIC_PEERS"]} of the environment '
                     'not used (--static-peers to choose)')
    if system.discovery != 'localhost' or system.static_peers:
        reach = ('every host of the local network' if system.discovery == 'subnet' else
                 'the hosts ' + ', '.join(system.static_peers))
        notes.append(f'warning: discovery {system.discovery}'
                     + (f', static peers {";".join(system.static_peers)}'
                        if system.static_peers else '')
                     + f': {reach} on the same domain can read, publish and advise '
                     '(docs/reliability.md)')
    return notes


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument('system', nargs='?', default=None,
                   help='system YAML file (default: the packaged config/system.yaml)')
    p.add_argument('--out-dir', default=None, help='where session folders (bag, results, '
                   'logs) go (default: the system file\'s out_dir)')
    p.add_argument('--seed', type=int, default=None, help='first session seed')
    p.add_argument('--seeds', type=int, default=None, help='number of sessions')
    p.add_argument('--episodes', type=int, default=None)
    p.add_argument('--world', default=None)
    p.add_argument('--method', default=None)
    p.add_argument('--advisor', choices=sorted(ADVISORS), default=None)
    p.add_argument('--robots', type=int, default=None, help='N robots (namespaces /robot_1 .. '
                   '/robot_N, each with its simulator, learner and supervisor) sharing one '
                   'advisor at /fleet/request_advice and one recorder')
    p.add_argument('--no-restart', dest='restart', action='store_false', default=None,
                   help='end the session when any node dies (default: restart a dead advisor '
                   'or supervisor, resume a dead learner from its checkpoint)')
    p.add_argument('--no-record', dest='record', action='store_false', default=None,
                   help='do not start the recorder (no bag)')
    p.add_argument('--domain-id', type=int, default=None,
                   help='ROS_DOMAIN_ID of the system (default: the environment\'s, else one '
                   'derived from the pid)')
    p.add_argument('--discovery', choices=sorted(DISCOVERY), default=None,
                   help='DDS discovery of every node: localhost (default: this machine '
                   'only) or subnet (the local network: a teleop station or an advisor on '
                   'another machine can join; see docs/reliability.md)')
    p.add_argument('--static-peers', default=None, metavar='HOST[;HOST...]',
                   help='ROS_STATIC_PEERS of every node: hosts to discover by unicast, also '
                   'with --discovery localhost (no multicast)')
    p.add_argument('--quiet', action='store_true', help='print only the final summary')
    p.add_argument('--resume', metavar='SESSION_DIR', default=None,
                   help='continue the session in this folder, e.g. after the launcher was '
                   'killed: the same system (its system.yaml), the learners from their '
                   'checkpoints, the recording in a continuation bag (bag_2, ...)')


def run_cli(args: argparse.Namespace) -> int:
    from ccrl_ros.ros_entry import missing_ros_message, ros_missing
    if ros_missing():
        print(missing_ros_message('ccrl launch', ros_missing()), file=sys.stderr)
        return 2
    overrides = {'seed': args.seed, 'episodes': args.episodes, 'world': args.world,
                 'method': args.method, 'seeds': args.seeds, 'advisor': args.advisor,
                 'record': args.record, 'out_dir': args.out_dir, 'robots': args.robots,
                 'restart': args.restart, 'discovery': args.discovery,
                 'static_peers': args.static_peers}
    resume_dir = ''
    if args.resume:
        resume_dir = args.resume.rstrip('/')
        path = os.path.join(resume_dir, SESSION_SYSTEM)
        if not os.path.isfile(path):
            raise ConfigError('resume', f'{resume_dir} is not a session folder of ccrl launch '
                              f'(no {SESSION_SYSTEM})')
        if args.system or any(v is not None for v in overrides.values()):
            raise ConfigError('resume', 'takes no system file or session options: the '
                              f'session is the one in {path}')
        args.system = path
    system = load_system(args.system, overrides)
    domain_id = args.domain_id if args.domain_id is not None else default_domain_id()
    if not 0 <= domain_id <= 232:
        raise ConfigError('domain-id', f'got {domain_id}, allowed an integer in [0, 232]')

    def say(text: str) -> None:
        if not args.quiet:
            print(f'ccrl launch: {text}', flush=True)

    rc, summaries = run_system(system, domain_id, say, resume_dir=resume_dir)
    for s in summaries:
        where = s['bag'] or s['dir']
        who = f'{s["robot"]} ' if system.robots > 1 else ''
        print(f'{who}seed {s["seed"]}: {s["total_steps"]} steps, {s["guided"]} guided episodes, '
              f'{s["helped"]} helped steps -> {where}')
    return rc
