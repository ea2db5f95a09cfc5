"""``mode`` / ``mode/current`` and ``episode_summary`` (msg_docs/mode.md,
episode_summary.md): the values the supervisor and the learner exchange."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Iterable, Mapping

from ccrl_ros.core.learner_session import FAULTS
from ccrl_ros.core.selftests import MODE_NAMES
from ccrl_ros.protocol.values import get_int, join_numbers, kv_bool


# --- mode and mode/current (msg_docs/mode.md) -----------------------------------------------

MODE_STATUS = 'ccrl supervisor: mode'
SUPERVISOR_CONFIGURATION = 'ccrl supervisor: configuration'
SUPERVISOR_SELF_TEST = 'ccrl supervisor: self test'


def decision_values(decision: Any | None, *, session: str, rejected_at: int,
                    converged_at: int, episodes_done: int, instance: str,
                    advisor_ml: Iterable[int], advisor_refused: Iterable[bool],
                    advisor_trust: Iterable[float] | None = None) -> dict[str, Any]:
    """The values of a supervisor status: the decision (a ``core.selftests.Decision``, None at
    the session's end) and the supervisor's state."""
    values: dict[str, Any] = {}
    if decision is not None:
        values.update({'episode': decision.episode, 'mode': decision.mode,
                       'mode_name': decision.mode_name, 'ir': decision.ir,
                       't_c': decision.t_c, 't_p': decision.t_p, 'ml': decision.ml,
                       'order': join_numbers(decision.order)})
    if session:
        values['session'] = session
    values.update({'rejected_at': rejected_at, 'converged_at': converged_at,
                   'episodes_done': episodes_done, 'instance': instance,
                   'advisor_ml': join_numbers(advisor_ml),
                   'advisor_refused': join_numbers(advisor_refused)})
    if advisor_trust is not None:
        values['advisor_trust'] = join_numbers(advisor_trust)
    return values


def decision_message(decision: Any | None, episodes_done: int, ml: int) -> str:
    """The status line of a decision (None: the session is over)."""
    if decision is None:
        return f'session over after {episodes_done} episodes, ML={ml}'
    ir = 'undefined' if math.isnan(decision.ir) else f'{decision.ir:.3f}'
    return f'episode {decision.episode}: {decision.mode_name} (IR {ir}, ML {decision.ml})'


def parse_decision(values: Mapping[str, str]) -> tuple[int, int, int, str]:
    """(episode, mode, episodes_done, instance) of a mode message; KeyError or ValueError if
    malformed."""
    episode = int(values['episode'])
    mode = int(values['mode'])
    if not 0 <= mode < len(MODE_NAMES):
        raise ValueError(f'mode {mode} outside 0..{len(MODE_NAMES) - 1}')
    done = int(values.get('episodes_done', episode - 1))
    if done != episode - 1:
        raise ValueError(f'episodes_done {done} does not precede episode {episode}')
    return episode, mode, done, values.get('instance', '')


def parse_order(values: Mapping[str, str], n_advisors: int) -> tuple[int, ...]:
    """The ranking of a mode message (``order``: ``'1,0'``, most trusted first); all advisors
    by index when it has none (a fallback episode, a supervisor of one advisor). ValueError if
    it names an advisor twice or one outside 0..n_advisors-1."""
    text = values.get('order')
    if text is None:
        return tuple(range(n_advisors))
    order = tuple(int(p) for p in text.split(',')) if text.strip() else ()
    if len(set(order)) != len(order) or not all(0 <= i < n_advisors for i in order):
        raise ValueError(f'order {text!r}: expected distinct advisors in 0..{n_advisors - 1}')
    return order


def recorded_order(values: Mapping[str, str]) -> tuple[int, ...] | None:
    """The ranking a recorded decision carries (None: none recorded, or unreadable)."""
    text = values.get('order')
    if text is None:
        return None
    try:
        return tuple(int(x) for x in text.split(',')) if text.strip() else ()
    except ValueError:
        return None


def final_ml(values: Mapping[str, str]) -> int | None:
    """ML after the session from the supervisor's final status (``ml``, or its message's
    ``ML=m``); None if it does not say."""
    if 'ml' in values:
        return get_int(values, 'ml')
    msg = values.get('__message__', '')
    if 'ML=' in msg:
        try:
            return int(msg.rsplit('ML=', 1)[1].split()[0].rstrip(','))
        except ValueError:
            return None
    return None


# --- episode_summary (msg_docs/episode_summary.md) ------------------------------------------

EPISODE_STATUS = 'learner: episode'


def summary_values(row: Mapping[str, Any], session: str, replay: bool = False
                   ) -> dict[str, Any]:
    """The values of the summary of the learner's episode record ``row``."""
    values = {k: row[k] for k in ('episode', 'steps', 'reached', 'mode', 'helped',
                                  'requests', 'unavailable')}
    values['helped_by'] = join_numbers(row.get('helped_by', [row['helped']]))
    values.update({k: row.get(k, 0) for k in FAULTS})
    values['fallback'] = bool(row.get('fallback'))
    values['session'] = session
    if replay:
        values['replay'] = True
    return values


def summary_message(row: Mapping[str, Any], replay: bool = False) -> str:
    return (f'episode {row["episode"]}: {row["steps"]} steps, '
            f'{"goal" if row["reached"] else "no goal"}, {MODE_NAMES[row["mode"]]}'
            + (' (fallback)' if row.get('fallback') else '') + (' (replay)' if replay else ''))


def parse_counts(text: str, n: int) -> tuple[int, ...]:
    """The per-advisor counts ``'3,0'`` of a summary's ``helped_by``; ValueError if malformed."""
    parts = [p for p in text.split(',')] if text.strip() else []
    if len(parts) != n:
        raise ValueError(f'helped_by {text!r}: expected {n} comma-separated counts')
    counts = tuple(int(p) for p in parts)
    if any(c < 0 for c in counts):
        raise ValueError(f'helped_by {text!r}: negative count')
    return counts


@dataclass(frozen=True)
class Summary:
    """An episode summary as the supervisor takes it (:meth:`parse`)."""

    episode: int
    steps: int
    reached: bool
    helped: int
    mode: int | None
    fallback: bool
    helped_by: tuple[int, ...]

    @classmethod
    def parse(cls, values: Mapping[str, str], n_advisors: int) -> Summary:
        """KeyError, ValueError or AttributeError if a value is missing or malformed."""
        episode = int(values['episode'])
        steps = int(values['steps'])
        reached = values['reached'].strip().lower()
        if reached not in ('true', 'false', '1', '0'):
            raise ValueError(f'reached {values["reached"]!r}')
        helped = int(values['helped'])
        mode = int(values['mode']) if 'mode' in values else None
        fallback = kv_bool(values.get('fallback', 'false'))
        if 'helped_by' in values or n_advisors > 1:
            helped_by = parse_counts(values['helped_by'], n_advisors)
            if sum(helped_by) != helped:
                raise ValueError(f'helped_by {values["helped_by"]!r} does not add up to '
                                 f'helped {helped}')
        else:
            helped_by = (helped,)
        return cls(episode, steps, reached in ('true', '1'), helped, mode, fallback, helped_by)


def recorded_counts(values: Mapping[str, str], n: int) -> tuple[int, ...]:
    """Helped steps per advisor of a recorded summary (its ``helped_by``; without a readable
    one: all to advisor 0)."""
    helped = get_int(values, 'helped')
    try:
        counts = tuple(int(x) for x in values['helped_by'].split(','))
    except (KeyError, ValueError):
        counts = ()
    return counts if len(counts) == n else (helped,) + (0,) * (n - 1)


__all__ = ['MODE_STATUS', 'SUPERVISOR_CONFIGURATION', 'SUPERVISOR_SELF_TEST', 'decision_values',
           'decision_message', 'parse_decision', 'parse_order', 'recorded_order', 'final_ml',
           'EPISODE_STATUS', 'summary_values', 'summary_message', 'parse_counts', 'Summary',
           'recorded_counts']
