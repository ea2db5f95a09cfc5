"""A study folder as ``ccrl study`` leaves it, read back (no ROS, no engine).

``<DIR>/protocol.yaml`` is the protocol as given, ``<DIR>/study_state.json`` the sessions
with their state (pending, running, done, cut), ``<DIR>/status.json`` what the study does
now (for the experimenter's page), ``<DIR>/sessions/<id>/<k>-<method>/`` one session's
folder (its system file and the ``ccrl launch`` folder with the bag). docs/study.md
describes each; :func:`read_state` and :func:`session_bag` are what the analysis reads.
"""
from __future__ import annotations

import json
import os
from typing import Any

from ccrl_ros.errors import BagError, ConfigError

PROTOCOL_COPY = 'protocol.yaml'
STATE = 'study_state.json'
STATUS = 'status.json'
GO = 'go'
"""The file that ends a pause (the experimenter's page, or ``touch DIR/go``)."""
PENDING, RUNNING, DONE = 'pending', 'running', 'done'
STATE_VERSION = 1


def is_study_folder(path: str | os.PathLike) -> bool:
    return os.path.isfile(os.path.join(path, STATE))


def write_json(path: str, doc: Any) -> None:
    """Atomically: a temporary file renamed over ``path`` (a kill never leaves half)."""
    tmp = f'{path}.tmp'
    with open(tmp, 'w', encoding='utf-8') as fh:
        json.dump(doc, fh, indent=1, sort_keys=False)
        fh.write('\n')
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def read_state(folder: str | os.PathLike) -> dict[str, Any]:
    """The study's state; ConfigError in one line if ``folder`` is no study folder."""
    path = os.path.join(folder, STATE)
    if not os.path.isfile(path):
        raise ConfigError('study', f'{folder} is not a study folder of ccrl study (no {STATE})')
    try:
        with open(path, encoding='utf-8') as fh:
            doc = json.load(fh)
    except (OSError, ValueError) as err:
        raise ConfigError('study', f'{path}: unreadable: {" ".join(str(err).split())}'
                          ) from None
    if not isinstance(doc, dict) or doc.get('version') != STATE_VERSION \
            or not isinstance(doc.get('sessions'), list):
        raise ConfigError('study', f'{path}: not a study state of version {STATE_VERSION}')
    return doc


def session_bag(folder: str | os.PathLike, slot: dict[str, Any]) -> str:
    """The bag of a finished session of the state; BagError if it is not there."""
    launch = slot.get('launch_dir') or ''
    path = os.path.join(folder, slot['dir'], launch, 'bag')
    if not launch or not os.path.isdir(path):
        raise BagError(f'{path}: no bag of the finished session {slot["dir"]}')
    return path
