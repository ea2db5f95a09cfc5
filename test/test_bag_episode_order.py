"""A recorded run's episodes are assembled per topic in that topic's own order
(analysis/runs/bag_episodes.py): the recorder stamps by reception, and takes a reply of the
simulator before the learner's action it answers as often as after it."""
from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

from ccrl_ros.analysis.runs.bag_episodes import _Collector


def action(episode: int, step: int, move: int) -> SimpleNamespace:
    return SimpleNamespace(data=[episode, step, move])


def observation(episode: int, step: int) -> SimpleNamespace:
    return SimpleNamespace(data=[float(episode), float(step), 1.0, 1.0, 1.0, -1.0, 0.0, 0.0,
                                 0.0])


def test_a_resumed_reset_answered_before_the_reset_keeps_its_first_observation() -> None:
    """The killed run's part of episode 11, then the resumed run's, whose reset observation
    the recorder took before the reset (a fresh-clone run's bag: 'episode 11 incomplete
    (first 1 of 42 observation not recorded)'; the old reader cleared it with the reset)."""
    run = _Collector(Path('bag'), '')
    for topic, msg in [('/action', action(11, 0, -1)), ('/observation', observation(11, 0)),
                       ('/action', action(11, 0, 3)), ('/observation', observation(11, 1)),
                       # the resumed learner re-runs episode 11
                       ('/observation', observation(11, 0)), ('/action', action(11, 0, -1)),
                       ('/action', action(11, 0, 2)), ('/observation', observation(11, 1))]:
        run.take(topic, msg)
    assert [int(o.step) for o in run.observations[11]] == [0, 1]
    assert [(a.step, a.move) for a in run.actions[11]] == [(0, -1), (0, 2)]
