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
