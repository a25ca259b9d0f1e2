"""Plain-Python agents of the learning core: the same operations in the same order as
:mod:`f16rl.learning.kernels`, on Python floats and lists, so that on the same random
inputs they produce bit-identical Q-tables. They are the readable statement of the update
rules, the yardstick of the kernels' speed, and the agents that learn around a plant the
kernels cannot step (JSBSim, through :mod:`f16rl.learning.plain_loop`).

* :class:`QLambdaAgent`: Watkins Q(lambda) (Eq. 1-2), replacing traces kept in a bounded
  buffer (oldest first, dropped below ``trace_cut``, cut after an exploratory action),
  Eq. 9 visit-dependent alpha and epsilon with ``v(s,a) += e``.
* :class:`SMDPAgent`: Q-learning over options (Eq. 5), no traces.

Eq. 9 is kept multiplicatively: ``A[s][a]`` starts at alpha0 and is multiplied by
``0.5**(e*lambda_alpha)`` whenever ``v(s,a)`` grows by ``e`` (``E[s]`` by
``0.5**((e/n_actions)*lambda_epsilon)``), flushed to 0 below 1e-300, floored when read.
That equals ``alpha0 * 0.5**(v*lambda_alpha)`` up to rounding and needs no ``pow`` per
update: the factors of the eligibilities a trace can have (1, d, d*d, ... with
d = discount*lambda, down to the cut) come from :func:`schedule_tables`.
"""

from __future__ import annotations

import math

import numpy as np

FLUSH_EXPONENT = 1000.0
_DEG2RAD = math.pi / 180.0
_G0 = 9.80665


#: longest schedule table; older traces (decay close to 1) use the closed form
MAX_TABLE = 1024
FLUSH = 1e-300


def schedule_tables(lambda_alpha: float, lambda_epsilon: float, n_actions: int, decay: float,
                    trace_cut: float) -> tuple[list[float], list[float], list[float]]:
    """(eligibility, alpha factor, epsilon factor) for trace ages 0, 1, ...: the age-k
    eligibility is ``decay`` multiplied k times onto 1.0 (what a kept trace holds); the
    table ends at the first age a trace never reaches (below ``trace_cut``)."""
    es = [1.0]
    while len(es) < MAX_TABLE:
        ne = es[-1] * decay
        if not ne >= trace_cut:
            break
        es.append(ne)
    fa = [0.5 ** (e * lambda_alpha) for e in es]
    fe = [0.5 ** ((e / n_actions) * lambda_epsilon) for e in es]
    return es, fa, fe


def schedule(base: float, floor: float, visits: float, lam: float) -> float:
    """Eq. 9 ``base * 0.5**(visits*lam)``, flushed to 0 before going subnormal, floored."""
    e = visits * lam
    val = 0.0
    if e < FLUSH_EXPONENT:
        val = base * 0.5 ** e
        if val < 1e-300:
            val = 0.0
    return floor if val < floor else val


def crash_value(max_err: float, discount: float, remaining: int) -> float:
    """Value of the state an envelope exit leaves when the termination penalty is on: the
    discounted return of ``remaining`` more steps at the maximum error (Eq. 10 counts the
    steps not flown at the maximum error), -max_err * (1 + g + ... + g**(remaining-1))."""
    if remaining <= 0:
        return 0.0
    if discount == 1.0:
        return -max_err * remaining
    return -max_err * (1.0 - math.pow(discount, float(remaining))) / (1.0 - discount)


class _TabularAgent:
    def __init__(self, n_states: int, n_actions: int, alpha0: float, alpha_min: float, lambda_alpha: float,
                 eps0: float, eps_min: float, lambda_epsilon: float, discount: float):
        self.n_actions = n_actions
        self.Q = [[0.0] * n_actions for _ in range(n_states)]  # optimistic: all rewards are < 0
        self.V = [[0.0] * n_actions for _ in range(n_states)]
        self.Vs = [0.0] * n_states
        self.N = [[0] * n_actions for _ in range(n_states)]
        self.alpha0, self.alpha_min, self.lambda_alpha = alpha0, alpha_min, lambda_alpha
        self.eps0, self.eps_min, self.lambda_epsilon = eps0, eps_min, lambda_epsilon
        self.discount = discount
        self.A = [[alpha0] * n_actions for _ in range(n_states)]  # Eq. 9 alpha before the floor
        self.E = [eps0] * n_states  # Eq. 9 epsilon before the floor
        self._set_tables(0.0, 1.0)  # SMDP: every update has e = 1 (age 0 only)

    def _set_tables(self, decay: float, trace_cut: float) -> None:
        _, self.fa, self.fe = schedule_tables(self.lambda_alpha, self.lambda_epsilon, self.n_actions, decay, trace_cut)

    def _grow(self, s: int, a: int, e: float, k: int) -> None:
        """v(s,a) and v(s) grew by eligibility e of trace age k: update the tables."""
        if k < len(self.fa):
            fa, fe = self.fa[k], self.fe[k]
        else:
            fa, fe = 0.5 ** (e * self.lambda_alpha), 0.5 ** ((e / self.n_actions) * self.lambda_epsilon)
        av = self.A[s][a] * fa
        self.A[s][a] = 0.0 if av < FLUSH else av
        ev = self.E[s] * fe
        self.E[s] = 0.0 if ev < FLUSH else ev

    def greedy(self, s: int) -> int:
        row = self.Q[s]
        best, bv = 0, row[0]
        for a in range(1, self.n_actions):
            if row[a] > bv:
                best, bv = a, row[a]
        return best

    def select(self, s: int, u_explore: float, u_action: float) -> tuple[int, bool]:
        """epsilon-greedy with epsilon from v(s) = mean visits over actions."""
        eps = self.E[s]
        if eps < self.eps_min:
            eps = self.eps_min
        if u_explore < eps:
            return min(int(u_action * self.n_actions), self.n_actions - 1), True
        return self.greedy(s), False

    def alpha(self, s: int, a: int) -> float:
        av = self.A[s][a]
        return self.alpha_min if av < self.alpha_min else av

    def epsilon(self, s: int) -> float:
        ev = self.E[s]
        return self.eps_min if ev < self.eps_min else ev

    def set_tables(self, t) -> None:
        """Take over a :class:`f16rl.learning.kernels.Tables` (Q, visits, schedules)."""
        self.Q, self.V, self.Vs = t.Q.tolist(), t.V.tolist(), t.Vs.tolist()
        self.N, self.A, self.E = t.N.tolist(), t.A.tolist(), t.E.tolist()

    def tables(self):
        """The agent's tables as a :class:`f16rl.learning.kernels.Tables` (copies)."""
        from f16rl.learning.kernels import Tables

        return Tables(np.array(self.Q), np.array(self.V), np.array(self.Vs), np.array(self.N, dtype=np.int64),
                      np.array(self.A), np.array(self.E))

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        return np.array(self.Q), np.array(self.V), np.array(self.Vs), np.array(self.N, dtype=np.int64)

    def schedule_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """(A, E): the alpha and epsilon tables before their floors."""
        return np.array(self.A), np.array(self.E)


class QLambdaAgent(_TabularAgent):
    def __init__(self, n_states: int, n_actions: int, *, trace_lambda: float = 0.9, trace_cut: float = 0.01,
                 trace_capacity: int = 64, **kw):
        super().__init__(n_states, n_actions, **kw)
        self.trace_lambda, self.trace_cut, self.trace_capacity = trace_lambda, trace_cut, trace_capacity
        self.traces: list[list] = []  # [state, action, eligibility, age], oldest first
        self._set_tables(self.discount * trace_lambda, trace_cut)

    def reset_traces(self) -> None:
        self.traces = []

    def update(self, s: int, a: int, r: float, s2: int, a2: int, terminal: bool,
               terminal_value: float | None = None) -> float:
        """One Watkins Q(lambda) step for (s, a, r, s', a'); returns the TD error. A terminal
        s' bootstraps ``terminal_value`` (None: nothing, the target is r)."""
        Q = self.Q
        a_star = self.greedy(s2)
        if Q[s2][a2] == Q[s2][a_star]:
            a_star = a2
        if not terminal:
            target = r + self.discount * Q[s2][a_star]
        elif terminal_value is not None:
            target = r + self.discount * terminal_value
        else:
            target = r
        delta = target - Q[s][a]
        tr = [t for t in self.traces if t[0] != s]  # replacing: e(s, .) <- 0, e(s, a) <- 1
        if len(tr) == self.trace_capacity:
            tr.pop(0)
        tr.append([s, a, 1.0, 0])
        self.N[s][a] += 1
        decay = self.discount * self.trace_lambda if (a2 == a_star and not terminal) else 0.0
        kept = []
        for si, ai, ei, ki in tr:
            alpha = self.alpha(si, ai)
            Q[si][ai] += alpha * delta * ei
            self.V[si][ai] += ei
            self.Vs[si] += ei
            self._grow(si, ai, ei, ki)
            ne = ei * decay
            if ne >= self.trace_cut:
                kept.append([si, ai, ne, ki + 1])
        self.traces = kept
        return delta


class SMDPAgent(_TabularAgent):
    def update(self, s: int, o: int, ret: float, disc_tau: float, s2: int, terminal: bool,
               terminal_value: float | None = None) -> float:
        """Eq. 5 after an option from s ran tau steps with discounted return ``ret``;
        ``disc_tau = discount**tau``; a terminal s' bootstraps ``terminal_value`` (None: 0)."""
        if not terminal:
            target = ret + disc_tau * self.Q[s2][self.greedy(s2)]
        elif terminal_value is not None:
            target = ret + disc_tau * terminal_value
        else:
            target = ret
        delta = target - self.Q[s][o]
        self.Q[s][o] += self.alpha(s, o) * delta
        self.V[s][o] += 1.0
        self.Vs[s] += 1.0
        self.N[s][o] += 1
        self._grow(s, o, 1.0, 0)
        return delta
