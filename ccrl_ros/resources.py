"""Where the packaged configuration files (worlds, sweeps, node parameters) live.

In a source checkout or an editable install they are the repository's ``config/``; after a
pip or colcon install they are ``<prefix>/share/ccrl_ros/config`` (installed as data files).
"""
from __future__ import annotations

import os
import sys

_HERE = os.path.dirname(os.path.abspath(__file__))


def config_dir() -> str:
    """The directory holding ``worlds/``, ``sweeps/`` and the node parameter files."""
    candidates = [os.path.join(os.path.dirname(_HERE), 'config'),
                  os.path.join(sys.prefix, 'share', 'ccrl_ros', 'config')]
    # colcon installs put the package under <prefix>/lib/pythonX.Y/site-packages.
    parts = _HERE.split(os.sep)
    if 'lib' in parts:
        prefix = os.sep.join(parts[:len(parts) - 1 - parts[::-1].index('lib')])
        candidates.append(os.path.join(prefix, 'share', 'ccrl_ros', 'config'))
    for path in candidates:
        if os.path.isdir(os.path.join(path, 'worlds')):
            return path
    return candidates[0]


def config_path(*parts: str) -> str:
    return os.path.join(config_dir(), *parts)
