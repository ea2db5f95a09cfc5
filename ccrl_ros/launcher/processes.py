"""The node processes of ``ccrl launch``: their command lines, environment, logs and stop.

Every node runs as ``python -m ccrl_ros.nodes.<name>`` in a process session of its own (so
Ctrl-C reaches only the launcher, which stops them in order), with the system's domain and
discovery, the Fast DDS profile of ``ccrl_ros/dds.py`` and the launcher's pid to watch
(``procwatch.py``). docs/launcher.md says in which order they stop and when they restart.
"""
from __future__ import annotations

import fcntl
import os
import signal
import subprocess
import sys
import time
from typing import IO

from ccrl_ros.dds import DEFAULT_LEASE, DISCOVERY, profile_for
from ccrl_ros.errors import ConfigError
from ccrl_ros.launcher.system import NODE_MODULES
from ccrl_ros.procwatch import PARENT_VARIABLE

DOMAIN_IDS = (0, 232)
"""The ROS_DOMAIN_IDs a system may use."""
DOMAINS_FROM_PID = (1, 100)
"""Without a domain given, one of 1..100 derived from the launcher's pid."""


def default_domain_id() -> int:
    """The environment's ROS_DOMAIN_ID, else one derived from this process's pid."""
    lo, hi = DOMAIN_IDS
    env = os.environ.get('ROS_DOMAIN_ID', '').strip()
    if env:
        try:
            value = int(env)
        except ValueError:
            raise ConfigError('ROS_DOMAIN_ID', f'got {env!r}, allowed an integer in [{lo}, {hi}]'
                              ) from None
        if not lo <= value <= hi:
            raise ConfigError('ROS_DOMAIN_ID', f'got {value}, allowed an integer in [{lo}, {hi}]')
        return value
    first, n = DOMAINS_FROM_PID
    return first + os.getpid() % n


def claim_free_domain(domains: range, lock_dir: str) -> tuple[int, int]:
    """A domain of ``domains`` no other run holds: an flock'ed ``<domain>.lock`` in
    ``lock_dir``, held until the returned fd is closed (test/conftest.py and the benchmarks
    share one lock folder, so parallel runs on one machine never cross-talk)."""
    os.makedirs(lock_dir, exist_ok=True)
    start = (os.getpid() * 7 + int(time.time() * 1000)) % len(domains)
    for i in range(len(domains)):
        domain = domains[(start + i) % len(domains)]
        fd = os.open(os.path.join(lock_dir, f'{domain}.lock'), os.O_CREAT | os.O_RDWR, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        return domain, fd
    raise RuntimeError(f'no free ROS domain id in {domains.start}-{domains.stop - 1}')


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
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    env['PYTHONPATH'] = os.pathsep.join([root] + [p for p in env.get('PYTHONPATH', '').split(
        os.pathsep) if p and p != root])
    return env


def node_argv(name: str, params_file: str, namespace: str, extra: list[str] | None = None,
              node_name: str = '') -> list[str]:
    """The command line of node ``name``; its own arguments (``--resume``) go at
    :data:`OWN_ARGS`, before ``--ros-args``."""
    return [sys.executable, '-m', NODE_MODULES[name], '--ros-args', '--params-file',
            params_file, '-r', f'__ns:={namespace}', '-r', f'__node:={node_name or name}'
            ] + (extra or [])


OWN_ARGS = 3
"""Where a node's own arguments go in its :func:`node_argv` (after ``python -m module``)."""


class Proc:
    """One node process with its log file; ``restart`` starts it again with the same log."""

    def __init__(self, name: str, kind: str, argv: list[str], env: dict[str, str],
                 log_path: str | None, robot: str = '', append: bool = False) -> None:
        self.name, self.kind, self.robot = name, kind, robot
        self.argv, self.env = argv, env
        self.log_path = log_path
        self.log: IO[str] | None = None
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
        argv = self.argv[:OWN_ARGS] + (extra or []) + self.argv[OWN_ARGS:]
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
