"""Agent-steps per second of the ROS node system: full sessions through ``ccrl launch``.

Each session is the whole system as separate processes (simulator, learner, advisor,
supervisor and, unless ``--no-record``, the recorder writing the MCAP bag), over loopback on a
domain of its own. The rate is the learner's: steps of the session / time from its first
episode to its last (start-up and shutdown excluded, and reported apart as wall time).

    python benchmarks/ros_system.py                       # ccrl + autonomous, 200 episodes
    python benchmarks/ros_system.py --methods ccrl --seeds 3 --episodes 200
    python benchmarks/ros_system.py --methods two_advisors importance mistake --seeds 3

A method is a ``method.method`` (the paper's four and the budgeted baselines, budget 300) or
``two_advisors``: CCRL with an expert in the field of view and a novice everywhere
(config/two_advisors.yaml's pair, Omega 5), one advisor node and server each.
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


def run(method: str, seed: int, episodes: int, record: bool, domain: int, out: Path) -> dict:
    session = {'world': 'I', 'episodes': episodes, 'seed': seed,
               'method': {'method': method}, 'advisor': {'tau': 0.01}}
    if method == 'two_advisors':
        del session['advisor']
        session['advisors'] = [{'tau': 0.01, 'view': 'limited'}, {'tau': 1.0, 'view': 'full'}]
        session['method'] = {'method': 'ccrl', 'omega': 5.0}
    system = {'session': session, 'record': record, 'out_dir': str(out)}
    path = out / f'system_{method}_{seed}.yaml'
    path.write_text(yaml.safe_dump(system))
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               ROS_DOMAIN_ID=str(domain), PYTHONPATH=str(REPO))
    before = set(out.glob('I_*'))
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, '-m', 'ccrl_ros.cli', 'launch', str(path),
                           '--domain-id', str(domain), '--quiet'], env=env, cwd=REPO,
                          capture_output=True, text=True, timeout=1800)
    wall = time.monotonic() - t0
    if proc.returncode != 0:
        raise SystemExit(f'ccrl launch failed ({proc.returncode}): {proc.stderr.strip()}')
    (run_dir,) = set(out.glob('I_*')) - before
    res = json.loads((run_dir / 'results.json').read_text())
    row = {'method': method, 'seed': seed, 'steps': res['total_steps'],
           'session_s': res['elapsed_s'], 'rate': res['steps_per_s'], 'wall_s': wall,
           'requests': sum(e['requests'] for e in res['episodes'])}
    bag = run_dir / 'bag'
    if record and (bag / 'metadata.yaml').exists():
        meta = yaml.safe_load((bag / 'metadata.yaml').read_text())
        row['bag_messages'] = meta['rosbag2_bagfile_information']['message_count']
        row['bag_mb'] = sum(f.stat().st_size for f in bag.iterdir()) / 1e6
    return row


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--methods', nargs='+', default=['ccrl', 'autonomous', 'ia'])
    p.add_argument('--seeds', type=int, default=2)
    p.add_argument('--episodes', type=int, default=200)
    p.add_argument('--no-record', action='store_true')
    p.add_argument('--domain-id', type=int, default=190 + os.getpid() % 10)
    args = p.parse_args()
    with tempfile.TemporaryDirectory(prefix='ccrl_bench_') as tmp:
        rows = []
        for method in args.methods:
            for seed in range(args.seeds):
                row = run(method, seed, args.episodes, not args.no_record, args.domain_id,
                          Path(tmp))
                rows.append(row)
                extra = (f', bag {row["bag_messages"]} messages {row["bag_mb"]:.1f} MB'
                         if 'bag_messages' in row else '')
                print(f'{method:12s} seed {seed}: {row["steps"]:6d} steps in '
                      f'{row["session_s"]:6.2f} s = {row["rate"]:6.0f} steps/s '
                      f'({row["requests"]} advice calls; wall {row["wall_s"]:.1f} s{extra})',
                      flush=True)
        print()
        for method in args.methods:
            rates = [r['rate'] for r in rows if r['method'] == method]
            print(f'{method:12s} median {statistics.median(rates):6.0f} steps/s '
                  f'(min {min(rates):.0f}, max {max(rates):.0f}, {len(rates)} sessions of '
                  f'{args.episodes} episodes, recorder {"off" if args.no_record else "on"})')
        cpu = os.cpu_count()
        load = os.getloadavg()[0]
        print(f'machine: {cpu} cores, load average {load:.1f} at the end')
    return 0


if __name__ == '__main__':
    sys.exit(main())
