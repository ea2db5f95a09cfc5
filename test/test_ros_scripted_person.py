"""A scripted "person" at the teleop station, a real recorded session, and what ``ccrl
analyze`` makes of it: the estimate of the person's skill is consistent with how it was
scripted.

This file is also the person, run as ``python test/test_ros_scripted_person.py --p P ...
--ros-args -r __ns:=/ccrl``: a small rclpy node that sees each request as the teleop advisor
receives it (the server's ``request_advice/_service_event``, event type 1: the cell asked
about; a person reads the same from the teleop advisor's prompt), thinks for a random moment
(a one-shot timer, never blocking a callback) and publishes a ``geometry_msgs/Twist`` on
``cmd_vel``: with probability ``no_advice`` a zero command ("no advice"), else with probability
``p`` an optimal move by Q* (of the ``world`` and ``session_config`` the system publishes;
uniformly among tied optimal moves) and otherwise a uniformly random one of the six
(msg_docs/teleop.md maps the move to the dominant linear axis). That is the reliable-rho model
of ``AdvisorConfig`` with rho = p, so ``ccrl analyze`` must find rho^ ~ p. Every answer is
logged as a JSON line (request id, cell, move), so the test can check the bag answer by answer.
"""
from __future__ import annotations

import argparse
import json
import signal
import sys

import pytest

pytest.importorskip('rclpy')

from conftest import PYTHON, REPO, session_dir, start, start_launch

pytestmark = pytest.mark.ros  # every test here starts ROS processes

P = 0.7
NO_ADVICE = 0.05
DELAY = (0.05, 0.15)


def test_a_scripted_person_is_estimated_as_reliable_with_rho_p(tmp_path, ros_env):
    from ccrl_ros import cli
    answers_log = tmp_path / 'person.jsonl'
    person = start([PYTHON, __file__, '--p', str(P), '--no-advice', str(NO_ADVICE),
                    '--delay', str(DELAY[0]), str(DELAY[1]), '--seed', '11', '--log',
                    str(answers_log), '--ros-args', '-r', '__ns:=/ccrl'], ros_env,
                   str(tmp_path / 'person.out'))
    # Every episode guided and advised on every step (warm-up guided, IR < 1 always, advice
    # never refused), short episodes: a few hundred requests.
    system = {'session': {'world': 'I', 'episodes': 6, 'seed': 1, 'env': {'max_steps': 60},
                          'method': {'method': 'ccrl', 'k': 2, 'lam': 1.0,
                                     'omega': float('inf'), 'warmup': 'guided',
                                     'convergence': 'off'}},
              'advisor': 'teleop', 'nodes': {'teleop_advisor': {'timeout': 5.0}}}
    out = start_launch(tmp_path, ros_env, system)
    text = out.finish(timeout=400)
    person.send_signal(signal.SIGINT)
    person.wait(timeout=10)
    assert out.proc.returncode == 0, text + (tmp_path / 'person.out').read_text()
    given = {}
    for line in answers_log.read_text().splitlines():
        rec = json.loads(line)
        given[rec['request_id']] = rec
    assert len(given) > 100, len(given)

    bag = session_dir(tmp_path) / 'bag'
    code = cli.main(['analyze', str(bag), '--out', str(tmp_path / 'out'), '--match-sessions',
                     '0'])
    assert code == 0
    doc = json.loads((tmp_path / 'out' / 'measures.json').read_text())['advisor_skill']
    assert doc['status'] == 'estimated'
    (adv,) = doc['advisors']
    assert adv['kind'] == 'a person (teleop) or an external advisor'
    skill, human = adv['skill'], adv['human']
    counts = skill['counts']
    # Answer by answer: what the bag recorded is what the person sent.
    from ccrl_ros.analysis.runs.bag_episodes import load_run
    run = load_run(bag)
    calls = [c for ep in run.episodes for cs in ep.calls.values() for c in cs]
    moved = [c for c in calls if c.move is not None]
    assert moved and all(given[c.request_id]['move'] == c.move for c in moved)
    assert all(list(c.cell) == given[c.request_id]['cell'] for c in calls
               if c.request_id in given)
    zero = [c for c in calls if given.get(c.request_id, {}).get('move', 0) is None]
    assert counts['fitted'] == len(moved) and counts['outside_view'] == 0
    assert counts['no_advice'] == len(zero) and human['by_reply'].get('declined', 0) == len(
        zero)
    assert counts['timeout'] <= 2      # a command lost to discovery at the start at most
    # The estimate: the reliable model's rho holds p.
    rho = skill['models']['reliable']['params']['rho']
    assert rho['low'] <= P <= rho['high'], rho
    assert abs(rho['value'] - P) < 0.1
    share = skill['optimal_share']
    assert P < share < P + (1 - P) * 0.5 + 0.08     # p plus the random moves that hit
    # The person's time: its scripted thinking plus the system's latency.
    rs = human['response_s']
    assert DELAY[0] <= rs['median'] <= DELAY[1] + 0.5, rs
    assert rs['n'] == len(moved) + len(zero)
    html = (tmp_path / 'out' / 'report.html').read_text()
    assert 'a person (teleop)' in html and 'advisor_response.png' in html


# --- the scripted person (run as a script) --------------------------------------------------

def person(argv: list[str]) -> None:
    import numpy as np
    import rclpy
    import yaml
    from geometry_msgs.msg import Twist
    from rcl_interfaces.srv import SetParameters
    from rclpy.utilities import remove_ros_args
    from std_msgs.msg import String

    from ccrl_ros import protocol
    from ccrl_ros.config import EnvConfig
    from ccrl_ros.core.world import GridWorld, optimal_q
    from ccrl_ros.nodes import common

    ap = argparse.ArgumentParser()
    ap.add_argument('--p', type=float, required=True)
    ap.add_argument('--no-advice', type=float, default=0.0)
    ap.add_argument('--delay', type=float, nargs=2, default=DELAY)
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--log', required=True)
    args = ap.parse_args(remove_ros_args(argv)[1:])
    rng = np.random.default_rng(args.seed)

    rclpy.init(args=argv)
    node = rclpy.create_node('scripted_person')
    cmd = node.create_publisher(Twist, 'cmd_vel', common.TELEOP)
    state: dict = {'world': None, 'gamma': None, 'q': None}
    log = open(args.log, 'w', encoding='utf-8')

    def ready() -> None:
        if state['q'] is None and state['world'] is not None and state['gamma'] is not None:
            world, env = state['world']
            state['q'] = optimal_q(world.compile(env), state['gamma'])

    def on_world(msg) -> None:
        doc = yaml.safe_load(msg.data)
        state['world'] = (GridWorld.from_mapping(doc['world']),
                          EnvConfig.from_mapping(doc.get('env') or {}))
        ready()

    def on_config(msg) -> None:
        state['gamma'] = protocol.decode_session_config(msg.data).advisor.gamma
        ready()

    def answer(rid: int, cell: list[int], move: int | None, timer) -> None:
        timer.cancel()
        node.destroy_timer(timer)
        t = Twist()
        if move is not None:
            value = 1.0 if move % 2 == 0 else -1.0
            setattr(t.linear, 'xyz'[move // 2], value)
        cmd.publish(t)
        log.write(json.dumps({'request_id': rid, 'cell': cell, 'move': move}) + '\n')
        log.flush()

    def on_event(msg) -> None:
        if int(msg.info.event_type) != 1 or not msg.request or state['q'] is None:
            return   # 1: the teleop advisor received a request (its prompt is shown)
        values = {p.name: p.value.integer_value for p in msg.request[0].parameters
                  if p.value.type == 2}
        world = state['world'][0]
        cell = [int(values['x']), int(values['y']), int(values['z'])]
        row = state['q'][world.index(cell)]
        if rng.random() < args.no_advice:
            move = None
        elif rng.random() < args.p:
            best = np.flatnonzero(row >= row.max() - 1e-9)
            move = int(rng.choice(best))
        else:
            move = int(rng.integers(6))
        delay = float(rng.uniform(*args.delay))
        holder: list = []
        holder.append(node.create_timer(delay, lambda: answer(
            int(values['request_id']), cell, move, holder[0])))

    node.create_subscription(String, 'world', on_world, common.LATCHED)
    node.create_subscription(String, 'session_config', on_config, common.LATCHED)
    node.create_subscription(SetParameters.Event, 'request_advice/_service_event', on_event,
                             common.INTROSPECTION)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, Exception):  # noqa: BLE001 - SIGINT ends the person
        pass
    finally:
        log.close()
        rclpy.try_shutdown()


if __name__ == '__main__':
    sys.path.insert(0, REPO)
    person(sys.argv)
