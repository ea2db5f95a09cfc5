"""Running a sweep: chunks of sessions through the engine, here or on a Dask cluster.

:func:`compute_chunk` is a pure function of the plan and a range of its tasks (this process, a
Dask worker and a resumed run give the same rows); :func:`run_sweep` runs the chunks not yet
stored and writes the result files (:mod:`.store`). The report (tables, plots) is written by
the command line, ``ccrl sweep`` (:mod:`ccrl_ros.studies.sweep`), not here.
"""
from __future__ import annotations

import dataclasses
import os
import shutil
import sys
import time
import uuid
from typing import Any, Mapping, Sequence

import numpy as np

from ccrl_ros.config import MAX_ADVISORS, check_value, count_meta
from ccrl_ros.core import measures as core_measures
from ccrl_ros.core import rng
from ccrl_ros.records import methods
from ccrl_ros.core.selftests import Supervisor
from ccrl_ros.engine.batch import BatchResult, WorldCache, run_batch
from ccrl_ros.engine.sweep.plan import (BATCH_CELLS, SweepPlan, check_engine, check_scheduler,
                                        chunk_tasks, plan_chunks, sessions_per_batch,
                                        world_digest)
from ccrl_ros.engine.sweep.store import (ChunkResult, SweepSummary, _Assembler, _ResultWriter,
                                         _write_curves, _write_run_json, prepare_parts,
                                         sweep_lock, writing)
from ccrl_ros.errors import ConfigError


def batch_arrays(res: BatchResult) -> core_measures.SessionArrays:
    """What the measures of a batch's sessions are computed from."""
    return core_measures.SessionArrays(
        steps=res.steps, reached=res.reached, mode=res.mode, helped=res.helped,
        requests=res.requests, unavailable=res.unavailable,
        per_step=np.array([methods.method(c.method.method).per_step for c in res.configs]),
        optimal_length=res.optimal_length, greedy_length=res.greedy_length,
        greedy_sp=np.array([c.sp_definition == 'greedy' for c in res.configs]),
        rejected_at=res.rejected_at, converged_at=res.converged_at)


def batch_measures(res: BatchResult, which: Sequence[core_measures.Measure] | None = None
                   ) -> dict[str, np.ndarray]:
    """Every measure of the table (or of ``which``) for every session of a batch: arrays
    [B] in each measure's dtype (:func:`ccrl_ros.core.measures.compute_measures`)."""
    return core_measures.compute_measures(batch_arrays(res), which)


_CACHE = WorldCache()
"""The worlds, transitions and Q* tables of this process's chunks."""


def trust_replay(res: BatchResult, cache: WorldCache, rows: Sequence[int] | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Per session (of ``rows``, default all) and advisor under the trust assessment: the
    first episode before which its posterior mean was below trust_threshold (int [B, A], 0:
    never), and whether it is below it after the last episode (bool [B, A]).

    The batch keeps no per-advisor posteriors, so each session's Supervisor is run again on
    its recorded episodes (steps, reached, helped_by): its rules are deterministic given them.
    The replayed modes are checked against the recorded ones."""
    assert res.helped_by is not None
    rows = range(len(res.configs)) if rows is None else rows
    n_ep = res.steps.shape[1]
    width = res.helped_by.shape[2]
    first = np.zeros((len(rows), width), dtype=np.int32)
    end = np.zeros((len(rows), width), dtype=bool)
    for r, i in enumerate(rows):
        cfg = res.configs[i]
        n_adv = len(cfg.advisor_list)
        sup = Supervisor(cfg.method, cache.transitions(cfg).max_steps, n_advisors=n_adv)
        for j in range(n_ep):
            for k in range(n_adv):
                if not first[r, k] and sup.refused(k):
                    first[r, k] = j + 1
            decision = sup.decide()
            if decision.mode != res.mode[i, j]:
                raise RuntimeError(f'trust_replay: session {i} episode {j + 1}: mode '
                                   f'{decision.mode}, recorded {res.mode[i, j]}')
            sup.record(int(res.steps[i, j]), bool(res.reached[i, j]), int(res.helped[i, j]),
                       [int(x) for x in res.helped_by[i, j, :n_adv]])
        for k in range(n_adv):
            end[r, k] = sup.refused(k)
    return first, end


def advisor_details(res: BatchResult, cache: WorldCache) -> dict[str, np.ndarray]:
    """The columns of :data:`ADVISOR_COLUMNS` (``docs/sweeps.md``): for the sessions with
    several advisors (``SessionConfig.advisors``), each advisor's helped steps, refusal at the
    end (count: ML_i > Omega; trust: distrusted after the last episode) and first distrusted
    episode (trust; 0: never). -1 stands for an empty field."""
    b = len(res.configs)
    out: dict[str, np.ndarray] = {}
    team = np.zeros((b, MAX_ADVISORS), dtype=bool)
    hs = np.full((b, MAX_ADVISORS), -1, dtype=np.int32)
    refused = np.full((b, MAX_ADVISORS), -1, dtype=np.int32)
    distrusted = np.full((b, MAX_ADVISORS), -1, dtype=np.int32)
    rows = [i for i, c in enumerate(res.configs) if c.advisors]
    if rows:
        assert res.helped_by is not None and res.advisor_ml is not None
        for i in rows:
            team[i, :len(res.configs[i].advisors)] = True
        width = res.helped_by.shape[2]
        hs[:, :width] = res.helped_by.sum(axis=1)
        omega = np.array([c.method.omega for c in res.configs])[:, None]
        refused[:, :width] = res.advisor_ml > omega
        trust = [i for i in rows if res.configs[i].method.assessment == 'trust']
        if trust:
            first, end = trust_replay(res, cache, trust)
            refused[trust, :width] = end
            distrusted[trust, :width] = first
    for array in (hs, refused, distrusted):
        array[~team] = -1
    for k in range(MAX_ADVISORS):
        out[f'hs_a{k}'] = hs[:, k]
        out[f'refused_a{k}'] = refused[:, k]
        out[f'distrusted_at_a{k}'] = distrusted[:, k]
    return out


def compute_chunk(plan: SweepPlan, start: int, stop: int, engine: str = 'numba',
                  world_digests: Mapping[str, str] | None = None) -> ChunkResult:
    """Run the sessions start..stop-1 of ``plan``: a pure function of its arguments, run in
    this process by the local path and on the workers by the Dask path. ``world_digests``
    (the client's :func:`world_digest` values) makes a worker refuse to run a chunk on a
    world that differs from the client's."""
    combo, rep, sess = chunk_tasks(plan, start, stop)
    if world_digests is not None:
        for c in np.unique(combo).tolist():
            world = plan.combinations[c].world
            if world_digest(world) != world_digests[world]:
                raise ConfigError('worlds', f'world {world!r} on this worker differs from '
                                  "the client's: install the same ccrl_ros and world files "
                                  'on every machine')
    flat = rep * plan.sessions + sess
    uniq, inverse = np.unique(flat, return_inverse=True)
    uniq_seeds = [rng.session_seed(plan.seed, int(u) // plan.sessions, int(u) % plan.sessions)
                  for u in uniq.tolist()]
    seeds = np.array(uniq_seeds, dtype=np.int64)[inverse]
    # One validated config per combination; its sessions differ only in the seed.
    per_combo = {c: plan.combinations[c].session_config(plan.base, 0)
                 for c in np.unique(combo).tolist()}
    configs = [dataclasses.replace(per_combo[c], seed=s)
               for c, s in zip(combo.tolist(), seeds.tolist())]
    res = run_batch(configs, engine=engine, cache=_CACHE)
    # Tasks are in combination-major order, so the chunk's combinations are contiguous and
    # each one's sessions form one run: sum them with reduceat (integers: exact).
    first = int(combo[0])
    offsets = np.flatnonzero(np.r_[True, combo[1:] != combo[:-1]])
    counts = np.diff(np.r_[offsets, len(combo)]).astype(np.int64)

    def sums(values: np.ndarray) -> np.ndarray:
        return np.add.reduceat(values.astype(np.int64), offsets, axis=0)

    return ChunkResult(start=start, stop=stop, combo=combo, replication=rep, session=sess,
                       seed=seeds, measures={**batch_measures(res, core_measures.stored()),
                                             **advisor_details(res, _CACHE)},
                       first_combo=first,
                       counts=counts, steps=sums(res.steps), helped=sums(res.helped),
                       reached=sums(res.reached),
                       agent_steps=int(res.steps.sum(dtype=np.int64)))


def run_sweep(plan: SweepPlan, out_dir: str, engine: str = 'numba', chunk: int | None = None,
              progress: bool = True, force: bool = False, scheduler: str | None = None,
              resume: bool = False) -> SweepSummary:
    """Run every session of ``plan`` and write the result files (``docs/sweeps.md``).

    ``scheduler`` (a Dask scheduler address such as ``tcp://host:8786``) runs the chunks on
    that cluster instead of in this process; ``resume`` continues the interrupted sweep in
    ``out_dir``, running only the chunks it had not finished. The options are checked
    before anything is written; ``out_dir`` is locked (:func:`.store.sweep_lock`) throughout.
    """
    check_engine(engine)
    if scheduler is not None:
        check_scheduler(scheduler)
    with sweep_lock(out_dir, resume, force):
        return _run_sweep(plan, out_dir, engine, chunk, progress, force, scheduler, resume)


def _run_sweep(plan: SweepPlan, out_dir: str, engine: str, chunk: int | None, progress: bool,
               force: bool, scheduler: str | None, resume: bool) -> SweepSummary:
    """:func:`run_sweep`, with ``out_dir`` locked (and ``engine`` checked)."""
    if chunk is not None:
        check_value('chunk', chunk, count_meta(
            f'Sessions per batch (at most {BATCH_CELLS} session-episodes).', 1,
            sessions_per_batch(plan.episodes, BATCH_CELLS)))
    parts, size = prepare_parts(plan, out_dir, engine, chunk, resume, force)
    bounds = plan_chunks(plan, size)
    done = parts.finished(bounds)
    from tqdm import tqdm

    writer = _ResultWriter(out_dir, plan)
    assembler = _Assembler(plan, writer, parts)
    ok = False
    start = time.perf_counter()
    bar = tqdm(total=plan.n_sessions, unit='session', disable=not progress, file=sys.stderr,
               dynamic_ncols=True, desc='sweep')
    computed = [0]

    def deliver(index: int, res: ChunkResult) -> None:
        """A chunk has been computed (here or on a worker): store it, then assemble it."""
        table = writer.table(res)
        parts.write(index, table, res)
        curves = {'first_combo': res.first_combo, 'counts': res.counts, 'steps': res.steps,
                  'helped': res.helped, 'reached': res.reached,
                  'agent_steps': res.agent_steps}
        assembler.add(index, curves, table)
        computed[0] += res.agent_steps
        bar.update(res.stop - res.start)
        elapsed = time.perf_counter() - start
        bar.set_postfix_str(f'{computed[0] / max(elapsed, 1e-9) / 1e6:.2f} M steps/s')

    try:
        for i in sorted(done):
            assembler.add(i, parts.read_curves(i))
            bar.update(bounds[i][1] - bounds[i][0])
        todo = [i for i in range(len(bounds)) if i not in done]
        if scheduler:
            _run_on_dask(scheduler, plan, bounds, todo, engine, deliver)
        else:
            for i in todo:
                deliver(i, compute_chunk(plan, bounds[i][0], bounds[i][1], engine))
        if assembler.next != len(bounds):
            raise RuntimeError(f'sweep: {assembler.next} of {len(bounds)} chunks assembled')
        run_seconds = time.perf_counter() - start
        _write_curves(os.path.join(out_dir, 'curves.npz'), plan, assembler.sums,
                      assembler.counts)
        writer.close(commit=True)
        ok = True
    finally:
        bar.close()
        if not ok:
            writer.close(commit=False)
    summary = SweepSummary(out_dir=out_dir, engine=engine, combinations=len(plan.combinations),
                           sessions=plan.n_sessions, agent_steps=assembler.agent_steps,
                           run_seconds=run_seconds, chunks=len(bounds), chunk_size=size,
                           chunks_resumed=len(done), computed_steps=computed[0],
                           scheduler=scheduler or '')
    _write_run_json(plan, summary)  # the mark of a finished sweep, before the parts go
    parts.remove()
    if plan.source and os.path.isfile(plan.source):
        copy = os.path.join(out_dir, 'sweep.yaml')
        # Not when the sweep was run from DIR/sweep.yaml itself; through a partial, so that a
        # failed copy never removes a good one.
        if not (os.path.exists(copy) and os.path.samefile(plan.source, copy)):
            with writing(copy, copy + '.partial', hint='the results are complete'):
                shutil.copyfile(plan.source, copy + '.partial')
                os.replace(copy + '.partial', copy)
    return summary


CONNECT_TIMEOUT = 30.0
"""Seconds to wait for the Dask scheduler."""
WORKER_WAIT = 600.0
"""Seconds to wait for the first worker of a cluster that has none yet."""


def _run_on_dask(scheduler: str, plan: SweepPlan, bounds: Sequence[tuple[int, int]],
                 todo: Sequence[int], engine: str, deliver) -> None:
    """Run the chunks ``todo`` on a Dask cluster, handing each result to ``deliver`` as it
    arrives. At most two chunks per worker thread are in flight (results do not pile up on
    the workers); the plan is sent to the cluster once. Closing the client on an error or
    Ctrl-C cancels the chunks still running."""
    try:
        import distributed
    except ImportError:
        raise ConfigError('scheduler', 'the Dask path needs the distributed package: pip '
                          'install distributed') from None
    try:
        client = distributed.Client(scheduler, timeout=CONNECT_TIMEOUT, set_as_default=False)
    except (OSError, TimeoutError, ValueError, TypeError) as err:
        reason = str(err).split('\n')[0] or type(err).__name__
        raise ConfigError('scheduler', f'cannot connect to {scheduler!r}: {reason}') from None
    try:
        digests = {w: world_digest(w) for w in sorted({c.world for c in plan.combinations})}
        if not client.nthreads():
            print(f'ccrl sweep: waiting for a worker to join {scheduler}', file=sys.stderr)
            try:
                client.wait_for_workers(1, timeout=WORKER_WAIT)
            except TimeoutError:
                raise ConfigError('scheduler', f'no worker joined {scheduler} within '
                                  f'{WORKER_WAIT:g} s') from None
        # On every worker (a copy survives a worker that leaves); later ones fetch a copy.
        plan_future = client.scatter(plan, hash=False, broadcast=True)
        token = uuid.uuid4().hex[:12]
        queue = iter(todo)
        running = distributed.as_completed(loop=client.loop)
        index: dict[Any, int] = {}

        def window() -> int:
            return max(4, 2 * sum(client.nthreads().values()))

        def fill() -> None:
            limit = window()
            while len(index) < limit:
                i = next(queue, None)
                if i is None:
                    return
                future = client.submit(compute_chunk, plan_future, bounds[i][0], bounds[i][1],
                                       engine, digests, key=f'ccrl-chunk-{i}-{token}')
                index[future.key] = i
                running.add(future)

        fill()
        for future in running:
            i = index.pop(future.key)
            try:
                res = future.result()
            except ModuleNotFoundError as err:
                raise ConfigError('scheduler', f'a worker cannot import {err.name}: install '
                                  'ccrl_ros on every worker') from None
            future.release()
            deliver(i, res)
            fill()
    finally:
        client.close()
