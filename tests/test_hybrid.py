"""Hybrid HRL (thesis section 5.4, Eq. 5.7): each layer's classical loop is one more action.
The compiled kernels and the plain-Python path agree bit for bit; the classical action
commands exactly the classical law; plain strategies are untouched by the extension."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from f16rl.hierarchy import LEVELS, Strategy
from f16rl.learning.config import default_config
from f16rl.learning.learner import Learner
from f16rl.learning.plain_loop import classical_command, make_agent, run_episode
from f16rl.learning.problem import build_problem
from f16rl.model import states
from f16rl.model.trimfile import load_trim

NEVER = 1 << 40


def toy_loops():
    """Classical loops of the law's shape (not a design): P on q with elevator limits,
    PD on gamma (gamma_dot feedback), PI + D on h (gamma feedback); lowest level first."""
    return SimpleNamespace(kp=[-1.2, 0.8, 0.04], ki=[0.0, 0.0, 0.002], kd=[0.0, 0.3, 0.5],
                           damping=[states.Q, states.GAMMA_DOT, states.GAMMA], limit=[2.5, 10.0, 20.0],
                           i_limit=[0.0, 0.0, 20.0 / 0.002], dt_s=states.DT_S)


def _lower(task, hybrid_choices=True):
    rng = np.random.default_rng(5)
    pols = {"q_delta_e": np.clip(np.arange(25)[::-1] + rng.integers(-2, 3, 25), 0, 24),
            "gamma_q": np.clip(np.arange(25) + rng.integers(-2, 3, 25), 0, 24)}
    if hybrid_choices:  # some states hand over to the classical loop (action 25)
        pols["q_delta_e"][10:15] = 25
        pols["gamma_q"][::4] = 25
    return {"q_delta_e": {}, "gamma_q": {"q_delta_e": pols["q_delta_e"]}, "h_gamma": pols}[task]


@pytest.fixture(scope="module")
def model():
    return load_trim().linear_model


@pytest.mark.parametrize("strategy", ["hybrid", "hybrid_options"])
@pytest.mark.parametrize("task", [lay.name for lay in LEVELS])
def test_hybrid_kernel_matches_plain_python_bit_for_bit(model, task, strategy):
    p = build_problem(default_config(), task, strategy, model, _lower(task), classical=toy_loops())
    assert p.hybrid and p.n_actions == p.action_discretiser.n_bins + 1
    learner, agent = Learner(p, 7), make_agent(p)
    used = 0
    for ep in range(3):
        res, batch = learner.run_batch(0, 0, NEVER, NEVER, logged=True, max_episodes=1)
        n = res.last_steps
        rn, rterm, rns, racts = run_episode(p, agent, p.episode_inputs(7, ep))
        assert (n, res.last_termination, res.last_samples) == (rn, rterm, rns)
        np.testing.assert_array_equal(batch.actions[0][:, :n], np.array(racts, dtype=np.uint8)[:, :n])
        used += int(np.sum(batch.actions[0][p.kind, :n] == p.n_actions - 1))
    assert used > 0  # the learner did try its classical action
    t = learner.tables()
    rQ, rV, rVs, rN = agent.arrays()
    rA, rE = agent.schedule_arrays()
    for a, b in ((t.Q, rQ), (t.V, rV), (t.Vs, rVs), (t.N, rN), (t.A, rA), (t.E, rE)):
        assert np.array_equal(a, b)


def test_classical_action_commands_the_classical_law(model):
    # a q_delta_e learner whose greedy policy is "classical everywhere" flies exactly the
    # classical q loop: replaying the law on the kernel's flight gives the same elevator
    p = build_problem(default_config(), "q_delta_e", "hybrid", model, classical=toy_loops())
    from f16rl.learning.learner import KernelEvaluator
    from f16rl.learning.kernels import replay_linear

    ev = KernelEvaluator(p)
    ref = np.zeros(301)
    ref[20:] = 2.0
    out = np.zeros((1, 300), dtype=np.uint8)
    res = ev.fly(np.full(p.n_states, p.n_actions - 1), ref, out)
    assert res.termination == 0 and (out == p.n_actions - 1).all()
    loops, integ, x = toy_loops(), [0.0, 0.0, 0.0], np.zeros(9)
    phi, gam = p.plant.phi, p.plant.gam
    err_sum = 0.0
    de = []
    for k in range(300):
        de.append(classical_command(0, ref[k] - x[states.Q], x, integ, loops))
        xs, _ = replay_linear(phi, gam, p.plant.par[0], True, x, np.array(de[-1:]))
        x = xs[-1]
        err_sum += abs(ref[k + 1] - x[states.Q])
    assert err_sum == res.abs_error_sum


def test_plain_strategies_do_not_see_the_classical_loops(model):
    p = build_problem(default_config(), "gamma_q", "hrl", model, _lower("gamma_q", hybrid_choices=False))
    assert not p.hybrid and (p.classical.action == -1).all() and p.n_actions == p.action_discretiser.n_bins
    with pytest.raises(Exception, match="action indices"):  # a classical choice is not an action of HRL
        build_problem(default_config(), "gamma_q", "hrl", model, _lower("gamma_q"))
    assert Strategy.HYBRID.agent_strategy is Strategy.HRL
    assert default_config().agent("hybrid_options", "gamma_q") == default_config().agent("hrl_options", "gamma_q")


@pytest.mark.parametrize("strategy", ["hybrid", "hybrid_options"])
def test_python_controller_flies_like_the_kernel_evaluation(model, strategy):
    # the validation controller (tasks.controller) and the kernels' greedy flight agree
    from f16rl.learning.learner import KernelEvaluator
    from f16rl.plants import make_plant
    from f16rl.tasks.controller import fly
    from f16rl.tasks.layers import strategy_controller

    lower = _lower("h_gamma")
    top = np.clip(np.arange(25) + np.random.default_rng(2).integers(-1, 2, 25), 0, 24)
    top[[3, 12, 20]] = 25
    p = build_problem(default_config(), "h_gamma", strategy, model, lower, classical=toy_loops())
    ref = np.zeros(2001)
    ref[100:] = 60.0
    ref[1200:] = -40.0
    out = np.zeros((3, 2000), dtype=np.uint8)
    res = KernelEvaluator(p).fly(top, ref, out)
    ctrl = strategy_controller(default_config(), strategy, dict(lower, h_gamma=top), classical=toy_loops())
    f = fly(ctrl, make_plant("linear", trim=model, input_delay_steps=0), ref[:2000])
    assert (res.steps, res.termination) == (f.n_steps, int(f.termination))
    for col, name in enumerate(f.layer_names):  # top first
        level = LEVELS.index(next(x for x in LEVELS if x.name == name))
        np.testing.assert_array_equal(f.action_index[:, col], out[level, :f.n_steps])
    assert (f.action_index == 25).any()
    abs_error_sum = np.sum(np.abs(ref[1:f.n_steps + 1] - f.x_next[:, states.H]))
    np.testing.assert_allclose(abs_error_sum, res.abs_error_sum, rtol=1e-9)


def test_a_hybrid_agent_learns_to_hand_over_where_the_classical_loop_is_better(model):
    # toy problem: the only plain elevator action is "0 deg" (no control at all), the
    # classical q loop tracks; the learner must learn to choose the loop in most states
    from dataclasses import replace

    from f16rl.learning.learner import KernelEvaluator

    # the thresholds below were measured with the thesis' time-scales (1.05 s for this layer): pinned
    cfg = replace(default_config(), timescales="thesis")
    one_bin = replace(cfg.discretisation["delta_e"], bins=1)
    cfg = replace(cfg, discretisation=dict(cfg.discretisation, delta_e=one_bin))
    loops = SimpleNamespace(kp=[-1.0, 0.8, 0.04], ki=[0.0] * 3, kd=[0.0] * 3, damping=[states.Q, 6, 5],
                            limit=[2.5, 10.0, 20.0], i_limit=[0.0] * 3, dt_s=states.DT_S)
    p = build_problem(cfg, "q_delta_e", "hybrid", model, classical=loops)
    ev = KernelEvaluator(p)
    plain, classical = (float(np.mean(ev.scores(np.full(p.n_states, a)))) for a in (0, 1))
    assert classical > plain + 20.0  # the loop is far better than doing nothing
    for seed in (0, 1):
        run = Learner(p, seed).learn(240_000, 12_000)
        assert np.mean(run.best.policy == 1) >= 0.75
        assert run.best.score > plain + 0.6 * (classical - plain)  # most of the loop's advantage learned


def test_a_hybrid_controller_that_always_hands_over_flies_the_classical_cascade():
    # the shipped design: "classical everywhere" is exactly f16rl.classical's controller
    from f16rl.classical import ClassicalController
    from f16rl.plants import make_plant
    from f16rl.tasks.controller import fly
    from f16rl.tasks.layers import strategy_controller

    all_classical = {lay.name: np.full(25, 25) for lay in LEVELS}
    hybrid = strategy_controller(default_config(), "hybrid_options", all_classical)
    ref = np.zeros(3000)
    ref[100:] = 80.0
    ref[1500:] = -30.0
    a = fly(hybrid, make_plant("linear"), ref)
    b = fly(ClassicalController(), make_plant("linear"), ref)
    assert a.n_steps == b.n_steps == 3000
    np.testing.assert_array_equal(a.u, b.u)
    np.testing.assert_array_equal(a.x_next, b.x_next)
    np.testing.assert_array_equal(a.action_value, b.action_value)
