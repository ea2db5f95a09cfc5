"""The station's desk (what an answer must carry to be taken) and how ``ccrl launch`` plans
stations; no ROS, no browser."""
from __future__ import annotations

import threading

import pytest
import yaml

from ccrl_ros import protocol
from ccrl_ros.errors import ConfigError
from ccrl_ros.nodes.station_desk import DECLINED, Desk, Request


def new_request(rid: int, requester: str = 'l', timeout: float = 5.0) -> Request:
    return Request(rid=rid, requester=requester, episode=1, step=rid, cell=(6, 4, 9),
                   moves=['free'] * 6, timeout=timeout)


def test_only_the_waiting_request_with_its_key_and_a_move_is_taken():
    lines: list[str] = []
    desk = Desk(lines.append)
    r = new_request(7)
    desk.open(r)
    good = {'request_id': 7, 'key': r.key}
    for msg, why in (
            ('x', "malformed message 'x': expected an object"),
            ({**good, 'request_id': True}, "request_id: got 'True', expected an integer"),
            ({**good, 'key': 5}, "key: got '5'"),
            ({**good, 'move': 6}, 'move: got 6, expected 0..5 or none'),
            ({**good, 'move': -1}, 'move: got -1, expected 0..5 or none'),
            ({**good, 'move': 2.0}, "move: got '2.0'"),
            ({**good, 'request_id': 8, 'move': 1}, 'request 8: unknown request'),
            ({**good, 'key': 'forged', 'move': 1}, 'request 7: wrong key')):
        ok, text = desk.answer(msg, 'p')
        assert not ok and why in text, (msg, text)
        assert lines[-1] == f'answer from p refused: {text}'
    assert not r.event.is_set() and desk.current() is r
    assert desk.answer({**good, 'move': '3'}, 'p') == (True, 'request 7: advice right (3) '
                                                            'from p')
    assert r.event.is_set() and r.move == 3
    # A second answer to the same request (another page, a replay): refused.
    ok, text = desk.answer({**good, 'move': 1}, 'q')
    assert not ok and 'already answered' in text
    assert desk.close(r, closing=False) == protocol.advice_text(3)
    ok, text = desk.answer({**good, 'move': 1}, 'q')
    assert not ok and text == 'request 7: already closed (answered)'
    snap = desk.snapshot()
    assert snap['request'] is None and snap['tally']['advised'] == 1
    assert snap['tally']['refused_messages'] == 10 and len(snap['response_times']) == 1


def test_no_advice_supersede_timeout_and_shutdown_replies():
    desk = Desk(lambda _line: None)
    a, b = new_request(1), new_request(2)
    desk.open(a)
    desk.open(b)  # the same requester: a is superseded
    assert a.event.is_set() and desk.close(a, False) == protocol.superseded(2)
    assert desk.current() is b
    assert desk.answer({'request_id': 2, 'key': b.key, 'move': 'none'}, 'p')[0]
    assert desk.close(b, False) == DECLINED
    assert protocol.no_advice_kind(DECLINED) == 'declined'  # as ccrl analyze reads it
    c, d = new_request(3, timeout=2.5), new_request(4, requester='other')
    desk.open(c)
    desk.open(d)  # another requester: both wait, the oldest is answered first
    assert not c.event.is_set() and desk.current() is c
    ok, text = desk.answer({'request_id': 4, 'key': d.key, 'move': 0}, 'p')
    assert not ok and 'not the request waiting now' in text
    assert desk.close(c, False) == protocol.no_command_within(2.5)
    assert desk.close(d, True) == protocol.no_advice(protocol.SHUTTING_DOWN)
    t = desk.snapshot()['tally']
    assert (t['advised'], t['declined'], t['superseded'], t['timed_out'], t['unanswered']) == (
        0, 1, 1, 1, 1)


def test_an_answer_is_taken_once_among_racing_pages():
    desk = Desk(lambda _line: None)
    r = new_request(5)
    desk.open(r)
    results: list[bool] = []
    go = threading.Barrier(8)

    def page(i: int) -> None:
        go.wait()
        results.append(desk.answer({'request_id': 5, 'key': r.key, 'move': i % 6},
                                   f'page {i}')[0])
    threads = [threading.Thread(target=page, args=(i,)) for i in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert results.count(True) == 1 and r.by.startswith('page ')


def test_the_system_starts_one_station_per_advisor(tmp_path):
    from ccrl_ros.launcher.system import ADVISORS, load_system, node_params
    session = {'advisors': [{'tau': 0.01, 'view': 'limited'}, {'tau': 1.0}]}
    path = tmp_path / 'system.yaml'
    path.write_text(yaml.safe_dump({'session': session, 'advisor': 'station',
                                    'nodes': {'station': {'timeout': 12.0}}}))
    system = load_system(str(path))
    assert ADVISORS[system.advisor] == 'station'
    assert system.services() == ['/ccrl/advisor_0/request_advice',
                                 '/ccrl/advisor_1/request_advice']
    doc = node_params(system, system.session, str(tmp_path))
    assert doc['/**/learner']['ros__parameters']['advice_timeout'] == 22.0
    path.write_text(yaml.safe_dump({'session': {'method': {'method': 'importance'}},
                                    'advisor': 'station'}))
    with pytest.raises(ConfigError, match='advisor') as err:
        load_system(str(path))
    assert 'needs its importance' in str(err.value) and '\n' not in str(err.value)
