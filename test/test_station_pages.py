"""The station's pages in a real headless Chromium against a real station process: reload,
two pages, refused answers, timeouts and superseding, the limited view, the token.

The test plays the learner (a request_advice client, ``station_browser.Asker``) and one or two
persons (browsers); the station is its own process, as ``ros2 run ccrl_ros station`` starts it.
"""
from __future__ import annotations

import pytest

from conftest import node_cmd, start, wait_for_text
from ccrl_ros.nodes.station_desk import KEYS
from station_browser import Asker, Browser, start_line, why_no_browser

pytest.importorskip('rclpy')

pytestmark = pytest.mark.ros


@pytest.fixture
def browsers():
    why = why_no_browser()
    if why:
        pytest.skip(f'no browser for the station tests: {why}')
    opened: list[Browser] = []

    def new() -> Browser:
        opened.append(Browser())
        return opened[-1]
    try:
        yield new
    finally:
        for b in opened:
            b.close()


def station(tmp_path, ros_env, *params: str):
    log = tmp_path / 'station.log'
    args = ['-r', '__ns:=/st']
    for p in params:
        args += ['-p', p]
    proc = start(node_cmd('station', *args), ros_env, str(log))
    name, url = start_line(str(log), 120.0, proc)
    return proc, log, name, url


def outcome(b: Browser) -> str:
    return b.driver.execute_script(
        "return Array.from(document.querySelectorAll('.text-grey-8')).map(e => e.innerText)"
        ".join(' ');")


def drawn(page: Browser, ticks_after: int) -> list[int]:
    """[frames drawn, loop ticks] of the page's scene once its loop has ticked ``ticks_after``
    more times."""
    def counts() -> list[int]:
        return page.driver.execute_script('return [window.stationFrames, window.stationTicks];')
    start = counts()[1]
    return page.wait(lambda: (lambda c: c if c[1] >= start + ticks_after else None)(counts()),
                     60, f'{ticks_after} ticks of the scene')


def wait_log(log, text: str, timeout: float = 20.0) -> None:
    """Until the station's log holds ``text`` (the suite's one wait)."""
    wait_for_text(log, text, timeout)


def test_two_pages_a_reload_and_every_refused_answer(tmp_path, ros_env, rclpy_context,
                                                     browsers):
    # A long timeout: a reload under load takes seconds (the timeout: test_the_limited_view).
    proc, log, name, url = station(tmp_path, ros_env, 'timeout:=120.0')
    assert name == 'advisor' and url.startswith('http://127.0.0.1:') and url.endswith('/')
    asker = Asker(rclpy_context, '/st')
    a, b = browsers(), browsers()
    a.open(url)
    b.open(url)
    try:
        assert a.request_id() == '' and b.request_id() == ''
        # A request shows on both pages, with the visible change; a reload shows it again.
        future, rid, _ = asker.ask((6, 4, 9))
        a.wait_request()
        b.wait_request()
        info = a.request_info()
        assert info['id'] == str(rid) and info['waiting'] and info['cell'] == '6,4,9'
        assert 'free' in info['moves']['0']['text'] and 'wall' in info['moves']['4']['text']
        assert str(rid) in info['shown']  # the page noted it (and beeped)
        old_key = info['key']
        a.driver.refresh()
        a.open(url)
        assert a.wait_request() == str(rid)
        # The first answer counts; the other page shows it.
        b.click_move(2)
        assert asker.reply(future) == (True, f'request_id={rid} action=2')
        a.wait(lambda: a.request_id() == '', 10, 'page A clears the request')
        a.wait(lambda: f'request {rid}: advice left (2)' in outcome(a), 10, 'the outcome')
        # A late answer from page A (its old request and key): refused, logged.
        a.send({'request_id': rid, 'key': old_key, 'move': 0})
        wait_log(log, f'refused: request {rid}: already closed')
        # The next request: forged, out-of-range, malformed and unknown answers are refused,
        # and the request still waits; then a key answers it.
        future, rid2, _ = asker.ask((7, 4, 9), step=1)
        a.wait_request(str(rid))
        key = a.request_info()['key']
        a.send({'request_id': rid2, 'key': 'not-the-key', 'move': 1})
        wait_log(log, f'refused: request {rid2}: wrong key')
        a.send({'request_id': rid2, 'key': key, 'move': 9})
        wait_log(log, 'refused: move: got 9, expected 0..5 or none')
        a.send({'request_id': rid2, 'key': key, 'move': 'left'})
        wait_log(log, "refused: move: got 'left'")
        a.driver.execute_script("emitEvent('station_answer', 'garbage');")
        wait_log(log, "refused: malformed message 'garbage'")
        a.send({'request_id': 999, 'key': key, 'move': 1})
        wait_log(log, 'refused: request 999: unknown request')
        a.send({'request_id': rid, 'key': old_key, 'move': 1})  # a replay of the old one
        wait_log(log, f'refused: request {rid}: already closed', 5)
        assert not future.done() and a.request_id() == str(rid2) == b.request_id()
        a.press('d')
        assert asker.reply(future) == (True, f'request_id={rid2} action=3')
        # "No advice" by its button; the reply the teleop advisor gives for a zero command.
        future, rid3, _ = asker.ask((7, 4, 9), step=2)
        b.wait_request(str(rid2))
        b.click_move('none')
        assert asker.reply(future) == (
            False, f'request_id={rid3} no advice: the operator sent a zero command')
        # A newer request of the same requester supersedes the waiting one.
        f4, rid4, _ = asker.ask((6, 4, 9), step=3)
        a.wait_request(str(rid3))
        f5, rid5, _ = asker.ask((6, 4, 8), step=4)
        assert asker.reply(f4) == (False, f'request_id={rid4} no advice: superseded by '
                                          f'request {rid5}')
        assert a.wait_request(str(rid4)) == str(rid5)
        a.click_move(1)
        assert asker.reply(f5) == (True, f'request_id={rid5} action=1')
        # Every reply went out through introspection (events 1 and 2 per request): the path
        # into the bag.
        asker.spin_until(lambda: sum(int(e.info.event_type) == 2 for e in asker.events) >= 5,
                         10, 'the reply events')
    finally:
        asker.close()
        proc.terminate()
        proc.wait(timeout=30)
    text = log.read_text()
    assert 'station done: 3 advised, 1 declined, 0 timed out, 1 superseded' in text, text


QUICK = 36
"""Requests in test_quick_requests: each of the six moves four times by a button's click, and
twice each by its key and by its ball in the scene."""


def test_quick_requests_each_answer_is_the_move_clicked_or_typed(tmp_path, ros_env,
                                                                 rclpy_context, browsers):
    # As benchmarks/station.py: answered the moment the page shows the request. The move
    # buttons once moved a row down when the countdown appeared (250 ms after the request),
    # and a quick click meant for move 5 sent move 4 (request_id=66 action=4).
    from ccrl_ros.core.world import load_world
    world = load_world('I')
    free = [c for c in ((x, y, z) for x in range(1, 9) for y in range(1, 9) for z in range(1, 9))
            if c not in world.obstacles and c != world.goal]
    proc, log, _name, url = station(tmp_path, ros_env, 'timeout:=60.0')
    asker = Asker(rclpy_context, '/st')
    page = browsers()
    page.open(url)
    page.watch_layout()
    try:
        for i in range(QUICK):
            move, how = i % 6, ('click', 'click', 'key', 'click', 'click', 'ball')[i // 6]
            future, rid, _ = asker.ask(free[i * 7 % len(free)], step=i)
            page.wait(lambda: page.request_id() == str(rid), 30, f'request {rid} shown')
            if how == 'click':
                page.click_move(move)
            elif how == 'key':
                page.press(KEYS[move])
            else:
                page.wait(lambda: page.driver.execute_script(
                    "return document.querySelector('[data-request-id]').dataset.moves;"),
                    30, 'the moves drawn')
                # The scene draws on demand and the pick uses the objects' world matrices,
                # which a drawn frame brings up to date: click_ball aims from matrices it
                # updates itself (aimed from the last frame's, a quick click once hit ball 5
                # where ball 1 had been). A click before the page moved the moves misses
                # (no answer), as a person's on a ball still moving would: click again, as
                # they would; a page answers a request once, so a second hit is never sent.
                for _attempt in range(5):
                    page.click_ball(move)
                    try:
                        asker.spin_until(future.done, 3.0, 'the ball answered')
                        break
                    except AssertionError:
                        continue
            assert asker.reply(future) == (True, f'request_id={rid} action={move}'), (i, how)
        layouts = page.layouts()
        # Nothing changes now: the scene's loop ticks on, and draws no frame.
        page.wait(lambda: page.request_id() == '', 30, 'the last request cleared')
        idle = drawn(page, ticks_after=5)
        assert drawn(page, ticks_after=20)[0] == idle[0], idle
    finally:
        asker.close()
        proc.terminate()
        proc.wait(timeout=30)
    # The buttons stayed where they were, with a request shown or not, before and after the
    # countdown started.
    assert len({tuple(places) for _what, places in layouts}) == 1, layouts
    assert sum(what.startswith('countdown ') and what != 'countdown ' for what, _ in layouts)
    assert f'station done: {QUICK} advised, 0 declined' in log.read_text()


def test_the_limited_view(tmp_path, ros_env, rclpy_context, browsers):
    from ccrl_ros.core.world import load_world
    world = load_world('I')
    inside = (8, 2, 3)
    assert world.in_view(inside) and not world.in_view(world.start)
    proc, log, _name, url = station(tmp_path, ros_env, 'advisor.view:=limited',
                                    'timeout:=8.0')
    asker = Asker(rclpy_context, '/st')
    page = browsers()
    page.open(url)
    try:
        # Outside the view: the simulated advisor's reply at once, nothing to answer.
        future, rid, _ = asker.ask(world.start)
        assert asker.reply(future, timeout=10) == (
            False, f'request_id={rid} no advice: the robot is outside the field of view')
        assert page.request_id() == ''
        # Inside: the person is asked, and the page says where the robot is.
        future, rid, _ = asker.ask(inside, step=1)
        page.wait_request()
        view = page.driver.execute_script('return document.body.innerText;')
        assert 'Limited view: you see only the blue box. The robot is inside your view.' in view
        page.click_move(5)
        assert asker.reply(future) == (True, f'request_id={rid} action=5')
        # Nobody answers: "no advice" after the timeout, and the page clears the request.
        future, rid, _ = asker.ask(inside, step=2)
        page.wait_request(str(rid - 1))
        assert asker.reply(future, timeout=40) == (
            False, f'request_id={rid} no advice: no command within 8 s')
        page.wait(lambda: page.request_id() == '', 20, 'the timed-out request cleared')
    finally:
        asker.close()
        proc.terminate()
        proc.wait(timeout=30)
    assert 'station done: 1 advised, 0 declined, 1 timed out, 0 superseded, 1 outside' in \
        log.read_text()


def test_beyond_loopback_the_pages_need_the_token(tmp_path, ros_env, browsers):
    proc, log, _name, url = station(tmp_path, ros_env, 'host:=0.0.0.0')
    try:
        assert '/?token=' in url
        base, token = url.split('?token=')
        assert len(token) >= 20
        page = browsers()
        local = base.replace('0.0.0.0', '127.0.0.1')
        for bad in (local, local + '?token=wrong'):
            page.driver.get(bad)
            page.wait(lambda: 'needs the token' in page.driver.page_source, 30, 'the refusal')
            assert page.request_element() is None
        page.open(f'{local}?token={token}')
        assert 'the station serves on 0.0.0.0' in log.read_text()
    finally:
        proc.terminate()
        proc.wait(timeout=30)
