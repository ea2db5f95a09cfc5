"""The real headless browser of the station tests and benchmark: Debian's chromium and
chromium-driver (``make browser`` installs them), named explicitly, with SE_OFFLINE=true so
that Selenium Manager never tries the network; and a scripted person who reads the page."""
from __future__ import annotations

import os
import re
import shutil
import tempfile
import time
from typing import Any, Callable, Iterator

CHROMIUM = '/usr/bin/chromium'
CHROMEDRIVER = '/usr/bin/chromedriver'
START_LINE = re.compile(r'^station (\S+): (http://\S+)$')
"""The station's start line: ``station <advisor name>: <url>``."""


def why_no_browser() -> str:
    """Why the browser tests cannot run here ('' if they can)."""
    try:
        import selenium  # noqa: F401
    except ImportError:
        return 'selenium is not installed (pip install -e .[test])'
    for path, package in ((CHROMIUM, 'chromium'), (CHROMEDRIVER, 'chromium-driver')):
        if not os.access(path, os.X_OK):
            return f"no {path}: install Debian's {package} (make browser, as root)"
    return ''


def browser_or_skip() -> Iterator[Browser]:
    """A test's browser (a fixture's body: ``yield from browser_or_skip()``), or the test
    skipped saying why there is none."""
    import pytest
    why = why_no_browser()
    if why:
        pytest.skip(f'no browser for the station tests: {why}')
    b = Browser()
    try:
        yield b
    finally:
        b.close()


class Browser:
    """One headless Chromium (its own empty profile) driven by selenium."""

    def __init__(self, width: int = 1300, height: int = 900) -> None:
        os.environ['SE_OFFLINE'] = 'true'
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
        self.profile = tempfile.mkdtemp(prefix='ccrl-chromium-')
        options = webdriver.ChromeOptions()
        options.binary_location = CHROMIUM
        for arg in ('--headless', '--no-sandbox', '--disable-gpu',
                    '--disable-background-networking', '--disable-component-update',
                    '--disable-sync', '--no-first-run',
                    '--autoplay-policy=no-user-gesture-required',
                    # A headless window counts as in the background: Chromium then renices
                    # its renderer (seen: nice 5, starved on a loaded machine, selenium's
                    # commands waiting seconds) and throttles its timers. A person's window
                    # is in the foreground.
                    '--disable-renderer-backgrounding', '--disable-background-timer-throttling',
                    '--disable-backgrounding-occluded-windows',
                    f'--window-size={width},{height}', f'--user-data-dir={self.profile}'):
            options.add_argument(arg)
        # The page's console (why NiceGUI reloaded a page, a script's error) for console().
        options.set_capability('goog:loggingPrefs', {'browser': 'ALL'})
        self.driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)

    def close(self) -> None:
        try:
            self.driver.quit()
        finally:
            shutil.rmtree(self.profile, ignore_errors=True)

    def open(self, url: str) -> None:
        self.driver.get(url)
        # Connected, not only drawn: a page whose first connection times out reloads itself.
        self.wait(lambda: self.request_element() is not None and self.driver.execute_script(
            'return window.did_handshake === true && window.socket.connected;'), 60.0,
            'the page loaded and connected')

    def console(self) -> list[str]:
        """The page's console messages since the last call (warnings, errors, NiceGUI's
        reasons for reloading)."""
        return [m['message'] for m in self.driver.get_log('browser')]

    def request_element(self) -> Any:
        from selenium.webdriver.common.by import By
        found = self.driver.find_elements(By.CSS_SELECTOR, '[data-request-id]')
        return found[0] if found else None

    def request_id(self) -> str:
        """The waiting request's id as the page shows it ('' none); one round trip."""
        return self.driver.execute_script(
            "const r = document.querySelector('[data-request-id]');"
            "return r ? r.dataset.requestId : '';") or ''

    def request_info(self) -> dict[str, Any]:
        """The waiting request as the page shows it (id, key, the move buttons' texts)."""
        return self.driver.execute_script(
            "const r = document.querySelector('[data-request-id]');"
            "const moves = {};"
            "document.querySelectorAll('[data-move]').forEach(b => {"
            "  moves[b.dataset.move] = {text: b.innerText, disabled: b.disabled}; });"
            "return {id: r.dataset.requestId, key: r.dataset.requestKey, text: r.innerText,"
            "        cell: r.dataset.cell,"
            "        moves: moves, waiting: document.body.classList.contains("
            "'station-waiting'), shown: window.stationShown};")

    def click_move(self, move: int | str) -> None:
        from selenium.webdriver.common.by import By
        self.driver.find_element(By.CSS_SELECTOR, f'button[data-move="{move}"]').click()

    def click_ball(self, move: int) -> None:
        """Click the centre of the move's ball in the 3D scene, as a person does."""
        from selenium.webdriver.common.action_chains import ActionChains
        from selenium.webdriver.common.by import By
        x, y = self.driver.execute_script(BALL_JS, move)
        canvas = self.driver.find_element(By.CSS_SELECTOR, '.nicegui-scene canvas')
        size = canvas.size
        ActionChains(self.driver).move_to_element_with_offset(
            canvas, int(x - size['width'] / 2), int(y - size['height'] / 2)).click().perform()

    def watch_layout(self) -> None:
        """Note the move buttons' places each time the request shown or the countdown
        changes (``layouts()``)."""
        self.driver.execute_script(LAYOUT_JS)

    def layouts(self) -> list[list[Any]]:
        """[what changed, the buttons' 'left,top' each] since watch_layout()."""
        return self.driver.execute_script('return window.stationLayouts;')

    def press(self, key: str) -> None:
        from selenium.webdriver.common.action_chains import ActionChains
        ActionChains(self.driver).send_keys(key).perform()

    def send(self, message: dict[str, Any]) -> None:
        """A raw answer message, as the page's script sends it (for forged ones)."""
        import json
        self.driver.execute_script(
            f"emitEvent('station_answer', {json.dumps(message)});")

    def click_while_waiting(self, rid: str, move: int | str) -> bool:
        """Click ``move`` for request ``rid``; False if the page moved on meanwhile (a button
        redrawn under the click is clicked again while ``rid`` waits)."""
        from selenium.common.exceptions import StaleElementReferenceException
        for _ in range(5):
            if self.request_id() != rid:
                return False
            try:
                self.click_move(move)
                return True
            except StaleElementReferenceException:
                continue
        return False

    def requests(self, running: Callable[[], bool]) -> Iterator[tuple[str, list[int]]]:
        """(id, the robot's cell) of each new request the page shows while ``running()``:
        a scripted person's eyes. The caller answers each before asking for the next."""
        last = ''
        while running():
            try:
                rid = self.wait_request(last, timeout=3.0)
            except AssertionError:
                continue  # nothing new: the caller's running() says whether more may come
            info = self.request_info()
            if info['id'] != rid or not info['cell']:
                continue  # the page moved on while it was read
            assert info['waiting'], info  # the visible change
            yield rid, [int(c) for c in info['cell'].split(',')]
            last = rid

    def wait(self, cond: Callable[[], Any], timeout: float, what: str) -> Any:
        """conftest.wait_until, polled every 20 ms (a page changes within a frame)."""
        from conftest import wait_until
        return wait_until(cond, timeout, what, every=0.02)

    def wait_request(self, other_than: str = '', timeout: float = 30.0) -> str:
        return self.wait(lambda: (lambda r: r if r and r != other_than else '')(
            self.request_id()), timeout, f'a request other than {other_than!r}')


BALL_JS = """
const el = document.querySelector('.nicegui-scene'), s = getElement(el);
const ball = s.scene.getObjectByName('move-' + arguments[0]);
// The world matrices are brought up to date by a drawn frame; a request's moves shown before
// that frame would be aimed at with the last request's places while the pick already used the
// new ones (ball 5 hit where ball 1 had been). Updated here, the aim and the pick agree.
ball.updateWorldMatrix(true, false);
const v = ball.position.clone().applyMatrix4(ball.parent.matrixWorld).project(s.camera);
const c = s.renderer.domElement;
return [(v.x + 1) / 2 * c.clientWidth, (1 - v.y) / 2 * c.clientHeight];
"""
"""The pixel (from the canvas' top left) of a move's ball's centre, by the scene's camera, from
the objects' current places (not the last drawn frame's)."""
LAYOUT_JS = """
window.stationLayouts = [];
const places = () => Array.from(document.querySelectorAll('button[data-move]'), (b) => {
  const r = b.getBoundingClientRect(); return Math.round(r.left) + ',' + Math.round(r.top); });
const note = (what) => window.stationLayouts.push([what, places()]);
const r = document.querySelector('[data-request-id]'),
      t = document.getElementById('station-time-left');
new MutationObserver(() => note('request ' + r.dataset.requestId)).observe(
  r, {attributes: true, attributeFilter: ['data-request-id']});
new MutationObserver(() => note('countdown ' + t.textContent)).observe(
  t, {childList: true, characterData: true, subtree: true});
note('start');
"""


def expert(max_steps: int) -> Callable[[list[int]], list[int]]:
    """The optimal moves (by Q*, ties all kept) of a cell of world I: a scripted expert."""
    import numpy as np

    from ccrl_ros.config import AdvisorConfig, EnvConfig
    from ccrl_ros.core.world import load_world, optimal_q
    world = load_world('I')
    q = optimal_q(world.compile(EnvConfig(max_steps=max_steps)), AdvisorConfig().gamma)

    def best(cell: list[int]) -> list[int]:
        row = q[world.index(cell)]
        return [int(a) for a in np.flatnonzero(row >= row.max() - 1e-9)]
    return best


def start_line(log_path: str, timeout: float = 60.0, proc: Any = None) -> tuple[str, str]:
    """(advisor name, URL) of the station's start line in its log."""
    from conftest import wait_until

    def text() -> str:
        try:
            return open(log_path, encoding='utf-8', errors='replace').read()
        except FileNotFoundError:
            return ''

    def found() -> tuple[str, str] | None:
        for line in text().splitlines():
            m = START_LINE.match(line.strip())
            if m:
                return m.group(1), m.group(2)
        return None

    exited = (lambda: proc.poll() is not None) if proc is not None else None
    line = wait_until(found, timeout, "the station's start line", seen=text, give_up=exited)
    assert line is not None  # wait_until returns only a found one (or raises)
    return line


class Asker:
    """The learner's side of request_advice, in the caller's rclpy context: asks and waits
    (spinning its own executor) for the replies and the station's service events."""

    def __init__(self, context: Any, namespace: str, service: str = 'request_advice') -> None:
        import rclpy
        from rcl_interfaces.srv import SetParameters
        from rclpy.executors import SingleThreadedExecutor

        from ccrl_ros.nodes import common
        self.node = rclpy.create_node('asker', namespace=namespace, context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.client = self.node.create_client(SetParameters, service, qos_profile=common.ADVICE)
        self.events: list[Any] = []
        self.node.create_subscription(SetParameters.Event, service + '/_service_event',
                                      self.events.append, common.INTROSPECTION)
        self.rid = 0
        self.spin_until(self.client.service_is_ready, 60.0, "the station's service")

    def spin_until(self, cond: Callable[[], Any], timeout: float, what: str) -> Any:
        """conftest.wait_until, the node spun between polls."""
        from conftest import wait_until
        return wait_until(cond, timeout, what, every=0.01,
                          step=lambda s: self.executor.spin_once(timeout_sec=s))

    def ask(self, cell: Any, episode: int = 1, step: int = 0, requester: str = 'asker'
            ) -> tuple[Any, int, float]:
        """(future, request id, time sent) of a request for ``cell``."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter
        self.rid += 1
        x, y, z = (int(c) for c in cell)
        request = SetParameters.Request(parameters=[
            Parameter(k, value=v).to_parameter_msg() for k, v in
            (('episode', episode), ('step', step), ('x', x), ('y', y), ('z', z),
             ('requester', requester), ('request_id', self.rid))])
        sent = time.time()
        return self.client.call_async(request), self.rid, sent

    def reply(self, future: Any, timeout: float = 60.0) -> tuple[bool, str]:
        self.spin_until(future.done, timeout, 'the reply')
        (result,) = future.result().results
        return bool(result.successful), str(result.reason)

    def response_stamp(self, rid: int, timeout: float = 10.0) -> float:
        """When the station sent its reply to request ``rid`` (event 2's stamp, seconds)."""
        def find() -> float:
            for ev in self.events:
                if int(ev.info.event_type) == 2 and ev.response and (
                        ev.response[0].results and ev.response[0].results[0].reason.startswith(
                            f'request_id={rid} ')):
                    return ev.info.stamp.sec + ev.info.stamp.nanosec * 1e-9
            return 0.0
        return self.spin_until(find, timeout, f'the reply event of request {rid}')

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
