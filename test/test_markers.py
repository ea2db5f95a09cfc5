"""`pytest -m "not ros"` leaves out every test that starts ROS: an unmarked test that asks for a
domain fails, and one that starts an rclpy process anyway fails too (test/conftest.py)."""
from __future__ import annotations

import subprocess
import textwrap
from pathlib import Path

from conftest import PYTHON, REPO

PROBE = textwrap.dedent("""
    import os
    import subprocess
    import sys

    import pytest

    from conftest import _claim_domain


    def test_unmarked_asks_for_a_domain(ros_domain):
        pass


    def test_unmarked_claims_one_itself():
        _claim_domain()


    def test_unmarked_starts_rclpy_in_a_process():
        run = subprocess.run([sys.executable, '-c', 'import rclpy; rclpy.init()'],
                             capture_output=True, text=True, timeout=60)
        assert run.returncode == 0, run.stderr


    def test_unmarked_sees_no_domain():
        assert os.environ['ROS_DOMAIN_ID'] == 'not-a-ros-test'


    @pytest.mark.ros
    def test_marked_gets_a_domain(ros_domain, ros_env):
        assert 120 <= ros_domain < 200 and ros_env['ROS_DOMAIN_ID'] == str(ros_domain)
        assert os.environ.get('ROS_DOMAIN_ID') != 'not-a-ros-test'
""")


def test_unmarked_tests_cannot_start_ros(tmp_path: Path) -> None:
    (tmp_path / 'test_probe.py').write_text(PROBE)
    run = subprocess.run([PYTHON, '-m', 'pytest', '-q', '-p', 'conftest', '-c',
                          str(Path(REPO) / 'setup.cfg'), '--rootdir', str(tmp_path),
                          '-p', 'no:cacheprovider', 'test_probe.py', '-rfE'],
                         cwd=tmp_path, capture_output=True, text=True, timeout=300,
                         env={'PATH': '/usr/bin:/bin', 'PYTHONPATH': str(Path(REPO) / 'test')
                              + ':' + REPO, 'ROS_DOMAIN_ID': '7'})
    out = run.stdout + run.stderr
    assert run.returncode == 1, out
    for name in ('asks_for_a_domain', 'claims_one_itself'):
        assert f'test_unmarked_{name} starts ROS but is not marked ros' in out, out
    assert 'FAILED test_probe.py::test_unmarked_starts_rclpy_in_a_process' in out, out
    assert 'ROS_DOMAIN_ID is not an integral number' in out, out
    assert '2 failed, 2 passed, 1 error' in out, out  # the fixture's refusal is an error


RCLPY_WITHOUT_ROS = {
    'test_learner_peers.py': 'the settings check on a stand-in node: no rclpy.init, no DDS',
}
"""Files that import rclpy's modules but start nothing of ROS, and why."""


def test_every_module_that_imports_rclpy_at_the_top_marks_its_tests() -> None:
    """A module-level rclpy import is a strong hint: such a module marks all or some tests
    (or says in RCLPY_WITHOUT_ROS why none starts ROS)."""
    for path in sorted((Path(REPO) / 'test').glob('test_*.py')):
        text = path.read_text()
        if "importorskip('rclpy')\n" in text.split('\ndef ', 1)[0]:
            assert path.name in RCLPY_WITHOUT_ROS or 'pytest.mark.ros' in text, path.name
    for name in RCLPY_WITHOUT_ROS:
        text = (Path(REPO) / 'test' / name).read_text()
        assert 'pytest.mark.ros' not in text and 'rclpy.init' not in text, name


def test_every_slow_name_is_a_test_of_its_file() -> None:
    import ast

    from conftest import SLOW_TESTS
    for file, names in SLOW_TESTS.items():
        assert isinstance(names, tuple), file  # ('name') would be a string
        tree = ast.parse((Path(REPO) / 'test' / file).read_text())
        tests = {node.name for node in ast.walk(tree) if isinstance(node, ast.FunctionDef)
                 and node.name.startswith('test')}
        assert set(names) <= tests, (file, set(names) - tests)


def test_a_plain_run_leaves_the_slow_tests_out_and_make_test_runs_them() -> None:
    # A run with no paths named, over one file (testpaths overridden: collecting the whole
    # suite twice took half a minute, and the rule is the same for any file).
    def collected(*args: str) -> str:
        run = subprocess.run([PYTHON, '-m', 'pytest', '--collect-only', '-q', '-p',
                              'no:cacheprovider', '-o', 'testpaths=test/test_cli.py', *args],
                             cwd=REPO, capture_output=True, text=True, timeout=300)
        return run.stdout
    plain, everything = collected('-m', 'slow'), collected('-m', 'slow', '--slow')
    assert 'no tests collected' in plain or '0 selected' in plain, plain
    assert 'test_cli.py::test_run_prints_measures' in everything, everything
    makefile = (Path(REPO) / 'Makefile').read_text()
    make = makefile.split('\ntest:', 1)[1].split('\n\n', 1)[0]
    assert 'pytest -q --slow -n $(WORKERS) --dist loadfile --no-loadscope-reorder' in makefile
    # One run of both kinds (the ROS tests share workers with the others: conftest's signal
    # guard keeps a worker fit to start them), no marker selecting a part.
    assert '$(PYTEST) --durations' in make and ' -m ' not in make, make
    assert '\nWORKERS ?= 3\n' in makefile


def test_the_longest_files_are_files_and_come_first() -> None:
    from conftest import LONGEST_FILES
    assert len(set(LONGEST_FILES)) == len(LONGEST_FILES)
    for name in LONGEST_FILES:
        assert (Path(REPO) / 'test' / name).is_file(), name
    # The order a run collects: those files first, in that order, each file's tests in theirs.
    run = subprocess.run([PYTHON, '-m', 'pytest', '--collect-only', '-q', '--slow', '-p',
                          'no:cacheprovider', 'test/test_sweep_variants.py', 'test/test_core.py',
                          'test/test_engine_exact.py', 'test/test_ros_study.py'],
                         cwd=REPO, capture_output=True, text=True, timeout=300)
    ids = [line for line in run.stdout.splitlines() if '::' in line]
    files = list(dict.fromkeys(i.split('::')[0] for i in ids))
    assert files == ['test/test_ros_study.py', 'test/test_engine_exact.py',
                     'test/test_sweep_variants.py', 'test/test_core.py'], run.stdout
    plain = subprocess.run([PYTHON, '-m', 'pytest', '--collect-only', '-q', '--slow', '-p',
                            'no:cacheprovider', 'test/test_engine_exact.py'],
                           cwd=REPO, capture_output=True, text=True, timeout=300)
    assert [i for i in ids if 'engine_exact' in i] == [
        line for line in plain.stdout.splitlines() if '::' in line]
