"""The engine against another commit's, in one process: before/after within the same run.

On a shared machine two benchmark runs minutes apart differ by more than most code changes
(the load moves). This script imports the engine of a git ref (``--base``, default ``main``)
beside this checkout's, runs the same sessions with each in alternation and compares their
rates pair by pair, in CPU time (single thread: the thread's CPU time), so the load of the
moment cancels out of every ratio. The base is exported with ``git archive`` into a temporary
directory and imported as the package ``ccrl_base``; both compile their kernels first (not
timed), and their sessions are checked identical.

    python benchmarks/engine_ab.py                      # main against the work tree, 1 thread
    python benchmarks/engine_ab.py --base HEAD~3 --threads 2 --pairs 10
"""
from __future__ import annotations

import argparse
import importlib
import importlib.util
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time

os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')
os.environ.setdefault('OMP_NUM_THREADS', '1')
REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)


def export_base(ref: str, into: str) -> None:
    """The ref's ccrl_ros and config/ under ``into``, the package renamed ccrl_base."""
    archive = subprocess.run(['git', '-C', REPO, 'archive', ref, 'ccrl_ros', 'config'],
                             check=True, capture_output=True).stdout
    subprocess.run(['tar', '-x', '-C', into], input=archive, check=True)
    os.rename(os.path.join(into, 'ccrl_ros'), os.path.join(into, 'ccrl_base'))
    for root, _dirs, files in os.walk(os.path.join(into, 'ccrl_base')):
        for name in files:
            if name.endswith('.py'):
                path = os.path.join(root, name)
                with open(path, encoding='utf-8') as fh:
                    text = fh.read()
                with open(path, 'w', encoding='utf-8') as fh:
                    fh.write(re.sub(r'\bccrl_ros\b', 'ccrl_base', text))


def sessions(pkg: str, n: int, episodes: int, seed: int) -> list:
    """benchmarks/engine.py's sessions, built with ``pkg``'s config classes."""
    config = importlib.import_module(f'{pkg}.config')
    rng = importlib.import_module(f'{pkg}.core.rng')
    out = []
    for i in range(n):
        method = config.METHODS[i % len(config.METHODS)]
        view = config.VIEWS[(i // len(config.METHODS)) % len(config.VIEWS)]
        tau = (0.01, 0.3)[(i // (len(config.METHODS) * len(config.VIEWS))) % 2]
        out.append(config.SessionConfig(
            world='I', episodes=episodes, seed=rng.session_seed(seed, 0, i),
            learner=config.LearnerConfig(beta=1.3),
            advisor=config.AdvisorConfig(tau=tau, view=view),
            method=config.MethodConfig(method=method)))
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--base', default='main', help='git ref to compare with (main)')
    parser.add_argument('--sessions', type=int, default=400)
    parser.add_argument('--episodes', type=int, default=200)
    parser.add_argument('--seed', type=int, default=1)
    parser.add_argument('--threads', type=int, default=1)
    parser.add_argument('--pairs', type=int, default=12, help='alternating timed pairs')
    args = parser.parse_args(argv)
    import numba
    import numpy as np
    numba.set_num_threads(args.threads)
    with tempfile.TemporaryDirectory(prefix='ccrl_ab_') as tmp:
        export_base(args.base, tmp)
        sys.path.insert(0, tmp)
        sides = {}
        for label, pkg in (('base', 'ccrl_base'), ('new', 'ccrl_ros')):
            batch = importlib.import_module(f'{pkg}.engine.batch')
            kernels = importlib.import_module(f'{pkg}.engine.kernels')
            # run_into moved from kernels to packing (issue 25); a base before it has none.
            runner = (importlib.import_module(f'{pkg}.engine.packing')
                      if importlib.util.find_spec(f'{pkg}.engine.packing') else kernels)
            sides[label] = (batch, kernels, runner, sessions(pkg, args.sessions, args.episodes,
                                                             args.seed), batch.WorldCache())
        clock = time.thread_time if args.threads == 1 else time.process_time

        def run(label: str):
            batch, kernels, runner, configs, cache = sides[label]
            out = batch.empty_result(configs, args.episodes, 1000, keep_q=False)
            t0 = clock()
            runner.run_into(out, cache, lanes=kernels.DEFAULT_LANES, threads=args.threads)
            return int(out.steps.sum()), clock() - t0, out
        first = {label: run(label) for label in sides}  # compile (or load) both, not timed
        if not np.array_equal(first['base'][2].steps, first['new'][2].steps):
            print('the two engines run different sessions: no comparison')
            return 1
        rates: dict[str, list[float]] = {'base': [], 'new': []}
        for p in range(args.pairs):
            for label in (('base', 'new') if p % 2 == 0 else ('new', 'base')):
                steps, cpu, _ = run(label)
                rates[label].append(steps / cpu / 1e6)
    load = os.getloadavg()
    print(f'machine: {os.cpu_count()} CPUs, load average {load[0]:.2f} {load[1]:.2f} '
          f'{load[2]:.2f}; {args.threads} thread(s), {args.sessions} sessions x '
          f'{args.episodes} episodes ({first["new"][0]} agent steps) per run')
    for label in ('base', 'new'):
        print(f'{label:4s} ({args.base if label == "base" else "work tree"}): '
              f'median {statistics.median(rates[label]):.2f}, best {max(rates[label]):.2f} '
              'M steps per CPU-second')
    ratios = [n / b for n, b in zip(rates['new'], rates['base'])]
    print(f'new / base, pair by pair: median {statistics.median(ratios):.3f} '
          f'(range {min(ratios):.3f}-{max(ratios):.3f}, {len(ratios)} pairs)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
