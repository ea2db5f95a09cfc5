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
