"""The advisor station's web pages: NiceGUI (its three.js scene) served from the node itself.

Two pages on one server: ``/`` for the person (the world in 3D, the request waiting, the six
moves, answered by click, key or "no advice") and ``/experimenter`` (the session live). The
server runs uvicorn on its own thread and asyncio loop; the ROS side talks to it only
through the :class:`~ccrl_ros.nodes.station_desk.Desk`, whose changes are pushed to every page
at once (``call_soon_threadsafe``), never polled. Every answer a page sends is the message
``station_answer`` ``{request_id, key, move}`` that the desk checks. msg_docs/station.md.
"""
from __future__ import annotations

import asyncio
import math
import secrets
import socket
import threading
import time
from typing import Any, Callable

from ccrl_ros.core.world import ACTION_NAMES, MOVES, GridWorld
from ccrl_ros.nodes.station_desk import KEYS, NO_ADVICE_KEY, NONE, SIGNS, Desk

LOOPBACK = ('127.0.0.1', 'localhost', '::1')
ANSWER_EVENT = 'station_answer'
COLOURS = {'free': '#2e7d32', 'BLOCKED': '#c62828', 'wall': '#757575', 'GOAL': '#f9a825'}
MODE_NAMES = {0: 'autonomous', 1: 'guided', 2: 'advice refused', 3: 'converged',
              4: 'warm-up'}
RECONNECT_TIMEOUT = 30.0
"""Seconds a page's lost connection may take to come back before NiceGUI drops the page."""
PANEL_WIDTH = 400
"""Pixels of the column beside the scene: a move's button with what it meets on one line."""
ROBOT_PERIOD = 0.1
"""Seconds between two pushes of the robot's position to the pages (it moves fast)."""

# The page's own script: keys, sound and the visible change, the countdown, the scene's pick
# and drawing the scene on demand. Served inline: nothing comes from outside the node.
PAGE_JS = """
<script>
window.stationShown = {};
window.stationSent = {};
window.stationFrames = 0;
window.stationTicks = 0;
function stationBeep() {
  try {
    const C = window.AudioContext || window.webkitAudioContext;
    window.stationAudio = window.stationAudio || new C();
    const ctx = window.stationAudio, o = ctx.createOscillator(), g = ctx.createGain();
    o.frequency.value = 880; g.gain.value = 0.2; o.connect(g); g.connect(ctx.destination);
    o.start(); o.stop(ctx.currentTime + 0.25);
  } catch (e) {}
}
// The answer names the request the page shows at the moment of the click or key; each page
// answers a request once (a second click or key is not sent).
window.stationAnswered = {};
function stationAnswer(move) {
  const r = document.querySelector('[data-request-id]');
  if (!r || !r.dataset.requestId || r.dataset.requestKey in window.stationAnswered) return;
  window.stationAnswered[r.dataset.requestKey] = true;
  window.stationSent[r.dataset.requestId] = Date.now();
  emitEvent('station_answer', {request_id: Number(r.dataset.requestId),
                               key: r.dataset.requestKey, move: move,
                               sent: Date.now()});
}
// A click in the scene answers only on a move's ball while the moves are drawn.
function stationPick(e) {
  const r = document.querySelector('[data-request-id]');
  if (!r || r.dataset.moves !== 'shown') return;
  const hit = (e.hits || []).find(h => String(h.object_name || '').startsWith('move-'));
  if (hit) stationAnswer(Number(hit.object_name.slice(5)));
}
document.addEventListener('keydown', (ev) => {
  if (ev.ctrlKey || ev.altKey || ev.metaKey) return;
  const b = document.querySelector('[data-key="' + ev.key.toLowerCase() + '"]');
  if (b) { ev.preventDefault(); b.click(); }
});
function stationCountdown() {
  const r = document.querySelector('[data-request-id]'),
        t = document.getElementById('station-time-left');
  if (!r || !t) return;
  const d = Number(r.dataset.deadline || 0);
  t.textContent = r.dataset.requestId ? Math.max(0, Math.ceil(d - Date.now() / 1000)) + ' s'
                                      : '';
}
function stationWatch() {
  const r = document.querySelector('[data-request-id]');
  if (!r) { setTimeout(stationWatch, 50); return; }
  let shownKey = '';
  const seen = () => {
    const id = r.dataset.requestId, key = r.dataset.requestKey;
    document.body.classList.toggle('station-waiting', !!id);
    stationCountdown();
    if (id && key !== shownKey) {
      shownKey = key;
      window.stationShown[id] = Date.now();
      stationBeep();
    }
  };
  new MutationObserver(seen).observe(r, {attributes: true});
  seen();
}
// NiceGUI's scene draws a frame fps times a second; without a GPU each frame is the CPU's.
// Draw one only when something drawn changed: the camera (the person turns or zooms), the
// canvas, or an object's place, visibility, colour or points.
function stationOnDemand(id) {
  const s = getElement(id);
  if (!s || !s.renderer || !s.scene || !s.camera) {
    setTimeout(() => stationOnDemand(id), 50); return;
  }
  // Rounded: the orbit controls move the camera by rounding errors in every frame.
  const round = (values) => Array.from(values, (v) => Math.round(v * 1e4));
  const state = () => {
    const c = s.camera, el = s.renderer.domElement;
    const parts = [round(c.position.toArray()), round(c.quaternion.toArray()),
                   round(c.projectionMatrix.elements), el.width, el.height];
    s.scene.traverse((o) => {
      const m = o.material, g = o.geometry, p = g && g.attributes && g.attributes.position;
      parts.push(o.id, o.visible, o.position.toArray(), o.quaternion.toArray(),
                 o.scale.toArray(), m && m.color ? m.color.getHex() : '', m ? m.opacity : '');
      if (o.isPoints && p) {
        let sum = 0;
        for (let i = 0; i < p.array.length; i++) sum += p.array[i] * (i % 7 + 1);
        parts.push(p.count, sum);
      }
    });
    return parts.join();
  };
  window.stationState = state;
  let drawn = null, changed = true;
  const gl = s.renderer.render.bind(s.renderer);
  s.renderer.render = (scene, camera) => {
    window.stationTicks += 1;
    const now = state();
    changed = now !== drawn;
    if (changed) { drawn = now; gl(scene, camera); window.stationFrames += 1; }
  };
  for (const t of [s.text_renderer, s.text3d_renderer]) {
    const draw = t.render.bind(t);
    t.render = (scene, camera) => { if (changed) draw(scene, camera); };
  }
}
document.addEventListener('DOMContentLoaded', stationWatch);
setInterval(stationCountdown, 250);
</script>
<style>
body.station-waiting .station-banner { background: #f9a825 !important; color: #000 !important;
  animation: station-pulse 1s ease-in-out infinite alternate; }
@keyframes station-pulse { from { opacity: 1; } to { opacity: 0.7; } }
.station-banner { background: #37474f; color: #fff; padding: 8px 16px; font-size: 1.3em;
  white-space: nowrap; overflow: hidden; text-overflow: ellipsis; }
</style>
"""


def centre(cell: Any) -> tuple[float, float, float]:
    """The centre of a cell in the scene (cell (x, y, z) is the unit cube at its corner)."""
    return (cell[0] + 0.5, cell[1] + 0.5, cell[2] + 0.5)


class StationServer:
    """The web server of one station: its pages, its thread and loop (module doc)."""

    def __init__(self, desk: Desk, world: GridWorld, view_box: tuple[Any, Any] | None,
                 title: str, limits: dict[str, float], log: Callable[[str], None],
                 fps: int = 15) -> None:
        self.desk, self.world, self.view_box = desk, world, view_box
        self.fps = fps
        self.title, self.limits, self.log = title, limits, log
        self.token = ''
        self.loop: asyncio.AbstractEventLoop | None = None
        self.updaters: set[Callable[[dict[str, Any]], None]] = set()
        self.server: Any = None
        self.thread: threading.Thread | None = None
        self.port = 0
        self.host = ''
        desk.listeners.append(self.wake)

    # --- the server -------------------------------------------------------------------------

    def start(self, host: str, port: int, token: str) -> str:
        """Bind, start the server thread, wait until it serves: the person's page URL."""
        import uvicorn
        from fastapi import FastAPI
        from nicegui import ui

        self.token, self.host = token, host
        app = FastAPI()
        ui.page('/')(self.person_page)
        ui.page('/experimenter')(self.experimenter_page)
        # NiceGUI pings every 0.8 and waits 0.4 reconnect timeouts for the answer; at 5 s a
        # loaded machine (load 19) missed the 2 s and the page reloaded itself mid-request
        # ("implicit handshake failed"), its buttons gone under the person's click.
        ui.run_with(app, title=self.title, show_welcome_message=False,
                    reconnect_timeout=RECONNECT_TIMEOUT)
        family = socket.AF_INET6 if ':' in host else socket.AF_INET
        sock = socket.socket(family, socket.SOCK_STREAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind((host, port))
        sock.listen(64)
        self.port = sock.getsockname()[1]
        config = uvicorn.Config(app, log_level='warning', access_log=False)
        self.server = uvicorn.Server(config)

        def serve() -> None:
            loop = asyncio.new_event_loop()
            asyncio.set_event_loop(loop)
            self.loop = loop
            loop.run_until_complete(self.server.serve(sockets=[sock]))
        self.thread = threading.Thread(target=serve, name='station-web', daemon=True)
        self.thread.start()
        deadline = time.monotonic() + 30.0
        while not self.server.started:
            if not self.thread.is_alive() or time.monotonic() > deadline:
                raise RuntimeError(f'the station web server did not start on {host}:{port}')
            time.sleep(0.01)
        return self.url('/')

    def url(self, path: str) -> str:
        host = f'[{self.host}]' if ':' in self.host else self.host
        return f'http://{host}:{self.port}{path}' + (f'?token={self.token}' if self.token
                                                    else '')

    def stop(self) -> None:
        if self.server is not None:
            self.server.should_exit = True
        if self.thread is not None:
            self.thread.join(timeout=5.0)

    def wake(self) -> None:
        """The desk changed (any thread): push its snapshot to every page, on the loop."""
        if self.loop is not None and not self.loop.is_closed():
            try:
                self.loop.call_soon_threadsafe(self.push)
            except RuntimeError:  # the loop closed meanwhile: the server is stopping
                pass

    def push(self) -> None:
        snap = self.desk.snapshot()
        for update in list(self.updaters):
            try:
                update(snap)
            except Exception as err:  # noqa: BLE001 - one broken page must not stop the others
                self.log(f'page update failed: {err}')
                self.updaters.discard(update)

    def allowed(self, token: str) -> bool:
        return not self.token or secrets.compare_digest(token, self.token)

    def refused_page(self) -> None:
        from nicegui import ui
        self.log('a page was opened without the right token: refused')
        ui.label('This station needs the token of its URL (printed when it started).')

    def register(self, client: Any, update: Callable[[dict[str, Any]], None]) -> None:
        self.updaters.add(update)
        client.on_delete(lambda: self.updaters.discard(update))
        update(self.desk.snapshot())

    def on_answer(self, page: str) -> Callable[[Any], None]:
        def handler(event: Any) -> None:
            self.desk.answer(event.args, page)
        return handler

    # --- the person's page ------------------------------------------------------------------

    def person_page(self, token: str = '') -> None:
        from nicegui import context, ui
        if not self.allowed(token):
            self.refused_page()
            return
        client = context.client
        page = f'page {client.id[:8]}'
        ui.add_head_html(PAGE_JS)
        ui.on(ANSWER_EVENT, self.on_answer(page))
        banner = ui.label('No request waiting').classes('station-banner w-full')
        with ui.row().classes('w-full no-wrap items-start'):
            scene, objects = self.build_scene()
            # The moves' buttons never move: above them only the banner and the countdown,
            # both of a fixed height; what varies (the request, the view) is below them. (The
            # countdown once appeared 250 ms after the request and pushed the buttons a row
            # down: a quick click meant for move 5 landed on 4.)
            with ui.column().classes('gap-1').style(f'width: {PANEL_WIDTH}px'):
                ui.label().props('id=station-time-left').classes('text-2xl font-bold').style(
                    'height: 2.5rem; line-height: 2.5rem')
                buttons = []
                for a in range(6):
                    b = ui.button(f'{KEYS[a].upper()}  {ACTION_NAMES[a]} ({SIGNS[a]})').props(
                        f'data-move="{a}" data-key="{KEYS[a]}" no-caps no-wrap align=left'
                    ).classes('w-full')
                    b.on('click', js_handler=f'() => stationAnswer({a})')
                    buttons.append(b)
                none = ui.button(f'{NO_ADVICE_KEY.upper()}  no advice').props(
                    f'data-move="{NONE}" data-key="{NO_ADVICE_KEY}" no-caps no-wrap align=left '
                    'color=grey-7').classes('w-full')
                none.on('click', js_handler=f'() => stationAnswer("{NONE}")')
                buttons.append(none)
                ui.label('Keys: ' + ', '.join(f'{k.upper()} {n}' for k, n in
                                              zip(KEYS, ACTION_NAMES))
                         + f", {NO_ADVICE_KEY.upper()} no advice. Click a move's ball in "
                         'the scene, too. Drag to turn, scroll to zoom.').classes('text-sm')
                request = ui.html('', sanitize=False).props(
                    'data-request-id="" data-request-key="" data-deadline="0" data-moves=""')
                view = ui.label().classes('text-base')
                robot = ui.label().classes('text-sm')
                outcome = ui.label().classes('text-sm text-grey-8')
        limited = self.view_box is not None
        # The scene's pick and its drawing on demand are the page's (PAGE_JS): a click on a
        # move's ball answers the request the page shows, as a button does.
        scene.on('click3d', js_handler='(e) => stationPick(e)')
        scene.on('init', js_handler=f'() => stationOnDemand({scene.id})')
        state: dict[str, Any] = {'key': None, 'robot': None, 'path': None}
        arrows = self.build_arrows(scene)

        def update(snap: dict[str, Any]) -> None:
            req = snap['request']
            outcome.text = snap['last_outcome']
            # A request is told by its key (two requesters may use the same id).
            if (req['key'] if req else None) != state['key']:
                state['key'] = req['key'] if req else None
                if req:
                    rid = req['request_id']
                    request.props['data-request-id'] = str(rid)
                    banner.text = (f'ADVICE WANTED: request {rid} (episode {req["episode"]}, '
                                   f'step {req["step"]})')
                    request.content = self.request_html(req)
                    request.props['data-request-key'] = req['key']
                    request.props['data-deadline'] = str(req['deadline'])
                    request.props['data-arrived'] = str(req['arrived'])
                    request.props['data-cell'] = ','.join(map(str, req['cell']))
                    for a, b in enumerate(buttons[:6]):
                        b.text = (f'{KEYS[a].upper()}  {ACTION_NAMES[a]} ({SIGNS[a]}): '
                                  f'{req["moves"][a]}')
                        b.props['color'] = {'free': 'green-8', 'BLOCKED': 'red-8',
                                            'GOAL': 'amber-8'}.get(req['moves'][a], 'grey-6')
                else:
                    banner.text = 'No request waiting: the robot is learning'
                    request.props['data-request-id'] = ''
                    request.props['data-request-key'] = ''
                    request.props['data-cell'] = ''
                    request.content = '<i>No request waiting.</i>'
                    for a, b in enumerate(buttons[:6]):
                        b.text = f'{KEYS[a].upper()}  {ACTION_NAMES[a]} ({SIGNS[a]})'
                        b.props['color'] = 'primary'
                for b in buttons:
                    b.set_enabled(req is not None)
                request.props['data-moves'] = 'shown' if self.draw_arrows(arrows, req) else ''
            self.draw_robot(objects, state, snap['robot'], req)
            cell = req['cell'] if req else snap['robot']['cell']
            if limited:
                inside = cell is not None and self.world.in_view(cell) if self.view_box else True
                view.text = ('Limited view: you see only the blue box. '
                             + ('The robot is inside your view.' if inside else
                                'The robot is OUTSIDE your view: you cannot see it.'))
            r = snap['robot']
            robot.text = (f'robot: episode {r["episode"]}, step {r["step"]}, cell {r["cell"]}'
                          if r['cell'] is not None else 'robot: not started yet')
        self.register(client, update)

        def tick() -> None:
            snap_robot = self.desk.snapshot()
            if snap_robot['robot'] != state.get('robot_snap'):
                state['robot_snap'] = snap_robot['robot']
                update(snap_robot)
        ui.timer(ROBOT_PERIOD, tick)

    def request_html(self, req: dict[str, Any]) -> str:
        cell, goal = req['cell'], list(self.world.goal)
        off = ', '.join(f'{g - c:+d} {axis}' for g, c, axis in zip(goal, cell, 'xyz'))
        rows = ''.join(
            f'<tr><td style="padding-right:6px"><b>{KEYS[a].upper()}</b></td>'
            f'<td style="padding-right:10px">{ACTION_NAMES[a]} ({SIGNS[a]})</td>'
            f'<td style="color:{COLOURS.get(w, "#000")}"><b>{w}</b></td></tr>'
            for a, w in enumerate(req['moves']))
        return (f'<div style="font-size:1.1em"><b>Request {req["request_id"]}</b> from '
                f'{req["requester"]}<br>episode {req["episode"]}, step {req["step"]}<br>'
                f'robot at {cell}; goal {goal} is {off}</div>'
                f'<table style="margin-top:4px">{rows}</table>')

    # --- the scene --------------------------------------------------------------------------

    def build_scene(self) -> tuple[Any, dict[str, Any]]:
        from nicegui import ui
        w, n = self.world, self.world.size
        box = self.view_box
        with ui.scene(width=820, height=620, grid=False, background_color='#f4f6f8',
                      fps=self.fps) as scene:
            scene.box(n, n, n, True).move(n / 2, n / 2, n / 2).material('#90a4ae')
            for cell in sorted(w.obstacles):
                seen = box is None or w.in_view(cell)
                scene.box(0.9, 0.9, 0.9).move(*centre(cell)).material(
                    '#546e7a' if seen else '#b0bec5', opacity=0.85 if seen else 0.12)
            scene.box(0.9, 0.9, 0.9).move(*centre(w.start)).material('#43a047', opacity=0.6)
            scene.text('start', 'font-size: 12px; color: #2e7d32').move(*centre(w.start))
            scene.box(0.9, 0.9, 0.9).move(*centre(w.goal)).material('#fbc02d', opacity=0.9)
            scene.text('GOAL', 'font-size: 13px; font-weight: bold; color: #f57f17').move(
                *centre(w.goal))
            if box is not None:
                lo, hi = box
                size = [h - lo_ + 1 for lo_, h in zip(lo, hi)]
                mid = [lo_ + s / 2 for lo_, s in zip(lo, size)]
                scene.box(*size).move(*mid).material('#1e88e5', opacity=0.12)
                scene.box(size[0], size[1], size[2], True).move(*mid).material('#1e88e5')
            robot = scene.sphere(0.35).material('#e53935').move(*centre(w.start))
            path = scene.point_cloud([], [], point_size=0.25)
        scene.move_camera(x=-0.8 * n, y=-1.1 * n, z=1.6 * n, look_at_x=n / 2, look_at_y=n / 2,
                          look_at_z=n / 3, duration=0)
        return scene, {'robot': robot, 'path': path}

    def draw_robot(self, objects: dict[str, Any], state: dict[str, Any],
                   robot: dict[str, Any], req: dict[str, Any] | None) -> None:
        cell = req['cell'] if req else robot['cell']
        box = self.view_box
        if cell is not None and cell != state['robot']:
            state['robot'] = cell
            objects['robot'].move(*centre(cell))
        if cell is not None:
            objects['robot'].visible(box is None or self.world.in_view(cell))
        path = [centre(c) for c in robot['path'] if box is None or self.world.in_view(c)]
        if path != state['path']:
            state['path'] = path
            objects['path'].set_points([list(p) for p in path],
                                       [[0.9, 0.3, 0.2] for _ in path])

    def build_arrows(self, scene: Any) -> dict[str, Any]:
        """The six moves, drawn once per page and moved to the robot per request (creating
        objects per request cost a third of the request -> shown time, measured)."""
        lines, balls = [], []
        with scene:
            with scene.group() as group:
                for a in range(6):
                    d = [float(v) for v in MOVES[a]]
                    lines.append(scene.line([0, 0, 0], [0.85 * v for v in d]))
                    balls.append(scene.sphere(0.16).move(*[0.85 * v for v in d]).with_name(
                        f'move-{a}'))
            group.visible(False)
        return {'group': group, 'lines': lines, 'balls': balls}

    def draw_arrows(self, arrows: dict[str, Any], req: dict[str, Any] | None) -> bool:
        """Draw the six moves around the request's cell (hidden outside a limited view or
        with no request); whether they are drawn."""
        if req is None or (self.view_box is not None and not self.world.in_view(req['cell'])):
            arrows['group'].visible(False)
            return False
        arrows['group'].move(*centre(req['cell']))
        for a in range(6):
            colour = COLOURS.get(req['moves'][a], '#000')
            arrows['lines'][a].material(colour)
            arrows['balls'][a].material(colour)
        arrows['group'].visible(True)
        return True

    # --- the experimenter's page ------------------------------------------------------------

    def experimenter_page(self, token: str = '') -> None:
        from nicegui import context, ui
        if not self.allowed(token):
            self.refused_page()
            return
        client = context.client
        ui.label(f'{self.title}: experimenter').classes('text-xl font-bold')
        head = ui.label().classes('text-lg').props('data-experimenter=head')
        tally = ui.label().classes('text-base').props('data-experimenter=tally')
        times = ui.label().classes('text-base').props('data-experimenter=times')
        charts = ui.echart(self.chart_options([], [])).classes('w-full').style(
            'height: 700px')

        def update(snap: dict[str, Any]) -> None:
            head.text = self.head_text(snap)
            t = snap['tally']
            tally.text = ('advice tally: ' + ', '.join(f'{k.replace("_", " ")} {v}'
                                                       for k, v in t.items()))
            rt = snap['response_times']
            if rt:
                s = sorted(rt)
                times.text = (f'response times: {len(rt)} answers, median {median(s):.1f} s, '
                              f'last {rt[-1]:.1f} s, longest {s[-1]:.1f} s')
            else:
                times.text = 'response times: no answer yet'
            eps = snap['session']['episodes']
            charts.options.update(self.chart_options(eps, rt))
            charts.update()
        self.register(client, update)

    def head_text(self, snap: dict[str, Any]) -> str:
        mode, eps = snap['session']['mode'], snap['session']['episodes']
        lam, omega = self.limits['lam'], self.limits['omega']
        sp = [e for e in eps if e['reached'] and e['steps'] == self.world.optimal_length]
        if mode is None:
            head = "waiting for the supervisor's first decision"
        else:
            ir = mode['ir']
            head = (f'episode {mode["episode"]}: {MODE_NAMES.get(mode["mode"], mode["mode"])}'
                    f' | IR {"undefined" if ir != ir else f"{ir:.3f}"} vs Λ {lam:g}'
                    f' | ML {mode["ml"]:g} vs Ω {omega:g}')
        return (head + f' | episodes done {len(eps)}, on the shortest path '
                f'({self.world.optimal_length} steps) {len(sp)}'
                + (f', last: {"yes" if sp and sp[-1] is eps[-1] else "no"}' if eps else ''))

    def chart_options(self, eps: list[dict[str, Any]], rt: list[float]) -> dict[str, Any]:
        """Four charts: steps per episode, IR against Λ, ML against Ω, response times."""
        xs = [e['episode'] for e in eps]
        ir = [None if (e['ir'] is None or e['ir'] != e['ir']) else e['ir'] for e in eps]
        lam, omega = self.limits['lam'], self.limits['omega']
        rows = (('steps per episode', [e['steps'] for e in eps], None),
                (f'IR (line: Λ = {lam:g})', ir, lam),
                (f'ML (line: Ω = {omega:g})', [e['ml'] for e in eps],
                 omega if math.isfinite(omega) else None),
                ('response time (s), answer by answer', [round(t, 3) for t in rt], None))
        options: dict[str, Any] = {'animation': False, 'tooltip': {'trigger': 'axis'},
                                   'grid': [], 'title': [], 'xAxis': [], 'yAxis': [],
                                   'series': []}
        for i, (name, data, limit) in enumerate(rows):
            top = 4 + 24 * i
            options['grid'].append({'top': f'{top + 3}%', 'height': '16%'})
            options['title'].append({'text': name, 'top': f'{top}%',
                                     'textStyle': {'fontSize': 12}})
            options['xAxis'].append({'type': 'category', 'gridIndex': i,
                                     'data': xs if i < 3 else list(range(1, len(rt) + 1))})
            axis: dict[str, Any] = {'type': 'value', 'gridIndex': i, 'scale': i == 1}
            if limit is not None and i == 2:  # Ω on the axis even while ML is far below it
                axis['max'] = max([limit] + [v for v in data if v is not None]) + 1
            options['yAxis'].append(axis)
            series: dict[str, Any] = {'type': 'bar' if i == 3 else 'line', 'name': name,
                                      'data': data, 'xAxisIndex': i, 'yAxisIndex': i,
                                      'showSymbol': False, 'connectNulls': False}
            if limit is not None:
                series['markLine'] = {'data': [{'yAxis': limit}], 'symbol': 'none',
                                      'lineStyle': {'color': '#c62828'}}
            options['series'].append(series)
        return options


def median(sorted_values: list[float]) -> float:
    n = len(sorted_values)
    mid = n // 2
    return (sorted_values[mid] if n % 2 else
            (sorted_values[mid - 1] + sorted_values[mid]) / 2.0)
