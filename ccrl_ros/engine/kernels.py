"""Compiled numba kernels that run many learning sessions at once, exactly like the reference.

The kernels repeat :func:`ccrl_ros.core.session.run_session` operation for operation, so a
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
* the supervisor's decision logic mirrors :class:`ccrl_ros.core.selftests.Supervisor` branch for
  branch, including that ``decide()`` records ``converged_at`` on first detection and that a
  rejection takes effect from the episode after the guided one.

:func:`run_into` is the entry point of :func:`ccrl_ros.engine.batch.run_batch`: it groups the
batch's sessions by compiled world (world, env rules, advisor gamma), packs the per-session
parameters into arrays and makes one parallel kernel call per group (``prange`` over sessions).
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING, Sequence

import numpy as np
from numba import njit, prange

from ccrl_ros.config import SessionConfig
from ccrl_ros.core import rng
from ccrl_ros.core.learner import inverse_temperature
from ccrl_ros.core.selftests import (MODE_AUTONOMOUS, MODE_CONVERGED, MODE_GUIDED,
                                     MODE_REJECTED, MODE_WARMUP)
from ccrl_ros.core.world import EVENT_GOAL, Transitions

if TYPE_CHECKING:  # pragma: no cover - imported for annotations only (avoids an import cycle)
    from ccrl_ros.engine.batch import BatchResult, WorldCache

N_ACTIONS = 6

METHOD_CODES = {'autonomous': 0, 'ccrl': 1, 'ia': 2, 'combined': 3}
"""Method name -> kernel code."""
M_AUTONOMOUS, M_CCRL, M_IA, M_COMBINED = 0, 1, 2, 3
CONVERGENCE_CODES = {'goal': 0, 'literal': 1, 'off': 2}
"""Convergence rule name -> kernel code."""
C_GOAL, C_LITERAL, C_OFF = 0, 1, 2

# Columns of the per-session integer parameter array.
I_METHOD, I_K, I_WARMUP_GUIDED, I_CONVERGENCE, I_STICKY, I_MISLEAD_NEEDS_HELP, \
    I_FAILED_STEPS, I_LIMITED, I_TAU, I_BETA, N_IPAR = range(11)
# Columns of the per-session float parameter array.
F_LAM, F_OMEGA, F_PSI, F_ALPHA, F_GAMMA, N_FPAR = range(6)

# Bits of the packed per-move flags.
FLAG_TERMINAL = 1
FLAG_GOAL = 2

# exp(x) rounds to exactly 0.0 for x < ln(2**-1075) = -745.1332...; skipping the call there
# keeps the weights bit-identical and saves most exp calls once the temperature is low.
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
def _weight(d: float, inv_temp: float) -> float:
    """exp(d * inv_temp), the softmax weight, without calling exp where it is exactly 0 or 1."""
    x = d * inv_temp
    if x < EXP_UNDERFLOW:
        return 0.0
    if x == 0.0:
        return 1.0
    return math.exp(x)


@njit(inline='always')
def _softmax(q: np.ndarray, b: int, inv_temp: float, u: float) -> int:
    """learner.softmax_choice on the row q[b:b+6], unrolled (same operations, same order)."""
    q0 = q[b]
    q1 = q[b + 1]
    q2 = q[b + 2]
    q3 = q[b + 3]
    q4 = q[b + 4]
    q5 = q[b + 5]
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
    w0 = _weight(q0 - m, inv_temp)
    w1 = _weight(q1 - m, inv_temp)
    w2 = _weight(q2 - m, inv_temp)
    w3 = _weight(q3 - m, inv_temp)
    w4 = _weight(q4 - m, inv_temp)
    w5 = _weight(q5 - m, inv_temp)
    # The reference starts its sums from 0.0; 0.0 + w0 == w0 exactly for w0 >= 0.
    a1 = w0 + w1
    a2 = a1 + w2
    a3 = a2 + w3
    a4 = a3 + w4
    a5 = a4 + w5
    x = u * a5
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
    if x < a5:
        return 5
    # u * total rounded up to total: the reference returns the last action of nonzero weight.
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


@njit(inline='always')
def _row_width(q: np.ndarray, b: int) -> float:
    """learner.row_width on q[b:b+6]."""
    lo = q[b]
    hi = q[b]
    for a in range(1, N_ACTIONS):
        v = q[b + a]
        if v > hi:
            hi = v
        if v < lo:
            lo = v
    return hi - lo


@njit(inline='always')
def _row_max(q: np.ndarray, b: int) -> float:
    m = q[b]
    for a in range(1, N_ACTIONS):
        if q[b + a] > m:
            m = q[b + a]
    return m


@njit(parallel=True, cache=True, error_model='numpy')
def run_group(nxt: np.ndarray, rew: np.ndarray, flags: np.ndarray, in_view: np.ndarray,
              start: int, max_steps: int, n_episodes: int,
              adv_cum: np.ndarray, adv_last: np.ndarray, inv_temps: np.ndarray,
              ipar: np.ndarray, fpar: np.ndarray, lkey: np.ndarray, akey: np.ndarray,
              rows: np.ndarray,
              out_steps: np.ndarray, out_reached: np.ndarray, out_mode: np.ndarray,
              out_helped: np.ndarray, out_requests: np.ndarray, out_unavailable: np.ndarray,
              out_ml: np.ndarray, out_rejected: np.ndarray, out_converged: np.ndarray,
              out_greedy: np.ndarray, out_q: np.ndarray, keep_q: bool) -> None:
    """Run the sessions of one compiled world, one per ``prange`` iteration.

    Transitions are flat [S * 6] arrays: ``nxt`` (int32 next state), ``rew`` (float64) and
    ``flags`` (uint8, FLAG_TERMINAL | FLAG_GOAL). Session ``j`` writes row ``rows[j]`` of the
    ``out_*`` arrays (the BatchResult's). ``inv_temps[beta index, n] = float(n) ** beta``;
    ``adv_cum/adv_last[tau index]`` are the advisor's tables.
    """
    n_cells = nxt.shape[0]
    for j in prange(rows.shape[0]):
        i = rows[j]
        method = ipar[j, I_METHOD]
        k = ipar[j, I_K]
        warmup_guided = ipar[j, I_WARMUP_GUIDED] != 0
        conv_rule = ipar[j, I_CONVERGENCE]
        sticky = ipar[j, I_STICKY] != 0
        needs_help = ipar[j, I_MISLEAD_NEEDS_HELP] != 0
        failed_steps = ipar[j, I_FAILED_STEPS] != 0
        limited = ipar[j, I_LIMITED] != 0
        ti = ipar[j, I_TAU]
        bi = ipar[j, I_BETA]
        lam = fpar[j, F_LAM]
        omega = fpar[j, F_OMEGA]
        psi = fpar[j, F_PSI]
        alpha = fpar[j, F_ALPHA]
        gamma = fpar[j, F_GAMMA]
        lk = lkey[j]
        ak = akey[j]
        asks_tests = method == M_CCRL or method == M_COMBINED
        if keep_q:
            q = out_q[i].reshape(n_cells)
            q[:] = 0.0
        else:
            q = np.zeros(n_cells, dtype=np.float64)
        costs = np.empty(n_episodes, dtype=np.float64)
        ml = 0
        rejected_at = 0
        converged_at = 0
        # Lengths of the trailing runs of equal costs and of goal-reaching episodes: the last
        # 2K costs are all equal (all reached) exactly when the run is at least 2K long.
        run_equal = 0
        run_reached = 0
        window = 2 * k
        for n in range(1, n_episodes + 1):
            done_eps = n - 1
            # --- Supervisor.decide()
            if not asks_tests:
                mode = MODE_AUTONOMOUS
            elif rejected_at != 0:
                mode = MODE_REJECTED
            elif converged_at != 0 and sticky:
                mode = MODE_CONVERGED
            elif (conv_rule != C_OFF and done_eps >= window and run_equal >= window
                  and (conv_rule == C_LITERAL or run_reached >= window)):
                mode = MODE_CONVERGED
                if converged_at == 0:
                    converged_at = n
            elif done_eps < window:
                mode = MODE_GUIDED if warmup_guided else MODE_WARMUP
            else:
                t_c = 0.0
                for e in range(done_eps - k, done_eps):
                    t_c += costs[e]
                t_c = t_c / k
                t_p = 0.0
                for e in range(done_eps - window, done_eps - k):
                    t_p += costs[e]
                t_p = t_p / k
                ir = (t_p - t_c) / t_p
                mode = MODE_GUIDED if ir < lam else MODE_AUTONOMOUS
            guided = mode == MODE_GUIDED
            # --- the episode
            inv_temp = inv_temps[bi, n]
            s = start
            steps = 0
            helped = 0
            requests = 0
            unavailable = 0
            reached = False
            for t in range(max_steps):
                b = s * N_ACTIONS
                if method == M_AUTONOMOUS:
                    ask = False
                elif method == M_CCRL:
                    ask = guided
                elif method == M_IA:
                    ask = _row_width(q, b) < psi
                else:
                    ask = guided and _row_width(q, b) < psi
                a = -1
                if ask:
                    requests += 1
                    if limited and not in_view[s]:
                        unavailable += 1
                    else:
                        a = _advise(adv_cum, adv_last, ti, s, _uniform(ak, n, t))
                        helped += 1
                if a < 0:
                    a = _softmax(q, b, inv_temp, _uniform(lk, n, t))
                c = b + a
                s2 = nxt[c]
                f = flags[c]
                done = (f & FLAG_TERMINAL) != 0
                if done:
                    target = rew[c]
                else:
                    target = rew[c] + gamma * _row_max(q, s2 * N_ACTIONS)
                q[c] = q[c] + alpha * (target - q[c])
                steps = t + 1
                if (f & FLAG_GOAL) != 0:
                    reached = True
                if done:
                    break
                s = s2
            # --- Supervisor.record()
            if reached or failed_steps:
                cost = float(steps)
            else:
                cost = float(max_steps)
            if guided and (helped > 0 or not needs_help) and done_eps >= k:
                ref = 0.0
                for e in range(done_eps - k, done_eps):
                    ref += costs[e]
                ref = ref / k
                if cost > ref:
                    ml += 1
                    if ml > omega and rejected_at == 0:
                        rejected_at = n + 1
            if done_eps > 0 and cost == costs[done_eps - 1]:
                run_equal += 1
            else:
                run_equal = 1
            run_reached = run_reached + 1 if reached else 0
            costs[done_eps] = cost
            out_steps[i, done_eps] = steps
            out_reached[i, done_eps] = reached
            out_mode[i, done_eps] = mode
            out_helped[i, done_eps] = helped
            out_requests[i, done_eps] = requests
            out_unavailable[i, done_eps] = unavailable
            out_ml[i, done_eps] = ml
        out_rejected[i] = rejected_at
        out_converged[i] = converged_at
        # --- session.greedy_path_length
        g = -1
        s = start
        for t in range(max_steps):
            b = s * N_ACTIONS
            best = 0
            for a in range(1, N_ACTIONS):
                if q[b + a] > q[b + best]:
                    best = a
            f = flags[b + best]
            if (f & FLAG_GOAL) != 0:
                g = t + 1
                break
            if (f & FLAG_TERMINAL) != 0:
                break
            s = nxt[b + best]
        out_greedy[i] = g


def pack_transitions(trans: Transitions) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                  np.ndarray]:
    """Flat kernel arrays (next state, reward, flags, in view) of a compiled world."""
    nxt = np.ascontiguousarray(trans.next_state.reshape(-1), dtype=np.int32)
    rew = np.ascontiguousarray(trans.reward.reshape(-1), dtype=np.float64)
    flags = (trans.terminal.reshape(-1).astype(np.uint8) * FLAG_TERMINAL
             + (trans.event.reshape(-1) == EVENT_GOAL).astype(np.uint8) * FLAG_GOAL)
    in_view = np.ascontiguousarray(trans.in_view, dtype=np.bool_)
    return nxt, rew, flags.astype(np.uint8), in_view


def _index_of(values: list, value: object) -> int:
    """Position of ``value`` in ``values``, appending it first if new (a tiny interner)."""
    try:
        return values.index(value)
    except ValueError:
        values.append(value)
        return len(values) - 1


def session_params(configs: Sequence[SessionConfig], n_episodes: int
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                              list[float]]:
    """Per-session parameter arrays of one group: (ipar, fpar, learner keys, advisor keys,
    inverse temperatures [beta index, episode], the distinct advisor taus)."""
    g = len(configs)
    ipar = np.zeros((g, N_IPAR), dtype=np.int64)
    fpar = np.zeros((g, N_FPAR), dtype=np.float64)
    lkey = np.zeros(g, dtype=np.uint64)
    akey = np.zeros(g, dtype=np.uint64)
    taus: list[float] = []
    betas: list[float] = []
    for j, cfg in enumerate(configs):
        m = cfg.method
        ipar[j, I_METHOD] = METHOD_CODES[m.method]
        ipar[j, I_K] = m.k
        ipar[j, I_WARMUP_GUIDED] = m.warmup == 'guided'
        ipar[j, I_CONVERGENCE] = CONVERGENCE_CODES[m.convergence]
        ipar[j, I_STICKY] = m.convergence_sticky
        ipar[j, I_MISLEAD_NEEDS_HELP] = m.mislead_needs_help
        ipar[j, I_FAILED_STEPS] = m.failed_cost == 'steps'
        ipar[j, I_LIMITED] = cfg.advisor.view == 'limited'
        ipar[j, I_TAU] = _index_of(taus, cfg.advisor.tau)
        ipar[j, I_BETA] = _index_of(betas, cfg.learner.beta)
        fpar[j, F_LAM] = m.lam
        fpar[j, F_OMEGA] = m.omega
        fpar[j, F_PSI] = m.psi
        fpar[j, F_ALPHA] = cfg.learner.alpha
        fpar[j, F_GAMMA] = cfg.learner.gamma
        lkey[j] = rng.stream_key(cfg.seed, rng.STREAM_LEARNER)
        akey[j] = rng.stream_key(cfg.seed, rng.STREAM_ADVISOR)
    # 1/T by the reference's own expression, so the exponentiation cannot differ.
    inv_temps = np.zeros((len(betas), n_episodes + 1), dtype=np.float64)
    for bi, beta in enumerate(betas):
        for n in range(1, n_episodes + 1):
            inv_temps[bi, n] = inverse_temperature(n, beta)
    return ipar, fpar, lkey, akey, inv_temps, taus


def group_sessions(configs: Sequence[SessionConfig]) -> dict[tuple, list[int]]:
    """Session indices by compiled world: (world, env rules, advisor gamma)."""
    groups: dict[tuple, list[int]] = {}
    for i, cfg in enumerate(configs):
        groups.setdefault((cfg.world, cfg.env, cfg.advisor.gamma), []).append(i)
    return groups


def run_into(out: 'BatchResult', cache: 'WorldCache') -> None:
    """Run the batch ``out.configs`` with the kernels, filling every array of ``out``."""
    configs = out.configs
    n_episodes = out.steps.shape[1]
    keep_q = out.q is not None
    for indices in group_sessions(configs).values():
        first = configs[indices[0]]
        world = cache.world(first.world)
        trans = cache.transitions(first)
        q_star = np.ascontiguousarray(cache.q_star(first), dtype=np.float64)
        if keep_q and out.q.shape[1] != world.n_states:
            raise ValueError(f'run_batch: world {first.world!r} has {world.n_states} states '
                             f'but the Q array has {out.q.shape[1]}')
        group = [configs[i] for i in indices]
        ipar, fpar, lkey, akey, inv_temps, taus = session_params(group, n_episodes)
        n_states = q_star.shape[0]
        adv_cum = np.zeros((len(taus), n_states, N_ACTIONS), dtype=np.float64)
        adv_last = np.zeros((len(taus), n_states), dtype=np.int64)
        for ti, tau in enumerate(taus):
            # The reference's 1/tau (SimulatedAdvisor.build).
            adv_cum[ti], adv_last[ti] = advisor_tables(q_star, 1.0 / tau)
        nxt, rew, flags, in_view = pack_transitions(trans)
        rows = np.asarray(indices, dtype=np.int64)
        q_out = out.q if keep_q else np.zeros((1, 1, N_ACTIONS), dtype=np.float64)
        run_group(nxt, rew, flags, in_view, trans.start, trans.max_steps, n_episodes,
                  adv_cum, adv_last, inv_temps, ipar, fpar, lkey, akey, rows,
                  out.steps, out.reached, out.mode, out.helped, out.requests,
                  out.unavailable, out.ml, out.rejected_at, out.converged_at,
                  out.greedy_length, q_out, keep_q)
        out.optimal_length[rows] = world.optimal_length


__all__ = ['run_into', 'run_group', 'advisor_tables', 'pack_transitions', 'session_params',
           'group_sessions', 'METHOD_CODES', 'CONVERGENCE_CODES']
