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
