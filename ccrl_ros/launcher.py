"""``ccrl launch [SYSTEM.yaml]``: the ROS 2 node system as separate processes, session by session.

A system file (default: the packaged ``config/system.yaml``) names the session (SessionConfig
fields, as for ``ccrl run --config``), how many seeds to run, the advisor (simulated or
teleop), whether to record, where the output goes and node-only parameters. For each session
(seed, seed+1, ...) the launcher:

1. writes ``<out>/<session>/params.yaml`` (``/**`` keyed: every node reads the same session)
   and starts simulator, advisor (or teleop_advisor), supervisor, recorder and learner, each
   a process of its own under the namespace (default ``/ccrl``), with
   ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and one ``ROS_DOMAIN_ID`` (``--domain-id``,
   else the environment's, else one derived from the launcher's pid);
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

from ccrl_ros.config import SessionConfig, paper_beta
from ccrl_ros.errors import ConfigError, ProtocolError
from ccrl_ros.resources import config_path

NODE_MODULES = {
    'simulator': 'ccrl_ros.nodes.simulator',
    'learner': 'ccrl_ros.nodes.learner',
    'advisor': 'ccrl_ros.nodes.advisor',
    'teleop_advisor': 'ccrl_ros.nodes.teleop_advisor',
    'supervisor': 'ccrl_ros.nodes.supervisor',
    'recorder': 'ccrl_ros.nodes.recorder',
}
ADVISORS = {'simulated': 'advisor', 'teleop': 'teleop_advisor'}
SYSTEM_KEYS = {'session', 'seeds', 'advisor', 'record', 'out_dir', 'namespace', 'nodes',
               'ready_timeout', 'session_timeout'}
# The learner starts only once the recorder has matched these (relative names).
RECORDED_TOPICS = ('action', 'observation', 'mode', 'episode_summary', 'session_config',
                   'world', 'world_markers', 'robot_marker', '/diagnostics')
ADVICE_EVENTS = 'request_advice/_service_event'
STOP_ORDER = ('learner', 'supervisor', 'advisor', 'teleop_advisor', 'simulator', 'recorder')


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
    source: str = ''


def _check(cond: bool, key: str, message: str, source: str) -> None:
    if not cond:
        raise ConfigError(key, message, source)


def load_system(path: str | None, overrides: Mapping[str, Any] | None = None) -> SystemConfig:
    """Read and check a system file (None: the packaged default); ``overrides`` on top."""
    from ccrl_ros.engine.single import load_yaml_mapping
    source = path or config_path('system.yaml')
    data = load_yaml_mapping(source, 'system')
    for key in data:
        _check(key in SYSTEM_KEYS, str(key), 'unknown key, allowed: '
               + ', '.join(sorted(SYSTEM_KEYS)), source)
    session = dict(data.get('session') or {})
    _check(isinstance(data.get('session', {}), dict), 'session', 'expected a mapping', source)
    for key, value in (overrides or {}).items():
        if value is None:
            continue
        if key in ('seed', 'episodes', 'world'):
            session[key] = value
        elif key == 'method':
            session.setdefault('method', {})['method'] = value
        else:
            data[key] = value
    learner = session.get('learner') or {}
    if isinstance(learner, dict) and 'beta' not in learner:
        # Same default as ``ccrl run``: the paper's best decay for the world.
        session['learner'] = dict(learner, beta=paper_beta(str(session.get('world', 'I'))))
    cfg = SessionConfig.from_mapping(session, source, prefix='session.')
    seeds = data.get('seeds', 1)
    _check(isinstance(seeds, int) and not isinstance(seeds, bool) and 1 <= seeds <= 10000,
           'seeds', f'got {seeds!r}, allowed an integer in [1, 10000]', source)
    advisor = data.get('advisor', 'simulated')
    _check(advisor in ADVISORS, 'advisor', f'got {advisor!r}, allowed one of '
           + ', '.join(ADVISORS), source)
    record = data.get('record', True)
    _check(isinstance(record, bool), 'record', f'got {record!r}, allowed true or false', source)
    out_dir = data.get('out_dir', 'ccrl_runs')
    _check(isinstance(out_dir, str) and out_dir != '', 'out_dir', 'expected a folder path',
           source)
    namespace = data.get('namespace', '/ccrl')
    _check(isinstance(namespace, str) and namespace.startswith('/')
           and all(p.isidentifier() for p in namespace.strip('/').split('/') if p),
           'namespace', f'got {namespace!r}, expected an absolute ROS namespace like /ccrl',
           source)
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
        _check(isinstance(value, (int, float)) and not isinstance(value, bool) and value > 0,
               key, f'got {value!r}, allowed a number of seconds > 0 or inf', source)
        timeouts[key] = float(value)
    return SystemConfig(session=cfg, seeds=seeds, advisor=advisor, record=record,
                        out_dir=out_dir, namespace=namespace.rstrip('/') or '/',
                        nodes={k: dict(v) for k, v in nodes.items()}, source=source,
                        **timeouts)


def node_params(system: SystemConfig, cfg: SessionConfig, session_dir: str) -> dict[str, Any]:
    """The parameter file of one session: the session for every node, then per-node extras."""
    doc: dict[str, Any] = {'/**': {'ros__parameters': cfg.to_mapping()}}
    extras = {name: dict(params) for name, params in system.nodes.items()}
    learner = extras.setdefault('learner', {})
    learner.setdefault('wait_for_start', True)
    learner['results_path'] = os.path.join(session_dir, 'results.json')
    if system.advisor == 'teleop':
        teleop_timeout = float(extras.get('teleop_advisor', {}).get('timeout', 30.0))
        learner.setdefault('advice_timeout', teleop_timeout + 10.0)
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


def ros_env(domain_id: int) -> dict[str, str]:
    env = dict(os.environ)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['PYTHONUNBUFFERED'] = '1'
    # The nodes run as ``python -m ccrl_ros.nodes.X``: make them import the very ccrl_ros the
    # launcher runs (a source checkout works without an install).
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env['PYTHONPATH'] = os.pathsep.join([root] + [p for p in env.get('PYTHONPATH', '').split(
        os.pathsep) if p and p != root])
    return env


class Proc:
    """One node process with its log file."""

    def __init__(self, name: str, argv: list[str], env: dict[str, str], log_path: str | None
                 ) -> None:
        self.name = name
        self.log_path = log_path
        self.log = open(log_path, 'w', encoding='utf-8') if log_path else None
        # A session of its own: Ctrl-C in the terminal reaches only the launcher, which then
        # stops the nodes in order (recorder last) instead of all at once.
        self.popen = subprocess.Popen(argv, env=env, stdin=subprocess.DEVNULL,
                                      stdout=self.log, stderr=subprocess.STDOUT if self.log
                                      else None, start_new_session=True)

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

    def stop(self, grace: float = 3.0) -> int | None:
        """SIGINT, then SIGTERM, then SIGKILL, each after ``grace`` seconds at most."""
        for sig, wait in ((signal.SIGINT, grace), (signal.SIGTERM, grace),
                          (signal.SIGKILL, grace)):
            if self.popen.poll() is not None:
                break
            try:
                self.popen.send_signal(sig)
            except ProcessLookupError:
                break
            try:
                self.popen.wait(timeout=wait)
            except subprocess.TimeoutExpired:
                continue
        if self.log:
            self.log.close()
            self.log = None
        return self.popen.poll()


def node_argv(name: str, params_file: str, namespace: str, extra: list[str] | None = None
              ) -> list[str]:
    return [sys.executable, '-m', NODE_MODULES[name], '--ros-args', '--params-file',
            params_file, '-r', f'__ns:={namespace}', '-r', f'__node:={name}'] + (extra or [])


def resolve(namespace: str, name: str) -> str:
    if name.startswith('/'):
        return name
    return (namespace.rstrip('/') + '/' + name) if namespace != '/' else '/' + name


class Launch:
    """One session's processes and the launcher's own ROS node that watches them."""

    def __init__(self, system: SystemConfig, cfg: SessionConfig, session_dir: str,
                 domain_id: int, say) -> None:
        self.system, self.cfg, self.dir = system, cfg, session_dir
        self.domain_id, self.say = domain_id, say
        self.procs: dict[str, Proc] = {}
        self.record = system.record
        self.advisor = ADVISORS[system.advisor]
        self.asks = cfg.method.method != 'autonomous'

    def start(self, node: Any) -> None:
        os.makedirs(os.path.join(self.dir, 'logs'), exist_ok=True)
        params = os.path.join(self.dir, 'params.yaml')
        with open(params, 'w', encoding='utf-8') as fh:
            yaml.safe_dump(node_params(self.system, self.cfg, self.dir), fh, sort_keys=False)
        env = ros_env(self.domain_id)
        ns = self.system.namespace
        names = []
        if self.record:
            names.append('recorder')
        names += ['simulator', 'supervisor', self.advisor, 'learner']
        for name in names:
            extra = []
            if name == 'recorder':
                extra = ['-p', f'bag_path:={os.path.join(self.dir, "bag")}']
            # The teleop advisor talks to a person: its log goes to the terminal too.
            log = None if name == 'teleop_advisor' else os.path.join(self.dir, 'logs',
                                                                     name + '.log')
            self.procs[name] = Proc(name, node_argv(name, params, ns, extra), env, log)

    def check_alive(self, allow_learner_exit: bool = False) -> None:
        for name, proc in self.procs.items():
            rc = proc.poll()
            if rc is None or (allow_learner_exit and name == 'learner' and rc == 0):
                continue
            detail = proc.tail()
            raise NodeFailed(name, rc, detail)

    def wait_ready(self, node: Any) -> None:
        """Nodes up, the recorder matched on every topic, then the learner's ~/start."""
        import rclpy
        from std_srvs.srv import Trigger
        ns = self.system.namespace
        deadline = time.monotonic() + self.system.ready_timeout
        start_cli = node.create_client(Trigger, resolve(ns, 'learner/start'))
        status_cli = node.create_client(Trigger, resolve(ns, 'recorder/status'))
        wanted = [resolve(ns, t) for t in RECORDED_TOPICS]
        if self.asks:
            wanted.append(resolve(ns, ADVICE_EVENTS))
        last_missing = ''
        phase = 'recorder' if self.record else 'learner'
        future = None
        while True:
            self.check_alive()
            if time.monotonic() > deadline:
                raise ProtocolError(f'not ready after {self.system.ready_timeout:g} s: '
                                    f'{last_missing or phase}')
            rclpy.spin_once(node, timeout_sec=0.05)
            if future is not None and not future.done():
                continue
            if future is not None:
                reply = future.result()
                future = None
                if phase == 'recorder':
                    have = set(reply.message.split('\n')) if reply.success else set()
                    missing = [t for t in wanted if t not in have]
                    if self.asks:
                        # The learner's client and the advisor's server each publish events:
                        # wait until both publishers exist, so "matched" covers both.
                        events = node.count_publishers(resolve(ns, ADVICE_EVENTS))
                        if events < 2:
                            missing.append(f'{ADVICE_EVENTS} publishers ({events}/2)')
                    if not missing:
                        phase = 'learner'
                        self.say('recorder subscribed to every topic')
                    else:
                        last_missing = 'recorder waiting for ' + ', '.join(missing)
                else:
                    if reply.success:
                        return
                    last_missing = 'learner: ' + reply.message
                time.sleep(0.1)
            cli = status_cli if phase == 'recorder' else start_cli
            if cli.service_is_ready():
                future = cli.call_async(Trigger.Request())

    def wait_done(self) -> int:
        timeout = self.system.session_timeout
        deadline = time.monotonic() + timeout if math.isfinite(timeout) else math.inf
        learner = self.procs['learner']
        while learner.poll() is None:
            self.check_alive()
            if time.monotonic() > deadline:
                raise ProtocolError(f'session not finished after {timeout:g} s')
            time.sleep(0.05)
        return learner.poll() or 0

    def stop(self) -> dict[str, int | None]:
        codes = {}
        for name in STOP_ORDER:
            proc = self.procs.get(name)
            if proc is not None:
                codes[name] = proc.stop(grace=5.0 if name == 'recorder' else 3.0)
        return codes


class NodeFailed(ProtocolError):
    def __init__(self, name: str, rc: int, detail: str) -> None:
        self.name, self.rc = name, rc
        super().__init__(f'{name} exited with code {rc}' + (f': {detail}' if detail else ''))


def session_name(cfg: SessionConfig) -> str:
    world = os.path.splitext(os.path.basename(cfg.world))[0]
    return f'{world}_{cfg.method.method}_seed{cfg.seed}_{time.strftime("%Y%m%d-%H%M%S")}'


def summarize(results_path: str) -> dict[str, Any]:
    with open(results_path, encoding='utf-8') as fh:
        doc = json.load(fh)
    modes = doc['modes']
    return {'episodes': len(doc['steps']), 'total_steps': doc['total_steps'],
            'steps_per_s': doc.get('steps_per_s'), 'guided': sum(1 for m in modes if m == 1),
            'helped': sum(doc['helped']), 'rejected_at': doc['rejected_at'],
            'final_steps': doc['steps'][-1] if doc['steps'] else 0}


def run_system(system: SystemConfig, domain_id: int, say=lambda text: None
               ) -> tuple[int, list[dict[str, Any]]]:
    """Run every session of ``system``; (exit code, one summary per finished session).

    Each summary has ``seed``, ``episodes``, ``total_steps``, ``steps_per_s``, ``guided``,
    ``helped``, ``rejected_at``, ``final_steps``, ``dir`` (the session folder) and ``bag``
    (its rosbag2 folder, '' without recording). Sets this process's ROS environment
    (LOCALHOST discovery, ``domain_id``) for the launcher's own node.
    """
    if system.record and importlib.util.find_spec(NODE_MODULES['recorder']) is None:
        print('ccrl launch: warning: no recorder in this build, running without a bag',
              file=sys.stderr)
        system.record = False
    # The launcher's own node (readiness, ~/start) lives on the same domain and loopback.
    os.environ.update(ros_env(domain_id))
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    def on_term(_signum: int, _frame: Any) -> None:
        raise KeyboardInterrupt

    old_term = signal.signal(signal.SIGTERM, on_term)
    rclpy.init(args=['ccrl_launch'], signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('ccrl_launch', namespace=system.namespace,
                             start_parameter_services=False)
    summaries = []
    rc = 0
    try:
        for i in range(system.seeds):
            cfg = system.session.replace(seed=system.session.seed + i)
            session_dir = os.path.abspath(os.path.join(system.out_dir, session_name(cfg)))
            base, n = session_dir, 1
            while os.path.exists(session_dir):  # the same seed again within a second
                n += 1
                session_dir = f'{base}-{n}'
            launch = Launch(system, cfg, session_dir, domain_id, say)
            say(f'session {i + 1}/{system.seeds}: seed {cfg.seed}, {cfg.episodes} episodes, '
                f'{cfg.method.method}, domain {domain_id} -> {session_dir}')
            t0 = time.monotonic()
            try:
                launch.start(node)
                launch.wait_ready(node)
                say(f'all nodes ready after {time.monotonic() - t0:.1f} s; session running')
                learner_rc = launch.wait_done()
                if learner_rc != 0:
                    raise NodeFailed('learner', learner_rc, launch.procs['learner'].tail())
            except ProtocolError as err:
                print(f'ccrl launch: error: {err}', file=sys.stderr, flush=True)
                rc = 2 if isinstance(err, NodeFailed) and err.rc == 2 else 1
            finally:
                codes = launch.stop()
            bad = {n: c for n, c in codes.items() if c not in (0, None) and n != 'learner'}
            if bad and rc == 0:
                print(f'ccrl launch: warning: nodes exited with {bad}', file=sys.stderr)
            if rc:
                break
            summary = summarize(os.path.join(session_dir, 'results.json'))
            summary.update(seed=cfg.seed, dir=session_dir,
                           bag=os.path.join(session_dir, 'bag') if system.record else '')
            summaries.append(summary)
            rate = summary['steps_per_s'] or 0.0
            say(f'seed {cfg.seed}: {summary["episodes"]} episodes, {summary["total_steps"]} '
                f'steps ({rate:.0f} steps/s), {summary["guided"]} guided, '
                f'{summary["helped"]} helped steps, rejected at {summary["rejected_at"] or "-"}'
                f', final episode {summary["final_steps"]} steps')
    except KeyboardInterrupt:
        print('ccrl launch: interrupted, stopping the nodes', file=sys.stderr, flush=True)
        if 'launch' in locals():
            launch.stop()
        rc = 130
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        signal.signal(signal.SIGTERM, old_term)
    return rc, summaries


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
    p.add_argument('--no-record', dest='record', action='store_false', default=None,
                   help='do not start the recorder (no bag)')
    p.add_argument('--domain-id', type=int, default=None,
                   help='ROS_DOMAIN_ID of the system (default: the environment\'s, else one '
                   'derived from the pid)')
    p.add_argument('--quiet', action='store_true', help='print only the final summary')


def run_cli(args: argparse.Namespace) -> int:
    overrides = {'seed': args.seed, 'episodes': args.episodes, 'world': args.world,
                 'method': args.method, 'seeds': args.seeds, 'advisor': args.advisor,
                 'record': args.record, 'out_dir': args.out_dir}
    system = load_system(args.system, overrides)
    domain_id = args.domain_id if args.domain_id is not None else default_domain_id()
    if not 0 <= domain_id <= 232:
        raise ConfigError('domain-id', f'got {domain_id}, allowed an integer in [0, 232]')

    def say(text: str) -> None:
        if not args.quiet:
            print(f'ccrl launch: {text}', flush=True)

    rc, summaries = run_system(system, domain_id, say)
    for s in summaries:
        where = s['bag'] or s['dir']
        print(f'seed {s["seed"]}: {s["total_steps"]} steps, {s["guided"]} guided episodes, '
              f'{s["helped"]} helped steps -> {where}')
    return rc
