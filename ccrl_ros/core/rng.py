"""Counter-based random streams, identical in plain Python, numba kernels and ROS nodes.

A draw is a pure function of (session seed, stream, episode, step): there is no generator
state to carry, so the reference loop, a compiled kernel, a learner node and an advisor node in
another process all compute the same number for the same step, and a learner resumed from a
checkpoint continues the same sequence.

The mixer is SplitMix64's finaliser (Steele, Lea & Flood 2014), a bijection on 64-bit words
with good avalanche; the unit float takes the top 53 bits, so it lies in [0, 1).

    key   = stream_key(seed, stream)
    u     = unit(mix64(key + counter(episode, step) * GOLDEN))
    counter(episode, step) = episode * 2**20 + step
"""
from __future__ import annotations

MASK64 = 0xFFFFFFFFFFFFFFFF
GOLDEN = 0x9E3779B97F4A7C15
MIX1 = 0xBF58476D1CE4E5B9
MIX2 = 0x94D049BB133111EB
STEP_BITS = 20
UNIT = 1.0 / (1 << 53)

# Stream ids: one per component that draws random numbers.
STREAM_LEARNER = 1
"""The learner's Boltzmann exploration: one draw per step it acts on its own."""
STREAM_ADVISOR = 2
"""The simulated advisor's softmax: one draw per step it answers."""
STREAM_SESSION = 3
"""Derivation of session seeds from a sweep seed."""
STREAM_Q_INIT = 5
"""The learner's initial Q table with ``q_init: noise``: the draw of (state, action) is
``uniform(key, state, action)``. (4 is the advisor's second numbers, core/advisor.py.)"""
ADVISOR_STREAM_STRIDE = 0x100
"""Stream ids of advisor i >= 1 of a multi-advisor session: base + i * stride (advisor_stream)."""


def advisor_stream(index: int, base: int = STREAM_ADVISOR) -> int:
    """The stream id of advisor ``index``'s stream ``base`` (STREAM_ADVISOR, or the answers'
    second numbers, advisor.STREAM_ADVISOR_AUX): ``base`` itself for advisor 0, so a
    single-advisor session keeps its streams, and ``base + 256 * index`` for the others
    (distinct from every base id below 256)."""
    if index < 0:
        raise ValueError(f'advisor index: got {index!r}, allowed an integer >= 0')
    return base + index * ADVISOR_STREAM_STRIDE


def mix64(z: int) -> int:
    """SplitMix64 finaliser on a 64-bit word."""
    z &= MASK64
    z = ((z ^ (z >> 30)) * MIX1) & MASK64
    z = ((z ^ (z >> 27)) * MIX2) & MASK64
    return z ^ (z >> 31)


def stream_key(seed: int, stream: int) -> int:
    """The key of one component's stream within a session."""
    return mix64(mix64(seed) ^ ((stream * GOLDEN) & MASK64))


def counter(episode: int, step: int) -> int:
    """The draw index of a step (episode from 1, step from 0 within the episode)."""
    return (episode << STEP_BITS) | step


def uniform(key: int, episode: int, step: int) -> float:
    """The stream's draw for (episode, step), uniform on [0, 1)."""
    return (mix64(key + counter(episode, step) * GOLDEN) >> 11) * UNIT


def session_seed(base_seed: int, replication: int, session: int) -> int:
    """The seed of session ``session`` of replication ``replication`` of a sweep.

    Every method and parameter combination gets the same seed for the same (replication,
    session), so comparisons between methods use common random numbers.
    """
    key = stream_key(base_seed, STREAM_SESSION)
    return mix64(key + counter(replication + 1, session) * GOLDEN) >> 1
