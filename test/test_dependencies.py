"""package.xml, setup.py and rosdep.yaml agree, every import is declared, and an install
without ROS 2 says so in one line.

setup.py holds the one map (RUNTIME, ROS, ROS_ONLY, TEST: pip requirement -> rosdep key or
ROS packages); the requirements are read from what setuptools makes of setup.py (egg_info),
not from its text, and the imports from the source tree.
"""
from __future__ import annotations

import ast
import importlib.metadata
import os
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import yaml

from conftest import PYTHON, REPO

OPTIONAL_IMPORTS = {'compression': 'Python >= 3.14 (zstd); else backports.zstd, declared'}
"""Imports tried first with a declared fallback."""


def setup_literals() -> dict:
    tree = ast.parse((Path(REPO) / 'setup.py').read_text())
    out = {}
    for node in tree.body:
        names = ('RUNTIME', 'ROS', 'ROS_ONLY', 'TEST')
        if isinstance(node, ast.Assign) and len(node.targets) == 1 and isinstance(
                node.targets[0], ast.Name) and node.targets[0].id in names:
            out[node.targets[0].id] = ast.literal_eval(node.value)
    assert set(out) == {'RUNTIME', 'ROS', 'ROS_ONLY', 'TEST'}, out
    return out


def package_xml() -> dict[str, list[str]]:
    root = ET.parse(Path(REPO) / 'package.xml').getroot()
    return {tag: [(e.text or '').strip() for e in root.findall(tag)]
            for tag in ('exec_depend', 'test_depend', 'depend', 'build_depend')}


@pytest.fixture(scope='module')
def requires(tmp_path_factory) -> dict[str, list[str]]:
    """setuptools' requires.txt of setup.py: {'': install_requires, 'ros': [...], ...}."""
    base = tmp_path_factory.mktemp('egg')
    subprocess.run([PYTHON, 'setup.py', '-q', 'egg_info', '--egg-base', str(base)], cwd=REPO,
                   check=True, capture_output=True, timeout=120)
    (info,) = base.glob('*.egg-info')
    sections: dict[str, list[str]] = {'': []}
    current = ''
    for line in (info / 'requires.txt').read_text().splitlines():
        line = line.strip()
        if line.startswith('['):
            current = line[1:-1]
            sections.setdefault(current, [])
        elif line:
            sections[current].append(line)
    return sections


def normalize(requirement: str) -> str:
    """'backports.zstd; python_version < "3.14"' -> 'backports-zstd' (PEP 503 name)."""
    name = re.split(r'[\s;<>=!\[]', requirement.strip(), maxsplit=1)[0]
    return re.sub(r'[-_.]+', '-', name).lower()


def test_package_xml_declares_exactly_what_setup_py_requires(requires):
    lit = setup_literals()
    xml = package_xml()
    assert not xml['depend'] and not xml['build_depend']
    assert sorted(xml['exec_depend']) == sorted(set(xml['exec_depend'])), 'duplicates'
    want = set(lit['RUNTIME'].values()) | {p for ps in lit['ROS'].values() for p in ps} | set(
        lit['ROS_ONLY'])
    assert set(xml['exec_depend']) == want, (set(xml['exec_depend']) ^ want)
    assert set(xml['test_depend']) == set(lit['TEST'].values())
    # setuptools makes the requirements from the same map (markers go to their own section).
    runtime = requires[''] + [r for k, v in requires.items() if k.startswith(':') for r in v]
    assert sorted(map(normalize, runtime)) == sorted(map(normalize, lit['RUNTIME']))
    assert sorted(map(normalize, requires['ros'])) == sorted(map(normalize, lit['ROS']))
    assert sorted(map(normalize, requires['test'])) == sorted(map(normalize, lit['TEST']))


def test_every_pip_key_is_defined_in_rosdep_yaml():
    lit = setup_literals()
    defined = yaml.safe_load((Path(REPO) / 'rosdep.yaml').read_text())
    pip_keys = {key: req for req, key in {**lit['RUNTIME'], **lit['TEST']}.items()
                if key.endswith('-pip')}
    # rosdistro has these two (rosdep/python.yaml); the others are ours.
    upstream = {'python3-gymnasium-pip', 'python3-rosbags-pip'}
    assert set(defined) == set(pip_keys) - upstream
    for key, rules in defined.items():
        want = [re.split(r'[\s;<>=!\[]', pip_keys[key], maxsplit=1)[0]]
        assert key == f'python3-{want[0]}-pip'
        assert set(rules) == {'debian', 'fedora', 'osx', 'ubuntu'}
        assert all(rule == {'pip': {'packages': want}} for rule in rules.values()), key


def imports_of(paths: list[Path]) -> dict[str, set[str]]:
    out: dict[str, set[str]] = {}
    for path in paths:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                top = name.split('.')[0]
                if top not in sys.stdlib_module_names and top != 'ccrl_ros':
                    out.setdefault(top, set()).add(str(path.relative_to(REPO)))
    return out


def test_every_import_is_declared():
    """Each third-party module the package imports comes from a declared requirement: the
    runtime ones, the ros extra (nodes, launcher), dask's (sweeps on a cluster), or a ROS 2
    install (the launch file)."""
    lit = setup_literals()
    declared = {normalize(r) for r in list(lit['RUNTIME']) + list(lit['ROS'])}
    declared |= {'distributed'}  # the dask extra
    ros_packages = {p for ps in lit['ROS'].values() for p in ps} | set(lit['ROS_ONLY'])
    sources = sorted((Path(REPO) / 'ccrl_ros').rglob('*.py')) + [
        Path(REPO) / 'launch' / 'ccrl.launch.py']
    dists = importlib.metadata.packages_distributions()
    undeclared = {}
    for module, where in imports_of(sources).items():
        if module in OPTIONAL_IMPORTS or module in ros_packages:
            continue
        providers = {normalize(d) for d in dists.get(module, [])}
        if not providers & declared:
            undeclared[module] = (sorted(providers), sorted(where))
    assert not undeclared, undeclared
    # The ROS message packages the nodes import are all exec_depends.
    ros_imports = {m for m in imports_of(sources) if m.endswith(('_msgs', '_srvs',
                                                                 '_interfaces'))}
    assert ros_imports <= ros_packages, ros_imports - ros_packages


# --- without the ros extra: one line, naming it ------------------------------------------


@pytest.fixture
def no_ros(tmp_path) -> dict[str, str]:
    """An environment in which rclpy is not found (a sitecustomize on PYTHONPATH makes the
    path finder skip it), as after ``pip install -e .`` without the ros extra."""
    site = tmp_path / 'site'
    site.mkdir()
    (site / 'sitecustomize.py').write_text(
        'import importlib.machinery as _m\n'
        '_find = _m.PathFinder.find_spec\n'
        'def _find_no_ros(name, path=None, target=None):\n'
        "    return None if name.split('.')[0] == 'rclpy' else _find(name, path, target)\n"
        '_m.PathFinder.find_spec = staticmethod(_find_no_ros)\n')
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(site), REPO]))
    env.pop('CCRL_TEST_TOKEN', None)
    return env


def console_script(name: str) -> list[str]:
    """The installed console script (bin/<name> of this venv) if there, else its entry."""
    exe = Path(PYTHON).parent / name
    if exe.is_file():
        return [str(exe)]
    target = {'ccrl': 'from ccrl_ros.cli import main; import sys; sys.exit(main())'}.get(
        name, f'from ccrl_ros.ros_entry import {name}; {name}()')
    return [PYTHON, '-c', target]


@pytest.mark.parametrize('command', [
    ['ccrl', 'launch'], ['learner'], ['simulator'], ['advisor'], ['teleop_advisor'],
    ['supervisor'], ['recorder'],
])
def test_without_ros_every_ros_entry_point_says_so_in_one_line(no_ros, command, tmp_path):
    cmd = console_script(command[0]) + command[1:]
    probe = subprocess.run([PYTHON, '-c', 'import rclpy'], env=no_ros, capture_output=True,
                           text=True, timeout=60)
    assert probe.returncode != 0 and 'rclpy' in probe.stderr  # the stand-in works
    work = tmp_path / 'work'
    work.mkdir()
    run = subprocess.run(cmd, env=no_ros, capture_output=True, text=True, timeout=120,
                         cwd=work)
    assert run.returncode == 2, (run.stdout, run.stderr)
    lines = run.stderr.strip().splitlines()
    prog = 'ccrl launch' if command[0] == 'ccrl' else command[0]
    assert len(lines) == 1 and 'Traceback' not in run.stderr, run.stderr
    assert lines[0].startswith(f'{prog}: error: rclpy: not importable by '), lines
    assert "the 'ros' extra (pip install 'ccrl_ros[ros]'" in lines[0]
    assert not list(work.iterdir())  # nothing started, nothing written


def test_without_ros_the_rest_of_ccrl_works(no_ros, tmp_path):
    run = subprocess.run(console_script('ccrl') + ['run', '--world', 'I', '--method', 'ccrl',
                                                   '--episodes', '20', '--seeds', '1',
                                                   '--engine', 'reference'],
                         env=no_ros, capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert run.returncode == 0, run.stderr[-2000:]


REMOVED_SETUP_OPTIONS = {'tests_require', 'test_suite', 'test_loader', 'use_2to3',
                         'convert_2to3_doctests', 'use_2to3_fixers', 'use_2to3_exclude_fixers'}
"""setup() options of setuptools' removed ``test`` command and 2to3: setuptools >= 72 warns
"Unknown distribution option" for each on stderr, which colcon reports on every build."""


def test_setup_py_passes_no_option_setuptools_removed():
    tree = ast.parse((Path(REPO) / 'setup.py').read_text())
    (call,) = [n for n in ast.walk(tree) if isinstance(n, ast.Call)
               and getattr(n.func, 'id', '') == 'setup']
    assert not {k.arg for k in call.keywords} & REMOVED_SETUP_OPTIONS


def test_setup_py_writes_nothing_on_stderr(tmp_path):
    """What colcon runs setup.py for (its metadata, egg_info) prints no warning, whatever the
    setuptools here."""
    for args in (['--name'], ['-q', 'egg_info', '--egg-base', str(tmp_path)]):
        out = subprocess.run([PYTHON, 'setup.py', *args], cwd=REPO, capture_output=True,
                             text=True, timeout=120)
        assert out.returncode == 0 and out.stderr == '', (args, out.stderr)


def test_colcon_build_reports_no_stderr_output(tmp_path):
    """colcon build of the package (skipped where colcon is not installed). Without
    PYTHONDONTWRITEBYTECODE, which some machines set: with it setuptools warns that it does
    not byte-compile, on stderr, whatever the package."""
    import shutil
    colcon = shutil.which('colcon')
    if colcon is None:
        pytest.skip('colcon is not installed')
    env = {k: v for k, v in os.environ.items() if k != 'PYTHONDONTWRITEBYTECODE'}
    out = subprocess.run([colcon, 'build', '--paths', REPO, '--build-base',
                          str(tmp_path / 'build'), '--install-base', str(tmp_path / 'install'),
                          '--event-handlers', 'console_cohesion+'], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    assert 'stderr output' not in out.stdout + out.stderr, out.stdout[-3000:]
    assert 'Finished <<< ccrl_ros' in out.stdout, out.stdout[-3000:]
