"""The station's screenshots in docs/figures/: a real session, a limited-view advisor, a
scripted expert at the person's page and the experimenter's page beside it.

    python benchmarks/station_figures.py --out docs/figures        # domain 222

Runs ``ccrl launch --advisor station`` (world I, CCRL guided from the start, advisor 0 with
``view: limited``), answers every request on the page with the optimal move, takes
``station_person.png`` while request ``--shot-at`` (of those the person is asked) waits, and
``station_experimenter.png`` two requests later.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
import yaml

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(REPO, 'test'))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--out', default=os.path.join(REPO, 'docs', 'figures'))
    ap.add_argument('--domain', type=int, default=222)
    ap.add_argument('--episodes', type=int, default=8)
    ap.add_argument('--shot-at', type=int, default=6)
    args = ap.parse_args()
    from ccrl_ros.config import AdvisorConfig, EnvConfig
    from ccrl_ros.core.world import load_world, optimal_q
    from station_browser import START_LINE, Browser
    tmp = tempfile.mkdtemp(prefix='ccrl-figures-')
    system = {'session': {'world': 'I', 'episodes': args.episodes, 'seed': 5,
                          'env': {'max_steps': 60},
                          'advisor': {'view': 'limited'},
                          'method': {'method': 'ccrl', 'k': 2, 'lam': 0.05, 'omega': 3.0,
                                     'warmup': 'guided', 'convergence': 'off'}},
              'advisor': 'station', 'out_dir': os.path.join(tmp, 'runs'),
              'nodes': {'station': {'timeout': 30.0, 'fps': 5}}}
    path = os.path.join(tmp, 'system.yaml')
    with open(path, 'w', encoding='utf-8') as f:
        yaml.safe_dump(system, f)
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               ROS_DOMAIN_ID=str(args.domain))
    log = os.path.join(tmp, 'launch.out')
    proc = subprocess.Popen([sys.executable, '-m', 'ccrl_ros.cli', 'launch', path,
                             '--domain-id', str(args.domain)], env=env, cwd=REPO,
                            stdout=open(log, 'w'), stderr=subprocess.STDOUT)
    person = experimenter = None
    try:
        url = ''
        while not url:
            for line in open(log, encoding='utf-8').read().splitlines():
                m = START_LINE.match(line.strip())
                if m:
                    url = m.group(2)
            if proc.poll() is not None:
                raise SystemExit(open(log).read())
            time.sleep(0.1)
        world = load_world('I')
        q = optimal_q(world.compile(EnvConfig(max_steps=60)), AdvisorConfig().gamma)
        person, experimenter = Browser(1400, 900), Browser(1300, 1050)
        person.open(url)
        experimenter.driver.get(url + 'experimenter')
        asked, last = 0, ''
        while proc.poll() is None:
            try:
                rid = person.wait_request(last, timeout=2.0)
            except AssertionError:
                continue
            info = person.request_info()
            if info['id'] != rid or not info['cell']:
                continue
            asked += 1
            if asked == args.shot_at:
                time.sleep(1.5)  # the beep's pulse and the scene settled
                person.driver.save_screenshot(os.path.join(args.out, 'station_person.png'))
            if asked == args.shot_at + 2:
                experimenter.driver.save_screenshot(os.path.join(args.out,
                                                                 'station_experimenter.png'))
            cell = [int(c) for c in info['cell'].split(',')]
            row = q[world.index(cell)]
            person.click_move(int(np.flatnonzero(row >= row.max() - 1e-9)[0]))
            last = rid
        print(f'{asked} requests asked of the person; screenshots in {args.out}; '
              f'session in {tmp}')
        return proc.wait()
    finally:
        for b in (person, experimenter):
            if b is not None:
                b.close()
        if proc.poll() is None:
            proc.terminate()


if __name__ == '__main__':
    sys.exit(main())
