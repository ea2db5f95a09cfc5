"""A learner checkpoint is checked before it is restored (#21, 18).

A real mid-session checkpoint (the learner's session driven through the core, as in
test_learner_session) is written with the project's own writer, then spoilt: NaN or a value
beyond the rewards' bound in the Q table, counters and rows out of range, a byte flipped on
disk, an older version. ``checkpoint.check_resumable`` (what the learner node runs on
``--resume``) and ``ccrl launch --resume`` (before it starts any node) refuse each in one line
naming the checkpoint and what is wrong; the untouched checkpoint still resumes.
"""
from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pytest
import yaml

from ccrl_ros.core import checkpoint
from ccrl_ros.errors import ConfigError

REPO = str(Path(__file__).resolve().parents[1])


@pytest.fixture(scope='module')
def saved(tmp_path_factory) -> dict[str, Any]:
    """A checkpoint after episode 25 of a CCRL session, and the session's config."""
    from test_learner_session import CASES, start
    cfg = CASES['ccrl']
    wire, session = start(cfg)
    wire.run(session, until_episode=25)
    path = tmp_path_factory.mktemp('ckpt') / 'checkpoint.bin'
    checkpoint.write(str(path), session.checkpoint())
    return {'path': path, 'cfg': cfg, 'shape': session.core.q.shape}


def spoilt(saved: dict[str, Any], tmp_path: Path, change: Callable[[Any], None]) -> str:
    """A copy of the checkpoint read, changed by ``change`` and written again with the
    project's own writer (its checksum then matches: only the range checks can tell)."""
    ckpt = checkpoint.read(str(saved['path']))
    ckpt.q = ckpt.q.copy()
    change(ckpt)
    path = str(tmp_path / 'checkpoint.bin')
    checkpoint.write(path, ckpt)
    return path


def refused(saved: dict[str, Any], path: str) -> str:
    with pytest.raises(ConfigError) as err:
        checkpoint.check_resumable(checkpoint.read(path), saved['cfg'].to_mapping(),
                                   saved['shape'], path)
    text = str(err.value)
    assert text.startswith(f'checkpoint_path: {path}') and '\n' not in text, text
    return text


def test_the_untouched_checkpoint_is_accepted(saved):
    ckpt = checkpoint.read(str(saved['path']))
    checkpoint.check_resumable(ckpt, saved['cfg'].to_mapping(), saved['shape'],
                               str(saved['path']))
    assert ckpt.episode == 25 and np.isfinite(ckpt.q).all()
    assert 0 < np.abs(ckpt.q).max() <= checkpoint.q_bound(saved['cfg'].to_mapping(),
                                                          ckpt.total_steps)


def _set_q(value: float) -> Callable[[Any], None]:
    def change(c: Any) -> None:
        c.q[c.q.shape[0] // 2, 3] = value
    return change


def _set(name: str, value: Any) -> Callable[[Any], None]:
    return lambda c: setattr(c, name, value)


def _row(key: str, value: Any) -> Callable[[Any], None]:
    def change(c: Any) -> None:
        c.rows = [dict(r) for r in c.rows]
        c.rows[4][key] = value
    return change


@pytest.mark.parametrize('change, finding', [
    (_set_q(float('nan')), r'1 values that are not finite numbers \(first: Q\[\d+, 3\] = nan'),
    (_set_q(float('-inf')), 'not finite numbers'),
    (_set_q(1e6), r"= 1e\+06 is beyond the 15 that the session's rewards and gamma allow"),
    (_set('total_steps', 7), 'total_steps 7, but its rows add up to'),
    (_set('elapsed_s', float('nan')), 'elapsed_s nan, allowed a finite number >= 0'),
    (_set('budget_left', 5), r'budget_left 5, allowed -1 \(a method without a budget\)'),
    (_set('next_request_id', -3), 'next_request_id -3'),
    (_row('steps', 0), r'row 5 \(episode 5, 0 steps.*is out of range'),
    (_row('mode', 9), r'row 5 .*mode 9.*mode in \[0, 4\]'),
    (_row('episode', 2), r'row 5 \(episode 2'),
    (_row('steps', 'many'), 'row 5 is not an episode record'),
], ids=['nan', 'inf', 'beyond-bound', 'total-steps', 'elapsed', 'budget', 'request-id',
        'row-steps', 'row-mode', 'row-episode', 'row-type'])
def test_a_checkpoint_out_of_range_is_refused_in_one_line(saved, tmp_path, change, finding):
    import re
    text = refused(saved, spoilt(saved, tmp_path, change))
    assert 'corrupt checkpoint' in text and re.search(finding, text), text


def test_a_byte_changed_on_disk_fails_the_checksum(saved, tmp_path):
    for where in (-5, 200):        # in the Q table; in the header's JSON
        path = tmp_path / f'flip{where}.bin'
        data = bytearray(saved['path'].read_bytes())
        i = where if where > 0 else len(data) + where
        if where > 0:   # a digit of a number in the header, still valid JSON
            i = next(k for k in range(where, len(data)) if chr(data[k]).isdigit())
            data[i] = ord('7') if data[i] != ord('7') else ord('3')
        else:
            data[i] ^= 0x40
        path.write_bytes(bytes(data))
        with pytest.raises(ConfigError, match='checksum mismatch: the checkpoint is damaged'):
            checkpoint.read(str(path))


def test_an_older_checkpoint_version_is_refused(saved, tmp_path):
    path = tmp_path / 'old.bin'
    blob = saved['path'].read_bytes()
    path.write_bytes(blob.replace(b'"version": 3', b'"version": 2', 1))
    with pytest.raises(ConfigError, match='checkpoint version 2, expected 3'):
        checkpoint.read(str(path))


def resumable_folder(saved: dict[str, Any], tmp_path: Path) -> Path:
    """A ccrl launch session folder (system.yaml) holding the untouched checkpoint."""
    from ccrl_ros.launcher.system import load_system, session_system
    folder = tmp_path / 'session'
    folder.mkdir()
    system = load_system(None, {})
    system_doc = session_system(system.__class__(**{**system.__dict__,
                                                   'session': saved['cfg']}),
                                saved['cfg'], str(tmp_path))
    (folder / 'system.yaml').write_text(yaml.safe_dump(system_doc, sort_keys=False))
    shutil.copy(saved['path'], folder / 'checkpoint.bin')
    return folder


def launch(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'ccrl_ros.cli', 'launch', *args], cwd=REPO,
                          capture_output=True, text=True, timeout=120, env=env)


NAN_LINE = 'corrupt checkpoint: the Q table holds 1 values that are not finite'


def test_ccrl_launch_check_resume_refuses_a_corrupt_checkpoint(saved, tmp_path):
    # --check went its own way: it said ok for this checkpoint (review 5); no ROS needed.
    folder = resumable_folder(saved, tmp_path)
    ok = launch('--check', '--resume', str(folder))
    assert ok.returncode == 0 and ': ok (1 session(s)' in ok.stdout, ok.stderr
    spoilt(saved, folder, _set_q(float('nan')))
    out = launch('--check', '--resume', str(folder))
    assert out.returncode == 2, out.stdout + out.stderr
    (line,) = out.stderr.strip().splitlines()
    assert line.startswith(f'ccrl launch: error: resume: {folder}/checkpoint.bin: '
                           f'{NAN_LINE}'), line
    assert sorted(p.name for p in folder.iterdir()) == ['checkpoint.bin', 'system.yaml']


@pytest.mark.ros
def test_ccrl_launch_resume_refuses_a_corrupt_checkpoint_before_any_node(saved, tmp_path,
                                                                         ros_env):
    from ccrl_ros.launcher.system import load_system
    folder = resumable_folder(saved, tmp_path)
    from ccrl_ros.launcher.system import check_checkpoints
    check_checkpoints(load_system(str(folder / 'system.yaml'), {}), str(folder))   # accepted
    spoilt(saved, folder, _set_q(float('nan')))
    out = launch('--resume', str(folder), '--domain-id', ros_env['ROS_DOMAIN_ID'], env=ros_env)
    assert out.returncode == 2, out.stdout + out.stderr
    (line,) = out.stderr.strip().splitlines()
    assert line.startswith(f'ccrl launch: error: resume: {folder}/checkpoint.bin: corrupt '
                           'checkpoint: the Q table holds 1 values that are not finite'), line
    assert not (folder / 'logs').exists(), 'no node was started'
