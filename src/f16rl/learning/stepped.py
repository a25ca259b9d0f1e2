"""The learning core's agent compiled one plant step at a time, for a plant that Python
steps (JSBSim): the episodes of :mod:`f16rl.learning.plain_loop` with everything around
the plant's ``run()`` - discretisation, epsilon-greedy choice, the Watkins Q(lambda) update
with its traces or the SMDP option update, the frozen lower levels and their options, the
classical loops of the hybrid strategies, the plant's own input and state arithmetic - in
one compiled call per step. Python is left with what only Python can do: write two
JSBSim properties, call ``run()``, read the properties the step needs (7, or 11 when
gamma_dot is used) and pass them in.

Bit for bit the plain-Python loop on the same plant (tests/test_stepped.py): the same
operations in the same order as :mod:`f16rl.learning.plain_loop` /
:mod:`f16rl.learning.plain_agents`, and the plant's arithmetic from
:func:`f16rl.plants.jsbsim.jsbsim_inputs` / :func:`~f16rl.plants.jsbsim.jsbsim_state`.
The agent's rules are called, not copied: the frozen levels, the Q(lambda) and SMDP updates
from :mod:`f16rl.learning.agent_step` (the statements the linear kernels write out), the
scalar rules (reward, option termination, epsilon-greedy, binning, the random stream, the
crash value, the classical law) from :mod:`f16rl.learning.kernels`.

Why one call with two arrays: a numba call from Python costs ~30 ns per argument (an
array more), so the agent's tables, traces and episode state live in one float and one int
workspace (``fw``, ``iw``; the tables a learner sees are views into them) and the call
passes only those and the JSBSim reads; the compiled entry point is called directly,
skipping the dispatcher's type resolution (measured ~2x cheaper per call). The workspaces'
layout is declared once, in the tables below (:mod:`f16rl.learning.layout`).

Cached on disk, with a guard: numba keys a cache on the defining file only, and this module
compiles in helpers of kernels.py, agent_step.py and plants/jsbsim.py and the layout
constants, so before the first compile its cached entries are dropped when those files'
text changed (:func:`_guard_cache`).
"""

from __future__ import annotations

from types import SimpleNamespace

import numba as nb
import numpy as np
from numba.extending import intrinsic

from f16rl.errors import PlantError
from f16rl.learning import agent_step as S
from f16rl.learning import kernels as K
from f16rl.learning import layout
from f16rl.learning.cache_guard import guard_cache
from f16rl.learning.problem import EpisodeInputs, Problem
from f16rl.plants.jsbsim import N_CONST, jsbsim_inputs, jsbsim_state
from f16rl.plants.jsbsim import f64_ptr as _f64_ptr

_MB = K.MAX_BINS

# --- the workspaces' layout --------------------------------------------------------------
#: the float workspace's header: episode scalars, the state, the classical integrators,
#: the plant's stepping constants, the hyper-parameters (kernels.HY_* layout)
F_HEADER = (("ret", 1), ("td", 1), ("opt_ret", 1), ("disc_k", 1), ("err", 1), ("lag", 1), ("vh", 1),
            ("ref_domain", 1), ("err_sum", 1), ("x", 9), ("integ", 3), ("pc", N_CONST), ("hy", K.N_HYPER))
#: the float regions after it, sized from the problem's dimensions (see _dims)
F_REGIONS = (("q", lambda d: d.n_s * d.n_a), ("v", lambda d: d.n_s * d.n_a), ("vs", lambda d: d.n_s),
             ("a", lambda d: d.n_s * d.n_a), ("e", lambda d: d.n_s), ("te", lambda d: d.cap),
             ("tab_a", lambda d: d.n_tab), ("tab_e", lambda d: d.n_tab), ("act", lambda d: d.n_a),
             ("lv_edges", lambda d: 3 * _MB), ("lv_vals", lambda d: 3 * _MB), ("lv_bound", lambda d: 3),
             ("fl_edges", lambda d: 3 * _MB), ("amps", lambda d: d.n_seg), ("cl", lambda d: 3 * K.N_CL_PAR),
             ("ref", lambda d: d.n_ref))
#: the int regions
I_REGIONS = (("n", lambda d: d.n_s * d.n_a), ("guess", lambda d: d.n_s), ("tpos", lambda d: d.n_s),
             ("ts", lambda d: d.cap), ("ta", lambda d: d.cap), ("tk", lambda d: d.cap),
             ("lv_nedges", lambda d: 3), ("lv_pol", lambda d: 3 * _MB), ("lv_tmax", lambda d: 3),
             ("fl_nedges", lambda d: 3), ("fl_nbins", lambda d: 3), ("hold", lambda d: 12),
             ("cl_action", lambda d: 3), ("lg", lambda d: 3), ("acts", lambda d: 3 * d.n_ref),
             ("fl_pol", lambda d: d.n_s), ("read", lambda d: max(d.n_s, _MB)))
#: the int workspace's header: the problem's shape and flags, the episode's counters and
#: state, the workspaces' sizes, then where each region starts (o_<region>)
I_HEADER = tuple((name, 1) for name in (
    "kind", "options", "hybrid", "sorted_bins", "n_steps", "hold_steps", "t", "d", "a", "s", "s0", "k", "n_tr",
    "n_expl", "samples", "steps", "term", "c_act", "n_a", "n_s", "key", "gd", "n_tab", "cap", "nf", "ni")
) + layout.region_slots(F_REGIONS + I_REGIONS)
FW = layout.slots("FW", F_HEADER)
IW = layout.slots("IW", I_HEADER)
#: what a step call returns as its status
ST_GO, ST_DONE, ST_CHECK, ST_BAD = 0, 1, 2, 3

_jit = nb.njit(cache=True, fastmath=False, nogil=True)


def _dims(p: Problem, max_ref_steps: int = 0) -> SimpleNamespace:
    """The dimensions the regions are sized by."""
    return SimpleNamespace(n_s=p.n_states, n_a=p.n_actions, cap=p.trace_capacity, n_tab=p.spec.tab.shape[1],
                           n_seg=p.n_segments, n_ref=max(p.n_steps, int(max_ref_steps)) + 1)


@intrinsic
def _i64_ptr(typingctx, addr):
    """An int64 pointer from an integer address (the plant's f64_ptr for the int workspace)."""
    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], context.get_value_type(nb.types.CPointer(nb.types.int64)))
    return nb.types.CPointer(nb.types.int64)(addr), codegen


# Views of the workspaces as arrays made from an address: a slice (with its bounds
# normalised) and a reshape cost ~15 ns each, and a step takes about twenty of them
# (measured: the views were 200 of a step's 470 ns on top of the call). Such a view has no
# reference count, so the agent_step functions take them for free.
@_jit
def _fv(fw, off, n):
    """fw[off:off+n] as an array made from its address."""
    return nb.carray(_f64_ptr(fw.ctypes.data + np.uint64(8 * off)), n)


@_jit
def _fv2(fw, off, rows, cols):
    """fw[off:off+rows*cols] as a (rows, cols) array made from its address."""
    return nb.carray(_f64_ptr(fw.ctypes.data + np.uint64(8 * off)), (rows, cols))


@_jit
def _iv(iw, off, n):
    """iw[off:off+n] as an array made from its address."""
    return nb.carray(_i64_ptr(iw.ctypes.data + np.uint64(8 * off)), n)


@_jit
def _pointers(fw, iw):
    """The tables, schedule rows, traces and argmax hints as raw pointers (agent_step's updates)."""
    f0 = fw.ctypes.data
    i0 = iw.ctypes.data
    return (S.f64_ptr(f0 + np.uint64(8 * iw[IW.o_q])), S.f64_ptr(f0 + np.uint64(8 * iw[IW.o_v])),
            S.i64_ptr(i0 + np.uint64(8 * iw[IW.o_n])), S.f64_ptr(f0 + np.uint64(8 * iw[IW.o_a])),
            S.f64_ptr(f0 + np.uint64(8 * iw[IW.o_vs])), S.f64_ptr(f0 + np.uint64(8 * iw[IW.o_e])),
            S.f64_ptr(f0 + np.uint64(8 * iw[IW.o_tab_a])), S.f64_ptr(f0 + np.uint64(8 * iw[IW.o_tab_e])),
            S.i64_ptr(i0 + np.uint64(8 * iw[IW.o_ts])), S.i64_ptr(i0 + np.uint64(8 * iw[IW.o_ta])),
            S.f64_ptr(f0 + np.uint64(8 * iw[IW.o_te])), S.i64_ptr(i0 + np.uint64(8 * iw[IW.o_tk])),
            S.i64_ptr(i0 + np.uint64(8 * iw[IW.o_tpos])), S.i64_ptr(i0 + np.uint64(8 * iw[IW.o_guess])))


@_jit
def _observe(fw, iw, ref, x):
    """plain_loop's observe: (learner state, tracking error) for reference ``ref``."""
    kind = iw[IW.kind]
    if kind == 3:
        fle = _fv2(fw, iw[IW.o_fl_edges], 3, _MB)
        o = iw[IW.o_fl_nedges]
        nb_ = iw[IW.o_fl_nbins]
        err = ref - x[0]
        s = ((K.bin_row(err, fle, 0, iw[o]) * iw[nb_ + 1] + K.bin_row(x[4], fle, 1, iw[o + 1])) * iw[nb_ + 2]
             + K.bin_row(x[5], fle, 2, iw[o + 2]))
        return s, err
    lve = _fv2(fw, iw[IW.o_lv_edges], 3, _MB)
    err = ref - x[K.level_var_in(kind)]
    return K.bin_row(err, lve, kind, iw[iw[IW.o_lv_nedges] + kind]), err


@_jit
def _consts(fw, iw, tab_a, tab_e):
    """agent_step.learner_step's ``consts`` (kernels.train_episode's, from the workspace)."""
    hy = FW.hy
    n_a = iw[IW.n_a]
    lam_a = fw[hy + K.HY_LAM_ALPHA]
    lam_e = fw[hy + K.HY_LAM_EPS]
    n_tab = iw[IW.n_tab]
    if n_tab > 0:  # the Eq. 9 factors of an eligibility-1 update
        fa0 = tab_a[0]
        fe0 = tab_e[0]
    else:
        fa0 = 0.5 ** (1.0 * lam_a)
        fe0 = 0.5 ** ((1.0 / n_a) * lam_e)
    discount = fw[hy + K.HY_DISCOUNT]
    sched = (discount * fw[hy + K.HY_TRACE_LAMBDA], fw[hy + K.HY_TRACE_CUT], fw[hy + K.HY_ALPHA_MIN], fa0, fe0, lam_a,
             lam_e, n_tab)
    return (iw[IW.n_steps], n_a, fw[hy + K.HY_EPS_MIN], discount, fw[hy + K.HY_TERM_PENALTY] != 0.0,
            fw[hy + K.HY_MAX_ERR], int(fw[hy + K.HY_MAX_STEPS]), fw[hy + K.HY_BOUND], iw[IW.c_act], iw[IW.cap], sched)


@_jit
def _classical(fw, iw, lv, e, x):
    """Level lv's classical loop on error e (plain_loop.classical_command); integrator advances."""
    cl = _fv2(fw, iw[IW.o_cl], 3, K.N_CL_PAR)
    u, i_new = K.classical_law(e, fw[FW.integ + lv], x[int(cl[lv, K.CL_DAMPING])], cl[lv, K.CL_KP],
                               cl[lv, K.CL_KI], cl[lv, K.CL_KD], cl[lv, K.CL_LIMIT], cl[lv, K.CL_I_LIMIT],
                               cl[lv, K.CL_DT])
    fw[FW.integ + lv] = i_new
    return u


@_jit
def _cascade(fw, iw, cmd, top, t):
    """plain_loop.cascade: the frozen greedy levels top .. 0 from command ``cmd`` (their
    options held as there), agent_step.frozen_level each on the workspaces' pointers; their
    actions to the acts region at step ``t``; the elevator command. Policies from the
    lv_pol region."""
    options = iw[IW.options] != 0
    sorted_bins = iw[IW.sorted_bins] != 0
    f0 = fw.ctypes.data
    i0 = iw.ctypes.data
    x = S.f64_ptr(f0 + np.uint64(8 * FW.x))
    integ = S.f64_ptr(f0 + np.uint64(8 * FW.integ))
    hold = S.i64_ptr(i0 + np.uint64(8 * iw[IW.o_hold]))
    lg = S.i64_ptr(i0 + np.uint64(8 * iw[IW.o_lg]))
    lv_edges = S.f64_ptr(f0 + np.uint64(8 * iw[IW.o_lv_edges]))
    lv_nedges = S.i64_ptr(i0 + np.uint64(8 * iw[IW.o_lv_nedges]))
    lv_vals = S.f64_ptr(f0 + np.uint64(8 * iw[IW.o_lv_vals]))
    lv_pol = S.i64_ptr(i0 + np.uint64(8 * iw[IW.o_lv_pol]))
    lv_bound = S.f64_ptr(f0 + np.uint64(8 * iw[IW.o_lv_bound]))
    lv_tmax = S.i64_ptr(i0 + np.uint64(8 * iw[IW.o_lv_tmax]))
    cl = S.f64_ptr(f0 + np.uint64(8 * iw[IW.o_cl]))
    cl_action = S.i64_ptr(i0 + np.uint64(8 * iw[IW.o_cl_action]))
    acts = iw[IW.o_acts]
    n_steps = iw[IW.n_steps]
    for lv in range(top, -1, -1):
        # two call sites: with None for the loops numba compiles their branches away
        if iw[IW.hybrid] != 0:
            cmd, _, _, al = S.frozen_level(lv, cmd, x, options, hold, lg, lv_edges, lv_nedges, lv_vals, lv_pol,
                                           lv_bound, lv_tmax, sorted_bins, cl, cl_action, integ)
        else:
            cmd, _, _, al = S.frozen_level(lv, cmd, x, options, hold, lg, lv_edges, lv_nedges, lv_vals, lv_pol,
                                           lv_bound, lv_tmax, sorted_bins, None, cl_action, integ)
        iw[acts + lv * n_steps + t] = al
    return cmd


@_jit
def _inputs(fw, iw, cmd, x):
    """Velocity hold and the plant's input arithmetic for elevator command ``cmd``:
    (throttle norm, elevator norm, status)."""
    u0 = -fw[FW.vh] * x[2]
    lag, thr, el, ok = jsbsim_inputs(_fv(fw, FW.pc, N_CONST), fw[FW.lag], u0, cmd)
    if not ok:
        return u0, cmd, ST_BAD
    fw[FW.lag] = lag
    return thr, el, ST_GO


@_jit
def _train_command(fw, iw, x):
    """The command of training step iw[IW.t] (plain_loop.run_episode before the plant step)."""
    kind = iw[IW.kind]
    t = iw[IW.t]
    a = iw[IW.a]
    row = 0 if kind == 3 else kind
    iw[iw[IW.o_acts] + row * iw[IW.n_steps] + t] = a
    if iw[IW.hybrid] != 0:
        u_cl = _classical(fw, iw, kind, fw[FW.err], x)
        cmd = u_cl if a == iw[IW.c_act] else fw[iw[IW.o_act] + a]
    else:
        cmd = fw[iw[IW.o_act] + a]
    if kind != 3:
        cmd = _cascade(fw, iw, cmd, kind - 1, t)
    return _inputs(fw, iw, cmd, x)


@_jit
def _workspaces(fp, ip):
    """The two workspaces from their addresses, as arrays without a reference count (an
    array argument from Python costs a meminfo allocation per call; these cost nothing)."""
    head = nb.carray(_i64_ptr(ip), IW.end)
    return nb.carray(_f64_ptr(fp), head[IW.nf]), nb.carray(_i64_ptr(ip), head[IW.ni])


@_jit
def train_begin(fp, ip):
    fw, iw = _workspaces(fp, ip)
    return _train_begin(fw, iw)


@_jit
def train_step7(fp, ip, h, th, vt, al, q, nz, de, term_in):
    """train_step without u, w, udot, wdot (no gamma_dot needed)."""
    fw, iw = _workspaces(fp, ip)
    return _train_step(fw, iw, h, th, vt, al, q, 0.0, 0.0, 0.0, 0.0, nz, de, term_in)


@_jit
def train_step11(fp, ip, h, th, vt, al, q, uu, ww, udot, wdot, nz, de, term_in):
    fw, iw = _workspaces(fp, ip)
    return _train_step(fw, iw, h, th, vt, al, q, uu, ww, udot, wdot, nz, de, term_in)


@_jit
def eval_begin(fp, ip):
    fw, iw = _workspaces(fp, ip)
    return _eval_begin(fw, iw)


@_jit
def eval_step7(fp, ip, h, th, vt, al, q, nz, de, term_in):
    fw, iw = _workspaces(fp, ip)
    return _eval_step(fw, iw, h, th, vt, al, q, 0.0, 0.0, 0.0, 0.0, nz, de, term_in)


@_jit
def eval_step11(fp, ip, h, th, vt, al, q, uu, ww, udot, wdot, nz, de, term_in):
    fw, iw = _workspaces(fp, ip)
    return _eval_step(fw, iw, h, th, vt, al, q, uu, ww, udot, wdot, nz, de, term_in)


@_jit
def _reset_flight(fw, iw):
    """The agent's flight state at trim: state, integrators, options, last bins, lag."""
    for i in range(9):
        fw[FW.x + i] = 0.0
    for i in range(3):
        fw[FW.integ + i] = 0.0
        iw[iw[IW.o_lg] + i] = 0
    for i in range(12):
        iw[iw[IW.o_hold] + i] = 0
    fw[FW.lag] = fw[FW.pc + 5]  # the engine lag starts at the trim thrust


@_jit
def _train_begin(fw, iw):
    """Start a training episode (the plant just reset to trim, its stepping constants in
    fw, the episode's key in iw[IW.key]): amplitudes, first observation and decision, the
    first step's inputs. Returns (throttle norm, elevator norm, status)."""
    key = np.uint64(iw[IW.key])
    o = iw[IW.o_amps]
    hold_n = iw[IW.hold_steps]
    for j in range(iw[IW.n_steps] // hold_n + 1):
        fw[o + j] = fw[FW.ref_domain] * (2.0 * K.uniform(key, K.AMP_COUNTER + j) - 1.0)
    _reset_flight(fw, iw)
    x = _fv(fw, FW.x, 9)
    s, err = _observe(fw, iw, fw[o], x)
    fw[FW.err] = err
    p_Q, _, _, _, _, p_E, _, _, _, _, _, _, _, p_guess = _pointers(fw, iw)
    a, expl, _ = S.select(s, fw[FW.hy + K.HY_EPS_MIN], key, 0, iw[IW.n_a], p_Q, p_E, p_guess)
    iw[IW.d] = 1  # decisions drawn
    iw[IW.s] = s
    iw[IW.a] = a
    iw[IW.n_expl] = 1 if expl else 0
    iw[IW.n_tr] = 0
    iw[IW.samples] = 0
    iw[IW.steps] = 0
    iw[IW.term] = 0
    iw[IW.t] = 0
    iw[IW.s0] = s
    iw[IW.k] = 0
    fw[FW.ret] = 0.0
    fw[FW.td] = 0.0
    fw[FW.opt_ret] = 0.0
    fw[FW.disc_k] = 1.0
    return _train_command(fw, iw, x)


@_jit
def _train_step(fw, iw, h, th, vt, al, q, uu, ww, udot, wdot, nz, de, term_in):
    """After the plant's run(): the reads (READS order) to the state, the agent's step
    (observe, reward, update, next decision), the next step's inputs. ``term_in`` -1: the
    plant's quick envelope test decides (ST_CHECK with the state's sum when it fails: call
    again with the plant's termination). Returns (throttle norm, elevator norm, status)."""
    x = _fv(fw, FW.x, 9)
    ok = jsbsim_state(_fv(fw, FW.pc, N_CONST), x, fw[FW.lag], h, th, vt, al, q, uu, ww, udot, wdot, nz, de,
                      iw[IW.gd] != 0)
    if term_in < 0 and not ok:
        xs = 0.0
        for i in range(9):
            xs += x[i]
        return xs, 0.0, ST_CHECK
    term = term_in if term_in > 0 else 0
    kind = iw[IW.kind]
    hy = FW.hy
    steps = iw[IW.t] + 1
    iw[IW.steps] = steps
    iw[IW.term] = term
    s2, err = _observe(fw, iw, fw[iw[IW.o_amps] + steps // iw[IW.hold_steps]], x)
    fw[FW.err] = err
    terminal = term != 0
    r = K.reward(err, terminal, fw[hy + K.HY_TERM_PENALTY] != 0.0, fw[hy + K.HY_MAX_ERR])
    fw[FW.ret] += r
    p_Q, p_V, p_N, p_A, p_Vs, p_E, p_tab_a, p_tab_e, p_ts, p_ta, p_te, p_tk, p_tpos, p_guess = _pointers(fw, iw)
    learner = (iw[IW.s], iw[IW.a], iw[IW.d], iw[IW.n_tr], iw[IW.s0], fw[FW.opt_ret], fw[FW.disc_k], iw[IW.k],
               iw[IW.n_expl], iw[IW.samples], fw[FW.td])
    x_out = x[K.level_var_out(kind)] if kind != 3 else x[8]
    learner, done = S.learner_step(iw[IW.options] != 0, learner, s2, r, terminal, steps, x_out,
                                   np.uint64(iw[IW.key]), _consts(fw, iw, p_tab_a, p_tab_e),
                                   (p_Q, p_V, p_N, p_A, p_Vs, p_E, p_tab_a, p_tab_e), (p_ts, p_ta, p_te, p_tk, p_tpos),
                                   p_guess, S.f64_ptr(fw.ctypes.data + np.uint64(8 * iw[IW.o_act])))
    (iw[IW.s], iw[IW.a], iw[IW.d], iw[IW.n_tr], iw[IW.s0], fw[FW.opt_ret], fw[FW.disc_k], iw[IW.k], iw[IW.n_expl],
     iw[IW.samples], fw[FW.td]) = learner
    if done:
        for i in range(iw[IW.n_tr]):  # leave tpos all -1 for the next episode
            p_tpos[p_ts[i]] = -1
        iw[IW.n_tr] = 0
        return 0.0, 0.0, ST_DONE
    iw[IW.t] = steps
    return _train_command(fw, iw, x)


@_jit
def _eval_begin(fw, iw):
    """Start a greedy flight of the ref region (length iw[IW.n_steps] + 1): the policies in
    the lv_pol region (levels) and the fl_pol region (flat). Returns the first inputs."""
    _reset_flight(fw, iw)
    fw[FW.err_sum] = 0.0
    iw[IW.t] = 0
    iw[IW.steps] = 0
    iw[IW.term] = 0
    return _eval_command(fw, iw, _fv(fw, FW.x, 9))


@_jit
def _eval_command(fw, iw, x):
    kind = iw[IW.kind]
    t = iw[IW.t]
    ref = fw[iw[IW.o_ref] + t]
    if kind == 3:
        s, _ = _observe(fw, iw, ref, x)
        iw[iw[IW.o_read] + s] = 1
        cmd = fw[iw[IW.o_act] + iw[iw[IW.o_fl_pol] + s]]
    else:
        # the top level's state now: its policy is read here or (an option held) not at all,
        # so the marks are a superset of the states whose policy the flight read
        ls = K.bin_row(ref - x[K.level_var_in(kind)], _fv2(fw, iw[IW.o_lv_edges], 3, _MB), kind,
                       iw[iw[IW.o_lv_nedges] + kind])
        iw[iw[IW.o_read] + ls] = 1
        cmd = _cascade(fw, iw, ref, kind, t)
    return _inputs(fw, iw, cmd, x)


@_jit
def _eval_step(fw, iw, h, th, vt, al, q, uu, ww, udot, wdot, nz, de, term_in):
    """plain_loop.eval_episode's step after run() (arguments and return as train_step)."""
    x = _fv(fw, FW.x, 9)
    ok = jsbsim_state(_fv(fw, FW.pc, N_CONST), x, fw[FW.lag], h, th, vt, al, q, uu, ww, udot, wdot, nz, de,
                      iw[IW.gd] != 0)
    if term_in < 0 and not ok:
        xs = 0.0
        for i in range(9):
            xs += x[i]
        return xs, 0.0, ST_CHECK
    term = term_in if term_in > 0 else 0
    steps = iw[IW.t] + 1
    iw[IW.steps] = steps
    iw[IW.term] = term
    if term != 0:
        return 0.0, 0.0, ST_DONE
    kind = iw[IW.kind]
    var = 0 if kind == 3 else K.level_var_in(kind)
    fw[FW.err_sum] += abs(fw[iw[IW.o_ref] + steps] - x[var])
    if steps == iw[IW.n_steps]:
        return 0.0, 0.0, ST_DONE
    iw[IW.t] = steps
    return _eval_command(fw, iw, x)


class SteppedAgent:
    """A problem's agent in a compiled workspace: the tables (live views ``Q``, ``tables()``),
    the traces and the episode state. Drop-in for the plain agents of
    :func:`f16rl.learning.plain_loop.make_agent` where the learner needs one
    (``Q``, ``n_actions``, ``tables()``)."""

    def __init__(self, p: Problem, tables: K.Tables | None = None, max_ref_steps: int = 0) -> None:
        dims = _dims(p, max_ref_steps)
        n_s, n_a = dims.n_s, dims.n_a
        f_at, f_end = layout.place(FW.end, F_REGIONS, dims)
        i_at, i_end = layout.place(IW.end, I_REGIONS, dims)
        self.fw = fw = np.zeros(f_end)
        self.iw = iw = np.zeros(i_end, dtype=np.int64)
        for name, (off, _) in (f_at | i_at).items():
            iw[getattr(IW, f"o_{name}")] = off
        self.p = p
        self.n_actions = n_a
        self.n_steps = p.n_steps

        def fv(name):
            off, n = f_at[name]
            return fw[off:off + n]

        def iv(name):
            off, n = i_at[name]
            return iw[off:off + n]

        self.Q = fv("q").reshape(n_s, n_a)
        self._V = fv("v").reshape(n_s, n_a)
        self._Vs = fv("vs")
        self._A = fv("a").reshape(n_s, n_a)
        self._E = fv("e")
        self._N = iv("n").reshape(n_s, n_a)
        fv("tab_a")[:] = p.spec.tab[K.TAB_ALPHA]
        fv("tab_e")[:] = p.spec.tab[K.TAB_EPS]
        fv("act")[: p.act_vals.size] = p.act_vals  # hybrid: the last action (the loop) has no value
        fv("lv_edges")[:] = p.levels.edges.reshape(-1)
        fv("lv_vals")[:] = p.levels.values.reshape(-1)
        fv("lv_bound")[:] = p.levels.bound
        fv("fl_edges")[:] = p.flat.edges.reshape(-1)
        fv("cl")[:] = p.classical.par.reshape(-1)
        self._ref = fv("ref")
        iv("tpos")[:] = -1
        iv("lv_nedges")[:] = p.levels.n_edges
        self._lv_pol = iv("lv_pol").reshape(3, K.MAX_BINS)
        self._lv_pol[:] = p.levels.policy
        iv("lv_tmax")[:] = p.levels.max_steps
        iv("fl_nedges")[:] = p.flat.n_edges
        iv("fl_nbins")[:] = p.flat.n_bins
        iv("cl_action")[:] = p.classical.action
        self._fl_pol = iv("fl_pol")
        self._acts = iv("acts")
        #: after eval_episode: 1 where the flight's top level was (a superset of the states whose
        #: policy it read: PlantEvaluator flies a signal again only if the policy changed there)
        self.read = iv("read")[:n_s]
        fw[FW.hy:FW.hy + K.N_HYPER] = p.hyper
        fw[FW.vh] = p.plant.par[K.PP_VH_GAIN]
        fw[FW.ref_domain] = p.ref_domain
        iw[IW.kind], iw[IW.options], iw[IW.hybrid] = p.kind, int(p.options), int(p.hybrid)
        # bin_near applies (the linear kernels' test: sorted, NaN-free edges)
        iw[IW.sorted_bins] = int(K.edges_sorted(p.levels.edges, p.levels.n_edges))
        iw[IW.n_steps], iw[IW.hold_steps], iw[IW.n_a], iw[IW.n_s] = p.n_steps, p.hold_steps, n_a, n_s
        iw[IW.c_act] = int(p.classical.action[p.kind]) if p.hybrid and p.kind != 3 else -1
        iw[IW.gd] = int(p.hybrid)  # only a classical loop's damping (gamma_dot) reads alpha_dot
        iw[IW.n_tab], iw[IW.cap], iw[IW.nf], iw[IW.ni] = dims.n_tab, dims.cap, fw.size, iw.size
        # the compiled entries take the workspaces' addresses (the arrays live as long as self)
        self._ptrs = (fw.ctypes.data, iw.ctypes.data)
        if tables is None:
            from f16rl.learning.problem import new_tables

            tables = new_tables(p)
        self.set_tables(tables)

    # -- the plain agents' table interface ---------------------------------------------
    def set_tables(self, t: K.Tables) -> None:
        self.Q[:] = t.Q
        self._V[:] = t.V
        self._Vs[:] = t.Vs
        self._N[:] = t.N
        self._A[:] = t.A
        self._E[:] = t.E

    def set_epsilon(self, E: np.ndarray) -> None:
        """The Eq. 9 epsilon table alone (an exploration rule outside the step, e.g. VDBE)."""
        self._E[:] = E

    def tables(self) -> K.Tables:
        return K.Tables(self.Q.copy(), self._V.copy(), self._Vs.copy(), self._N.copy(), self._A.copy(),
                        self._E.copy())

    # -- episodes ------------------------------------------------------------------------
    def _drive(self, plant, entries: _Entries) -> None:
        fw, iw = self.fw, self.iw
        fp, ip = self._ptrs
        fw[FW.pc:FW.pc + N_CONST] = plant.stepping_constants
        io = plant.compiled_io()
        run, set_t, set_e, check = io.run, io.set_throttle, io.set_elevator, io.check
        r_h, r_th, r_vt, r_al, r_q, r_u, r_w, r_ud, r_wd, r_nz, r_de = io.reads
        begin, step7, step11 = entries.get()
        thr, el, st = begin(fp, ip)
        if iw[IW.gd]:
            while st == ST_GO:
                set_t(thr)
                set_e(el)
                run()
                h, th, vt, al, q = r_h(), r_th(), r_vt(), r_al(), r_q()
                uu, ww, ud, wd, nz, de = r_u(), r_w(), r_ud(), r_wd(), r_nz(), r_de()
                thr, el, st = step11(fp, ip, h, th, vt, al, q, uu, ww, ud, wd, nz, de, -1)
                if st == ST_CHECK:
                    term = int(check(h, vt, al, nz, thr))
                    thr, el, st = step11(fp, ip, h, th, vt, al, q, uu, ww, ud, wd, nz, de, term)
        else:  # no gamma_dot: four reads fewer
            while st == ST_GO:
                set_t(thr)
                set_e(el)
                run()
                h, th, vt, al, q, nz, de = r_h(), r_th(), r_vt(), r_al(), r_q(), r_nz(), r_de()
                thr, el, st = step7(fp, ip, h, th, vt, al, q, nz, de, -1)
                if st == ST_CHECK:
                    term = int(check(h, vt, al, nz, thr))
                    thr, el, st = step7(fp, ip, h, th, vt, al, q, nz, de, term)
        if st == ST_BAD:
            raise PlantError(f"non-finite action {(thr, el)!r}")
        plant.adopt(fw[FW.x:FW.x + 9].tolist(), fw[FW.lag], iw[IW.term])

    def train_episode(self, plant, key: np.uint64) -> tuple[int, int, int, np.ndarray, dict]:
        """One training episode on ``plant`` (reset here) with random stream ``key``:
        (steps, termination, samples, actions (levels, steps), stats) as
        plain_loop.run_episode returns them."""
        plant.reset()
        self.iw[IW.key] = np.array([key], dtype=np.uint64).view(np.int64)[0]
        self._drive(plant, _TRAIN)
        fw, iw = self.fw, self.iw
        n = int(iw[IW.steps])
        acts = self._acts[: self.p.n_levels * self.n_steps].reshape(self.p.n_levels, self.n_steps)[:, :n]
        stats = dict(explorations=int(iw[IW.n_expl]), episode_return=float(fw[FW.ret]), td_abs=float(fw[FW.td]))
        return n, int(iw[IW.term]), int(iw[IW.samples]), acts, stats

    def eval_episode(self, plant, lv_pol: np.ndarray, fl_pol: np.ndarray, ref: np.ndarray) -> tuple[int, int, float]:
        """plain_loop.eval_episode on ``plant`` (reset here): (steps, termination, sum |error|)."""
        n = len(ref) - 1
        if n + 1 > self._ref.size:
            raise ValueError(f"reference of {n + 1} samples, the workspace holds {self._ref.size}")
        plant.reset()
        self._ref[: n + 1] = ref
        self.read[:] = 0
        self._lv_pol[:] = lv_pol
        if self.p.kind == 3:
            self._fl_pol[:] = fl_pol
        iw = self.iw
        n_train = int(iw[IW.n_steps])
        iw[IW.n_steps] = n
        try:
            self._drive(plant, _EVAL)
        finally:
            iw[IW.n_steps] = n_train
            self._lv_pol[:] = self.p.levels.policy
        return int(iw[IW.steps]), int(iw[IW.term]), float(self.fw[FW.err_sum])


class _Entries:
    """A (begin, step7, step11) triple's compiled entry points, compiled (or loaded from the
    cache) on first use and called directly (no dispatcher type resolution per call)."""

    def __init__(self, begin, step7, step11) -> None:
        self._fns = (begin, step7, step11)
        self._entries = None

    def get(self):
        if self._entries is None:
            _guard_cache()
            i64 = nb.types.int64
            sigs = ((i64, i64), (i64, i64) + (nb.float64,) * 7 + (i64,), (i64, i64) + (nb.float64,) * 11 + (i64,))
            for fn, sig in zip(self._fns, sigs):
                fn.compile(sig)
            self._entries = tuple(fn.overloads[sig].entry_point for fn, sig in zip(self._fns, sigs))
        return self._entries


_GUARDED = []


def _guard_cache() -> None:
    """Drop this module's cached compilations if a module they compile in (kernels.py,
    agent_step.py, the layout, plants/jsbsim.py) changed since they were made (numba would
    not notice: it stamps this file only)."""
    if _GUARDED:
        return
    _GUARDED.append(True)
    from f16rl.plants import jsbsim as plant_module

    guard_cache(train_step7, __name__, (K, S, layout, plant_module))


_TRAIN = _Entries(train_begin, train_step7, train_step11)
_EVAL = _Entries(eval_begin, eval_step7, eval_step11)


def run_episode(p: Problem, agent: SteppedAgent, inp: EpisodeInputs, plant, stats: dict | None = None):
    """plain_loop.run_episode's signature and results, on a plant with :meth:`compiled_io`
    (JSBSim), the agent compiled. ``inp`` names the episode (its numbers are drawn in the
    kernel from the same stream)."""
    from f16rl.learning.problem import run_key

    key = K.episode_key(run_key(inp.seed), inp.episode)
    n, term, ns, acts, st = agent.train_episode(plant, key)
    if stats is not None:
        stats.update(st)
    return n, term, ns, acts
