"""Compiled numba kernels that run many learning sessions at once, exactly like the reference.

The kernels repeat ``ccrl_ros.core.session.run_session`` operation for operation, so a
session run here is identical to the reference one for the same seed: every episode's steps,
result, mode and counts, the rejection and convergence episodes, the greedy path and the final Q
table bit for bit. The rules that make this hold:

* the random draws are the same SplitMix64 counter-based function of (key, episode, step),
  computed in ``np.uint64`` throughout (mixing uint64 with int64 in numba gives float64);
* the floating-point operations of the softmax, the Q backup and the improvement rate are the
  same operations in the same order; no ``fastmath`` (it would reassociate sums and contract
  multiply-adds into FMAs);
* ``1/T = n ** beta`` and the advisor's weights are computed outside the per-step path, with the
  same expressions the reference uses;
* the supervisor's decision logic mirrors ``ccrl_ros.core.selftests.Supervisor`` branch for
  branch, including that ``decide()`` records ``converged_at`` on first detection and that a
  rejection takes effect from the episode after the guided one;
* the learning rules beyond Q-learning over all six actions (``update``, ``advised_update``,
  ``ia_width``; see ``ccrl_ros.core.agent.Learner``) take a separate, non-inlined path
  (``_general_move``), so the default rules' hot loop is the one it always was; the other
  rules (collision backup, Q initialisation, eq. 7's n, eq. 3's reference) are per-session
  parameters outside the per-step path.

``packing.run_into`` is the entry point of ``ccrl_ros.engine.batch.run_batch``: it groups the
batch's sessions by compiled world (world, env rules, advisor gamma), packs the per-session
parameters into arrays and makes one parallel kernel call per group: ``prange`` over chunks of
sessions, one per thread, each thread interleaving a few sessions ("lanes") step by step so the
core overlaps their dependency chains. Performance notes: ``docs/performance.md``.

Why the compiled code stays in one file of about 1,300 lines: numba's on-disk cache
(``cache=True``) is keyed by the file that defines a kernel, so a helper moved to another module
and changed there would leave a stale compiled kernel in every developer's cache; and the
per-step code stays inside ``_run_chunk`` (about 130 lines) because passing arrays, or tuples
of them, into inlined helpers that branch added reference counting to every step (measured
0.2-0.7 of today's speed; the comment in ``_run_chunk`` has the numbers). One advisor keeps its
own path beside ``_multi_advise`` for the same reason: through ``_multi_advise`` it ran at 0.80.
The Python side (packing configs into the parameter arrays, ``group_arrays``, ``run_into``) is
``ccrl_ros.engine.packing``, which imports the kernels' column constants; the types a batch
reads and fills (``BatchResult``, ``WorldCache``, ``empty_result``) are
``ccrl_ros.engine.batch_data``, below every engine, re-exported by ``ccrl_ros.engine.batch``.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit, prange

from ccrl_ros.config import MAX_ADVISORS
from ccrl_ros.core import rng
from ccrl_ros.records import methods
from ccrl_ros.core.advisor import (MODEL_ADVERSARIAL, MODEL_DEGRADING, MODEL_RELIABLE,
                                   MODEL_SOFTMAX)
from ccrl_ros.core.selftests import (MODE_AUTONOMOUS, MODE_CONVERGED, MODE_GUIDED,
                                     MODE_REJECTED, MODE_WARMUP)
from ccrl_ros.core.world import EVENT_GOAL

N_ACTIONS = 6
SCRATCH = 8
"""Per-lane width of the softmax's scratch arrays (xs, w, idx): N_ACTIONS padded to 8."""

ADVISOR_MODEL_CODES = (MODEL_SOFTMAX, MODEL_RELIABLE, MODEL_DEGRADING, MODEL_ADVERSARIAL)
"""The advisor models (``records.advisor_models`` codes) whose answer _advise_model computes; the
packing refuses any other (a new model adds its branch there and its code here)."""
METHOD_CODES = {m.name: m.code for m in methods.ALL}
"""Method name -> kernel code (``Method.code``)."""
CONVERGENCE_CODES = {'goal': 0, 'literal': 1, 'off': 2}
"""Convergence rule name -> kernel code."""
C_GOAL, C_LITERAL, C_OFF = 0, 1, 2
RULE_CODES = {'q_learning': 0, 'sarsa': 1, 'none': 2}
"""Backup rule of a move (LearnerConfig.update / advised_update) -> kernel code."""
RULE_Q, RULE_SARSA, RULE_NONE = 0, 1, 2
Q_INIT_CODES = {'zero': 0, 'optimistic': 1, 'pessimistic': 2, 'noise': 3}
"""LearnerConfig.q_init -> kernel code."""
QI_ZERO, QI_OPTIMISTIC, QI_PESSIMISTIC, QI_NOISE = 0, 1, 2, 3

# Columns of the per-session integer parameter array.
I_ASK, I_K, I_WARMUP_GUIDED, I_CONVERGENCE, I_STICKY, I_MISLEAD_NEEDS_HELP, \
    I_FAILED_STEPS, I_LIMITED, I_TAU, I_BETA, I_MODEL, I_DEGRADE, I_TRUST, I_PROBE, \
    I_BUDGET, I_NADV, I_RULE, I_ARULE, I_TRIED, I_QINIT, I_MISLEAD_RUN, I_MISLEAD_GE, \
    I_TESTS, N_IPAR = range(24)
# I_ASK: the method's ASK_* kind (ask_kind); I_TESTS: it runs CCRL's episode tests, and asks
# only in guided episodes (Method.episode_tests).
# Columns of the per-session float parameter array.
F_LAM, F_OMEGA, F_PSI, F_ALPHA, F_GAMMA, F_RHO, F_TRUST_A, F_TRUST_B, F_FORGET, F_TRUST_THR, \
    F_IMPORTANCE, F_STUDENT_IMP, F_QSCALE, N_FPAR = range(14)

# Columns of the per-session, per-advisor integer parameters (apar [G, A, N_APAR]); the float
# parameter is arho [G, A] and the keys akeys [G, A, N_AK].
A_LIM, A_TI, A_MODEL, A_DI, N_APAR = range(5)
AK_MAIN, AK_AUX, N_AK = range(3)
"""Columns of akeys: the advisor's main stream (its softmax draw u) and its second numbers."""
K_LEARNER, K_ADVISOR, K_AUX, N_LK = range(4)
"""Columns of a lane's stream keys (lkeys): the learner's, and its one advisor's two."""
# Columns of a lane's per-advisor integer state (ls) and float state (lt), several advisors.
S_ML = 0
S_HELP = MAX_ADVISORS
S_ORD = 2 * MAX_ADVISORS
S_NORD = 3 * MAX_ADVISORS
N_LS = 3 * MAX_ADVISORS + 1
T_A = 0
T_B = MAX_ADVISORS
N_LT = 2 * MAX_ADVISORS

# The packed per-move flags: bit 0 terminal, bit 1 no bootstrap (Transitions.no_bootstrap),
# bits 2-3 the world's EVENT_* code.
FLAG_TERMINAL = 1
FLAG_NO_BOOTSTRAP = 2
FLAG_EVENT_SHIFT = 2

# What a lane does about advice during an episode.
ASK_NEVER = 0
ASK_ALWAYS = 1
"""CCRL in a guided episode: every step."""
ASK_UNSURE = 2
"""IA, or combined in a guided episode: when the Q row is narrower than Psi (eq. 5)."""
# The budgeted baselines (codes above ASK_UNSURE take _baseline_advice's path).
ASK_EARLY = 3
ASK_TEACHER = 4
"""importance advising: where the teacher's importance exceeds its threshold."""
ASK_MISTAKE = 5
ASK_UNCERTAIN = 6
"""ask_uncertain: IA's test, budgeted."""
ASK_STUDENT = 7
"""ask_important: where the learner's Q range exceeds its threshold."""


DEFAULT_LANES = 2
"""Sessions interleaved per thread (see _run_chunk)."""


class WorldArrays(NamedTuple):
    """A compiled world, flat (``packing.pack_transitions``): ``nxt`` int32 [S * 6] next state,
    ``flags`` uint8 [S * 6] (event << FLAG_EVENT_SHIFT | FLAG_TERMINAL | FLAG_NO_BOOTSTRAP),
    ``rew_event`` the reward by event, ``in_view`` bool [S], and the start state and step
    limit."""

    nxt: np.ndarray
    flags: np.ndarray
    rew_event: np.ndarray
    in_view: np.ndarray
    start: int
    max_steps: int


class AdvisorArrays(NamedTuple):
    """The advisors of a group: softmax tables ``adv_cum`` / ``adv_last`` [tau index, ...]
    (:func:`advisor_tables`), the degrading advisors' 1/tau_n ``dinv`` [degrade index, n],
    ``q_star`` flat [S * 6], the teacher's ``importance`` [S], and per session and advisor
    ``apar`` [G, A, N_APAR], ``arho`` [G, A], ``akeys`` [G, A, 2] (``packing.advisor_params``)."""

    adv_cum: np.ndarray
    adv_last: np.ndarray
    dinv: np.ndarray
    q_star: np.ndarray
    importance: np.ndarray
    apar: np.ndarray
    arho: np.ndarray
    akeys: np.ndarray


class SessionArrays(NamedTuple):
    """The group's sessions: their rows in the batch, ``inv_temps`` [(beta, offset) index, n],
    the parameter columns ``ipar`` (I_*) and ``fpar`` (F_*), and the stream keys of the
    learner, the advisor, its second numbers and the Q init (``packing.session_params``)."""

    rows: np.ndarray
    inv_temps: np.ndarray
    ipar: np.ndarray
    fpar: np.ndarray
    lkey: np.ndarray
    akey: np.ndarray
    xkey: np.ndarray
    qkey: np.ndarray


class OutArrays(NamedTuple):
    """The BatchResult's arrays the kernels fill (row ``rows[j]`` for session j); ``q`` is
    a [1, 1, 6] dummy unless Q tables are kept."""

    steps: np.ndarray
    reached: np.ndarray
    mode: np.ndarray
    helped: np.ndarray
    requests: np.ndarray
    unavailable: np.ndarray
    ml: np.ndarray
    rejected: np.ndarray
    converged: np.ndarray
    greedy: np.ndarray
    q: np.ndarray
    helped_by: np.ndarray
    advisor_ml: np.ndarray


# exp(x) rounds to exactly 0.0 for x < ln(2**-1075) = -745.1332... (the test suite checks the
# platform's libm), so skipping the call there keeps the weights bit-identical.
EXP_UNDERFLOW = -745.2

# SplitMix64 constants as uint64, so numba keeps the arithmetic in 64-bit unsigned words.
_GOLDEN = np.uint64(rng.GOLDEN)
_MIX1 = np.uint64(rng.MIX1)
_MIX2 = np.uint64(rng.MIX2)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S11 = np.uint64(11)
_STEP_BITS = np.uint64(rng.STEP_BITS)
_UNIT = rng.UNIT


@njit(inline='always')
def _uniform(key: np.uint64, episode: int, step: int) -> float:
    """rng.uniform in uint64 arithmetic (wrapping multiply = the reference's & MASK64)."""
    c = (np.uint64(episode) << _STEP_BITS) | np.uint64(step)
    z = key + c * _GOLDEN
    z = (z ^ (z >> _S30)) * _MIX1
    z = (z ^ (z >> _S27)) * _MIX2
    z = z ^ (z >> _S31)
    return np.float64(z >> _S11) * _UNIT


@njit(inline='always')
def _ix(i: int) -> np.uint64:
    """An index known to be >= 0, as uint64: numba then skips its negative-index wraparound
    code (a shift, a mask and an add per access) on the hot loads."""
    return np.uint64(i)


@njit(inline='always')
def _softmax(q: np.ndarray, b: int, inv_temp: float, u: float, xs: np.ndarray, w: np.ndarray,
             idx: np.ndarray, o: int) -> int:
    """learner.softmax_choice on the row q[b:b+6]: the same weights, sums and comparisons.

    ``xs``, ``w`` and ``idx`` are the lane's scratch (from offset ``o``). Two shortcuts keep
    every weight and the choice bit-identical while calling exp less and branching less:

    * exp(x) is exactly 1.0 for x == 0 (the maximum and its ties) and exactly 0.0 below
      EXP_UNDERFLOW, so exp is called only for the other arguments, in one compact loop
      (six data-dependent branches would mispredict often): :func:`_softmax_weights`;
    * the running sums are nondecreasing, so the first a with u * total < sum_a is the number
      of sums <= u * total, counted without branches (:func:`_softmax_pick`).
    """
    x0, x1, x2, x3, x4, x5 = _softmax_args(q, b, inv_temp)
    w0, w1, w2, w3, w4, w5 = _softmax_weights(x0, x1, x2, x3, x4, x5, xs, w, idx, o)
    return _softmax_pick(u, w0, w1, w2, w3, w4, w5)


@njit(inline='always')
def _softmax_args(q: np.ndarray, b: int, inv_temp: float
                  ) -> tuple[float, float, float, float, float, float]:
    """The softmax's exponents (q[b + a] - max) * inv_temp, the maximum found in the
    reference's order."""
    q0 = q[_ix(b)]
    q1 = q[_ix(b + 1)]
    q2 = q[_ix(b + 2)]
    q3 = q[_ix(b + 3)]
    q4 = q[_ix(b + 4)]
    q5 = q[_ix(b + 5)]
    m = q0
    if q1 > m:
        m = q1
    if q2 > m:
        m = q2
    if q3 > m:
        m = q3
    if q4 > m:
        m = q4
    if q5 > m:
        m = q5
    return ((q0 - m) * inv_temp, (q1 - m) * inv_temp, (q2 - m) * inv_temp,
            (q3 - m) * inv_temp, (q4 - m) * inv_temp, (q5 - m) * inv_temp)


@njit(inline='always')
def _softmax_weights(x0: float, x1: float, x2: float, x3: float, x4: float, x5: float,
                     xs: np.ndarray, w: np.ndarray, idx: np.ndarray, o: int
                     ) -> tuple[float, float, float, float, float, float]:
    """The weights exp(x_a), with exp called only where it is neither exactly 1.0 (x == 0)
    nor exactly 0.0 (x < EXP_UNDERFLOW); ``xs``, ``w``, ``idx`` [o:o + N_ACTIONS] scratch."""
    xs[_ix(o)] = x0
    xs[_ix(o + 1)] = x1
    xs[_ix(o + 2)] = x2
    xs[_ix(o + 3)] = x3
    xs[_ix(o + 4)] = x4
    xs[_ix(o + 5)] = x5
    # Default weights (1 at zero, 0 elsewhere) and the list of arguments exp must see: each
    # action is written at the list's end, which advances only if it needs exp. A NaN
    # argument goes to exp, as in the reference.
    n = 0
    w[_ix(o)] = 1.0 if x0 == 0.0 else 0.0
    idx[_ix(o)] = 0
    n += (x0 != 0.0) & (not (x0 < EXP_UNDERFLOW))
    w[_ix(o + 1)] = 1.0 if x1 == 0.0 else 0.0
    idx[_ix(o + n)] = 1
    n += (x1 != 0.0) & (not (x1 < EXP_UNDERFLOW))
    w[_ix(o + 2)] = 1.0 if x2 == 0.0 else 0.0
    idx[_ix(o + n)] = 2
    n += (x2 != 0.0) & (not (x2 < EXP_UNDERFLOW))
    w[_ix(o + 3)] = 1.0 if x3 == 0.0 else 0.0
    idx[_ix(o + n)] = 3
    n += (x3 != 0.0) & (not (x3 < EXP_UNDERFLOW))
    w[_ix(o + 4)] = 1.0 if x4 == 0.0 else 0.0
    idx[_ix(o + n)] = 4
    n += (x4 != 0.0) & (not (x4 < EXP_UNDERFLOW))
    w[_ix(o + 5)] = 1.0 if x5 == 0.0 else 0.0
    idx[_ix(o + n)] = 5
    n += (x5 != 0.0) & (not (x5 < EXP_UNDERFLOW))
    for i in range(n):
        a = idx[_ix(o + i)]
        w[_ix(o + a)] = math.exp(xs[_ix(o + a)])
    return (w[_ix(o)], w[_ix(o + 1)], w[_ix(o + 2)], w[_ix(o + 3)], w[_ix(o + 4)],
            w[_ix(o + 5)])


@njit(inline='always')
def _softmax_pick(u: float, w0: float, w1: float, w2: float, w3: float, w4: float,
                  w5: float) -> int:
    """The action of draw u from the weights: the first a with u * total < w_0 + ... + w_a.

    The test u * total < total guards the reference's fallback (u * total rounded up to the
    total, or a NaN), which is then taken literally.
    """
    # The reference starts its sums from 0.0; 0.0 + w0 == w0 exactly for w0 >= 0.
    a1 = w0 + w1
    a2 = a1 + w2
    a3 = a2 + w3
    a4 = a3 + w4
    a5 = a4 + w5
    x = u * a5
    if x < a5:
        return int(np.int64(w0 <= x) + np.int64(a1 <= x) + np.int64(a2 <= x)
                   + np.int64(a3 <= x) + np.int64(a4 <= x))
    # The reference's loop when no running sum exceeds u * total before the last one (or a
    # NaN): the first a with x < sum_a, else the last action of nonzero weight.
    if x < w0:
        return 0
    if x < a1:
        return 1
    if x < a2:
        return 2
    if x < a3:
        return 3
    if x < a4:
        return 4
    if w5 > 0.0:
        return 5
    if w4 > 0.0:
        return 4
    if w3 > 0.0:
        return 3
    if w2 > 0.0:
        return 2
    if w1 > 0.0:
        return 1
    return 0


@njit(cache=True)
def advisor_tables(q_star: np.ndarray, inv_tau: float) -> tuple[np.ndarray, np.ndarray]:
    """Running sums of the advisor's softmax weights per state, and its fallback action.

    The advisor's weights depend on the state only, so they are computed once per (world,
    tau): ``cum[s, a] = w_0 + ... + w_a`` exactly as softmax_choice accumulates them, and
    ``last[s]`` the last action of nonzero weight.
    """
    n_states = q_star.shape[0]
    cum = np.empty((n_states, N_ACTIONS), dtype=np.float64)
    last = np.zeros(n_states, dtype=np.int64)
    for s in range(n_states):
        m = q_star[s, 0]
        for a in range(1, N_ACTIONS):
            if q_star[s, a] > m:
                m = q_star[s, a]
        acc = 0.0
        for a in range(N_ACTIONS):
            w = math.exp((q_star[s, a] - m) * inv_tau)
            if w > 0.0:
                last[s] = a
            acc += w
            cum[s, a] = acc
    return cum, last


@njit(inline='always')
def _advise(cum: np.ndarray, last: np.ndarray, ti: int, s: int, u: float) -> int:
    """The advisor's softmax choice from the precomputed running sums (tau index ti)."""
    x = u * cum[ti, s, N_ACTIONS - 1]
    for a in range(N_ACTIONS):
        if x < cum[ti, s, a]:
            return a
    return last[ti, s]


@njit(inline='never')
def _advise_model(model: int, adv_cum: np.ndarray, adv_last: np.ndarray, ti: int, s: int,
                  u: float, q_star: np.ndarray, inv_tau_n: float, rho: float,
                  aux_key: np.uint64, n: int, t: int, xs: np.ndarray, w: np.ndarray,
                  idx: np.ndarray, o: int) -> int:
    """SimulatedAdvisor.advise for the models other than softmax (q_star flat [S * 6])."""
    b = s * N_ACTIONS
    if model == MODEL_DEGRADING:
        return _softmax(q_star, b, inv_tau_n, u, xs, w, idx, o)
    if model == MODEL_RELIABLE:
        if u < rho:
            best = 0
            for a in range(1, N_ACTIONS):
                if q_star[b + a] > q_star[b + best]:
                    best = a
            return best
        return int(_uniform(aux_key, n, t) * N_ACTIONS)
    # MODEL_ADVERSARIAL (the packing lets no other code through: ADVISOR_MODEL_CODES)
    if u < rho:
        worst = 0
        for a in range(1, N_ACTIONS):
            if q_star[b + a] < q_star[b + worst]:
                worst = a
        return worst
    return _advise(adv_cum, adv_last, ti, s, _uniform(aux_key, n, t))


@njit(inline='always')
def _row_width(q: np.ndarray, b: int) -> float:
    """learner.row_width on q[b:b+6]."""
    lo = q[_ix(b)]
    hi = lo
    for a in range(1, N_ACTIONS):
        v = q[_ix(b + a)]
        if v > hi:
            hi = v
        if v < lo:
            lo = v
    return hi - lo


@njit(inline='always')
def _tried_width(q: np.ndarray, b: int, mask: int) -> float:
    """learner.tried_width on q[b:b+6] with the tried-action bit mask ``mask``."""
    lo = 0.0
    hi = 0.0
    first = True
    for a in range(N_ACTIONS):
        if (mask >> a) & 1:
            v = q[_ix(b + a)]
            if first:
                lo = v
                hi = v
                first = False
            else:
                if v > hi:
                    hi = v
                if v < lo:
                    lo = v
    return hi - lo


@njit(inline='always')
def _width(q: np.ndarray, b: int, use_tried: bool, tried: np.ndarray, ti: int) -> float:
    """Learner.width: the row's range, or over the tried actions (``tried[ti]``)."""
    if use_tried:
        return _tried_width(q, b, tried[ti])
    return _row_width(q, b)


@njit(inline='always')
def _row_max(q: np.ndarray, b: int) -> float:
    """learner.row_max on q[b:b+6] (same comparison order)."""
    m = q[_ix(b)]
    for a in range(1, N_ACTIONS):
        v = q[_ix(b + a)]
        if v > m:
            m = v
    return m


@njit(inline='always')
def _decide(n: int, asks_tests: bool, rejected_at: int, converged_at: int, sticky: bool,
            conv_rule: int, run_equal: int, run_reached: int, k: int, warmup_guided: bool,
            lam: float, costs: np.ndarray, co: int) -> tuple[int, int]:
    """Supervisor.decide() for episode n: (mode, converged_at after the decision).

    ``costs[co + e]`` is T of episode e + 1. The trailing runs of equal costs and of
    goal-reaching episodes stand for the last-2K-window test of Supervisor._converged: the last
    2K costs are all equal (all reached) exactly when the run is at least 2K long.
    """
    done_eps = n - 1
    window = 2 * k
    if not asks_tests:
        return MODE_AUTONOMOUS, converged_at
    if rejected_at != 0:
        return MODE_REJECTED, converged_at
    if converged_at != 0 and sticky:
        return MODE_CONVERGED, converged_at
    if (conv_rule != C_OFF and done_eps >= window and run_equal >= window
            and (conv_rule == C_LITERAL or run_reached >= window)):
        # decide() records the first detection, sticky or not.
        return MODE_CONVERGED, converged_at if converged_at != 0 else n
    if done_eps < window:
        return (MODE_GUIDED if warmup_guided else MODE_WARMUP), converged_at
    # improvement_rate: both sums in episode order, then divided by K (eq. 1).
    t_c = 0.0
    for e in range(done_eps - k, done_eps):
        t_c += costs[co + e]
    t_c = t_c / k
    t_p = 0.0
    for e in range(done_eps - window, done_eps - k):
        t_p += costs[co + e]
    t_p = t_p / k
    ir = (t_p - t_c) / t_p
    return (MODE_GUIDED if ir < lam else MODE_AUTONOMOUS), converged_at


@njit(inline='never')
def _baseline_advice(kind: int, lane: int, li: np.ndarray, lf: np.ndarray, q: np.ndarray,
                     b: int, s: int, n: int, t: int, importance: np.ndarray,
                     in_view: np.ndarray, adv_cum: np.ndarray, adv_last: np.ndarray,
                     q_star: np.ndarray, lkeys: np.ndarray, xs: np.ndarray, w: np.ndarray,
                     idx: np.ndarray, tried: np.ndarray, ti: int) -> int:
    """Learner.wants_advice and act for the budgeted baselines: the executed move, or -1 for
    "the learner's own softmax choice" (computed by the caller, with the same draw)."""
    if li[lane, L_BUDGET] <= 0:
        return -1
    if kind == ASK_EARLY:
        ask = True
    elif kind == ASK_UNCERTAIN:
        ask = _width(q, b, li[lane, L_TRIEDW] != 0, tried, ti) < lf[lane, L_PSI]
    elif kind == ASK_STUDENT:
        ask = _width(q, b, li[lane, L_TRIEDW] != 0, tried, ti) > lf[lane, L_SIMP]
    else:
        ask = importance[s] > lf[lane, L_IMP]
    if not ask:
        return -1
    li[lane, L_REQ] += 1
    if li[lane, L_LIM] != 0 and not in_view[s]:
        li[lane, L_UNAV] += 1
        return -1
    u_adv = _uniform(lkeys[lane, K_ADVISOR], n, t)
    model = li[lane, L_MODEL]
    if model == MODEL_SOFTMAX:
        a = _advise(adv_cum, adv_last, li[lane, L_TI], s, u_adv)
    else:
        a = _advise_model(model, adv_cum, adv_last, li[lane, L_TI], s, u_adv, q_star,
                          lf[lane, L_AINV], lf[lane, L_RHO], lkeys[lane, K_AUX], n, t, xs, w, idx,
                          lane * SCRATCH)
    if kind == ASK_MISTAKE:
        own = _softmax(q, b, lf[lane, L_INV], _uniform(lkeys[lane, K_LEARNER], n, t), xs, w, idx,
                       lane * SCRATCH)
        if own == a:
            return own
    li[lane, L_HELP] += 1
    li[lane, L_BUDGET] -= 1
    return a


# Columns of a lane's integer state (li) and float state (lf); its keys are lkeys (K_*).
L_J, L_S, L_T, L_N, L_ASK, L_HELP, L_REQ, L_UNAV, L_LIM, L_TI, L_MODE, L_ML, L_REJ, L_CONV, \
    L_RUN_EQ, L_RUN_RE, L_MODEL, L_DI, L_BUDGET, L_LASTG, L_NADV, L_GEN, L_RULE, L_ARULE, \
    L_PEND, L_PS, L_PA, L_TRIEDW, L_RUNST, N_LI = range(30)
L_INV, L_ALPHA, L_GAMMA, L_PSI, L_RHO, L_AINV, L_TA, L_TB, L_IMP, L_SIMP, L_PR, N_LF = range(12)
# L_GEN: the session uses a learning rule other than Q-learning for every move over all six
# actions (LearnerConfig.update / advised_update, MethodConfig.ia_width), so its backups take
# _general_move's path; L_PEND, L_PS, L_PA, L_PR: a SARSA backup waiting for the next move;
# L_RUNST: the first episode of the current run of guided episodes (mislead_reference).


@njit(inline='never')
def _general_move(lane: int, li: np.ndarray, lf: np.ndarray, q: np.ndarray, qo: int, b: int,
                  s: int, a: int, s2: int, f: int, rew_event: np.ndarray, at_limit: bool,
                  advised: bool, tried: np.ndarray, to: int) -> None:
    """The backups of a move under the rules beyond Q-learning: first a pending SARSA backup
    of the previous move (now that a, the move taken in its s', is known), then Learner.learn
    for this move: its rule (its own, or the advised one), a SARSA backup kept pending unless
    the move ends the episode or does not bootstrap, and the tried-action bits."""
    if li[lane, L_PEND] != 0:
        _flush_pending(lane, li, lf, q, qo, s, a, tried, to)
    r = rew_event[f >> FLAG_EVENT_SHIFT]
    no_bootstrap = (f & FLAG_NO_BOOTSTRAP) != 0
    ends = (f & FLAG_TERMINAL) != 0 or at_limit
    rule = li[lane, L_ARULE] if advised else li[lane, L_RULE]
    if rule == RULE_NONE:
        return
    if rule == RULE_SARSA and not no_bootstrap and not ends:
        li[lane, L_PEND] = 1
        li[lane, L_PS] = s
        li[lane, L_PA] = a
        lf[lane, L_PR] = r
        return
    if no_bootstrap:
        target = r
    else:
        target = r + lf[lane, L_GAMMA] * _row_max(q, qo + s2 * N_ACTIONS)
    qa = b + a
    q[qa] = q[qa] + lf[lane, L_ALPHA] * (target - q[qa])
    if li[lane, L_TRIEDW] != 0:
        tried[to + s] = tried[to + s] | (1 << a)


@njit(inline='always')
def _flush_pending(lane: int, li: np.ndarray, lf: np.ndarray, q: np.ndarray, qo: int, s: int,
                   a: int, tried: np.ndarray, to: int) -> None:
    """The pending SARSA backup, now that the move a taken in s (its s') is known
    (learner.sarsa_update)."""
    ps = li[lane, L_PS]
    pa = li[lane, L_PA]
    target = lf[lane, L_PR] + lf[lane, L_GAMMA] * q[qo + s * N_ACTIONS + a]
    qa = qo + ps * N_ACTIONS + pa
    q[qa] = q[qa] + lf[lane, L_ALPHA] * (target - q[qa])
    if li[lane, L_TRIEDW] != 0:
        tried[to + ps] = tried[to + ps] | (1 << pa)
    li[lane, L_PEND] = 0


@njit(inline='always')
def _refused(lane: int, i: int, trusting: bool, ls: np.ndarray, lt: np.ndarray, omega: float,
             threshold: float) -> bool:
    """Supervisor.refused(i): distrusted (trust) or ML_i > Omega (count)."""
    if trusting:
        return lt[lane, T_A + i] / (lt[lane, T_A + i] + lt[lane, T_B + i]) < threshold
    return ls[lane, S_ML + i] > omega


@njit(inline='never')
def _rank_advisors(lane: int, nadv: int, asks: bool, guided: bool, trusting: bool,
                   ls: np.ndarray, lt: np.ndarray, omega: float, threshold: float) -> None:
    """Supervisor.ranking: the episode's advisors, most trusted first, into ls[lane, S_ORD..]
    (a stable insertion sort, so ties go to the lower index)."""
    if not asks:
        for i in range(nadv):
            ls[lane, S_ORD + i] = i
        ls[lane, S_NORD] = nadv
        return
    if not guided:
        ls[lane, S_NORD] = 0
        return
    any_ok = False
    for i in range(nadv):
        if not _refused(lane, i, trusting, ls, lt, omega, threshold):
            any_ok = True
    m = 0
    for i in range(nadv):
        if any_ok and _refused(lane, i, trusting, ls, lt, omega, threshold):
            continue
        p = m
        while p > 0:
            o = ls[lane, S_ORD + p - 1]
            if trusting:
                before = (lt[lane, T_A + i] / (lt[lane, T_A + i] + lt[lane, T_B + i])
                          > lt[lane, T_A + o] / (lt[lane, T_A + o] + lt[lane, T_B + o]))
            else:
                before = ls[lane, S_ML + i] < ls[lane, S_ML + o]
            if not before:
                break
            ls[lane, S_ORD + p] = o
            p -= 1
        ls[lane, S_ORD + p] = i
        m += 1
    ls[lane, S_NORD] = m


@njit(inline='never')
def _multi_advise(lane: int, j: int, li: np.ndarray, ls: np.ndarray, s: int, n: int, t: int,
                  in_view: np.ndarray, apar: np.ndarray, arho: np.ndarray, akeys: np.ndarray,
                  adv_cum: np.ndarray, adv_last: np.ndarray, q_star: np.ndarray,
                  dinv: np.ndarray, xs: np.ndarray, w: np.ndarray, idx: np.ndarray) -> int:
    """A request with several advisors (pick_advisor, then that advisor's advise): the first
    advisor of the ranking that sees the robot answers; -1 if none can (unavailable)."""
    li[lane, L_REQ] += 1
    for r in range(ls[lane, S_NORD]):
        i = ls[lane, S_ORD + r]
        if apar[j, i, A_LIM] != 0 and not in_view[s]:
            continue
        u_adv = _uniform(akeys[j, i, AK_MAIN], n, t)
        model = apar[j, i, A_MODEL]
        if model == MODEL_SOFTMAX:
            a = _advise(adv_cum, adv_last, apar[j, i, A_TI], s, u_adv)
        else:
            a = _advise_model(model, adv_cum, adv_last, apar[j, i, A_TI], s, u_adv, q_star,
                              dinv[apar[j, i, A_DI], n], arho[j, i], akeys[j, i, AK_AUX], n, t,
                              xs, w, idx, lane * SCRATCH)
        li[lane, L_HELP] += 1
        ls[lane, S_HELP + i] += 1
        return a
    li[lane, L_UNAV] += 1
    return -1


@njit(inline='never')
def _multi_record(lane: int, nadv: int, misled: bool, trusting: bool, omega: float,
                  lam_t: float, n: int, li: np.ndarray, ls: np.ndarray, lt: np.ndarray) -> None:
    """Supervisor.record's judgement with several advisors: charged to the main advisor."""
    i = ls[lane, S_ORD]
    for r in range(ls[lane, S_NORD]):
        o = ls[lane, S_ORD + r]
        if ls[lane, S_HELP + o] > ls[lane, S_HELP + i]:
            i = o
    if misled:
        li[lane, L_ML] += 1
        ls[lane, S_ML + i] += 1
    if trusting:
        lt[lane, T_A + i] = lam_t * lt[lane, T_A + i] + (0.0 if misled else 1.0)
        lt[lane, T_B + i] = lam_t * lt[lane, T_B + i] + (1.0 if misled else 0.0)
    if misled and li[lane, L_REJ] == 0 and not trusting:
        for i in range(nadv):
            if not ls[lane, S_ML + i] > omega:
                return
        li[lane, L_REJ] = n + 1


@njit(inline='always')
def _single_record(lane: int, misled: bool, trusting: bool, omega: float, lam_t: float, n: int,
                   li: np.ndarray, lf: np.ndarray) -> None:
    """Supervisor.record's judgement with one advisor: ML (and the rejection from the next
    episode once ML > Omega), or the trust counts (the lane's T_A, T_B)."""
    if misled:
        li[lane, L_ML] += 1
        if li[lane, L_ML] > omega and li[lane, L_REJ] == 0 and not trusting:
            li[lane, L_REJ] = n + 1
    if trusting:
        lf[lane, L_TA] = lam_t * lf[lane, L_TA] + (0.0 if misled else 1.0)
        lf[lane, L_TB] = lam_t * lf[lane, L_TB] + (1.0 if misled else 0.0)


@njit(inline='always')
def _record_episode(lane: int, j: int, n: int, steps: int, reached: bool, max_steps: int,
                    co: int, ipar: np.ndarray, fpar: np.ndarray, li: np.ndarray,
                    lf: np.ndarray, costs: np.ndarray, ls: np.ndarray, lt: np.ndarray) -> None:
    """Supervisor.record() for episode n: its cost T_n into costs[co + n - 1], the mislead
    judgement of a guided episode (eq. 3) with its effect on ML, trust and rejection, and the
    runs of equal costs and of reached goals that _decide reads."""
    e = n - 1
    if reached or ipar[j, I_FAILED_STEPS] != 0:
        cost = float(steps)
    else:
        cost = float(max_steps)
    k = ipar[j, I_K]
    # Eq. 3's reference ends before this episode, or before its run of guided ones.
    r_end = e if ipar[j, I_MISLEAD_RUN] == 0 else li[lane, L_RUNST] - 1
    if (li[lane, L_MODE] == MODE_GUIDED and r_end >= k
            and (li[lane, L_HELP] > 0 or ipar[j, I_MISLEAD_NEEDS_HELP] == 0)):
        # recent_mean: the mean of the K costs before r_end, summed in order (eq. 3).
        ref = 0.0
        for p in range(r_end - k, r_end):
            ref += costs[co + p]
        ref = ref / k
        misled = cost > ref if ipar[j, I_MISLEAD_GE] == 0 else cost >= ref
        trusting = ipar[j, I_TRUST] != 0
        if li[lane, L_NADV] > 1:
            _multi_record(lane, li[lane, L_NADV], misled, trusting, fpar[j, F_OMEGA],
                          fpar[j, F_FORGET], n, li, ls, lt)
        else:
            _single_record(lane, misled, trusting, fpar[j, F_OMEGA], fpar[j, F_FORGET], n, li,
                           lf)
    if e > 0 and cost == costs[co + e - 1]:
        li[lane, L_RUN_EQ] += 1
    else:
        li[lane, L_RUN_EQ] = 1
    li[lane, L_RUN_RE] = li[lane, L_RUN_RE] + 1 if reached else 0
    costs[co + e] = cost


@njit(inline='always')
def _write_episode(i: int, e: int, lane: int, steps: int, reached: bool, li: np.ndarray,
                   ls: np.ndarray, out_steps: np.ndarray, out_reached: np.ndarray,
                   out_mode: np.ndarray, out_helped: np.ndarray, out_requests: np.ndarray,
                   out_unavailable: np.ndarray, out_ml: np.ndarray,
                   out_helped_by: np.ndarray) -> None:
    """Episode e's record (EpisodeRecord) into row i of the out arrays."""
    helped = li[lane, L_HELP]
    out_steps[i, e] = steps
    out_reached[i, e] = reached
    out_mode[i, e] = li[lane, L_MODE]
    out_helped[i, e] = helped
    out_requests[i, e] = li[lane, L_REQ]
    out_unavailable[i, e] = li[lane, L_UNAV]
    out_ml[i, e] = li[lane, L_ML]
    if li[lane, L_NADV] == 1:
        out_helped_by[i, e, 0] = helped
    else:
        for ai in range(li[lane, L_NADV]):
            out_helped_by[i, e, ai] = ls[lane, S_HELP + ai]


@njit(inline='never')
def _write_session(i: int, lane: int, qo: int, keep_q: bool, li: np.ndarray, ls: np.ndarray,
                   q: np.ndarray, nxt: np.ndarray, flags: np.ndarray, start: int,
                   max_steps: int, out_rejected: np.ndarray, out_advisor_ml: np.ndarray,
                   out_converged: np.ndarray, out_greedy: np.ndarray,
                   out_q: np.ndarray) -> None:
    """The session's results (SessionResult) into row i of the out arrays: the rejection and
    convergence episodes, ML per advisor, the greedy path and, if kept, the Q table."""
    out_rejected[i] = li[lane, L_REJ]
    if li[lane, L_NADV] == 1:
        out_advisor_ml[i, 0] = li[lane, L_ML]
    else:
        for ai in range(li[lane, L_NADV]):
            out_advisor_ml[i, ai] = ls[lane, S_ML + ai]
    out_converged[i] = li[lane, L_CONV]
    out_greedy[i] = _greedy_length(q, qo, nxt, flags, start, max_steps)
    if keep_q:
        qi = out_q[i]
        for st in range(nxt.shape[0] // N_ACTIONS):
            for act in range(N_ACTIONS):
                qi[st, act] = q[qo + st * N_ACTIONS + act]


@njit(inline='always')
def _initial_q(q: np.ndarray, qo: int, n_cells: int, qinit: int, scale: float,
               key: np.uint64) -> None:
    """The initial Q table (learner.initial_q) into q[qo:qo + n_cells]."""
    if qinit == QI_ZERO:
        q[qo:qo + n_cells] = 0.0
    elif qinit == QI_OPTIMISTIC:
        q[qo:qo + n_cells] = scale
    elif qinit == QI_PESSIMISTIC:
        q[qo:qo + n_cells] = -scale
    else:  # learner.initial_q's noise, the same expression
        for st in range(n_cells // N_ACTIONS):
            for act in range(N_ACTIONS):
                q[qo + st * N_ACTIONS + act] = scale * (2.0 * _uniform(key, st, act) - 1.0)


@njit(inline='never')
def _new_session(lane: int, j: int, li: np.ndarray, lf: np.ndarray, lkeys: np.ndarray,
                 q: np.ndarray, n_cells: int, ipar: np.ndarray, fpar: np.ndarray,
                 lkey: np.ndarray, akey: np.ndarray, xkey: np.ndarray, ls: np.ndarray,
                 lt: np.ndarray, qkey: np.ndarray, tried: np.ndarray) -> None:
    """A lane's fresh state for session j: the initial Q table and tried bits, the session's
    parameters and keys in the lane's columns, the supervisor's counts at 0."""
    _initial_q(q, lane * n_cells, n_cells, ipar[j, I_QINIT], fpar[j, F_QSCALE], qkey[j])
    n_st = n_cells // N_ACTIONS
    tried[lane * n_st:(lane + 1) * n_st] = 0
    li[lane, L_RULE] = ipar[j, I_RULE]
    li[lane, L_ARULE] = ipar[j, I_ARULE]
    li[lane, L_TRIEDW] = ipar[j, I_TRIED]
    li[lane, L_GEN] = (ipar[j, I_RULE] != RULE_Q or ipar[j, I_ARULE] != RULE_Q
                       or ipar[j, I_TRIED] != 0)
    li[lane, L_PEND] = 0
    li[lane, L_RUNST] = 0
    lf[lane, L_ALPHA] = fpar[j, F_ALPHA]
    lf[lane, L_GAMMA] = fpar[j, F_GAMMA]
    lf[lane, L_PSI] = fpar[j, F_PSI]
    li[lane, L_LIM] = ipar[j, I_LIMITED]
    li[lane, L_TI] = ipar[j, I_TAU]
    lkeys[lane, K_LEARNER] = lkey[j]
    lkeys[lane, K_ADVISOR] = akey[j]
    lkeys[lane, K_AUX] = xkey[j]
    li[lane, L_MODEL] = ipar[j, I_MODEL]
    li[lane, L_DI] = ipar[j, I_DEGRADE]
    lf[lane, L_RHO] = fpar[j, F_RHO]
    lf[lane, L_TA] = fpar[j, F_TRUST_A]
    lf[lane, L_TB] = fpar[j, F_TRUST_B]
    lf[lane, L_IMP] = fpar[j, F_IMPORTANCE]
    lf[lane, L_SIMP] = fpar[j, F_STUDENT_IMP]
    li[lane, L_BUDGET] = ipar[j, I_BUDGET]
    li[lane, L_LASTG] = 0
    li[lane, L_NADV] = ipar[j, I_NADV]
    if ipar[j, I_NADV] > 1:
        for i in range(MAX_ADVISORS):
            ls[lane, S_ML + i] = 0
            lt[lane, T_A + i] = fpar[j, F_TRUST_A]
            lt[lane, T_B + i] = fpar[j, F_TRUST_B]
    li[lane, L_ML] = 0
    li[lane, L_REJ] = 0
    li[lane, L_CONV] = 0
    li[lane, L_RUN_EQ] = 0
    li[lane, L_RUN_RE] = 0
    li[lane, L_N] = 1


@njit(inline='never')
def _begin_episode(lane: int, new_session: bool, li: np.ndarray, lf: np.ndarray,
                   lkeys: np.ndarray, q: np.ndarray, costs: np.ndarray, n_cells: int,
                   n_episodes: int, start: int, inv_temps: np.ndarray, ipar: np.ndarray,
                   fpar: np.ndarray, lkey: np.ndarray, akey: np.ndarray, xkey: np.ndarray,
                   dinv: np.ndarray, ls: np.ndarray, lt: np.ndarray, qkey: np.ndarray,
                   tried: np.ndarray) -> None:
    """Set a lane up for its next episode: Supervisor.decide() and the episode's advice rule;
    first, for a new session (li[lane, L_J] already set), the initial Q table and fresh
    state."""
    j = li[lane, L_J]
    if new_session:
        _new_session(lane, j, li, lf, lkeys, q, n_cells, ipar, fpar, lkey, akey, xkey, ls, lt,
                     qkey, tried)
    n = li[lane, L_N]
    tests = ipar[j, I_TESTS] != 0
    trusting = ipar[j, I_TRUST] != 0
    mode, conv = _decide(
        n, tests, 0 if trusting else li[lane, L_REJ],
        li[lane, L_CONV],
        ipar[j, I_STICKY] != 0, ipar[j, I_CONVERGENCE], li[lane, L_RUN_EQ],
        li[lane, L_RUN_RE], ipar[j, I_K], ipar[j, I_WARMUP_GUIDED] != 0, fpar[j, F_LAM],
        costs, lane * n_episodes)
    # The trust assessment (Supervisor.decide): distrust turns a guided episode into one
    # without advice, unless it is a probe.
    nadv = li[lane, L_NADV]
    if mode == MODE_GUIDED and trusting:
        if nadv == 1:
            distrusted = (lf[lane, L_TA] / (lf[lane, L_TA] + lf[lane, L_TB])
                          < fpar[j, F_TRUST_THR])
        else:
            distrusted = True
            for i in range(nadv):
                if not _refused(lane, i, True, ls, lt, fpar[j, F_OMEGA], fpar[j, F_TRUST_THR]):
                    distrusted = False
    else:
        distrusted = False
    if distrusted:
        probe = ipar[j, I_PROBE]
        if not (probe > 0 and n - li[lane, L_LASTG] >= probe):
            mode = MODE_REJECTED
            if li[lane, L_REJ] == 0:
                li[lane, L_REJ] = n
    if mode == MODE_GUIDED:
        if n == 1 or li[lane, L_LASTG] != n - 1:
            li[lane, L_RUNST] = n
        li[lane, L_LASTG] = n
    li[lane, L_MODE] = mode
    li[lane, L_CONV] = conv
    guided = mode == MODE_GUIDED
    if nadv > 1:
        _rank_advisors(lane, nadv, tests, guided, trusting,
                       ls, lt, fpar[j, F_OMEGA], fpar[j, F_TRUST_THR])
        for i in range(nadv):
            ls[lane, S_HELP + i] = 0
    # A method with the episode tests asks only in a guided episode (ccrl, combined).
    li[lane, L_ASK] = ipar[j, I_ASK] if guided or not tests else ASK_NEVER
    lf[lane, L_INV] = inv_temps[ipar[j, I_BETA], n]
    lf[lane, L_AINV] = dinv[li[lane, L_DI], n]
    li[lane, L_S] = start
    li[lane, L_T] = 0
    li[lane, L_HELP] = 0
    li[lane, L_REQ] = 0
    li[lane, L_UNAV] = 0


@njit(inline='always')
def _lane_arrays(lanes: int, n_cells: int, n_episodes: int) -> tuple:
    """A chunk's working state, zeroed, a row or a slice per lane: the Q tables, the episode
    costs, the softmax's scratch (xs, w, idx), the integer and float state li, lf (L_*), the
    stream keys lkeys (K_*), the state of several advisors ls, lt (S_*, T_*) and the
    tried-action bit masks."""
    return (np.zeros(lanes * n_cells, dtype=np.float64),
            np.zeros(lanes * n_episodes, dtype=np.float64),
            np.zeros(lanes * SCRATCH, dtype=np.float64),
            np.zeros(lanes * SCRATCH, dtype=np.float64),
            np.zeros(lanes * SCRATCH, dtype=np.int64),
            np.zeros((lanes, N_LI), dtype=np.int64),
            np.zeros((lanes, N_LF), dtype=np.float64),
            np.zeros((lanes, N_LK), dtype=np.uint64),
            np.zeros((lanes, N_LS), dtype=np.int64),
            np.zeros((lanes, N_LT), dtype=np.float64),
            np.zeros(lanes * (n_cells // N_ACTIONS), dtype=np.int64))


@njit(cache=True, error_model='numpy')
def _run_chunk(c: int, n_chunks: int, lanes: int, n_episodes: int, keep_q: bool,
               world: WorldArrays, adv: AdvisorArrays, sess: SessionArrays,
               out: OutArrays) -> None:
    """Run the sessions at positions c, c + n_chunks, ... of the group on one thread.

    The per-step work of one session is a chain of dependent latencies (Q row, max, exp,
    running sums, next state, next Q row), so one session alone leaves the core mostly idle.
    ``lanes`` sessions are therefore advanced in turn, one step each, and the core overlaps
    their chains; a lane whose session ends takes the chunk's next session. Sessions never
    interact, so the interleaving changes no result. A lane's state lives in a row of ``li``
    (integers) and ``lf`` (floats), so the hot loop keeps few base pointers.
    """
    nxt, flags, rew_event, in_view, start, max_steps = world
    adv_cum, adv_last, dinv, q_star, importance, apar, arho, akeys = adv
    rows, inv_temps, ipar, fpar, lkey, akey, xkey, qkey = sess
    out_steps, out_reached, out_mode, out_helped, out_requests, out_unavailable, out_ml, \
        out_rejected, out_converged, out_greedy, out_q, out_helped_by, out_advisor_ml = out
    n_groups = rows.shape[0]
    n_cells = nxt.shape[0]
    lanes = max(1, lanes)
    q, costs, xs, w, idx, li, lf, lkeys, ls, lt, tried = _lane_arrays(lanes, n_cells, n_episodes)
    n_st = n_cells // N_ACTIONS
    next_pos = c
    active = 0
    for lane in range(lanes):
        li[lane, L_J] = -1
        if next_pos < n_groups:
            li[lane, L_J] = next_pos
            next_pos += n_chunks
            active += 1
            _begin_episode(lane, True, li, lf, lkeys, q, costs, n_cells, n_episodes, start,
                           inv_temps, ipar, fpar, lkey, akey, xkey, dinv, ls, lt, qkey, tried)
    while active > 0:
        for lane in range(lanes):
            j = li[lane, L_J]
            if j < 0:
                continue
            # --- one step of the episode (the hot path). It stays written out here: an inlined
            # helper that takes arrays and branches keeps an NRT incref/decref per array in the
            # loop (numba prunes them only in straight-line helpers such as _softmax), and one
            # that takes the named tuples pays one per member (measured 0.2-0.7 of this speed).
            # One advisor keeps its own inline path: sending it through _multi_advise measured
            # 0.80 (benchmarks/engine_ab.py, 2026-12-18).
            qo = lane * n_cells
            s = li[lane, L_S]
            t = li[lane, L_T]
            n = li[lane, L_N]
            b = qo + s * N_ACTIONS
            ask_kind = li[lane, L_ASK]
            ask = ask_kind == ASK_ALWAYS
            if ask_kind == ASK_UNSURE:
                if li[lane, L_TRIEDW] == 0:
                    ask = _row_width(q, b) < lf[lane, L_PSI]
                else:
                    ask = _tried_width(q, b, tried[lane * n_st + s]) < lf[lane, L_PSI]
            a = -1
            advised = False
            if ask_kind > ASK_UNSURE:
                helped_before = li[lane, L_HELP]
                a = _baseline_advice(ask_kind, lane, li, lf, q, b, s, n, t, importance,
                                     in_view, adv_cum, adv_last, q_star, lkeys, xs, w, idx,
                                     tried, lane * n_st + s)
                advised = li[lane, L_HELP] != helped_before
            elif ask and li[lane, L_NADV] > 1:
                a = _multi_advise(lane, j, li, ls, s, n, t, in_view, apar, arho, akeys,
                                  adv_cum, adv_last, q_star, dinv, xs, w, idx)
                advised = a >= 0
            elif ask:
                li[lane, L_REQ] += 1
                if li[lane, L_LIM] != 0 and not in_view[s]:
                    li[lane, L_UNAV] += 1
                else:
                    u_adv = _uniform(lkeys[lane, K_ADVISOR], n, t)
                    model = li[lane, L_MODEL]
                    if model == MODEL_SOFTMAX:
                        a = _advise(adv_cum, adv_last, li[lane, L_TI], s, u_adv)
                    else:
                        a = _advise_model(model, adv_cum, adv_last, li[lane, L_TI], s, u_adv,
                                          q_star, lf[lane, L_AINV], lf[lane, L_RHO],
                                          lkeys[lane, K_AUX], n, t, xs, w, idx, lane * SCRATCH)
                    li[lane, L_HELP] += 1
                    advised = True
            if a < 0:
                a = _softmax(q, b, lf[lane, L_INV], _uniform(lkeys[lane, K_LEARNER], n, t), xs,
                             w, idx, lane * SCRATCH)
            m = s * N_ACTIONS + a
            s2 = nxt[_ix(m)]
            f = flags[_ix(m)]
            if li[lane, L_GEN] == 0:
                r = rew_event[f >> FLAG_EVENT_SHIFT]
                if (f & FLAG_NO_BOOTSTRAP) != 0:
                    target = r
                else:
                    target = r + lf[lane, L_GAMMA] * _row_max(q, qo + s2 * N_ACTIONS)
                qa = _ix(b + a)
                q[qa] = q[qa] + lf[lane, L_ALPHA] * (target - q[qa])
            else:
                _general_move(lane, li, lf, q, qo, b, s, a, s2, f, rew_event,
                              t + 1 >= max_steps, advised, tried, lane * n_st)
            done = (f & FLAG_TERMINAL) != 0
            if not done and t + 1 < max_steps:
                li[lane, L_S] = s2
                li[lane, L_T] = t + 1
                continue
            # --- the episode is over: Supervisor.record() and the episode's record
            reached = (f >> FLAG_EVENT_SHIFT) == EVENT_GOAL
            _record_episode(lane, j, n, t + 1, reached, max_steps, lane * n_episodes, ipar,
                            fpar, li, lf, costs, ls, lt)
            i = rows[j]
            _write_episode(i, n - 1, lane, t + 1, reached, li, ls, out_steps, out_reached,
                           out_mode, out_helped, out_requests, out_unavailable, out_ml,
                           out_helped_by)
            if n < n_episodes:
                li[lane, L_N] = n + 1
                _begin_episode(lane, False, li, lf, lkeys, q, costs, n_cells, n_episodes,
                               start, inv_temps, ipar, fpar, lkey, akey, xkey, dinv, ls, lt,
                               qkey, tried)
                continue
            # --- the session is over: its results, then the chunk's next session
            _write_session(i, lane, qo, keep_q, li, ls, q, nxt, flags, start, max_steps,
                           out_rejected, out_advisor_ml, out_converged, out_greedy, out_q)
            if next_pos < n_groups:
                li[lane, L_J] = next_pos
                next_pos += n_chunks
                _begin_episode(lane, True, li, lf, lkeys, q, costs, n_cells, n_episodes,
                               start, inv_temps, ipar, fpar, lkey, akey, xkey, dinv, ls, lt,
                               qkey, tried)
            else:
                li[lane, L_J] = -1
                active -= 1


@njit(inline='always')
def _greedy_length(q: np.ndarray, qo: int, nxt: np.ndarray, flags: np.ndarray, start: int,
                   max_steps: int) -> int:
    """session.greedy_path_length: argmax (ties to the lowest action) from the start."""
    s = start
    for t in range(max_steps):
        b = qo + s * N_ACTIONS
        best = 0
        for a in range(1, N_ACTIONS):
            if q[b + a] > q[b + best]:
                best = a
        f = flags[s * N_ACTIONS + best]
        if (f >> FLAG_EVENT_SHIFT) == EVENT_GOAL:
            return t + 1
        if (f & FLAG_TERMINAL) != 0:
            return -1
        s = nxt[s * N_ACTIONS + best]
    return -1


@njit(parallel=True, cache=True, error_model='numpy')
def run_group(n_chunks: int, lanes: int, n_episodes: int, keep_q: bool, world: WorldArrays,
              adv: AdvisorArrays, sess: SessionArrays, out: OutArrays) -> None:
    """Run the sessions of one compiled world: ``n_chunks`` chunks in parallel (``prange``).

    Chunk c takes the sessions at positions c, c + n_chunks, ..., so a batch ordered by method
    or parameter still gives every thread a similar mix of long and short sessions. Session
    position j writes row ``sess.rows[j]`` of the ``out`` arrays (the BatchResult's). The
    argument groups (numba takes named tuples): :class:`WorldArrays`, :class:`AdvisorArrays`,
    :class:`SessionArrays`, :class:`OutArrays`.
    """
    for c in prange(n_chunks):
        _run_chunk(c, n_chunks, lanes, n_episodes, keep_q, world, adv, sess, out)


__all__ = ['run_group', 'advisor_tables', 'METHOD_CODES', 'CONVERGENCE_CODES']
