"""What one more reader process costs a lockstep: a bare ping-pong over the nodes' QoS.

Two processes play the learner and the simulator without their work: ``ping`` publishes an
action (``std_msgs/Int32MultiArray``, reliable keep-all), ``pong`` answers each with an
observation (``std_msgs/Float64MultiArray`` of 9), ``ping`` sends the next one when it has
the answer; both use the EventsExecutor and the nodes' Fast DDS profile, as the nodes do.
Variants, interleaved (each repetition in a rotated order) on a ROS domain of their own:

* ``none``: nobody else listens;
* ``bare``: a third process subscribes to both topics raw with the recorder's QoS and
  throws every message away (the least any recorder process can cost: DDS delivery to it);
* ``poll``: the same, but no executor: every 10 ms it takes whatever is queued (one wake-up
  of its own per 10 ms instead of one per message);
* ``recorder``: the ccrl_ros recorder node writing its bag; ``recorder:NAME=VALUE,...``
  gives it parameters (e.g. ``recorder:take_batch=64``), or environment variables if the
  name is upper case (``recorder:CCRL_RECORDER_SPIN=once``).

Per session: round trips per second, and the CPU seconds of ping and pong (the publishers'
side) and of the third process (psutil), from just before the first round trip to just after
the last. ``ping`` checks the recorder's bag afterwards: every message must be in it.

    python benchmarks/reader_cost.py --reps 6 --trips 10000
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

TOPICS = ('/bench/action', '/bench/observation')


def _node(name: str):  # -> (rclpy, node, executor)
    import rclpy
    from rclpy.experimental import EventsExecutor
    from ccrl_ros.dds import use_profile
    use_profile()
    rclpy.init()
    node = rclpy.create_node(name)
    executor = EventsExecutor()
    executor.add_node(node)
    return rclpy, node, executor


def _cpu() -> float:
    """CPU seconds of this process (every thread) so far."""
    use = resource.getrusage(resource.RUSAGE_SELF)
    return use.ru_utime + use.ru_stime


def _qos():
    from ccrl_ros.nodes.common import LOCKSTEP
    return LOCKSTEP


def ping(trips: int, readers: int, report: str) -> None:
    from std_msgs.msg import Float64MultiArray, Int32MultiArray
    rclpy, node, executor = _node('ping')
    action = node.create_publisher(Int32MultiArray, TOPICS[0], _qos())
    state = {'n': 0, 't0': 0.0, 'cpu0': 0.0}

    def on_observation(_msg: Float64MultiArray) -> None:
        state['n'] += 1
        if state['n'] < trips:
            action.publish(Int32MultiArray(data=[state['n'], 0]))
    node.create_subscription(Float64MultiArray, TOPICS[1], on_observation, _qos())
    # Everyone matched on both topics before the first message (ping sees its own side;
    # pong checks the observation's readers before it answers the first action).
    end = time.monotonic() + 60
    while action.get_subscription_count() < readers and time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
    time.sleep(1.0)
    Path(report + '.started').touch()  # the session samples the third process's CPU now
    state['cpu0'], state['t0'] = _cpu(), time.monotonic()
    action.publish(Int32MultiArray(data=[0, 0]))
    while state['n'] < trips and time.monotonic() < end + 600:
        executor.spin_once(timeout_sec=1.0)
    elapsed, cpu = time.monotonic() - state['t0'], _cpu() - state['cpu0']
    from rclpy.duration import Duration
    action.wait_for_all_acked(Duration(seconds=10))
    Path(report + '.ended').touch()
    Path(report).write_text(json.dumps({'trips': state['n'], 'elapsed': elapsed, 'cpu': cpu}))
    node.destroy_node()
    rclpy.try_shutdown()


def pong(readers: int, report: str) -> None:
    from std_msgs.msg import Float64MultiArray, Int32MultiArray
    rclpy, node, executor = _node('pong')
    observation = node.create_publisher(Float64MultiArray, TOPICS[1], _qos())
    state: dict[str, float | None] = {'cpu0': None, 'n': 0}
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))

    def on_action(msg: Int32MultiArray) -> None:
        if state['cpu0'] is None:
            state['cpu0'] = _cpu()
        state['n'] = (state['n'] or 0) + 1
        observation.publish(Float64MultiArray(data=[float(msg.data[0])] * 9))
    node.create_subscription(Int32MultiArray, TOPICS[0], on_action, _qos())
    end = time.monotonic() + 60
    while observation.get_subscription_count() < readers and time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
    while not stop:
        executor.spin_once(timeout_sec=0.1)
    from rclpy.duration import Duration
    observation.wait_for_all_acked(Duration(seconds=10))
    Path(report).write_text(json.dumps({'cpu': _cpu() - (state['cpu0'] or _cpu()),
                                        'n': state['n']}))
    node.destroy_node()
    rclpy.try_shutdown()


def bare(report: str, poll: bool = False) -> None:
    from std_msgs.msg import Float64MultiArray, Int32MultiArray
    from ccrl_ros.nodes.recorder import QosChoice
    rclpy, node, executor = _node('bare')
    if poll:
        executor.remove_node(node)
    profile = QosChoice(reliable=True, latched=False).profile()
    counts = {t: 0 for t in TOPICS}

    def sink(topic: str):
        def take(_data: bytes) -> None:
            counts[topic] += 1
        return take
    subs = {topic: node.create_subscription(cls, topic, sink(topic), profile, raw=True)
            for topic, cls in zip(TOPICS, (Int32MultiArray, Float64MultiArray))}
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    while not stop:
        if not poll:
            executor.spin_once(timeout_sec=0.1)
            continue
        time.sleep(0.01)
        for topic, sub in subs.items():
            with sub.handle:
                while sub.handle.take_message(sub.msg_type, True) is not None:
                    counts[topic] += 1
    if poll:
        for topic, sub in subs.items():
            with sub.handle:
                while sub.handle.take_message(sub.msg_type, True) is not None:
                    counts[topic] += 1
    Path(report).write_text(json.dumps({'counts': counts}))
    node.destroy_node()
    rclpy.try_shutdown()


def session(kind: str, params: dict[str, str], trips: int, domain: int, tmp: Path) -> dict:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', ROS_DOMAIN_ID=str(domain),
               PYTHONPATH=str(REPO))
    me = [sys.executable, str(Path(__file__).resolve())]
    readers = 1 if kind == 'none' else 2
    third = None
    bag = tmp / f'bag_{time.monotonic_ns()}'
    if kind in ('bare', 'poll'):
        third = subprocess.Popen(me + ['--role', kind, '--report', str(tmp / 'third.json')],
                                 env=env)
    elif kind == 'recorder':
        from ccrl_ros.dds import RECORDER_LEASE, dds_profile_path
        argv = [sys.executable, '-m', 'ccrl_ros.nodes.recorder', '--ros-args', '-p',
                f'bag_path:={bag}']
        extra = {}
        for name, value in params.items():
            if name.isupper():
                extra[name] = value
            else:
                argv += ['-p', f'{name}:={value}']
        third = subprocess.Popen(argv, env=dict(
            env, FASTRTPS_DEFAULT_PROFILES_FILE=dds_profile_path(RECORDER_LEASE), **extra),
            cwd=REPO, stderr=subprocess.DEVNULL)
    pong_p = subprocess.Popen(me + ['--role', 'pong', '--readers', str(readers),
                                    '--report', str(tmp / 'pong.json')], env=env)
    ping_p = subprocess.Popen(me + ['--role', 'ping', '--readers', str(readers),
                                    '--trips', str(trips), '--report',
                                    str(tmp / 'ping.json')], env=env)
    third_cpu = []
    try:
        import psutil
        watched = psutil.Process(third.pid) if third is not None else None
        for mark in ('.started', '.ended'):
            while not (tmp / f'ping.json{mark}').exists() and ping_p.poll() is None:
                time.sleep(0.002)
            if watched is not None:
                times = watched.cpu_times()
                third_cpu.append(times.user + times.system)
        ping_p.wait(timeout=900)
    finally:
        for proc in (pong_p, third):
            if proc is not None and proc.poll() is None:
                proc.send_signal(signal.SIGTERM if proc is pong_p or kind != 'recorder'
                                 else signal.SIGINT)
        for proc in (ping_p, pong_p, third):
            if proc is not None:
                try:
                    proc.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
    got = json.loads((tmp / 'ping.json').read_text())
    row = {'rate': got['trips'] / got['elapsed'], 'ping_cpu': got['cpu'],
           'pong_cpu': json.loads((tmp / 'pong.json').read_text())['cpu']}
    if len(third_cpu) == 2:
        row['third_cpu'] = third_cpu[1] - third_cpu[0]
    if kind in ('bare', 'poll'):
        third_rep = json.loads((tmp / 'third.json').read_text())
        row['lost'] = [f'{t}: {n} of {trips}' for t, n in third_rep['counts'].items()
                       if n != trips]
    elif kind == 'recorder':
        from ccrl_ros.bag.reader import open_bag
        with open_bag(bag) as opened:
            counts = opened.counts
        row['lost'] = [f'{t}: {counts.get(t, 0)} of {trips}' for t in TOPICS
                       if counts.get(t, 0) != trips]
    for name in ('ping.json', 'pong.json', 'third.json', 'ping.json.started',
                 'ping.json.ended'):
        (tmp / name).unlink(missing_ok=True)
    return row


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--role', choices=['ping', 'pong', 'bare', 'poll'], help=argparse.SUPPRESS)
    p.add_argument('--report', help=argparse.SUPPRESS)
    p.add_argument('--readers', type=int, default=1, help=argparse.SUPPRESS)
    p.add_argument('--trips', type=int, default=10000, help='round trips per session')
    p.add_argument('--reps', type=int, default=5)
    p.add_argument('--variants', nargs='+', default=['none', 'bare', 'recorder'],
                   help='none, bare, poll, recorder, recorder:NAME=VALUE,...')
    p.add_argument('--domain-id', type=int, default=None)
    args = p.parse_args()
    if args.role == 'ping':
        ping(args.trips, args.readers, args.report)
        return 0
    if args.role == 'pong':
        pong(args.readers, args.report)
        return 0
    if args.role in ('bare', 'poll'):
        bare(args.report, poll=args.role == 'poll')
        return 0
    sys.path.insert(0, str(REPO / 'benchmarks'))
    from ros_system import claim_domain
    domain, lock = ((args.domain_id, None) if args.domain_id is not None
                    else claim_domain())
    specs = {}
    for v in args.variants:
        kind, _, extra = v.partition(':')
        if kind not in ('none', 'bare', 'poll', 'recorder'):
            raise SystemExit(f'--variants: {v!r}: expected none, bare, poll or recorder[:N=V]')
        specs[v] = (kind, dict(i.split('=', 1) for i in extra.split(',') if i))
    rows: dict[str, list[dict]] = {v: [] for v in args.variants}
    print(f'{args.trips} round trips per session, ROS domain {domain}, {args.reps} '
          f'repetitions, interleaved; load {os.getloadavg()[0]:.1f}', flush=True)
    with tempfile.TemporaryDirectory(prefix='ccrl_readers_') as tmp:
        for rep in range(args.reps):
            k = rep % len(args.variants)
            for v in args.variants[k:] + args.variants[:k]:
                row = session(*specs[v], args.trips, domain, Path(tmp))
                rows[v].append(row)
                third = (f', third {row["third_cpu"]:.2f}' if row.get('third_cpu') is not None
                         else '')
                lost = (f', lost: {"; ".join(row["lost"]) or "nothing"}' if 'lost' in row
                        else '')
                print(f'rep {rep} {v:10s}: {row["rate"]:6.0f} trips/s; CPU s ping '
                      f'{row["ping_cpu"]:.2f}, pong {row["pong_cpu"]:.2f}{third}{lost}',
                      flush=True)
    if lock is not None:
        os.close(lock)
    print()
    base = args.variants[0]
    for v in args.variants:
        med = statistics.median
        print(f'{v:10s}: median {med(r["rate"] for r in rows[v]):6.0f} trips/s; CPU us per '
              f'trip, median: ping {med(r["ping_cpu"] for r in rows[v]) / args.trips * 1e6:.0f}'
              f', pong {med(r["pong_cpu"] for r in rows[v]) / args.trips * 1e6:.0f}' + (
                  f', third {med(t) / args.trips * 1e6:.0f}'
                  if (t := [r['third_cpu'] for r in rows[v] if r.get('third_cpu') is not None])
                  else ''))
        if v != base:
            ratios = [r['rate'] / b['rate'] for r, b in zip(rows[v], rows[base])]
            print(f'{"":10s}  / {base}: median {statistics.median(ratios):.3f} (min '
                  f'{min(ratios):.3f}, max {max(ratios):.3f}, n {len(ratios)})')
    print(f'machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} at the end')
    return 0


if __name__ == '__main__':
    sys.exit(main())
