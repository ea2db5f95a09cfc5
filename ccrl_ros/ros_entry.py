"""Entry points of the node executables (``ros2 run ccrl_ros <node>``, ``<prefix>/bin/<node>``).

Without ROS 2 in this Python (``pip install`` without the ``ros`` extra, no sourced ROS 2
install) importing a node fails on ``rclpy`` or a message package; instead of that traceback
the executable says so in one line and exits 2, as ``ccrl launch`` does (no rclpy here). An
entry point (layer 6, beside ``cli``): each imports its node by an import statement, inside
the function (the others' rclpy is never loaded), so test_layering sees every arrow. A node's
own arguments (``--help``, ``--ros-args``) are the node's: ``nodes/common.py`` reads them.
"""
from __future__ import annotations

import contextlib
import os
import sys
from typing import Iterator

from ccrl_ros.ros_available import ROS_MODULES, missing_ros_message


@contextlib.contextmanager
def _ros_needed(name: str) -> Iterator[None]:
    """Around a node's import: a missing ROS module is one line and exit 2, not a traceback;
    any other missing module is raised."""
    try:
        yield
    except ModuleNotFoundError as err:
        top = (err.name or '').split('.')[0]
        if top not in ROS_MODULES:
            raise
        print(missing_ros_message(os.path.basename(sys.argv[0]) or name, top),
              file=sys.stderr)
        sys.exit(2)


# The recorder's main returns its exit code; the others call sys.exit themselves.

def simulator() -> None:
    with _ros_needed('simulator'):
        from ccrl_ros.nodes import simulator as node
    node.main()


def learner() -> None:
    with _ros_needed('learner'):
        from ccrl_ros.nodes import learner as node
    node.main()


def advisor() -> None:
    with _ros_needed('advisor'):
        from ccrl_ros.nodes import advisor as node
    node.main()


def teleop_advisor() -> None:
    with _ros_needed('teleop_advisor'):
        from ccrl_ros.nodes import teleop_advisor as node
    node.main()


def station() -> None:
    with _ros_needed('station'):
        from ccrl_ros.nodes import station as node
    node.main()


def supervisor() -> None:
    with _ros_needed('supervisor'):
        from ccrl_ros.nodes import supervisor as node
    node.main()


def recorder() -> None:
    with _ros_needed('recorder'):
        from ccrl_ros.nodes import recorder as node
    sys.exit(node.main())
