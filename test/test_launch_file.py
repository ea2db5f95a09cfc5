"""launch/ccrl.launch.py, evaluated against recording stand-ins of ``launch`` / ``launch_ros``.

Neither package is on the registries this project reaches, so this checks, everywhere, what
the file itself decides: the arguments, the nodes it starts with their names and parameters,
the refusals before any node starts, and what each node's exit does (the handlers are called
as ``launch`` calls them). The same file under the real ``ros2 launch`` is
test/test_ros2_launch.py (skipped without the ``ros2`` CLI). The plan itself
(ccrl_ros/launch_plan.py) is tested directly at the end.
"""
from __future__ import annotations

import importlib.util
import sys
import types
from pathlib import Path

import pytest
import yaml

from conftest import REPO

from ccrl_ros.errors import ConfigError
from ccrl_ros.launch_plan import ARGUMENTS, ExitWatch, SESSION_KEYS, plan_launch
from ccrl_ros.ros_params import node_key_matches as _matches, node_parameters

LAUNCH_FILE = Path(REPO) / 'launch' / 'ccrl.launch.py'
SHIPPED = str(Path(REPO) / 'config' / 'ccrl_nodes.yaml')


class Recorded:
    """Any launch entity: remembers its arguments."""

    def __init__(self, *args, **kwargs) -> None:
        self.args, self.kwargs = args, kwargs


class LaunchConfiguration(Recorded):
    def perform(self, context: dict) -> str:
        return context[self.args[0]]


@pytest.fixture
def launch_module(monkeypatch):
    # Only what the file may import: no launch.conditions (LaunchConfigurationEquals is
    # deprecated in jazzy and printed a warning on every launch).
    names = {
        'launch': ['LaunchDescription'],
        'launch.actions': ['DeclareLaunchArgument', 'EmitEvent', 'LogInfo', 'OpaqueFunction',
                           'RegisterEventHandler', 'TimerAction'],
        'launch.event_handlers': ['OnProcessExit', 'OnShutdown'],
        'launch.events': ['Shutdown'],
        'launch.substitutions': [],
        'launch_ros': [], 'launch_ros.actions': ['Node'],
        'ament_index_python': [], 'ament_index_python.packages': [],
    }
    for mod, classes in names.items():
        m = types.ModuleType(mod)
        for cls in classes:
            setattr(m, cls, type(cls, (Recorded,), {}))
        monkeypatch.setitem(sys.modules, mod, m)
    monkeypatch.delitem(sys.modules, 'launch.conditions', raising=False)
    sys.modules['launch.substitutions'].LaunchConfiguration = LaunchConfiguration
    sys.modules['ament_index_python.packages'].get_package_share_directory = \
        lambda package: str(Path(REPO))
    spec = importlib.util.spec_from_file_location('ccrl_launch_file', LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def kind(entity) -> str:
    return type(entity).__name__


def session(module, tmp_path, monkeypatch, **args: str) -> list[Recorded]:
    """The actions of the launch's OpaqueFunction for ``args`` (the rest: defaults)."""
    monkeypatch.chdir(tmp_path)
    (opaque,) = [e for e in module.generate_launch_description().args[0]
                 if kind(e) == 'OpaqueFunction']
    context = {name: default for name, default, _ in ARGUMENTS}
    context['params_file'] = SHIPPED
    context.update(args)
    return opaque.kwargs['function'](context, *opaque.kwargs['args'])


def nodes_of(actions: list[Recorded]) -> list[Recorded]:
    out = [a for a in actions if kind(a) == 'Node']
    return out + [n for t in actions if kind(t) == 'TimerAction' for n in t.kwargs['actions']]


def exit_handler(actions: list[Recorded], name: str):
    for a in actions:
        if kind(a) == 'RegisterEventHandler' and kind(a.args[0]) == 'OnProcessExit':
            handler = a.args[0].kwargs
            if handler['target_action'].kwargs['name'] == name:
                return handler['on_exit']
    raise AssertionError(f'no exit handler for {name}')


def shutdown_handler(actions: list[Recorded]):
    (h,) = [a.args[0].kwargs['on_shutdown'] for a in actions
            if kind(a) == 'RegisterEventHandler' and kind(a.args[0]) == 'OnShutdown']
    return h


def test_the_arguments_and_no_deprecated_condition(launch_module):
    d = launch_module.generate_launch_description()
    declared = {e.args[0]: e.kwargs for e in d.args[0] if kind(e) == 'DeclareLaunchArgument'}
    assert list(declared) == [name for name, _, _ in ARGUMENTS]
    assert declared['params_file']['default_value'] == SHIPPED
    assert all(v['description'] for v in declared.values())
    assert 'LaunchConfigurationEquals' not in LAUNCH_FILE.read_text()


def test_the_launch_file_starts_every_node_of_the_system(launch_module, tmp_path, monkeypatch):
    actions = session(launch_module, tmp_path, monkeypatch)
    nodes = nodes_of(actions)
    assert [n.kwargs['name'] for n in nodes] == ['simulator', 'supervisor', 'advisor',
                                                 'recorder', 'learner']
    for n in nodes:
        assert n.kwargs['namespace'] == 'ccrl' and n.kwargs['parameters'][0] == SHIPPED
        # Each executable is one ros2 run knows (a wrapper installed in lib/ccrl_ros).
        assert (Path(REPO) / 'scripts' / n.kwargs['executable']).is_file()
        exit_handler(actions, n.kwargs['name'])  # every node is required
    params = {n.kwargs['name']: n.kwargs['parameters'][1:] for n in nodes}
    (rec,) = params['recorder']
    assert rec['bag_path'].startswith(str(tmp_path / 'ccrl_bag_')), rec
    # Recording: the first step waits for the recorder (a complete bag); the learner waits
    # for one only when one is started (record, which the shipped file sets for ros2 run).
    assert params['learner'] == [{'record': True, 'readers': 2,
                                  'launched_by': 'ccrl.launch.py'}]
    assert params['simulator'] == [{'observation_readers': 2}]
    assert params['advisor'] == params['supervisor'] == []  # the file's seed, n_advisors
    logged = [a.kwargs['msg'] for a in actions if kind(a) == 'LogInfo']
    assert logged == [f'ccrl.launch.py: recording into {rec["bag_path"]}']

    teleop = nodes_of(session(launch_module, tmp_path, monkeypatch, advisor='teleop',
                              record='false', seed='7', learner_delay='2.5'))
    assert [n.kwargs['name'] for n in teleop] == ['simulator', 'supervisor', 'teleop_advisor',
                                                  'learner']
    assert all(n.kwargs['parameters'][1:] == [dict(
        {'seed': 7}, **({'record': False, 'launched_by': 'ccrl.launch.py'}
                        if n.kwargs['name'] == 'learner' else {}))]
        for n in teleop)
    delayed = session(launch_module, tmp_path, monkeypatch, learner_delay='2.5')
    (timer,) = [a for a in delayed if kind(a) == 'TimerAction']
    assert timer.kwargs['period'] == 2.5
    assert [n.kwargs['name'] for n in timer.kwargs['actions']] == ['learner']


def test_advisors_n_works_with_the_shipped_file(launch_module, tmp_path, monkeypatch):
    actions = session(launch_module, tmp_path, monkeypatch, advisors='3')
    nodes = {n.kwargs['name']: n for n in nodes_of(actions)}
    advisors = [k for k in nodes if k.startswith('advisor')]
    assert advisors == ['advisor_0', 'advisor_1', 'advisor_2']
    for i in range(3):
        assert nodes[f'advisor_{i}'].kwargs['executable'] == 'advisor'
        assert nodes[f'advisor_{i}'].kwargs['parameters'][1] == {'n_advisors': 3, 'index': i}
    for name in ('simulator', 'supervisor', 'learner'):
        assert nodes[name].kwargs['parameters'][1]['n_advisors'] == 3
    logged = ' '.join(a.kwargs['msg'] for a in actions if kind(a) == 'LogInfo')
    assert 'advisor_1, advisor_2 not in' in logged and 'the default advisor' in logged
    assert 'advisor_2 on advisor_2/request_advice' in logged
    # advisors:=1 with a file of two: one advisor, n_advisors 1 for every node.
    two = tmp_path / 'two.yaml'
    doc = yaml.safe_load(open(SHIPPED))
    doc['/**']['ros__parameters']['n_advisors'] = 2
    two.write_text(yaml.safe_dump(doc))
    nodes = {n.kwargs['name']: n for n in nodes_of(session(
        launch_module, tmp_path, monkeypatch, params_file=str(two)))}
    assert 'advisor_1' in nodes and 'n_advisors' not in nodes['advisor_1'].kwargs['parameters'][1]
    nodes = {n.kwargs['name']: n for n in nodes_of(session(
        launch_module, tmp_path, monkeypatch, params_file=str(two), advisors='1'))}
    assert nodes['advisor'].kwargs['parameters'][1:] == [{'n_advisors': 1}]


def test_advisor_station_starts_one_station_per_advisor(launch_module, tmp_path, monkeypatch):
    nodes = {n.kwargs['name']: n for n in nodes_of(session(
        launch_module, tmp_path, monkeypatch, advisor='station'))}
    assert nodes['station'].kwargs['executable'] == 'station'
    assert not any(k.startswith('advisor') for k in nodes)
    actions = session(launch_module, tmp_path, monkeypatch, advisor='station', advisors='2')
    nodes = {n.kwargs['name']: n for n in nodes_of(actions)}
    for i in range(2):
        assert nodes[f'station_{i}'].kwargs['executable'] == 'station'
        assert nodes[f'station_{i}'].kwargs['parameters'][1] == {'n_advisors': 2, 'index': i}
    logged = ' '.join(a.kwargs['msg'] for a in actions if kind(a) == 'LogInfo')
    assert 'station_1 on advisor_1/request_advice' in logged


@pytest.mark.parametrize('args, words', [
    ({'advisors': '5'}, "advisors: got '5', allowed an integer in [1, 4]"),
    ({'advisors': 'two'}, "advisors: got 'two'"),
    ({'advisor': 'person'}, "advisor: got 'person', allowed one of simulated, teleop, station"),
    ({'advisor': 'teleop', 'advisors': '2'}, 'only simulated advisors can be started as'),
    ({'seed': 'abc'}, "seed: got 'abc'"),
    ({'record': 'maybe'}, "record: got 'maybe', allowed true or false"),
    ({'discovery': 'internet'}, "discovery: got 'internet', allowed one of localhost, subnet"),
    ({'end_grace': '-1'}, "end_grace: got '-1', allowed a number in [0, 3600]"),
    ({'learner_delay': 'soon'}, "learner_delay: got 'soon', allowed a number in [0, 3600]"),
    ({'params_file': '/nonexistent/p.yaml'},
     'params_file: no parameter file at /nonexistent/p.yaml'),
])
def test_bad_arguments_are_refused_before_any_node_in_one_line(
        launch_module, tmp_path, monkeypatch, args, words):
    with pytest.raises(RuntimeError) as err:
        session(launch_module, tmp_path, monkeypatch, **args)
    text = str(err.value)
    assert text.startswith('ccrl.launch.py: ') and words in text and '\n' not in text


def test_the_session_is_refused_as_a_node_would(launch_module, tmp_path, monkeypatch):
    bad = tmp_path / 'bad.yaml'
    doc = yaml.safe_load(open(SHIPPED))
    doc['/**']['ros__parameters']['learner']['alpha'] = 5.0
    bad.write_text(yaml.safe_dump(doc))
    with pytest.raises(RuntimeError, match=r'learner\.alpha: got 5\.0, allowed'):
        session(launch_module, tmp_path, monkeypatch, params_file=str(bad))
    doc['/**']['ros__parameters']['learner']['alpha'] = 1.0
    doc['/**']['ros__parameters']['method']['method'] = 'early'
    bad.write_text(yaml.safe_dump(doc))
    with pytest.raises(RuntimeError, match='method early takes one advisor'):
        session(launch_module, tmp_path, monkeypatch, params_file=str(bad), advisors='2')
    bad.write_text('[1, 2')
    with pytest.raises(RuntimeError, match='params_file: .*bad.yaml: malformed YAML at line'):
        session(launch_module, tmp_path, monkeypatch, params_file=str(bad))
    # Read with rcl's rules, as the nodes read it: rcl takes 010 for 8, YAML 1.2 for 10.
    doc['/**']['ros__parameters']['method']['method'] = 'ccrl'
    bad.write_text(yaml.safe_dump(doc).replace('episodes: ', 'episodes: 0', 1))
    with pytest.raises(RuntimeError, match='params_file: .*bad.yaml: line .* to rcl'):
        session(launch_module, tmp_path, monkeypatch, params_file=str(bad))


def test_an_existing_bag_folder_is_refused_at_start(launch_module, tmp_path, monkeypatch):
    (tmp_path / 'old').mkdir()
    (tmp_path / 'old' / 'metadata.yaml').write_text('x')
    with pytest.raises(RuntimeError) as err:
        session(launch_module, tmp_path, monkeypatch, bag_path='old')
    assert str(err.value) == (
        f'ccrl.launch.py: bag_path: {str(tmp_path / "old")!r} exists and is not empty (a '
        'recording is never overwritten): give another bag_path:=, or none for a new '
        'time-stamped folder')
    (tmp_path / 'empty').mkdir()  # an empty folder is fine, as for the recorder
    nodes = nodes_of(session(launch_module, tmp_path, monkeypatch, bag_path='empty'))
    assert nodes[3].kwargs['parameters'][1] == {'bag_path': str(tmp_path / 'empty')}


def test_node_exits_end_the_launch_as_required_nodes(launch_module, tmp_path, monkeypatch):
    ctx = object()

    def event(rc):
        return types.SimpleNamespace(returncode=rc)

    # The learner finishes: shut down, success.
    actions = session(launch_module, tmp_path, monkeypatch)
    (emit,) = exit_handler(actions, 'learner')(event(0), ctx)
    assert kind(emit) == 'EmitEvent' and kind(emit.kwargs['event']) == 'Shutdown'
    assert emit.kwargs['event'].kwargs['reason'] == 'session finished'
    shutdown_handler(actions)(types.SimpleNamespace(reason='session finished',
                                                    due_to_sigint=False), ctx)
    for name in ('simulator', 'supervisor', 'advisor', 'recorder'):  # stopped by SIGINT: 0
        assert exit_handler(actions, name)(event(0), ctx) is None
    # ... but one that cannot close (or had to be killed) still fails the launch.
    with pytest.raises(RuntimeError, match='recorder exited with code 1 .* while the launch '
                       'was stopping'):
        exit_handler(actions, 'recorder')(event(1), ctx)

    # A node that dies mid-session: the exception that makes ros2 launch exit 1.
    for name, rc, words in (('recorder', 2, 'exited with code 2'),
                            ('advisor', -9, 'was killed by SIGKILL mid-session'),
                            ('learner', 1, 'learner exited with code 1')):
        actions = session(launch_module, tmp_path, monkeypatch)
        with pytest.raises(RuntimeError) as err:
            exit_handler(actions, name)(event(rc), ctx)
        assert f'required node {name}' in str(err.value) and words in str(err.value)
        # Then launch stops everything; the others' exits are no new failure.
        assert exit_handler(actions, 'simulator')(event(-2), ctx) is None

    # Another node exits 0 before the learner: fine if the learner ends within end_grace.
    actions = session(launch_module, tmp_path, monkeypatch, end_grace='4')
    (timer,) = exit_handler(actions, 'simulator')(event(0), ctx)  # nothing said yet
    assert kind(timer) == 'TimerAction' and timer.kwargs['period'] == 4.0
    (check,) = timer.kwargs['actions']
    with pytest.raises(RuntimeError, match='simulator exited .code 0. and the learner has '
                       'not finished 4 s later'):
        check.kwargs['function'](ctx)
    actions = session(launch_module, tmp_path, monkeypatch, end_grace='4')
    (timer,) = exit_handler(actions, 'recorder')(event(0), ctx)
    assert kind(exit_handler(actions, 'learner')(event(0), ctx)[0]) == 'EmitEvent'
    assert timer.kwargs['actions'][0].kwargs['function'](ctx) is None

    # Ctrl-C: the user stopped it; nothing is a failure.
    actions = session(launch_module, tmp_path, monkeypatch)
    shutdown_handler(actions)(types.SimpleNamespace(reason='ctrl-c (SIGINT)',
                                                    due_to_sigint=True), ctx)
    for name in ('learner', 'recorder', 'advisor'):
        assert exit_handler(actions, name)(event(-2), ctx) is None


def test_ctrl_c_the_launch_did_not_see_reports_no_node_as_finished_early(
        launch_module, tmp_path, monkeypatch):
    """Ctrl-C reached the nodes but not the launch (started in the background, it ignores
    SIGINT; seen with the real ros2 launch): every node exits 0, the learner last. No node is
    said to have finished before the learner (it was before #21), and the launch ends."""
    ctx = object()
    actions = session(launch_module, tmp_path, monkeypatch, end_grace='4')
    timers = []
    for name in ('advisor', 'supervisor', 'simulator', 'recorder'):
        out = exit_handler(actions, name)(types.SimpleNamespace(returncode=0), ctx)
        assert [kind(a) for a in out] == ['TimerAction'], out
        timers += out
    (emit,) = exit_handler(actions, 'learner')(types.SimpleNamespace(returncode=0), ctx)
    assert kind(emit) == 'EmitEvent'
    for timer in timers:
        assert timer.kwargs['actions'][0].kwargs['function'](ctx) is None


def test_a_killed_recorder_names_its_bag_and_bag_repair(launch_module, tmp_path, monkeypatch):
    ctx = object()
    actions = session(launch_module, tmp_path, monkeypatch, bag_path='bag')
    bag = tmp_path / 'bag'
    bag.mkdir()
    (bag / 'bag_0.mcap').write_bytes(b'\x89MCAP0\r\n')  # what a killed recorder leaves
    with pytest.raises(RuntimeError) as err:
        exit_handler(actions, 'recorder')(types.SimpleNamespace(returncode=-9), ctx)
    text = str(err.value)
    assert 'required node recorder was killed by SIGKILL mid-session' in text, text
    assert f'its bag {bag} was left without metadata.yaml: ccrl bag-repair {bag}' in text, text
    assert '\n' not in text
    # Killed while the launch stops after another failure: still said, as a log line.
    actions = session(launch_module, tmp_path, monkeypatch, bag_path='bag2')
    (tmp_path / 'bag2').mkdir()
    with pytest.raises(RuntimeError):
        exit_handler(actions, 'advisor')(types.SimpleNamespace(returncode=-9), ctx)
    (log,) = exit_handler(actions, 'recorder')(types.SimpleNamespace(returncode=-9), ctx)
    assert kind(log) == 'LogInfo' and 'ccrl bag-repair' in log.kwargs['msg']
    # A recorder that closed its bag (metadata.yaml written) and then failed: no such hint.
    actions = session(launch_module, tmp_path, monkeypatch, bag_path='bag3')
    (tmp_path / 'bag3').mkdir()
    (tmp_path / 'bag3' / 'metadata.yaml').write_text('x')
    with pytest.raises(RuntimeError) as err:
        exit_handler(actions, 'recorder')(types.SimpleNamespace(returncode=1), ctx)
    assert 'bag-repair' not in str(err.value)


def test_discovery_and_static_peers_reach_every_node(launch_module, tmp_path, monkeypatch):
    nodes = nodes_of(session(launch_module, tmp_path, monkeypatch))
    assert all(n.kwargs['additional_env'] is None for n in nodes)
    nodes = nodes_of(session(launch_module, tmp_path, monkeypatch, discovery='subnet',
                             static_peers='198.18.0.2;teleop-station'))
    assert all(n.kwargs['additional_env'] == {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET',
                                              'ROS_STATIC_PEERS': '198.18.0.2;teleop-station'}
               for n in nodes)


# --- the plan, without the launch file ------------------------------------------------------


def test_parameter_file_sections_match_as_rcl_matches_them():
    assert _matches('/**', '/ccrl/learner') and _matches('/**/learner', '/ccrl/learner')
    assert _matches('/**/learner', '/learner') and _matches('/ccrl/learner', '/ccrl/learner')
    assert _matches('/*/learner', '/ccrl/learner') and not _matches('/*/learner', '/learner')
    assert not _matches('/**/simulator', '/ccrl/learner')
    assert not _matches('/other/learner', '/ccrl/learner')
    assert _matches('learner', '/learner') and _matches('/**/ccrl/*', '/a/ccrl/learner')


def test_the_session_is_read_from_either_file_layout(tmp_path):
    """Today's file (a /** section and node sections) and a single /** section, as the
    learner reads it; later sections win key by key."""
    shipped = yaml.safe_load(open(SHIPPED))
    merged = node_parameters(shipped, '/ccrl/learner')
    assert merged['episodes'] == 40 and merged['learner']['alpha'] == 1.0
    single = {'/**': {'ros__parameters': dict(
        {k: v for s in shipped.values() for k, v in s['ros__parameters'].items()})}}
    path = tmp_path / 'single.yaml'
    path.write_text(yaml.safe_dump(single))
    plan = plan_launch({'params_file': str(path), 'bag_path': str(tmp_path / 'b')}, SHIPPED)
    assert plan.session.episodes == 40 and plan.session.learner.alpha == 1.0
    assert set(node_parameters(single, '/ccrl/learner')) - SESSION_KEYS  # node-only keys
    own = {'episodes': 7, 'learner': {'gamma': 0.5}}
    later = dict(shipped, **{'/ccrl/learner': {'ros__parameters': own}})
    merged = node_parameters(later, '/ccrl/learner')
    assert merged['episodes'] == 7 and merged['learner'] == {'alpha': 1.0, 'gamma': 0.5,
                                                             'beta': 1.3}
    assert node_parameters(later, '/other/learner')['episodes'] == 40


def test_exit_watch_alone():
    w = ExitWatch('learner', 3.0)
    assert w.exited('advisor', 0)[0] == 'wait' and w.grace_over('advisor').startswith(
        'ccrl.launch.py: required node advisor exited (code 0)')
    assert w.exited('simulator', 1) == ('ignore', '')  # after the first failure
    w = ExitWatch('learner', 3.0)
    assert w.exited('learner', 0) == ('finish', 'session finished')
    assert w.exited('advisor', 0) == ('ignore', '')  # the learner is done
    with pytest.raises(ConfigError):
        plan_launch({'params_file': SHIPPED, 'learner_delay': 'soon'}, SHIPPED)
