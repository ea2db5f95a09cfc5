"""launch/ccrl.launch.py, evaluated against recording stand-ins of ``launch`` / ``launch_ros``.

Neither package is on the registries this project reaches (no ``ros2 launch`` here), so this
checks what the file itself decides: the nodes it starts, their names and parameters, and the
advisor nodes for ``advisors:=N``. Whether real ``ros2 launch`` accepts it is checked only in a
real ROS 2 install.
"""
from __future__ import annotations

import importlib.util
import sys
import types
from pathlib import Path

import pytest

from conftest import REPO

LAUNCH_FILE = Path(REPO) / 'launch' / 'ccrl.launch.py'


class Recorded:
    """Any launch entity: remembers its arguments."""

    def __init__(self, *args, **kwargs) -> None:
        self.args, self.kwargs = args, kwargs


class LaunchConfiguration(Recorded):
    def perform(self, context: dict) -> str:
        return context[self.args[0]]


@pytest.fixture
def launch_module(monkeypatch):
    names = {
        'launch': ['LaunchDescription'],
        'launch.actions': ['DeclareLaunchArgument', 'EmitEvent', 'OpaqueFunction',
                           'RegisterEventHandler', 'TimerAction'],
        'launch.conditions': ['IfCondition', 'LaunchConfigurationEquals'],
        'launch.event_handlers': ['OnProcessExit'],
        'launch.events': ['Shutdown'],
        'launch.substitutions': ['PythonExpression'],
        'launch_ros': [], 'launch_ros.actions': ['Node'],
        'ament_index_python': [], 'ament_index_python.packages': [],
    }
    for mod, classes in names.items():
        m = types.ModuleType(mod)
        for cls in classes:
            setattr(m, cls, type(cls, (Recorded,), {}))
        monkeypatch.setitem(sys.modules, mod, m)
    sys.modules['launch.substitutions'].LaunchConfiguration = LaunchConfiguration
    sys.modules['ament_index_python.packages'].get_package_share_directory = \
        lambda package: str(Path(REPO))
    spec = importlib.util.spec_from_file_location('ccrl_launch_file', LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def entities(description: Recorded) -> list[Recorded]:
    return list(description.args[0])


def advisor_nodes(description: Recorded, **context: str) -> list[Recorded]:
    opaque = [e for e in entities(description) if type(e).__name__ == 'OpaqueFunction']
    assert len(opaque) == 1
    return opaque[0].kwargs['function'](dict({'advisor': 'simulated', 'advisors': '1'},
                                             **context))


def test_the_launch_file_starts_every_node_of_the_system(launch_module):
    d = launch_module.generate_launch_description()
    nodes = [e for e in entities(d) if type(e).__name__ == 'Node']
    timers = [e for e in entities(d) if type(e).__name__ == 'TimerAction']
    nodes += [a for t in timers for a in t.kwargs['actions']]
    assert sorted(n.kwargs['executable'] for n in nodes) == [
        'learner', 'recorder', 'simulator', 'supervisor', 'teleop_advisor']
    args = {e.args[0] for e in entities(d) if type(e).__name__ == 'DeclareLaunchArgument'}
    assert {'params_file', 'ns', 'seed', 'advisor', 'advisors', 'record', 'bag_path'} <= args
    # Each executable is one ros2 run knows (a wrapper installed in lib/ccrl_ros).
    for name in [n.kwargs['executable'] for n in nodes] + ['advisor']:
        assert (Path(REPO) / 'scripts' / name).is_file(), name


def test_advisors_n_starts_one_indexed_advisor_node_each(launch_module):
    d = launch_module.generate_launch_description()
    (one,) = advisor_nodes(d)
    assert one.kwargs['name'] == 'advisor' and one.kwargs['executable'] == 'advisor'
    three = advisor_nodes(d, advisors='3')
    assert [n.kwargs['name'] for n in three] == ['advisor_0', 'advisor_1', 'advisor_2']
    assert [n.kwargs['parameters'][-1] for n in three] == [{'index': i} for i in range(3)]
    assert all(n.kwargs['executable'] == 'advisor' for n in three)
    assert advisor_nodes(d, advisor='teleop', advisors='3') == []
