"""``request_advice`` (msg_docs/request_advice.md, teleop.md): the request's fields, the
reply's texts (advice, "no advice" of each kind, the importance tail) and the teleop prompt."""
from __future__ import annotations

from typing import Any, Mapping, Sequence

from ccrl_ros.errors import AdviceError
from ccrl_ros.protocol.names import N_MOVES


# --- request_advice (msg_docs/request_advice.md, teleop.md) ---------------------------------

REQUEST_FIELDS = ('episode', 'step', 'x', 'y', 'z', 'requester', 'request_id', 'seed')
"""Named parameters of a request_advice request, in this order (``seed`` is optional for an
advisor: the requesting learner's session seed)."""
MAX_NAME = 256
"""Longest requester name accepted."""


def request_fields(episode: int, step: int, cell: Sequence[int], requester: str,
                   request_id: int, seed: int) -> dict[str, Any]:
    """The named parameters of a request, in :data:`REQUEST_FIELDS` order."""
    return dict(zip(REQUEST_FIELDS, (episode, step, int(cell[0]), int(cell[1]), int(cell[2]),
                                     requester, request_id, seed)))


def check_request(fields: Mapping[str, Any], size: int) -> dict[str, Any]:
    """A request's fields (name -> Python value), checked for a grid of ``size``: AdviceError
    names the first bad one. ``request_id`` defaults to 0, ``requester`` to ''."""
    out = dict(fields)
    for name in ('episode', 'step', 'x', 'y', 'z'):
        value = out.get(name)
        if isinstance(value, bool) or not isinstance(value, int):
            raise AdviceError(f'{name}: got {value!r}, expected an integer')
    if out['episode'] < 1 or out['step'] < 0:
        raise AdviceError(f'episode {out["episode"]}, step {out["step"]}: expected '
                          'episode >= 1 and step >= 0')
    cell = (out['x'], out['y'], out['z'])
    if not all(0 <= c < size for c in cell):
        raise AdviceError(f'cell {list(cell)} is outside the grid [0, {size - 1}]^3')
    rid = out.get('request_id', 0)
    if isinstance(rid, bool) or not isinstance(rid, int):
        raise AdviceError(f'request_id: got {rid!r}, expected an integer')
    out['request_id'] = rid
    requester = out.get('requester', '')
    if not isinstance(requester, str) or len(requester) > MAX_NAME:
        raise AdviceError(f'requester: got {str(requester)[:40]!r}, expected a name of at most '
                          f'{MAX_NAME} characters')
    seed = out.get('seed')
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int)
                             or not 0 <= seed < 2 ** 63):
        raise AdviceError(f'seed: got {seed!r}, expected an integer in [0, 2^63)')
    return out


def request_cell(fields: Mapping[str, Any]) -> tuple[int, int, int]:
    """The cell a request asks about (KeyError, TypeError or ValueError if it has none)."""
    return (int(fields['x']), int(fields['y']), int(fields['z']))


UNSEEN = 'no advice:'
"""How the why of a reply starts when the advisor has no advice for the state."""
IMPORTANCE = 'importance='
BAD_REQUEST = 'bad request:'
OUTSIDE_VIEW = 'the robot is outside the field of view'
ZERO_COMMAND = 'the operator sent a zero command'
SHUTTING_DOWN = 'the advisor is shutting down'
NO_ADVICE_KINDS = (('declined', 'zero command'), ('outside the view', 'field of view'),
                   ('superseded', 'superseded'), ('shutting down', 'shutting down'),
                   ('timed out', 'no command within'))
"""The kinds of "no advice" a reply gives, by a phrase of its text (the texts below)."""


def advice_reason(request_id: int, text: str) -> str:
    """The reply's ``reason``: ``request_id=<id> action=<k>`` or ``request_id=<id> <why>``."""
    return f'request_id={request_id} {text}'


def advice_text(move: int) -> str:
    """The text of a reply that carries ``move``."""
    return f'action={move}'


def no_advice(why: str) -> str:
    """The text of a reply without advice for the state (not a fault)."""
    return f'{UNSEEN} {why}'


def superseded(request_id: int) -> str:
    return no_advice(f'superseded by request {request_id}')


def no_command_within(timeout: float) -> str:
    return no_advice(f'no command within {timeout:g} s')


def bad_request(err: Any) -> str:
    return f'{BAD_REQUEST} {err}'


def no_advice_kind(text: str) -> str:
    """The kind of a "no advice" text (a key of :data:`NO_ADVICE_KINDS`, else 'no advice')."""
    return next((kind for kind, phrase in NO_ADVICE_KINDS if phrase in text), 'no advice')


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


def parse_advice_reply(successful: bool, reason: str, request_id: int
                       ) -> tuple[bool, int | None, str]:
    """(is this the reply to ``request_id``, the move or None, the text) of a reply."""
    if reason.partition(' ')[0] != f'request_id={request_id}':
        return False, None, reason
    _rid, move, text = decode_advice_reply(successful, reason)
    return True, move, text


# --- the teleop prompt (msg_docs/teleop.md) --------------------------------------------------

PROMPT_IDLE = 'no request waiting'
PROMPT_STOPPED = 'teleop advisor stopped'


def prompt_head(request_id: int, requester: str, episode: int, step: int) -> str:
    return (f'ADVICE WANTED: request {request_id} from {requester} (episode {episode}, step '
            f'{step})')


def prompt_time_left(block: str, seconds: int) -> str:
    """``advice_prompt`` while a request waits: its block and the seconds left."""
    return f'{block}\ntime left: {seconds} s'


def prompt_outcome(request_id: int, text: str, still_waiting: bool) -> str:
    """``advice_prompt`` once a request is answered (``text``: the advice or the why)."""
    return f'request {request_id}: {text}' + ('' if still_waiting else f'\n{PROMPT_IDLE}')


def prompt_marker_text(request_id: int, seconds: int) -> str:
    return f'ADVICE WANTED (request {request_id})\n{seconds} s left'


__all__ = ['REQUEST_FIELDS', 'MAX_NAME', 'request_fields', 'check_request', 'request_cell',
           'UNSEEN', 'IMPORTANCE', 'BAD_REQUEST', 'OUTSIDE_VIEW', 'ZERO_COMMAND', 'SHUTTING_DOWN',
           'NO_ADVICE_KINDS', 'advice_reason', 'advice_text', 'no_advice', 'superseded',
           'no_command_within', 'bad_request', 'no_advice_kind', 'with_importance',
           'split_importance', 'is_unseen', 'decode_advice_reply', 'parse_advice_reply',
           'PROMPT_IDLE', 'PROMPT_STOPPED', 'prompt_head', 'prompt_time_left', 'prompt_outcome',
           'prompt_marker_text']
