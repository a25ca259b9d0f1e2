"""The one learner (f16rl.learning.learner): starting from given tables, moving between the
compiled and the plain-Python path, and the online rule's incumbent."""

from __future__ import annotations

import numpy as np
import pytest

from f16rl.learning.config import default_config
from f16rl.learning.learner import BestPolicy, Learner, higher_score
from f16rl.learning.problem import build_problem, greedy_policy
from f16rl.model.trimfile import load_trim

NEVER = 1 << 40


@pytest.fixture(scope="module")
def problem():
    return build_problem(default_config(), "q_delta_e", "hrl", load_trim().linear_model)


def _trained_q(p) -> np.ndarray:
    q = -np.abs(np.subtract.outer(np.linspace(-5, 5, p.n_states), np.linspace(-5, 5, p.n_actions)))
    return q - 1.0  # every entry explored (non-zero)


@pytest.mark.parametrize("path", ["compiled", "plain"])
def test_learner_starts_from_the_given_q_and_schedules(problem, path, KernelArithmeticStepper):
    # (the adaptation study on JSBSim once started from empty Q-tables instead of the trained ones)
    q0 = _trained_q(problem)
    plant = None if path == "compiled" else KernelArithmeticStepper(problem)
    learner = Learner(problem, 1, plant=plant, q0=q0, restart=(0.05, 0.02))
    t = learner.tables()
    np.testing.assert_array_equal(t.Q, q0)
    assert (t.A == 0.05).all() and (t.E == 0.02).all() and t.N.sum() == 0
    np.testing.assert_array_equal(learner.greedy_policy(), greedy_policy(q0))
    with pytest.raises(Exception, match="shape"):
        Learner(problem, 1, plant=plant, q0=q0[:, :3])


def test_moving_between_paths_keeps_tables_and_stream(problem, KernelArithmeticStepper):
    # 2 episodes compiled, 2 on the plain-Python path, 2 compiled == 6 compiled
    ref = Learner(problem, 4, q0=_trained_q(problem), restart=(0.05, 0.02))
    res, _ = ref.run_batch(0, 0, NEVER, NEVER, max_episodes=6)
    assert res.episodes == 6
    moved = Learner(problem, 4, q0=_trained_q(problem), restart=(0.05, 0.02))
    for plant in (None, KernelArithmeticStepper(problem), None):
        moved.retarget(problem, plant)
        for _ in range(2):
            moved.run_batch(0, 0, NEVER, NEVER, max_episodes=1)
    assert moved.episodes == ref.episodes == 6
    for a, b in zip(moved.tables(), ref.tables()):
        np.testing.assert_array_equal(a, b)
    assert not np.array_equal(ref.q, _trained_q(problem))  # it learned


def test_incumbent_is_kept_unless_beaten(problem):
    learner = Learner(problem, 2)
    hopeless = BestPolicy(float("inf"), np.zeros(problem.n_states, np.int64), None, 0, True)
    run = learner.learn(2 * problem.n_steps, problem.n_steps, rule=higher_score, incumbent=hopeless)
    assert run.best is hopeless and len(run.curve) == 2
    easy = BestPolicy(float("-inf"), np.zeros(problem.n_states, np.int64), None, 0, False)
    run = learner.learn(problem.n_steps, problem.n_steps, rule=higher_score, incumbent=easy, sample_offset=1000)
    assert run.best is not easy and run.best.score == run.curve[0].score
    assert run.curve[0].samples == 1000 + problem.n_steps and run.curve[0].episodes == learner.episodes == 3


# -- value-difference based exploration (Tokic 2010) ----------------------------------

def _vdbe_toy(n_states=3, n_actions=4):
    from f16rl.learning import kernels as K

    return K, np.zeros((n_states, n_actions)), np.zeros((n_states, n_actions)), np.zeros((n_states, n_actions),
                                                                                       dtype=np.int64)


def test_value_difference_exploration_rises_after_a_step_change_of_the_values_and_not_otherwise():
    K, Q, seen, N = _vdbe_toy()
    Q[:] = -5.0
    seen[:] = Q
    n_seen = N.sum(axis=1)
    E = np.full(3, 0.02)
    sigma, delta = 0.5, 0.25
    # settled values: visited states' epsilon decays geometrically ((1 - delta)**k), the unvisited keeps
    for _ in range(10):
        N[0, 1] += 4
        N[1, 2] += 1
        assert K.vdbe_update(Q, seen, N, n_seen, E, sigma, delta) == 2
    assert E[0] == pytest.approx(0.02 * 0.75 ** 40) and E[1] == pytest.approx(0.02 * 0.75 ** 10) and E[2] == 0.02
    # a step change of state 0's values (a changed aircraft): its epsilon rises, toward Tokic's f
    Q[0, 3] -= 4.0
    N[0, 3] += 2
    before = E.copy()
    K.vdbe_update(Q, seen, N, n_seen, E, sigma, delta)
    x = np.exp(-(4.0 / 2) / sigma)
    f = (1 - x) / (1 + x)
    keep = 0.75 ** 2
    assert E[0] == pytest.approx(keep * before[0] + (1 - keep) * f) and E[0] > 0.4
    assert E[1] == before[1] and E[2] == before[2]  # not visited: unchanged
    # and settles again once the values stop moving
    for _ in range(20):
        N[0, 3] += 1
        K.vdbe_update(Q, seen, N, n_seen, E, sigma, delta)
    assert E[0] < 0.01


def test_value_difference_exploration_in_the_learner_raises_epsilon_only_where_values_moved():
    from f16rl.experiments.adapt.online import schedule_config
    from f16rl.learning.learner import ValueDifferenceExploration

    # Eq. 9's epsilon decay off (as the online learner sets it under VDBE): without VDBE the
    # epsilon table stays at its restart value; with it, it moves in the visited states only
    cfg = schedule_config(default_config(), "frl25", "flat", "vdbe", "decay")
    p = build_problem(cfg, "flat", "frl25", load_trim().linear_model)  # 15625 states: most never visited
    plain = Learner(p, 3, restart=(0.05, 0.02))
    plain.learn(24_000, 12_000)
    assert np.all(plain.tables().E == 0.02)
    learner = Learner(p, 3, restart=(0.05, 0.02))
    vdbe = ValueDifferenceExploration(sigma=0.05 * p.ref_domain)
    learner.learn(24_000, 12_000, exploration=vdbe)
    t = learner.tables()
    visited = t.N.sum(axis=1) > 0
    assert visited.any() and not visited.all()
    assert np.all(t.E[~visited] == 0.02)  # never visited: the restart value
    assert np.count_nonzero(t.E[visited] != 0.02) == np.count_nonzero(visited)
    with pytest.raises(Exception, match="sigma"):
        ValueDifferenceExploration(0.0)


def test_value_difference_exploration_is_the_same_logged_or_not_compiled_or_plain(KernelArithmeticStepper):
    # it updates at the evaluation windows' ends, which do not depend on how episodes are batched
    from f16rl.experiments.adapt.online import schedule_config
    from f16rl.learning.learner import ValueDifferenceExploration

    cfg = schedule_config(default_config(), "hrl", "q_delta_e", "vdbe", "decay")
    p = build_problem(cfg, "q_delta_e", "hrl", load_trim().linear_model)
    q0 = _trained_q(p)
    out = []
    for plant, logged in ((None, False), (None, True), (KernelArithmeticStepper(p), False)):
        learner = Learner(p, 5, plant=plant, q0=q0, restart=(0.05, 0.02))
        learner.learn(12 * p.n_steps, 4 * p.n_steps, on_episodes=(lambda b: None) if logged else None,
                      exploration=ValueDifferenceExploration(sigma=0.05 * p.ref_domain))
        out.append(learner.tables())
    assert np.any(out[0].E != 0.02)  # it acted
    for other in out[1:]:
        for a, b in zip(out[0], other):
            np.testing.assert_array_equal(a, b)
