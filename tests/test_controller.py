"""The greedy controllers of f16rl.tasks.controller on the linear plant."""

from __future__ import annotations


import numpy as np
import pytest

from f16rl.errors import ConfigError
from f16rl.learning.discretise import Discretiser
from f16rl.model import states as S
from f16rl.plants import make_plant
from f16rl.plants.base import Termination
from f16rl.tasks.controller import (
    FlatController, FlatPolicy, HierarchicalController, LayerPolicy, OptionRule, fly,
    proportional_policy,
)

H, G, QD, E = Discretiser(25, 250.0), Discretiser(25, 20.0), Discretiser(25, 10.0), Discretiser(25, 12.4)


def p_layers(kh=0.05, kg=0.5, kq=-1.0, options=None):
    options = options or {}
    return [
        LayerPolicy("h_gamma", H, G.values, proportional_policy(H, G, kh), options.get("h_gamma")),
        LayerPolicy("gamma_q", G, QD.values, proportional_policy(G, QD, kg), options.get("gamma_q")),
        LayerPolicy("q_delta_e", QD, E.values, proportional_policy(QD, E, kq), options.get("q_delta_e")),
    ]


def step_ref(n=3000, at=100, to=100.0):
    r = np.zeros(n)
    r[at:] = to
    return r


def test_layers_must_be_a_tail_of_the_hierarchy():
    layers = p_layers()
    with pytest.raises(ConfigError, match="contiguous tail"):
        HierarchicalController(layers[:2])
    with pytest.raises(ConfigError, match="contiguous tail"):
        HierarchicalController([layers[0], layers[2]])
    with pytest.raises(ConfigError, match="entries"):
        LayerPolicy("q_delta_e", QD, E.values, np.zeros(3, dtype=int))
    with pytest.raises(ConfigError, match="unknown layer"):
        LayerPolicy("h_q", QD, E.values, np.zeros(25, dtype=int))
    HierarchicalController(layers[1:])  # gamma -> q -> delta_e is a valid controller


def test_proportional_policy_is_odd_and_monotone():
    pol = proportional_policy(QD, E, -1.0)
    assert pol[12] == 12  # zero error -> zero elevator
    assert np.all(np.diff(pol) <= 0)
    assert np.all(pol + pol[::-1] == 24)


def test_flight_internals_are_consistent(hand_plant):
    c = HierarchicalController(p_layers())
    f = fly(c, hand_plant(), step_ref())
    assert f.n_steps == 3000 and f.termination == Termination.NONE
    np.testing.assert_array_equal(f.err, f.ref - f.obs)
    np.testing.assert_array_equal(f.ref[:, 0], f.reference)
    np.testing.assert_array_equal(f.ref[:, 1:], f.action_value[:, :-1])  # action = reference below
    np.testing.assert_array_equal(f.u[:, 1], f.action_value[:, 2])
    np.testing.assert_array_equal(f.obs[:, 0], f.x[:, S.H])
    np.testing.assert_array_equal(f.x[1:], f.x_next[:-1])
    assert np.all(f.decided) and np.all(f.option_age == 1)  # no options: decide every step
    for i, disc in enumerate((H, G, QD)):
        np.testing.assert_array_equal(f.err_index[:, i], disc.indices(f.err[:, i]))
    # velocity hold: thrust follows -300 lbf/(ft/s) * dV
    np.testing.assert_allclose(f.u[:, 0], -S.VELOCITY_HOLD_GAIN_LBF_PER_MPS * f.x[:, S.V])


def test_proportional_stand_in_tracks_a_step_better_than_zero_action(hand_plant):
    ref = step_ref(6000, 100, 100.0)
    good = fly(HierarchicalController(p_layers()), hand_plant(), ref)
    zero = fly(HierarchicalController(p_layers(0.0, 0.0, 0.0)), hand_plant(), ref)
    good_err = np.mean(np.abs(good.err[:, 0]))
    zero_err = np.mean(np.abs(zero.err[:, 0]))
    assert zero_err > 90.0  # the aircraft stays at trim
    assert good_err < 0.3 * zero_err
    assert abs(good.err[-1, 0]) < 10.0  # settled near the reference


def test_options_hold_actions_until_a_termination(hand_plant):
    rule_b = OptionRule(bound=0.25)
    c = HierarchicalController(p_layers(options={"gamma_q": rule_b, "q_delta_e": rule_b,
                                                 "h_gamma": OptionRule(bound=0.25, max_steps=25)}))
    f = fly(c, hand_plant(), step_ref())
    for i in range(3):
        held = ~f.decided[1:, i]
        # a held action is the previous one, in the same discrete state
        np.testing.assert_array_equal(f.action_index[1:, i][held], f.action_index[:-1, i][held])
        # beta_S: a change of discrete state always forces a decision
        changed = f.err_index[1:, i] != f.err_index[:-1, i]
        assert np.all(f.decided[1:, i][changed])
        assert held.any()  # options did hold some actions
    # beta_T: h_gamma never holds longer than 25 steps
    assert f.option_age[:, 0].max() == 25
    # beta_B: when the commanded variable (q for gamma_q) was within the bound at a step, it decided
    q_cmd_prev = f.action_value[:-1, 1]
    within = np.abs(f.x[1:, S.Q] - q_cmd_prev) <= 0.25
    assert np.all(f.decided[1:, 1][within])
    # without beta_B / beta_S firing, an option really is held: age counts up
    ages = f.option_age[:, 0]
    assert np.all((np.diff(ages) == 1) | (ages[1:] == 1))


def test_greedy_options_fly_like_the_plain_policy(hand_plant):
    # beta_S ends an option whenever the discrete state changes, so a held action is
    # always policy[current state]: options change learning, not greedy execution
    rule = OptionRule(bound=0.25, max_steps=25)
    options = {"h_gamma": rule, "q_delta_e": rule, "gamma_q": rule}
    plain = fly(HierarchicalController(p_layers()), hand_plant(), step_ref())
    opts = fly(HierarchicalController(p_layers(options=options)), hand_plant(), step_ref())
    np.testing.assert_array_equal(plain.x, opts.x)
    assert not np.all(opts.decided)


def test_termination_stops_the_flight(hand_plant):
    # full nose-up elevator at every state: the aircraft leaves the envelope
    layers = p_layers()
    layers[2] = LayerPolicy("q_delta_e", QD, E.values, np.zeros(25, dtype=int))
    f = fly(HierarchicalController(layers), hand_plant(), np.zeros(6000))
    assert f.termination != Termination.NONE
    assert f.n_steps < 6000 and f.x.shape == (f.n_steps, 9)


def test_flat_controller(hand_plant):
    ha, qa, ga = Discretiser(9, 250.0), Discretiser(7, 10.0), Discretiser(7, 20.0)
    de = Discretiser(11, 5.0)
    # delta_e = -(0.02 h_err - 0.5 q - 0.3 gamma) in table form, clipped to the action range
    hc, qc, gc = (np.linspace(-1, 1, n) * dom for n, dom in ((9, 250.0), (7, 10.0), (7, 20.0)))
    target = -(0.02 * hc[:, None, None] - 0.5 * qc[None, :, None] - 0.3 * gc[None, None, :])
    pol = np.abs(de.values[None, None, None, :] - target[..., None]).argmin(axis=-1)
    c = FlatController(FlatPolicy(ha, qa, ga, de.values, pol))
    f = fly(c, hand_plant(), step_ref(4000))
    assert f.layer_names == ("flat",)
    k = 2000
    i, j, m = ha.index(f.err[k, 0]), qa.index(f.x[k, S.Q]), ga.index(f.x[k, S.GAMMA])
    assert f.u[k, 1] == de.values[pol[i, j, m]]
    with pytest.raises(ConfigError, match="shape"):
        FlatPolicy(ha, qa, ga, de.values, pol[:, :, :3])


# -- the Python controller makes the compiled kernel's decisions ---------------------------

def _kernel_inputs(layers, plant):
    from f16rl.learning import kernels as K

    n = len(K.LEVEL_VAR_IN)
    lv_edges = np.zeros((n, K.MAX_BINS))
    lv_nedges = np.zeros(n, dtype=np.int64)
    lv_vals = np.zeros((n, K.MAX_BINS))
    lv_pol = np.zeros((n, K.MAX_BINS), dtype=np.int64)
    lv_bound = np.zeros(n)
    lv_tmax = np.zeros(n, dtype=np.int64)
    level_of = {"q_delta_e": 0, "gamma_q": 1, "h_gamma": 2}
    for layer in layers:
        lv = level_of[layer.name]
        e = layer.binning.edges
        lv_edges[lv, : e.size] = e
        lv_nedges[lv] = e.size
        lv_vals[lv, : layer.action_values.size] = layer.action_values
        lv_pol[lv, : layer.policy.size] = layer.policy
        if layer.options is not None:
            lv_bound[lv], lv_tmax[lv] = layer.options.bound, layer.options.max_steps
    lim = plant.limits
    m = plant.model
    pp = np.zeros(K.N_PLANT_PAR)
    pp[K.PP_VH_GAIN] = S.VELOCITY_HOLD_GAIN_LBF_PER_MPS
    pp[K.PP_ALPHA_TRIM], pp[K.PP_V_TRIM], pp[K.PP_H_TRIM] = m.alpha_trim_deg, m.V_trim_mps, m.h_trim_m
    pp[K.PP_ALPHA_MIN], pp[K.PP_ALPHA_MAX] = lim.alpha_min_deg, lim.alpha_max_deg
    pp[K.PP_NZ_MIN], pp[K.PP_NZ_MAX] = lim.nz_min_g, lim.nz_max_g
    pp[K.PP_V_MIN], pp[K.PP_V_MAX], pp[K.PP_H_MIN] = lim.v_min_mps, lim.v_max_mps, lim.h_min_m
    return K, pp, lv_edges, lv_nedges, lv_vals, lv_pol, lv_bound, lv_tmax, level_of


@pytest.mark.parametrize("top", ["h_gamma", "gamma_q", "q_delta_e"])
@pytest.mark.parametrize("with_options", [False, True])
def test_python_controller_matches_kernel_greedy_evaluation(top, with_options, hand_model):
    pytest.importorskip("f16rl.learning.kernels")
    rng = np.random.default_rng(7)
    rule = {"h_gamma": OptionRule(0.25, 25), "gamma_q": OptionRule(0.25), "q_delta_e": OptionRule(0.25)}
    layers = p_layers(options=rule if with_options else None)
    # perturb the stand-in tables so that the check is not on a symmetric special case
    layers = [LayerPolicy(lay.name, lay.binning, lay.action_values,
                          np.clip(lay.policy + rng.integers(-1, 2, lay.policy.size), 0, 24), lay.options)
              for lay in layers]
    names = [lay.name for lay in layers]
    layers = layers[names.index(top):]
    plant = make_plant("linear", trim=hand_model, input_delay_steps=0)  # the kernel has no delay
    K, pp, *lv, level_of = _kernel_inputs(layers, plant)
    scale = {"h_gamma": 150.0, "gamma_q": 6.0, "q_delta_e": 3.0}[top]
    n = 3000
    ref = np.zeros(n + 1)
    ref[50:] = scale
    ref[1500:] = -0.6 * scale
    out_actions = np.zeros((3, n), dtype=np.int64)
    kind = level_of[top]
    empty_e = np.zeros((3, K.MAX_BINS))
    phi, gam = plant.model.rk4()
    spec = K.LearnerSpec(kind, with_options, False, np.zeros(1), np.zeros(K.N_HYPER), np.zeros((3, 1)), 1.0, 1, n)
    no_loops = K.ClassicalArrays(np.zeros((3, K.N_CL_PAR)), np.full(3, -1, dtype=np.int64))
    flat = K.FlatArrays(empty_e, np.zeros(3, dtype=np.int64), np.ones(3, dtype=np.int64))
    steps, term, err_sum = K.eval_episode(K.PlantArrays(phi, gam, pp), K.LevelArrays(*lv), no_loops, flat, spec,
                                          np.zeros(1, dtype=np.int64), ref, out_actions)
    f = fly(HierarchicalController(layers), plant, ref[:n])
    assert (steps, term) == (f.n_steps, int(f.termination)) == (n, 0)
    for col, layer in enumerate(layers):
        np.testing.assert_array_equal(f.action_index[:, col], out_actions[level_of[layer.name], :n])
    obs = layers[0].observed
    np.testing.assert_allclose(np.sum(np.abs(ref[1:] - f.x_next[:, obs])), err_sum, rtol=1e-9)
    if with_options:
        assert not f.decided.all()
