"""``ccrl study`` with one participant at the web station, driven through a real headless
Chromium by a scripted person: the study pauses, the experimenter's ``go`` file ends the
pause, the study shows the station's address (``p01 advises at <url>``, and ``url`` in
status.json), and the person answers every request on the page: with probability ``P`` an
optimal move by Q* (uniformly among tied ones), otherwise a uniformly random one of the six
(the reliable-rho model with rho = P), after ``DELAY`` seconds. ``ccrl analyze`` must then
find a person whose rho interval holds ``P`` and whose median response time is the delay's.
"""
from __future__ import annotations

import glob
import json
import re
import time

import numpy as np
import pytest
import yaml

pytest.importorskip('rclpy')

from conftest import PYTHON, REPO, wait_until
from station_browser import browser_or_skip, expert
from test_ros_study import CONDITIONS, analyse, run_study

pytestmark = pytest.mark.ros  # as test_station_session.py: `slow` is for tests without ROS

P = 0.8
DELAY = 0.3
"""Seconds the person looks at a request before answering (measured from when the page shows
it, so the response time is this plus the page's own latency)."""
TIMEOUT = 30.0
"""The station's wait for an answer: at 5 s a loaded machine drew some requests too late
(70 of 161 timed out in one run, and the session took 8 minutes instead of 2)."""


@pytest.fixture
def browser():
    yield from browser_or_skip()


def wait_for(cond, timeout: float, what: str, out) -> object:
    """Until ``cond()`` holds while the study runs (the suite's one wait)."""
    return wait_until(cond, timeout, what, seen=lambda: out.text,
                      give_up=lambda: out.proc.poll() is not None)


def status(folder) -> dict:
    try:
        return json.loads((folder / 'status.json').read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return {}


def test_a_person_at_the_station_advises_a_study_through_the_browser(tmp_path, ros_env,
                                                                     browser):
    import subprocess

    from ccrl_ros import protocol
    from ccrl_ros.bag.reader import iter_messages
    max_steps = 60
    proto = {'study': {'name': 'web', 'seed': 3, 'person': 'station'},
             'session': {'world': 'I', 'episodes': 5, 'env': {'max_steps': max_steps}},
             'system': {'nodes': {'station': {'timeout': TIMEOUT}}},
             'conditions': [CONDITIONS[0]], 'participants': ['p01']}
    path = tmp_path / 'protocol.yaml'
    path.write_text(yaml.safe_dump(proto))
    folder = tmp_path / 'study'
    out = run_study(ros_env, str(path), '--out', str(folder))
    wait_for(lambda: status(folder).get('state') == 'paused', 120, 'the pause', out)
    assert not glob.glob(str(folder / 'sessions' / 'p01' / '*' / '*'))   # nothing started
    (folder / 'go').write_text('')                       # the experimenter's page
    line = re.compile(r'^ccrl study: p01 advises at (http://\S+) ', re.M)
    shown = wait_for(lambda: line.search(out.text), 120, "the station's address", out)
    url = shown.group(1)
    assert re.fullmatch(r'http://127\.0\.0\.1:\d+/', url), url
    assert status(folder)['url'] == url and status(folder)['state'] == 'running'

    best = expert(max_steps)
    rng = np.random.default_rng(5)
    browser.open(url)
    given: dict[int, int] = {}
    for rid, cell in browser.requests(lambda: out.proc.poll() is None):
        move = int(rng.choice(best(cell)) if rng.random() < P else rng.integers(6))
        time.sleep(DELAY)
        if browser.click_while_waiting(rid, move):
            given[int(rid)] = move
    text = out.finish(timeout=120)
    assert out.proc.returncode == 0, text
    assert len(given) > 50, (len(given), text)

    doc = analyse(ros_env, folder)
    (who,) = doc['participants']
    assert who['id'] == 'p01' and who['kind'] == 'person', who
    rho = who['models']['reliable']['params']['rho']
    assert rho['low'] <= P <= rho['high'], rho
    extra = json.loads((folder / 'analysis' / 'study_extra.json').read_text())
    median = extra['participants'][0]['response']['response_s']['median']
    # The page's own latency (a request shown, a click sent) was 0.6-0.8 s here at 3 fps on
    # a loaded machine (medians 0.88 s and 1.13 s for a delay of 0.3 s).
    assert DELAY <= median < DELAY + 1.5, median
    (bag,) = glob.glob(str(folder / 'sessions' / 'p01' / '1-ccrl' / '*' / 'bag'))
    (config,) = [m.data for _t, _s, m in iter_messages(bag, ['/ccrl/session_config'])]
    assert protocol.session_config_study(config) == {
        'name': 'web', 'participant': 'p01', 'condition': 1, 'method': 'ccrl',
        'position': 1, 'of': 1}
    audit = subprocess.run([PYTHON, '-m', 'ccrl_ros.cli', 'audit', bag], env=ros_env, cwd=REPO,
                           capture_output=True, text=True, timeout=300)
    assert audit.returncode == 0, audit.stdout + audit.stderr
