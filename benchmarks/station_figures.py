"""The station's screenshots in docs/figures/: a real session, a limited-view advisor, a
scripted expert at the person's page and the experimenter's page beside it.

    python benchmarks/station_figures.py --out docs/figures        # domain 222

Runs ``ccrl launch --advisor station`` (world I, CCRL guided from the start, advisor 0 with
``view: limited``), answers every request on the page with the optimal move, and once the
experimenter's page shows an IR (episode ``--shot-from`` on, after 2K episodes) and charts
two episodes of it, takes both pages at one moment while a request inside the view waits:
``station_person.png`` and ``station_experimenter.png``.
"""
from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time

import yaml

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(REPO, 'test'))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--out', default=os.path.join(REPO, 'docs', 'figures'))
    ap.add_argument('--domain', type=int, default=222)
    ap.add_argument('--episodes', type=int, default=10)
    ap.add_argument('--shot-from', type=int, default=7)
    args = ap.parse_args()
    from station_browser import START_LINE, Browser, expert
    tmp = tempfile.mkdtemp(prefix='ccrl-figures-')
    system = {'session': {'world': 'I', 'episodes': args.episodes, 'seed': 5,
                          'env': {'max_steps': 60},
                          'advisor': {'view': 'limited'},
                          'method': {'method': 'ccrl', 'k': 2, 'lam': 0.5, 'omega': 3.0,
                                     'warmup': 'guided', 'convergence': 'off'}},
              'advisor': 'station', 'out_dir': os.path.join(tmp, 'runs'),
              'nodes': {'station': {'timeout': 30.0}}}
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
        best = expert(60)
        person, experimenter = Browser(1400, 900), Browser(1300, 1050)
        person.open(url)
        experimenter.driver.get(url + 'experimenter')
        asked, shot = 0, False

        def later_in_session() -> bool:
            head = experimenter.driver.execute_script(
                "const h = document.querySelector('[data-experimenter=head]');"
                "return h ? h.innerText : '';")
            m = re.match(r'episode (\d+): .*\| IR (\S+) ', head)
            if m is None:
                return False
            return int(m.group(1)) >= args.shot_from and m.group(2) != 'undefined'
        for rid, cell in person.requests(lambda: proc.poll() is None):
            asked += 1
            if not shot and later_in_session():
                shot = True
                time.sleep(1.5)  # the beep's pulse and the scene settled
                person.driver.save_screenshot(os.path.join(args.out, 'station_person.png'))
                experimenter.driver.save_screenshot(os.path.join(args.out,
                                                                 'station_experimenter.png'))
                print(f'screenshots at request {rid} (cell {cell})', flush=True)
            person.click_while_waiting(rid, best(cell)[0])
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
