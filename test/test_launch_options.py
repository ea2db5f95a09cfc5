"""``ccrl launch`` refuses, in one line and before any process starts, an output folder that
cannot be one and node parameters it sets itself (issue 21, item 21)."""
from __future__ import annotations

import pytest
import yaml

from ccrl_ros import cli
from ccrl_ros.errors import ConfigError
from ccrl_ros.launcher.system import LAUNCHER_OWN, load_system, node_params


def refused(capsys, *argv: str) -> str:
    """``ccrl launch ARGV``: exit 2 and the one line it printed (no ROS process started)."""
    assert cli.main(['launch', *argv]) == 2
    captured = capsys.readouterr()
    assert captured.out == '' and captured.err.count('\n') == 1, captured
    assert 'Traceback' not in captured.err
    return captured.err


def test_out_dir_naming_a_file_is_refused(tmp_path, capsys) -> None:
    a_file = tmp_path / 'results'
    a_file.write_text('mine')
    err = refused(capsys, '--out-dir', str(a_file), '--episodes', '2')
    assert f"out_dir: '{a_file}' exists and is not a folder (--out-dir or the system " in err
    err = refused(capsys, '--out-dir', str(a_file / 'deeper'), '--episodes', '2')
    assert f"out_dir: '{a_file}/deeper' cannot be made: {a_file} is not a folder" in err
    assert a_file.read_text() == 'mine' and sorted(tmp_path.iterdir()) == [a_file]
    system = tmp_path / 'system.yaml'
    system.write_text(yaml.safe_dump({'out_dir': str(a_file)}))
    with pytest.raises(ConfigError, match=r'system.yaml: out_dir: .* exists and is not a '):
        load_system(str(system))
    # A folder, or one that can be made, is fine.
    assert load_system(None, {'out_dir': str(tmp_path)}).out_dir == str(tmp_path)
    assert load_system(None, {'out_dir': str(tmp_path / 'new' / 'runs')}).out_dir.endswith(
        'new/runs')


@pytest.mark.parametrize('node, key', [(n, k) for n, keys in LAUNCHER_OWN.items()
                                       for k in keys])
def test_node_parameters_the_launcher_sets_are_refused(tmp_path, capsys, node, key) -> None:
    """A system file's nodes.recorder.bag_path was ignored without a word: each session's bag
    is <out_dir>/<session>/bag. Refused with the reason, as are the others set per session."""
    system = tmp_path / 'system.yaml'
    system.write_text(yaml.safe_dump({'session': {'episodes': 2},
                                      'nodes': {node: {key: str(tmp_path / 'x')}}}))
    err = refused(capsys, str(system))
    assert f'system.yaml: nodes.{node}.{key}: set by ccrl launch, not by a system file: ' in err
    assert LAUNCHER_OWN[node][key] in err
    assert sorted(tmp_path.iterdir()) == [system]


def test_other_node_parameters_still_reach_the_nodes(tmp_path) -> None:
    system = tmp_path / 'system.yaml'
    system.write_text(yaml.safe_dump({'nodes': {'recorder': {'flush_period': 0.5},
                                                'learner': {'advice_timeout': 7.5}}}))
    loaded = load_system(str(system))
    assert loaded.nodes['recorder'] == {'flush_period': 0.5}
    params = node_params(loaded, loaded.session, str(tmp_path))
    assert params['/**/learner']['ros__parameters']['advice_timeout'] == 7.5
    assert params['/**/learner']['ros__parameters']['results_path'] == str(
        tmp_path / 'results.json')
