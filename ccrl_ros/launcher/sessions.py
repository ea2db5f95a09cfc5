"""The sessions of ``ccrl launch``: one session's processes, and the loop over the seeds.

A :class:`Launch` is one session: its folder, its node processes (one robot, or a fleet
sharing an advisor), their restarts while it runs and their ordered stop. :func:`run_system`
runs every session of a system with the launcher's own ROS node, which watches readiness
(``readiness.py``). docs/launcher.md describes the session folder, the start, the stop order
and resuming; docs/reliability.md the faults (which node is restarted, which ends a session).
"""
from __future__ import annotations

import importlib.util
import json
import math
import os
import signal
import sys
import time
from dataclasses import dataclass
from typing import Any, Callable


from ccrl_ros import yaml_input
from ccrl_ros import protocol
from ccrl_ros.config import SessionConfig
from ccrl_ros.records import methods
from ccrl_ros.core.selftests import MODE_GUIDED
from ccrl_ros.dds import RECORDER_LEASE
from ccrl_ros.errors import ProtocolError
from ccrl_ros.launcher.processes import OWN_ARGS, Proc, node_argv, ros_env, stop_all
from ccrl_ros.launcher.readiness import Readiness
from ccrl_ros.launcher.system import (ADVISORS, NODE_MODULES, SESSION_SYSTEM, SystemConfig,
                                      discovery_notes, next_bag_name, node_params, resolve,
                                      session_name, session_system)

STOP_ORDER = (('learner',), ('supervisor', 'advisor', 'teleop_advisor', 'station',
                              'simulator'),
              ('recorder',))
"""Stopped wave by wave: the learners first (no new step), the recorder last (it drains)."""
GRACE = 3.0
RECORDER_GRACE = 5.0
"""Seconds each stop signal waits (the recorder's: it drains its queues and closes the bag)."""
RESTARTABLE = ('advisor', 'teleop_advisor', 'station', 'supervisor', 'learner')
"""Nodes the launcher restarts when they die mid-session (the learner with --resume); a dead
simulator or recorder ends the session (exit 1)."""
REFUSED = 2
"""A node's exit code for a refused configuration: never restarted (it would be refused
again), and the launcher's own exit code then."""
INTERRUPTED = 130
POLL = 0.05
"""Seconds between two looks at the processes while a session runs."""
TEARDOWN_TIMEOUT = 15.0
"""Seconds the launcher's own rclpy teardown may take before it exits with its code anyway."""
RECORDER_OWN = ('bag_path', 'topics')
"""Recorder parameters given on its command line, never from the shared parameter file."""

Say = Callable[[str], None]


class NodeFailed(ProtocolError):
    def __init__(self, name: str, rc: int, detail: str) -> None:
        self.name, self.rc = name, rc
        super().__init__(f'{name} exited with code {rc}' + (f': {detail}' if detail else ''))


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


def _warn(text: str) -> None:
    print(f'ccrl launch: warning: {text}', file=sys.stderr, flush=True)


class Launch:
    """One session's processes (one robot, or a fleet sharing an advisor)."""

    def __init__(self, system: SystemConfig, cfg: SessionConfig, session_dir: str,
                 domain_id: int, say: Say, resume: bool = False) -> None:
        self.system, self.cfg, self.dir = system, cfg, session_dir
        self.resume = resume
        self.bag_name = next_bag_name(session_dir, system.robots) if resume else 'bag'
        """The bag folder of this launch: ``bag``, or ``bag_2``, ... for a resumed session
        (the continuation of the bags before it; ``ccrl analyze`` reads them as one)."""
        self.domain_id, self.say = domain_id, say
        self.procs: dict[str, Proc] = {}
        self.record = system.record
        self.advisor = ADVISORS[system.advisor]
        self.asks = methods.method(cfg.method.method).asks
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

    # -- start -------------------------------------------------------------------------------

    def start(self, node: Any = None) -> None:
        """Write each robot's parameter file and start every node, the learners last."""
        os.makedirs(os.path.join(self.dir, 'logs'), exist_ok=True)
        system = self.system
        env = ros_env(self.domain_id, discovery=system.discovery,
                      static_peers=system.static_peers)
        n = len(self.cfg.advisor_list)
        # Each learner's client(s) to the advisors' absolute services (a fleet's are shared).
        remap = []
        for i, service in enumerate(self.services):
            remap += ['-r', f'{protocol.advice_service(i, n)}:={service}']
        self.write_params()
        if self.record:
            # The recorder's long lease: a stalled recorder is waited for, not dropped (dds.py).
            self.start_recorders(ros_env(self.domain_id, RECORDER_LEASE, system.discovery,
                                         system.static_peers))
        for robot in self.robots:
            for name in ('simulator', 'supervisor'):
                self.add(name, robot, node_argv(name, robot.params, robot.namespace), env)
        if self.advisor:
            self.start_advisors(env, remap)
        for robot in self.robots:
            argv = node_argv('learner', robot.params, robot.namespace, remap)
            if self.resume:
                argv[OWN_ARGS:OWN_ARGS] = ['--resume']  # from its checkpoint
            self.add('learner', robot, argv, env)

    def write_params(self) -> None:
        for robot in self.robots:
            os.makedirs(robot.dir, exist_ok=True)
            robot.params = os.path.join(robot.dir, 'params.yaml')
            with open(robot.params, 'w', encoding='utf-8') as fh:
                yaml_input.dump(node_params(self.system, robot.cfg, robot.dir), fh,
                               sort_keys=False)

    def start_recorders(self, env: dict[str, str]) -> None:
        """One robot: one recorder, every topic. A fleet: one recorder per robot (its own
        namespace's topics, robot_<i>/bag) and one for the shared topics (bag): a single
        Python recorder among 26 processes on two cores fell ~10 s behind, and the samples
        it had not taken yet were lost when their learner exited."""
        own = []
        for key, value in self.system.nodes.get('recorder', {}).items():
            if key not in RECORDER_OWN:
                text = yaml_input.dump(value, default_flow_style=True).splitlines()[0]
                own += ['-p', f'{key}:={text}']
        shared, first = self.system.shared_namespace(), self.robots[0]

        def bag(folder: str) -> list[str]:
            return ['-p', f'bag_path:={os.path.join(folder, self.bag_name)}']
        if not self.fleet:
            self.add('recorder', None, node_argv('recorder', first.params, shared,
                                                 own + bag(self.dir)), env)
            return
        shared_topics = [protocol.DIAGNOSTICS, protocol.ROSOUT] + self.events_topics()
        self.add('recorder', None, node_argv('recorder', first.params, shared, own + bag(
            self.dir) + ['-p', f'topics:=[{", ".join(shared_topics)}]']), env)
        for robot in self.robots:
            args = own + bag(robot.dir) + [
                '-p', f'topics:=[{", ".join(protocol.ROBOT_TOPICS)}]']
            self.add('recorder', robot, node_argv('recorder', robot.params, robot.namespace,
                                                  args), env)

    def start_advisors(self, env: dict[str, str], remap: list[str]) -> None:
        """The advisor serves the one service every learner calls: in the robot's namespace
        for one robot, at /fleet/request_advice for a fleet. Several advisors: one node each
        (advisor_<i>, index i), on advisor_<i>/request_advice."""
        n = len(self.cfg.advisor_list)
        params, shared = self.robots[0].params, self.system.shared_namespace()
        for i in range(n):
            key = self.advisor if n == 1 else f'advisor_{i}'
            argv = node_argv(self.advisor, params, shared, remap, node_name=key)
            if n > 1:
                argv += ['-p', f'index:={i}']
            # The teleop advisor and the station talk to a person: their output (the prompt,
            # the station's page URL) goes to the terminal.
            self.add(self.advisor, None, argv, env,
                     log=self.advisor not in ('teleop_advisor', 'station'), key=key)

    def add(self, name: str, robot: Robot | None, argv: list[str], env: dict[str, str],
            log: bool = True, key: str = '') -> None:
        key = self.proc_name(robot, key or name)
        path = os.path.join(self.dir, 'logs', key.replace('/', '_') + '.log') if log else None
        self.procs[key] = Proc(key, name, argv, env, path,
                               robot=robot.namespace if robot is not None else '',
                               append=self.resume)  # a resumed session continues its logs

    # -- while it runs -----------------------------------------------------------------------

    def learners(self) -> list[Proc]:
        return [p for p in self.procs.values() if p.kind == 'learner']

    def recover(self, proc: Proc, rc: int) -> bool:
        """Restart a dead restartable node; False if it may not be restarted."""
        system = self.system
        if not system.restart or proc.kind not in RESTARTABLE \
                or proc.restarts >= system.max_restarts or rc == REFUSED:
            return False  # a refused configuration: the same again on a restart
        extra = ['--resume'] if proc.kind == 'learner' else []
        _warn(f'{proc.name} exited with code {rc}; restarting it '
              f'({proc.restarts + 1}/{system.max_restarts}'
              f'{", resuming from its checkpoint" if extra else ""})')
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
        Readiness(self, node, learners if learners is not None else self.learners(),
                  learners is not None, self.system.ready_timeout).wait()

    def wait_done(self, node: Any) -> int:
        """Until every learner finished (exit 0), restarting and re-starting dead nodes."""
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
            time.sleep(POLL)
        return 0

    def stop(self) -> dict[str, int | None]:
        codes: dict[str, int | None] = {}
        for kinds in STOP_ORDER:
            group = [p for p in self.procs.values() if p.kind in kinds]
            if group:
                codes.update(stop_all(group, grace=RECORDER_GRACE if 'recorder' in kinds
                                      else GRACE))
        return codes


# -- the results of a session -------------------------------------------------------------------

def summarize(results_path: str) -> dict[str, Any]:
    """The summary of one robot's session from its ``results.json`` (written by the
    learner: :meth:`ccrl_ros.core.learner_session.LearnerSession.results`)."""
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


def summary_line(summary: dict[str, Any], who: str) -> str:
    """What ``ccrl launch`` says of one robot's finished session."""
    rate = summary['steps_per_s'] or 0.0
    by = summary['helped_by']
    return (f'{who}seed {summary["seed"]}: {summary["episodes"]} episodes, '
            f'{summary["total_steps"]} steps ({rate:.0f} steps/s), {summary["guided"]} '
            f'guided, {summary["helped"]} helped steps'
            + (' (' + ', '.join(f'advisor {i}: {h}' for i, h in enumerate(by)) + ')'
               if len(by) > 1 else '')
            + f', rejected at {summary["rejected_at"] or "-"}, final episode '
            f'{summary["final_steps"]} steps'
            + (f', {summary["advice_faults"]} advice faults' if summary['advice_faults']
               else '')
            + (f', {summary["fallback_episodes"]} episodes without supervisor'
               if summary['fallback_episodes'] else ''))


# -- every session of a system ------------------------------------------------------------------

def run_system(system: SystemConfig, domain_id: int, say: Say = lambda text: None,
               resume_dir: str = '') -> tuple[int, list[dict[str, Any]]]:
    """Run every session of ``system``; (exit code, one summary per finished robot session).

    Each summary is :func:`summarize`'s with ``seed``, ``robot`` (its namespace), ``dir``
    (the robot's folder), ``bag`` (its bag folder, '' without recording) and ``shared_bag``
    (a fleet's shared bag). Sets this process's ROS environment for the launcher's own node.
    """
    if system.record and importlib.util.find_spec(NODE_MODULES['recorder']) is None:
        print('ccrl launch: warning: no recorder in this build, running without a bag',
              file=sys.stderr)
        system.record = False
    use_environment(system, domain_id)
    return SessionLoop(system, domain_id, say, resume_dir).run()


def use_environment(system: SystemConfig, domain_id: int) -> None:
    """The launcher's own node (readiness, ~/start) on the system's domain and discovery."""
    for note in discovery_notes(system, os.environ):
        print(f'ccrl launch: {note}', file=sys.stderr, flush=True)
    os.environ.update(ros_env(domain_id, discovery=system.discovery,
                              static_peers=system.static_peers))
    if not system.static_peers:
        os.environ.pop('ROS_STATIC_PEERS', None)
    os.environ.pop('ROS_LOCALHOST_ONLY', None)


class SessionLoop:
    """The sessions of a system, one after the other, with the launcher's own ROS node."""

    def __init__(self, system: SystemConfig, domain_id: int, say: Say,
                 resume_dir: str = '') -> None:
        self.system, self.domain_id, self.say = system, domain_id, say
        self.resume_dir = resume_dir
        self.launch: Launch | None = None
        self.summaries: list[dict[str, Any]] = []

    def run(self) -> tuple[int, list[dict[str, Any]]]:
        import rclpy
        from rclpy.signals import SignalHandlerOptions

        def on_term(_signum: int, _frame: Any) -> None:
            raise KeyboardInterrupt

        # Ctrl-C and SIGTERM stop the nodes in order, also when the launch inherited SIGINT
        # ignored or either blocked (a parent's state passes across exec; Python leaves an
        # inherited SIG_IGN in place): ccrl launch is a supervisor, the user's stop must reach it.
        old_int = signal.signal(signal.SIGINT, signal.default_int_handler)
        old_term = signal.signal(signal.SIGTERM, on_term)
        old_mask = signal.pthread_sigmask(signal.SIG_UNBLOCK, [signal.SIGINT, signal.SIGTERM])
        rclpy.init(args=['ccrl_launch'], signal_handler_options=SignalHandlerOptions.NO)
        node = rclpy.create_node('ccrl_launch', namespace=self.system.shared_namespace(),
                                 start_parameter_services=False)
        rc = 0
        try:
            for i in range(self.system.seeds):
                rc = self.session(i, node)
                if rc:
                    break
        except KeyboardInterrupt:
            print('ccrl launch: interrupted, stopping the nodes', file=sys.stderr, flush=True)
            if self.launch is not None:
                self.launch.stop()
            rc = INTERRUPTED
        finally:
            # The nodes' guard (nodes.common.guard_teardown): rclpy's teardown can hang (a
            # launch alive 6 min after its session, every node stopped, was seen once); the
            # sessions are saved and said by now.
            from ccrl_ros.nodes.common import guard_teardown
            disarm = guard_teardown('ccrl launch', rc, TEARDOWN_TIMEOUT)
            node.destroy_node()
            rclpy.try_shutdown()
            disarm()
            signal.signal(signal.SIGTERM, old_term)
            if old_int is not None:  # None: set outside Python
                signal.signal(signal.SIGINT, old_int)
            signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)
        return rc, self.summaries

    def folder(self, cfg: SessionConfig) -> str:
        """The session's folder: the one resumed, else a new one with its system.yaml."""
        system = self.system
        if self.resume_dir:
            return os.path.abspath(self.resume_dir)
        session_dir = os.path.abspath(os.path.join(system.out_dir,
                                                   session_name(cfg, system.robots)))
        base, n = session_dir, 1
        while os.path.exists(session_dir):  # the same seed again within a second
            n += 1
            session_dir = f'{base}-{n}'
        os.makedirs(session_dir)
        with open(os.path.join(session_dir, SESSION_SYSTEM), 'w', encoding='utf-8') as fh:
            yaml_input.dump(session_system(system, cfg, system.out_dir), fh, sort_keys=False)
        return session_dir

    def session(self, i: int, node: Any) -> int:
        """Run session ``i`` (seed + i * robots); its exit code."""
        system = self.system
        cfg = system.session.replace(seed=system.session.seed + i * system.robots)
        session_dir = self.folder(cfg)
        launch = self.launch = Launch(system, cfg, session_dir, self.domain_id, self.say,
                                      resume=bool(self.resume_dir))
        fleet = (f', {system.robots} robots (seeds {cfg.seed}..'
                 f'{cfg.seed + system.robots - 1})' if system.robots > 1 else '')
        self.say(f'session {i + 1}/{system.seeds}: seed {cfg.seed}{fleet}, {cfg.episodes} '
                 f'episodes, {cfg.method.method}, domain {self.domain_id} -> {session_dir}')
        rc = 0
        t0 = time.monotonic()
        try:
            launch.start(node)
            launch.wait_ready(node)
            self.say(f'all nodes ready after {time.monotonic() - t0:.1f} s; session running')
            launch.wait_done(node)
        except ProtocolError as err:
            print(f'ccrl launch: error: {err}', file=sys.stderr, flush=True)
            rc = REFUSED if isinstance(err, NodeFailed) and err.rc == REFUSED else 1
        finally:
            codes = launch.stop()
        bad = {n: c for n, c in codes.items() if c not in (0, None)
               and not n.endswith('learner')}
        if bad and rc == 0:
            print(f'ccrl launch: warning: nodes exited with {bad}', file=sys.stderr)
        if not rc:
            self.report(launch)
        return rc

    def report(self, launch: Launch) -> None:
        """Each robot's summary, kept and said."""
        record = self.system.record
        for robot in launch.robots:
            summary = summarize(os.path.join(robot.dir, 'results.json'))
            summary.update(seed=robot.cfg.seed, robot=robot.namespace, dir=robot.dir,
                           bag=os.path.join(robot.dir, launch.bag_name) if record else '',
                           shared_bag=os.path.join(launch.dir, launch.bag_name)
                           if record and launch.fleet else '')
            self.summaries.append(summary)
            self.say(summary_line(summary, f'{robot.namespace} ' if launch.fleet else ''))
