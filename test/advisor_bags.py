"""Synthetic bags of sessions with one or several advisors that answer however a test likes.

``write_advisor_bag`` runs the reference session loop (the core's Learner and Supervisor, as
``core.session.run_session`` does) and records what the node system would: per step that asks,
the learner calls the advisors in the decision's ranking, the next when one answers without a
move, exactly as ``nodes/learner.py`` does, each call as its four service events with stamps
(msg_docs/request_advice.md). Who answers is ``answer(advisor, state, episode, step, rid)``
-> ``(move or None, reason text, seconds to reply)``; the default is the session's simulated
advisors (whose reply carries the importance, as the advisor node's does). A reply of None
means no reply is recorded (the learner's advice timeout).
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np
import yaml

from ccrl_ros.config import SessionConfig
from ccrl_ros.core.advisor import SimulatedAdvisor
from ccrl_ros.core.agent import GridSimulator, Learner
from ccrl_ros.core.selftests import MODE_GUIDED, MODE_NAMES, Supervisor
from ccrl_ros.core.world import EVENT_GOAL, load_world, optimal_q
from ccrl_ros.protocol import advice_service, with_importance
from test_analysis_bags import EVENT, OBS_LABEL, TOPICS, Recorder, decision_values

Reply = tuple[int | None, str, float] | None
Answerer = Callable[[int, int, int, int, int], Reply]


def simulated(cfg: SessionConfig) -> Answerer:
    """The session's own simulated advisors, answering as the advisor node does."""
    world = load_world(cfg.world)
    trans = world.compile(cfg.env)
    q_star = optimal_q(trans, cfg.advisor_list[0].gamma)
    advisors = [SimulatedAdvisor.build(trans, a, cfg.seed, q_star=q_star,
                                       episodes=cfg.episodes, index=i)
                for i, a in enumerate(cfg.advisor_list)]

    def answer(i: int, state: int, episode: int, step: int, rid: int) -> Reply:
        move = advisors[i].advise(state, episode, step)
        text = (f'action={move}' if move is not None
                else 'no advice: the robot is outside the field of view')
        return move, with_importance(text, advisors[i].importance(state)), 0.0005
    return answer


def write_advisor_bag(cfg: SessionConfig, path: Path, answer: Answerer | None = None
                      ) -> None:
    world = load_world(cfg.world)
    trans = world.compile(cfg.env)
    n_adv = len(cfg.advisor_list)
    topics = {k: v for k, v in TOPICS.items() if k != 'request_advice/_service_event'}
    event_topics = [f'{advice_service(i, n_adv)}/_service_event' for i in range(n_adv)]
    for event_topic in event_topics:
        topics[event_topic] = EVENT
    answer = answer or simulated(cfg)
    rec = Recorder(path, topics)
    rec.put('session_config', rec.string(yaml.safe_dump(cfg.to_mapping(), sort_keys=False)))
    doc = {'world': world.to_mapping(), 'env': cfg.env.to_mapping(), 'frame_id': 'grid',
           'state_index': '(x * size + y) * size + z'}
    rec.put('world', rec.string(yaml.safe_dump(doc, sort_keys=False)))
    sup = Supervisor(cfg.method, trans.max_steps, n_advisors=n_adv)
    learner = Learner(cfg, trans.reward.shape[0])
    sim = GridSimulator(trans)
    rid = 0
    for n in range(1, cfg.episodes + 1):
        d = sup.decide()
        values = decision_values(d, sup)
        values['order'] = ','.join(str(i) for i in d.order)
        rec.put('mode', rec.status('ccrl supervisor: mode', f'episode {n}: '
                                   f'{MODE_NAMES[d.mode]}', values))
        learner.begin_episode(n, d.mode == MODE_GUIDED)
        s = sim.reset(n)
        rec.put('action', rec.array('std_msgs/msg/Int32MultiArray', 'episode,step,move',
                                    [n, 0, -1], np.int32))
        x, y, z = world.cell(s)
        rec.put('observation', rec.array('std_msgs/msg/Float64MultiArray', OBS_LABEL,
                                         [n, 0, x, y, z, 0, 0, 0, 0], np.float64))
        reached = False
        while True:
            t = sim.step_count
            asked = learner.wants_advice(s)
            advice: int | None = None
            who = 0
            if asked:
                for i in d.order:
                    rid += 1
                    cell = world.cell(s)
                    req = {'episode': n, 'step': t, 'x': cell[0], 'y': cell[1], 'z': cell[2],
                           'requester': '/ccrl/learner', 'request_id': rid}
                    reply = answer(i, s, n, t, rid)
                    topic = event_topics[i]
                    rec.put(topic, rec.event(0, rid, req, None))
                    rec.put(topic, rec.event(1, rid, req, None))
                    if reply is None:
                        continue
                    move, text, seconds = reply
                    rec.t += int(seconds * 1e9)
                    result = (move is not None, f'request_id={rid} {text}')
                    rec.put(topic, rec.event(2, rid, None, result))
                    rec.put(topic, rec.event(3, rid, None, result))
                    if move is not None:
                        advice, who = move, i
                        break
            a = learner.act(s, t, asked, advice, who)
            rec.put('action', rec.array('std_msgs/msg/Int32MultiArray', 'episode,step,move',
                                        [n, t, a], np.int32))
            out = sim.step(a)
            x, y, z = world.cell(out.state)
            rec.put('observation', rec.array(
                'std_msgs/msg/Float64MultiArray', OBS_LABEL,
                [n, out.step, x, y, z, out.reward, out.event, float(out.terminal),
                 float(out.done)], np.float64))
            learner.learn(s, a, out)
            reached = out.event == EVENT_GOAL
            if out.done:
                break
            s = out.state
        steps = sim.step_count
        rec.put('episode_summary', rec.status(
            'learner: episode', f'episode {n}: {steps} steps',
            {'episode': n, 'steps': steps, 'reached': reached, 'mode': d.mode,
             'helped': learner.helped, 'requests': learner.requests,
             'unavailable': learner.unavailable,
             'helped_by': ','.join(str(h) for h in learner.helped_by)}))
        sup.record(steps, reached, learner.helped, learner.helped_by)
        rec.writer.flush()
    rec.close()
