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

The recorder's cost, before and after a change, on one machine in one run:

    python benchmarks/ros_system.py --compare-recorder --baseline main --reps 6

runs the same session (``--methods``' first, seed 0) ``--reps`` times in each variant:
``off`` (no recorder), ``before`` (the whole system as of git revision ``--baseline``,
exported to a temporary folder and run from there) and ``after`` (this checkout);
``--variants`` may add ``after:VAR=VALUE`` (this checkout with an extra environment, e.g.
``CCRL_EXECUTOR=single``) and ``after:recorder.NAME=VALUE`` (a recorder parameter, given in
the system file's ``nodes: recorder:``, e.g. ``after:recorder.nice=0``), several joined by
commas. The variants are interleaved (each repetition runs them in a
rotated order, so that a change of the machine's load hits all alike). Per variant it prints
the median rate with its range, the median CPU time per session of the learner, simulator and
recorder processes (start-up included), and whether every message reached the bag (actions
and observations = episodes + steps, one summary and one decision per episode); then the
paired ratios to ``off`` of each repetition (median and range), which is the number to
compare on a machine shared with others (and of the learner and simulator CPU per session, less
exposed to that load than the rate). The ROS domain is one of 120-199 that no test suite
holds (test/conftest.py's lock files), so no other run on this machine talks into it.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parent.parent
NODES_TIMED = ('learner', 'simulator', 'advisor', 'supervisor', 'recorder')
"""Nodes whose CPU time is sampled per session (psutil), start-up included."""


def session_doc(method: str, seed: int, episodes: int) -> dict:
    session = {'world': 'I', 'episodes': episodes, 'seed': seed,
               'method': {'method': method}, 'advisor': {'tau': 0.01}}
    if method == 'two_advisors':
        del session['advisor']
        session['advisors'] = [{'tau': 0.01, 'view': 'limited'}, {'tau': 1.0, 'view': 'full'}]
        session['method'] = {'method': 'ccrl', 'omega': 5.0}
    return session


class CpuWatch(threading.Thread):
    """Samples the CPU time of every process below ``pid`` until it exits (psutil)."""

    def __init__(self, pid: int) -> None:
        super().__init__(daemon=True)
        self.pid = pid
        self.cpu: dict[int, tuple[str, float]] = {}

    def run(self) -> None:
        try:
            import psutil
        except ImportError:
            return
        try:
            top = psutil.Process(self.pid)
            while top.is_running() and top.status() != psutil.STATUS_ZOMBIE:
                for child in top.children(recursive=True):
                    try:
                        cmd = ' '.join(child.cmdline())
                        times = child.cpu_times()
                        self.cpu[child.pid] = (cmd, times.user + times.system)
                    except psutil.Error:
                        pass
                time.sleep(0.1)
        except psutil.Error:
            return

    def node_cpu(self, node: str) -> float | None:
        found = [cpu for cmd, cpu in self.cpu.values() if f'ccrl_ros.nodes.{node} ' in cmd + ' ']
        return sum(found) if found else None


def claim_domain() -> tuple[int, int]:
    """A ROS domain in 120-199 that no test suite on this machine uses right now: the lock
    files of test/conftest.py (the lock is held until the returned fd is closed)."""
    from ccrl_ros.launcher.processes import claim_free_domain
    try:
        return claim_free_domain(range(120, 200), '/tmp/ccrl_ros_test_domains')
    except RuntimeError as err:
        raise SystemExit(str(err)) from None


def run(method: str, seed: int, episodes: int, record: bool, domain: int, out: Path,
        tree: Path = REPO, extra_env: dict | None = None,
        recorder: dict | None = None) -> dict:
    system = {'session': session_doc(method, seed, episodes), 'record': record,
              'out_dir': str(out)}
    if recorder:
        system['nodes'] = {'recorder': dict(recorder)}
    path = out / f'system_{method}_{seed}_{time.monotonic_ns()}.yaml'
    path.write_text(yaml.safe_dump(system))
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               ROS_DOMAIN_ID=str(domain), PYTHONPATH=str(tree), **(extra_env or {}))
    before = set(out.glob('I_*'))
    t0 = time.monotonic()
    proc = subprocess.Popen([sys.executable, '-m', 'ccrl_ros.cli', 'launch', str(path),
                             '--domain-id', str(domain), '--quiet'], env=env, cwd=tree,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    watch = CpuWatch(proc.pid)
    watch.start()
    try:
        _out, err = proc.communicate(timeout=1800)
    finally:
        if proc.poll() is None:
            proc.kill()
    watch.join(timeout=5)
    wall = time.monotonic() - t0
    if proc.returncode != 0:
        raise SystemExit(f'ccrl launch failed ({proc.returncode}): {err.strip()}')
    (run_dir,) = set(out.glob('I_*')) - before
    res = json.loads((run_dir / 'results.json').read_text())
    row = {'method': method, 'seed': seed, 'steps': res['total_steps'],
           'session_s': res['elapsed_s'], 'rate': res['steps_per_s'], 'wall_s': wall,
           'requests': sum(e['requests'] for e in res['episodes']),
           'episodes': len(res['episodes']), 'recorder_cpu_s': watch.node_cpu('recorder'),
           'cpu_s': {n: watch.node_cpu(n) for n in NODES_TIMED}}
    bag = run_dir / 'bag'
    if record and (bag / 'metadata.yaml').exists():
        meta = yaml.safe_load((bag / 'metadata.yaml').read_text())
        row['bag_messages'] = meta['rosbag2_bagfile_information']['message_count']
        row['bag_mb'] = sum(f.stat().st_size for f in bag.iterdir()) / 1e6
        row['lost'] = lost_messages(bag, row['episodes'], row['steps'])
    return row


def lost_messages(bag: Path, episodes: int, steps: int) -> list[str]:
    """What the bag lacks of the lockstep: actions and observations (one per step and one
    reset per episode), summaries and decisions (one per episode)."""
    sys.path.insert(0, str(REPO))
    from ccrl_ros.bag.reader import open_bag
    with open_bag(bag) as opened:
        counts = opened.counts
        warnings = list(opened.warnings)
    want = {'/ccrl/action': episodes + steps, '/ccrl/observation': episodes + steps,
            '/ccrl/episode_summary': episodes, '/ccrl/mode': episodes}
    out = [f'{t}: {counts.get(t, 0)} of {n}' for t, n in want.items() if counts.get(t, 0) != n]
    return out + warnings


def export_tree(rev: str, dest: Path) -> Path:
    """The repository as of ``rev`` (git archive), for the 'before' variant."""
    dest.mkdir(parents=True)
    archive = subprocess.run(['git', '-C', str(REPO), 'archive', rev], check=True,
                             capture_output=True).stdout
    subprocess.run(['tar', '-x', '-C', str(dest)], input=archive, check=True)
    return dest


def spread(values: list[float]) -> str:
    return (f'{statistics.median(values):.3f} (min {min(values):.3f}, max {max(values):.3f}, '
            f'n {len(values)})')


def parse_variant(spec: str) -> tuple[str, dict[str, str], dict[str, object]]:
    """``off``, ``before``, ``after`` or ``after:NAME=VALUE,...``: an extra environment
    variable, or with ``recorder.NAME`` a recorder parameter (its value read as YAML)."""
    kind, _, extra = spec.partition(':')
    if kind not in ('off', 'before', 'after'):
        raise SystemExit(f'--variants: {spec!r}: expected off, before or after[:VAR=VALUE]')
    env: dict[str, str] = {}
    recorder: dict[str, object] = {}
    for item in (i for i in extra.split(',') if i):
        name, sep, value = item.partition('=')
        if not sep:
            raise SystemExit(f'--variants: {spec!r}: {item!r} is not NAME=VALUE')
        if name.startswith('recorder.'):
            recorder[name[len('recorder.'):]] = yaml.safe_load(value)
        else:
            env[name] = value
    return kind, env, recorder


def compare_recorder(args: argparse.Namespace) -> int:
    method = args.methods[0]
    rev = subprocess.run(['git', '-C', str(REPO), 'rev-parse', '--short', args.baseline],
                         check=True, capture_output=True, text=True).stdout.strip()
    head = subprocess.run(['git', '-C', str(REPO), 'rev-parse', '--short', 'HEAD'],
                          check=True, capture_output=True, text=True).stdout.strip()
    variants = list(args.variants)
    specs = {v: parse_variant(v) for v in variants}
    rows: dict[str, list[dict]] = {v: [] for v in variants}
    domain, lock = (args.domain_id, None) if args.domain_id is not None else claim_domain()
    with tempfile.TemporaryDirectory(prefix='ccrl_bench_') as tmp:
        old = export_tree(args.baseline, Path(tmp) / 'before_tree')
        print(f'{method}, {args.episodes} episodes, seed 0, ROS domain {domain}; before = '
              f'{args.baseline} ({rev}), after = this checkout (HEAD {head}, with its '
              f'changes); {args.reps} repetitions, interleaved', flush=True)
        for rep in range(args.reps):
            k = rep % len(variants)
            for variant in variants[k:] + variants[:k]:
                kind, env, params = specs[variant]
                out = Path(tmp) / f'v{variants.index(variant)}_rep{rep}'
                out.mkdir(parents=True)
                row = run(method, 0, args.episodes, kind != 'off', domain, out,
                          tree=old if kind == 'before' else REPO, extra_env=env,
                          recorder=params)
                rows[variant].append(row)
                rec = (f', recorder {row["recorder_cpu_s"]:.2f} s CPU'
                       if row.get('recorder_cpu_s') is not None else '')
                lost = ('' if kind == 'off' else
                        f', lost: {"; ".join(row["lost"]) or "nothing"}' if 'lost' in row
                        else ', no closed bag')
                print(f'rep {rep} {variant:6s}: {row["rate"]:6.0f} steps/s ({row["steps"]} '
                      f'steps in {row["session_s"]:.2f} s{rec}{lost})', flush=True)
    if lock is not None:
        os.close(lock)
    print()
    for variant in variants:
        rates = [r['rate'] for r in rows[variant]]
        print(f'{variant:6s}: median {statistics.median(rates):6.0f} steps/s (min '
              f'{min(rates):.0f}, max {max(rates):.0f}); CPU s per session, median: ' + ', '.join(
                  f'{node} {statistics.median(cpu):.2f}' for node in NODES_TIMED
                  if (cpu := [r['cpu_s'][node] for r in rows[variant]
                              if r['cpu_s'].get(node) is not None])))
    # Paired ratios: to ``off``, and the variants of this checkout to plain ``after``.
    bases = [b for b in (next((v for v in variants if specs[v][0] == 'off'), None),
                         'after' if 'after' in variants else None) if b is not None]
    for base in bases:
        for variant in variants:
            if variant == base or (base == 'after' and specs[variant][0] != 'after'):
                continue
            ratios = [r['rate'] / o['rate'] for r, o in zip(rows[variant], rows[base])]
            print(f'{variant} / {base}: {spread(ratios)}')
            # What the lockstep's own processes spend: less exposed to the machine's other
            # load than the rate (a busy core slows a step, but does not add CPU time to it).
            cpu = [lockstep_cpu(r) / lockstep_cpu(o) for r, o in zip(rows[variant], rows[base])
                   if lockstep_cpu(r) and lockstep_cpu(o)]
            if cpu:
                print(f'{variant} / {base}, CPU of learner + simulator: {spread(cpu)}')
    for variant in variants:
        if specs[variant][0] != 'off':
            whole = sum(1 for r in rows[variant] if not r.get('lost', ['no bag']))
            print(f'{variant}: {whole}/{args.reps} bags with every message')
    print(f'machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} at the end')
    return 0


def lockstep_cpu(row: dict) -> float:
    """CPU seconds of the learner and the simulator in one session (0 if not measured)."""
    cpu = row.get('cpu_s', {})
    if cpu.get('learner') is None or cpu.get('simulator') is None:
        return 0.0
    return float(cpu['learner'] + cpu['simulator'])


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--methods', nargs='+', default=['ccrl', 'autonomous', 'ia'])
    p.add_argument('--seeds', type=int, default=2)
    p.add_argument('--episodes', type=int, default=200)
    p.add_argument('--no-record', action='store_true')
    p.add_argument('--domain-id', type=int, default=None,
                   help="default: a free one of 120-199 (test/conftest.py's locks)")
    p.add_argument('--compare-recorder', action='store_true',
                   help='off / before / after, interleaved (see the module docstring)')
    p.add_argument('--baseline', default='main', help='git revision of "before"')
    p.add_argument('--reps', type=int, default=5, help='repetitions of each variant')
    p.add_argument('--variants', nargs='+', default=['off', 'before', 'after'],
                   help='off, before, after, after:VAR=VALUE (extra environment), '
                   'after:recorder.NAME=VALUE (a recorder parameter)')
    args = p.parse_args()
    if args.compare_recorder:
        return compare_recorder(args)
    lock = None
    if args.domain_id is None:
        args.domain_id, lock = claim_domain()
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
