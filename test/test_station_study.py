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

from conftest import PYTHON, REPO
from station_browser import Browser, why_no_browser
from test_ros_study import CONDITIONS, analyse, run_study

pytestmark = pytest.mark.ros  # as test_station_session.py: `slow` is for tests without ROS

P = 0.8
DELAY = 0.3
"""Seconds the person looks at a request before answering (measured from when the page shows
it, so the response time is this plus the page's own latency)."""
FPS = 3
TIMEOUT = 30.0
"""The station's wait for an answer: at 5 s a loaded machine drew some requests too late
(70 of 161 timed out in one run, and the session took 8 minutes instead of 2)."""
"""The scene's frame rate (test_station_session.py says why it is low)."""


@pytest.fixture
def browser():
    why = why_no_browser()
    if why:
        pytest.skip(f'no browser for the station tests: {why}')
    b = Browser()
    try:
        yield b
    finally:
        b.close()


def wait_until(cond, timeout: float, what: str, out) -> object:
    deadline = time.monotonic() + timeout
    while True:
        value = cond()
        if value:
            return value
        assert out.proc.poll() is None, f'the study exited before {what}:\n{out.text}'
        assert time.monotonic() < deadline, f'timed out waiting for {what}:\n{out.text}'
        time.sleep(0.05)


def click(browser: Browser, rid: str, move: int) -> bool:
    """Click ``move`` for request ``rid``; False if the page moved on meanwhile (the page
    redraws its buttons when a request ends: a stale button is retried while ``rid`` waits)."""
    from selenium.common.exceptions import StaleElementReferenceException
    for _ in range(5):
        if browser.request_id() != rid:
            return False
        try:
            browser.click_move(move)
            return True
        except StaleElementReferenceException:
            continue
    return False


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
    from ccrl_ros.config import AdvisorConfig, EnvConfig
    from ccrl_ros.core.world import load_world, optimal_q
    max_steps = 60
    proto = {'study': {'name': 'web', 'seed': 3, 'person': 'station'},
             'session': {'world': 'I', 'episodes': 5, 'env': {'max_steps': max_steps}},
             'system': {'nodes': {'station': {'timeout': TIMEOUT, 'fps': FPS}}},
             'conditions': [CONDITIONS[0]], 'participants': ['p01']}
    path = tmp_path / 'protocol.yaml'
    path.write_text(yaml.safe_dump(proto))
    folder = tmp_path / 'study'
    out = run_study(ros_env, str(path), '--out', str(folder))
    wait_until(lambda: status(folder).get('state') == 'paused', 120, 'the pause', out)
    assert not glob.glob(str(folder / 'sessions' / 'p01' / '*' / '*'))   # nothing started
    (folder / 'go').write_text('')                       # the experimenter's page
    line = re.compile(r'^ccrl study: p01 advises at (http://\S+) ', re.M)
    shown = wait_until(lambda: line.search(out.text), 120, "the station's address", out)
    url = shown.group(1)
    assert re.fullmatch(r'http://127\.0\.0\.1:\d+/', url), url
    assert status(folder)['url'] == url and status(folder)['state'] == 'running'

    world = load_world('I')
    q = optimal_q(world.compile(EnvConfig(max_steps=max_steps)), AdvisorConfig().gamma)
    rng = np.random.default_rng(5)
    browser.open(url)
    given: dict[int, int] = {}
    last = ''
    while out.proc.poll() is None:
        try:
            rid = browser.wait_request(last, timeout=3.0)
        except AssertionError:
            continue  # the session may be over: the loop's test says so
        info = browser.request_info()
        if info['id'] != rid or not info['cell']:
            continue
        row = q[world.index([int(c) for c in info['cell'].split(',')])]
        best = np.flatnonzero(row >= row.max() - 1e-9)
        move = int(rng.choice(best) if rng.random() < P else rng.integers(6))
        time.sleep(DELAY)
        if click(browser, rid, move):
            given[int(rid)] = move
        last = rid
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
