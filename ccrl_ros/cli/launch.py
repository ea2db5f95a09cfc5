"""``ccrl launch [SYSTEM.yaml]``: the verb (docs/launcher.md; README's recipe); the work is
the launcher package's.

The flags override the system file's keys (their help is the keys' documentation, from
``system.SystemConfig``); ``--resume`` continues a session folder with its own system file.
Exit codes: 0 done, 1 a node failed, 2 bad configuration, 130 interrupted. rclpy is imported
only once a session runs (``ccrl`` imports every sub-command to build its parser).
"""
from __future__ import annotations

import argparse
import os
import sys

from ccrl_ros.errors import ConfigError

NAME = 'launch'
HELP = 'start the ROS 2 node system as separate processes'

OVERRIDES = ('seed', 'episodes', 'world', 'method', 'seeds', 'advisor', 'record', 'out_dir',
             'robots', 'restart', 'discovery', 'static_peers')
"""The options that override a system file (None: not given)."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    from ccrl_ros.dds import DISCOVERY
    from ccrl_ros.launcher.system import ADVISORS, SystemConfig
    doc = SystemConfig.doc
    p.add_argument('system', nargs='?', default=None,
                   help='system YAML file (default: the packaged config/system.yaml)')
    p.add_argument('--out-dir', default=None, help=doc('out_dir'))
    p.add_argument('--seed', type=int, default=None, help='first session seed')
    p.add_argument('--seeds', type=int, default=None, help=doc('seeds'))
    p.add_argument('--episodes', type=int, default=None)
    p.add_argument('--world', default=None)
    p.add_argument('--method', default=None)
    p.add_argument('--advisor', choices=sorted(ADVISORS), default=None, help=doc('advisor'))
    p.add_argument('--robots', type=int, default=None, help=doc('robots'))
    p.add_argument('--no-restart', dest='restart', action='store_false', default=None,
                   help='end the session when any node dies (restart: false)')
    p.add_argument('--no-record', dest='record', action='store_false', default=None,
                   help='do not start the recorder, no bag (record: false)')
    p.add_argument('--domain-id', type=int, default=None,
                   help="ROS_DOMAIN_ID of the system (default: the environment's, else one "
                   'derived from the pid)')
    p.add_argument('--discovery', choices=sorted(DISCOVERY), default=None,
                   help=doc('discovery'))
    p.add_argument('--static-peers', default=None, metavar='HOST[;HOST...]',
                   help=doc('static_peers'))
    p.add_argument('--quiet', action='store_true', help='print only the final summary')
    p.add_argument('--check', action='store_true',
                   help='check the system file (with the options) and exit: 0 if it would '
                   'run, 2 with the one-line error; starts nothing, needs no ROS')
    p.add_argument('--resume', metavar='SESSION_DIR', default=None,
                   help='continue the session in this folder, e.g. after the launcher was '
                   'killed: the same system (its system.yaml), the learners from their '
                   'checkpoints, the recording in a continuation bag (bag_2, ...)')


def resume_system(args: argparse.Namespace, overrides: dict) -> str:
    """The session folder ``--resume`` names ('' without it); its system file becomes
    ``args.system``."""
    from ccrl_ros.launcher.system import SESSION_SYSTEM
    if not args.resume:
        return ''
    resume_dir = args.resume.rstrip('/')
    path = os.path.join(resume_dir, SESSION_SYSTEM)
    if not os.path.isfile(path):
        raise ConfigError('resume', f'{resume_dir} is not a session folder of ccrl launch '
                          f'(no {SESSION_SYSTEM})')
    if args.system or any(v is not None for v in overrides.values()):
        raise ConfigError('resume', 'takes no system file or session options: the '
                          f'session is the one in {path}')
    args.system = path
    return resume_dir


def run_cli(args: argparse.Namespace) -> int:
    from ccrl_ros.core.world import load_world
    from ccrl_ros.launcher.processes import DOMAIN_IDS, default_domain_id
    from ccrl_ros.launcher.sessions import run_system
    from ccrl_ros.launcher.system import check_checkpoints, load_system
    from ccrl_ros.ros_available import missing_ros_message, ros_missing
    # One path for --check and a run: what --check calls ok is what a run would accept (a
    # damaged checkpoint included), and a bad system file is named as such without ROS.
    overrides = {key: getattr(args, key) for key in OVERRIDES}
    resume_dir = resume_system(args, overrides)
    system = load_system(args.system, overrides)
    load_world(system.session.world)   # what the nodes would refuse at their start
    if resume_dir:
        check_checkpoints(system, resume_dir)
    if getattr(args, 'check', False):
        print(f'ccrl launch: {system.source}: ok ({system.seeds} session(s) of '
              f'{system.session.method.method}, advisor {system.advisor})')
        return 0
    if ros_missing():
        print(missing_ros_message('ccrl launch', ros_missing()), file=sys.stderr)
        return 2
    domain_id = args.domain_id if args.domain_id is not None else default_domain_id()
    lo, hi = DOMAIN_IDS
    if not lo <= domain_id <= hi:
        raise ConfigError('domain-id', f'got {domain_id}, allowed an integer in [{lo}, {hi}]')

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
