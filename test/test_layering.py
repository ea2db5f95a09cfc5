"""Imports point down: every module's imports (function-level ones too) against the layers of
docs/architecture.md, and no pure module imports rclpy or a ROS message package."""
from __future__ import annotations

import ast
import os

import ccrl_ros

PACKAGE = os.path.dirname(os.path.abspath(ccrl_ros.__file__))

BASE = ('ccrl_ros', 'ccrl_ros.errors', 'ccrl_ros.yaml_input', 'ccrl_ros.fields',
        'ccrl_ros.resources', 'ccrl_ros.paper', 'ccrl_ros.dds', 'ccrl_ros.procwatch',
        'ccrl_ros.ros_params', 'ccrl_ros.ros_entry', 'ccrl_ros.config', 'ccrl_ros.core.methods')
"""Layer 0: modules that every layer may import (they import only each other)."""
LAYERS: tuple[tuple[str, ...], ...] = (
    ('core',),
    ('protocol', 'bag'),
    ('engine', 'nodes', 'gym_env', 'launch_plan'),
    ('analysis',),
    ('studies', 'fit', 'launcher'),
    ('demo', 'cli'),
)
"""Layers 1.. by group (the first name under ccrl_ros): a module may import its own group and
the layers below its own; groups of one layer do not import each other."""
ROS_GROUPS = ('nodes', 'launcher')
"""The only groups that may import rclpy and the ROS message packages."""


def layer_of(module: str) -> tuple[int, str]:
    """(layer, group) of a ccrl_ros module."""
    if module in BASE:
        return 0, 'base'
    group = module.split('.')[1]
    for rank, groups in enumerate(LAYERS, start=1):
        if group in groups:
            return rank, group
    raise AssertionError(f'{module}: in no layer of test_layering.LAYERS (add it)')


def is_ros(name: str) -> bool:
    top = name.split('.')[0]
    return (top in ('rclpy', 'rosidl_runtime_py', 'launch', 'launch_ros', 'rcl_interfaces',
                    'ament_index_python', 'rosbag2_py')
            or top.endswith('_msgs') or top.endswith('_srvs'))


def imports(module: str, source: str, is_package: bool) -> list[str]:
    """Every module ``source`` imports, anywhere in it (absolute names)."""
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            out += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = module.split('.')
                base = parts[:len(parts) - node.level + (1 if is_package else 0)]
                name = '.'.join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ''
            # ``from ccrl_ros.core import methods`` imports the module ccrl_ros.core.methods.
            out += [f'{name}.{a.name}' if name.startswith('ccrl_ros') else name
                    for a in node.names]
    return out


def _resolve(name: str, known: set[str]) -> str | None:
    """The ccrl_ros module ``name`` names (a module, or a name inside one)."""
    while name and name not in known:
        name = name.rpartition('.')[0]
    return name or None


def violations(sources: dict[str, tuple[str, bool]]) -> list[str]:
    """module -> (source, is_package): every import that points up or sideways, and every
    ROS import outside ROS_GROUPS."""
    known = set(sources)
    bad = []
    for module, (source, is_package) in sorted(sources.items()):
        rank, group = layer_of(module)
        for name in imports(module, source, is_package):
            if is_ros(name):
                if group not in ROS_GROUPS:
                    bad.append(f'{module} imports {name}: a pure module imports ROS')
                continue
            if not name.startswith('ccrl_ros'):
                continue
            target = _resolve(name, known)
            if target is None:
                continue
            their_rank, their_group = layer_of(target)
            if their_group != group and their_rank >= rank:
                bad.append(f'{module} (layer {rank}, {group}) imports {target} '
                           f'(layer {their_rank}, {their_group})')
    return bad


def package_sources() -> dict[str, tuple[str, bool]]:
    out = {}
    for folder, _, files in os.walk(PACKAGE):
        for name in files:
            if not name.endswith('.py'):
                continue
            path = os.path.join(folder, name)
            rel = os.path.relpath(path, os.path.dirname(PACKAGE))[:-3].replace(os.sep, '.')
            is_package = name == '__init__.py'
            module = rel[:-len('.__init__')] if is_package else rel
            with open(path, encoding='utf-8') as fh:
                out[module] = (fh.read(), is_package)
    return out


def test_imports_point_down_and_pure_modules_import_no_ros() -> None:
    assert violations(package_sources()) == []


def test_the_check_sees_upward_sideways_function_level_and_ros_imports() -> None:
    sources = package_sources()
    sources['ccrl_ros.engine.bad'] = (
        'def f():\n    from ccrl_ros.analysis.sweeps import tables\n', False)
    sources['ccrl_ros.nodes.bad'] = ('from ..engine import batch\n', False)
    sources['ccrl_ros.core.bad'] = ('import rclpy\nfrom std_msgs.msg import String\n', False)
    sources['ccrl_ros.analysis.sweeps.ok'] = ('from ccrl_ros.engine import batch\n'
                                              'from . import measures\n', False)
    assert violations(sources) == [
        'ccrl_ros.core.bad imports rclpy: a pure module imports ROS',
        'ccrl_ros.core.bad imports std_msgs.msg: a pure module imports ROS',
        'ccrl_ros.engine.bad (layer 3, engine) imports ccrl_ros.analysis.sweeps.tables '
        '(layer 4, analysis)',
        'ccrl_ros.nodes.bad (layer 3, nodes) imports ccrl_ros.engine.batch (layer 3, engine)',
    ]
