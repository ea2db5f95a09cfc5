"""The pure pieces behind the ROS 2 way (no ROS processes): which session a node serves and
when it is over (protocol.SessionTracker), how rcl types a ``-p`` value, how a missing part
of an episode is described, and the audit's exit statuses in ``ccrl audit --help``."""
from __future__ import annotations

import pytest

from ccrl_ros import protocol
from ccrl_ros.analysis.runs.bag_episodes import Episode, describe_missing, ranges
from ccrl_ros.protocol import RESET
from ccrl_ros.protocol import SessionStatus, SessionTracker

T = 1_000_000_000


def status(session: str, state: str, stamp: int) -> SessionStatus:
    return SessionStatus(session, state, stamp, 40, 40 if state == 'done' else 0)


def test_a_node_ends_with_the_session_it_serves():
    tracker = SessionTracker(started_ns=10 * T)
    assert tracker.take(status('a1', 'waiting', 11 * T)) == 'begin'
    assert tracker.take(status('a1', 'running', 12 * T)) == ''
    assert tracker.take(status('a1', 'stopped', 13 * T)) == ''   # may be resumed
    assert tracker.take(status('a1', 'running', 14 * T)) == ''   # resumed: the same session
    assert tracker.take(status('a1', 'done', 15 * T)) == 'end'
    assert tracker.take(status('a1', 'done', 15 * T)) == ''      # said once


def test_an_old_sessions_end_is_not_a_late_nodes_end():
    # The node started after that session ended (its learner still lingering, a bag played
    # back): not its session.
    late = SessionTracker(started_ns=20 * T)
    assert late.take(status('old', 'done', 15 * T)) == ''
    assert late.take(status('old', 'failed', 19 * T)) == ''
    # ... then serves the next session, and ends with it.
    assert late.take(status('new', 'waiting', 21 * T)) == 'begin'
    assert late.take(status('old', 'done', 22 * T)) == ''        # another session's end
    assert late.take(status('new', 'failed', 30 * T)) == 'end'


def test_an_end_after_the_node_started_ends_it_even_if_the_begin_was_missed():
    tracker = SessionTracker(started_ns=10 * T)
    assert tracker.take(status('s', 'done', 11 * T)) == 'end'
    assert tracker.session == 's' and tracker.ended


def test_a_learner_restarted_without_resume_is_a_new_session():
    tracker = SessionTracker(started_ns=0)
    assert tracker.take(status('first', 'running', T)) == 'begin'
    assert tracker.take(status('second', 'waiting', 2 * T)) == 'begin'
    assert tracker.take(status('first', 'done', 3 * T)) == ''
    assert tracker.take(status('second', 'done', 4 * T)) == 'end'


def test_session_status_values_round_trip_and_malformed_ones_are_named():
    s = SessionStatus('abc123', 'running', 5, 40, 3, True, 0)
    values = {k: protocol.kv_text(v) for k, v in s.values().items()}
    back = SessionStatus.from_values(values)
    assert back.values() == s.values()
    for key, value, needle in (('state', 'over', 'state'), ('session', '', 'session'),
                               ('session', 'a b', 'session'), ('stamp_ns', 'x', 'stamp_ns'),
                               ('episodes', '1.5', 'episodes')):
        with pytest.raises(ValueError, match=needle):
            SessionStatus.from_values(dict(values, **{key: value}))
    with pytest.raises(ValueError, match='no state'):
        SessionStatus.from_values({k: v for k, v in values.items() if k != 'state'})


@pytest.mark.parametrize('text, value', [
    ('40', 40), ('-3', -3), ('0x10', 16), ('abc', 'abc'), ('1.0', 1.0), ('1e3', 1000.0),
    ('.inf', float('inf')), ('-.inf', float('-inf')), ('true', True), ('Off', False),
    ('yes', True), ("'3'", '3'), ('"true"', 'true'), ('1_0', '1_0'), ('', ''),
    ('ccrl', 'ccrl'),
])
def test_a_command_line_value_is_typed_as_rcl_types_it(text, value):
    from ccrl_ros.ros_params import rcl_scalar
    got = rcl_scalar(text)
    assert got == value and type(got) is type(value)


def test_command_line_rules_are_read_inside_ros_args_only():
    from ccrl_ros.ros_params import command_line_parameters
    argv = ['learner', '-p', 'x:=1', '--ros-args', '-p', 'a:=1', '--param', 'learner:b:=x',
            '--params-file', 'f.yaml', '-r', '__ns:=/n', '--', '-p', 'c:=2', '--ros-args',
            '-p', 'd:=[1, 2]']
    assert command_line_parameters(argv) == [('', 'a', '1'), ('learner', 'b', 'x'),
                                             ('', 'd', '[1, 2]')]


def test_missing_parts_are_described_exactly():
    assert describe_missing(list(range(173)), 201, 'action') == \
        'first 173 of 201 actions not recorded'
    assert describe_missing([199, 200], 201, 'observation') == \
        'last 2 of 201 observations not recorded'
    assert describe_missing([0, 5, 6, 7], 20, 'action', 'observation') == \
        '4 of 20 actions and observations not recorded (moves 5-7 and the reset)'
    assert describe_missing(list(range(9)), 9, 'action') == 'none of its 9 actions recorded'
    assert ranges([1, 2, 3, 7, 9, 10]) == '1-3, 7, 9-10'


def test_an_episode_knows_what_it_lacks():
    ep = Episode(episode=4, decision={'episode': '4', 'mode': '0'},
                 summary={'episode': '4', 'steps': '3'})
    ep.actions = [(4, 2, 1)]
    ep.observations = [(4.0, s, 0, 0, 0, -0.1, 0, 0, 1.0 if s == 3 else 0.0) for s in (2, 3)]
    assert ep.missing()
    assert ep.gaps() == 'first 3 of 4 actions not recorded; first 2 of 4 observations not ' \
        'recorded'
    ep.summary = None
    ep.decision = None
    ep.actions = [(4, 0, RESET), (4, 0, 1)]
    ep.observations = [(4.0, 0, 0, 0, 0, 0, 0, 0, 0), (4.0, 1, 0, 0, 0, -0.1, 0, 0, 0)]
    assert ep.gaps() == 'no decision on mode recorded; not recorded after move 1; ' \
        'no episode_summary recorded'


def test_ccrl_audit_help_documents_the_exit_statuses(capsys):
    from ccrl_ros import cli
    with pytest.raises(SystemExit):
        cli.main(['audit', '--help'])
    out = capsys.readouterr().out
    for line in ('0  the run conforms', '1  the run departs', '2  the bag cannot be read',
                 '3  conforms where checkable'):
        assert line in out, out
