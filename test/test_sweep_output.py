"""A sweep never loses finished work and never removes what it did not write (issue 21, items
7-12): foreign files in DIR, an unreadable manifest, --resume with nothing to resume, two
sweeps on one DIR, a full disk, a malformed scheduler address, a world file given by path."""
from __future__ import annotations

import json
import os
import re
import resource
import subprocess

import numpy as np
import pyarrow.parquet as pq
import pytest
import yaml

from ccrl_ros.engine import sweep
from ccrl_ros import folder_lock
from ccrl_ros.errors import ConfigError
from ccrl_ros.resources import config_path
from ccrl_ros.cli import sweep as sweep_verb
from ccrl_ros.studies import sweep as sweep_cli
from conftest import PYTHON, REPO

SMALL = {'methods': ['ccrl', 'ia'], 'worlds': ['I'], 'views': ['full'], 'tau': [0.01, 1],
         'lam': 0.05, 'omega': 1, 'psi': 0.3, 'beta': 'paper', 'replications': 2,
         'sessions': 3, 'episodes': 8, 'seed': 7}
"""4 combinations x 6 sessions of 8 episodes: 12 chunks of 2 (reference engine, a second)."""
ENV = dict(os.environ, PYTHONPATH=os.pathsep.join(
    p for p in (REPO, os.environ.get('PYTHONPATH')) if p))


class Stop(Exception):
    """Stands for a crash in the middle of a sweep."""


def plan(**changes) -> sweep.SweepPlan:
    return sweep.parse_sweep({**SMALL, **changes})


def run(out: str, **kwargs) -> sweep.SweepSummary:
    kwargs = {'engine': 'reference', 'chunk': 2, 'progress': False, 'report': False, **kwargs}
    return sweep_cli.run_sweep(kwargs.pop('plan', None) or plan(), out, **kwargs)


def interrupted(out: str, monkeypatch, k: int = 3) -> None:
    """An interrupted sweep in ``out``: its first ``k`` chunks stored."""
    original = sweep._Parts.write
    stored: list[int] = []

    def write(self, index, table, res) -> None:
        if len(stored) >= k:
            raise Stop()
        original(self, index, table, res)
        stored.append(index)

    with monkeypatch.context() as m:
        m.setattr(sweep._Parts, 'write', write)
        with pytest.raises(Stop):
            run(out)
    assert len(stored) == k


def listing(folder: str) -> dict[str, bytes]:
    """Every file under ``folder`` with its bytes."""
    out = {}
    for root, _, files in os.walk(folder):
        for name in files:
            path = os.path.join(root, name)
            with open(path, 'rb') as fh:
                out[os.path.relpath(path, folder)] = fh.read()
    return out


def same_rows(a: str, b: str) -> None:
    assert pq.read_table(os.path.join(a, 'sessions.parquet')).equals(
        pq.read_table(os.path.join(b, 'sessions.parquet')))
    for name in ('sessions.csv',):
        with open(os.path.join(a, name), 'rb') as fa, open(os.path.join(b, name), 'rb') as fb:
            assert fa.read() == fb.read()
    with np.load(os.path.join(a, 'curves.npz')) as ca, np.load(os.path.join(b, 'curves.npz')) \
            as cb:
        for name in ca.files:
            assert np.array_equal(ca[name], cb[name], equal_nan=ca[name].dtype.kind == 'f')


def cli(tmp_path, *args: str, limit: int | None = None, report: bool = False,
        mapping: dict | None = None) -> subprocess.CompletedProcess:
    """``ccrl sweep`` on SMALL (or ``mapping``), chunks of 8, in a process of its own
    (``limit``: the bytes any file may reach, as ``ulimit -f`` sets)."""
    config = tmp_path / 'small.yaml'
    config.write_text(yaml.safe_dump(mapping or SMALL))
    argv = [PYTHON, '-m', 'ccrl_ros.cli', 'sweep', str(config), '--engine', 'reference',
            '--chunk', '8', '--quiet'] + ([] if report else ['--no-report']) + list(args)

    def set_limit() -> None:
        if limit is not None:
            resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    return subprocess.run(argv, capture_output=True, text=True, env=ENV, timeout=600,
                          preexec_fn=set_limit)


# --- 7: never remove what is not ours -------------------------------------------------------

def test_a_users_parts_folder_is_refused_and_kept(tmp_path, monkeypatch, capsys) -> None:
    out = tmp_path / 'o'
    (out / 'parts' / 'sub').mkdir(parents=True)
    (out / 'parts' / 'notes.txt').write_text('mine')
    (out / 'parts' / 'sub' / 'data.csv').write_text('1,2')
    before = listing(str(out))
    for force in (False, True):
        with pytest.raises(ConfigError, match=r'out: .*parts holds parts/notes.txt, parts/sub, '
                           r'which ccrl sweep did not write and never removes'):
            run(str(out), force=force)
        assert listing(str(out)) == before
    config = tmp_path / 's.yaml'
    config.write_text(yaml.safe_dump(SMALL))
    assert sweep_verb.main([str(config), '--out', str(out), '--force', '--quiet',
                           '--engine', 'reference', '--no-report']) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and 'Traceback' not in err and 'notes.txt' in err
    # A file of the user's among the chunks of an interrupted sweep: refused as well.
    mixed = tmp_path / 'mixed'
    interrupted(str(mixed), monkeypatch)
    (mixed / 'parts' / '_curves' / 'plot.png').write_bytes(b'png')
    with pytest.raises(ConfigError, match=r'parts/_curves/plot.png, which ccrl sweep'):
        run(str(mixed), force=True)
    assert (mixed / 'parts' / '_curves' / 'plot.png').exists()
    assert (mixed / 'parts' / 'chunk-000002.parquet').exists()


def test_result_files_not_marked_as_a_sweeps_are_never_overwritten(tmp_path) -> None:
    out = tmp_path / 'o'
    out.mkdir()
    (out / 'sessions.csv').write_text('my,own\n1,2\n')
    for force in (False, True):
        with pytest.raises(ConfigError, match=r'out: .* holds sessions.csv, not marked as a '
                           r"sweep's \(no run.json of ccrl sweep\)"):
            run(str(out), force=force)
    assert (out / 'sessions.csv').read_text() == 'my,own\n1,2\n'
    assert sorted(os.listdir(out)) == ['sessions.csv']
    # The sweep's own results are marked (run.json), so --force replaces them; a parts
    # folder of a finished run is removed file by file, leaving nothing of it.
    mine = tmp_path / 'mine'
    run(str(mine))
    with open(mine / 'run.json', encoding='utf-8') as fh:
        assert json.load(fh)['written_by'] == sweep.store.WRITTEN_BY
    assert not (mine / 'parts').exists()
    with pytest.raises(ConfigError, match=r'already holds sessions.parquet; use --force'):
        run(str(mine))
    assert run(str(mine), force=True).sessions == 24


# --- 8: an unreadable manifest, --resume with nothing to resume -----------------------------

@pytest.mark.parametrize('damage', ['garbage', 'not_a_manifest', 'missing'])
def test_an_unreadable_manifest_keeps_the_chunks_and_offers_force(tmp_path, monkeypatch,
                                                                  damage) -> None:
    whole, out = str(tmp_path / 'whole'), str(tmp_path / 'o')
    run(whole)
    interrupted(out, monkeypatch)
    manifest = os.path.join(out, 'parts', sweep.MANIFEST)
    if damage == 'missing':
        os.remove(manifest)
        what = 'is missing'
    else:
        with open(manifest, 'w', encoding='utf-8') as fh:
            fh.write('{"chunks": 12' if damage == 'garbage' else '{"chunks": 12}')
        what = 'cannot be read'
    before = listing(out)
    for field, resume in (('out', False), ('resume', True)):
        with pytest.raises(ConfigError, match=rf'{field}: .*_manifest.json {what}.*so the 3 '
                           r'finished chunks in .* cannot be checked against this sweep; use '
                           r'--force to start over'):
            run(out, resume=resume)
        assert listing(out) == before
    assert run(out, force=True).chunks_resumed == 0
    same_rows(whole, out)


def test_resume_where_there_is_no_sweep_is_refused(tmp_path, capsys) -> None:
    missing, empty = tmp_path / 'missing', tmp_path / 'empty'
    empty.mkdir()
    with pytest.raises(ConfigError, match=r'resume: .*missing does not exist: no sweep to '
                       r'resume; run without --resume'):
        run(str(missing), resume=True)
    assert not missing.exists()
    with pytest.raises(ConfigError, match=r'resume: .*empty holds no sweep to resume \(no '
                       r'parts/_manifest.json\)'):
        run(str(empty), resume=True)
    assert os.listdir(empty) == []
    with pytest.raises(ConfigError, match=r'resume: --resume continues .* give one of them'):
        run(str(empty), resume=True, force=True)
    assert os.listdir(empty) == []


# --- 9: one sweep per folder ----------------------------------------------------------------

def test_a_second_sweep_on_a_locked_folder_is_refused(tmp_path, monkeypatch, capsys) -> None:
    out = str(tmp_path / 'o')
    interrupted(out, monkeypatch)
    before = listing(out)
    holder = subprocess.Popen(
        [PYTHON, '-c', 'import sys\nfrom ccrl_ros.engine.sweep import sweep_lock\n'
         f'with sweep_lock({out!r}, resume=True):\n'
         '    print("locked", flush=True)\n    sys.stdin.read()\n'],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=ENV)
    assert holder.stdout is not None
    try:
        assert holder.stdout.readline() == 'locked\n'
        with pytest.raises(ConfigError, match=r'out: .* is in use by another ccrl sweep'):
            run(out, resume=True)
        config = tmp_path / 's.yaml'
        config.write_text(yaml.safe_dump(SMALL))
        assert sweep_verb.main([str(config), '--out', out, '--resume', '--quiet', '--engine',
                               'reference', '--no-report']) == 2
        err = capsys.readouterr().err
        assert err.count('\n') == 1 and 'is in use by another ccrl sweep' in err
        assert listing(out) == before
    finally:
        holder.communicate('', timeout=60)
    assert holder.returncode == 0
    assert run(out, resume=True).chunks_resumed == 3
    # The lock is this process's own and re-entrant: the report runs under the same one.
    with sweep.sweep_lock(out):
        with sweep.sweep_lock(out):
            pass
    assert not folder_lock._HELD


# --- 10: a full disk ------------------------------------------------------------------------

def test_a_failed_rewrite_never_deletes_the_good_file_before_it(tmp_path) -> None:
    # errors.writing removed the path itself when given no partial, and the figure writer
    # wrote in place: a failed re-render deleted the previous good figure (review 6).
    import errno

    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    from ccrl_ros.analysis.sweeps import plots
    from ccrl_ros.errors import OutputError, writing
    good = tmp_path / 'fig.png'
    fig = plt.figure()
    assert plots._save(fig, str(good)) == str(good)
    before = good.read_bytes()
    assert before.startswith(b'\x89PNG')

    def full(*_args, **_kwargs):
        with open(tmp_path / 'fig.partial.png', 'wb') as fh:
            fh.write(b'\x89PNG half')
        raise OSError(errno.ENOSPC, 'No space left on device')
    fig.savefig = full  # type: ignore[method-assign]
    with pytest.raises(OutputError, match=r'cannot write .*fig\.png: No space left on device '
                       r'\(the disk is full'):
        plots._save(fig, str(good))
    plt.close(fig)
    assert good.read_bytes() == before and sorted(os.listdir(tmp_path)) == ['fig.png']
    with pytest.raises(OutputError):
        with writing(str(good)):
            raise OSError(errno.EFBIG, 'File too large')
    assert good.read_bytes() == before


def test_a_full_disk_is_one_line_naming_the_file_and_resume_works(tmp_path) -> None:
    mapping = {**SMALL, 'sessions': 20}  # 160 sessions: sessions.csv outgrows a chunk's file
    whole = tmp_path / 'whole'
    done = cli(tmp_path, '--out', str(whole), report=True, mapping=mapping)
    assert done.returncode == 0, done.stderr
    sizes = {name: len(data) for name, data in listing(str(whole)).items()}
    figures = [n for n in sizes if n.endswith('.png')]
    results = max(v for n, v in sizes.items() if not n.endswith('.png'))
    cases = [
        # (file size limit, the file named): a chunk's rows cannot be stored; the sessions
        # files cannot grow to their size; the first figure cannot be written.
        (4096, r'parts/chunk-000000\.parquet'),
        (sizes['sessions.csv'] - 1, r'/sessions\.csv: '),
        (results + 1, r'fig1_advisor_skill_I\.png'),
    ]
    assert sizes['sessions.csv'] - 1 > 4096 and max(sizes[f] for f in figures) > results + 1
    for limit, named in cases:
        out = tmp_path / f'limit{limit}'
        cut = cli(tmp_path, '--out', str(out), limit=limit, report=True, mapping=mapping)
        assert cut.returncode == 2, cut.stderr
        assert cut.stderr.count('\n') == 1 and 'Traceback' not in cut.stderr, cut.stderr
        line = cut.stderr.strip()
        assert line.startswith('ccrl sweep: error: cannot write '), line
        assert f'{out}/' in line and 'File too large' in line, line
        assert re.search(named, line), line
        left = listing(str(out))
        assert not [n for n in left if 'partial' in n], sorted(left)
        if 'fig1' in named:
            assert 'the sweep results are complete: write the report again with ccrl tables' \
                in line
            assert not [n for n in left if n.endswith('.png')]
            same_rows(str(whole), str(out))
            again = subprocess.run([PYTHON, '-m', 'ccrl_ros.cli', 'tables', str(out)],
                                   capture_output=True, text=True, env=ENV, timeout=600)
            assert again.returncode == 0, again.stderr
            assert sorted(listing(str(out))) == sorted(sizes)
            continue
        assert 'the finished chunks are kept: continue with --resume' in line
        assert 'sessions.parquet' not in left
        resumed = cli(tmp_path, '--out', str(out), '--resume', mapping=mapping)
        assert resumed.returncode == 0, resumed.stderr
        same_rows(str(whole), str(out))


# --- 11: a malformed scheduler address ------------------------------------------------------

@pytest.mark.parametrize('address', ['foo:bar:baz', 'tcp://host:notaport', 'tcp://host',
                                     'tcp://host:0', 'tcp://host:70000', 'http://host:8786',
                                     'tcp://host:8786 extra', ''])
def test_a_malformed_scheduler_address_is_refused_before_work(tmp_path, address) -> None:
    out = tmp_path / 'o'
    with pytest.raises(ConfigError, match=r'scheduler: got .*, allowed PROTOCOL://HOST:PORT'):
        run(str(out), scheduler=address)
    assert not out.exists()


@pytest.mark.parametrize('address', ['tcp://127.0.0.1:8786', '127.0.0.1:8786',
                                     'tls://sched.example.org:8786', 'tcp://[::1]:8786',
                                     'ucx://node-1:13337'])
def test_well_formed_scheduler_addresses_pass_the_check(address) -> None:
    sweep.check_scheduler(address)


def test_cli_malformed_scheduler_returns_at_once_without_dask(tmp_path) -> None:
    out = tmp_path / 'o'
    code = ('import sys\nfrom ccrl_ros.cli import sweep\n'
            f'rc = sweep.main({[str(tmp_path / "s.yaml"), "--out", str(out), "--quiet"]!r} '
            '+ ["--scheduler", "foo:bar:baz"])\n'
            'assert "distributed" not in sys.modules, "the Dask client was started"\n'
            'sys.exit(rc)\n')
    (tmp_path / 's.yaml').write_text(yaml.safe_dump(SMALL))
    done = subprocess.run([PYTHON, '-c', code], capture_output=True, text=True, env=ENV,
                          timeout=600)
    assert done.returncode == 2, done.stderr
    assert done.stderr.count('\n') == 1 and "scheduler: got 'foo:bar:baz'" in done.stderr
    assert not out.exists()


# --- 12: a world given by path --------------------------------------------------------------

def test_worlds_given_by_path_name_the_figures_by_their_stem(tmp_path) -> None:
    with open(config_path('worlds', 'world_I.yaml'), encoding='utf-8') as fh:
        text = fh.read()
    for folder in ('a', 'b'):
        (tmp_path / folder).mkdir()
        (tmp_path / folder / 'my world.yaml').write_text(text)
    worlds = [str(tmp_path / 'a' / 'my world.yaml'), 'I', 'b/my world.yaml']
    out = tmp_path / 'o'
    cwd = os.getcwd()
    os.chdir(tmp_path)  # the second path is relative, as a user may give it
    try:
        run(str(out), plan=plan(worlds=worlds, beta=1.3, sessions=2), report=True)
        figures = sorted(n for n in os.listdir(out) if n.endswith('.png'))
        assert not [n for n in listing(str(out)) if os.sep in n]
        assert 'fig1_advisor_skill_I.png' in figures
        tags = sweep_figure_tags(worlds)
        assert tags['I'] == 'I' and tags[worlds[0]] != tags[worlds[2]]
        assert all(t.startswith('my_world-') for w, t in tags.items() if w != 'I')
        for tag in tags.values():
            assert f'fig1_advisor_skill_{tag}.png' in figures
            assert f'fig4_ccrl_assessment_{tag}_full.png' in figures
            assert f'curves_{tag}_full_tau1.png' in figures
        assert len(figures) == 3 * 4
        for name in figures:
            os.remove(out / name)
        tables = subprocess.run([PYTHON, '-m', 'ccrl_ros.cli', 'tables', str(out)],
                                capture_output=True, text=True, env=ENV, timeout=600)
        assert tables.returncode == 0, tables.stderr
        assert sorted(n for n in os.listdir(out) if n.endswith('.png')) == figures
    finally:
        os.chdir(cwd)


def sweep_figure_tags(worlds):
    from ccrl_ros.analysis.sweeps.plots import world_tags
    return world_tags(worlds)


def test_tables_refuses_a_huge_advisor_episodes_before_reading(tmp_path, capsys) -> None:
    from ccrl_ros.cli import tables
    from ccrl_ros.analysis.sweeps.plots import MAX_ADVISOR_EPISODES
    # No sweep in the folder: the option is checked first, before any reading.
    for bad in (0, MAX_ADVISOR_EPISODES + 1, 1_000_000_000):
        assert tables.main([str(tmp_path), '--advisor-episodes', str(bad)]) == 2
        err = capsys.readouterr().err
        assert err == (f'ccrl tables: error: advisor-episodes: got {bad}, allowed an integer '
                       f'in [1, {MAX_ADVISOR_EPISODES}]\n')
    assert tables.main([str(tmp_path), '--w1', 'nan']) == 2
    assert 'w1: got nan, allowed a number in [0, 1]' in capsys.readouterr().err
    assert tables.main([str(tmp_path)]) == 2
    assert 'results: no sessions.parquet at' in capsys.readouterr().err
