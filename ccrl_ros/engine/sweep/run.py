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

from ccrl_ros.config import check_value, count_meta
from ccrl_ros.core import measures as core_measures
from ccrl_ros.core import methods, rng
from ccrl_ros.engine.batch import BatchResult, run_batch
from ccrl_ros.engine.sweep.plan import (BATCH_CELLS, SweepPlan, check_engine, chunk_tasks,
                                        plan_chunks, sessions_per_batch, world_digest)
from ccrl_ros.engine.sweep.store import (ChunkResult, SweepSummary, _Assembler, _ResultWriter,
                                         _write_curves, _write_run_json, prepare_parts)
from ccrl_ros.errors import ConfigError


def session_measures(res: BatchResult) -> dict[str, np.ndarray]:
    """The measure columns of every session of a batch (:data:`SESSION_COLUMNS`' int32
    and bool): :func:`ccrl_ros.core.measures.session_measures` on the batch arrays, with the
    greedy length and the rejection and convergence episodes."""
    m = core_measures.session_measures(
        res.steps, res.reached, res.mode, res.helped, res.requests,
        per_step=np.array([methods.method(c.method.method).per_step for c in res.configs]),
        optimal_length=res.optimal_length, greedy_length=res.greedy_length,
        greedy_sp=np.array([c.sp_definition == 'greedy' for c in res.configs]))
    out = {k: (v if v.dtype == np.bool_ else v.astype(np.int32)) for k, v in m.items()}
    out.update(greedy_length=res.greedy_length.astype(np.int32),
               rejected_at=res.rejected_at.astype(np.int32),
               converged_at=res.converged_at.astype(np.int32))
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
    res = run_batch(configs, engine=engine)
    # Tasks are in combination-major order, so the chunk's combinations are contiguous and
    # each one's sessions form one run: sum them with reduceat (integers: exact).
    first = int(combo[0])
    offsets = np.flatnonzero(np.r_[True, combo[1:] != combo[:-1]])
    counts = np.diff(np.r_[offsets, len(combo)]).astype(np.int64)

    def sums(values: np.ndarray) -> np.ndarray:
        return np.add.reduceat(values.astype(np.int64), offsets, axis=0)

    return ChunkResult(start=start, stop=stop, combo=combo, replication=rep, session=sess,
                       seed=seeds, measures=session_measures(res), first_combo=first,
                       counts=counts, steps=sums(res.steps), helped=sums(res.helped),
                       reached=sums(res.reached),
                       agent_steps=int(res.steps.sum(dtype=np.int64)))


def run_sweep(plan: SweepPlan, out_dir: str, engine: str = 'numba', chunk: int | None = None,
              progress: bool = True, force: bool = False, scheduler: str | None = None,
              resume: bool = False) -> SweepSummary:
    """Run every session of ``plan`` and write the result files (``docs/sweeps.md``).

    ``scheduler`` (a Dask scheduler address such as ``tcp://host:8786``) runs the chunks on
    that cluster instead of in this process; ``resume`` continues the interrupted sweep in
    ``out_dir``, running only the chunks it had not finished.
    """
    check_engine(engine)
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
        ok = True
    finally:
        bar.close()
        if not ok:
            writer.close(commit=False)
    run_seconds = time.perf_counter() - start
    _write_curves(os.path.join(out_dir, 'curves.npz'), plan, assembler.sums, assembler.counts)
    writer.close(commit=True)
    parts.remove()
    summary = SweepSummary(out_dir=out_dir, engine=engine, combinations=len(plan.combinations),
                           sessions=plan.n_sessions, agent_steps=assembler.agent_steps,
                           run_seconds=run_seconds, chunks=len(bounds), chunk_size=size,
                           chunks_resumed=len(done), computed_steps=computed[0],
                           scheduler=scheduler or '')
    _write_run_json(plan, summary)
    if plan.source and os.path.isfile(plan.source):
        try:
            shutil.copyfile(plan.source, os.path.join(out_dir, 'sweep.yaml'))
        except shutil.SameFileError:
            pass  # the sweep was run from DIR/sweep.yaml itself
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
