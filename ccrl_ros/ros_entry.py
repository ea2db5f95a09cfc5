"""Entry points of the node executables (``ros2 run ccrl_ros <node>``, ``<prefix>/bin/<node>``).

Without ROS 2 in this Python (``pip install`` without the ``ros`` extra, no sourced ROS 2
install) importing a node fails on ``rclpy`` or a message package; instead of that traceback
the executable says so in one line and exits 2, as ``ccrl launch`` does (no rclpy here). An
entry point (layer 6, beside ``cli``): it imports the nodes by name (test_layering sees it).
"""
from __future__ import annotations

import importlib
import os
import sys

from ccrl_ros.ros_available import ROS_MODULES, missing_ros_message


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
