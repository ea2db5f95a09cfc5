"""The fast engine (``engine='fast'``): the kernels' algorithm, free of their exact rounding.

The exact kernels round every max, sum and exp as the reference does. This engine runs the
same algorithm and computes the learner's Boltzmann choice differently. Sessions of
:func:`lean_sessions` (one softmax advisor, Q-learning, the paper's request tests: the
paper's four methods) run in the C kernel ``lean.c`` (:mod:`ccrl_ros.engine.native`
compiles and loads it): exp in single precision on one AVX2 vector per Q row. Every other
session runs in :func:`_run_lanes` (numba): ``LANES`` sessions per thread, their softmax
choices in one loop LLVM vectorises (exp by the polynomial :func:`_exp`; exponents below
``NEGLIGIBLE`` raised to it), the rest through the kernels' helpers. Both draw the kernels'
random streams, so the engine is deterministic per seed and its sessions equal the exact
engine's except where a weight's rounding moves a draw across a boundary;
``test/test_engine_fast.py`` tests that they agree in distribution, ``docs/performance.md``
has the speed ("The fast engine").
"""
from __future__ import annotations

import glob
import os
from typing import TYPE_CHECKING

import numba
import numpy as np
from numba import njit, prange

from ccrl_ros.core.advisor import MODEL_SOFTMAX
from ccrl_ros.core.world import EVENT_GOAL
from ccrl_ros.engine import kernels as K
from ccrl_ros.engine import native, packing
from ccrl_ros.engine.kernels import (ASK_ALWAYS, ASK_NEVER, ASK_UNSURE, FLAG_EVENT_SHIFT,
                                     FLAG_NO_BOOTSTRAP, FLAG_TERMINAL, I_BETA, K_ADVISOR,
                                     K_AUX, K_LEARNER, L_AINV, L_ALPHA, L_ASK, L_GAMMA, L_GEN,
                                     L_HELP, L_INV, L_J, L_LIM, L_MODEL, L_N, L_NADV, L_PSI,
                                     L_REQ, L_RHO, L_TI, L_TRIEDW, L_UNAV, N_ACTIONS,
                                     SCRATCH, AdvisorArrays, OutArrays, SessionArrays,
                                     WorldArrays)

if TYPE_CHECKING:  # pragma: no cover - imported for annotations only
    from ccrl_ros.engine.batch_data import BatchResult, WorldCache

LANES = 8
"""Sessions advanced together per thread by :func:`_run_lanes` (two AVX2 vectors of four
doubles)."""
C_LANES = 4
"""Sessions the C kernel interleaves per thread."""
NEGLIGIBLE = -60.0
"""Softmax exponents below this are raised to it: e^-60 = 8.8e-27 of the row's largest."""

FASTMATH = {'contract', 'reassoc', 'nsz', 'arcp'}
"""LLVM's fast-math flags of the kernel: reordering and fused multiply-adds (what lets the
lane loop vectorise), but not the no-NaN / no-infinity assumptions (Omega may be infinite)."""

# Rows of a chunk's hot per-lane state: integers (hot) and floats (hotf).
H_S, H_T, H_N, H_J, H_ASK, H_GEN, N_HOT = range(7)
F_INV, F_ALPHA, F_GAMMA, N_HOTF = range(4)

BUG_NONE = 0
BUG_GAMMA = 1
"""Planted bug (tests only): the learner's backup uses gamma - 0.01 (0.9 -> 0.89)."""
BUG_TEMPERATURE = 2
"""Planted bug (tests only): eq. 7's episode count off by one, 1/T = (n - 1)^beta."""
BUGS = {'gamma': BUG_GAMMA, 'temperature': BUG_TEMPERATURE}
"""Planted-bug name -> code, for ``run_into(..., bug=...)`` (the statistical tests' check)."""

# Taylor coefficients 1/i! of e^y, i = 0..12.
_C = [1.0]
for _i in range(1, 13):
    _C.append(_C[-1] / _i)
C0, C1, C2, C3, C4, C5, C6, C7, C8, C9, C10, C11, C12 = _C


def _drop_stale_cache() -> None:
    """Remove this module's numba cache index if kernels.py is newer than it.

    numba keys a cached kernel by the file that defines it, and this kernel inlines helpers of
    kernels.py: without this, a change there would leave a stale compiled fast kernel."""
    here = os.path.dirname(os.path.abspath(__file__))
    helpers = os.path.getmtime(os.path.join(here, 'kernels.py'))
    for index in glob.glob(os.path.join(here, '__pycache__', 'fast.*.nbi')):
        try:
            if os.path.getmtime(index) < helpers:
                os.remove(index)
        except OSError:  # another process removed or is writing it
            pass


_drop_stale_cache()


@njit(inline='always', fastmath=FASTMATH)
def _exp(x: float) -> float:
    """e^x for x in [NEGLIGIBLE, 0]: e^(x/64) by Estrin's scheme (degree 12), squared six
    times. Only multiplications and additions, so a loop over lanes vectorises."""
    y = x * (1.0 / 64.0)
    y2 = y * y
    y4 = y2 * y2
    y8 = y4 * y4
    p03 = (C0 + C1 * y) + (C2 + C3 * y) * y2
    p47 = (C4 + C5 * y) + (C6 + C7 * y) * y2
    p811 = (C8 + C9 * y) + (C10 + C11 * y) * y2
    e = (p03 + p47 * y4) + (p811 + C12 * y4) * y8
    e = e * e
    e = e * e
    e = e * e
    e = e * e
    e = e * e
    return e * e


@njit(inline='always', fastmath=FASTMATH)
def _max(a: float, b: float) -> float:
    """a or b, the larger (a select LLVM vectorises)."""
    return a if a > b else b


@njit(inline='always', fastmath=FASTMATH)
def _min(a: float, b: float) -> float:
    """a or b, the smaller (a select LLVM vectorises)."""
    return a if a < b else b


@njit(inline='always', fastmath=FASTMATH)
def _row_max(q: np.ndarray, b: int) -> float:
    """max Q[b:b + 6] as a tree (a maximum's value does not depend on the order)."""
    return _max(_max(_max(q[K._ix(b)], q[K._ix(b + 1)]), _max(q[K._ix(b + 2)], q[K._ix(b + 3)])),
                _max(q[K._ix(b + 4)], q[K._ix(b + 5)]))


@njit(inline='always', fastmath=FASTMATH)
def _choose_lane(q0: float, q1: float, q2: float, q3: float, q4: float, q5: float, m: float,
                 it: float, u: float) -> int:
    """The softmax choice of one lane from its Q row (largest m, 1/T it, draw u): the first
    action whose running weight sum exceeds u * total."""
    w0 = _exp(_max((q0 - m) * it, NEGLIGIBLE))
    w1 = _exp(_max((q1 - m) * it, NEGLIGIBLE))
    w2 = _exp(_max((q2 - m) * it, NEGLIGIBLE))
    w3 = _exp(_max((q3 - m) * it, NEGLIGIBLE))
    w4 = _exp(_max((q4 - m) * it, NEGLIGIBLE))
    w5 = _exp(_max((q5 - m) * it, NEGLIGIBLE))
    c1 = w0 + w1
    c3 = c1 + (w2 + w3)
    c5 = c3 + (w4 + w5)
    x = u * c5
    return int(np.int64(w0 <= x) + np.int64(c1 <= x) + np.int64(c1 + w2 <= x)
               + np.int64(c3 <= x) + np.int64(c3 + w4 <= x))


@njit(inline='always', fastmath=FASTMATH)
def _choose_lanes(rows: np.ndarray, inv_temp: np.ndarray, u: np.ndarray, act: np.ndarray,
                  lanes: int) -> None:
    """The softmax choice of every lane: ``rows`` [6, lanes] their Q rows, 1/T and the draw u."""
    for k in range(lanes):
        q0 = rows[0, k]
        q1 = rows[1, k]
        q2 = rows[2, k]
        q3 = rows[3, k]
        q4 = rows[4, k]
        q5 = rows[5, k]
        m = _max(_max(_max(q0, q1), _max(q2, q3)), _max(q4, q5))
        act[k] = _choose_lane(q0, q1, q2, q3, q4, q5, m, inv_temp[k], u[k])


@njit(inline='always')
def _load_episode(lane: int, bug: int, li: np.ndarray, lf: np.ndarray, lkeys: np.ndarray,
                  inv_temps: np.ndarray, ipar: np.ndarray, start: int, hi: np.ndarray,
                  hf: np.ndarray, hkey: np.ndarray) -> None:
    """Copy the lane's episode settings (after _begin_episode) into its hot columns: ``hi``
    [N_HOT, lanes] integers (H_*), ``hf`` [N_HOTF, lanes] floats (F_*)."""
    j = li[lane, L_J]
    n = li[lane, L_N]
    hi[H_S, lane] = start
    hi[H_T, lane] = 0
    hi[H_N, lane] = n
    hi[H_J, lane] = j
    hi[H_ASK, lane] = li[lane, L_ASK]
    hi[H_GEN, lane] = li[lane, L_GEN]
    inv = lf[lane, L_INV]
    if bug == BUG_TEMPERATURE:
        inv = inv_temps[ipar[j, I_BETA], n - 1]
        lf[lane, L_INV] = inv
    hf[F_INV, lane] = inv
    hf[F_ALPHA, lane] = lf[lane, L_ALPHA]
    gamma = lf[lane, L_GAMMA]
    if bug == BUG_GAMMA:
        gamma = gamma - 0.01
    hf[F_GAMMA, lane] = gamma
    hkey[lane] = lkeys[lane, K_LEARNER]


@njit(cache=True, error_model='numpy')
def _run_chunk_fast(c: int, n_chunks: int, n_episodes: int, keep_q: bool, bug: int,
                    world: WorldArrays, adv: AdvisorArrays, sess: SessionArrays,
                    out: OutArrays) -> None:
    """Allocate a chunk's working arrays (the kernels' lane state, the hot rows, the lanes'
    block of Q rows) and run it (:func:`_run_lanes`)."""
    n_cells = world.nxt.shape[0]
    lanes = LANES
    q, costs, xs, w, idx, li, lf, lkeys, ls, lt, tried = K._lane_arrays(lanes, n_cells,
                                                                         n_episodes)
    _run_lanes(c, n_chunks, n_episodes, keep_q, bug, world, adv, sess, out, lanes, q, costs,
               xs, w, idx, li, lf, lkeys, ls, lt, tried,
               np.zeros((N_HOT, lanes), dtype=np.int64),
               np.zeros((N_HOTF, lanes), dtype=np.float64), np.zeros(lanes, dtype=np.uint64),
               np.zeros((N_ACTIONS, lanes), dtype=np.float64),
               np.zeros(lanes, dtype=np.float64), np.zeros(lanes, dtype=np.int64),
               np.full(lanes, -1, dtype=np.int64), np.zeros(lanes, dtype=np.bool_),
               np.zeros(lanes, dtype=np.bool_), np.zeros(lanes, dtype=np.int64))


# No fast-math here: this kernel calls the exact kernels' separately compiled helpers
# (inline='never': _begin_episode, _write_session, ...), and numba compiles a callee with the
# flags of the caller that first needs it (numba/numba#7168). Run before the exact engine in
# one process, a fast-math caller left those helpers fast-math for the exact engine too, whose
# Q tables then differed from the reference in their last bits (test_fast_kernels_share_no_
# fast_math_helper; the vectorised choice keeps its flags in _choose_lanes, inlined).
@njit(cache=True, error_model='numpy')
def _run_lanes(c: int, n_chunks: int, n_episodes: int, keep_q: bool, bug: int,
               world: WorldArrays, adv: AdvisorArrays, sess: SessionArrays, out: OutArrays,
               lanes: int, q: np.ndarray, costs: np.ndarray, xs: np.ndarray, w: np.ndarray,
               idx: np.ndarray, li: np.ndarray, lf: np.ndarray, lkeys: np.ndarray,
               ls: np.ndarray, lt: np.ndarray, tried: np.ndarray, hot: np.ndarray,
               hotf: np.ndarray, hkey: np.ndarray, qrows: np.ndarray, u: np.ndarray,
               act: np.ndarray, advice: np.ndarray, advised: np.ndarray, ended: np.ndarray,
               last_flags: np.ndarray) -> None:
    """Run the sessions at positions c, c + n_chunks, ... of the group, ``lanes`` at a time.

    A lane's state is the kernels' (its row of their state arrays; their helpers for the
    supervisor, advice, the rules and the records), with what every step reads copied per
    episode into the rows of ``hot`` / ``hotf`` (H_*, F_*: one contiguous row per field).
    Each round: per lane, the request test, the advice and the learner's draw and Q row; for
    all lanes at once, the softmax choice (:func:`_choose_lanes`); per lane, the move and its
    backup; per lane whose episode ended, its record and the next episode or session.
    """
    nxt, flags, rew_event, in_view, start, max_steps = world
    adv_cum, adv_last, dinv, q_star, importance, apar, arho, akeys = adv
    rows, inv_temps, ipar, fpar, lkey, akey, xkey, qkey = sess
    out_steps, out_reached, out_mode, out_helped, out_requests, out_unavailable, out_ml, \
        out_rejected, out_converged, out_greedy, out_q, out_helped_by, out_advisor_ml = out
    n_groups = rows.shape[0]
    n_cells = nxt.shape[0]
    n_st = n_cells // N_ACTIONS
    hs = hot[H_S]
    ht = hot[H_T]
    hn = hot[H_N]
    hj = hot[H_J]
    hask = hot[H_ASK]
    hgen = hot[H_GEN]
    hinv = hotf[F_INV]
    halpha = hotf[F_ALPHA]
    hgamma = hotf[F_GAMMA]
    next_pos = np.int64(c)  # the prange index may be unsigned: keep j an int64
    active = 0
    for lane in range(lanes):
        li[lane, L_J] = -1
        hj[lane] = -1
        if next_pos < n_groups:
            li[lane, L_J] = next_pos
            next_pos += n_chunks
            active += 1
            K._begin_episode(lane, True, li, lf, lkeys, q, costs, n_cells, n_episodes, start,
                             inv_temps, ipar, fpar, lkey, akey, xkey, dinv, ls, lt, qkey, tried)
            _load_episode(lane, bug, li, lf, lkeys, inv_temps, ipar, start, hot, hotf, hkey)
    while active > 0:
        # --- per lane: the request test and the advice, the learner's draw and Q row
        for lane in range(lanes):
            k = K._ix(lane)
            j = hj[k]
            if j < 0:
                for a in range(N_ACTIONS):
                    qrows[a, k] = 0.0
                continue
            s = hs[k]
            t = ht[k]
            n = hn[k]
            b = lane * n_cells + s * N_ACTIONS
            ask_kind = hask[k]
            a = -1
            adv_move = False
            if ask_kind != ASK_NEVER:
                ask = ask_kind == ASK_ALWAYS
                if ask_kind == ASK_UNSURE:
                    if li[lane, L_TRIEDW] == 0:
                        ask = K._row_width(q, b) < lf[lane, L_PSI]
                    else:
                        ask = K._tried_width(q, b, tried[lane * n_st + s]) < lf[lane, L_PSI]
                if ask_kind > ASK_UNSURE:
                    helped_before = li[lane, L_HELP]
                    a = K._baseline_advice(ask_kind, lane, li, lf, q, b, s, n, t, importance,
                                           in_view, adv_cum, adv_last, q_star, lkeys, xs, w,
                                           idx, tried, lane * n_st + s)
                    adv_move = li[lane, L_HELP] != helped_before
                elif ask and li[lane, L_NADV] > 1:
                    a = K._multi_advise(lane, j, li, ls, s, n, t, in_view, apar, arho, akeys,
                                        adv_cum, adv_last, q_star, dinv, xs, w, idx)
                    adv_move = a >= 0
                elif ask:
                    li[lane, L_REQ] += 1
                    if li[lane, L_LIM] != 0 and not in_view[s]:
                        li[lane, L_UNAV] += 1
                    else:
                        u_adv = K._uniform(lkeys[lane, K_ADVISOR], n, t)
                        model = li[lane, L_MODEL]
                        if model == MODEL_SOFTMAX:
                            a = K._advise(adv_cum, adv_last, li[lane, L_TI], s, u_adv)
                        else:
                            a = K._advise_model(model, adv_cum, adv_last, li[lane, L_TI], s,
                                                u_adv, q_star, lf[lane, L_AINV],
                                                lf[lane, L_RHO], lkeys[lane, K_AUX], n, t, xs,
                                                w, idx, lane * SCRATCH)
                        li[lane, L_HELP] += 1
                        adv_move = True
            advice[k] = a
            advised[k] = adv_move
            u[k] = K._uniform(hkey[k], n, t)
            qrows[0, k] = q[K._ix(b)]
            qrows[1, k] = q[K._ix(b + 1)]
            qrows[2, k] = q[K._ix(b + 2)]
            qrows[3, k] = q[K._ix(b + 3)]
            qrows[4, k] = q[K._ix(b + 4)]
            qrows[5, k] = q[K._ix(b + 5)]
        # --- every lane's softmax choice at once
        _choose_lanes(qrows, hinv, u, act, lanes)
        # --- per lane: the move, its backup, and the end of an episode or a session
        for lane in range(lanes):
            k = K._ix(lane)
            j = hj[k]
            if j < 0:
                continue
            s = hs[k]
            t = ht[k]
            qo = lane * n_cells
            b = qo + s * N_ACTIONS
            a = advice[k]
            if a < 0:
                a = act[k]
            m = s * N_ACTIONS + a
            s2 = nxt[K._ix(m)]
            f = flags[K._ix(m)]
            if hgen[k] == 0:
                r = rew_event[f >> FLAG_EVENT_SHIFT]
                if (f & FLAG_NO_BOOTSTRAP) != 0:
                    target = r
                else:
                    target = r + hgamma[k] * _row_max(q, qo + s2 * N_ACTIONS)
                qa = K._ix(b + a)
                q[qa] = q[qa] + halpha[k] * (target - q[qa])
            else:
                K._general_move(lane, li, lf, q, qo, b, s, a, s2, f, rew_event,
                                t + 1 >= max_steps, advised[k], tried, lane * n_st)
            hs[k] = s2
            ht[k] = t + 1
            ended[k] = (f & FLAG_TERMINAL) != 0 or t + 1 >= max_steps
            last_flags[k] = f
        # --- per lane whose episode ended: its record, the next episode or session
        for lane in range(lanes):
            k = K._ix(lane)
            if not ended[k]:
                continue
            ended[k] = False
            j = hj[k]
            t = ht[k] - 1
            f = last_flags[k]
            qo = lane * n_cells
            n = hn[k]
            reached = (f >> FLAG_EVENT_SHIFT) == EVENT_GOAL
            K._record_episode(lane, j, n, t + 1, reached, max_steps, lane * n_episodes, ipar,
                              fpar, li, lf, costs, ls, lt)
            i = rows[j]
            K._write_episode(i, n - 1, lane, t + 1, reached, li, ls, out_steps, out_reached,
                             out_mode, out_helped, out_requests, out_unavailable, out_ml,
                             out_helped_by)
            if n < n_episodes:
                li[lane, L_N] = n + 1
                K._begin_episode(lane, False, li, lf, lkeys, q, costs, n_cells, n_episodes,
                                 start, inv_temps, ipar, fpar, lkey, akey, xkey, dinv, ls, lt,
                                 qkey, tried)
                _load_episode(lane, bug, li, lf, lkeys, inv_temps, ipar, start, hot, hotf,
                              hkey)
                continue
            K._write_session(i, lane, qo, keep_q, li, ls, q, nxt, flags, start, max_steps,
                             out_rejected, out_advisor_ml, out_converged, out_greedy, out_q)
            if next_pos < n_groups:
                li[lane, L_J] = next_pos
                next_pos += n_chunks
                K._begin_episode(lane, True, li, lf, lkeys, q, costs, n_cells, n_episodes,
                                 start, inv_temps, ipar, fpar, lkey, akey, xkey, dinv, ls, lt,
                                 qkey, tried)
                _load_episode(lane, bug, li, lf, lkeys, inv_temps, ipar, start, hot, hotf,
                              hkey)
            else:
                li[lane, L_J] = -1
                hj[k] = -1
                active -= 1


def lean_sessions(ipar: np.ndarray) -> np.ndarray:
    """Which sessions of a group (rows of its ``ipar``) the C kernel runs: one advisor of
    the softmax model and a request test of the paper's methods (never, every guided step, or
    eq. 5's width, over all actions or the tried ones), under any learning rule."""
    return ((ipar[:, K.I_NADV] == 1) & (ipar[:, K.I_MODEL] == MODEL_SOFTMAX)
            & np.isin(ipar[:, K.I_ASK], (ASK_NEVER, ASK_ALWAYS, ASK_UNSURE)))


@njit(parallel=True, cache=True, error_model='numpy')
def run_group_fast(n_chunks: int, n_episodes: int, keep_q: bool, bug: int, world: WorldArrays,
                   adv: AdvisorArrays, sess: SessionArrays, out: OutArrays) -> None:
    """Run the sessions of one compiled world in ``n_chunks`` parallel chunks (``prange``);
    chunk c takes positions c, c + n_chunks, ... (as :func:`kernels.run_group`)."""
    for c in prange(n_chunks):
        _run_chunk_fast(c, n_chunks, n_episodes, keep_q, bug, world, adv, sess, out)


def run_into(out: 'BatchResult', cache: 'WorldCache', threads: int | None = None,
             bug: str | None = None, lanes: int = C_LANES) -> None:
    """Run the batch ``out.configs`` with the fast engine, filling every array of ``out``.

    The parameter packing is the kernels' (:func:`packing.group_arrays`). Sessions of
    :func:`lean_sessions` run in the C kernel (``native``, ``lanes`` interleaved per
    thread), the others in :func:`_run_lanes`. ``threads`` (default
    ``numba.get_num_threads()``) bounds the chunks per group; ``bug`` plants one of
    :data:`BUGS` (the statistical tests' own check)."""
    if bug is not None and bug not in BUGS:
        raise ValueError(f'bug: got {bug!r}, allowed one of {", ".join(BUGS)}')
    bug_code = BUG_NONE if bug is None else BUGS[bug]
    n_threads = threads or numba.get_num_threads()
    n_episodes = out.steps.shape[1]
    keep_q = out.q is not None
    lib = None
    for _rows, world, adv, sess, outs in packing.group_arrays(out, cache):
        lean = lean_sessions(sess.ipar)
        for part, runs_lean in ((np.flatnonzero(lean), True), (np.flatnonzero(~lean), False)):
            if part.size == 0:
                continue
            psess, padv = _subset(sess, adv, part)
            if runs_lean:
                lib = lib or native.library(BUGS)
                n_chunks = max(1, min(n_threads, -(-part.size // max(1, lanes))))
                native.run_group(lib, n_chunks, lanes, n_episodes, keep_q, bug_code, world,
                                 np.ascontiguousarray(adv.adv_cum.reshape(-1)),
                                 np.ascontiguousarray(adv.adv_last.reshape(-1)), psess, outs)
            else:
                n_chunks = max(1, min(n_threads, -(-part.size // LANES)))
                run_group_fast(n_chunks, n_episodes, keep_q, bug_code, world, padv, psess,
                               outs)


def _subset(sess: SessionArrays, adv: AdvisorArrays, part: np.ndarray
            ) -> tuple[SessionArrays, AdvisorArrays]:
    """The group's sessions at positions ``part``: their per-session arrays (the shared
    tables unchanged)."""
    if part.size == sess.rows.shape[0]:
        return sess, adv
    return (sess._replace(rows=sess.rows[part], ipar=sess.ipar[part], fpar=sess.fpar[part],
                          lkey=sess.lkey[part], akey=sess.akey[part], xkey=sess.xkey[part],
                          qkey=sess.qkey[part]),
            adv._replace(apar=np.ascontiguousarray(adv.apar[part]),
                         arho=np.ascontiguousarray(adv.arho[part]),
                         akeys=np.ascontiguousarray(adv.akeys[part])))


__all__ = ['run_into', 'run_group_fast', 'BUGS', 'LANES', 'NEGLIGIBLE']
