"""Plain-Python reference of the learning core: the same operations in the same order as
:mod:`f16rl.learning.kernels`, on Python floats and lists, so that on the same random
inputs it produces bit-identical Q-tables. It is the readable statement of the update
rules and the yardstick of the kernels' speed; nothing trains with it.

* :class:`QLambdaAgent`: Watkins Q(lambda) (Eq. 1-2), replacing traces kept in a bounded
  buffer (oldest first, dropped below ``trace_cut``, cut after an exploratory action),
  Eq. 9 visit-dependent alpha and epsilon with ``v(s,a) += e``.
* :class:`SMDPAgent`: Q-learning over options (Eq. 5), no traces.
"""

from __future__ import annotations

import math

import numpy as np

FLUSH_EXPONENT = 1000.0
_DEG2RAD = math.pi / 180.0
_G0 = 9.80665


def schedule(base: float, floor: float, visits: float, lam: float) -> float:
    """Eq. 9 ``base * 0.5**(visits*lam)``, flushed to 0 before going subnormal, floored."""
    e = visits * lam
    val = 0.0
    if e < FLUSH_EXPONENT:
        val = base * 0.5 ** e
        if val < 1e-300:
            val = 0.0
    return floor if val < floor else val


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

    def greedy(self, s: int) -> int:
        row = self.Q[s]
        best, bv = 0, row[0]
        for a in range(1, self.n_actions):
            if row[a] > bv:
                best, bv = a, row[a]
        return best

    def select(self, s: int, u_explore: float, u_action: float) -> tuple[int, bool]:
        """epsilon-greedy with epsilon from v(s) = mean visits over actions."""
        eps = schedule(self.eps0, self.eps_min, self.Vs[s] / self.n_actions, self.lambda_epsilon)
        if u_explore < eps:
            return min(int(u_action * self.n_actions), self.n_actions - 1), True
        return self.greedy(s), False

    def alpha(self, s: int, a: int) -> float:
        return schedule(self.alpha0, self.alpha_min, self.V[s][a], self.lambda_alpha)

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        return np.array(self.Q), np.array(self.V), np.array(self.Vs), np.array(self.N, dtype=np.int64)


class QLambdaAgent(_TabularAgent):
    def __init__(self, n_states: int, n_actions: int, *, trace_lambda: float = 0.9, trace_cut: float = 0.01,
                 trace_capacity: int = 64, **kw):
        super().__init__(n_states, n_actions, **kw)
        self.trace_lambda, self.trace_cut, self.trace_capacity = trace_lambda, trace_cut, trace_capacity
        self.traces: list[list] = []  # [state, action, eligibility], oldest first

    def reset_traces(self) -> None:
        self.traces = []

    def update(self, s: int, a: int, r: float, s2: int, a2: int, terminal: bool) -> float:
        """One Watkins Q(lambda) step for (s, a, r, s', a'); returns the TD error."""
        Q = self.Q
        a_star = self.greedy(s2)
        if Q[s2][a2] == Q[s2][a_star]:
            a_star = a2
        target = r if terminal else r + self.discount * Q[s2][a_star]
        delta = target - Q[s][a]
        tr = [t for t in self.traces if t[0] != s]  # replacing: e(s, .) <- 0, e(s, a) <- 1
        if len(tr) == self.trace_capacity:
            tr.pop(0)
        tr.append([s, a, 1.0])
        self.N[s][a] += 1
        decay = self.discount * self.trace_lambda if (a2 == a_star and not terminal) else 0.0
        kept = []
        for si, ai, ei in tr:
            alpha = self.alpha(si, ai)
            Q[si][ai] += alpha * delta * ei
            self.V[si][ai] += ei
            self.Vs[si] += ei
            ne = ei * decay
            if ne >= self.trace_cut:
                kept.append([si, ai, ne])
        self.traces = kept
        return delta


class SMDPAgent(_TabularAgent):
    def update(self, s: int, o: int, ret: float, disc_tau: float, s2: int, terminal: bool) -> float:
        """Eq. 5 after an option from s ran tau steps with discounted return ``ret``;
        ``disc_tau = discount**tau``."""
        target = ret if terminal else ret + disc_tau * self.Q[s2][self.greedy(s2)]
        delta = target - self.Q[s][o]
        self.Q[s][o] += self.alpha(s, o) * delta
        self.V[s][o] += 1.0
        self.Vs[s] += 1.0
        self.N[s][o] += 1
        return delta
