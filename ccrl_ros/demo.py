"""``ccrl demo``: the embedded default, a small real end-to-end run that prints results.

Part 1 (the engine): world I, full view, 100 sessions of each method with an expert
(τ = 0.01) and a random (τ = 1) advisor, the paper's β = 1.3: SP, HS, AR and when advice was
refused. Part 2 (the ROS system, when rclpy is installed and ``--no-ros`` is not given): the
node system of ``config/system.yaml`` runs one CCRL session (200 episodes) with an expert
advisor as separate processes, records everything to an MCAP bag, and the session's measures
are computed back from the bag alone and compared with the engine's session for the seed.
"""
from __future__ import annotations

import time
from typing import Any

import numpy as np

from ccrl_ros.config import AdvisorConfig, LearnerConfig, MethodConfig, SessionConfig
from ccrl_ros.core import rng
from ccrl_ros.engine.batch import run_batch
from ccrl_ros.engine.sweep import batch_measures

CASES: tuple[tuple[str, str, dict[str, Any], float], ...] = (
    ('autonomous', 'autonomous', {}, 0.01),
    ('CCRL expert', 'ccrl', {'lam': 0.05, 'omega': 1.0}, 0.01),
    ('CCRL random, no assessment', 'ccrl', {'lam': 0.05, 'omega': float('inf')}, 1.0),
    ('CCRL random, Omega 1', 'ccrl', {'lam': 0.05, 'omega': 1.0}, 1.0),
    ('IA expert', 'ia', {'psi': 0.7}, 0.01),
    ('combined expert', 'combined', {'lam': 0.3, 'omega': 1.0, 'psi': 1.0}, 0.01),
)


def engine_part(sessions: int, seed: int) -> None:
    print(f'== Engine: world I, full view, beta 1.3, {sessions} sessions per row, seed {seed}')
    print(f'{"case":<28} {"SP %":>6} {"HS":>8} {"AR":>6} {"refused":>8} {"steps/s":>10}')
    for label, method, params, tau in CASES:
        base = SessionConfig(world='I', learner=LearnerConfig(beta=1.3),
                             advisor=AdvisorConfig(tau=tau),
                             method=MethodConfig(method=method, **params))
        cfgs = [base.replace(seed=rng.session_seed(seed, 0, i)) for i in range(sessions)]
        t0 = time.perf_counter()
        res = run_batch(cfgs)
        dt = time.perf_counter() - t0
        m = batch_measures(res)
        refused = int(np.sum(m['rejected_at'] > 0))
        print(f'{label:<28} {100 * m["sp"].mean():6.1f} {m["hs"].mean():8.1f} '
              f'{m["ar"].mean():6.1f} {refused:>8} {res.steps.sum() / dt:10.3g}')


def ros_part(out: str) -> int:
    """Run the default node system, then check it against the engine from the bag alone."""
    from ccrl_ros.launcher.processes import default_domain_id
    from ccrl_ros.launcher.sessions import run_system
    from ccrl_ros.launcher.system import load_system
    system = load_system(None, {'out_dir': out})
    cfg = system.session
    print(f'\n== ROS 2 system: {system.source}: world {cfg.world}, {cfg.method.method}, '
          f'tau {cfg.advisor.tau:g}, {cfg.episodes} episodes, seed {cfg.seed}; simulator, '
          'learner, advisor, supervisor and recorder as separate processes')
    rc, summaries = run_system(system, default_domain_id(), say=print)
    if rc != 0 or not summaries:
        print(f'ccrl demo: the ROS 2 run failed (exit {rc}); logs are under {out}')
        return rc or 1
    bag = summaries[0]['bag']
    print(f'\nbag: {bag}')
    return report_bag(bag, cfg)


def report_bag(bag: str, cfg: SessionConfig) -> int:
    """The session's measures computed from the bag alone, beside the engine's for the seed."""
    from ccrl_ros.analysis.runs.bag_episodes import load_run
    run = load_run(bag)
    for warning in run.warnings:
        print(f'warning: {warning}')
    rows = run.rows()
    steps = [e.steps for e in rows]
    helped = sum(e.helped for e in rows)
    guided = sum(1 for e in rows if e.guided)
    optimal = run.world.optimal_length
    print(f'from the bag: {len(rows)} episodes, {sum(steps)} agent steps, HS {helped}, '
          f'AR {guided}, final path {steps[-1]} (optimal {optimal}), '
          f'SP {"yes" if steps[-1] == optimal and rows[-1].reached else "no"}')
    print('steps of the first 60 episodes:', ' '.join(map(str, steps[:60])))
    engine = run_batch([cfg])
    same = (steps == [int(x) for x in engine.steps[0]]
            and helped == int(engine.helped[0].sum()))
    print('the numba engine, same seed: '
          + ('identical session' if same else 'DIFFERENT session (a bug: see ccrl audit)'))
    return 0 if same else 1
