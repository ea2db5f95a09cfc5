"""``ccrl demo``: the embedded default, a short real end-to-end run (the work is demo.py's)."""
from __future__ import annotations

import argparse

NAME = 'demo'
HELP = 'the embedded default: a short end-to-end run with results'


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument('--sessions', type=int, default=100)
    p.add_argument('--seed', type=int, default=0)
    p.add_argument('--no-ros', action='store_true', help='skip the ROS 2 part')
    p.add_argument('--out', default='out/demo', help='where the ROS part leaves its bag')


def run_cli(args: argparse.Namespace) -> int:
    import importlib.util

    from ccrl_ros.config import SessionConfig, check_value, count_meta
    from ccrl_ros.demo import engine_part, ros_part
    check_value('sessions', args.sessions, count_meta('Sessions per row.', 1, 10000),
                'command line')
    check_value('seed', args.seed, SessionConfig.field_meta('seed'), 'command line')
    engine_part(args.sessions, args.seed)
    if args.no_ros:
        return 0
    if importlib.util.find_spec('rclpy') is None:
        print('\n(rclpy is not installed: the ROS 2 part is skipped)')
        return 0
    try:
        import ccrl_ros.launcher.sessions  # noqa: F401
    except ModuleNotFoundError:
        print('\n(this build has no ROS 2 launcher yet: the ROS 2 part is skipped)')
        return 0
    return ros_part(args.out)
