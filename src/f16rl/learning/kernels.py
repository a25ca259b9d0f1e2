"""Whole-episode numba kernels on the linear plant: each step is the plant's side (one RK4
step x' = Phi x + Gam u with the velocity hold, the envelope) and the agent's side
(discretisation, the frozen lower levels, the learner's Watkins Q(lambda) / SMDP option
update, the next decision), all in one compiled loop. The agent's rules are stated once, in
:mod:`f16rl.learning.agent_step` (the cascade, the updates, reward, option termination, the
scalar helpers; re-exported here under their old names), and inlined into these loops on raw
pointers; the JSBSim step (:mod:`f16rl.learning.stepped`) runs the same functions.

numba's ``cache=True`` keys a compiled kernel on its own source file: this module's cache is
dropped when agent_step.py changed (the guard at the end). ``fastmath`` stays off so that the
arithmetic order is the one written, which is what lets :mod:`f16rl.learning.plain_agents`
(plain Python, same operations in the same order) reproduce the Q-tables bit for bit.

Levels (lowest first): 0 = q-delta_e (observes q_err, commands delta_e), 1 = gamma-q
(gamma_err -> q_ref), 2 = h-gamma (h_err -> gamma_ref). ``kind`` 0..2 trains that level
with the levels below it frozen; ``kind`` 3 is the flat task (state h_err, q, gamma;
action delta_e). Random numbers are drawn inside the kernel from a counter-based
splitmix64 stream keyed per episode (:func:`episode_key`), so an episode is replayable from
(run key, episode) alone and no per-episode arrays cross the Python boundary;
:meth:`f16rl.learning.problem.Problem.episode_inputs` draws the same numbers with numpy.

Eq. 9 schedules are kept as multiplicative tables: ``A[s,a] = alpha0 * prod 0.5**(e*lam)``
over the eligibilities ``e`` that ``v(s,a)`` grew by, ``E[s]`` likewise for epsilon
(``v(s)`` grows by ``e / n_actions``), each flushed to 0 below 1e-300 and floored when
read. The factor of a trace of age k is looked up in ``tab`` (an eligibility of age k is
always ``(discount*lambda)**k`` computed by repeated multiplication), so the hot loop has
no ``pow``.

Options (``options=True``): every level holds its action until one of its terminations:
beta_S (its discrete state differs from the one the option started in), beta_T (held for
``max_steps`` steps, 0 = off) or beta_B (the variable it commands is within ``bound`` of
the command, 0 = off). Terminations are checked before each step from the current state,
so a new command from above ends a lower option through beta_S at once when it moves the
lower error to another bin. The learning level gets one SMDP update (Eq. 5) per option.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba as nb
import numpy as np

# the agent's rules and scalar helpers (re-exported: kernels.bin_row, kernels.CL_KP, ...)
from f16rl.learning import agent_step as S
from f16rl.learning.agent_step import (  # noqa: F401 (re-exports)
    _ALPHA,
    _DELTA_E,
    _GAMMA,
    _GAMMA_DOT,
    _H,
    _Q,
    _T,
    _THETA,
    _V,
    CL_DAMPING,
    CL_DT,
    CL_I_LIMIT,
    CL_KD,
    CL_KI,
    CL_KP,
    CL_LIMIT,
    MAX_BINS,
    N_CL_PAR,
    bin_near,
    bin_row,
    classical_law,
    crash_value,
    episode_key,
    eps_greedy,
    level_var_in,
    level_var_out,
    mix64,
    option_ends,
    reward,
    uniform,
)
from f16rl.learning.cache_guard import guard_cache
from f16rl.model.states import DT_S as _DT_S

_DEG2RAD = np.pi / 180.0
_G0 = 9.80665
#: schedule exponents above this flush to 0: 0.5**1000 ~ 1e-301, subnormals start ~1e-308
_FLUSH_EXPONENT = 1000.0

#: plant_par layout
PP_VH_GAIN, PP_ALPHA_TRIM, PP_V_TRIM, PP_H_TRIM = 0, 1, 2, 3
PP_ALPHA_MIN, PP_ALPHA_MAX, PP_NZ_MIN, PP_NZ_MAX, PP_V_MIN, PP_V_MAX, PP_H_MIN = 4, 5, 6, 7, 8, 9, 10
#: the actuator of plants.linear.LinearPlant: input delay (steps, both inputs) and the elevator's
#: rate limit (deg/s; 0: none; the most it moves in a step is rate x DT_S, as the plant computes
#: it); both 0, the thesis's model, by default
PP_DELAY, PP_DE_RATE = 11, 12
N_PLANT_PAR = 13
#: hyper layout
HY_ALPHA0, HY_ALPHA_MIN, HY_LAM_ALPHA, HY_EPS0, HY_EPS_MIN, HY_LAM_EPS = 0, 1, 2, 3, 4, 5
HY_DISCOUNT, HY_TRACE_LAMBDA, HY_TRACE_CUT, HY_BOUND, HY_MAX_STEPS, HY_MAX_ERR = 6, 7, 8, 9, 10, 11
#: 1.0: an envelope exit bootstraps crash_value (training.termination_penalty = "remaining"); 0.0: none
HY_TERM_PENALTY = 12
N_HYPER = 13
#: schedule table rows (see reference.schedule_tables): eligibility of age k, alpha and
#: epsilon factors of an update by that eligibility
TAB_E, TAB_ALPHA, TAB_EPS = 0, 1, 2
#: level -> observed variable (its error is command - this) and commanded variable (beta_B)
LEVEL_VAR_IN = np.array([_Q, _GAMMA, _H], dtype=np.int64)
LEVEL_VAR_OUT = np.array([_DELTA_E, _Q, _GAMMA], dtype=np.int64)
#: validation flight record (eval_flight's rec / rec_i): columns of the state x_t, the thrust
#: command, each level's command (level order; the flat policy's elevator command in the
#: first); of each level's bin (the flat policy: h error, q, gamma bins) and steps held
REC_X, REC_THRUST, REC_CMD, N_REC = 0, 9, 10, 13
REC_BIN, REC_AGE, N_REC_I = 0, 3, 6

# --- the kernels' typed interface: arguments grouped by what they describe ---------------
# (numba passes NamedTuples of arrays by value and unpacks them at the top of a kernel; the
# hot loops below still see plain arrays, so grouping costs nothing per step)

class PlantArrays(NamedTuple):
    """The linear plant: one 10 ms RK4 step x' = phi x + gam u, and the trim values,
    envelope limits and velocity-hold gain in the PP_* layout."""

    phi: np.ndarray  # (9, 9)
    gam: np.ndarray  # (9, 2)
    par: np.ndarray  # (N_PLANT_PAR,)


class LevelArrays(NamedTuple):
    """The three HRL levels discretised, one row per level (lowest first), MAX_BINS wide."""

    edges: np.ndarray  # (3, MAX_BINS) bin edges of each level's error
    n_edges: np.ndarray  # (3,) int64
    values: np.ndarray  # (3, MAX_BINS) action values (the command of each action)
    policy: np.ndarray  # (3, MAX_BINS) int64, frozen greedy policies of the levels below the learner
    bound: np.ndarray  # (3,) beta_B of the frozen options (-1: off)
    max_steps: np.ndarray  # (3,) int64 beta_T of the frozen options (0: off)


class ClassicalArrays(NamedTuple):
    """Each level's classical loop (f16rl.classical; hybrid strategies): per level
    u = clip(kp*e + ki*I - kd*x[damping], +-limit), then I = clip(I + e*dt_s, +-i_limit).
    One float array (the kernels read it in the hot loop, where plain arrays cost least)."""

    par: np.ndarray  # (3, N_CL_PAR), CL_* columns; the damping state index stored as a float
    action: np.ndarray  # (3,) int64 action index that selects the level's loop (-1: none)


class FlatArrays(NamedTuple):
    """The flat agent's three state discretisers (h error, q, gamma)."""

    edges: np.ndarray  # (3, MAX_BINS)
    n_edges: np.ndarray  # (3,) int64
    n_bins: np.ndarray  # (3,) int64


class LearnerSpec(NamedTuple):
    """What is learned and how: the level (0..2 HRL, 3 flat), options or not, hybrid (the
    levels' classical loops are actions too) or not, the learner's action values (the
    classical action, when hybrid, is the one after them), hyper-parameters (HY_* layout),
    Eq. 9 schedule tables and the episode's shape."""

    kind: int
    options: bool
    hybrid: bool
    act_vals: np.ndarray
    hyper: np.ndarray  # (N_HYPER,)
    tab: np.ndarray  # (3, ages) rows TAB_*
    ref_domain: float  # half-width of the tracked variable (training reference amplitude)
    hold_steps: int  # steps each training reference amplitude is held
    n_steps: int  # steps of a training episode


class Tables(NamedTuple):
    """A learner's tables: Q, visits v(s,a) and their sum over actions, update counts,
    the Eq. 9 alpha (s,a) and epsilon (s) tables before their floors."""

    Q: np.ndarray
    V: np.ndarray
    Vs: np.ndarray
    N: np.ndarray  # int64
    A: np.ndarray
    E: np.ndarray


class Traces(NamedTuple):
    """The bounded eligibility-trace buffer (oldest first): state, action, eligibility, age."""

    state: np.ndarray  # int64
    action: np.ndarray  # int64
    eligibility: np.ndarray
    age: np.ndarray  # int64


class BatchLimits(NamedTuple):
    """Which episodes a :func:`train_batch` call runs and when it stops."""

    base_key: np.uint64  # the run's stream key
    first_episode: int
    samples: int  # the stage's sample counter before the call
    last_eval: int  # its value at the last evaluation
    eval_every: int
    cap: int
    max_episodes: int


class EpisodeBuffers(NamedTuple):
    """Per-episode outputs of a :func:`train_batch` call, k rows."""

    amps: np.ndarray  # (k, segments) training reference amplitudes
    actions: np.ndarray  # uint8 (k, levels, steps) action index of every level at every step
    stats: np.ndarray  # int64 (k, 3) steps, termination, samples
    returns: np.ndarray  # (k,)


class BatchResult(NamedTuple):
    episodes: int
    samples: int
    steps: int
    explorations: int
    decisions: int
    td_abs: float  # sum of |TD error| of the evaluation interval so far (continues from td0)
    last_steps: int
    last_termination: int
    last_samples: int
    last_return: float


class EvalResult(NamedTuple):
    steps: int
    termination: int  # plants.base.Termination value; 0 = flown to the end
    abs_error_sum: float  # sum over the flown steps of |error| after the step


_jit = nb.njit(cache=True, fastmath=False, nogil=True)
#: hot-loop helpers are inlined in numba's IR: as separate LLVM functions the calls, each
#: passing a dozen array structs, cost more than the work (measured 1.6x on the kernel)
_jit_inline = nb.njit(cache=True, fastmath=False, nogil=True, inline="always")


@_jit
def bin_index(x, edges, n_edges):
    """bisect_right over edges[:n_edges] (same comparisons as the Python bisect module)."""
    lo = 0
    hi = n_edges
    while lo < hi:
        mid = (lo + hi) >> 1
        if x < edges[mid]:
            hi = mid
        else:
            lo = mid + 1
    return lo


@_jit
def edges_sorted(edges, n_edges):
    """Every row edges[r, :n_edges[r]] non-decreasing (and NaN-free): bin_near applies."""
    for r in range(edges.shape[0]):
        for i in range(1, n_edges[r]):
            if not edges[r, i - 1] <= edges[r, i]:
                return False
    return True


@_jit_inline
def plant_step(x, xn, phi, gam, u0, u1):
    """xn = Phi x + Gam u, summed in index order (bit-identical to the Python reference)."""
    for i in range(9):
        acc = 0.0
        for j in range(9):
            acc += phi[i, j] * x[j]
        acc += gam[i, 0] * u0
        acc += gam[i, 1] * u1
        xn[i] = acc


@_jit_inline
def envelope(x, pp):
    """Termination code (plants.base.Termination) of deviation state x, in the order and
    with the load factor of plants.linear.termination_of (trim gamma = 0)."""
    for i in range(9):
        if not abs(x[i]) < np.inf:
            return 5
    if pp[PP_H_TRIM] + x[_H] < pp[PP_H_MIN]:
        return 4
    alpha = pp[PP_ALPHA_TRIM] + x[_ALPHA]
    if not (pp[PP_ALPHA_MIN] <= alpha <= pp[PP_ALPHA_MAX]):
        return 1
    v = pp[PP_V_TRIM] + x[_V]
    w = v * x[_GAMMA_DOT] * _DEG2RAD / _G0
    # nz = cos(gamma) + w with cos in [-1, 1]; rounded addition is monotone, so when both
    # w - 1 and w + 1 are inside, nz is too and the cos (the costliest op here) is skipped
    if not (pp[PP_NZ_MIN] <= w - 1.0 and w + 1.0 <= pp[PP_NZ_MAX]):
        nz = math.cos(x[_GAMMA] * _DEG2RAD) + w
        if not (pp[PP_NZ_MIN] <= nz <= pp[PP_NZ_MAX]):
            return 2
    if not (pp[PP_V_MIN] <= v <= pp[PP_V_MAX]):
        return 3
    return 0


@_jit
def _envelope_call(x, pp):
    """envelope() as a compiled call (tests compare it with the plants' termination)."""
    return envelope(x, pp)


@_jit
def schedule(base, floor, visits, lam):
    """Eq. 9 in closed form: base * 0.5**(visits*lam), flushed to 0 before it goes
    subnormal, floored (statistics and tests; the kernels use the tables)."""
    e = visits * lam
    val = 0.0
    if e < _FLUSH_EXPONENT:
        val = base * 0.5 ** e
        if val < 1e-300:
            val = 0.0
    if val < floor:
        val = floor
    return val


#: counter offset of the reference amplitudes (decisions use counters 0 .. 2*n_steps+1)
AMP_COUNTER = 1 << 40


@_jit_inline
def argmax_first(Q, s, n_a):
    """The first index of row s's maximum (the greedy action; a NaN row entry is skipped,
    a NaN in column 0 makes it 0)."""
    best = 0
    bv = Q[s, 0]
    for a in range(1, n_a):
        if Q[s, a] > bv:
            bv = Q[s, a]
            best = a
    return best


@_jit_inline
def classical_command(l, e, x, integ, cl):
    """Level l's classical loop (``cl`` = ClassicalArrays.par) on error ``e``: the command,
    after which the integrator integ[l] advances (classical_law on level l's row; the hot
    loops call classical_law with the row's values)."""
    u, integ[l] = classical_law(e, integ[l], x[int(cl[l, CL_DAMPING])], cl[l, CL_KP], cl[l, CL_KI], cl[l, CL_KD],
                                cl[l, CL_LIMIT], cl[l, CL_I_LIMIT], cl[l, CL_DT])
    return u


@_jit_inline
def envelope_code(finite, h, alpha, v, gamma_dot, gamma, h_min, alpha_min, alpha_max, nz_min, nz_max, v_min,
                  v_max):
    """envelope() on scalars: h, alpha, v absolute (trim + deviation), gamma_dot and gamma
    deviations, ``finite`` = every state finite. Same checks in the same order."""
    if not finite:
        return 5
    if h < h_min:
        return 4
    if not (alpha_min <= alpha <= alpha_max):
        return 1
    w = v * gamma_dot * _DEG2RAD / _G0
    if not (nz_min <= w - 1.0 and w + 1.0 <= nz_max):
        nz = math.cos(gamma * _DEG2RAD) + w
        if not (nz_min <= nz <= nz_max):
            return 2
    if not (v_min <= v <= v_max):
        return 3
    return 0


@_jit
def argmax_guess(Q, s, n_a, guess):
    """argmax_first(Q, s, n_a), checking the state's last argmax ``guess[s]`` first: g is
    the first maximum of the row iff no entry is above it and none before it equals it (a
    NaN anywhere fails the check). The check is a branch-free pass over the row that the
    loop vectoriser runs as vectors; only when it fails (the row's maximum moved: 11 % of
    q_delta_e's steps, 40 % of gamma_q's) the search runs and renews the guess. Any guess in
    [0, n_a) gives argmax_first's answer. Called, not inlined (the hot-loop rule, above
    train_episode); the Q(lambda) step has the same code written out."""
    g = guess[s]
    b = Q[s, g]
    bad = False
    for a in range(n_a):
        v = Q[s, a]
        bad |= (not v <= b) | ((v == b) & (a < g))
    if bad:
        g = argmax_first(Q, s, n_a)
        guess[s] = g
    return g


# How the hot loops are written (the hot-loop rule). A numba-inlined helper that takes
# arrays gets reference-counted copies of them, and in loops as large as these the refcount
# pruning pass cannot remove the pairs: every call of such a helper then costs two atomic
# NRT calls per array (measured: the old kernel spent as long in them as in the rest of the
# step). A called function passes every field of every array argument (as a call the
# per-option SMDP update had cost HRL+options almost half its time). So inside the loops
# inlined helpers take scalars and raw pointers only (agent_step.f64_ptr / i64_ptr of an
# array's data: one register, no count), and the few helpers that take arrays (argmax_guess,
# bin_near) are called, not inlined (a call borrows its array arguments; LLVM inlines the
# small ones). The agent_step updates and the cascade follow it: inlined on pointers, they
# compile to what the same statements written out here compiled to.


@_jit
def smdp_update(Q, V, Vs, N, A, E, tab, s, o, ret, disc_tau, s2, terminal, hy, v_term, guess):
    """Eq. 5: Q(s,o) += alpha [R + gamma^tau max Q(s',.) - Q(s,o)], no traces (e = 1); a
    terminal s' bootstraps ``v_term`` when the termination penalty is on, else nothing.
    The update on a learner's arrays as one called function, for loops outside the F-16
    training episode (the pendulum study's episodes, f16rl.pendulum.kernels, whose cache
    guard covers this file only); the F-16 episodes run agent_step.smdp_option_update, the
    same statements on raw pointers, and tests/test_agent_step.py holds the two to the same
    bits (as the pendulum's golden answers, tests/golden/pendulum.json, hold this one)."""
    target = ret
    if not terminal:
        target = ret + disc_tau * Q[s2, argmax_guess(Q, s2, Q.shape[1], guess)]
    elif hy[HY_TERM_PENALTY] != 0.0:
        target = ret + disc_tau * v_term
    delta = target - Q[s, o]
    av = A[s, o]
    alpha = av
    if alpha < hy[HY_ALPHA_MIN]:
        alpha = hy[HY_ALPHA_MIN]
    Q[s, o] += alpha * delta
    V[s, o] += 1.0
    Vs[s] += 1.0
    N[s, o] += 1
    av *= tab[TAB_ALPHA, 0]
    if av < 1e-300:
        av = 0.0
    A[s, o] = av
    ev = E[s] * tab[TAB_EPS, 0]
    if ev < 1e-300:
        ev = 0.0
    E[s] = ev
    return delta


@_jit
def flat_plant(plant):
    """The plant arrays as the step kernels read them: Phi's columns, then Gam's, one flat
    array (pg[9j + i] = Phi[i, j], pg[81 + 9k + i] = Gam[i, k])."""
    phi, gam, pp = plant
    return np.concatenate((np.ascontiguousarray(phi.T).reshape(81), np.ascontiguousarray(gam.T).reshape(18)))


@_jit
def train_episode(kind, opt, pg, pp, lv_edges, lv_nedges, lv_vals, lv_pol, lv_bound, lv_tmax,
                  fl_edges, fl_nedges, fl_nbins, act_vals, Q, V, Vs, N, A, E, hy, tab, ts, ta, te, tk,
                  key, ref_domain, hold_steps, n_steps, out_amps, out_actions, cl, cl_action, guess, tpos,
                  sorted_bins, Qf, Vf, Nf, Af, tab_a, tab_e):
    """One training episode from trim, random stream ``key``; writes the reference
    amplitudes to out_amps[:n_steps // hold_steps + 1]. Returns (steps, termination,
    samples, explorations, return, sum |td error|).

    ``opt``: None for a Q(lambda) episode, any array for an options episode (numba compiles
    the branches of a None away, as with ``cl``). ``pg``: flat_plant's Phi and Gam columns
    (the step's nine rows summed side by side). ``guess``: per learner state its last argmax
    (a hint, see argmax_guess). The traces: ts/ta/te/tk[:n] hold the live traces in no
    particular order, ``tpos[s]`` where state s's trace is (-1: none; all -1 between
    episodes). ``sorted_bins``: bin_near applies. ``Qf``, ``Vf``, ``Nf``, ``Af``: flat views
    of Q, V, N, A; ``tab_a``, ``tab_e``: the rows TAB_ALPHA, TAB_EPS of ``tab``."""
    options = opt is not None
    n_a = Q.shape[1]
    n_x = pg.shape[0] // 11  # 9, read from an argument: LLVM vectorises the row loops instead of unrolling them
    eps_min = hy[HY_EPS_MIN]
    discount = hy[HY_DISCOUNT]
    trace_decay = hy[HY_DISCOUNT] * hy[HY_TRACE_LAMBDA]
    cut = hy[HY_TRACE_CUT]
    a_floor = hy[HY_ALPHA_MIN]
    lam_a = hy[HY_LAM_ALPHA]
    lam_e = hy[HY_LAM_EPS]
    max_err = hy[HY_MAX_ERR]
    bound = hy[HY_BOUND]
    max_steps = int(hy[HY_MAX_STEPS])
    n_tab = tab.shape[1]
    cap = ts.shape[0]
    # the tables, schedule rows, traces and argmax hints as raw pointers for agent_step's
    # inlined updates (no reference counts; flat, unsigned indices, no row strides)
    p_Q = S.f64_ptr(Qf.ctypes.data)
    p_V = S.f64_ptr(Vf.ctypes.data)
    p_N = S.i64_ptr(Nf.ctypes.data)
    p_A = S.f64_ptr(Af.ctypes.data)
    p_Vs = S.f64_ptr(Vs.ctypes.data)
    p_E = S.f64_ptr(E.ctypes.data)
    p_tab_a = S.f64_ptr(tab_a.ctypes.data)
    p_tab_e = S.f64_ptr(tab_e.ctypes.data)
    p_ts = S.i64_ptr(ts.ctypes.data)
    p_ta = S.i64_ptr(ta.ctypes.data)
    p_te = S.f64_ptr(te.ctypes.data)
    p_tk = S.i64_ptr(tk.ctypes.data)
    p_tpos = S.i64_ptr(tpos.ctypes.data)
    p_guess = S.i64_ptr(guess.ctypes.data)
    tables_p = (p_Q, p_V, p_N, p_A, p_Vs, p_E, p_tab_a, p_tab_e)
    traces_p = (p_ts, p_ta, p_te, p_tk, p_tpos)
    # schedule factors of a new trace (eligibility 1, age 0)
    if n_tab > 0:
        fa0 = tab[TAB_ALPHA, 0]
        fe0 = tab[TAB_EPS, 0]
    else:
        fa0 = 0.5 ** (1.0 * lam_a)
        fe0 = 0.5 ** ((1.0 / n_a) * lam_e)
    sched = (trace_decay, cut, a_floor, fa0, fe0, lam_a, lam_e, n_tab)
    # leaving the envelope must not look like a reward: all rewards are < 0 and a terminal
    # state otherwise bootstraps 0, so the learner would prefer crashing to flying on. With
    # the penalty a step's reward is also bounded at -max_err: the crash value counts the
    # steps not flown at -max_err, and an error beyond the domain (99 % of FRL97711's crashes
    # happen there, docs/results.md) would otherwise still make the crash the better choice
    penalty = hy[HY_TERM_PENALTY] != 0.0
    vh_gain = pp[PP_VH_GAIN]
    delay = int(pp[PP_DELAY])
    de_step = pp[PP_DE_RATE] * _DT_S
    # the delayed inputs, oldest at dq_i: [thrust, elevator] per step, zeros before the first
    dq = np.zeros((max(delay, 1), 2))
    dq_i = 0
    h_trim = pp[PP_H_TRIM]
    alpha_trim = pp[PP_ALPHA_TRIM]
    v_trim = pp[PP_V_TRIM]
    h_min = pp[PP_H_MIN]
    alpha_min = pp[PP_ALPHA_MIN]
    alpha_max = pp[PP_ALPHA_MAX]
    nz_min = pp[PP_NZ_MIN]
    nz_max = pp[PP_NZ_MAX]
    v_min = pp[PP_V_MIN]
    v_max = pp[PP_V_MAX]
    for j in range(n_steps // hold_steps + 1):
        out_amps[j] = ref_domain * (2.0 * uniform(key, AMP_COUNTER + j) - 1.0)
    top = 0 if kind == 3 else kind
    out_row = 0 if kind == 3 else kind
    var_in = _H if kind == 3 else level_var_in(kind)  # the tracked variable
    var_out = _DELTA_E if kind == 3 else level_var_out(kind)  # the commanded one (beta_B)
    n_le = lv_nedges[kind] if kind != 3 else 0
    fl_n0 = fl_nedges[0]
    fl_n1 = fl_nedges[1]
    fl_n2 = fl_nedges[2]
    fl_b1 = fl_nbins[1]
    fl_b2 = fl_nbins[2]
    x = np.zeros(9)
    part = np.zeros(9)  # the coming step's Phi x + Gam[:, 0] u0 (plant_step's sums, stopped before u1)
    u0 = -vh_gain * x[_V]
    for i in range(n_x):
        acc = 0.0
        for j in range(9):
            acc += pg[9 * j + i] * x[j]
        acc += pg[81 + i] * u0
        part[i] = acc
    hold = np.zeros((3, 4), dtype=np.int64)
    integ = np.zeros(3)  # the classical loops' integrators (hybrid)
    lg = np.zeros(3, dtype=np.int64)  # each frozen level's last bin (bin_near)
    # the cascade's arrays as raw pointers for agent_step.frozen_level (inlined: no reference counts)
    p_x = S.f64_ptr(x.ctypes.data)
    p_hold = S.i64_ptr(hold.ctypes.data)
    p_lg = S.i64_ptr(lg.ctypes.data)
    p_integ = S.f64_ptr(integ.ctypes.data)
    p_lv_edges = S.f64_ptr(lv_edges.ctypes.data)
    p_lv_nedges = S.i64_ptr(lv_nedges.ctypes.data)
    p_lv_vals = S.f64_ptr(lv_vals.ctypes.data)
    p_lv_pol = S.i64_ptr(lv_pol.ctypes.data)
    p_lv_bound = S.f64_ptr(lv_bound.ctypes.data)
    p_lv_tmax = S.i64_ptr(lv_tmax.ctypes.data)
    p_cl_action = S.i64_ptr(cl_action.ctypes.data)
    if cl is not None:
        p_cl = S.f64_ptr(cl.ctypes.data)
    c_act = -1  # the learner's classical action (hybrid: cl given, never for the flat task)
    if cl is not None:
        c_act = cl_action[kind]
    consts = (n_steps, n_a, eps_min, discount, penalty, max_err, max_steps, bound, c_act, cap, sched)
    p_act = S.f64_ptr(act_vals.ctypes.data)
    # initial observation (the step loop below repeats this code for s')
    ref = out_amps[0]
    err = ref - x[var_in]
    ih = iq = ig = 0  # the flat state's three bins
    if kind == 3:
        ih = bin_row(err, fl_edges, 0, fl_n0)
        iq = bin_row(x[_Q], fl_edges, 1, fl_n1)
        ig = bin_row(x[_GAMMA], fl_edges, 2, fl_n2)
        s = (ih * fl_b1 + iq) * fl_b2 + ig
    else:
        s = bin_row(err, lv_edges, kind, n_le)
    d = 0  # decisions taken (counter of the random stream)
    a, expl, _ = S.select(s, eps_min, key, d, n_a, p_Q, p_E, p_guess)
    d += 1
    n_expl = 1 if expl else 0
    n_tr = 0
    n_samples = 0
    ret = 0.0
    td_abs = 0.0
    term = 0
    # option bookkeeping
    s0 = s
    opt_ret = 0.0
    disc_k = 1.0
    k = 0
    steps = 0
    s2 = s
    seg = 0  # steps // hold_steps, counted
    seg_left = hold_steps
    for t in range(n_steps):
        out_actions[out_row, t] = a
        if cl is None:
            cmd = act_vals[a]
        else:
            u_cl, integ[kind] = classical_law(err, integ[kind], x[int(cl[kind, CL_DAMPING])], cl[kind, CL_KP],
                                              cl[kind, CL_KI], cl[kind, CL_KD], cl[kind, CL_LIMIT],
                                              cl[kind, CL_I_LIMIT], cl[kind, CL_DT])
            cmd = u_cl if a == c_act else act_vals[a]
        # --- the frozen levels below the learner, top-1 .. 0 (agent_step.frozen_level) ---
        # two call sites: with None for the loops numba compiles their branches away
        for l in range(top - 1, -1, -1):
            if cl is None:
                cmd, sl, decide, al = S.frozen_level(l, cmd, p_x, options, p_hold, p_lg, p_lv_edges, p_lv_nedges,
                                                     p_lv_vals, p_lv_pol, p_lv_bound, p_lv_tmax, sorted_bins, None,
                                                     p_cl_action, p_integ)
            else:
                cmd, sl, decide, al = S.frozen_level(l, cmd, p_x, options, p_hold, p_lg, p_lv_edges, p_lv_nedges,
                                                     p_lv_vals, p_lv_pol, p_lv_bound, p_lv_tmax, sorted_bins, p_cl,
                                                     p_cl_action, p_integ)
            out_actions[l, t] = al
        # --- the plant: x' = part + Gam[:, 1] u1, then the next step's part from x' alone,
        # summed here, before any branch on the new state (a mispredicted branch below does
        # not throw it away) ---
        # the actuator (default none: both branches skipped, the arithmetic as without them):
        # the command of ``delay`` steps ago, then the elevator's rate limit
        ca = cmd
        if delay > 0:
            ca = dq[dq_i, 1]
            dq[dq_i, 1] = cmd
        if de_step > 0.0:
            ca = rate_limited(ca, part[_DELTA_E], pg[90 + _DELTA_E], x[_DELTA_E], de_step)
        finite = True
        for i in range(n_x):
            xi = part[i] + pg[90 + i] * ca
            x[i] = xi
            finite &= abs(xi) < np.inf
        u0 = -vh_gain * x[_V]
        if delay > 0:
            u0, dq[dq_i, 0] = dq[dq_i, 0], u0
            dq_i = dq_i + 1 if dq_i + 1 < delay else 0
        for i in range(n_x):
            acc = 0.0
            for j in range(9):
                acc += pg[9 * j + i] * x[j]
            acc += pg[81 + i] * u0
            part[i] = acc
        steps = t + 1
        seg_left -= 1
        if seg_left == 0:
            seg += 1
            seg_left = hold_steps
        ref = out_amps[seg]
        err = ref - x[var_in]
        if kind == 3:
            if sorted_bins:
                ih = bin_near(err, fl_edges, 0, fl_n0, ih)
                iq = bin_near(x[_Q], fl_edges, 1, fl_n1, iq)
                ig = bin_near(x[_GAMMA], fl_edges, 2, fl_n2, ig)
            else:
                ih = bin_row(err, fl_edges, 0, fl_n0)
                iq = bin_row(x[_Q], fl_edges, 1, fl_n1)
                ig = bin_row(x[_GAMMA], fl_edges, 2, fl_n2)
            s2 = (ih * fl_b1 + iq) * fl_b2 + ig
        elif sorted_bins:
            s2 = bin_near(err, lv_edges, kind, n_le, s2)
        else:
            s2 = bin_row(err, lv_edges, kind, n_le)
        term = envelope_code(finite, h_trim + x[_H], alpha_trim + x[_ALPHA], v_trim + x[_V], x[_GAMMA_DOT],
                             x[_GAMMA], h_min, alpha_min, alpha_max, nz_min, nz_max, v_min, v_max)
        terminal = term != 0
        r = reward(err, terminal, penalty, max_err)
        ret += r
        # --- the learner: Q(lambda) or the option's SMDP update, option termination, the
        # next decision (agent_step.learner_step, inlined) ---
        learner, done = S.learner_step(options, (s, a, d, n_tr, s0, opt_ret, disc_k, k, n_expl, n_samples, td_abs),
                                       s2, r, terminal, steps, x[var_out], key, consts, tables_p, traces_p, p_guess,
                                       p_act)
        s, a, d, n_tr, s0, opt_ret, disc_k, k, n_expl, n_samples, td_abs = learner
        if done:
            break
    for i in range(n_tr):  # leave tpos all -1 for the next episode
        tpos[ts[i]] = -1
    return steps, term, n_samples, n_expl, ret, td_abs


@_jit
def train_batch(plant, levels, classical, flat, spec, tables, traces, limits, out, td0):
    """Training episodes ``limits.first_episode``, ... (stream episode_key(limits.base_key,
    episode)) until an evaluation is due (``samples - limits.last_eval >= limits.eval_every``),
    the cap is reached or ``limits.max_episodes`` ran: the trainer's loop between evaluations
    without Python per episode. Episode i of the call writes its reference amplitudes,
    action indices (levels, steps), (steps, termination, samples) and return to row
    ``i % k`` of the ``out`` buffers (k rows: with k = 1 they hold the last episode; a
    logger passes k = max_episodes rows and gets every episode). Returns the fields of
    :class:`BatchResult`; the sum of |td| continues from ``td0`` (so an evaluation interval
    split over calls sums in the order one call would)."""
    pp = plant.par
    lv_edges, lv_nedges, lv_vals, lv_pol, lv_bound, lv_tmax = levels
    fl_edges, fl_nedges, fl_nbins = flat
    kind, options, hybrid, act_vals, hy, tab, ref_domain, hold_steps, n_steps = spec
    Q, V, Vs, N, A, E = tables
    ts, ta, te, tk = traces
    base_key, ep0, samples0, last_eval, eval_every, cap, max_episodes = limits
    out_amps, out_actions, out_stats, out_return = out
    k_rows = out_actions.shape[0]
    ep = 0
    samples = samples0
    steps_sum = 0
    n_expl = 0
    n_dec = 0
    td_sum = td0
    n = 0
    term = 0
    ns = 0
    ret = 0.0
    pg = flat_plant(plant)  # Phi's and Gam's columns (train_episode)
    guess = np.zeros(Q.shape[0], dtype=np.int64)  # per state its last argmax (argmax_guess)
    tpos = np.full(Q.shape[0], -1, dtype=np.int64)  # per state its trace's place (-1: none)
    sorted_bins = edges_sorted(lv_edges, lv_nedges) and edges_sorted(fl_edges, fl_nedges)  # bin_near applies
    Qf = Q.reshape(Q.size)  # flat views of the tables (train_episode)
    Vf = V.reshape(V.size)
    Nf = N.reshape(N.size)
    Af = A.reshape(A.size)
    tab_a = tab[TAB_ALPHA]
    tab_e = tab[TAB_EPS]
    while ep < max_episodes:
        row = ep % k_rows
        key = episode_key(base_key, ep0 + ep)
        # four call sites, four compiled episodes: with None for the loops numba prunes every
        # classical branch, so the plain strategies run the kernel they ran before hybrid HRL;
        # with None for the options marker the option branches go, and the other way round
        args = (pg, pp, lv_edges, lv_nedges, lv_vals, lv_pol, lv_bound, lv_tmax, fl_edges, fl_nedges,
                fl_nbins, act_vals, Q, V, Vs, N, A, E, hy, tab, ts, ta, te, tk, key, ref_domain, hold_steps,
                n_steps, out_amps[row], out_actions[row])
        tail = (classical.action, guess, tpos, sorted_bins, Qf, Vf, Nf, Af, tab_a, tab_e)
        if hybrid:
            if options:
                n, term, ns, ne, ret, td = train_episode(kind, hy, *args, classical.par, *tail)
            else:
                n, term, ns, ne, ret, td = train_episode(kind, None, *args, classical.par, *tail)
        elif options:
            n, term, ns, ne, ret, td = train_episode(kind, hy, *args, None, *tail)
        else:
            n, term, ns, ne, ret, td = train_episode(kind, None, *args, None, *tail)
        out_stats[row, 0] = n
        out_stats[row, 1] = term
        out_stats[row, 2] = ns
        out_return[row] = ret
        ep += 1
        samples += ns
        steps_sum += n
        n_expl += ne
        n_dec += ns if not options else max(ns, 1)
        td_sum += td
        if samples - last_eval >= eval_every or samples >= cap:
            break
    return ep, samples - samples0, steps_sum, n_expl, n_dec, td_sum, n, term, ns, ret


@_jit
def eval_flight(kind, opt, pg, pp, lv_edges, lv_nedges, lv_vals, lv_pol, lv_bound, lv_tmax, fl_edges, fl_nedges,
                fl_nbins, fl_vals, fl_pol, cl, cl_action, sorted_bins, ref, n_steps, out_actions, read, rec, rec_i):
    """One greedy flight of frozen policies on reference ``ref[:n_steps + 1]``: level ``kind``
    on top (its policy is lv_pol[kind]), or the flat policy ``fl_pol`` (kind 3). Returns
    (steps, termination, sum over the steps of |error| after each step); every level's
    action indices go to ``out_actions``, and read[s] is set for every top-level state s
    whose policy entry the flight read. ``opt``, ``cl``: None or not, as in train_episode
    (the branches of a None are compiled away); written by the hot-loop rule, with
    train_episode's step (pg, the next step summed ahead, bin_near).

    ``rec``, ``rec_i``: None (the evaluations: compiled away), or the flight's internals
    for a validation flight (REC_* columns): rec[t] the state x_t the step saw (row n: the
    last state), its thrust command and each level's command; rec_i[t] each level's bin and
    the steps its action has been held (1: chosen at t); the flat policy's three bins in
    the bin columns."""
    options = opt is not None
    n_x = pg.shape[0] // 11
    vh_gain = pp[PP_VH_GAIN]
    delay = int(pp[PP_DELAY])
    de_step = pp[PP_DE_RATE] * _DT_S
    # the delayed inputs, oldest at dq_i: [thrust, elevator] per step, zeros before the first
    dq = np.zeros((max(delay, 1), 2))
    dq_i = 0
    var = _H if kind == 3 else level_var_in(kind)
    fl_b1 = fl_nbins[1]
    fl_b2 = fl_nbins[2]
    x = np.zeros(9)
    part = np.zeros(9)
    u0 = -vh_gain * x[_V]
    for i in range(n_x):
        acc = 0.0
        for j in range(9):
            acc += pg[9 * j + i] * x[j]
        acc += pg[81 + i] * u0
        part[i] = acc
    hold = np.zeros((3, 4), dtype=np.int64)
    integ = np.zeros(3)  # the classical loops' integrators (hybrid)
    lg = np.zeros(3, dtype=np.int64)  # each level's last bin (bin_near)
    # the cascade's arrays as raw pointers for agent_step.frozen_level (inlined: no reference counts)
    p_x = S.f64_ptr(x.ctypes.data)
    p_hold = S.i64_ptr(hold.ctypes.data)
    p_lg = S.i64_ptr(lg.ctypes.data)
    p_integ = S.f64_ptr(integ.ctypes.data)
    p_lv_edges = S.f64_ptr(lv_edges.ctypes.data)
    p_lv_nedges = S.i64_ptr(lv_nedges.ctypes.data)
    p_lv_vals = S.f64_ptr(lv_vals.ctypes.data)
    p_lv_pol = S.i64_ptr(lv_pol.ctypes.data)
    p_lv_bound = S.f64_ptr(lv_bound.ctypes.data)
    p_lv_tmax = S.i64_ptr(lv_tmax.ctypes.data)
    p_cl_action = S.i64_ptr(cl_action.ctypes.data)
    if cl is not None:
        p_cl = S.f64_ptr(cl.ctypes.data)
    ih = iq = ig = 0
    err_sum = 0.0
    steps = 0
    term = 0
    if rec is not None:
        for i in range(9):
            rec[0, REC_X + i] = x[i]
    for t in range(n_steps):
        if rec is not None:
            rec[t, REC_THRUST] = u0
        if kind == 3:
            e = ref[t] - x[_H]
            if sorted_bins:
                ih = bin_near(e, fl_edges, 0, fl_nedges[0], ih)
                iq = bin_near(x[_Q], fl_edges, 1, fl_nedges[1], iq)
                ig = bin_near(x[_GAMMA], fl_edges, 2, fl_nedges[2], ig)
            else:
                ih = bin_row(e, fl_edges, 0, fl_nedges[0])
                iq = bin_row(x[_Q], fl_edges, 1, fl_nedges[1])
                ig = bin_row(x[_GAMMA], fl_edges, 2, fl_nedges[2])
            s = (ih * fl_b1 + iq) * fl_b2 + ig
            read[s] = True
            a = fl_pol[s]
            out_actions[0, t] = a
            cmd = fl_vals[a]
            if rec is not None:
                rec[t, REC_CMD] = cmd
                rec_i[t, REC_BIN] = ih
                rec_i[t, REC_BIN + 1] = iq
                rec_i[t, REC_BIN + 2] = ig
                rec_i[t, REC_AGE] = 1
        else:
            # the levels kind .. 0 (train_episode's cascade, the top level included)
            cmd = ref[t]
            for l in range(kind, -1, -1):
                if cl is None:
                    cmd, sl, decide, al = S.frozen_level(l, cmd, p_x, options, p_hold, p_lg, p_lv_edges,
                                                         p_lv_nedges, p_lv_vals, p_lv_pol, p_lv_bound, p_lv_tmax,
                                                         sorted_bins, None, p_cl_action, p_integ)
                else:
                    cmd, sl, decide, al = S.frozen_level(l, cmd, p_x, options, p_hold, p_lg, p_lv_edges,
                                                         p_lv_nedges, p_lv_vals, p_lv_pol, p_lv_bound, p_lv_tmax,
                                                         sorted_bins, p_cl, p_cl_action, p_integ)
                out_actions[l, t] = al
                if decide and l == kind:
                    read[sl] = True
                if rec is not None:
                    rec[t, REC_CMD + l] = cmd
                    rec_i[t, REC_BIN + l] = sl
                    rec_i[t, REC_AGE + l] = hold[l, 3]
        ca = cmd  # the actuator, as in train_episode
        if delay > 0:
            ca = dq[dq_i, 1]
            dq[dq_i, 1] = cmd
        if de_step > 0.0:
            ca = rate_limited(ca, part[_DELTA_E], pg[90 + _DELTA_E], x[_DELTA_E], de_step)
        finite = True
        for i in range(n_x):
            xi = part[i] + pg[90 + i] * ca
            x[i] = xi
            finite &= abs(xi) < np.inf
        if rec is not None:
            for i in range(9):
                rec[t + 1, REC_X + i] = x[i]
        u0 = -vh_gain * x[_V]
        u0a = u0  # the thrust command applied next step (u0, the commanded one, is recorded)
        if delay > 0:
            u0a = dq[dq_i, 0]
            dq[dq_i, 0] = u0
            dq_i = dq_i + 1 if dq_i + 1 < delay else 0
        for i in range(n_x):
            acc = 0.0
            for j in range(9):
                acc += pg[9 * j + i] * x[j]
            acc += pg[81 + i] * u0a
            part[i] = acc
        steps = t + 1
        err = ref[steps] - x[var]
        term = envelope_code(finite, pp[PP_H_TRIM] + x[_H], pp[PP_ALPHA_TRIM] + x[_ALPHA], pp[PP_V_TRIM] + x[_V],
                             x[_GAMMA_DOT], x[_GAMMA], pp[PP_H_MIN], pp[PP_ALPHA_MIN], pp[PP_ALPHA_MAX],
                             pp[PP_NZ_MIN], pp[PP_NZ_MAX], pp[PP_V_MIN], pp[PP_V_MAX])
        if term != 0:
            break
        err_sum += abs(err)
    return steps, term, err_sum


@_jit
def _fly_one(plant, levels, classical, flat, kind, options, hybrid, fl_vals, fl_pol, pg, sorted_bins, ref, n,
             out_actions, read, rec, rec_i):
    """eval_flight for the problem's arrays: four call sites, as in train_batch (a None for
    the options marker or the loops compiles their branches away; ``opt`` is any array)."""
    pp = plant.par
    lv_edges, lv_nedges, lv_vals, lv_pol, lv_bound, lv_tmax = levels
    fl_edges, fl_nedges, fl_nbins = flat
    if hybrid:
        if options:
            return eval_flight(kind, pp, pg, pp, lv_edges, lv_nedges, lv_vals, lv_pol, lv_bound, lv_tmax,
                               fl_edges, fl_nedges, fl_nbins, fl_vals, fl_pol, classical.par, classical.action,
                               sorted_bins, ref, n, out_actions, read, rec, rec_i)
        return eval_flight(kind, None, pg, pp, lv_edges, lv_nedges, lv_vals, lv_pol, lv_bound, lv_tmax,
                           fl_edges, fl_nedges, fl_nbins, fl_vals, fl_pol, classical.par, classical.action,
                           sorted_bins, ref, n, out_actions, read, rec, rec_i)
    if options:
        return eval_flight(kind, pp, pg, pp, lv_edges, lv_nedges, lv_vals, lv_pol, lv_bound, lv_tmax,
                           fl_edges, fl_nedges, fl_nbins, fl_vals, fl_pol, None, classical.action,
                           sorted_bins, ref, n, out_actions, read, rec, rec_i)
    return eval_flight(kind, None, pg, pp, lv_edges, lv_nedges, lv_vals, lv_pol, lv_bound, lv_tmax,
                       fl_edges, fl_nedges, fl_nbins, fl_vals, fl_pol, None, classical.action,
                       sorted_bins, ref, n, out_actions, read, rec, rec_i)


@_jit
def eval_flights(plant, levels, classical, flat, spec, fl_pol, refs, n_steps, out_actions, read, res_int, res_err):
    """Greedy flights of frozen policies (eval_flight) on references refs[i, :n_steps[i] + 1],
    every i with n_steps[i] >= 0 (the others are skipped): steps and termination to
    res_int[i], the error sum to res_err[i], action indices to out_actions[i], read marks to
    read[i] (cleared first). One call for an evaluation's four signals."""
    pg = flat_plant(plant)
    sorted_bins = edges_sorted(levels.edges, levels.n_edges) and edges_sorted(flat.edges, flat.n_edges)
    for i in range(refs.shape[0]):
        n = n_steps[i]
        if n < 0:
            continue
        rd = read[i]
        for s in range(rd.shape[0]):
            rd[s] = False
        st, tm, er = _fly_one(plant, levels, classical, flat, spec.kind, spec.options, spec.hybrid, spec.act_vals,
                              fl_pol, pg, sorted_bins, refs[i], n, out_actions[i], rd, None, None)
        res_int[i, 0] = st
        res_int[i, 1] = tm
        res_err[i] = er


@_jit
def eval_episode(plant, levels, classical, flat, spec, fl_pol, ref, out_actions):
    """Greedy run of frozen policies on reference ``ref`` (len n_steps+1). Level
    ``spec.kind`` is the top (its policy is levels.policy[kind]); kind 3 is the flat policy
    fl_pol. Returns the fields of :class:`EvalResult`: (steps, termination, sum over steps
    of |error| after each step). One flight of :func:`eval_flights`."""
    pg = flat_plant(plant)
    sorted_bins = edges_sorted(levels.edges, levels.n_edges) and edges_sorted(flat.edges, flat.n_edges)
    read = np.zeros(max(MAX_BINS, fl_pol.shape[0]), dtype=np.bool_)
    return _fly_one(plant, levels, classical, flat, spec.kind, spec.options, spec.hybrid, spec.act_vals, fl_pol, pg,
                    sorted_bins, ref, ref.shape[0] - 1, out_actions, read, None, None)


@_jit
def record_flight(plant, levels, classical, flat, kind, options, hybrid, fl_vals, fl_pol, ref, out_actions, rec,
                  rec_i):
    """A validation flight: eval_flight on reference ``ref`` (n_steps + 1 samples) with
    its internals written to ``rec`` ((n_steps + 1, N_REC)) and ``rec_i`` ((n_steps,
    N_REC_I)), see eval_flight. ``kind``, ``options``, ``hybrid``: as LearnerSpec's;
    ``fl_vals``: the flat policy's action values. Returns (steps, termination, error sum)."""
    pg = flat_plant(plant)
    sorted_bins = edges_sorted(levels.edges, levels.n_edges) and edges_sorted(flat.edges, flat.n_edges)
    read = np.zeros(max(MAX_BINS, fl_pol.shape[0]), dtype=np.bool_)
    return _fly_one(plant, levels, classical, flat, kind, options, hybrid, fl_vals, fl_pol, pg, sorted_bins, ref,
                    ref.shape[0] - 1, out_actions, read, rec, rec_i)


@_jit_inline
def greedy_row(Q, s, n_a):
    """The greedy action of Eq. 3 in row ``s`` (see greedy_masked)."""
    best = -np.inf
    g = 0
    nan = False
    for a in range(n_a):
        v = Q[s, a]
        nan |= v != v
        take = (v != 0.0) & (v > best)
        best = v if take else best
        g = a if take else g
    if nan:
        for a in range(n_a):
            if Q[s, a] != Q[s, a]:
                g = a
                break
    return g


@_jit
def greedy_masked(Q, out):
    """out[s] = the greedy action of Eq. 3 (problem.greedy_policy): the first maximum of row
    s among its non-zero (explored) entries, 0 where there is none; numpy's argmax over the
    row with its zeros masked to -inf, NaN included (the first NaN wins, as there). One
    pass, no temporaries. Selects instead of branches (explored and unexplored entries
    alternate unpredictably: 2.5x), and a row with a NaN searched again for its first NaN."""
    n_s, n_a = Q.shape
    for s in range(n_s):
        out[s] = greedy_row(Q, s, n_a)


@_jit
def greedy_masked_moved(Q, Vs, Vs_seen, out):
    """greedy_masked on the rows whose state visits ``Vs`` moved since ``Vs_seen`` (then
    Vs_seen[s] = Vs[s]); the other rows of ``out`` are kept. Exact: every write of a Q entry
    adds to its state's visit sum (1 for a visit or an option, the eligibility, >= the trace
    cut, for an older trace; agent_step.q_lambda_update, smdp_option_update, smdp_update),
    an addition that moves a sum below 2**52 x the cut, so a row whose Vs did not move has
    the Q-values, and the greedy action, it had (a NaN sum counts as moved). A trainer takes
    the greedy policy at every evaluation: FRL25's 15625 x 25 table 10 000 times, while the
    12 000 samples between two evaluations touch a few thousand of its rows. Returns the
    rows recomputed."""
    n_s, n_a = Q.shape
    moved = 0
    for s in range(n_s):
        v = Vs[s]
        if v != Vs_seen[s] or v != v:
            out[s] = greedy_row(Q, s, n_a)
            Vs_seen[s] = v
            moved += 1
    return moved


@_jit
def vdbe_update(Q, Q_seen, N, n_seen, E, sigma, delta):
    """Value-difference based exploration (Tokic 2010) in its window form: a state visited k
    times since the last call (its update counts ``N`` summed over actions, against
    ``n_seen``) whose Q row moved by dq (largest |change| over its actions, against ``Q_seen``)
    gets k of Tokic's updates eps <- delta f + (1 - delta) eps with the value difference dq / k,
    f = (1 - exp(-d / sigma)) / (1 + exp(-d / sigma)); in closed form
    eps <- (1 - delta)**k eps + (1 - (1 - delta)**k) f. So epsilon rises where values move and
    decays geometrically where they settle. ``Q_seen``, ``n_seen`` are brought up to date.
    Returns the states updated."""
    n_s, n_a = Q.shape
    moved = 0
    for s in range(n_s):
        k = 0
        for a in range(n_a):
            k += N[s, a]
        k -= n_seen[s]
        if k <= 0:
            continue
        dq = 0.0
        for a in range(n_a):
            d = abs(Q[s, a] - Q_seen[s, a])
            if d > dq:
                dq = d
            Q_seen[s, a] = Q[s, a]
        x = math.exp(-(dq / k) / sigma)
        f = (1.0 - x) / (1.0 + x)
        keep = (1.0 - delta) ** k
        E[s] = keep * E[s] + (1.0 - keep) * f
        n_seen[s] += k
        moved += 1
    return moved


@_jit_inline
def rate_limited(c, part_de, gam_de, de, de_step):
    """The elevator command ``c`` of a step, replaced where its lag would move the elevator
    further than ``de_step`` by the one that moves it exactly that far (plants.linear's rule:
    ``part_de`` is the actuator row's Phi x + Gam[:, 0] u0, ``gam_de`` its Gam[:, 1])."""
    move = part_de + gam_de * c - de
    if move > de_step:
        return (de + de_step - part_de) / gam_de
    if move < -de_step:
        return (de - de_step - part_de) / gam_de
    return c


@_jit
def replay_linear(phi, gam, vh_gain, velocity_hold, x0, de_cmd, delay=0, de_step=0.0, dq=None):
    """Re-drive the linear plant for logged elevator commands ``de_cmd`` (n,): states
    x_0..x_n and inputs u_0..u_{n-1} (the commands: the velocity hold ``-gain * V`` and
    ``de_cmd``), with the training kernels' own :func:`plant_step` and actuator (``delay``
    steps, ``de_step`` the elevator's most per step, as PP_DELAY / PP_DE_RATE), so a replay of
    a trained episode is bitwise. ``dq`` (max(delay, 1) + 1, 2): the delayed inputs and, in its
    last row, the queue position, carried over between calls that step one episode piecewise."""
    n = de_cmd.shape[0]
    xs = np.empty((n + 1, 9))
    us = np.empty((n, 2))
    xs[0] = x0
    if dq is None:
        dq = np.zeros((max(delay, 1) + 1, 2))
    dq_i = int(dq[-1, 0])
    for t in range(n):
        u0 = -vh_gain * xs[t, 2] if velocity_hold else 0.0
        u0a, ca = u0, de_cmd[t]
        if delay > 0:
            u0a, ca = dq[dq_i, 0], dq[dq_i, 1]
            dq[dq_i, 0], dq[dq_i, 1] = u0, de_cmd[t]
            dq_i = dq_i + 1 if dq_i + 1 < delay else 0
        if de_step > 0.0:
            part_de = 0.0  # the actuator row's sums in plant_step's order
            for j in range(9):
                part_de += phi[_DELTA_E, j] * xs[t, j]
            part_de += gam[_DELTA_E, 0] * u0a
            ca = rate_limited(ca, part_de, gam[_DELTA_E, 1], xs[t, _DELTA_E], de_step)
        plant_step(xs[t], xs[t + 1], phi, gam, u0a, ca)
        us[t, 0] = u0
        us[t, 1] = de_cmd[t]
    dq[-1, 0] = dq_i
    return xs, us


# agent_step's helpers and updates are compiled into the kernels above, and numba stamps a
# cached kernel with this file only: the cache is dropped when agent_step.py changed
guard_cache(train_batch, __name__, (S,))
