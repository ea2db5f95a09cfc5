"""Entry points of the node executables (``ros2 run ccrl_ros <node>``, ``<prefix>/bin/<node>``).

Without ROS 2 in this Python (``pip install`` without the ``ros`` extra, no sourced ROS 2
install) importing a node fails on ``rclpy`` or a message package; instead of that traceback
the executable says so in one line and exits 2, as ``ccrl launch`` does (no rclpy here).
"""
from __future__ import annotations

import importlib
import importlib.util
import os
import sys

ROS_MODULES = frozenset({
    'rclpy', 'rcl_interfaces', 'builtin_interfaces', 'std_msgs', 'std_srvs', 'geometry_msgs',
    'visualization_msgs', 'diagnostic_msgs', 'rosidl_runtime_py', 'rpyutils'})
"""Top-level modules that come with ROS 2 (the ``ros`` extra's wheels or a ROS install)."""


def missing_ros_message(prog: str, module: str = 'rclpy') -> str:
    """The one line naming what is missing and how to get it."""
    return (f'{prog}: error: {module}: not importable by {sys.executable}: ROS 2 Jazzy is the '
            "'ros' extra (pip install 'ccrl_ros[ros]', or pip install -e '.[ros]' in a "
            'checkout) or a sourced ROS 2 Jazzy install')


def ros_missing() -> str:
    """'' if rclpy can be found, else the name of the missing module."""
    return '' if importlib.util.find_spec('rclpy') is not None else 'rclpy'


def run_node(name: str) -> None:
    """Import ``ccrl_ros.nodes.<name>`` and run its ``main``; one line if ROS is missing."""
    try:
        module = importlib.import_module(f'ccrl_ros.nodes.{name}')
    except ModuleNotFoundError as err:
        top = (err.name or '').split('.')[0]
        if top not in ROS_MODULES:
            raise
        print(missing_ros_message(os.path.basename(sys.argv[0]) or name, top),
              file=sys.stderr)
        sys.exit(2)
    # The recorder's main returns its exit code; the others call sys.exit themselves.
    sys.exit(module.main())


def simulator() -> None:
    run_node('simulator')


def learner() -> None:
    run_node('learner')


def advisor() -> None:
    run_node('advisor')


def teleop_advisor() -> None:
    run_node('teleop_advisor')


def station() -> None:
    run_node('station')


def supervisor() -> None:
    run_node('supervisor')


def recorder() -> None:
    run_node('recorder')
