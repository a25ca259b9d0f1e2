"""Eq. 10 score, Eq. 11 policy change, convergence stop, and a score from the kernel."""

from __future__ import annotations

import numpy as np
import pytest

from f16rl.learning.scoring import ConvergenceMonitor, policy_change, signal_score


def test_score_is_mean_error_percent_of_domain():
    # the paper's example: mean deviation 1 deg in a +/-10 deg domain -> -10
    assert signal_score(err_abs_sum=1.0 * 500, steps_flown=500, n_steps=500, domain=10.0) == pytest.approx(-10.0)
    assert signal_score(0.0, 100, 100, 5.0) == 0.0


def test_early_termination_counts_remaining_steps_at_max_error():
    flown_perfectly_half = signal_score(0.0, 50, 100, 10.0)
    assert flown_perfectly_half == pytest.approx(-50.0)
    assert signal_score(0.0, 0, 100, 10.0) == -100.0
    # crashing is never better than flying the whole signal within the domain
    assert signal_score(9.8 * 100, 100, 100, 10.0) > signal_score(0.0, 1, 100, 10.0)


def test_policy_change_eq_11():
    assert policy_change(np.array([1, 2, 3]), np.array([1, 0, 5])) == 4
    assert policy_change(np.zeros(4, int), np.zeros(4, int)) == 0


def test_convergence_rises_to_stop():
    m = ConvergenceMonitor(0.98, min_evaluations=3)
    assert m.update(0) == 0.0  # nothing ever changed: not converged
    assert m.update(100) == 0.0
    c = m.update(1)
    assert c == pytest.approx(0.99) and m.converged(c)
    m2 = ConvergenceMonitor(0.98, min_evaluations=5)
    m2.update(100)
    c = m2.update(1)
    assert not m2.converged(c)  # too few evaluations
    assert m2.update(50) == 0.5
