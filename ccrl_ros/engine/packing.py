"""The kernels' plain-Python side: a batch of sessions packed into the compiled kernels' arrays.

:mod:`ccrl_ros.engine.kernels` holds the compiled code only; this module turns configs, worlds
and advisors into its argument groups (:func:`group_arrays`: the world's flat arrays, the
advisors' tables, the per-session parameter columns ``ipar``/``fpar`` and stream keys) and runs
them (:func:`run_into`, ``run_batch(engine='numba')``). The fast engine
(:mod:`ccrl_ros.engine.fast`) packs its batches with the same :func:`group_arrays`.
"""
from __future__ import annotations

from typing import Any, Iterator, Sequence

import numba
import numpy as np

from ccrl_ros.config import MAX_ADVISORS, SessionConfig
from ccrl_ros.core import rng
from ccrl_ros.records import advisor_models, methods
from ccrl_ros.core.advisor import MODEL_CODES, STREAM_ADVISOR_AUX
from ccrl_ros.core.learner import inverse_temperature, row_width
from ccrl_ros.core.world import EVENT_COLLISION, EVENT_GOAL, EVENT_STEP, Transitions
from ccrl_ros.engine.batch_data import BatchResult, WorldCache
from ccrl_ros.engine.kernels import (ADVISOR_MODEL_CODES, AK_AUX, AK_MAIN, ASK_ALWAYS, ASK_EARLY,
                                     ASK_MISTAKE, ASK_NEVER, ASK_STUDENT, ASK_TEACHER,
                                     ASK_UNCERTAIN, ASK_UNSURE, A_DI, A_LIM, A_MODEL, A_TI,
                                     CONVERGENCE_CODES, DEFAULT_LANES, FLAG_EVENT_SHIFT,
                                     FLAG_NO_BOOTSTRAP, FLAG_TERMINAL, F_ALPHA, F_FORGET, F_GAMMA,
                                     F_IMPORTANCE, F_LAM, F_OMEGA, F_PSI, F_QSCALE, F_RHO,
                                     F_STUDENT_IMP, F_TRUST_A, F_TRUST_B, F_TRUST_THR, I_ARULE,
                                     I_ASK, I_BETA, I_BUDGET, I_CONVERGENCE, I_DEGRADE,
                                     I_FAILED_STEPS, I_K, I_LIMITED, I_MISLEAD_GE,
                                     I_MISLEAD_NEEDS_HELP, I_MISLEAD_RUN, I_MODEL, I_NADV, I_PROBE,
                                     I_QINIT, I_RULE, I_STICKY, I_TAU, I_TESTS, I_TRIED, I_TRUST,
                                     I_WARMUP_GUIDED, N_ACTIONS, N_AK, N_APAR, N_FPAR, N_IPAR,
                                     Q_INIT_CODES, RULE_CODES, AdvisorArrays, OutArrays,
                                     SessionArrays, WorldArrays, advisor_tables, run_group)
from ccrl_ros.errors import ConfigError


def ask_kind(m: methods.Method) -> int:
    """The ASK_* kind of a method's request test (``Method.request``, ``budgeted``)."""
    if m.request == methods.WIDTH:
        return ASK_UNCERTAIN if m.budgeted else ASK_UNSURE
    if m.request == methods.GUIDED_WIDTH:
        return ASK_UNSURE
    if m.request == methods.TEACHER:
        return ASK_MISTAKE if m.corrects_mistakes else ASK_TEACHER
    return {methods.NEVER: ASK_NEVER, methods.GUIDED: ASK_ALWAYS, methods.ALWAYS: ASK_EARLY,
            methods.STUDENT: ASK_STUDENT}[m.request]


def pack_transitions(trans: Transitions) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                  np.ndarray]:
    """Flat kernel arrays of a compiled world: (next state, flags, reward by event, in view).

    The reward of a move depends only on its event (step, goal, collision), so the kernels
    look it up in a 3-entry table instead of an [S * 6] float array (less cache traffic).
    """
    nxt = np.ascontiguousarray(trans.next_state.reshape(-1), dtype=np.int32)
    event = trans.event.reshape(-1).astype(np.int64)
    reward = trans.reward.reshape(-1)
    n_events = max(EVENT_GOAL, EVENT_COLLISION, EVENT_STEP) + 1
    rew_event = np.zeros(n_events, dtype=np.float64)
    for code in range(n_events):
        values = np.unique(reward[event == code])
        if values.size > 1:
            raise ValueError(f'compiled world: event {code} has several rewards {values}; '
                             'the kernels assume one reward per event')
        if values.size:
            rew_event[code] = values[0]
    flags = (trans.terminal.reshape(-1).astype(np.int64) * FLAG_TERMINAL
             | trans.no_bootstrap.reshape(-1).astype(np.int64) * FLAG_NO_BOOTSTRAP
             | event << FLAG_EVENT_SHIFT).astype(np.uint8)
    in_view = np.ascontiguousarray(trans.in_view, dtype=np.bool_)
    return nxt, flags, rew_event, in_view


def _index_of(values: list, value: object) -> int:
    """Position of ``value`` in ``values``, appending it first if new (a tiny interner)."""
    try:
        return values.index(value)
    except ValueError:
        values.append(value)
        return len(values) - 1


def model_code(name: str) -> int:
    """The kernel code of the advisor model ``name``; a ConfigError for a model the compiled
    kernels have no branch for (``kernels.ADVISOR_MODEL_CODES``)."""
    code = MODEL_CODES[name]
    if code not in ADVISOR_MODEL_CODES:
        implemented = [m.name for m in advisor_models.ALL if m.code in ADVISOR_MODEL_CODES]
        raise ConfigError('advisor.model', f'got {name!r}: the compiled kernels answer only '
                          f'as {", ".join(implemented)} (engine reference runs every model)')
    return code


def advisor_params(configs: Sequence[SessionConfig], taus: list[float],
                   degrades: list[tuple[Any, int]]
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-advisor arrays of one group (apar, arho, akeys), interning taus and schedules (the
    (advisor, episodes) of a model with a per-episode 1/tau, ``AdvisorModel.schedule``)."""
    g = len(configs)
    width = max(len(cfg.advisor_list) for cfg in configs)
    if width > MAX_ADVISORS:  # SessionConfig refuses this already
        raise ValueError(f'advisors: got {width} advisors, allowed at most {MAX_ADVISORS}')
    apar = np.zeros((g, width, N_APAR), dtype=np.int64)
    arho = np.zeros((g, width), dtype=np.float64)
    akeys = np.zeros((g, width, N_AK), dtype=np.uint64)
    for j, cfg in enumerate(configs):
        if len(cfg.advisor_list) == 1:
            continue  # the lane's own copies of advisor 0 (session_params) are used
        for i, adv in enumerate(cfg.advisor_list):
            apar[j, i, A_LIM] = adv.view == 'limited'
            apar[j, i, A_TI] = _index_of(taus, adv.tau)
            apar[j, i, A_MODEL] = model_code(adv.model)
            model = advisor_models.model(adv.model)
            if model.schedule is not None:
                apar[j, i, A_DI] = _index_of(degrades, (adv, cfg.episodes))
            arho[j, i] = getattr(adv, model.kernel_number)
            akeys[j, i, AK_MAIN] = rng.stream_key(cfg.seed,
                                                  rng.advisor_stream(i, rng.STREAM_ADVISOR))
            akeys[j, i, AK_AUX] = rng.stream_key(cfg.seed,
                                                 rng.advisor_stream(i, STREAM_ADVISOR_AUX))
    return apar, arho, akeys


def session_params(configs: Sequence[SessionConfig], n_episodes: int
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                              list[float], np.ndarray, np.ndarray, tuple, np.ndarray]:
    """Per-session parameter arrays of one group: (ipar, fpar, learner keys, advisor keys,
    inverse temperatures [(beta, temperature_episode) index, episode], the distinct advisor
    taus, the advisors' second-number keys, the degrading advisors' 1/tau_n [degrade index,
    episode], the per-advisor arrays (apar, arho, akeys) of :func:`advisor_params`, and the
    Q-init keys)."""
    g = len(configs)
    ipar = np.zeros((g, N_IPAR), dtype=np.int64)
    fpar = np.zeros((g, N_FPAR), dtype=np.float64)
    lkey = np.zeros(g, dtype=np.uint64)
    akey = np.zeros(g, dtype=np.uint64)
    xkey = np.zeros(g, dtype=np.uint64)
    qkey = np.zeros(g, dtype=np.uint64)
    taus: list[float] = []
    degrades: list[tuple[Any, int]] = [(None, 1)]  # index 0: unused
    betas: list[tuple[float, int]] = []
    for j, cfg in enumerate(configs):
        m = cfg.method
        traits = methods.method(m.method)
        ipar[j, I_ASK] = ask_kind(traits)
        ipar[j, I_TESTS] = traits.episode_tests
        ipar[j, I_K] = m.k
        ipar[j, I_WARMUP_GUIDED] = m.warmup == 'guided'
        ipar[j, I_CONVERGENCE] = CONVERGENCE_CODES[m.convergence]
        ipar[j, I_STICKY] = m.convergence_sticky
        ipar[j, I_MISLEAD_NEEDS_HELP] = m.mislead_needs_help
        ipar[j, I_FAILED_STEPS] = m.failed_cost == 'steps'
        ipar[j, I_LIMITED] = cfg.advisor.view == 'limited'
        ipar[j, I_TAU] = _index_of(taus, cfg.advisor.tau)
        lc = cfg.learner
        offset = 1 if lc.temperature_episode == 'performed' else 0
        ipar[j, I_BETA] = _index_of(betas, (lc.beta, offset))
        ipar[j, I_RULE] = RULE_CODES[lc.update]
        ipar[j, I_ARULE] = RULE_CODES[lc.update if lc.advised_update == 'same'
                                      else lc.advised_update]
        ipar[j, I_TRIED] = m.ia_width == 'tried'
        ipar[j, I_QINIT] = Q_INIT_CODES[lc.q_init]
        fpar[j, F_QSCALE] = lc.q_init_scale
        ipar[j, I_MISLEAD_RUN] = m.mislead_reference == 'before_run'
        ipar[j, I_MISLEAD_GE] = m.mislead_compare == 'not_better'
        qkey[j] = rng.stream_key(cfg.seed, rng.STREAM_Q_INIT)
        adv = cfg.advisor
        ipar[j, I_MODEL] = model_code(adv.model)
        model = advisor_models.model(adv.model)
        if model.schedule is not None:
            ipar[j, I_DEGRADE] = _index_of(degrades, (adv, cfg.episodes))
        fpar[j, F_RHO] = getattr(adv, model.kernel_number)
        ipar[j, I_TRUST] = m.assessment == 'trust'
        ipar[j, I_PROBE] = m.trust_probe
        ipar[j, I_BUDGET] = m.budget
        ipar[j, I_NADV] = len(cfg.advisor_list)
        fpar[j, F_TRUST_A] = m.trust_a
        fpar[j, F_TRUST_B] = m.trust_b
        fpar[j, F_FORGET] = m.trust_forget
        fpar[j, F_TRUST_THR] = m.trust_threshold
        fpar[j, F_IMPORTANCE] = m.importance
        fpar[j, F_STUDENT_IMP] = m.student_importance
        fpar[j, F_LAM] = m.lam
        fpar[j, F_OMEGA] = m.omega
        fpar[j, F_PSI] = m.psi
        fpar[j, F_ALPHA] = cfg.learner.alpha
        fpar[j, F_GAMMA] = cfg.learner.gamma
        lkey[j] = rng.stream_key(cfg.seed, rng.STREAM_LEARNER)
        akey[j] = rng.stream_key(cfg.seed, rng.STREAM_ADVISOR)
        xkey[j] = rng.stream_key(cfg.seed, STREAM_ADVISOR_AUX)
    per_advisor = advisor_params(configs, taus, degrades)
    # 1/T by the reference's own expression, so the exponentiation cannot differ.
    inv_temps = np.zeros((len(betas), n_episodes + 1), dtype=np.float64)
    for bi, (beta, offset) in enumerate(betas):
        for n in range(1, n_episodes + 1):
            inv_temps[bi, n] = inverse_temperature(n - offset, beta)
    # A scheduled advisor's 1/tau_n (the degrading one's) by the reference's own function.
    dinv = np.ones((len(degrades), n_episodes + 1), dtype=np.float64)
    for di, (scheduled, episodes) in enumerate(degrades):
        schedule = advisor_models.model(scheduled.model).schedule if di else None
        if schedule is not None:
            for n in range(1, n_episodes + 1):
                dinv[di, n] = schedule(scheduled, n, episodes)
    return ipar, fpar, lkey, akey, inv_temps, taus, xkey, dinv, per_advisor, qkey


def group_sessions(configs: Sequence[SessionConfig]) -> dict[tuple, list[int]]:
    """Session indices by compiled world: (world, env rules, advisor gamma)."""
    groups: dict[tuple, list[int]] = {}
    for i, cfg in enumerate(configs):
        groups.setdefault((cfg.world, cfg.env, cfg.advisor.gamma), []).append(i)
    return groups


def group_arrays(out: 'BatchResult', cache: 'WorldCache'
                 ) -> Iterator[tuple[np.ndarray, WorldArrays, AdvisorArrays, SessionArrays,
                                     OutArrays]]:
    """Per compiled world of the batch ``out.configs``: its session rows and the kernel
    arguments (world, advisors, sessions, the ``out`` arrays to fill); sets
    ``out.optimal_length`` of those rows. Shared by :func:`run_into` and the fast engine."""
    configs = out.configs
    n_episodes = out.steps.shape[1]
    assert out.helped_by is not None and out.advisor_ml is not None  # empty_result's
    for indices in group_sessions(configs).values():
        first = configs[indices[0]]
        world = cache.world(first.world)
        trans = cache.transitions(first)
        q_star = np.ascontiguousarray(cache.q_star(first), dtype=np.float64)
        if out.q is not None and out.q.shape[1] != world.n_states:
            raise ValueError(f'run_batch: world {first.world!r} has {world.n_states} states '
                             f'but the Q array has {out.q.shape[1]}')
        group = [configs[i] for i in indices]
        ipar, fpar, lkey, akey, inv_temps, taus, xkey, dinv, (apar, arho, akeys), qkey = \
            session_params(group, n_episodes)
        n_states = q_star.shape[0]
        adv_cum = np.zeros((len(taus), n_states, N_ACTIONS), dtype=np.float64)
        adv_last = np.zeros((len(taus), n_states), dtype=np.int64)
        for ti, tau in enumerate(taus):
            # The reference's 1/tau (SimulatedAdvisor.build).
            adv_cum[ti], adv_last[ti] = advisor_tables(q_star, 1.0 / tau)
        nxt, flags, rew_event, in_view = pack_transitions(trans)
        # The teacher's importance per state, by the reference's own row_width.
        importance = np.array([row_width(q_star[st]) for st in range(n_states)],
                              dtype=np.float64)
        rows = np.asarray(indices, dtype=np.int64)
        q_out = out.q if out.q is not None else np.zeros((1, 1, N_ACTIONS), dtype=np.float64)
        out.optimal_length[rows] = world.optimal_length
        yield (rows,
               WorldArrays(nxt, flags, rew_event, in_view, trans.start, trans.max_steps),
               AdvisorArrays(adv_cum, adv_last, dinv, q_star.reshape(-1), importance, apar,
                             arho, akeys),
               SessionArrays(rows, inv_temps, ipar, fpar, lkey, akey, xkey, qkey),
               OutArrays(out.steps, out.reached, out.mode, out.helped, out.requests,
                         out.unavailable, out.ml, out.rejected_at, out.converged_at,
                         out.greedy_length, q_out, out.helped_by, out.advisor_ml))


def run_into(out: 'BatchResult', cache: 'WorldCache', lanes: int = DEFAULT_LANES,
             threads: int | None = None) -> None:
    """Run the batch ``out.configs`` with the kernels, filling every array of ``out``.

    ``lanes`` sessions are interleaved per thread. Each group is split into ``threads`` chunks
    (default ``numba.get_num_threads()``), one per ``prange`` iteration; the threads that run
    them are numba's (``numba.set_num_threads``). Neither changes any result.
    """
    n_episodes = out.steps.shape[1]
    keep_q = out.q is not None
    n_threads = threads or numba.get_num_threads()
    for rows, world, adv, sess, outs in group_arrays(out, cache):
        # No more chunks than needed to fill every lane of every thread.
        n_chunks = max(1, min(n_threads, -(-len(rows) // max(1, lanes))))
        run_group(n_chunks, lanes, n_episodes, keep_q, world, adv, sess, outs)


__all__ = ['run_into', 'group_arrays', 'pack_transitions', 'session_params', 'advisor_params',
           'group_sessions', 'ask_kind']
