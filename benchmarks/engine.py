"""Agent-steps per second of the numba engine against the reference loop, in one process.

Both engines run the same kind of sessions (every method, both views, the paper's world I
settings, common random numbers); the reference, at ~0.2 M steps/s, runs only an evenly spread
subset and its rate is per step, so the two rates compare directly. The subset is also checked
to be identical in both engines. The machine may be shared: read the ratio of one run rather
than absolute figures across runs (the load average is printed for context).

    python benchmarks/engine.py                       # 1000 sessions, 200 episodes
    python benchmarks/engine.py --sessions 500 --threads 1 --lanes 1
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

import numba
import numpy as np

from ccrl_ros.config import (METHODS, VIEWS, AdvisorConfig, LearnerConfig,
                             MethodConfig, SessionConfig, paper_beta)
from ccrl_ros.core import rng
from ccrl_ros.engine.batch import WorldCache, empty_result, run_batch
from ccrl_ros.engine.kernels import DEFAULT_LANES, run_into

FIELDS = ('steps', 'reached', 'mode', 'helped', 'requests', 'unavailable', 'ml', 'rejected_at',
          'converged_at', 'greedy_length', 'optimal_length')


def make_sessions(n: int, episodes: int, world: str, base_seed: int) -> list[SessionConfig]:
    """``n`` sessions cycling through every method x view (paper settings, tau 0.01 and 0.3)."""
    configs = []
    for i in range(n):
        method = METHODS[i % len(METHODS)]
        view = VIEWS[(i // len(METHODS)) % len(VIEWS)]
        tau = (0.01, 0.3)[(i // (len(METHODS) * len(VIEWS))) % 2]
        configs.append(SessionConfig(
            world=world, episodes=episodes, seed=rng.session_seed(base_seed, 0, i),
            learner=LearnerConfig(beta=paper_beta(world)),
            advisor=AdvisorConfig(tau=tau, view=view), method=MethodConfig(method=method)))
    return configs


def run_engine(configs: list[SessionConfig], cache: WorldCache, lanes: int, threads: int):
    out = empty_result(configs, configs[0].episodes,
                       cache.world(configs[0].world).n_states, keep_q=False)
    run_into(out, cache, lanes=lanes, threads=threads)
    return out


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
    args = parser.parse_args(argv)
    numba.set_num_threads(args.threads)
    cache = WorldCache()
    configs = make_sessions(args.sessions, args.episodes, args.world, args.seed)
    load = os.getloadavg()
    print(f'machine: {os.cpu_count()} CPUs, load average {load[0]:.2f} {load[1]:.2f} '
          f'{load[2]:.2f}; numba {numba.__version__}, threading layer after first call below')

    t0 = time.perf_counter()
    run_engine(configs[:8], cache, args.lanes, args.threads)  # compile, or load the cache
    print(f'kernel compile/load: {time.perf_counter() - t0:.1f} s '
          f'(threading layer {numba.threading_layer()})')

    walls, cpus = [], []
    out = None
    for _ in range(args.repeats):
        w0, c0 = time.perf_counter(), time.process_time()
        out = run_engine(configs, cache, args.lanes, args.threads)
        walls.append(time.perf_counter() - w0)
        cpus.append(time.process_time() - c0)
    assert out is not None
    steps = int(out.steps.sum())
    best = steps / min(walls)
    median = steps / statistics.median(walls)
    per_cpu = steps / statistics.median(cpus)
    print(f'engine:    {len(configs)} sessions x {args.episodes} episodes, {steps} agent-steps, '
          f'{args.threads} threads x {args.lanes} lanes')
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
    for name in FIELDS:
        if not np.array_equal(getattr(ref, name), getattr(out, name)[rows]):
            print(f'MISMATCH: engine and reference differ in {name}')
            return 1
    print(f'identical: the {len(subset)} reference sessions match the engine rows')
    print(f'ratio:     {best / ref_rate:.0f}x (best), {median / ref_rate:.0f}x (median) '
          'engine / reference')
    return 0


if __name__ == '__main__':
    sys.exit(main())
