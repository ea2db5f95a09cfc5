"""A non-editable install of the working tree, laid out as ``ros2 run`` finds it.

``installed(tmp_path_factory)`` copies the files git knows of (the working tree's versions)
to a temporary folder and installs them from there the way colcon installs an ament_python
package (``setup.py install --single-version-externally-managed``, which honours setup.cfg:
the node executables in ``<prefix>/lib/ccrl_ros``, the data files in
``<prefix>/share/ccrl_ros``), once per test session (about 2 s). ``Prefix.env`` runs a
process on that copy alone: PYTHONPATH is the prefix's site-packages, not the repository.
"""
from __future__ import annotations

import os
import subprocess
import sys
import sysconfig
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
NODES = ('simulator', 'learner', 'advisor', 'teleop_advisor', 'station', 'supervisor',
         'recorder')


@dataclass
class Prefix:
    path: Path

    @property
    def site(self) -> Path:
        rel = os.path.relpath(sysconfig.get_path('purelib'), sys.prefix)
        return self.path / rel

    @property
    def params(self) -> Path:
        """The shipped parameter file, as installed."""
        return self.path / 'share' / 'ccrl_ros' / 'config' / 'ccrl_nodes.yaml'

    def exe(self, node: str) -> str:
        """What ``ros2 run ccrl_ros <node>`` executes."""
        return str(self.path / 'lib' / 'ccrl_ros' / node)

    def env(self, base: dict[str, str]) -> dict[str, str]:
        """``base`` (a test's ros_env) with the installed copy instead of the repository."""
        env = dict(base)
        env['PYTHONPATH'] = str(self.site)
        env['AMENT_PREFIX_PATH'] = str(self.path)
        return env

    def ros2_run(self, node: str, *args: str) -> list[str]:
        """The command line of ``ros2 run ccrl_ros <node> --ros-args --params-file <shipped>
        ARGS``."""
        return [self.exe(node), '--ros-args', '--params-file', str(self.params), *args]


_BUILT: dict[int, Prefix] = {}


def installed(tmp_path_factory) -> Prefix:
    """The test session's install (built on first use)."""
    if os.getpid() in _BUILT:
        return _BUILT[os.getpid()]
    root = tmp_path_factory.mktemp('install')
    src = root / 'src'
    files = subprocess.run(['git', 'ls-files', '-z', '--cached', '--others',
                            '--exclude-standard'], cwd=REPO, check=True,
                           capture_output=True).stdout.split(b'\0')
    for rel in filter(None, files):
        path = REPO / os.fsdecode(rel)
        if path.is_file():
            dest = src / os.fsdecode(rel)
            dest.parent.mkdir(parents=True, exist_ok=True)
            dest.write_bytes(path.read_bytes())
    prefix = Prefix(root / 'prefix')
    out = subprocess.run([sys.executable, 'setup.py', '-q', 'install', '--prefix',
                          str(prefix.path), '--single-version-externally-managed',
                          '--record', str(root / 'installed.txt')], cwd=src,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr
    _BUILT[os.getpid()] = prefix
    return prefix
