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
The helpers of :mod:`f16rl.learning.kernels` (binning, argmax, epsilon-greedy, the random
stream, the crash value, the classical law) are called, not copied; the Q(lambda) and SMDP
updates are written out in the step as the kernels write them in their episode loop.

Why one call with two arrays: a numba call from Python costs ~30 ns per argument (an
array more), so the agent's tables, traces and episode state live in one float and one int
workspace (``fw``, ``iw``; the tables a learner sees are views into them) and the call
passes only those and the JSBSim reads; the compiled entry point is called directly,
skipping the dispatcher's type resolution (measured ~2x cheaper per call).

Cached on disk, with a guard: numba keys a cache on the defining file only, and this module
inlines helpers of kernels.py and plants/jsbsim.py, so before the first compile its cached
entries are dropped when those two files' text changed (:func:`_guard_cache`).
"""

from __future__ import annotations

import hashlib
import inspect
from pathlib import Path

import numba as nb
import numpy as np
from numba.extending import intrinsic

from f16rl.errors import PlantError
from f16rl.learning import kernels as K
from f16rl.learning.problem import EpisodeInputs, Problem
from f16rl.plants.jsbsim import N_CONST, jsbsim_inputs, jsbsim_state
from f16rl.plants.jsbsim import f64_ptr as _f64_ptr

# --- the float workspace's header ------------------------------------------------------
F_RET, F_TD, F_OPT_RET, F_DISC_K, F_ERR, F_LAG, F_VH, F_REF_DOMAIN, F_ERR_SUM = 0, 1, 2, 3, 4, 5, 6, 7, 8
F_X = 9  # 9 states
F_INTEG = F_X + 9  # 3 classical integrators
F_PC = F_INTEG + 3  # the plant's stepping constants
F_HY = F_PC + N_CONST  # hyper-parameters, kernels.HY_* layout
F_HEAD = F_HY + K.N_HYPER
# --- the int workspace's header ---------------------------------------------------------
(I_KIND, I_OPTIONS, I_HYBRID, I_NSTEPS, I_HOLD, I_T, I_D, I_A, I_S, I_S0, I_K, I_NTR, I_NEXPL, I_SAMPLES,
 I_STEPS, I_TERM, I_CACT, I_NA, I_NS, I_KEY, I_GD, I_NTAB, I_CAP, I_NF, I_NI) = range(25)
# offsets of the regions (float ones, then int ones)
(O_Q, O_V, O_VS, O_A, O_E, O_TE, O_TABA, O_TABE, O_ACT, O_LVE, O_LVV, O_LVB, O_FLE, O_AMPS, O_CL, O_REF,
 O_N, O_GUESS, O_TPOS, O_TS, O_TA, O_TK, O_LVNE, O_LVPOL, O_LVTMAX, O_FLNE, O_FLNB, O_HOLD, O_CLACT, O_ACTS,
 O_FLPOL, O_READ) = range(25, 57)
I_HEAD = 57
#: what a step call returns as its status
ST_GO, ST_DONE, ST_CHECK, ST_BAD = 0, 1, 2, 3
_MB = K.MAX_BINS

_jit = nb.njit(cache=True, fastmath=False, nogil=True)


@intrinsic
def _i64_ptr(typingctx, addr):
    """An int64 pointer from an integer address (the plant's f64_ptr for the int workspace)."""
    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], context.get_value_type(nb.types.CPointer(nb.types.int64)))
    return nb.types.CPointer(nb.types.int64)(addr), codegen


# Views of the workspaces as arrays made from an address: a slice (with its bounds
# normalised) and a reshape cost ~15 ns each, and a step takes about twenty of them
# (measured: the views were 200 of a step's 470 ns on top of the call)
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
def _views(fw, iw):
    n_s = iw[I_NS]
    n_a = iw[I_NA]
    cap = iw[I_CAP]
    n_tab = iw[I_NTAB]
    Q = _fv2(fw, iw[O_Q], n_s, n_a)
    V = _fv(fw, iw[O_V], n_s * n_a)
    Vs = _fv(fw, iw[O_VS], n_s)
    A = _fv(fw, iw[O_A], n_s * n_a)
    E = _fv(fw, iw[O_E], n_s)
    te = _fv(fw, iw[O_TE], cap)
    tab_a = _fv(fw, iw[O_TABA], n_tab)
    tab_e = _fv(fw, iw[O_TABE], n_tab)
    N = _iv(iw, iw[O_N], n_s * n_a)
    guess = _iv(iw, iw[O_GUESS], n_s)
    tpos = _iv(iw, iw[O_TPOS], n_s)
    ts = _iv(iw, iw[O_TS], cap)
    ta = _iv(iw, iw[O_TA], cap)
    tk = _iv(iw, iw[O_TK], cap)
    return Q, V, Vs, A, E, te, tab_a, tab_e, N, guess, tpos, ts, ta, tk


@_jit
def _observe(fw, iw, ref, x):
    """plain_loop's observe: (learner state, tracking error) for reference ``ref``."""
    kind = iw[I_KIND]
    if kind == 3:
        fle = _fv2(fw, iw[O_FLE], 3, _MB)
        o = iw[O_FLNE]
        nb_ = iw[O_FLNB]
        err = ref - x[0]
        s = ((K.bin_row(err, fle, 0, iw[o]) * iw[nb_ + 1] + K.bin_row(x[4], fle, 1, iw[o + 1])) * iw[nb_ + 2]
             + K.bin_row(x[5], fle, 2, iw[o + 2]))
        return s, err
    lve = _fv2(fw, iw[O_LVE], 3, _MB)
    err = ref - x[K.level_var_in(kind)]
    return K.bin_row(err, lve, kind, iw[iw[O_LVNE] + kind]), err


@_jit
def _select(fw, iw, Q, E, guess, s):
    """The plain agents' select: epsilon-greedy on decision iw[I_D] (then counted)."""
    key = np.uint64(iw[I_KEY])
    d = iw[I_D]
    iw[I_D] = d + 1
    return K.eps_greedy(E[s], fw[F_HY + K.HY_EPS_MIN], key, d, iw[I_NA],
                        K.argmax_guess(Q, s, iw[I_NA], guess))


@_jit
def _classical(fw, iw, lv, e, x):
    """Level lv's classical loop on error e (plain_loop.classical_command); integrator advances."""
    cl = _fv2(fw, iw[O_CL], 3, K.N_CL_PAR)
    u, i_new = K.classical_law(e, fw[F_INTEG + lv], x[int(cl[lv, K.CL_DAMPING])], cl[lv, K.CL_KP],
                               cl[lv, K.CL_KI], cl[lv, K.CL_KD], cl[lv, K.CL_LIMIT], cl[lv, K.CL_I_LIMIT],
                               cl[lv, K.CL_DT])
    fw[F_INTEG + lv] = i_new
    return u


@_jit
def _cascade(fw, iw, cmd, top, x, t, pol_off):
    """plain_loop._cascade: the frozen greedy levels top .. 0 from command ``cmd`` (their
    options held as there); the elevator command. Policies from iw[pol_off:] (3 x MAX_BINS)."""
    options = iw[I_OPTIONS] != 0
    hybrid = iw[I_HYBRID] != 0
    lve = _fv2(fw, iw[O_LVE], 3, _MB)
    o_lvv = iw[O_LVV]
    o_hold = iw[O_HOLD]
    n_steps = iw[I_NSTEPS]
    for lv in range(top, -1, -1):
        e = cmd - x[K.level_var_in(lv)]
        ls = K.bin_row(e, lve, lv, iw[iw[O_LVNE] + lv])
        h = o_hold + 4 * lv
        decide = True
        c_act = iw[iw[O_CLACT] + lv] if hybrid else -1
        if options and iw[h] == 1:
            decide = (ls != iw[h + 1] or (iw[iw[O_LVTMAX] + lv] > 0 and iw[h + 3] >= iw[iw[O_LVTMAX] + lv])
                      or (iw[h + 2] != c_act
                          and abs(x[K.level_var_out(lv)] - fw[o_lvv + lv * _MB + iw[h + 2]])
                          <= fw[iw[O_LVB] + lv]))
        if decide:
            iw[h] = 1
            iw[h + 1] = ls
            iw[h + 2] = iw[pol_off + lv * _MB + ls]
            iw[h + 3] = 0
        iw[h + 3] += 1
        if t >= 0:
            iw[iw[O_ACTS] + lv * n_steps + t] = iw[h + 2]
        if hybrid:
            u = _classical(fw, iw, lv, e, x)
            cmd = u if iw[h + 2] == c_act else fw[o_lvv + lv * _MB + iw[h + 2]]
        else:
            cmd = fw[o_lvv + lv * _MB + iw[h + 2]]
    return cmd


@_jit
def _inputs(fw, iw, cmd, x):
    """Velocity hold and the plant's input arithmetic for elevator command ``cmd``:
    (throttle norm, elevator norm, status)."""
    u0 = -fw[F_VH] * x[2]
    lag, thr, el, ok = jsbsim_inputs(_fv(fw, F_PC, N_CONST), fw[F_LAG], u0, cmd)
    if not ok:
        return u0, cmd, ST_BAD
    fw[F_LAG] = lag
    return thr, el, ST_GO


@_jit
def _train_command(fw, iw, x):
    """The command of training step iw[I_T] (plain_loop.run_episode before the plant step)."""
    kind = iw[I_KIND]
    t = iw[I_T]
    a = iw[I_A]
    row = 0 if kind == 3 else kind
    iw[iw[O_ACTS] + row * iw[I_NSTEPS] + t] = a
    if iw[I_HYBRID] != 0:
        u_cl = _classical(fw, iw, kind, fw[F_ERR], x)
        cmd = u_cl if a == iw[I_CACT] else fw[iw[O_ACT] + a]
    else:
        cmd = fw[iw[O_ACT] + a]
    if kind != 3:
        cmd = _cascade(fw, iw, cmd, kind - 1, x, t, iw[O_LVPOL])
    return _inputs(fw, iw, cmd, x)


@_jit
def _workspaces(fp, ip):
    """The two workspaces from their addresses, as arrays without a reference count (an
    array argument from Python costs a meminfo allocation per call; these cost nothing)."""
    head = nb.carray(_i64_ptr(ip), I_HEAD)
    return nb.carray(_f64_ptr(fp), head[I_NF]), nb.carray(_i64_ptr(ip), head[I_NI])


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
def _train_begin(fw, iw):
    """Start a training episode (the plant just reset to trim, its stepping constants in
    fw, the episode's key in iw[I_KEY]): amplitudes, first observation and decision, the
    first step's inputs. Returns (throttle norm, elevator norm, status)."""
    Q, V, Vs, A, E, te, tab_a, tab_e, N, guess, tpos, ts, ta, tk = _views(fw, iw)
    key = np.uint64(iw[I_KEY])
    o = iw[O_AMPS]
    hold_n = iw[I_HOLD]
    for j in range(iw[I_NSTEPS] // hold_n + 1):
        fw[o + j] = fw[F_REF_DOMAIN] * (2.0 * K.uniform(key, K.AMP_COUNTER + j) - 1.0)
    x = _fv(fw, F_X, 9)
    for i in range(9):
        x[i] = 0.0
    for i in range(3):
        fw[F_INTEG + i] = 0.0
    for i in range(12):
        iw[iw[O_HOLD] + i] = 0
    fw[F_LAG] = fw[F_PC + 5]  # the engine lag starts at the trim thrust
    s, err = _observe(fw, iw, fw[o], x)
    fw[F_ERR] = err
    iw[I_D] = 0
    a, expl = _select(fw, iw, Q, E, guess, s)
    iw[I_S] = s
    iw[I_A] = a
    iw[I_NEXPL] = 1 if expl else 0
    iw[I_NTR] = 0
    iw[I_SAMPLES] = 0
    iw[I_STEPS] = 0
    iw[I_TERM] = 0
    iw[I_T] = 0
    iw[I_S0] = s
    iw[I_K] = 0
    fw[F_RET] = 0.0
    fw[F_TD] = 0.0
    fw[F_OPT_RET] = 0.0
    fw[F_DISC_K] = 1.0
    return _train_command(fw, iw, x)


@_jit
def _train_step(fw, iw, h, th, vt, al, q, uu, ww, udot, wdot, nz, de, term_in):
    """After the plant's run(): the reads (READS order) to the state, the agent's step
    (observe, reward, update, next decision), the next step's inputs. ``term_in`` -1: the
    plant's quick envelope test decides (ST_CHECK with the state's sum when it fails: call
    again with the plant's termination). Returns (throttle norm, elevator norm, status)."""
    x = _fv(fw, F_X, 9)
    ok = jsbsim_state(_fv(fw, F_PC, N_CONST), x, fw[F_LAG], h, th, vt, al, q, uu, ww, udot, wdot, nz, de,
                      iw[I_GD] != 0)
    if term_in < 0 and not ok:
        xs = 0.0
        for i in range(9):
            xs += x[i]
        return xs, 0.0, ST_CHECK
    term = term_in if term_in > 0 else 0
    Q, V, Vs, A, E, te, tab_a, tab_e, N, guess, tpos, ts, ta, tk = _views(fw, iw)
    kind = iw[I_KIND]
    n_steps = iw[I_NSTEPS]
    n_a = iw[I_NA]
    discount = fw[F_HY + K.HY_DISCOUNT]
    max_err = fw[F_HY + K.HY_MAX_ERR]
    penalty = fw[F_HY + K.HY_TERM_PENALTY] != 0.0
    steps = iw[I_T] + 1
    iw[I_STEPS] = steps
    iw[I_TERM] = term
    s2, err = _observe(fw, iw, fw[iw[O_AMPS] + steps // iw[I_HOLD]], x)
    fw[F_ERR] = err
    r = -abs(err)
    terminal = term != 0
    if terminal and not abs(err) < np.inf:
        r = -max_err
    fw[F_RET] += r
    a = iw[I_A]
    done = False
    if iw[I_OPTIONS] == 0:
        a2, expl = _select(fw, iw, Q, E, guess, s2)
        # --- Watkins Q(lambda), replacing traces (kernels.train_episode's update, written out) ---
        s = iw[I_S]
        Qf = _fv(fw, iw[O_Q], Q.size)
        q2 = s2 * n_a
        a_star = K.argmax_guess(Q, s2, n_a, guess)
        if Qf[q2 + a2] == Qf[q2 + a_star]:
            a_star = a2
        target = r
        if not terminal:
            target = r + discount * Qf[q2 + a_star]
        elif penalty:
            target = r + discount * K.crash_value(max_err, discount, n_steps - steps)
        qi = s * n_a + a
        delta = target - Qf[qi]
        n_tr = iw[I_NTR]
        cap = iw[I_CAP]
        i = tpos[s]
        if i >= 0:  # s's old trace is replaced: the last one takes its place
            n_tr -= 1
            if i != n_tr:
                ts[i] = ts[n_tr]
                ta[i] = ta[n_tr]
                te[i] = te[n_tr]
                tk[i] = tk[n_tr]
                tpos[ts[i]] = i
            tpos[s] = -1
        if n_tr == cap:  # full: drop the oldest (largest age)
            io = 0
            for i in range(1, n_tr):
                if tk[i] > tk[io]:
                    io = i
            tpos[ts[io]] = -1
            n_tr -= 1
            if io != n_tr:
                ts[io] = ts[n_tr]
                ta[io] = ta[n_tr]
                te[io] = te[n_tr]
                tk[io] = tk[n_tr]
                tpos[ts[io]] = io
        N[qi] += 1
        decay = 0.0
        if a2 == a_star and not terminal:
            decay = discount * fw[F_HY + K.HY_TRACE_LAMBDA]
        cut = fw[F_HY + K.HY_TRACE_CUT]
        a_floor = fw[F_HY + K.HY_ALPHA_MIN]
        lam_a = fw[F_HY + K.HY_LAM_ALPHA]
        lam_e = fw[F_HY + K.HY_LAM_EPS]
        n_tab = iw[I_NTAB]
        if n_tab > 0:
            fa0 = tab_a[0]
            fe0 = tab_e[0]
        else:
            fa0 = 0.5 ** (1.0 * lam_a)
            fe0 = 0.5 ** ((1.0 / n_a) * lam_e)
        av = A[qi]
        alpha = av
        if alpha < a_floor:
            alpha = a_floor
        Qf[qi] += alpha * delta
        V[qi] += 1.0
        Vs[s] += 1.0
        av *= fa0
        if av < 1e-300:
            av = 0.0
        A[qi] = av
        ev = E[s] * fe0
        if ev < 1e-300:
            ev = 0.0
        E[s] = ev
        w = 0
        for i in range(n_tr):
            si = ts[i]
            ai = ta[i]
            ei = te[i]
            ki = tk[i]
            qj = si * n_a + ai
            av = A[qj]
            alpha = av
            if alpha < a_floor:
                alpha = a_floor
            Qf[qj] += alpha * delta * ei
            V[qj] += ei
            Vs[si] += ei
            if ki < n_tab:
                fa = tab_a[ki]
                fe = tab_e[ki]
            else:
                fa = 0.5 ** (ei * lam_a)
                fe = 0.5 ** ((ei / n_a) * lam_e)
            av *= fa
            if av < 1e-300:
                av = 0.0
            A[qj] = av
            ev = E[si] * fe
            if ev < 1e-300:
                ev = 0.0
            E[si] = ev
            ne = ei * decay
            if ne >= cut:
                ts[w] = si
                ta[w] = ai
                te[w] = ne
                tk[w] = ki + 1
                tpos[si] = w
                w += 1
            else:
                tpos[si] = -1
        n_tr = w
        if decay >= cut:
            ts[n_tr] = s
            ta[n_tr] = a
            te[n_tr] = decay
            tk[n_tr] = 1
            tpos[s] = n_tr
            n_tr += 1
        iw[I_NTR] = n_tr
        fw[F_TD] += abs(delta)
        iw[I_SAMPLES] += 1
        if terminal or steps == n_steps:
            done = True
        else:
            if expl:
                iw[I_NEXPL] += 1
            iw[I_S] = s2
            iw[I_A] = a2
    else:
        fw[F_OPT_RET] += fw[F_DISC_K] * r
        fw[F_DISC_K] *= discount
        iw[I_K] += 1
        k = iw[I_K]
        max_steps = int(fw[F_HY + K.HY_MAX_STEPS])
        lv_var = x[K.level_var_out(kind)] if kind != 3 else x[8]
        c_act = iw[I_CACT]
        if (terminal or steps == n_steps or s2 != iw[I_S0] or (max_steps > 0 and k >= max_steps)
                or (a != c_act and abs(lv_var - fw[iw[O_ACT] + a]) <= fw[F_HY + K.HY_BOUND])):
            # --- Eq. 5, the SMDP update of the option that ended (kernels' smdp_update) ---
            s0 = iw[I_S0]
            disc_tau = fw[F_DISC_K]
            target = fw[F_OPT_RET]
            if not terminal:
                target = target + disc_tau * Q[s2, K.argmax_guess(Q, s2, n_a, guess)]
            elif penalty:
                target = target + disc_tau * K.crash_value(max_err, discount, n_steps - steps)
            qi = s0 * n_a + a
            Qf = _fv(fw, iw[O_Q], Q.size)
            delta = target - Qf[qi]
            av = A[qi]
            alpha = av
            if alpha < fw[F_HY + K.HY_ALPHA_MIN]:
                alpha = fw[F_HY + K.HY_ALPHA_MIN]
            Qf[qi] += alpha * delta
            V[qi] += 1.0
            Vs[s0] += 1.0
            N[qi] += 1
            av *= tab_a[0]
            if av < 1e-300:
                av = 0.0
            A[qi] = av
            ev = E[s0] * tab_e[0]
            if ev < 1e-300:
                ev = 0.0
            E[s0] = ev
            fw[F_TD] += abs(delta)
            iw[I_SAMPLES] += 1
            if terminal or steps == n_steps:
                done = True
            else:
                a2, expl = _select(fw, iw, Q, E, guess, s2)
                iw[I_A] = a2
                if expl:
                    iw[I_NEXPL] += 1
                iw[I_S0] = s2
                fw[F_OPT_RET] = 0.0
                fw[F_DISC_K] = 1.0
                iw[I_K] = 0
    if done:
        for i in range(iw[I_NTR]):  # leave tpos all -1 for the next episode
            tpos[ts[i]] = -1
        iw[I_NTR] = 0
        return 0.0, 0.0, ST_DONE
    iw[I_T] = steps
    return _train_command(fw, iw, x)


@_jit
def _eval_begin(fw, iw):
    """Start a greedy flight of reference fw[O_REF:] (length iw[I_NSTEPS] + 1): the
    policies in iw[O_LVPOL] (levels) and iw[O_FLPOL] (flat). Returns the first inputs."""
    x = _fv(fw, F_X, 9)
    for i in range(9):
        x[i] = 0.0
    for i in range(3):
        fw[F_INTEG + i] = 0.0
    for i in range(12):
        iw[iw[O_HOLD] + i] = 0
    fw[F_LAG] = fw[F_PC + 5]
    fw[F_ERR_SUM] = 0.0
    iw[I_T] = 0
    iw[I_STEPS] = 0
    iw[I_TERM] = 0
    return _eval_command(fw, iw, x)


@_jit
def _eval_command(fw, iw, x):
    kind = iw[I_KIND]
    t = iw[I_T]
    ref = fw[iw[O_REF] + t]
    if kind == 3:
        s, _ = _observe(fw, iw, ref, x)
        iw[iw[O_READ] + s] = 1
        cmd = fw[iw[O_ACT] + iw[iw[O_FLPOL] + s]]
    else:
        # the top level's state now: its policy is read here or (an option held) not at all,
        # so the marks are a superset of the states whose policy the flight read
        ls = K.bin_row(ref - x[K.level_var_in(kind)], _fv2(fw, iw[O_LVE], 3, _MB), kind, iw[iw[O_LVNE] + kind])
        iw[iw[O_READ] + ls] = 1
        cmd = _cascade(fw, iw, ref, kind, x, -1, iw[O_LVPOL])
    return _inputs(fw, iw, cmd, x)


@_jit
def _eval_step(fw, iw, h, th, vt, al, q, uu, ww, udot, wdot, nz, de, term_in):
    """plain_loop.eval_episode's step after run() (arguments and return as train_step)."""
    x = _fv(fw, F_X, 9)
    ok = jsbsim_state(_fv(fw, F_PC, N_CONST), x, fw[F_LAG], h, th, vt, al, q, uu, ww, udot, wdot, nz, de,
                      iw[I_GD] != 0)
    if term_in < 0 and not ok:
        xs = 0.0
        for i in range(9):
            xs += x[i]
        return xs, 0.0, ST_CHECK
    term = term_in if term_in > 0 else 0
    steps = iw[I_T] + 1
    iw[I_STEPS] = steps
    iw[I_TERM] = term
    if term != 0:
        return 0.0, 0.0, ST_DONE
    kind = iw[I_KIND]
    var = 0 if kind == 3 else K.level_var_in(kind)
    fw[F_ERR_SUM] += abs(fw[iw[O_REF] + steps] - x[var])
    if steps == iw[I_NSTEPS]:
        return 0.0, 0.0, ST_DONE
    iw[I_T] = steps
    return _eval_command(fw, iw, x)


class SteppedAgent:
    """A problem's agent in a compiled workspace: the tables (live views ``Q``, ``tables()``),
    the traces and the episode state. Drop-in for the plain agents of
    :func:`f16rl.learning.plain_loop.make_agent` where the learner needs one
    (``Q``, ``n_actions``, ``tables()``)."""

    def __init__(self, p: Problem, tables: K.Tables | None = None, max_ref_steps: int = 0) -> None:
        n_s, n_a, cap = p.n_states, p.n_actions, p.trace_capacity
        n_tab = p.spec.tab.shape[1]
        n_ref = max(p.n_steps, int(max_ref_steps)) + 1
        f_sizes = [n_s * n_a, n_s * n_a, n_s, n_s * n_a, n_s, cap, n_tab, n_tab, n_a, 3 * _MB, 3 * _MB, 3, 3 * _MB,
                   p.n_segments, 3 * K.N_CL_PAR, n_ref]
        i_sizes = [n_s * n_a, n_s, n_s, cap, cap, cap, 3, 3 * _MB, 3, 3, 3, 12, 3, 3 * n_ref, n_s, max(n_s, _MB)]
        f_off, i_off = [F_HEAD], [I_HEAD]
        for n in f_sizes:
            f_off.append(f_off[-1] + n)
        for n in i_sizes:
            i_off.append(i_off[-1] + n)
        self.fw = fw = np.zeros(f_off[-1])
        self.iw = iw = np.zeros(i_off[-1], dtype=np.int64)
        iw[O_Q:O_Q + len(f_sizes)] = f_off[:-1]
        iw[O_N:O_N + len(i_sizes)] = i_off[:-1]
        self.p = p
        self.n_actions = n_a
        self.n_steps = p.n_steps

        def fv(o, n):
            return fw[iw[o]:iw[o] + n]

        def iv(o, n):
            return iw[iw[o]:iw[o] + n]

        self.Q = fv(O_Q, n_s * n_a).reshape(n_s, n_a)
        self._V = fv(O_V, n_s * n_a).reshape(n_s, n_a)
        self._Vs = fv(O_VS, n_s)
        self._A = fv(O_A, n_s * n_a).reshape(n_s, n_a)
        self._E = fv(O_E, n_s)
        self._N = iv(O_N, n_s * n_a).reshape(n_s, n_a)
        fv(O_TABA, n_tab)[:] = p.spec.tab[K.TAB_ALPHA]
        fv(O_TABE, n_tab)[:] = p.spec.tab[K.TAB_EPS]
        fv(O_ACT, n_a)[: p.act_vals.size] = p.act_vals  # hybrid: the last action (the loop) has no value
        fv(O_LVE, 3 * _MB)[:] = p.levels.edges.reshape(-1)
        fv(O_LVV, 3 * _MB)[:] = p.levels.values.reshape(-1)
        fv(O_LVB, 3)[:] = p.levels.bound
        fv(O_FLE, 3 * _MB)[:] = p.flat.edges.reshape(-1)
        fv(O_CL, 3 * K.N_CL_PAR)[:] = p.classical.par.reshape(-1)
        self._ref = fv(O_REF, n_ref)
        iv(O_TPOS, n_s)[:] = -1
        iv(O_LVNE, 3)[:] = p.levels.n_edges
        self._lv_pol = iv(O_LVPOL, 3 * _MB).reshape(3, _MB)
        self._lv_pol[:] = p.levels.policy
        iv(O_LVTMAX, 3)[:] = p.levels.max_steps
        iv(O_FLNE, 3)[:] = p.flat.n_edges
        iv(O_FLNB, 3)[:] = p.flat.n_bins
        iv(O_CLACT, 3)[:] = p.classical.action
        self._fl_pol = iv(O_FLPOL, n_s)
        self._acts = iv(O_ACTS, 3 * n_ref)
        #: after eval_episode: 1 where the flight's top level was (a superset of the states whose
        #: policy it read: PlantEvaluator flies a signal again only if the policy changed there)
        self.read = iv(O_READ, n_s)
        fw[F_HY:F_HY + K.N_HYPER] = p.hyper
        fw[F_VH] = p.plant.par[K.PP_VH_GAIN]
        fw[F_REF_DOMAIN] = p.ref_domain
        iw[I_KIND], iw[I_OPTIONS], iw[I_HYBRID] = p.kind, int(p.options), int(p.hybrid)
        iw[I_NSTEPS], iw[I_HOLD], iw[I_NA], iw[I_NS] = p.n_steps, p.hold_steps, n_a, n_s
        iw[I_CACT] = int(p.classical.action[p.kind]) if p.hybrid and p.kind != 3 else -1
        iw[I_GD] = int(p.hybrid)  # only a classical loop's damping (gamma_dot) reads alpha_dot
        iw[I_NTAB], iw[I_CAP], iw[I_NF], iw[I_NI] = n_tab, cap, fw.size, iw.size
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

    def tables(self) -> K.Tables:
        return K.Tables(self.Q.copy(), self._V.copy(), self._Vs.copy(), self._N.copy(), self._A.copy(),
                        self._E.copy())

    # -- episodes ------------------------------------------------------------------------
    def _drive(self, plant, entries: _Entries) -> None:
        fw, iw = self.fw, self.iw
        fp, ip = self._ptrs
        fw[F_PC:F_PC + N_CONST] = plant.stepping_constants
        io = plant.compiled_io()
        run, set_t, set_e, check = io.run, io.set_throttle, io.set_elevator, io.check
        r_h, r_th, r_vt, r_al, r_q, r_u, r_w, r_ud, r_wd, r_nz, r_de = io.reads
        begin, step7, step11 = entries.get()
        thr, el, st = begin(fp, ip)
        if iw[I_GD]:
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
        plant.adopt(fw[F_X:F_X + 9].tolist(), fw[F_LAG], iw[I_TERM])

    def train_episode(self, plant, key: np.uint64) -> tuple[int, int, int, np.ndarray, dict]:
        """One training episode on ``plant`` (reset here) with random stream ``key``:
        (steps, termination, samples, actions (levels, steps), stats) as
        plain_loop.run_episode returns them."""
        plant.reset()
        self.iw[I_KEY] = np.array([key], dtype=np.uint64).view(np.int64)[0]
        self._drive(plant, _TRAIN)
        fw, iw = self.fw, self.iw
        n = int(iw[I_STEPS])
        acts = self._acts[: self.p.n_levels * self.n_steps].reshape(self.p.n_levels, self.n_steps)[:, :n]
        stats = dict(explorations=int(iw[I_NEXPL]), episode_return=float(fw[F_RET]), td_abs=float(fw[F_TD]))
        return n, int(iw[I_TERM]), int(iw[I_SAMPLES]), acts, stats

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
        n_train = int(iw[I_NSTEPS])
        iw[I_NSTEPS] = n
        try:
            self._drive(plant, _EVAL)
        finally:
            iw[I_NSTEPS] = n_train
            self._lv_pol[:] = self.p.levels.policy
        return int(iw[I_STEPS]), int(iw[I_TERM]), float(self.fw[F_ERR_SUM])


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
    """Drop this module's cached compilations if kernels.py or plants/jsbsim.py changed
    since they were made (numba would not notice: it stamps this file only)."""
    if _GUARDED:
        return
    _GUARDED.append(True)
    from f16rl.plants import jsbsim as plant_module

    digest = hashlib.sha256()
    for mod in (K, plant_module):
        digest.update(inspect.getsource(mod).encode())
    try:
        cache_dir = Path(train_step7._cache._cache_path)
        stamp = cache_dir / f"{__name__.rsplit('.', 1)[-1]}.helpers.sha256"
        if stamp.exists() and stamp.read_text() == digest.hexdigest():
            return
        for f in cache_dir.glob(f"{__name__.rsplit('.', 1)[-1]}.*.nb[ic]"):
            f.unlink()
        cache_dir.mkdir(parents=True, exist_ok=True)
        stamp.write_text(digest.hexdigest())
    except (AttributeError, OSError):  # no usable cache directory: numba compiles in memory
        pass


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
