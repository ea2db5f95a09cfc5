"""Whether ROS 2 is importable in this Python, and the one line that says it is not (the node
executables of :mod:`ccrl_ros.ros_entry` and ``ccrl launch`` share it; no rclpy here)."""
from __future__ import annotations

import importlib.util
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
