/* The fast engine's lean kernel in C (ccrl_ros/engine/native.py compiles and loads it).
 *
 * It runs the sessions that ccrl_ros.engine.fast.lean_sessions selects (one softmax advisor,
 * Q-learning over all six actions for every move, the paper's request tests) with the
 * algorithm of ccrl_ros/engine/kernels.py's _run_chunk, operation for operation except the
 * learner's softmax: its exponents are rounded to single precision (raised to -87 if lower)
 * and exp is a polynomial (relative error ~1e-7) on one AVX2 vector of eight floats; the
 * running sums and the draw's comparison stay in double. Q rows are padded to 8 doubles (the
 * padding -inf), and the row maximum found for the backup is reused by the next step. The random draws are the kernels' SplitMix64 of
 * (key, episode, step), so a session is deterministic per seed and differs from the exact
 * engine's only where a weight's rounding moves a draw across a boundary.
 *
 * The column numbers and codes (CCRL_I_*, CCRL_F_*, modes, flags, ask kinds, the RNG's
 * constants) are #defines that native.py writes from the Python modules in front of this
 * file, so the two cannot drift apart. One call runs chunk c of n_chunks (the sessions at
 * positions c, c + n_chunks, ...) with `lanes` sessions interleaved; ctypes releases the GIL,
 * so Python threads run the chunks in parallel.
 */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#ifdef __AVX2__
#include <immintrin.h>
#endif

#ifndef CCRL_I_ASK
#error "native.py defines the CCRL_* constants in front of this file"
#endif

#define NA 6          /* actions */
#define ROW 8         /* a Q row, padded (6-wide rows with overlapping loads ran alike) */
#define MAX_LANES 16
#define CCRL_LOW (-87.0) /* softmax exponents below it are raised to it */

typedef struct {
    /* the compiled world */
    const int32_t *nxt;
    const uint8_t *flags;
    const double *rew_event;
    const uint8_t *in_view;
    int64_t n_cells, start, max_steps;
    /* the advisor's running sums [(tau index * n_states + s) * 6 + a] and fallback action */
    const double *cum;
    const int64_t *last;
    /* the group's sessions (position j) */
    int64_t n_groups, n_episodes, n_ipar, n_fpar, n_temps;
    const int64_t *rows;
    const double *inv_temps;
    const int64_t *ipar;
    const double *fpar;
    const uint64_t *lkey, *akey, *qkey;
    /* the batch's result arrays (row rows[j]): [B, E] and [B] */
    int64_t out_episodes, hb_width, aml_width, keep_q;
    int32_t *out_steps;
    uint8_t *out_reached;
    int8_t *out_mode;
    int32_t *out_helped, *out_requests, *out_unavailable, *out_ml;
    int32_t *out_rejected, *out_converged, *out_greedy;
    double *out_q;
    int32_t *out_helped_by, *out_advisor_ml;
    int64_t bug;
} Batch;

typedef struct {
    int64_t j, s, t, n, ask, lim, ti, help, req, unav, mode, ml, rej, conv, run_eq, run_re;
    int64_t lastg, runst;
    double inv, alpha, gamma, psi, ta, tb;
    double m;       /* max of the Q row of state s (valid if m_ok) */
    int64_t m_ok;
    uint64_t kl, ka;
    /* the learning rules beyond Q-learning (kernels._general_move): the rule of the
     * learner's own moves and of advised ones (RULE_*), eq. 5 over the tried actions, and a
     * SARSA backup waiting for the next move (pend: of move pa in ps, reward pr) */
    int64_t rule, arule, triedw, gen, pend, ps, pa;
    double pr;
    uint8_t *tried; /* per state, the bit mask of the actions tried */
    double *q;      /* the lane's Q table, n_states rows of ROW doubles */
    double *costs;  /* T of each episode */
} Lane;

static inline double uniform(uint64_t key, int64_t episode, int64_t step) {
    uint64_t c = ((uint64_t)episode << CCRL_STEP_BITS) | (uint64_t)step;
    uint64_t z = key + c * CCRL_GOLDEN;
    z = (z ^ (z >> 30)) * CCRL_MIX1;
    z = (z ^ (z >> 27)) * CCRL_MIX2;
    z = z ^ (z >> 31);
    return (double)(int64_t)(z >> 11) * CCRL_UNIT; /* < 2^53: a signed convert is exact */
}

#define IP(j, col) (B->ipar[(j) * B->n_ipar + (col)])
#define FP(j, col) (B->fpar[(j) * B->n_fpar + (col)])

/* ---- the learner's softmax and the row's extremes ------------------------------------- */

#ifdef __AVX2__
/* e^x in single precision, x in [-87, 0] (lower x raised to -87): x = k ln2 + f (k rounded
 * by the 1.5 * 2^23 shift, whose low bits then hold k + 127, 2^k's exponent field), e^f by
 * its Taylor polynomial of degree 6 in Estrin's scheme (relative error ~1e-7 on
 * |f| <= ln2 / 2). One vector holds a row's six weights. */
static inline __m256 exp8f(__m256 x) {
    x = _mm256_max_ps(x, _mm256_set1_ps((float)CCRL_LOW));
    const __m256 shift = _mm256_set1_ps(12582912.0f + 127.0f);
    __m256 kd = _mm256_fmadd_ps(x, _mm256_set1_ps(1.44269504f), shift);
    __m256 k = _mm256_sub_ps(kd, shift);
    __m256 f = _mm256_fnmadd_ps(k, _mm256_set1_ps(0.693359375f), x);
    f = _mm256_fnmadd_ps(k, _mm256_set1_ps(-2.12194440e-4f), f);
    __m256 f2 = _mm256_mul_ps(f, f), f4 = _mm256_mul_ps(f2, f2);
    __m256 p01 = _mm256_add_ps(f, _mm256_set1_ps(1.0f));
    __m256 p23 = _mm256_fmadd_ps(f, _mm256_set1_ps(1.0f / 6.0f), _mm256_set1_ps(0.5f));
    __m256 p45 = _mm256_fmadd_ps(f, _mm256_set1_ps(1.0f / 120.0f), _mm256_set1_ps(1.0f / 24.0f));
    __m256 q0 = _mm256_fmadd_ps(p23, f2, p01);
    __m256 q1 = _mm256_fmadd_ps(_mm256_set1_ps(1.0f / 720.0f), f2, p45);
    __m256 p = _mm256_fmadd_ps(q1, f4, q0);
    __m256i e = _mm256_slli_epi32(_mm256_castps_si256(kd), 23);
    return _mm256_mul_ps(p, _mm256_castsi256_ps(e));
}

static inline double hmax(__m256d v) {
    v = _mm256_max_pd(v, _mm256_permute2f128_pd(v, v, 1));
    v = _mm256_max_pd(v, _mm256_permute_pd(v, 5));
    return _mm256_cvtsd_f64(v);
}

static inline double row_max(const double *r) {
    return hmax(_mm256_max_pd(_mm256_load_pd(r), _mm256_load_pd(r + 4)));
}

/* The row's minimum; the padding (-inf) is left out. */
static inline double row_min(const double *r) {
    __m256d a = _mm256_load_pd(r), b = _mm256_load_pd(r + 4);
    b = _mm256_blend_pd(b, _mm256_set1_pd(INFINITY), 12);
    __m256d lo = _mm256_min_pd(a, b);
    lo = _mm256_min_pd(lo, _mm256_permute2f128_pd(lo, lo, 1));
    lo = _mm256_min_pd(lo, _mm256_permute_pd(lo, 5));
    return _mm256_cvtsd_f64(lo);
}

/* The first action whose running weight sum exceeds u * total (mx: the row's maximum). */
static inline int64_t softmax(const double *r, double mx, double inv, double u) {
    __m256d a = _mm256_load_pd(r), b = _mm256_load_pd(r + 4);
    __m256d m = _mm256_set1_pd(mx);
    __m256d it = _mm256_set1_pd(inv);
    /* exp8f's max(x, -87) has -87 second: a NaN (-inf * 0, the padding at 1/T = 0) gives it */
    __m256d xa = _mm256_mul_pd(_mm256_sub_pd(a, m), it);
    __m256d xb = _mm256_mul_pd(_mm256_sub_pd(b, m), it);
    __m256 w8 = exp8f(_mm256_insertf128_ps(_mm256_castps128_ps256(_mm256_cvtpd_ps(xa)),
                                           _mm256_cvtpd_ps(xb), 1));
    __m256d wa = _mm256_cvtps_pd(_mm256_castps256_ps128(w8));
    __m256d wb = _mm256_cvtps_pd(_mm256_extractf128_ps(w8, 1));
    /* the sums as a tree (a short dependency chain), the comparisons with u * total */
    double w[8];
    _mm256_storeu_pd(w, wa);
    _mm256_storeu_pd(w + 4, wb);
    double c1 = w[0] + w[1], c3 = c1 + (w[2] + w[3]);
    double x = u * (c3 + (w[4] + w[5]));
    return (int64_t)(w[0] <= x) + (int64_t)(c1 <= x) + (int64_t)(c1 + w[2] <= x)
           + (int64_t)(c3 <= x) + (int64_t)(c3 + w[4] <= x);
}
#else
static inline double row_max(const double *r) {
    double m = r[0];
    for (int a = 1; a < NA; a++) m = r[a] > m ? r[a] : m;
    return m;
}

static inline double row_min(const double *r) {
    double lo = r[0];
    for (int a = 1; a < NA; a++) lo = r[a] < lo ? r[a] : lo;
    return lo;
}

static inline int64_t softmax(const double *r, double m, double inv, double u) {
    double w[NA], c = 0.0, cs[NA];
    for (int a = 0; a < NA; a++) {
        double x = (r[a] - m) * inv;
        w[a] = exp(x > CCRL_LOW ? x : CCRL_LOW);
    }
    for (int a = 0; a < NA; a++) {
        c += w[a];
        cs[a] = c;
    }
    double x = u * cs[NA - 1];
    int64_t k = 0;
    for (int a = 0; a < NA - 1; a++) k += cs[a] <= x;
    return k;
}
#endif

/* learner.tried_width: max - min over the tried actions (bit mask), 0 if none. */
static inline double tried_width(const double *r, uint8_t mask) {
    double lo = 0.0, hi = 0.0;
    int first = 1;
    for (int a = 0; a < NA; a++) {
        if ((mask >> a) & 1) {
            double v = r[a];
            if (first) {
                lo = v;
                hi = v;
                first = 0;
            } else {
                hi = v > hi ? v : hi;
                lo = v < lo ? v : lo;
            }
        }
    }
    return hi - lo;
}

/* The backups of move a in s (to s2, flags f) under the rules beyond Q-learning
 * (kernels._general_move and _flush_pending): first a pending SARSA backup of the previous
 * move, now that a is known, then this move's rule (its own or the advised one), a SARSA
 * backup kept pending unless the move ends the episode or does not bootstrap, and the
 * tried-action bits. */
static void general_move(const Batch *B, Lane *ln, int64_t s, int64_t a, int64_t s2, uint8_t f,
                         int at_limit, int advised) {
    if (ln->pend != 0) {
        double target = ln->pr + ln->gamma * ln->q[s * ROW + a];
        double *qa = ln->q + ln->ps * ROW + ln->pa;
        *qa = *qa + ln->alpha * (target - *qa);
        if (ln->triedw != 0) ln->tried[ln->ps] |= (uint8_t)(1u << ln->pa);
        ln->pend = 0;
    }
    double r = B->rew_event[f >> CCRL_FLAG_EVENT_SHIFT];
    int no_bootstrap = (f & CCRL_FLAG_NO_BOOTSTRAP) != 0;
    int ends = (f & CCRL_FLAG_TERMINAL) != 0 || at_limit;
    int64_t rule = advised ? ln->arule : ln->rule;
    if (rule == CCRL_RULE_NONE) return;
    if (rule == CCRL_RULE_SARSA && !no_bootstrap && !ends) {
        ln->pend = 1;
        ln->ps = s;
        ln->pa = a;
        ln->pr = r;
        return;
    }
    double target = no_bootstrap ? r : r + ln->gamma * row_max(ln->q + s2 * ROW);
    double *qa = ln->q + s * ROW + a;
    *qa = *qa + ln->alpha * (target - *qa);
    if (ln->triedw != 0) ln->tried[s] |= (uint8_t)(1u << a);
}

/* ---- the supervisor and the records (kernels.py's helpers, one advisor) ---------------- */

/* Supervisor.decide() for episode n (kernels._decide); *conv updated. */
static int64_t decide(const Batch *B, const Lane *ln, int64_t j, int64_t n, int64_t rejected_at,
                      int64_t *conv) {
    int64_t done_eps = n - 1, k = IP(j, CCRL_I_K), window = 2 * k;
    if (IP(j, CCRL_I_TESTS) == 0) return CCRL_MODE_AUTONOMOUS;
    if (rejected_at != 0) return CCRL_MODE_REJECTED;
    if (*conv != 0 && IP(j, CCRL_I_STICKY) != 0) return CCRL_MODE_CONVERGED;
    int64_t rule = IP(j, CCRL_I_CONVERGENCE);
    if (rule != CCRL_C_OFF && done_eps >= window && ln->run_eq >= window
        && (rule == CCRL_C_LITERAL || ln->run_re >= window)) {
        if (*conv == 0) *conv = n;
        return CCRL_MODE_CONVERGED;
    }
    if (done_eps < window)
        return IP(j, CCRL_I_WARMUP_GUIDED) != 0 ? CCRL_MODE_GUIDED : CCRL_MODE_WARMUP;
    double t_c = 0.0, t_p = 0.0;
    for (int64_t e = done_eps - k; e < done_eps; e++) t_c += ln->costs[e];
    t_c = t_c / (double)k;
    for (int64_t e = done_eps - window; e < done_eps - k; e++) t_p += ln->costs[e];
    t_p = t_p / (double)k;
    double ir = (t_p - t_c) / t_p;
    return ir < FP(j, CCRL_F_LAM) ? CCRL_MODE_GUIDED : CCRL_MODE_AUTONOMOUS;
}

/* A lane's fresh state for session j (kernels._new_session, _initial_q). */
static void new_session(const Batch *B, Lane *ln, int64_t j) {
    int64_t n_st = B->n_cells / NA, qinit = IP(j, CCRL_I_QINIT);
    double scale = FP(j, CCRL_F_QSCALE);
    for (int64_t st = 0; st < n_st; st++) {
        double *r = ln->q + st * ROW;
        for (int a = 0; a < NA; a++) {
            double v = 0.0;
            if (qinit == CCRL_QI_OPTIMISTIC) v = scale;
            else if (qinit == CCRL_QI_PESSIMISTIC) v = -scale;
            else if (qinit == CCRL_QI_NOISE)
                v = scale * (2.0 * uniform(B->qkey[j], st, a) - 1.0);
            r[a] = v;
        }
        for (int a = NA; a < ROW; a++) r[a] = -INFINITY;
    }
    ln->alpha = FP(j, CCRL_F_ALPHA);
    ln->gamma = FP(j, CCRL_F_GAMMA);
    if (B->bug == CCRL_BUG_GAMMA) ln->gamma = ln->gamma - 0.01;
    ln->psi = FP(j, CCRL_F_PSI);
    ln->lim = IP(j, CCRL_I_LIMITED);
    ln->ti = IP(j, CCRL_I_TAU);
    ln->kl = B->lkey[j];
    ln->ka = B->akey[j];
    ln->rule = IP(j, CCRL_I_RULE);
    ln->arule = IP(j, CCRL_I_ARULE);
    ln->triedw = IP(j, CCRL_I_TRIED);
    ln->gen = ln->rule != CCRL_RULE_Q || ln->arule != CCRL_RULE_Q || ln->triedw != 0;
    ln->pend = 0;
    memset(ln->tried, 0, (size_t)n_st);
    ln->ta = FP(j, CCRL_F_TRUST_A);
    ln->tb = FP(j, CCRL_F_TRUST_B);
    ln->lastg = 0;
    ln->runst = 0;
    ln->ml = 0;
    ln->rej = 0;
    ln->conv = 0;
    ln->run_eq = 0;
    ln->run_re = 0;
    ln->n = 1;
}

/* Set a lane up for episode ln->n (kernels._begin_episode, one advisor). */
static void begin_episode(const Batch *B, Lane *ln) {
    int64_t j = ln->j, n = ln->n;
    int trusting = IP(j, CCRL_I_TRUST) != 0, tests = IP(j, CCRL_I_TESTS) != 0;
    int64_t conv = ln->conv;
    int64_t mode = decide(B, ln, j, n, trusting ? 0 : ln->rej, &conv);
    if (mode == CCRL_MODE_GUIDED && trusting
        && ln->ta / (ln->ta + ln->tb) < FP(j, CCRL_F_TRUST_THR)) {
        int64_t probe = IP(j, CCRL_I_PROBE);
        if (!(probe > 0 && n - ln->lastg >= probe)) {
            mode = CCRL_MODE_REJECTED;
            if (ln->rej == 0) ln->rej = n;
        }
    }
    if (mode == CCRL_MODE_GUIDED) {
        if (n == 1 || ln->lastg != n - 1) ln->runst = n;
        ln->lastg = n;
    }
    ln->mode = mode;
    ln->conv = conv;
    ln->ask = (mode == CCRL_MODE_GUIDED || !tests) ? IP(j, CCRL_I_ASK) : CCRL_ASK_NEVER;
    int64_t beta = IP(j, CCRL_I_BETA);
    ln->inv = B->inv_temps[beta * B->n_temps + n - (B->bug == CCRL_BUG_TEMPERATURE ? 1 : 0)];
    ln->s = B->start;
    ln->t = 0;
    ln->m_ok = 0;
    ln->help = 0;
    ln->req = 0;
    ln->unav = 0;
}

/* Supervisor.record() for the episode that just ended (kernels._record_episode with one
 * advisor's _single_record), then its record into the out arrays (kernels._write_episode). */
static void end_episode(const Batch *B, Lane *ln, int64_t steps, int reached) {
    int64_t j = ln->j, n = ln->n, e = n - 1, k = IP(j, CCRL_I_K);
    double cost = (reached || IP(j, CCRL_I_FAILED_STEPS) != 0) ? (double)steps
                                                               : (double)B->max_steps;
    int64_t r_end = IP(j, CCRL_I_MISLEAD_RUN) == 0 ? e : ln->runst - 1;
    if (ln->mode == CCRL_MODE_GUIDED && r_end >= k
        && (ln->help > 0 || IP(j, CCRL_I_MISLEAD_NEEDS_HELP) == 0)) {
        double ref = 0.0;
        for (int64_t p = r_end - k; p < r_end; p++) ref += ln->costs[p];
        ref = ref / (double)k;
        int misled = IP(j, CCRL_I_MISLEAD_GE) == 0 ? cost > ref : cost >= ref;
        int trusting = IP(j, CCRL_I_TRUST) != 0;
        double omega = FP(j, CCRL_F_OMEGA), lam_t = FP(j, CCRL_F_FORGET);
        if (misled) {
            ln->ml += 1;
            if ((double)ln->ml > omega && ln->rej == 0 && !trusting) ln->rej = n + 1;
        }
        if (trusting) {
            ln->ta = lam_t * ln->ta + (misled ? 0.0 : 1.0);
            ln->tb = lam_t * ln->tb + (misled ? 1.0 : 0.0);
        }
    }
    if (e > 0 && cost == ln->costs[e - 1]) ln->run_eq += 1;
    else ln->run_eq = 1;
    ln->run_re = reached ? ln->run_re + 1 : 0;
    ln->costs[e] = cost;
    int64_t o = B->rows[j] * B->out_episodes + e;
    B->out_steps[o] = (int32_t)steps;
    B->out_reached[o] = (uint8_t)reached;
    B->out_mode[o] = (int8_t)ln->mode;
    B->out_helped[o] = (int32_t)ln->help;
    B->out_requests[o] = (int32_t)ln->req;
    B->out_unavailable[o] = (int32_t)ln->unav;
    B->out_ml[o] = (int32_t)ln->ml;
    B->out_helped_by[o * B->hb_width] = (int32_t)ln->help;
}

/* session.greedy_path_length (kernels._greedy_length): argmax, ties to the lowest action. */
static int64_t greedy_length(const Batch *B, const double *q) {
    int64_t s = B->start;
    for (int64_t t = 0; t < B->max_steps; t++) {
        const double *r = q + s * ROW;
        int best = 0;
        for (int a = 1; a < NA; a++)
            if (r[a] > r[best]) best = a;
        uint8_t f = B->flags[s * NA + best];
        if ((f >> CCRL_FLAG_EVENT_SHIFT) == CCRL_EVENT_GOAL) return t + 1;
        if ((f & CCRL_FLAG_TERMINAL) != 0) return -1;
        s = B->nxt[s * NA + best];
    }
    return -1;
}

/* The session's results (kernels._write_session, one advisor). */
static void write_session(const Batch *B, const Lane *ln) {
    int64_t i = B->rows[ln->j];
    B->out_rejected[i] = (int32_t)ln->rej;
    B->out_advisor_ml[i * B->aml_width] = (int32_t)ln->ml;
    B->out_converged[i] = (int32_t)ln->conv;
    B->out_greedy[i] = (int32_t)greedy_length(B, ln->q);
    if (B->keep_q) {
        int64_t n_st = B->n_cells / NA;
        double *qi = B->out_q + i * B->n_cells;
        for (int64_t st = 0; st < n_st; st++)
            for (int a = 0; a < NA; a++) qi[st * NA + a] = ln->q[st * ROW + a];
    }
}

/* ---- the chunk ------------------------------------------------------------------------ */

/* Run the sessions at positions c, c + n_chunks, ... of the group, `lanes` at a time.
 * Returns 0, or -1 if the working memory could not be allocated (nothing written then). */
int ccrl_run_lean(const Batch *B, int64_t c, int64_t n_chunks, int64_t lanes) {
    if (lanes < 1) lanes = 1;
    if (lanes > MAX_LANES) lanes = MAX_LANES;
    int64_t n_st = B->n_cells / NA;
    size_t q_bytes = (size_t)(lanes * n_st * ROW) * sizeof(double);
    q_bytes = (q_bytes + 63) / 64 * 64;
    double *qmem = aligned_alloc(64, q_bytes);
    double *cmem = malloc((size_t)(lanes * (B->n_episodes + 1)) * sizeof(double));
    uint8_t *tmem = malloc((size_t)(lanes * n_st));
    if (qmem == NULL || cmem == NULL || tmem == NULL) {
        free(qmem);
        free(cmem);
        free(tmem);
        return -1;
    }
    Lane lane[MAX_LANES];
    int64_t next_pos = c, active = 0;
    for (int64_t L = 0; L < lanes; L++) {
        Lane *ln = &lane[L];
        memset(ln, 0, sizeof(*ln));
        ln->q = qmem + L * n_st * ROW;
        ln->costs = cmem + L * (B->n_episodes + 1);
        ln->tried = tmem + L * n_st;
        ln->j = -1;
        if (next_pos < B->n_groups) {
            ln->j = next_pos;
            next_pos += n_chunks;
            active += 1;
            new_session(B, ln, ln->j);
            begin_episode(B, ln);
        }
    }
    const int32_t *nxt = B->nxt;
    const uint8_t *flags = B->flags;
    const double *rew = B->rew_event;
    const int64_t max_steps = B->max_steps;
    while (active > 0) {
        for (int64_t L = 0; L < lanes; L++) {
            Lane *ln = &lane[L];
            if (ln->j < 0) continue;
            int64_t s = ln->s, t = ln->t, n = ln->n;
            double *r = ln->q + s * ROW;
            double m = ln->m_ok ? ln->m : row_max(r);
            int64_t a, kind = ln->ask, avail = 0;
            if (kind == CCRL_ASK_NEVER) {
                a = softmax(r, m, ln->inv, uniform(ln->kl, n, t));
            } else {
                /* the request test, the advisor's answer (a count over its running sums) and
                 * the learner's own choice, without branches on their outcomes */
                double width = ln->triedw == 0 ? m - row_min(r) : tried_width(r, ln->tried[s]);
                int64_t ask = (int64_t)(kind == CCRL_ASK_ALWAYS)
                              | ((int64_t)(kind == CCRL_ASK_UNSURE) & (int64_t)(width < ln->psi));
                avail = ask & ((int64_t)(ln->lim == 0) | (int64_t)B->in_view[s]);
                int64_t ti = ln->ti * n_st + s;
                const double *cb = B->cum + ti * NA;
                double x = uniform(ln->ka, n, t) * cb[NA - 1];
                int64_t cnt = (cb[0] <= x) + (cb[1] <= x) + (cb[2] <= x) + (cb[3] <= x)
                              + (cb[4] <= x) + (cb[5] <= x);
                int64_t adv = cnt < NA ? cnt : B->last[ti];
                ln->req += ask;
                ln->help += avail;
                ln->unav += ask - avail;
                if (kind == CCRL_ASK_UNSURE) {
                    /* the learner's choice even when advised: no branch to mispredict on
                     * eq. 5's outcome */
                    int64_t own = softmax(r, m, ln->inv, uniform(ln->kl, n, t));
                    a = avail ? adv : own;
                } else {  /* every step asks: in full view, every step is advised */
                    a = avail ? adv : softmax(r, m, ln->inv, uniform(ln->kl, n, t));
                }
            }
            int64_t mi = s * NA + a;
            int64_t s2 = nxt[mi];
            uint8_t f = flags[mi];
            if (ln->gen == 0) {
                double target = rew[f >> CCRL_FLAG_EVENT_SHIFT];
                /* the next row's maximum, kept for the next step unless this backup changes
                 * it */
                double m2 = row_max(ln->q + s2 * ROW);
                if ((f & CCRL_FLAG_NO_BOOTSTRAP) == 0) target = target + ln->gamma * m2;
                r[a] = r[a] + ln->alpha * (target - r[a]);
                ln->m = m2;
                ln->m_ok = s2 != s;
            } else {
                general_move(B, ln, s, a, s2, f, t + 1 >= max_steps, (int)avail);
                ln->m_ok = 0;
            }
            if ((f & CCRL_FLAG_TERMINAL) == 0 && t + 1 < max_steps) {
                ln->s = s2;
                ln->t = t + 1;
                continue;
            }
            /* the episode is over: its record, then the next episode or session */
            end_episode(B, ln, t + 1, (f >> CCRL_FLAG_EVENT_SHIFT) == CCRL_EVENT_GOAL);
            if (n < B->n_episodes) {
                ln->n = n + 1;
                begin_episode(B, ln);
                continue;
            }
            write_session(B, ln);
            if (next_pos < B->n_groups) {
                ln->j = next_pos;
                next_pos += n_chunks;
                new_session(B, ln, ln->j);
                begin_episode(B, ln);
            } else {
                ln->j = -1;
                active -= 1;
            }
        }
    }
    free(qmem);
    free(cmem);
    free(tmem);
    return 0;
}
