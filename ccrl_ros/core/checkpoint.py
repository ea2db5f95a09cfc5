"""The learner's files: its checkpoint after every episode, and its results (no rclpy).

A checkpoint is :data:`MAGIC`, the length of a JSON header (8 bytes, little-endian), the header
(the session's config, per-episode rows, counters, the Q table's shape, the session's identity,
and a SHA-256 of everything else) and the Q table (float64). It is written to a temporary file,
then renamed: a kill at any moment leaves the old or the new checkpoint, whole. What is
restored is checked (:func:`check_resumable`): the checksum, and the ranges of its contents
against the session (a finite Q table within the bound its rewards allow, counters and rows
that belong to the episodes done); a bad checkpoint is refused in one line. ``--resume``
continues from it; since every random draw is a function of (seed, episode, step), the
completed session equals an uninterrupted one (docs/reliability.md, "learner killed").
``results.json`` is written once, at the end, the same way; ``ccrl launch`` sums it up
(``launcher/sessions.summarize``).
"""
from __future__ import annotations

import hashlib
import json
import math
import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from ccrl_ros.records import methods
from ccrl_ros.core.selftests import MODE_NAMES
from ccrl_ros.errors import ConfigError

VERSION = 3
"""3: with the checksum (2: without; refused, as every other version)."""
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


def _digest(header: dict[str, Any], q_bytes: bytes) -> str:
    """The checksum of a checkpoint: SHA-256 of its header (without the checksum, as canonical
    JSON) and of the Q table's bytes."""
    body = {k: v for k, v in header.items() if k != 'sha256'}
    h = hashlib.sha256(json.dumps(body, sort_keys=True, default=str).encode())
    h.update(q_bytes)
    return h.hexdigest()


def write(path: str, ckpt: Checkpoint) -> None:
    """Write ``ckpt`` to ``path`` atomically (temporary file + rename)."""
    q_bytes = np.ascontiguousarray(ckpt.q, dtype='<f8').tobytes()
    header = json.loads(json.dumps(ckpt.header(), default=str))   # as read back
    header['sha256'] = _digest(header, q_bytes)
    head = json.dumps(header).encode()
    if os.path.dirname(path):
        os.makedirs(os.path.dirname(path), exist_ok=True)
    tmp = f'{path}.tmp{os.getpid()}'
    # No fsync: against a killed process the page cache is enough (fsync only helps against
    # power loss). Raw bytes, not np.savez: under 1 ms instead of ~4.
    with open(tmp, 'wb') as fh:
        fh.write(MAGIC + len(head).to_bytes(LENGTH_BYTES, 'little') + head)
        fh.write(q_bytes)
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
        if not isinstance(state, dict):
            raise ValueError('its header is not a JSON object')
        if state.get('version') != VERSION:
            raise ConfigError('checkpoint_path', f'{path}: checkpoint version '
                              f'{state.get("version")!r}, expected {VERSION}')
        if state.get('sha256') != _digest(state, blob[end:]):
            raise ConfigError('checkpoint_path', f'{path}: checksum mismatch: the checkpoint '
                              'is damaged (its bytes are not those its writer wrote)')
        q = np.frombuffer(blob[end:], dtype='<f8').astype(np.float64).reshape(
            tuple(state['q_shape']))
        ckpt = Checkpoint(config=dict(state['config']), episode=int(state['episode']),
                          rows=list(state['rows']), total_steps=int(state['total_steps']),
                          elapsed_s=float(state['elapsed_s']),
                          next_request_id=int(state['next_request_id']),
                          budget_left=int(state['budget_left']), q=q,
                          session=state.get('session', ''))
    except ConfigError:
        raise
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as err:
        raise ConfigError('checkpoint_path', f'{path} is not a readable checkpoint '
                          f'({type(err).__name__}: {err})') from None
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
    problem = range_problem(ckpt, config)
    if problem:
        raise ConfigError('checkpoint_path', f'{path}: corrupt checkpoint: {problem}; '
                          'refusing to resume from it (start the session anew)')


def q_bound(config: dict[str, Any], total_steps: int) -> float:
    """The largest |Q| a session of ``config`` can reach after ``total_steps`` backups.

    Each backup is a convex combination (alpha in [0, 1]) of Q and r + gamma Q', so |Q| stays
    within max(|Q0|, R / (1 - gamma)) for gamma < 1, and grows by at most R per backup for
    gamma = 1 (R the largest reward magnitude, Q0 the initial table's)."""
    env, learner = config.get('env', {}), config.get('learner', {})
    rewards = [abs(float(env.get(k, 0.0)))
               for k in ('reward_goal', 'reward_collision', 'reward_step')]
    r = max(rewards)
    q0 = 0.0 if learner.get('q_init', 'zero') == 'zero' else \
        abs(float(learner.get('q_init_scale', 0.0)))
    gamma = float(learner.get('gamma', 0.9))
    bound = max(q0, r / (1.0 - gamma)) if gamma < 1.0 else q0 + r * max(total_steps, 1)
    return bound * (1.0 + 1e-9) + 1e-12


def range_problem(ckpt: Checkpoint, config: dict[str, Any]) -> str:
    """What in ``ckpt`` cannot come from a session of ``config`` ('' if nothing): a Q table
    that is not finite or exceeds :func:`q_bound`, counters and rows out of their ranges."""
    episodes = int(config.get('episodes', 0))
    max_steps = int(config.get('env', {}).get('max_steps', 0))
    q = ckpt.q
    bad = ~np.isfinite(q)
    if bad.any():
        s, a = (int(i) for i in np.argwhere(bad)[0])
        return (f'the Q table holds {int(bad.sum())} values that are not finite numbers '
                f'(first: Q[{s}, {a}] = {q[s, a]})')
    bound = q_bound(config, ckpt.total_steps)
    if q.size and float(np.abs(q).max()) > bound:
        s, a = (int(i) for i in np.argwhere(np.abs(q) == np.abs(q).max())[0])
        return (f"Q[{s}, {a}] = {q[s, a]:g} is beyond the {bound:g} that the session's "
                'rewards and gamma allow')
    if not 0 <= ckpt.episode <= episodes:
        return f"episode {ckpt.episode}, allowed 0 to the session's {episodes}"
    steps = 0
    for i, row in enumerate(ckpt.rows, start=1):
        try:
            n, k = int(row['episode']), int(row['steps'])
            helped, requests = int(row['helped']), int(row['requests'])
            mode = int(row['mode'])
        except (KeyError, TypeError, ValueError):
            return f'row {i} is not an episode record'
        if n != i or not 1 <= k <= max_steps or not 0 <= helped <= k or requests < 0 \
                or not 0 <= mode < len(MODE_NAMES):
            return (f'row {i} (episode {n}, {k} steps, mode {mode}, {helped} helped, '
                    f'{requests} requests) is out of range: episode {i}, steps in [1, '
                    f'{max_steps}], helped in [0, steps], mode in [0, {len(MODE_NAMES) - 1}]')
        steps += k
    if ckpt.total_steps != steps:
        return f'total_steps {ckpt.total_steps}, but its rows add up to {steps}'
    if not (math.isfinite(ckpt.elapsed_s) and ckpt.elapsed_s >= 0):
        return f'elapsed_s {ckpt.elapsed_s}, allowed a finite number >= 0'
    if ckpt.next_request_id < 0:
        return f'next_request_id {ckpt.next_request_id}, allowed an integer >= 0'
    method = config.get('method', {})
    budget = int(method.get('budget', 0))
    if methods.method(str(method.get('method', 'ccrl'))).budgeted:
        if not 0 <= ckpt.budget_left <= budget:
            return f'budget_left {ckpt.budget_left}, allowed 0 to the budget of {budget}'
    elif ckpt.budget_left != -1:
        return f'budget_left {ckpt.budget_left}, allowed -1 (a method without a budget)'
    return ''


def write_results(path: str, doc: dict[str, Any]) -> None:
    """Write a session's results (``LearnerSession.results``) as JSON, atomically."""
    if os.path.dirname(path):
        os.makedirs(os.path.dirname(path), exist_ok=True)
    tmp = path + '.tmp'
    with open(tmp, 'w', encoding='utf-8') as fh:
        json.dump(doc, fh, indent=1, default=str)
    os.replace(tmp, path)
