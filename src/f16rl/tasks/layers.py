"""Layer policies built from the learning configuration, and the proportional stand-ins.

Which state each layer observes and which it commands is fixed by the hierarchy of
Fig. 2; the bins, domains and option terminations come from
:class:`f16rl.learning.config.LearningConfig` (Table 4-5), so the controller here and the
compiled kernels discretise identically.

Stand-in lower policies: a layer whose trained policy is not supplied runs a
proportional law in table form (:func:`f16rl.tasks.controller.proportional_policy`) with
the gains of :data:`STANDIN_GAINS`. The q -> delta_e gain takes the sign of the plant's
pitch-acceleration-per-elevator derivative ``A[q, delta_e]`` (JSBSim's F-16 and the
thesis's Stevens & Lewis model differ in elevator sign conventions), so the stand-in
stabilises pitch rate on either plant.
"""

from __future__ import annotations

import numpy as np

from f16rl.errors import ConfigError
from f16rl.learning.config import LearningConfig
from f16rl.model import states
from f16rl.hierarchy import FLAT_STATE_VARIABLES, TOP_DOWN, Strategy, layer
from f16rl.tasks.controller import (
    FlatController, FlatPolicy, HierarchicalController, LayerPolicy, OptionRule, proportional_policy,
)

#: stand-in proportional gains, action unit per error unit: gamma_ref deg per m of h_err,
#: q_ref deg/s per deg of gamma_err, |delta_e| deg per deg/s of q_err (sign: see module doc)
STANDIN_GAINS: dict[str, float] = {"h_gamma": 0.05, "gamma_q": 0.5, "q_delta_e": 1.0}


def elevator_sign(plant) -> float:
    """Sign of dq_dot/d(delta_e) of ``plant``'s linear model (-1 when it has none: the
    usual convention, positive elevator = trailing edge down = nose down)."""
    model = getattr(plant, "model", None) or getattr(getattr(plant, "trim", None), "linear_model", None)
    a = getattr(model, "A", None)
    if a is None or a[states.Q, states.DELTA_E] == 0.0:
        return -1.0
    return float(np.sign(a[states.Q, states.DELTA_E]))


def option_rule(config: LearningConfig, name: str) -> OptionRule:
    agent = config.agent(Strategy.HRL_OPTIONS, name)
    return OptionRule(bound=agent.bound, max_steps=agent.max_steps)


def layer_policy(config: LearningConfig, name: str, policy: np.ndarray, *, options: bool = False,
                 hybrid: bool = False) -> LayerPolicy:
    """A frozen layer with the configured bins, action values and (optionally) options;
    ``hybrid``: one more action, the layer's classical loop."""
    lay = layer(name)
    state = config.discretisation[lay.observed].discretiser()
    action = config.discretisation[lay.commanded].discretiser()
    return LayerPolicy(name, state, action.values, np.asarray(policy), option_rule(config, name) if options else None,
                       hybrid)


def standin_policy(config: LearningConfig, name: str, pitch_sign: float = -1.0) -> np.ndarray:
    lay = layer(name)
    gain = STANDIN_GAINS[name] * (pitch_sign if lay.level == 0 else 1.0)
    return proportional_policy(config.discretisation[lay.observed].discretiser(),
                               config.discretisation[lay.commanded].discretiser(), gain)


def hierarchy(
    config: LearningConfig,
    top: str,
    policies: dict[str, np.ndarray] | None = None,
    *,
    options: bool = False,
    pitch_sign: float = -1.0,
    classical=None,
) -> HierarchicalController:
    """Controller from layer ``top`` down to q_delta_e; missing policies -> stand-ins.
    ``classical`` (the levels' classical loops): hybrid layers, whose last action is the loop."""
    layer(top)  # ConfigError for an unknown layer
    policies = dict(policies or {})
    if unknown := set(policies) - set(TOP_DOWN):
        raise ConfigError(f"unknown layers {sorted(unknown)} in policies; allowed: {', '.join(TOP_DOWN)}")
    names = TOP_DOWN[TOP_DOWN.index(top):]
    layers = []
    for name in names:
        pol = policies.get(name)
        if pol is None:
            pol = standin_policy(config, name, pitch_sign)
        layers.append(layer_policy(config, name, pol, options=options, hybrid=classical is not None))
    return HierarchicalController(layers, classical)


def flat_policy(config: LearningConfig, table: str, policy: np.ndarray) -> FlatPolicy:
    """Flat agent ``table`` ("frl25" or "frl97711"); ``policy`` (n_h, n_q, n_gamma) or flattened."""
    if table not in config.flat:
        raise ConfigError(f"unknown flat table {table!r}; allowed: {', '.join(config.flat)}")
    v = config.flat[table]
    h, q, g, de = (v[k].discretiser() for k in FLAT_STATE_VARIABLES + ("delta_e",))
    policy = np.asarray(policy).reshape(h.n_bins, q.n_bins, g.n_bins)  # C order = the kernels' flat index
    return FlatPolicy(h, q, g, de.values, policy)


def strategy_controller(config: LearningConfig, strategy: str, policies: dict[str, np.ndarray], classical=None):
    """The greedy controller of a trained ``strategy``: ``policies`` task -> policy (the
    flat policy under "flat", else every layer's); a hybrid strategy flies the classical
    loops ``classical`` (None: the shipped default design) where its policies choose them."""
    strategy = Strategy(strategy)
    if strategy.flat:
        return FlatController(flat_policy(config, strategy, policies["flat"]))
    if strategy.hybrid and classical is None:
        from f16rl.classical import load_loops

        classical = load_loops()
    return hierarchy(config, TOP_DOWN[0], dict(policies), options=strategy.options,
                     classical=classical if strategy.hybrid else None)
