"""The learner's files: its checkpoint after every episode, and its results (no rclpy).

A checkpoint is :data:`MAGIC`, the length of a JSON header (8 bytes, little-endian), the header
(the session's config, per-episode rows, counters, the Q table's shape, the session's identity)
and the Q table (float64). It is written to a temporary file, then renamed: a kill at any
moment leaves the old or the new checkpoint, whole. ``--resume`` continues from it; since
every random draw is a function of (seed, episode, step), the completed session equals an
uninterrupted one (docs/reliability.md, "learner killed"). ``results.json`` is written once,
at the end, the same way; ``ccrl launch`` sums it up (``launcher/sessions.summarize``).
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from ccrl_ros.errors import ConfigError

VERSION = 2
MAGIC = b'CCRL-LEARNER-CHECKPOINT\n'
LENGTH_BYTES = 8


@dataclass
class Checkpoint:
    """The state of a learner's session after its episode ``episode``."""

    config: dict[str, Any]
    """The session's SessionConfig as ``to_mapping`` gives it."""
    episode: int
    rows: list[dict[str, Any]]
    """One record per episode done (``LearnerSession.rows``)."""
    total_steps: int
    elapsed_s: float
    next_request_id: int
    budget_left: int
    q: np.ndarray
    session: Any = ''
    """The session's identity as stored (checked by whoever resumes it)."""

    def header(self) -> dict[str, Any]:
        return {'version': VERSION, 'config': self.config, 'episode': self.episode,
                'rows': self.rows, 'total_steps': self.total_steps,
                'elapsed_s': self.elapsed_s, 'next_request_id': self.next_request_id,
                'budget_left': self.budget_left, 'q_shape': list(self.q.shape),
                'session': self.session}


def write(path: str, ckpt: Checkpoint) -> None:
    """Write ``ckpt`` to ``path`` atomically (temporary file + rename)."""
    head = json.dumps(ckpt.header(), default=str).encode()
    if os.path.dirname(path):
        os.makedirs(os.path.dirname(path), exist_ok=True)
    tmp = f'{path}.tmp{os.getpid()}'
    # No fsync: against a killed process the page cache is enough (fsync only helps against
    # power loss). Raw bytes, not np.savez: under 1 ms instead of ~4.
    with open(tmp, 'wb') as fh:
        fh.write(MAGIC + len(head).to_bytes(LENGTH_BYTES, 'little') + head)
        fh.write(np.ascontiguousarray(ckpt.q, dtype='<f8').tobytes())
    os.replace(tmp, path)


def read(path: str) -> Checkpoint:
    """The checkpoint at ``path``; ConfigError (``checkpoint_path``) in one line if it is not
    a readable checkpoint of this version."""
    try:
        with open(path, 'rb') as fh:
            blob = fh.read()
        if not blob.startswith(MAGIC):
            raise ValueError('not a ccrl_ros learner checkpoint')
        start = len(MAGIC) + LENGTH_BYTES
        end = start + int.from_bytes(blob[len(MAGIC):start], 'little')
        state = json.loads(blob[start:end].decode())
        q = np.frombuffer(blob[end:], dtype='<f8').astype(np.float64).reshape(
            tuple(state['q_shape']))
        ckpt = Checkpoint(config=dict(state['config']), episode=int(state['episode']),
                          rows=list(state['rows']), total_steps=int(state['total_steps']),
                          elapsed_s=float(state['elapsed_s']),
                          next_request_id=int(state['next_request_id']),
                          budget_left=int(state['budget_left']), q=q,
                          session=state.get('session', ''))
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as err:
        raise ConfigError('checkpoint_path', f'{path} is not a readable checkpoint '
                          f'({type(err).__name__}: {err})') from None
    if state.get('version') != VERSION:
        raise ConfigError('checkpoint_path', f'{path}: checkpoint version '
                          f'{state.get("version")!r}, expected {VERSION}')
    return ckpt


def check_resumable(ckpt: Checkpoint, config: dict[str, Any], q_shape: tuple[int, ...],
                    path: str) -> None:
    """ConfigError unless ``ckpt`` continues the session of ``config`` (``to_mapping``) with a
    Q table of ``q_shape``."""
    # Compared as the checkpoint stores it (the JSON of to_mapping), field by field.
    mine = json.loads(json.dumps(config, default=str))
    theirs = ckpt.config
    if theirs != mine:
        diffs = sorted(k for k in set(mine) | set(theirs) if mine.get(k) != theirs.get(k))
        raise ConfigError('checkpoint_path', f'{path} is a checkpoint of another session '
                          f'(differs in {", ".join(diffs)})')
    if ckpt.q.shape != q_shape or len(ckpt.rows) != ckpt.episode:
        raise ConfigError('checkpoint_path', f'{path}: inconsistent checkpoint (Q table '
                          f'{ckpt.q.shape}, {len(ckpt.rows)} rows for {ckpt.episode} '
                          'episodes)')


def write_results(path: str, doc: dict[str, Any]) -> None:
    """Write a session's results (``LearnerSession.results``) as JSON, atomically."""
    if os.path.dirname(path):
        os.makedirs(os.path.dirname(path), exist_ok=True)
    tmp = path + '.tmp'
    with open(tmp, 'w', encoding='utf-8') as fh:
        json.dump(doc, fh, indent=1, default=str)
    os.replace(tmp, path)
