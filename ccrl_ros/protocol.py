"""Text encodings shared by the nodes and the bag analysis (no rclpy here).

The ROS system uses standard interfaces only, so a few values travel as text: numbers in
``diagnostic_msgs/KeyValue`` and the reply of ``request_advice`` (msg_docs/request_advice.md):
``request_id=<id> action=<move>`` for advice, ``request_id=<id> <why>`` for none, where a why
that starts with ``no advice:`` means the advisor has no advice for this state (the simulated
advisor cannot see the robot; a person sent none): not a fault, and a learner with several
advisors then asks the next one. Either may end with
`` importance=<x>``, the teacher's importance of the state (max Q* - min Q*, repr-exact), which
the teacher-initiated baselines need. The nodes
write and read them through these functions, and the offline analysis reads the recorded
messages with the same ones, so the two can never disagree.
"""
from __future__ import annotations

from typing import Any

N_MOVES = 6
REQUEST_ADVICE = 'request_advice'


def advice_service(index: int, n_advisors: int) -> str:
    """The (relative) name of advisor ``index``'s service: ``request_advice`` when the session
    has one advisor, ``advisor_<index>/request_advice`` when it has several."""
    return REQUEST_ADVICE if n_advisors == 1 else f'advisor_{index}/{REQUEST_ADVICE}'


def kv_text(value: Any) -> str:
    """A KeyValue value: ints as digits, floats round-trip exact (repr), bools lower-case."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return repr(value)
    return str(value)


UNSEEN = 'no advice:'
"""How the why of a reply starts when the advisor has no advice for the state."""
IMPORTANCE = 'importance='


def with_importance(text: str, importance: float | None) -> str:
    """``text`` with the `` importance=<x>`` tail (none for None)."""
    return text if importance is None else f'{text} {IMPORTANCE}{float(importance)!r}'


def split_importance(reason: str) -> tuple[str, float | None]:
    """(``reason`` without its importance tail, the importance or None if absent/unreadable)."""
    head, sep, tail = reason.rpartition(' ' + IMPORTANCE)
    if not sep or ' ' in tail:
        return reason, None
    try:
        value = float(tail)
    except ValueError:
        return reason, None
    return head, value if value == value and value >= 0.0 else None


def is_unseen(text: str) -> bool:
    """Whether the why of a reply without advice says the advisor has none for the state
    (rather than a bad request)."""
    return text.startswith(UNSEEN)


def decode_advice_reply(successful: bool, reason: str) -> tuple[int | None, int | None, str]:
    """(request id or None, the move or None, the text) of a ``request_advice`` reply; the
    importance tail is not part of the text (:func:`split_importance` reads it)."""
    reason, _importance = split_importance(reason)
    head, _, rest = reason.partition(' ')
    rid: int | None = None
    if head.startswith('request_id='):
        try:
            rid = int(head.split('=', 1)[1])
        except ValueError:
            rid = None
    if not successful:
        return rid, None, rest
    key, _, value = rest.partition('=')
    if key != 'action':
        return rid, None, f'malformed reply {rest!r}'
    try:
        move = int(value)
    except ValueError:
        return rid, None, f'malformed move {value!r}'
    if not 0 <= move < N_MOVES:
        return rid, None, f'move {move} outside 0..{N_MOVES - 1}'
    return rid, move, rest
