"""Sweep results on disk: the sessions files, the learning curves, run.json and DIR/parts.

:class:`_ResultWriter` streams the rows, in task order, to ``sessions.parquet`` and
``sessions.csv`` under temporary names; :class:`_Parts` keeps every finished chunk in
``DIR/parts`` (what ``--resume`` reads back); :class:`_Assembler` appends chunks in order as they
arrive; :func:`prepare_parts` checks the output directory and the manifest. Layout and
guarantees: ``docs/sweeps.md``.

What the sweep writes is marked (``DIR/parts/_manifest.json``, ``DIR/run.json``) and named
(``chunk-NNNNNN.*``): it removes only such files, and refuses a DIR holding others where it
would write (:func:`prepare_parts`). :func:`sweep_lock` keeps two sweeps out of one DIR; a
file that cannot be written (a full disk) is an :class:`~ccrl_ros.errors.OutputError` naming
it, its partial files removed and the finished chunks kept for ``--resume``.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import re
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, Iterator, Mapping, Sequence

import numpy as np

from ccrl_ros.core import measures as core_measures
from ccrl_ros.engine.sweep.plan import (ADVISOR_COLUMNS, COMBO_COLUMNS, SweepPlan, plan_chunks,
                                        session_columns, sessions_per_batch, world_digest)
from ccrl_ros.errors import ConfigError, OutputError
from ccrl_ros.errors import writing as errors_writing
from ccrl_ros.folder_lock import folder_lock

# --- writing ---------------------------------------------------------------------------------

PARTS_DIR = 'parts'
PARTS_FORMAT = 1
"""Version of the DIR/parts layout; a resume refuses parts of another format."""
ROW_GROUP_ROWS = 1 << 17
"""Rows per row group of sessions.parquet (small chunks are coalesced: fewer, larger row
groups read faster)."""
MANIFEST = '_manifest.json'
WRITTEN_BY = 'ccrl_ros sweep'
"""The mark in DIR/parts/_manifest.json and DIR/run.json: this program wrote the folder."""
RESULT_FILES = ('sessions.parquet', 'sessions.csv', 'curves.npz')
"""The result files a finished sweep leaves in DIR (removed by --force, when marked ours)."""
RESUME_HINT = 'the finished chunks are kept: continue with --resume once there is room'
_ROWS_NAME = re.compile(r'\.?chunk-[0-9]{6}\.parquet(\.partial)?')
_CURVES_NAME = re.compile(r'\.?chunk-[0-9]{6}\.npz(\.partial)?')
"""A chunk's file, or its temporary name, in DIR/parts and in DIR/parts/_curves."""


def _remove_quietly(path: str) -> None:
    try:
        os.remove(path)
    except OSError:
        pass


@contextmanager
def writing(path: str, partial: str | None = None, hint: str = RESUME_HINT) -> Iterator[None]:
    """:func:`ccrl_ros.errors.writing`, by default with the hint that the chunks are kept."""
    with errors_writing(path, partial, hint):
        yield


def plan_fingerprint(plan: SweepPlan) -> str:
    """What a chunk's rows depend on: the resolved sweep (without its description) and the
    content of its worlds. A resumed sweep must have the same fingerprint."""
    sweep_doc = {k: v for k, v in plan.mapping.items() if k != 'description'}
    worlds = sorted({c.world for c in plan.combinations})
    doc = {'format': PARTS_FORMAT, 'sweep': sweep_doc,
           'worlds': {w: world_digest(w) for w in worlds}}
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


@dataclass
class ChunkResult:
    """The rows and the learning-curve sums of one chunk (what a worker sends back)."""

    start: int
    stop: int
    combo: np.ndarray
    """int64 [n]: combination index of each session."""
    replication: np.ndarray
    session: np.ndarray
    seed: np.ndarray
    """int64 [n]: the session seeds."""
    measures: dict[str, np.ndarray]
    """The stored measures (``core.measures.stored``, :func:`.run.batch_measures`) and
    :data:`ADVISOR_COLUMNS` (:func:`.run.advisor_details`)."""
    first_combo: int
    """The combinations of the chunk are first_combo .. first_combo + k - 1."""
    counts: np.ndarray
    """int64 [k]: sessions of each of those combinations in the chunk."""
    steps: np.ndarray
    """int64 [k, E]: per combination, the sum over its sessions of the steps per episode."""
    helped: np.ndarray
    """int64 [k, E]: the same for the helped steps."""
    reached: np.ndarray
    """int64 [k, E]: the same for the episodes that reached the goal."""
    agent_steps: int


def _schema():
    """The sessions files' schema: :func:`session_columns`, each measure typed by its dtype."""
    import pyarrow as pa
    f64, i32 = pa.float64(), pa.int32()
    types = {'method': pa.string(), 'world': pa.string(), 'view': pa.string(), 'tau': f64,
             'lam': f64, 'omega': f64, 'psi': f64, 'beta': f64, 'variant': pa.string(),
             'advisor': pa.string(), 'replication': i32, 'session': i32, 'seed': pa.int64()}
    # A measure's dtype (core.measures.DTYPES) -> its Arrow type.
    arrow = {'bool': pa.bool_(), 'int32': i32}
    types.update({m.name: arrow[m.dtype] for m in core_measures.stored()})
    types.update({name: pa.bool_() for name in ADVISOR_COLUMNS if name.startswith('refused')})
    return pa.schema([(name, types.get(name, i32)) for name in session_columns()])


class _ResultWriter:
    """Streams session rows, in order, to Parquet and CSV under temporary names; renamed on
    close(commit=True), removed on close(commit=False)."""

    def __init__(self, out_dir: str, plan: SweepPlan) -> None:
        import pyarrow.csv as pacsv
        import pyarrow.parquet as pq
        self.out_dir = out_dir
        self.schema = _schema()
        self.plan = plan
        self.paths = {ext: os.path.join(out_dir, f'sessions.{ext}') for ext in ('parquet', 'csv')}
        self.tmp = {ext: os.path.join(out_dir, f'.sessions.{ext}.partial') for ext in self.paths}
        self.parquet: Any = None
        self.csv: Any = None
        self.csv_file: Any = None
        with writing(self.paths['parquet'], self.tmp['parquet']):
            self.parquet = pq.ParquetWriter(self.tmp['parquet'], self.schema,
                                            compression='zstd')
        # Unquoted CSV reads best; quote only if a world path or a label would need it.
        needs_quotes = any(any(ch in text for ch in ',"\n\r') for c in plan.combinations
                           for text in (c.world, c.variant or '', c.advisor or ''))
        # pyarrow always quotes the header, so it is written here and the rows appended.
        try:
            with writing(self.paths['csv'], self.tmp['csv']):
                self.csv_file = open(self.tmp['csv'], 'wb')
                self.csv_file.write((','.join(self.schema.names) + '\n').encode())
                self.csv = pacsv.CSVWriter(
                    self.csv_file, self.schema, write_options=pacsv.WriteOptions(
                        include_header=False,
                        quoting_style='needed' if needs_quotes else 'none'))
        except OutputError:
            self.close(commit=False)
            raise
        self.pending: list[Any] = []
        self.pending_rows = 0
        # The combination columns once per combination (None: null), taken per row.
        import pyarrow as pa
        self.combo_cols = {name: pa.array([getattr(c, name) for c in plan.combinations],
                                          type=self.schema.field(name).type)
                           for name in COMBO_COLUMNS}

    def table(self, res: ChunkResult):
        """The rows of a chunk as an Arrow table of :func:`session_columns`."""
        import pyarrow as pa
        columns: dict[str, Any] = {}
        index = pa.array(res.combo, type=pa.int64())
        for name in COMBO_COLUMNS:
            columns[name] = self.combo_cols[name].take(index)
        columns['replication'] = res.replication.astype(np.int32)
        columns['session'] = res.session.astype(np.int32)
        columns['seed'] = res.seed.astype(np.int64)
        for name, values in res.measures.items():
            if name in ADVISOR_COLUMNS:
                # -1: empty (the session has one advisor): a null in Parquet, '' in CSV.
                columns[name] = pa.array(values == 1 if name.startswith('refused') else values,
                                         mask=values < 0, type=self.schema.field(name).type)
            else:
                columns[name] = values
        return pa.table(columns, schema=self.schema)

    def write(self, table) -> None:
        """Append the next rows (CSV at once, Parquet in row groups of ROW_GROUP_ROWS)."""
        with writing(self.paths['csv'], self.tmp['csv']):
            self.csv.write_table(table)
        self.pending.append(table)
        self.pending_rows += table.num_rows
        if self.pending_rows >= ROW_GROUP_ROWS:
            self._flush()

    def _flush(self) -> None:
        import pyarrow as pa
        if self.pending:
            with writing(self.paths['parquet'], self.tmp['parquet']):
                self.parquet.write_table(pa.concat_tables(self.pending),
                                         row_group_size=max(self.pending_rows, 1))
        self.pending, self.pending_rows = [], 0

    def close(self, commit: bool) -> None:
        """Rename the files into place (``commit``), or remove them: never raises then, so
        the error that stopped the sweep is the one reported."""
        if not commit:
            for closer in (self.parquet, self.csv, self.csv_file):
                try:
                    if closer is not None:
                        closer.close()
                except Exception:  # noqa: BLE001 (a full disk fails the close too; removed)
                    pass
            for tmp in self.tmp.values():
                _remove_quietly(tmp)
            return
        try:
            self._flush()
            with writing(self.paths['parquet'], self.tmp['parquet']):
                self.parquet.close()
            with writing(self.paths['csv'], self.tmp['csv']):
                self.csv.close()
                self.csv_file.close()
        except OutputError:
            self.close(commit=False)
            raise
        for ext, tmp in self.tmp.items():
            os.replace(tmp, self.paths[ext])


class _Parts:
    """DIR/parts: every finished chunk as ``chunk-NNNNNN.parquet`` (its rows) and
    ``_curves/chunk-NNNNNN.npz`` (its curve sums), both written under a temporary name and
    renamed, the Parquet file last: a chunk is finished when both exist and read back.
    ``_manifest.json`` says which sweep, chunk size and engine the parts belong to, and marks
    the folder as this program's. Names starting with ``_`` or ``.`` are skipped by pyarrow,
    so DIR/parts is a Parquet dataset. Only these names are ever removed."""

    def __init__(self, out_dir: str) -> None:
        self.dir = os.path.join(out_dir, PARTS_DIR)
        self.curves_dir = os.path.join(self.dir, '_curves')
        self.manifest_path = os.path.join(self.dir, MANIFEST)

    def path(self, index: int, ext: str) -> str:
        folder = self.curves_dir if ext == 'npz' else self.dir
        return os.path.join(folder, f'chunk-{index:06d}.{ext}')

    def read_manifest(self) -> dict[str, Any] | None:
        """The manifest; None when there is none; ConfigError when it cannot be read."""
        if not os.path.lexists(self.manifest_path):
            return None
        try:
            with open(self.manifest_path, encoding='utf-8') as fh:
                data = json.load(fh)
        except (OSError, ValueError) as err:
            raise ConfigError('manifest', str(err).split('\n')[0] or type(err).__name__)
        if not isinstance(data, dict) or not {'format', 'fingerprint'} <= set(data):
            raise ConfigError('manifest', 'not the manifest of a sweep')
        return data

    def chunk_files(self) -> int:
        """How many finished chunks' rows DIR/parts holds (whatever their manifest)."""
        if not os.path.isdir(self.dir):
            return 0
        return len([n for n in os.listdir(self.dir)
                    if n.startswith('chunk-') and n.endswith('.parquet')])

    def foreign(self) -> list[str]:
        """What DIR/parts holds that this program does not write (it is never removed)."""
        if not os.path.lexists(self.dir):
            return []
        if os.path.islink(self.dir) or not os.path.isdir(self.dir):
            return [self.dir]

        def ours(folder: str, name: str, pattern: re.Pattern) -> bool:
            path = os.path.join(folder, name)
            return (os.path.isfile(path) and not os.path.islink(path)
                    and (pattern.fullmatch(name) is not None
                         or (folder == self.dir and name in (MANIFEST, MANIFEST + '.partial'))))
        out = []
        for name in sorted(os.listdir(self.dir)):
            path = os.path.join(self.dir, name)
            if name == '_curves' and os.path.isdir(path) and not os.path.islink(path):
                out += [os.path.join(path, n) for n in sorted(os.listdir(path))
                        if not ours(path, n, _CURVES_NAME)]
            elif not ours(self.dir, name, _ROWS_NAME):
                out.append(path)
        return out

    def clear(self) -> None:
        """Remove this program's files from DIR/parts (and the folders, once empty)."""
        if not os.path.isdir(self.dir) or os.path.islink(self.dir):
            return
        if os.path.isdir(self.curves_dir) and not os.path.islink(self.curves_dir):
            for name in os.listdir(self.curves_dir):
                if _CURVES_NAME.fullmatch(name):
                    _remove_quietly(os.path.join(self.curves_dir, name))
        for name in os.listdir(self.dir):
            if _ROWS_NAME.fullmatch(name) or name in (MANIFEST, MANIFEST + '.partial'):
                _remove_quietly(os.path.join(self.dir, name))
        for folder in (self.curves_dir, self.dir):
            try:
                os.rmdir(folder)
            except OSError:
                pass  # not empty: something else was put there, and it stays

    def start(self, manifest: Mapping[str, Any]) -> None:
        """A fresh, empty parts directory with ``manifest``."""
        self.clear()
        os.makedirs(self.curves_dir, exist_ok=True)
        tmp = self.manifest_path + '.partial'
        with writing(self.manifest_path, tmp):
            with open(tmp, 'w', encoding='utf-8') as fh:
                json.dump({**manifest, 'written_by': WRITTEN_BY}, fh, indent=2)
                fh.write('\n')
            os.replace(tmp, self.manifest_path)

    def finished(self, bounds: Sequence[tuple[int, int]]) -> set[int]:
        """The chunks whose two files exist and are intact (the others are recomputed)."""
        import pyarrow.parquet as pq
        if not os.path.isdir(self.curves_dir):
            return set()
        tables, curves = set(os.listdir(self.dir)), set(os.listdir(self.curves_dir))
        done: set[int] = set()
        for i, (a, b) in enumerate(bounds):
            name = f'chunk-{i:06d}'
            if name + '.parquet' not in tables or name + '.npz' not in curves:
                continue
            try:
                rows = pq.read_metadata(self.path(i, 'parquet')).num_rows
                with np.load(self.path(i, 'npz')) as npz:
                    span = (int(npz['start']), int(npz['stop']))
            except Exception:  # noqa: BLE001 (any unreadable part is simply redone)
                continue
            if rows == b - a and span == (a, b):
                done.add(i)
        return done

    def write(self, index: int, table, res: ChunkResult) -> None:
        import pyarrow.parquet as pq
        npz, parquet = self.path(index, 'npz'), self.path(index, 'parquet')
        # Hidden temporary names: never taken for a part, nor read as one by pyarrow.
        tmp_npz, tmp_parquet = (os.path.join(os.path.dirname(p), '.' + os.path.basename(p)
                                             + '.partial') for p in (npz, parquet))
        with writing(npz, tmp_npz):
            with open(tmp_npz, 'wb') as fh:
                np.savez(fh, start=res.start, stop=res.stop, first_combo=res.first_combo,
                         counts=res.counts, steps=res.steps, helped=res.helped,
                         reached=res.reached, agent_steps=res.agent_steps)
            os.replace(tmp_npz, npz)
        with writing(parquet, tmp_parquet):
            pq.write_table(table, tmp_parquet, compression='zstd')
            os.replace(tmp_parquet, parquet)

    def read_rows(self, index: int, schema):
        import pyarrow.parquet as pq
        return pq.read_table(self.path(index, 'parquet'), schema=schema)

    def read_curves(self, index: int) -> dict[str, Any]:
        with np.load(self.path(index, 'npz')) as npz:
            return {name: npz[name] for name in npz.files}

    def remove(self) -> None:
        self.clear()


class _Assembler:
    """Collects finished chunks in any order: adds their curve sums at once and appends their
    rows to the result files as soon as every earlier chunk is there (rows stay in task order;
    a chunk that arrives early waits in DIR/parts, not in memory)."""

    def __init__(self, plan: SweepPlan, writer: _ResultWriter, parts: _Parts) -> None:
        self.writer, self.parts = writer, parts
        shape = (len(plan.combinations), plan.episodes)
        self.sums = {k: np.zeros(shape, dtype=np.int64) for k in ('steps', 'helped', 'reached')}
        self.counts = np.zeros(shape[0], dtype=np.int64)
        self.agent_steps = 0
        self.ready: set[int] = set()
        self.next = 0

    def add(self, index: int, curves: Mapping[str, Any], table=None) -> None:
        first = int(curves['first_combo'])
        k = len(curves['counts'])
        for name, total in self.sums.items():
            total[first:first + k] += curves[name]
        self.counts[first:first + k] += curves['counts']
        self.agent_steps += int(curves['agent_steps'])
        self.ready.add(index)
        while self.next in self.ready:
            if index == self.next and table is not None:
                rows = table
            else:
                rows = self.parts.read_rows(self.next, self.writer.schema)
            self.writer.write(rows)
            self.ready.discard(self.next)
            self.next += 1


def _write_curves(path: str, plan: SweepPlan, sums: Mapping[str, np.ndarray],
                  counts: np.ndarray) -> None:
    """Mean learning curves per combination, with NaN for the parameters a method lacks."""
    tmp = path + '.partial.npz'
    with writing(path, tmp):
        _save_curves(tmp, plan, sums, counts)
        os.replace(tmp, path)


def _save_curves(tmp: str, plan: SweepPlan, sums: Mapping[str, np.ndarray],
                 counts: np.ndarray) -> None:
    combos = plan.combinations
    n = np.maximum(counts, 1)[:, None]

    def num(name: str) -> np.ndarray:
        return np.array([math.nan if getattr(c, name) is None else getattr(c, name)
                         for c in combos], dtype=np.float64)

    np.savez_compressed(
        tmp,
        method=np.array([c.method for c in combos]), world=np.array([c.world for c in combos]),
        variant=np.array([c.variant or '' for c in combos]),
        advisor=np.array([c.advisor or '' for c in combos]),
        view=np.array([c.view or '' for c in combos]),
        tau=num('tau'), lam=num('lam'), omega=num('omega'), psi=num('psi'), beta=num('beta'),
        sessions=counts.astype(np.int64),
        steps_mean=sums['steps'] / n, helped_mean=sums['helped'] / n,
        reached_mean=sums['reached'] / n)


@dataclass
class SweepSummary:
    """What a sweep did, as written to run.json."""

    out_dir: str
    engine: str
    combinations: int
    sessions: int
    agent_steps: int
    run_seconds: float
    report_seconds: float = 0.0
    chunks: int = 0
    chunk_size: int = 0
    chunks_resumed: int = 0
    """Chunks found finished in DIR/parts and not run again (--resume)."""
    computed_steps: int = 0
    """Agent steps computed by this run (agent_steps less those of the resumed chunks)."""
    scheduler: str = ''
    """The Dask scheduler's address; empty for the local path."""

    @property
    def steps_per_second(self) -> float:
        return self.computed_steps / self.run_seconds if self.run_seconds > 0 else math.nan


def check_out_dir(out_dir: str, resume: bool, force: bool) -> None:
    """The refusals that need no look inside DIR (before it is created or locked)."""
    if resume and force:
        raise ConfigError('resume', '--resume continues an interrupted sweep, --force starts '
                          'it over: give one of them')
    if os.path.exists(out_dir) and not os.path.isdir(out_dir):
        raise ConfigError('out', f'{out_dir} exists and is not a directory')
    if resume and not os.path.isdir(out_dir):
        raise ConfigError('resume', f'{out_dir} does not exist: no sweep to resume; run '
                          'without --resume to start it')


@contextmanager
def sweep_lock(out_dir: str, resume: bool = False, force: bool = False) -> Iterator[None]:
    """Hold DIR for one sweep: create it and take its :func:`~ccrl_ros.folder_lock.folder_lock`
    (released by the system if the process dies); a second sweep on DIR is refused in one
    line. Re-entrant in one process (``ccrl sweep`` holds it over the sweep and its
    report)."""
    check_out_dir(out_dir, resume, force)
    with writing(out_dir, hint='give another --out'):
        os.makedirs(out_dir, exist_ok=True)
    with folder_lock(out_dir, 'out', "is in use by another ccrl sweep (it holds the folder's "
                     'lock): wait for it to end, or give another --out'):
        yield


def _run_info(out_dir: str) -> dict[str, Any] | None:
    """DIR/run.json when it is a sweep's (None: missing, unreadable or someone else's)."""
    try:
        with open(os.path.join(out_dir, 'run.json'), encoding='utf-8') as fh:
            data = json.load(fh)
    except (OSError, ValueError):
        return None
    if isinstance(data, dict) and {'sweep', 'engine', 'sessions'} <= set(data):
        return data
    return None


def prepare_parts(plan: SweepPlan, out_dir: str, engine: str, chunk: int | None,
                  resume: bool, force: bool) -> tuple[_Parts, int]:
    """Check the output directory and open the parts store; it and the chunk size.

    Refused, each in one line: a DIR/parts holding what this program did not write (even
    with --force), result files not marked as a sweep's, a finished sweep without --force,
    an unreadable manifest or an interrupted sweep without --resume or --force, --resume
    where there is nothing to resume, and a resume of another sweep, chunk size or engine."""
    check_out_dir(out_dir, resume, force)
    with writing(out_dir, hint='give another --out'):
        os.makedirs(out_dir, exist_ok=True)
    parts = _Parts(out_dir)
    foreign = parts.foreign()
    if foreign:
        names = ', '.join(os.path.relpath(f, out_dir) for f in foreign[:3])
        more = f' and {len(foreign) - 3} more' if len(foreign) > 3 else ''
        raise ConfigError('out', f'{parts.dir} holds {names}{more}, which ccrl sweep did not '
                          'write and never removes: move them away or give another --out')
    results = [n for n in RESULT_FILES if os.path.lexists(os.path.join(out_dir, n))]
    try:
        old = parts.read_manifest()
        bad = ''
    except ConfigError as err:
        old, bad = None, f'cannot be read ({err.reason})'
    if old is None and not bad and parts.chunk_files():
        bad = 'is missing'
    if results and _run_info(out_dir) is None and old is None:
        raise ConfigError('out', f'{out_dir} holds {", ".join(results)}, not marked as a '
                          "sweep's (no run.json of ccrl sweep) and never removed: move them "
                          'away or give another --out')
    if 'sessions.parquet' in results and not force:
        if resume:
            raise ConfigError('resume', f'{out_dir} already holds a finished sweep '
                              '(sessions.parquet), nothing to resume; use --force to run it '
                              'again')
        raise ConfigError('out', f'{out_dir} already holds sessions.parquet; use --force to '
                          'overwrite it')
    if bad and not force:
        raise ConfigError('resume' if resume else 'out', f'{parts.manifest_path} {bad}, so '
                          f'the {parts.chunk_files()} finished chunks in {parts.dir} cannot be '
                          'checked against this sweep; use --force to start over (it removes '
                          'them)')
    if resume and old is None:
        raise ConfigError('resume', f'{out_dir} holds no sweep to resume (no '
                          f'{PARTS_DIR}/{MANIFEST}); run without --resume to start it')
    if force:
        # Starting over: an interrupted forced run must not leave the old result looking
        # complete next to the new run's parts.
        for name in results:
            os.remove(os.path.join(out_dir, name))
        old = None
    if old is not None and not resume:
        done = parts.chunk_files()
        if done:
            raise ConfigError('out', f'{out_dir} holds an interrupted sweep ({done} of '
                              f'{old.get("chunks", "?")} chunks finished); use --resume to '
                              'continue it or --force to start over')
        old = None  # stopped before its first chunk: nothing to keep
    size = chunk or (old or {}).get('chunk') or sessions_per_batch(
        plan.episodes, 4096 if engine in ('numba', 'fast') else 32)
    manifest = {'format': PARTS_FORMAT, 'fingerprint': plan_fingerprint(plan), 'chunk': size,
                'chunks': len(plan_chunks(plan, size)), 'sessions': plan.n_sessions,
                'engine': engine, 'columns': list(session_columns())}
    if old is not None:
        for key, what in (('format', 'the parts format'), ('fingerprint', 'the sweep'),
                          ('chunk', 'the chunk size'), ('engine', 'the engine'),
                          ('columns', "the sessions files' columns (the measure table)")):
            # A manifest of before 'columns' was recorded: its parts have the columns of
            # the table of then, which are this version's.
            if (key in old or key != 'columns') and old.get(key) != manifest[key]:
                mine = f' ({manifest[key]})' if key in ('chunk', 'engine') else ''
                theirs = f' ({old.get(key)})' if key in ('chunk', 'engine') else ''
                raise ConfigError('resume', f'{what}{mine} differs from the interrupted '
                                  f"run's{theirs} in {parts.dir}; use --force to start over")
    else:
        parts.start(manifest)
    return parts, size


def _write_run_json(plan: SweepPlan, summary: SweepSummary) -> None:
    info = {
        'sweep': plan.mapping, 'source': plan.source, 'engine': summary.engine,
        'combinations': summary.combinations, 'sessions': summary.sessions,
        'agent_steps': summary.agent_steps, 'run_seconds': round(summary.run_seconds, 3),
        'steps_per_second': round(summary.steps_per_second),
        'report_seconds': round(summary.report_seconds, 3),
        'chunks': summary.chunks, 'chunk_size': summary.chunk_size,
        'chunks_resumed': summary.chunks_resumed, 'scheduler': summary.scheduler,
        'written_by': WRITTEN_BY,
    }
    path = os.path.join(summary.out_dir, 'run.json')
    with writing(path, path + '.partial', hint='the sessions files are complete'):
        with open(path + '.partial', 'w', encoding='utf-8') as fh:
            json.dump(info, fh, indent=2)
            fh.write('\n')
        os.replace(path + '.partial', path)


# --- reading ---------------------------------------------------------------------------------

def read_results(out_dir: str, columns: Sequence[str] | None = None):
    """A finished sweep's sessions (a pandas DataFrame of ``columns``, default all, in task
    order) and its run.json; ConfigError (one line) when DIR holds no finished sweep."""
    import pyarrow.parquet as pq
    path = os.path.join(out_dir, 'sessions.parquet')
    if not os.path.exists(path):
        hint = (' (an interrupted sweep: continue it with --resume)'
                if os.path.isdir(os.path.join(out_dir, PARTS_DIR)) else '')
        raise ConfigError('results', f'no sessions.parquet in {out_dir}{hint}; run `ccrl '
                          'sweep` first')
    try:
        with open(os.path.join(out_dir, 'run.json'), encoding='utf-8') as fh:
            run = json.load(fh)
    except (OSError, ValueError) as err:
        raise ConfigError('results', f'{out_dir}/run.json unreadable: {err}') from None
    table = pq.read_table(path, columns=None if columns is None else list(columns))
    return table.to_pandas(), run
