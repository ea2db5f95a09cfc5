"""Text encodings shared by the nodes and the bag analysis (no rclpy here).

The ROS system uses standard interfaces only, so a few values travel as text: numbers in
``diagnostic_msgs/KeyValue`` and the reply of ``request_advice`` (msg_docs/request_advice.md):
``request_id=<id> action=<move>`` for advice, ``request_id=<id> <why>`` for none. The nodes
write and read them through these functions, and the offline analysis reads the recorded
messages with the same ones, so the two can never disagree.
"""
from __future__ import annotations

from typing import Any

N_MOVES = 6


def kv_text(value: Any) -> str:
    """A KeyValue value: ints as digits, floats round-trip exact (repr), bools lower-case."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return repr(value)
    return str(value)


def decode_advice_reply(successful: bool, reason: str) -> tuple[int | None, int | None, str]:
    """(request id or None, the move or None, the text) of a ``request_advice`` reply."""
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
