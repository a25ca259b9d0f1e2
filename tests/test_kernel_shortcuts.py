"""The kernels' exact shortcuts give the answers of the plain computations they replace:
the argmax checked from the state's last argmax, the bin checked from last step's bin,
the trace list kept unordered with one slot per state (full buffers, traces older than the
schedule table), the bisection kept where edges are not sorted; and the compiled training
stays bit-identical to the plain-Python reference under each of them."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from f16rl.learning import kernels as K
from f16rl.learning.config import default_config
from f16rl.learning.learner import Learner
from f16rl.learning.plain_loop import make_agent, run_episode
from f16rl.learning.problem import build_problem

NEVER = 1 << 40


def test_bin_near_is_the_bisection_from_any_guess():
    rng = np.random.default_rng(1)
    for n in (1, 2, 7, 24):
        for _ in range(20):
            edges = np.sort(rng.choice([-2.0, -1.0, -0.5, 0.0, 0.5, 1.0, 3.0], n) if rng.random() < 0.5
                            else rng.normal(size=n))
            row = np.zeros((2, 32))
            row[1, :n] = edges
            xs = np.concatenate([edges, rng.normal(size=20) * 2, [np.nan, np.inf, -np.inf, 0.0, -0.0]])
            for x in xs:
                want = K.bin_index(x, edges, n)
                for g in range(n + 1):
                    assert K.bin_near(x, row, 1, n, g) == want
    assert K.edges_sorted(row, np.array([0, 24]))
    row[1, 3] = 99.0
    assert not K.edges_sorted(row, np.array([0, 24]))
    row[1, 3] = np.nan
    assert not K.edges_sorted(row, np.array([0, 24]))


def _argmax_first(row):
    best, bv = 0, row[0]
    for a in range(1, len(row)):
        if row[a] > bv:
            best, bv = a, row[a]
    return best


def test_argmax_guess_is_argmax_first_from_any_guess():
    rng = np.random.default_rng(2)
    values = [-3.0, -1.0, -0.0, 0.0, 2.0, np.inf, -np.inf, np.nan]
    for n_a in (1, 2, 5, 25, 26):
        for _ in range(60):
            Q = np.array([rng.choice(values, n_a) if rng.random() < 0.5 else rng.normal(size=n_a)
                          for _ in range(3)])
            for s in range(3):
                want = _argmax_first(Q[s])
                for g in range(n_a):
                    guess = np.full(3, g, dtype=np.int64)
                    assert K.argmax_guess(Q, s, n_a, guess) == want
                    assert guess[s] in (g, want)


def _kernel_vs_reference(p, seed=11, n_ep=3):
    """n_ep episodes compiled and in plain Python: identical steps, actions and tables."""
    agent = make_agent(p)
    learner = Learner(p, seed)
    learner.steps_flown = []
    for ep in range(n_ep):
        res, batch = learner.run_batch(0, 0, NEVER, NEVER, logged=True, max_episodes=1)
        n = res.last_steps
        learner.steps_flown.append(n)
        rn, rterm, rns, racts = run_episode(p, agent, p.episode_inputs(seed, ep))
        assert (n, res.last_termination, res.last_samples) == (rn, rterm, rns)
        np.testing.assert_array_equal(batch.actions[0][:, :n], np.array(racts, dtype=np.uint8)[:, :n])
    t = learner.tables()
    rQ, rV, rVs, rN = agent.arrays()
    rA, rE = agent.schedule_arrays()
    for a, b in ((t.Q, rQ), (t.V, rV), (t.Vs, rVs), (t.N, rN), (t.A, rA), (t.E, rE)):
        assert np.array_equal(a, b)
    return t, learner.steps_flown


def _config(**training):
    cfg = default_config()
    return dataclasses.replace(cfg, training=dataclasses.replace(cfg.training, **training))


def _mostly_greedy(p, eps=0.02):
    """Explore rarely (traces are cut after every exploratory action), so traces pile up."""
    p.hyper[K.HY_EPS0] = eps
    p.hyper[K.HY_EPS_MIN] = eps
    return p


@pytest.mark.parametrize("task,strategy", [("q_delta_e", "hrl"), ("gamma_q", "hrl"), ("flat", "frl97711")])
@pytest.mark.parametrize("capacity", [1, 2])
def test_a_full_trace_buffer_drops_the_oldest_trace_as_the_reference_does(task, strategy, capacity, hand_model,
                                                                          lower_policies):
    p = _mostly_greedy(build_problem(_config(trace_capacity=capacity, trace_cut=1e-8), task, strategy, hand_model,
                                     lower_policies(task)))
    t, _ = _kernel_vs_reference(p)
    if capacity == 1:  # the capacity did bind: the tables differ from an unbounded buffer's
        wide = _mostly_greedy(build_problem(_config(trace_cut=1e-8), task, strategy, hand_model, lower_policies(task)))
        assert not np.array_equal(t.Q, _kernel_vs_reference(wide)[0].Q)


def test_traces_older_than_the_schedule_table_as_the_reference(hand_model):
    # greedy only (epsilon 0) and no cut: traces live the whole episode, past the 1024 ages
    # the schedule table holds, and take its closed form
    p = build_problem(_config(trace_capacity=4000, trace_cut=1e-300), "q_delta_e", "hrl", hand_model)
    _mostly_greedy(p, 0.0)
    assert p.spec.tab.shape[1] == 1024
    _, flown = _kernel_vs_reference(p, n_ep=2)
    assert max(flown) > 1024 + 1


@pytest.mark.parametrize("task,strategy", [("gamma_q", "hrl"), ("gamma_q", "hrl_options"), ("flat", "frl25")])
def test_unsorted_bin_edges_keep_the_bisection(task, strategy, hand_model, lower_policies):
    # bin_near is exact on sorted edges only; on others the kernels bisect as the reference
    p = build_problem(default_config(), task, strategy, hand_model, lower_policies(task))
    for edges, row in ((p.levels.edges, 0), (p.levels.edges, 1), (p.flat.edges, 0), (p.flat.edges, 1)):
        edges[row, [5, 6]] = edges[row, [6, 5]]
    assert not K.edges_sorted(p.levels.edges, p.levels.n_edges)
    _kernel_vs_reference(p)


def test_level_variables_as_literals_match_the_tables():
    for level in range(3):
        assert K.level_var_in(level) == K.LEVEL_VAR_IN[level] and K.level_var_out(level) == K.LEVEL_VAR_OUT[level]


@pytest.mark.parametrize("task,strategy", [("q_delta_e", "hrl"), ("h_gamma", "hrl_options"), ("flat", "frl25")])
def test_evaluator_flies_again_only_the_signals_that_read_a_changed_state(task, strategy, monkeypatch, hand_model,
                                                                          lower_policies):
    from f16rl.learning import learner as L

    p = build_problem(default_config(), task, strategy, hand_model, lower_policies(task))
    rng = np.random.default_rng(3)
    ev = L.KernelEvaluator(p)
    flown = []
    real = K.eval_flights

    def spy(*args):
        flown.append(np.asarray(args[7]) >= 0)
        return real(*args)

    monkeypatch.setattr(L.K, "eval_flights", spy)
    pol = rng.integers(0, p.n_actions, p.n_states)
    ev.evaluate(pol)
    for _ in range(12):
        read = ev._read[:, : p.n_states].copy()
        # change one state no signal read (when there is one) or any state
        unread = np.flatnonzero(~read.any(axis=0))
        s = int(rng.choice(unread)) if unread.size and rng.random() < 0.5 else int(rng.integers(p.n_states))
        new = pol.copy()
        new[s] = (new[s] + 1) % p.n_actions
        n_calls = len(flown)
        got = ev.evaluate(new)
        calls = flown[n_calls:]
        # a signal is flown again exactly when its last flight read the changed state
        if read[:, s].any():
            assert len(calls) == 1 and np.array_equal(calls[0], read[:, s])
        else:
            assert not calls
        fresh = L.KernelEvaluator(p)
        assert got == fresh.evaluate(new)  # the scores and terminations of a fresh evaluator
        for i, (a, b) in enumerate(zip(ev.outs, fresh.outs)):
            n = fresh._res_int[i, 0]
            assert ev._res_int[i, 0] == n and np.array_equal(a[:, :n], b[:, :n])  # and its action indices
        pol = new


def test_envelope_on_scalars_is_the_envelope(hand_model):
    from f16rl.learning.problem import plant_par
    from f16rl.plants.base import Limits

    pp = plant_par(hand_model, Limits())
    rng = np.random.default_rng(5)
    seen = set()
    for _ in range(3000):
        x = rng.normal(size=9) * np.array([3000, 5, 100, 30, 10, 10, 60, 1, 1])
        if rng.random() < 0.02:
            x[rng.integers(9)] = rng.choice([np.nan, np.inf, -np.inf])
        code = K.envelope_code(bool(np.all(np.abs(x) < np.inf)), pp[K.PP_H_TRIM] + x[0], pp[K.PP_ALPHA_TRIM] + x[3],
                               pp[K.PP_V_TRIM] + x[2], x[6], x[5], pp[K.PP_H_MIN], pp[K.PP_ALPHA_MIN],
                               pp[K.PP_ALPHA_MAX], pp[K.PP_NZ_MIN], pp[K.PP_NZ_MAX], pp[K.PP_V_MIN], pp[K.PP_V_MAX])
        assert code == K._envelope_call(x, pp)
        seen.add(code)
    assert seen == {0, 1, 2, 3, 4, 5}


def test_greedy_policy_is_the_masked_numpy_argmax():
    # the compiled Eq. 3 against its numpy statement: zeros masked, ties, -inf, NaN, empty rows
    from f16rl.learning.problem import greedy_policy

    rng = np.random.default_rng(4)
    Q = rng.choice([0.0, -1.0, -2.5, -np.inf, np.nan, -0.0, 3.0], size=(4000, 7), p=[.4, .15, .15, .1, .05, .1, .05])
    Q[:50] = 0.0
    Q[50:100] = -1.0
    Q[100:110, 3] = np.nan
    want = np.argmax(np.where(Q != 0.0, Q, -np.inf), axis=1)
    got = greedy_policy(Q)
    assert got.dtype == np.int64 and np.array_equal(got, want)
    assert np.array_equal(greedy_policy(Q[:, :1]), np.zeros(4000))


def test_greedy_of_moved_rows_recomputes_exactly_the_rows_whose_visits_moved():
    from f16rl.learning.problem import greedy_policy

    rng = np.random.default_rng(6)
    Q = rng.choice([0.0, -1.0, -2.0, 1.5], size=(500, 5))
    Vs = rng.random(500)
    seen, pi = Vs.copy(), greedy_policy(Q)
    rows = rng.choice(500, 40, replace=False)
    Q[rows] = rng.choice([0.0, -1.0, 2.0], size=(40, 5))
    Vs[rows[:30]] += 0.01  # ten changed rows whose visits did not move keep their old action
    Vs[rows[0]] = np.nan  # a NaN sum counts as moved, every time
    stale = pi.copy()
    assert K.greedy_masked_moved(Q, Vs, seen, pi) == 30
    want = greedy_policy(Q)
    assert np.array_equal(pi[rows[:30]], want[rows[:30]])
    assert np.array_equal(np.delete(pi, rows[:30]), np.delete(stale, rows[:30]))
    assert np.array_equal(seen[rows[1:30]], Vs[rows[1:30]])
    assert K.greedy_masked_moved(Q, Vs, seen, pi) == 1


@pytest.mark.parametrize("task,strategy", [("q_delta_e", "hrl"), ("q_delta_e", "hrl_options"), ("gamma_q", "hybrid"),
                                           ("flat", "frl25")])
def test_every_evaluated_policy_is_the_greedy_policy_of_the_tables_then(task, strategy, hand_model, lower_policies):
    # the trainer keeps the greedy policy by its moved rows only: at every evaluation it must be
    # Eq. 3 over the whole live table
    from f16rl.learning.problem import greedy_policy
    from f16rl.learning.trainer import train

    checked = []

    def on_evaluation(point, q, policy):
        checked.append(np.array_equal(policy, greedy_policy(q)))

    train(task, strategy, seed=2, model=hand_model, lower_policies=lower_policies(task), max_samples=120_000,
          on_evaluation=on_evaluation, evaluation_tables=True)
    assert len(checked) >= 10 and all(checked)
