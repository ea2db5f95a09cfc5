"""Fuzzed world, parameter, system and sweep files are refused with one clear line: a
ConfigError (WorldError for worlds) naming the field, never another exception. Pure: no ROS.

Each example starts from a valid file and corrupts it (a key replaced by an arbitrary value,
dropped, or an unknown key added), or is arbitrary text; a corruption that happens to leave
the file valid must load.
"""
from __future__ import annotations

import math
from pathlib import Path

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ccrl_ros.config import SessionConfig
from ccrl_ros.errors import ConfigError, WorldError
from ccrl_ros.resources import config_path
from ccrl_ros.yaml_input import read_yaml_text

SETTINGS = settings(max_examples=150, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.function_scoped_fixture,
                                           HealthCheck.too_slow])

scalars = st.one_of(
    st.none(), st.booleans(), st.integers(-2 ** 70, 2 ** 70),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=12),
    st.sampled_from(['I', 'II', 'inf', '.nan', 'ccrl', 'full', '[1, 2, 3]', '', '-1']))
values = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=6), inner, max_size=3)),
    max_leaves=8)


def corrupt(base: dict, keys: list[str]):
    """Strategy: ``base`` with one (dotted) key replaced, removed, or an unknown key added."""
    def apply(choice):
        kind, key, value = choice
        data = yaml.safe_load(yaml.safe_dump(base))
        head, _, leaf = key.partition('.')
        target = data
        if leaf:
            if not isinstance(data.get(head), dict):
                data[head] = {}
            target = data[head]
            key = leaf
        if kind == 'replace':
            target[key] = value
        elif kind == 'drop':
            target.pop(key, None)
        else:
            target[f'{key}_x'] = value
        return data
    return st.tuples(st.sampled_from(['replace', 'replace', 'drop', 'add']),
                     st.sampled_from(keys), values).map(apply)


def one_line(err: Exception) -> None:
    text = str(err)
    assert text and '\n' not in text.strip(), repr(text)
    assert 'Traceback' not in text


def dump(data) -> str:
    return yaml.safe_dump(data, sort_keys=False, allow_unicode=True)


BOMB = 'a0: &a0 [x, x, x, x, x, x, x, x, x, x]\n' + ''.join(
    f'a{i}: &a{i} [' + ', '.join([f'*a{i - 1}'] * 10) + ']\n' for i in range(1, 10))
raw_text = st.one_of(st.text(max_size=200), st.binary(max_size=200), st.sampled_from([
        '{', 'a: [1, 2', ': :', '- - -', 'size: !!python/object:os.system x', '\t\x00',
        'a: &x [*x]', '[' * 200, '? [a]\n: b', '[' * 5000 + ']' * 5000, '- ' * 3000 + '1',
        BOMB + 'size: *a9\n', BOMB + 'session: {world: *a9}\n', 'a: 1\na: 2\n',
        '<<: {a: 1}\n', 'x: 1:30\n', 'x: 1e400\n', '--- 1\n--- 2\n']))

WORLD = yaml.safe_load(Path(config_path('worlds/world_I.yaml')).read_text())
WORLD_KEYS = ['name', 'size', 'start', 'goal', 'obstacles', 'optimal_length',
              'field_of_view', 'field_of_view.min', 'field_of_view.max', 'generator']


def write(path: Path, text: str | bytes) -> None:
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text, encoding='utf-8')


def load_world_text(tmp_path, text: str | bytes):
    from ccrl_ros.core.world import load_world
    path = tmp_path / 'world.yaml'
    write(path, text)
    try:
        return load_world(str(path))
    except WorldError as err:
        one_line(err)
        return None


@SETTINGS
@given(data=corrupt(WORLD, WORLD_KEYS))
def test_fuzzed_world_files_are_refused_as_world_errors(tmp_path, data):
    world = load_world_text(tmp_path, dump(data))
    if world is not None:  # still valid: it must be a sound world
        assert world.inside(world.start) and world.inside(world.goal)


@SETTINGS
@given(text=raw_text)
def test_garbage_world_files_are_refused_as_world_errors(tmp_path, text):
    load_world_text(tmp_path, text)


SESSION = SessionConfig().to_mapping()
SESSION_KEYS = ['world', 'episodes', 'seed', 'sp_definition', 'env', 'learner', 'advisor',
                'method'] + [f'{s}.{k}' for s in ('env', 'learner', 'advisor', 'method')
                             for k in SESSION[s]]


@SETTINGS
@given(data=corrupt(SESSION, SESSION_KEYS))
def test_fuzzed_session_parameters_are_config_errors(data):
    try:
        cfg = SessionConfig.from_mapping(data)
    except ConfigError as err:
        one_line(err)
        return
    assert cfg.episodes >= 1 and not math.isnan(cfg.learner.alpha)


@SETTINGS
@given(text=st.one_of(raw_text, corrupt({'/**': {'ros__parameters': SESSION}},
                                        ['/**', '/**.ros__parameters']).map(dump)))
def test_fuzzed_ros_parameter_files_are_refused_in_one_line(tmp_path, text):
    """The nodes check a --params-file before rcl parses it (ros_params.check_params_files)."""
    from ccrl_ros.ros_params import check_params_files
    path = tmp_path / 'params.yaml'
    write(path, text)
    why = check_params_files(['node', '--ros-args', '--params-file', str(path)])
    assert '\n' not in why
    if not why:  # accepted as a parameter file: its values then go through SessionConfig
        data = read_yaml_text(text, 'parameter')
        for entry in data.values():
            params = entry['ros__parameters']
            if isinstance(params, dict):
                try:
                    SessionConfig.from_mapping(params)
                except ConfigError as err:
                    one_line(err)


SYSTEM = yaml.safe_load(Path(config_path('system.yaml')).read_text())
SYSTEM_KEYS = ['session', 'seeds', 'advisor', 'record', 'out_dir', 'namespace', 'nodes',
               'ready_timeout', 'session_timeout', 'robots', 'advisor_service', 'restart',
               'max_restarts', 'session.world', 'session.method', 'nodes.learner']


@SETTINGS
@given(text=st.one_of(raw_text, corrupt(SYSTEM, SYSTEM_KEYS).map(dump)))
def test_fuzzed_system_files_are_config_errors(tmp_path, text):
    from ccrl_ros.launcher.system import load_system
    path = tmp_path / 'system.yaml'
    write(path, text)
    try:
        system = load_system(str(path))
    except ConfigError as err:
        one_line(err)
        return
    assert system.robots >= 1 and system.namespace.startswith('/')


SWEEP = yaml.safe_load(Path(config_path('sweeps/tiny.yaml')).read_text())
SWEEP_KEYS = sorted(SWEEP) + ['tau', 'lam', 'omega', 'beta', 'worlds', 'methods', 'env',
                              'replications', 'sessions', 'episodes']


@SETTINGS
@given(text=st.one_of(raw_text, corrupt(SWEEP, SWEEP_KEYS).map(dump)))
def test_fuzzed_sweep_files_are_config_errors(tmp_path, text):
    from ccrl_ros.engine.sweep import load_sweep
    path = tmp_path / 'sweep.yaml'
    write(path, text)
    try:
        load_sweep(str(path))
    except ConfigError as err:
        one_line(err)
