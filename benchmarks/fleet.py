"""Step rates of a fleet: N robots (simulator, learner, supervisor each) sharing one advisor,
with one recorder per robot (plus one for the shared topics), through
``ccrl launch --robots N`` (config/fleet.yaml).

For each robot it reports the learner's rate (steps / time from its first to its last
episode), and for the fleet the aggregate rate (all steps / the longest robot session), the
advice calls, how many were unavailable (timeouts or no advisor: should be 0), whether every
robot's session is its reference session, and whether the bag holds every action and
observation of every robot (nothing lost).

    python benchmarks/fleet.py                     # N = 8, 40 episodes, ccrl, tau 0.3
    python benchmarks/fleet.py --robots 4 --episodes 100 --method ia
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))


def run(args: argparse.Namespace, out: Path) -> dict:
    system = yaml.safe_load(Path(args.system).read_text())
    system['session'].update(episodes=args.episodes, seed=args.seed)
    system['session']['method']['method'] = args.method
    system.update(robots=args.robots, out_dir=str(out), record=not args.no_record)
    path = out / 'fleet.yaml'
    path.write_text(yaml.safe_dump(system))
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               ROS_DOMAIN_ID=str(args.domain_id), PYTHONPATH=str(REPO))
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, '-m', 'ccrl_ros.cli', 'launch', str(path),
                           '--domain-id', str(args.domain_id), '--quiet'], env=env, cwd=REPO,
                          capture_output=True, text=True, timeout=3600)
    wall = time.monotonic() - t0
    if proc.returncode != 0:
        raise SystemExit(f'ccrl launch failed ({proc.returncode}): {proc.stderr.strip()}')
    (run_dir,) = [d for d in out.iterdir() if d.is_dir()]
    return {'dir': run_dir, 'wall_s': wall, 'stderr': proc.stderr}


def check(run_dir: Path, robots: int, record: bool) -> tuple[list[dict], dict]:
    from ccrl_ros.config import SessionConfig
    from ccrl_ros.core.session import run_session
    rows = []
    counts: dict[str, int] = {}
    if record:  # one bag per robot, and one for the shared topics
        from ccrl_ros.bag.reader import open_bag
        for bag_dir in [run_dir / 'bag'] + [run_dir / f'robot_{i}' / 'bag'
                                            for i in range(1, robots + 1)]:
            with open_bag(bag_dir) as bag:
                for topic, n in bag.counts.items():
                    counts[topic] = counts.get(topic, 0) + n
    for i in range(1, robots + 1):
        res = json.loads((run_dir / f'robot_{i}' / 'results.json').read_text())
        cfg = SessionConfig.from_mapping(res['config'])
        ref = run_session(cfg)
        episodes = res['episodes']
        ns = f'/robot_{i}'
        expected = cfg.episodes + res['total_steps']
        rows.append({
            'robot': i, 'seed': cfg.seed, 'steps': res['total_steps'],
            'session_s': res['elapsed_s'], 'rate': res['steps_per_s'],
            'requests': sum(e['requests'] for e in episodes),
            'unavailable': sum(e['unavailable'] for e in episodes),
            'faults': sum(res['advice_faults'].values()),
            'reference': res['steps'] == ref.steps and res['helped'] == [
                e.helped for e in ref.episodes],
            'bag': (counts.get(f'{ns}/action'), counts.get(f'{ns}/observation'), expected),
            'bag_complete': (not record) or (counts.get(f'{ns}/action') == expected
                                             and counts.get(f'{ns}/observation') == expected)})
    return rows, counts


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--system', default=str(REPO / 'config' / 'fleet.yaml'),
                   help='the fleet system file (default config/fleet.yaml)')
    p.add_argument('--robots', type=int, default=8)
    p.add_argument('--episodes', type=int, default=40)
    p.add_argument('--method', default='ccrl')
    p.add_argument('--seed', type=int, default=0)
    p.add_argument('--no-record', action='store_true')
    p.add_argument('--domain-id', type=int, default=210 + os.getpid() % 20)
    p.add_argument('--keep', default=None, help='keep the session folder in this (new) folder')
    args = p.parse_args()
    with tempfile.TemporaryDirectory(prefix='ccrl_fleet_') as tmp:
        out = Path(args.keep) if args.keep else Path(tmp)
        out.mkdir(parents=True, exist_ok=True)
        got = run(args, out)
        rows, counts = check(got['dir'], args.robots, not args.no_record)
    for r in rows:
        bag = 'complete' if r['bag_complete'] else 'INCOMPLETE (actions, observations, ' \
            f'expected: {r["bag"]})'
        print(f'robot {r["robot"]} seed {r["seed"]}: {r["steps"]:6d} steps in '
              f'{r["session_s"]:6.2f} s = {r["rate"]:6.0f} steps/s, {r["requests"]} advice '
              f'calls ({r["unavailable"]} unavailable, {r["faults"]} faults), reference '
              f'{"yes" if r["reference"] else "NO"}, bag {bag}')
    steps = sum(r['steps'] for r in rows)
    longest = max(r['session_s'] for r in rows)
    rates = [r['rate'] for r in rows]
    print(f'\nfleet of {args.robots}, {args.episodes} episodes of {args.method}, recorder '
          f'{"off" if args.no_record else "on"}: per robot median {statistics.median(rates):.0f}'
          f' steps/s (min {min(rates):.0f}, max {max(rates):.0f}); aggregate '
          f'{steps / longest:.0f} steps/s ({steps} steps in {longest:.1f} s); wall '
          f'{got["wall_s"]:.1f} s; advice calls {sum(r["requests"] for r in rows)}, '
          f'unavailable {sum(r["unavailable"] for r in rows)}; bag '
          f'{sum(counts.values())} messages')
    print(f'machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} at the end')
    ok = all(r['reference'] and r['bag_complete'] and r['faults'] == 0 for r in rows)
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
