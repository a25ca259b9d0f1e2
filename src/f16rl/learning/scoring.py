"""Policy evaluation score (Eq. 10), policy change (Eq. 11) and the convergence stop.

Score of one evaluation signal: ``100 % * (1/T) * sum_t -|ref_t - obs_t| / domain`` with
the mean over the steps after each plant step, so -10 means a mean error of 10 % of the
domain half-width. If the aircraft leaves the envelope during an evaluation, every step
not flown counts at the maximum error (the domain half-width, -100 % per step): a policy
that crashes can never beat one that flies the whole signal badly but within the domain.
The evaluation score is the mean over the four signals.
"""

from __future__ import annotations

import numpy as np


def signal_score(err_abs_sum: float, steps_flown: int, n_steps: int, domain: float) -> float:
    """Eq. 10 for one signal; steps after an early termination count at ``domain``."""
    total = err_abs_sum + (n_steps - steps_flown) * domain
    return -100.0 * total / (n_steps * domain)


def policy_change(pi_new: np.ndarray, pi_old: np.ndarray) -> int:
    """Eq. 11: sum over states of |pi_n(s) - pi_{n-1}(s)| (action indices)."""
    return int(np.sum(np.abs(np.asarray(pi_new, np.int64) - np.asarray(pi_old, np.int64))))


class ConvergenceMonitor:
    """Convergence = 1 - delta_pi_n / max delta_pi so far; stop above the threshold once at
    least ``min_evaluations`` evaluations were made (the paper's 98 % rule). While no
    change was ever seen (max = 0) the convergence is 0: an agent that has not moved its
    policy yet has not converged."""

    def __init__(self, threshold: float = 0.98, min_evaluations: int = 3):
        self.threshold = threshold
        self.min_evaluations = min_evaluations
        self.max_change = 0
        self.n = 0

    def update(self, change: int) -> float:
        self.n += 1
        self.max_change = max(self.max_change, change)
        if self.max_change == 0:
            return 0.0
        return 1.0 - change / self.max_change

    def converged(self, convergence: float) -> bool:
        return self.n >= self.min_evaluations and convergence > self.threshold
