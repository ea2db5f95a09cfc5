"""The text encodings shared by the nodes and the bag analysis."""
from ccrl_ros.protocol import decode_advice_reply, kv_text


def test_kv_text_round_trips():
    assert kv_text(True) == 'true' and kv_text(3) == '3'
    assert float(kv_text(0.1 + 0.2)) == 0.1 + 0.2


def test_decode_advice_reply():
    assert decode_advice_reply(True, 'request_id=7 action=3') == (7, 3, 'action=3')
    assert decode_advice_reply(False, 'request_id=7 outside the field of view') == (
        7, None, 'outside the field of view')
    assert decode_advice_reply(True, 'request_id=7 action=6')[1:] == (None,
                                                                      'move 6 outside 0..5')
    assert decode_advice_reply(True, 'request_id=7 action=nan')[1] is None
    assert decode_advice_reply(True, 'request_id=x action=1') == (None, 1, 'action=1')
    assert decode_advice_reply(True, 'garbage')[:2] == (None, None)


def test_importance_tail_round_trips_and_leaves_the_move():
    from ccrl_ros.protocol import is_unseen, split_importance, with_importance
    x = 0.1 + 0.2
    reason = with_importance('request_id=7 action=3', x)
    assert split_importance(reason) == ('request_id=7 action=3', x)
    assert decode_advice_reply(True, reason) == (7, 3, 'action=3')
    unseen = with_importance('request_id=8 no advice: the robot is outside the field of view',
                             0.5)
    rid, move, text = decode_advice_reply(False, unseen)
    assert (rid, move) == (8, None) and is_unseen(text)
    assert split_importance(unseen)[1] == 0.5
    assert not is_unseen(decode_advice_reply(False, 'request_id=8 bad request: x')[2])
    assert split_importance('request_id=7 action=3')[1] is None
    assert split_importance('request_id=7 action=3 importance=nan')[1] is None
    assert split_importance('request_id=7 action=3 importance=-1.0')[1] is None
    assert decode_advice_reply(True, 'request_id=7 action=3 importance=zz')[1] is None


def test_importance_of_a_numpy_number_is_plain_text():
    import numpy as np
    from ccrl_ros.protocol import split_importance, with_importance
    reason = with_importance('request_id=1 action=2', np.float64(0.25))
    assert reason == 'request_id=1 action=2 importance=0.25'
    assert decode_advice_reply(True, reason)[1] == 2 and split_importance(reason)[1] == 0.25


def test_action_and_observation_round_trip_by_name():
    from ccrl_ros.protocol import (RESET, Action, decode_action, decode_observation,
                                   observation, observation_problem, write_observation)
    act = decode_action([3, 0, RESET])
    assert act == (3, 0, RESET) and act.is_reset and act.episode == 3
    assert decode_action([1, 2]) is None and decode_action([1, 2, 3, 4]) is None
    assert Action.of(act) is act
    data = [0.0] * 9
    write_observation(data, 4, 7, (1, 2, 3), -0.1, 1, True, True)
    obs = decode_observation(data)
    assert obs == observation(4, 7, (1, 2, 3), -0.1, 1, True, True) == tuple(data)
    assert obs.cell == (1, 2, 3) and obs.ended and obs.is_terminal and obs.reward == -0.1
    assert observation_problem(data, 4) == ''
    assert 'outside the grid' in observation_problem(data, 3)
    assert observation_problem(data[:8], 4) == 'expected 9 values, got 8'
    assert decode_observation(data[:8]) is None
    reset = observation(2, 0, (0, 0, 0))
    assert reset == (2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0) and not reset.ended


def test_decisions_and_summaries_round_trip():
    from ccrl_ros import protocol
    from ccrl_ros.core.selftests import Decision
    d = Decision(episode=5, mode=1, ir=0.5, t_c=3.0, t_p=6.0, ml=0, order=(1, 0))
    values = {k: kv_text(v) for k, v in protocol.decision_values(
        d, session='abc', rejected_at=0, converged_at=0, episodes_done=4, instance='i',
        advisor_ml=(0, 0), advisor_refused=(False, False)).items()}
    assert protocol.parse_decision(values) == (5, 1, 4, 'i')
    assert protocol.parse_order(values, 2) == (1, 0) == protocol.recorded_order(values)
    assert protocol.recorded_order({'order': 'x'}) is None
    assert protocol.decision_message(d, 4, 0) == 'episode 5: guided (IR 0.500, ML 0)'
    row = {'episode': 5, 'steps': 12, 'reached': True, 'mode': 1, 'helped': 3,
           'requests': 4, 'unavailable': 1, 'helped_by': [1, 2], 'fallback': False}
    values = {k: kv_text(v) for k, v in protocol.summary_values(row, 'abc').items()}
    summary = protocol.Summary.parse(values, 2)
    assert (summary.episode, summary.steps, summary.reached, summary.helped,
            summary.helped_by, summary.fallback) == (5, 12, True, 3, (1, 2), False)
    assert protocol.recorded_counts(values, 2) == (1, 2)
    assert protocol.summary_message(row) == 'episode 5: 12 steps, goal, guided'


def test_no_advice_texts_are_the_kinds_the_analysis_counts():
    from ccrl_ros import protocol
    texts = {'declined': protocol.no_advice(protocol.ZERO_COMMAND),
             'outside the view': protocol.no_advice(protocol.OUTSIDE_VIEW),
             'superseded': protocol.superseded(7),
             'shutting down': protocol.no_advice(protocol.SHUTTING_DOWN),
             'timed out': protocol.no_command_within(30.0),
             'no advice': protocol.no_advice('something else')}
    for kind, text in texts.items():
        assert protocol.is_unseen(text) and protocol.no_advice_kind(text) == kind, text


def test_start_lines_match_their_patterns():
    from ccrl_ros import protocol
    from ccrl_ros.config import SessionConfig
    from ccrl_ros.core.world import load_world
    cfg = SessionConfig()
    world = load_world('I')
    lines = {'learner': protocol.learner_ready_line('I', 'ccrl', 200, 3, 'waiting for peers'),
             'learner_done': protocol.session_done_line(200, 4000, 1.5, 2666.0, 12),
             'supervisor': protocol.supervisor_ready_line(cfg.method, 200, 1),
             'simulator': protocol.simulator_ready_line(world, cfg.env),
             'advisor': protocol.advisor_ready_line(0, '/ccrl/request_advice', cfg.advisor, 3,
                                                    'I')}
    for kind, line in lines.items():
        pattern, keys = protocol.START_LINES[kind]
        m = pattern.search(line)
        assert m is not None and len(m.groups()) == len(keys), (kind, line)


def test_world_and_session_config_texts_round_trip():
    from ccrl_ros import protocol
    from ccrl_ros.config import SessionConfig
    from ccrl_ros.core.world import load_world
    cfg = SessionConfig(episodes=7, seed=3)
    assert protocol.decode_session_config(protocol.encode_session_config(cfg)) == cfg
    world = load_world('II')
    _doc, back, env = protocol.decode_world(protocol.encode_world(world, cfg.env))
    assert back.to_mapping() == world.to_mapping() and env == cfg.env
    assert protocol.decode_matched(True, protocol.encode_matched(['/a', '/b'])) == {'/a', '/b'}
    assert protocol.decode_matched(False, '/a') == set()
    assert protocol.event_advisor(protocol.events_topic('advisor_2/request_advice')) == 2
    assert protocol.event_advisor(protocol.events_topic('request_advice')) == 0
    assert protocol.event_advisor('action') is None
