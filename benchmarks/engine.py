"""Agent-steps per second of the numba engine against the reference loop, in one process.

``--engine fast`` times the fast engine instead, and also, in the same run, the exact engine
on the same batch, a plain numba loop of the autonomous learner (:func:`plain_autonomous`)
and the reference loop, and prints the ratios; its sessions are compared with the exact
engine's (how many are identical), not required to be identical.

Both engines run the same kind of sessions (every method, both views, the paper's world I
settings, common random numbers); the reference, at ~0.2 M steps/s, runs only an evenly spread
subset and its rate is per step, so the two rates compare directly. The subset is also checked
to be identical in both engines. The machine may be shared: read the ratio of one run rather
than absolute figures across runs (the load average is printed for context).

    python benchmarks/engine.py                       # 1000 sessions, 200 episodes
    python benchmarks/engine.py --sessions 500 --threads 1 --lanes 1
    python benchmarks/engine.py --engine fast         # fast engine, with its ratios
    python benchmarks/engine.py --engine fast --matrix --sessions 200   # per method/world/view

``--matrix`` times the two engines on each method x world x view alone (``--sessions`` each,
the order of the two engines alternating between repeats) and prints one ratio per cell.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

# BLAS worker threads would spin on the cores the kernels use; the engine needs none.
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')
os.environ.setdefault('OMP_NUM_THREADS', '1')
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import math
from typing import Any

import numba
import numpy as np
from numba import njit, prange

from ccrl_ros.config import (METHODS, VIEWS, AdvisorConfig, LearnerConfig,
                             MethodConfig, SessionConfig, paper_beta)
from ccrl_ros.core import rng
from ccrl_ros.engine.batch import WorldCache, empty_result, run_batch
from ccrl_ros.engine import fast
from ccrl_ros.engine.kernels import DEFAULT_LANES
from ccrl_ros.engine.packing import pack_transitions, run_into

FIELDS = ('steps', 'reached', 'mode', 'helped', 'requests', 'unavailable', 'ml', 'rejected_at',
          'converged_at', 'greedy_length', 'optimal_length')


def make_sessions(n: int, episodes: int, world: str, base_seed: int,
                  methods: tuple[str, ...] = METHODS,
                  views: tuple[str, ...] = VIEWS) -> list[SessionConfig]:
    """``n`` sessions cycling through ``methods`` x ``views`` (paper settings, tau 0.01 and
    0.3)."""
    configs = []
    for i in range(n):
        method = methods[i % len(methods)]
        view = views[(i // len(methods)) % len(views)]
        tau = (0.01, 0.3)[(i // (len(methods) * len(views))) % 2]
        configs.append(SessionConfig(
            world=world, episodes=episodes, seed=rng.session_seed(base_seed, 0, i),
            learner=LearnerConfig(beta=paper_beta(world)),
            advisor=AdvisorConfig(tau=tau, view=view), method=MethodConfig(method=method)))
    return configs


def run_engine(configs: list[SessionConfig], cache: WorldCache, lanes: int, threads: int,
               engine: str = 'numba'):
    out = empty_result(configs, configs[0].episodes,
                       cache.world(configs[0].world).n_states, keep_q=False)
    if engine == 'fast':
        fast.run_into(out, cache, threads=threads)
    else:
        run_into(out, cache, lanes=lanes, threads=threads)
    return out


@njit(inline='always')
def _draw(key: np.uint64, episode: int, step: int) -> float:
    """The counter stream's uniform draw (rng.uniform)."""
    z = key + ((np.uint64(episode) << np.uint64(20)) | np.uint64(step)) * \
        np.uint64(0x9E3779B97F4A7C15)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    z = z ^ (z >> np.uint64(31))
    return np.float64(z >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@njit(parallel=True, cache=True)
def plain_autonomous(keys: np.ndarray, nxt: np.ndarray, flags: np.ndarray,
                     rew_event: np.ndarray, start: int, max_steps: int, episodes: int,
                     beta: float, alpha: float, gamma: float) -> int:
    """The autonomous learner as a plain numba loop (one session per prange iteration,
    softmax by a loop of math.exp and a running sum): the baseline an RL researcher writes.
    Returns the agent-steps it ran."""
    n_cells = nxt.shape[0]
    total = 0
    for j in prange(keys.shape[0]):
        q = np.zeros(n_cells)
        w = np.zeros(6)
        steps = 0
        for n in range(1, episodes + 1):
            inv_temp = float(n) ** beta
            s = start
            for t in range(max_steps):
                b = s * 6
                m = q[b]
                for a in range(1, 6):
                    m = max(m, q[b + a])
                acc = 0.0
                for a in range(6):
                    w[a] = math.exp((q[b + a] - m) * inv_temp)
                    acc += w[a]
                x = _draw(keys[j], n, t) * acc
                a = 5
                run = 0.0
                for c in range(6):
                    run += w[c]
                    if x < run:
                        a = c
                        break
                s2 = nxt[b + a]
                f = flags[b + a]
                r = rew_event[f >> 2]
                if f & 2:
                    target = r
                else:
                    mx = q[s2 * 6]
                    for c in range(1, 6):
                        mx = max(mx, q[s2 * 6 + c])
                    target = r + gamma * mx
                q[b + a] += alpha * (target - q[b + a])
                steps += 1
                if f & 1:
                    break
                s = s2
        total += steps
    return total


def run_plain(configs: list[SessionConfig], cache: WorldCache) -> int:
    """:func:`plain_autonomous` on the autonomous sessions of ``configs``; its agent-steps."""
    auto = [c for c in configs if c.method.method == 'autonomous']
    nxt, flags, rew_event, _in_view = pack_transitions(cache.transitions(auto[0]))
    trans = cache.transitions(auto[0])
    keys = np.array([rng.stream_key(c.seed, rng.STREAM_LEARNER) for c in auto],
                    dtype=np.uint64)
    lc = auto[0].learner
    return int(plain_autonomous(keys, nxt, flags, rew_event, trans.start, trans.max_steps,
                                auto[0].episodes, lc.beta, lc.alpha, lc.gamma))


def alternating(runs: dict[str, Any], repeats: int
                ) -> dict[str, tuple[list[float], list[float], Any]]:
    """:func:`timed` of every run of ``runs``, one call each per round, the order reversed
    every other round, so a change of the machine's load falls on all of them alike."""
    out: dict[str, tuple[list[float], list[float], Any]] = {k: ([], [], None) for k in runs}
    names = list(runs)
    for r in range(repeats):
        for name in (names if r % 2 == 0 else names[::-1]):
            walls, cpus, result = timed(runs[name], 1)
            out[name] = (out[name][0] + walls, out[name][1] + cpus, result)
    return out


def timed(run: Any, repeats: int) -> tuple[list[float], list[float], Any]:
    """Wall and CPU seconds of ``repeats`` calls of ``run``, and its last result."""
    walls, cpus = [], []
    result = None
    for _ in range(repeats):
        w0, c0 = time.perf_counter(), time.process_time()
        result = run()
        walls.append(time.perf_counter() - w0)
        cpus.append(time.process_time() - c0)
    return walls, cpus, result


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--sessions', type=int, default=1000, help='engine batch size')
    parser.add_argument('--episodes', type=int, default=200)
    parser.add_argument('--reference-sessions', type=int, default=24,
                        help='sessions of the batch also run by the reference loop')
    parser.add_argument('--world', default='I')
    parser.add_argument('--seed', type=int, default=1)
    parser.add_argument('--threads', type=int, default=numba.get_num_threads())
    parser.add_argument('--lanes', type=int, default=DEFAULT_LANES)
    parser.add_argument('--repeats', type=int, default=5, help='timed engine runs')
    parser.add_argument('--engine', choices=('numba', 'fast'), default='numba',
                        help='the engine timed against the reference (fast: also against '
                        'the exact engine and a plain numba loop, in the same run)')
    parser.add_argument('--matrix', action='store_true',
                        help='fast / exact per method x world x view (--sessions each)')
    args = parser.parse_args(argv)
    numba.set_num_threads(args.threads)
    cache = WorldCache()
    if args.matrix:
        return matrix(args, cache)
    configs = make_sessions(args.sessions, args.episodes, args.world, args.seed)
    load = os.getloadavg()
    print(f'machine: {os.cpu_count()} CPUs, load average {load[0]:.2f} {load[1]:.2f} '
          f'{load[2]:.2f}; numba {numba.__version__}, threading layer after first call below')

    t0 = time.perf_counter()
    run_engine(configs[:8], cache, args.lanes, args.threads, args.engine)  # compile/load
    if args.engine == 'fast':
        run_engine(configs[:8], cache, args.lanes, args.threads)
        run_plain(configs[:8], cache)
    print(f'kernel compile/load: {time.perf_counter() - t0:.1f} s '
          f'(threading layer {numba.threading_layer()})')

    runs = {'engine': lambda: run_engine(configs, cache, args.lanes, args.threads, args.engine)}
    if args.engine == 'fast':  # timed in alternating rounds: the load drifts by the minute
        runs['exact'] = lambda: run_engine(configs, cache, args.lanes, args.threads)
        runs['plain'] = lambda: run_plain(configs, cache)
    timings = alternating(runs, args.repeats)
    walls, cpus, out = timings['engine']
    steps = int(out.steps.sum())
    best = steps / min(walls)
    median = steps / statistics.median(walls)
    per_cpu = steps / statistics.median(cpus)
    lanes = (f'{fast.C_LANES} lanes (C kernel)' if args.engine == 'fast'
             else f'{args.lanes} lanes')
    print(f'engine:    {args.engine}, {len(configs)} sessions x {args.episodes} episodes, '
          f'{steps} agent-steps, {args.threads} threads x {lanes}')
    print(f'           best {best / 1e6:.1f} M steps/s, median {median / 1e6:.1f} M steps/s '
          f'(wall), {per_cpu / 1e6:.1f} M steps/s per CPU-second')

    stride = max(1, len(configs) // max(1, args.reference_sessions))
    subset = configs[::stride][:args.reference_sessions]
    rows = list(range(0, len(configs), stride))[:len(subset)]
    w0 = time.perf_counter()
    ref = run_batch(subset, engine='reference', cache=cache)
    ref_wall = time.perf_counter() - w0
    ref_steps = int(ref.steps.sum())
    ref_rate = ref_steps / ref_wall
    print(f'reference: {len(subset)} of the sessions, {ref_steps} agent-steps in '
          f'{ref_wall:.1f} s, {ref_rate / 1e6:.3f} M steps/s')
    if args.engine == 'fast':
        return compare_fast(configs, out, ref, rows, best, median, ref_rate, timings)
    for name in FIELDS:
        if not np.array_equal(getattr(ref, name), getattr(out, name)[rows]):
            print(f'MISMATCH: engine and reference differ in {name}')
            return 1
    print(f'identical: the {len(subset)} reference sessions match the engine rows')
    print(f'ratio:     {best / ref_rate:.0f}x (best), {median / ref_rate:.0f}x (median) '
          'engine / reference')
    return 0


def compare_fast(configs: list[SessionConfig], out, ref, rows: list[int], best: float,
                 median: float, ref_rate: float,
                 timings: dict[str, tuple[list[float], list[float], Any]]) -> int:
    """The fast engine's ratios to the exact engine (same batch), to a plain numba loop of
    the autonomous learner (both timed in the rounds of the fast engine's, ``timings``) and
    to the reference."""
    steps = int(out.steps.sum())
    same_ref = int(sum(all(np.array_equal(getattr(ref, f)[k], getattr(out, f)[r])
                           for f in FIELDS) for k, r in enumerate(rows)))
    print(f'identical: {same_ref} of the {len(rows)} reference sessions equal the fast rows '
          '(the fast engine agrees in distribution, test/test_engine_fast.py)')
    print(f'ratio:     {best / ref_rate:.0f}x (best), {median / ref_rate:.0f}x (median) '
          'engine / reference')
    walls, cpus, exact = timings['exact']
    same = int(np.all(exact.steps == out.steps, axis=1).sum())
    e_best, e_med = steps / min(walls), steps / statistics.median(walls)
    print(f'exact:     best {e_best / 1e6:.1f} M steps/s, median {e_med / 1e6:.1f} M steps/s, '
          f'{steps / statistics.median(cpus) / 1e6:.1f} M steps/s per CPU-second; '
          f'{same} of {len(configs)} sessions with the same steps in every episode')
    print(f'ratio:     {best / e_best:.2f}x (best), {median / e_med:.2f}x (median) '
          'fast / exact')
    walls, cpus, plain_steps = timings['plain']
    p_best = plain_steps / min(walls)
    p_med = plain_steps / statistics.median(walls)
    print(f'plain:     numba loop of the autonomous learner, {plain_steps} agent-steps, best '
          f'{p_best / 1e6:.1f} M steps/s, median {p_med / 1e6:.1f} M steps/s')
    print(f'ratio:     {best / p_best:.2f}x (best), {median / p_med:.2f}x (median) '
          'fast / plain loop')
    return 0


def matrix(args: argparse.Namespace, cache: WorldCache) -> int:
    """fast / exact on each method x world x view alone, the engines' order alternating
    between the ``--repeats`` rounds: agent-steps per median CPU-second of each engine's runs
    (CPU time, not wall: on a shared machine the wall time measures the neighbours; with
    ``--threads 1`` no worker thread spins)."""
    load = os.getloadavg()
    print(f'machine: {os.cpu_count()} CPUs, load average {load[0]:.2f} {load[1]:.2f} '
          f'{load[2]:.2f}; {args.threads} threads; {args.sessions} sessions x '
          f'{args.episodes} episodes per cell, {args.repeats} alternating rounds')
    print(f'{"world":5} {"view":7} {"method":10} {"exact M/cpu-s":>13} {"fast M/cpu-s":>12} '
          f'{"fast/exact":>10}')
    worst = math.inf
    for world in ('I', 'II'):
        for view in VIEWS:
            for method in METHODS:
                configs = make_sessions(args.sessions, args.episodes, world, args.seed,
                                        (method,), (view,))
                for engine in ('numba', 'fast'):  # compile or load, warm the caches
                    run_engine(configs[:8], cache, args.lanes, args.threads, engine)
                cpus: dict[str, list[float]] = {'numba': [], 'fast': []}
                steps = {}
                for r in range(args.repeats):
                    for engine in (('numba', 'fast') if r % 2 == 0 else ('fast', 'numba')):
                        c0 = time.process_time()
                        res = run_engine(configs, cache, args.lanes, args.threads, engine)
                        cpus[engine].append(time.process_time() - c0)
                        steps[engine] = int(res.steps.sum())
                e_rate = steps['numba'] / statistics.median(cpus['numba'])
                f_rate = steps['fast'] / statistics.median(cpus['fast'])
                worst = min(worst, f_rate / e_rate)
                print(f'{world:5} {view:7} {method:10} {e_rate / 1e6:13.1f} '
                      f'{f_rate / 1e6:12.1f} {f_rate / e_rate:9.2f}x', flush=True)
    print(f'lowest fast / exact: {worst:.2f}x')
    return 0


if __name__ == '__main__':
    sys.exit(main())
