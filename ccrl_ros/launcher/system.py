"""The system file of ``ccrl launch``: what runs, every key specified once and checked.

Each key of a system file is a field of :class:`SystemConfig` with its
:class:`~ccrl_ros.fields.Field` (kind, range, documentation); :func:`load_system` checks a
file against them and against each other (an external advisor needs its service, a person
cannot advise several at once, ...). The names a system implies -- namespaces, advice
services -- and the per-session files (``params.yaml``, ``system.yaml``) are built here too.
docs/launcher.md describes a session folder; config/system.yaml is the packaged default.
"""
from __future__ import annotations

import dataclasses
import math
import os
import time
from dataclasses import dataclass, field
from typing import Any, Mapping

from ccrl_ros import protocol
from ccrl_ros.config import SessionConfig, to_parameters
from ccrl_ros.records import methods
from ccrl_ros.core.world import world_beta
from ccrl_ros.dds import DISCOVERY
from ccrl_ros.errors import ConfigError
from ccrl_ros.fields import check_keys, check_value, choice, count, flag, number, text, text_list
from ccrl_ros.resources import config_path
from ccrl_ros.yaml_input import read_yaml_mapping

NODE_MODULES = {
    'simulator': 'ccrl_ros.nodes.simulator',
    'learner': 'ccrl_ros.nodes.learner',
    'advisor': 'ccrl_ros.nodes.advisor',
    'teleop_advisor': 'ccrl_ros.nodes.teleop_advisor',
    'station': 'ccrl_ros.nodes.station',
    'supervisor': 'ccrl_ros.nodes.supervisor',
    'recorder': 'ccrl_ros.nodes.recorder',
}
ADVISORS = {'simulated': 'advisor', 'teleop': 'teleop_advisor', 'station': 'station',
            'external': ''}
"""A system's ``advisor`` -> the node started for it ('' none)."""
PERSONS = ('teleop', 'station')
"""The advisors that are a person: no importance, a timeout of their own."""
FLEET_NAMESPACE = '/fleet'
"""Namespace of a fleet's shared advisor and of its recorder."""
SESSION_SYSTEM = 'system.yaml'
"""The system file of one session, written into its folder (what ``--resume`` reads)."""
TEACHER_WATCHES = tuple(m.name for m in methods.ALL if m.watches)
"""Methods whose teacher sees every state and must send its importance (not a person)."""
SECONDS = dict(lo_open=True, inf_ok=True)


@dataclass
class SystemConfig:
    """A validated system file (:func:`load_system`); each field's metadata is its Field."""

    session: SessionConfig
    seeds: int = field(default=1, metadata=count(
        'Sessions to run, seeds seed, seed+1, ... (a fleet: seed + robots, ...): one set of '
        'processes and one bag each.', 1, 10000))
    advisor: str = field(default='simulated', metadata=choice(
        'Who advises: simulated (the advisor node), teleop (teleop_advisor: a person), '
        'station (a person at the web station: one page per advisor) or external (none '
        'started: someone else serves advisor_service).', tuple(ADVISORS)))
    record: bool = field(default=True, metadata=flag(
        'Start the recorder: <out_dir>/<session>/bag.'))
    out_dir: str = field(default='ccrl_runs', metadata=text(
        'Where session folders go, one per session: bag/, results.json, params.yaml, '
        'logs/.'))
    namespace: str = field(default='/ccrl', metadata=text(
        'The namespace of the nodes of one robot (a fleet: /robot_1 .. /robot_N).'))
    nodes: dict[str, dict[str, Any]] = field(default_factory=dict, metadata={
        'doc': 'Node-only parameters, by node (see config/ccrl_nodes.yaml).'})
    ready_timeout: float = field(default=60.0, metadata=number(
        'Seconds for every node to come up and the recorder to subscribe.', 0.0, **SECONDS))
    session_timeout: float = field(default=math.inf, metadata=number(
        'Seconds for a whole session.', 0.0, **SECONDS))
    robots: int = field(default=1, metadata=count(
        'Robots of a session: N > 1 is a fleet /robot_1 .. /robot_N, each with its simulator, '
        'learner and supervisor, sharing one advisor at /fleet/request_advice and one '
        'recorder (config/fleet.yaml).', 1, 64))
    advisor_service: str = field(default='', metadata=text(
        'The advice service the learners call: empty = <namespace>/request_advice (a fleet: '
        '/fleet/request_advice); required with advisor external.'))
    restart: bool = field(default=True, metadata=flag(
        'Restart a dead advisor or supervisor and resume a dead learner from its checkpoint '
        '(false: any death ends the session).'))
    max_restarts: int = field(default=3, metadata=count(
        'Restarts per node and session.', 0, 100))
    discovery: str = field(default='localhost', metadata=choice(
        'DDS discovery of every node: localhost (this machine only) or subnet (the local '
        'network: a teleop station or an advisor on another machine can join; see '
        'docs/reliability.md).', tuple(DISCOVERY)))
    static_peers: tuple[str, ...] = field(default=(), metadata=text_list(
        'Hosts to discover by unicast (ROS_STATIC_PEERS), also with discovery localhost: a '
        'list, or one string separated by ;.'))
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
        return [resolve(ns, protocol.advice_service(i, n)) for i in range(n)]

    def shared_namespace(self) -> str:
        """Where the recorder (and a shared advisor) run."""
        return self.namespace if self.robots == 1 else FLEET_NAMESPACE

    @classmethod
    def doc(cls, key: str) -> str:
        """The documentation of a key (for ``ccrl launch --help``)."""
        return FIELDS[key].metadata['doc']


FIELDS = {f.name: f for f in dataclasses.fields(SystemConfig) if f.name != 'source'}
"""The keys of a system file (``session`` and ``nodes`` are mappings, checked apart)."""


def resolve(namespace: str, name: str) -> str:
    """The absolute name of ``name`` in ``namespace``."""
    if name.startswith('/'):
        return name
    return (namespace.rstrip('/') + '/' + name) if namespace != '/' else '/' + name


def _is_ros_name(name: str) -> bool:
    return name.startswith('/') and all(p.isidentifier() for p in name.strip('/').split('/')
                                        if p) and '//' not in name


def _check(cond: bool, key: str, message: str, source: str) -> None:
    if not cond:
        raise ConfigError(key, message, source)


def load_system(path: str | None, overrides: Mapping[str, Any] | None = None) -> SystemConfig:
    """Read and check a system file (None: the packaged default); ``overrides`` on top (the
    keys of the file, and ``seed``, ``episodes``, ``world``, ``method`` of its session)."""
    source = path or config_path('system.yaml')
    data = check_keys(read_yaml_mapping(source, 'system'), sorted(FIELDS), 'system', source)
    _check(isinstance(data.get('session', {}) or {}, dict), 'session', 'expected a mapping',
           source)
    session = dict(data.get('session') or {})
    _apply_overrides(data, session, overrides or {})
    cfg = _session(session, source)
    values = {key: check_value(key, data.get(key, f.default), f.metadata, source)
              for key, f in FIELDS.items() if 'kind' in f.metadata and key != 'static_peers'}
    values['static_peers'] = _static_peers(data.get('static_peers') or [], source)
    values['nodes'] = _nodes(data.get('nodes') or {}, source)
    _check_names(values, source)
    _check_advisors(values, cfg, source)
    values['namespace'] = values['namespace'].rstrip('/') or '/'
    values['advisor_service'] = values['advisor_service'].rstrip('/')
    return SystemConfig(session=cfg, source=source, **values)


def _apply_overrides(data: dict[str, Any], session: dict[str, Any],
                     overrides: Mapping[str, Any]) -> None:
    """Command-line overrides into the file's mapping (``data``) and its ``session``."""
    for key, value in overrides.items():
        if value is None:
            continue
        if key in ('seed', 'episodes', 'world'):
            session[key] = value
        elif key == 'method':
            method = session.get('method')
            session['method'] = dict(method if isinstance(method, dict) else {}, method=value)
        else:
            data[key] = value


def _session(session: dict[str, Any], source: str) -> SessionConfig:
    learner = session.get('learner') or {}
    if isinstance(learner, dict) and 'beta' not in learner:
        # Same default as ``ccrl run``: the paper's best decay for the world.
        session['learner'] = dict(learner, beta=world_beta(str(session.get('world', 'I'))))
    return SessionConfig.from_mapping(session, source, prefix='session.')


def _static_peers(peers: Any, source: str) -> tuple[str, ...]:
    if isinstance(peers, str):
        peers = [p for p in peers.replace(',', ';').split(';') if p.strip()]
    _check(isinstance(peers, list) and all(
        isinstance(p, str) and p.strip() and not any(c.isspace() or c == ';' for c in p.strip())
        for p in peers), 'static_peers', f'got {peers!r}, expected host names or addresses '
        '(a list, or one string separated by ;)', source)
    return tuple(p.strip() for p in peers)


LAUNCHER_OWN: dict[str, dict[str, str]] = {
    'recorder': {'bag_path': 'each session records into <out_dir>/<session>/bag (bag_2, ... '
                             'on --resume): choose out_dir (--out-dir) instead',
                 'topics': 'the recorder takes every topic of the session (a fleet: one '
                           "recorder per robot's topics and one for the shared ones)"},
    'learner': {'results_path': 'each session writes <out_dir>/<session>/results.json: '
                                'choose out_dir (--out-dir) instead'},
}
"""Node parameters ccrl launch sets itself, per session: a system file's ``nodes`` giving
one is refused (it could not be honoured), with the reason."""


def _nodes(nodes: Any, source: str) -> dict[str, dict[str, Any]]:
    _check(isinstance(nodes, dict), 'nodes', 'expected a mapping node -> parameters', source)
    for name, params in nodes.items():
        _check(name in NODE_MODULES, f'nodes.{name}', 'unknown node, allowed: '
               + ', '.join(NODE_MODULES), source)
        _check(isinstance(params, dict), f'nodes.{name}', 'expected a mapping of parameters',
               source)
        for key, why in LAUNCHER_OWN.get(name, {}).items():
            _check(key not in params, f'nodes.{name}.{key}', f'set by ccrl launch, not by a '
                   f'system file: {why}', source)
    return {k: dict(v) for k, v in nodes.items()}


def _check_out_dir(out_dir: str, source: str) -> None:
    """``out_dir``: a folder, or a path where one can be made."""
    _check(out_dir != '', 'out_dir', 'expected a folder path', source)
    _check(not os.path.exists(out_dir) or os.path.isdir(out_dir), 'out_dir',
           f"{out_dir!r} exists and is not a folder (--out-dir or the system file's out_dir)",
           source)
    parent = os.path.dirname(os.path.abspath(out_dir))
    while not os.path.exists(parent):
        parent = os.path.dirname(parent)
    _check(os.path.isdir(parent), 'out_dir', f'{out_dir!r} cannot be made: {parent} is not a '
           'folder', source)
    existing = out_dir if os.path.isdir(out_dir) else parent
    _check(os.access(existing, os.W_OK | os.X_OK), 'out_dir', f'{out_dir!r}: no permission to '
           f'write in {existing}', source)


def _check_names(values: Mapping[str, Any], source: str) -> None:
    """The folder and the ROS names a system gives."""
    _check_out_dir(values['out_dir'], source)
    namespace = values['namespace']
    _check(namespace == '/' or _is_ros_name(namespace), 'namespace',
           f'got {namespace!r}, expected an absolute ROS namespace like /ccrl', source)
    service = values['advisor_service']
    _check(service == '' or _is_ros_name(service), 'advisor_service',
           f'got {service!r}, expected an absolute service name like /fleet/request_advice',
           source)


def _check_advisors(values: Mapping[str, Any], cfg: SessionConfig, source: str) -> None:
    """Whether the advisor the system starts can serve the session's method and advisors."""
    advisor, service = values['advisor'], values['advisor_service']
    _check(advisor != 'external' or service != '', 'advisor_service',
           'required with advisor: external (the service someone else serves)', source)
    _check(advisor not in PERSONS or cfg.method.method not in TEACHER_WATCHES,
           'advisor', f'got {advisor!r}, but method {cfg.method.method} shows the teacher every '
           'state and needs its importance (max Q* - min Q*), which a person does not send '
           '(use the simulated advisor)', source)
    several = len(cfg.advisor_list)
    _check(several == 1 or advisor in ('simulated', 'station'), 'advisor',
           f'got {advisor!r}, but the session has {several} advisors: only simulated advisors '
           'and stations can be started as several (one node per index)', source)
    _check(several == 1 or service == '', 'advisor_service',
           f'names one service, but the session has {several} advisors (they serve '
           "advisor_<i>/request_advice in the robot's namespace, or /fleet for a fleet)",
           source)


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
    if system.advisor in PERSONS:
        node = ADVISORS[system.advisor]
        person_timeout = float(extras.get(node, {}).get('timeout', 30.0))
        learner.setdefault('advice_timeout', person_timeout + 10.0)
    else:
        # A simulated advisor answers in milliseconds: a few seconds means it is gone or hung.
        learner.setdefault('advice_timeout', 5.0)
    for name, params in extras.items():
        if name == 'recorder':
            continue  # given on its command line: bag_path must not come from a shared file
        doc[f'/**/{name}'] = {'ros__parameters': params}
    return doc


def session_system(system: SystemConfig, cfg: SessionConfig, out_dir: str) -> dict[str, Any]:
    """A system-file mapping that runs exactly this one session again."""
    return {'session': cfg.to_mapping(), 'seeds': 1, 'robots': system.robots,
            'advisor': system.advisor, 'advisor_service': system.advisor_service,
            'record': system.record, 'out_dir': out_dir, 'namespace': system.namespace,
            'nodes': system.nodes, 'ready_timeout': system.ready_timeout,
            'session_timeout': system.session_timeout, 'restart': system.restart,
            'max_restarts': system.max_restarts, 'discovery': system.discovery,
            'static_peers': list(system.static_peers)}


def session_name(cfg: SessionConfig, robots: int = 1) -> str:
    world = os.path.splitext(os.path.basename(cfg.world))[0]
    fleet = f'fleet{robots}_' if robots > 1 else ''
    return f'{fleet}{world}_{cfg.method.method}_seed{cfg.seed}_{time.strftime("%Y%m%d-%H%M%S")}'


def next_bag_name(session_dir: str, robots: int = 1) -> str:
    """``bag_<n>``: the first continuation bag name free in the session (and its robots)."""
    folders = [session_dir] + [os.path.join(session_dir, f'robot_{i}')
                               for i in range(1, robots + 1) if robots > 1]
    n = 2
    while any(os.path.exists(os.path.join(f, f'bag_{n}')) for f in folders):
        n += 1
    return f'bag_{n}'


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


def check_checkpoints(system: SystemConfig, resume_dir: str) -> None:
    """Refuse ``--resume`` in one line before any node starts if a learner's checkpoint in
    ``resume_dir`` is damaged or corrupt (``core.checkpoint``: its checksum, the ranges of
    what it restores, the session it belongs to). A missing one is the learner's to report."""
    from ccrl_ros.core import checkpoint
    from ccrl_ros.core.learner import N_ACTIONS
    from ccrl_ros.core.world import load_world
    own = system.nodes.get('learner', {}).get('checkpoint_path')
    cfg = system.session
    n_states = load_world(cfg.world).n_states
    for i, _ns in enumerate(system.namespaces(), start=1):
        folder = os.path.join(resume_dir, f'robot_{i}') if system.robots > 1 else resume_dir
        path = str(own) if own else os.path.join(folder, 'checkpoint.bin')
        if not os.path.exists(path):
            continue
        robot = cfg.replace(seed=cfg.seed + i - 1)
        try:
            ckpt = checkpoint.read(path)
            checkpoint.check_resumable(ckpt, robot.to_mapping(), (n_states, N_ACTIONS), path)
        except ConfigError as err:
            raise ConfigError('resume', err.reason if err.reason.startswith(path) else
                              f'{path}: {err.reason}') from None
