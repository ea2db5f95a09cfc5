"""A person advises a whole real session from the station's page, in a real headless Chromium.

``ccrl launch --advisor station`` runs the system; a scripted person reads the page (the
request's id and cell from ``data-request-id`` / ``data-cell``) and answers as an expert:
the optimal move by Q* (by click or by its key), now and then "no advice". The bag must then
audit as conforming, hold every answer given, and ``ccrl analyze`` must find an expert.
"""
from __future__ import annotations

import json
import re

import pytest

from conftest import session_dir, start_launch, wait_until
from station_browser import START_LINE, browser_or_skip, expert

pytest.importorskip('rclpy')

pytestmark = pytest.mark.ros

NO_ADVICE_EVERY = 17
"""Every 17th request the person answers "no advice" (the button), the rest a move."""


@pytest.fixture
def browser():
    yield from browser_or_skip()


def wait_start_line(out, timeout: float = 120.0) -> str:
    """The URL of the station's start line, once the launch has printed it."""
    def found():
        return next((m for m in map(START_LINE.match, (ln.strip() for ln in list(out.lines)))
                     if m), None)
    m = wait_until(found, timeout, 'the station start line', seen=lambda: out.text,
                   give_up=lambda: out.proc.poll() is not None)
    assert m.group(1) == 'advisor', m.group(0)
    return m.group(2)


def test_a_scripted_expert_advises_a_whole_session_through_the_page(tmp_path, ros_env,
                                                                    browser):
    from ccrl_ros import cli
    episodes, max_steps = 4, 40
    system = {'session': {'world': 'I', 'episodes': episodes, 'seed': 3,
                          'env': {'max_steps': max_steps},
                          'method': {'method': 'ccrl', 'k': 2, 'lam': 1.0,
                                     'omega': float('inf'), 'warmup': 'guided',
                                     'convergence': 'off'}},
              'advisor': 'station', 'nodes': {'station': {'timeout': 60.0}}}
    out = start_launch(tmp_path, ros_env, system)
    url = wait_start_line(out)
    assert re.fullmatch(r'http://127\.0\.0\.1:\d+/', url), url
    best = expert(max_steps)
    browser.open(url)
    given: dict[int, int | None] = {}
    for rid, cell in browser.requests(lambda: out.proc.poll() is None):
        n = len(given) + 1
        if n % NO_ADVICE_EVERY == 0:
            move: int | None = None
            browser.click_move('none')
        else:
            move = best(cell)[0]
            if n % 3 == 0:
                browser.press('wsadeq'[move])
            else:
                browser.click_move(move)
        given[int(rid)] = move
    text = out.finish(timeout=60)
    assert out.proc.returncode == 0, text
    assert len(given) > 40, (len(given), text)
    bag = session_dir(tmp_path) / 'bag'
    assert cli.main(['audit', str(bag)]) == 0
    from ccrl_ros.analysis.runs.bag_episodes import load_run
    calls = [c for ep in load_run(bag).episodes for cs in ep.calls.values() for c in cs]
    by_id = {c.request_id: c for c in calls}
    # Every answer the person gave is in the bag, as given (the last may have been cut by the
    # session's end only if the learner had stopped asking).
    assert set(given) <= set(by_id), sorted(set(given) - set(by_id))
    assert all(by_id[rid].move == move for rid, move in given.items())
    assert all(c.request_id in given for c in calls if c.move is not None)
    code = cli.main(['analyze', str(bag), '--out', str(tmp_path / 'out'), '--match-sessions',
                     '0'])
    assert code == 0
    doc = json.loads((tmp_path / 'out' / 'measures.json').read_text())['advisor_skill']
    (adv,) = doc['advisors']
    skill = adv['skill']
    moved = [m for m in given.values() if m is not None]
    assert skill['counts']['fitted'] == len(moved)
    assert skill['optimal_share'] == 1.0
    assert skill['scale'].startswith('expert'), skill['scale']
    assert adv['human']['by_reply'].get('declined', 0) == len(given) - len(moved)
