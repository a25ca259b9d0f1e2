"""Trained controllers flown on any :class:`f16rl.plants.base.Plant`, with their internals.

Two controllers, both greedy (no exploration, no learning):

* :class:`HierarchicalController`: a stack of frozen layer policies, top to bottom
  (any contiguous tail of h -> gamma -> q -> delta_e). Each layer observes the error of
  its own variable (``err = ref - obs``), discretises it, and its action is the
  reference of the layer below; the bottom layer's action is the elevator command.
  With options a layer holds its action until a termination fires (thesis section IV.C,
  Table 5): beta_S, the discrete error state differs from the one the option started
  in; beta_T, the option has run ``max_steps`` steps; beta_B, the variable the layer
  commands (gamma, q or delta_e) is within ``bound`` of the command.
* :class:`FlatController`: one policy over (h_err, q, gamma) -> delta_e (Fig. 3).

:func:`fly` steps a plant with a reference for the top variable, velocity hold on, and
returns a :class:`Flight` with every layer's reference, observation, error, discrete
error index, action and option state at every step, for plots (Fig. 19-22).

Step order (the same as the compiled kernels): at step k the controller sees the state
x_k (x_0 = trim) and reference r_k, decides delta_e_cmd, the plant is stepped with
``u = [T_hold(x_k), delta_e_cmd]`` and returns x_{k+1}. Option terminations are tested
on x_k before the decision at step k.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Sequence

import numpy as np

from f16rl.errors import ConfigError
from f16rl.hierarchy import TOP_DOWN, layer
from f16rl.learning.discretise import Discretiser
from f16rl.model import states
from f16rl.plants.base import Plant, Termination, velocity_hold_thrust_lbf




@dataclass(frozen=True)
class OptionRule:
    """Termination of an option (Table 5). ``max_steps = 0``: no beta_T."""

    bound: float  # beta_B: |commanded variable - command| <= bound, in the command's unit
    max_steps: int = 0  # beta_T

    def __post_init__(self) -> None:
        if not self.bound >= 0.0:
            raise ConfigError(f"option bound must be >= 0 (got {self.bound})")
        if int(self.max_steps) != self.max_steps or self.max_steps < 0:
            raise ConfigError(f"option max_steps must be an integer >= 0 (got {self.max_steps})")


@dataclass(frozen=True)
class LayerPolicy:
    """One frozen layer: greedy action index per discrete error state."""

    name: str  # a layer of f16rl.hierarchy
    binning: Discretiser  # of this layer's error
    action_values: np.ndarray  # value of each action: reference of the layer below / delta_e deg
    policy: np.ndarray  # (binning.n_bins,) action index per state
    options: OptionRule | None = None
    #: hybrid HRL: action len(action_values) hands control to the layer's classical loop
    hybrid: bool = False

    def __post_init__(self) -> None:
        layer(self.name)  # ConfigError for an unknown layer
        policy = np.asarray(self.policy, dtype=np.int64)
        values = np.asarray(self.action_values, dtype=np.float64)
        if policy.shape != (self.binning.n_bins,):
            raise ConfigError(f"layer {self.name}: policy must have {self.binning.n_bins} entries, got {policy.shape}")
        top = values.size if self.hybrid else values.size - 1
        if policy.size and (policy.min() < 0 or policy.max() > top):
            raise ConfigError(f"layer {self.name}: policy actions must lie in [0, {top}]")
        object.__setattr__(self, "policy", policy)
        object.__setattr__(self, "action_values", values)

    @property
    def observed(self) -> int:
        return layer(self.name).observed_index

    @property
    def commanded(self) -> int:
        return layer(self.name).commanded_index

    @property
    def classical_action(self) -> int:
        """The action index of the classical loop (-1: not hybrid)."""
        return int(self.action_values.size) if self.hybrid else -1


class HierarchicalController:
    """Greedy stack of layers, top first; see the module docstring for the semantics.
    ``classical``: the levels' classical loops (lowest level first, as
    :func:`f16rl.learning.plain_loop.classical_command` takes them), needed when a layer is
    hybrid; every loop's integrator runs at every step, as in the kernels."""

    def __init__(self, layers: Sequence[LayerPolicy], classical=None) -> None:
        names = tuple(layer.name for layer in layers)
        if not names or names != TOP_DOWN[len(TOP_DOWN) - len(names):]:
            raise ConfigError(
                f"layers must be a contiguous tail of {' -> '.join(TOP_DOWN)} ending at q_delta_e (got {names})"
            )
        self.layers = tuple(layers)
        self.layer_names = names
        self.classical = classical
        # the law reads plain floats (numpy scalars cost ~5x per step in this Python loop)
        self._cl = None if classical is None else SimpleNamespace(
            **{k: [float(v) for v in getattr(classical, k)] for k in ("kp", "ki", "kd", "limit", "i_limit")},
            damping=[int(v) for v in classical.damping], dt_s=float(classical.dt_s))
        if classical is None and any(lay.hybrid for lay in layers):
            raise ConfigError("a hybrid layer needs the classical loops (classical=...)")
        self._levels = [layer(name).level for name in names]
        self._integ = [0.0, 0.0, 0.0]
        n = len(layers)
        # per-layer state of the running option and the internals of the last step
        self.ref = np.zeros(n)
        self.err = np.zeros(n)
        self.err_index = np.zeros(n, dtype=np.int64)
        self.action_index = np.zeros(n, dtype=np.int64)
        self.value = np.zeros(n)  # the command each layer handed down (reference below / delta_e deg)
        self.option_age = np.zeros(n, dtype=np.int64)  # steps the held action has been applied
        self.decided = np.zeros(n, dtype=bool)  # a new action was chosen this step
        self._start_index = np.zeros(n, dtype=np.int64)
        self.reset()

    def reset(self) -> None:
        self._running = np.zeros(len(self.layers), dtype=bool)
        self.option_age[:] = 0
        self._integ = [0.0, 0.0, 0.0]

    def act(self, x: np.ndarray, ref: float) -> float:
        """delta_e_cmd (deg) for state ``x`` and top-layer reference ``ref``."""
        for i, lp in enumerate(self.layers):
            err = ref - float(x[lp.observed])
            s = lp.binning.index(err)
            self.ref[i], self.err[i], self.err_index[i] = ref, err, s
            if self._must_decide(i, lp, s, x):
                self.action_index[i] = lp.policy[s]
                self._start_index[i] = s
                self.option_age[i] = 0
                self._running[i] = True
                self.decided[i] = True
            else:
                self.decided[i] = False
            self.option_age[i] += 1
            a = int(self.action_index[i])
            if self.classical is not None:
                from f16rl.learning.plain_loop import classical_command

                u = classical_command(self._levels[i], err, x, self._integ, self._cl)
                ref = u if a == lp.classical_action else float(lp.action_values[a])
            else:
                ref = float(lp.action_values[a])
            self.value[i] = ref
        return ref

    def _must_decide(self, i: int, layer: LayerPolicy, s: int, x: np.ndarray) -> bool:
        if layer.options is None or not self._running[i]:
            return True
        rule = layer.options
        if s != self._start_index[i]:  # beta_S
            return True
        if rule.max_steps and self.option_age[i] >= rule.max_steps:  # beta_T
            return True
        if self.action_index[i] == layer.classical_action:  # the classical loop has no beta_B
            return False
        command = layer.action_values[self.action_index[i]]
        return abs(float(x[layer.commanded]) - command) <= rule.bound  # beta_B


@dataclass(frozen=True)
class FlatPolicy:
    """Flat agent (Fig. 3): state (h_err, q, gamma) -> delta_e."""

    h_binning: Discretiser  # of h_err = h_ref - h, m
    q_binning: Discretiser  # of q, deg/s
    gamma_binning: Discretiser  # of gamma, deg
    action_values: np.ndarray  # delta_e_cmd per action, deg
    policy: np.ndarray  # (n_h, n_q, n_gamma) action index

    def __post_init__(self) -> None:
        policy = np.asarray(self.policy, dtype=np.int64)
        values = np.asarray(self.action_values, dtype=np.float64)
        shape = (self.h_binning.n_bins, self.q_binning.n_bins, self.gamma_binning.n_bins)
        if policy.shape != shape:
            raise ConfigError(f"flat policy must have shape {shape}, got {policy.shape}")
        if policy.min() < 0 or policy.max() >= values.size:
            raise ConfigError(f"flat policy actions must lie in [0, {values.size - 1}]")
        object.__setattr__(self, "policy", policy)
        object.__setattr__(self, "action_values", values)


class FlatController:
    """Greedy flat controller; internals in the same layout as a one-layer hierarchy."""

    layer_names = ("flat",)

    def __init__(self, flat: FlatPolicy) -> None:
        self.flat = flat
        self.ref = np.zeros(1)
        self.err = np.zeros(1)
        self.err_index = np.zeros(1, dtype=np.int64)
        self.action_index = np.zeros(1, dtype=np.int64)
        self.value = np.zeros(1)
        self.option_age = np.ones(1, dtype=np.int64)
        self.decided = np.ones(1, dtype=bool)
        self.state_index = np.zeros(3, dtype=np.int64)  # (h_err, q, gamma) bins

    def reset(self) -> None:
        pass

    def act(self, x: np.ndarray, ref: float) -> float:
        f = self.flat
        err = ref - float(x[states.H])
        i = f.h_binning.index(err)
        j = f.q_binning.index(float(x[states.Q]))
        k = f.gamma_binning.index(float(x[states.GAMMA]))
        self.state_index[:] = (i, j, k)
        self.ref[0], self.err[0], self.err_index[0] = ref, err, i
        self.action_index[0] = f.policy[i, j, k]
        self.value[0] = f.action_values[self.action_index[0]]
        return float(self.value[0])


Controller = HierarchicalController | FlatController


@dataclass
class Flight:
    """One flight: arrays over steps k = 0 .. n_steps-1 (n_steps < len(reference) if terminated).

    ``x[k]`` is the state the controller saw at step k (deviation from trim, units of
    :mod:`f16rl.model.states`); ``x_next[k]`` the state after the step. Per layer
    (columns in ``layer_names`` order): ``ref``, ``obs``, ``err`` (= ref - obs),
    ``err_index``, ``action_index``, ``action_value`` (reference handed down / delta_e
    deg), ``option_age`` (steps the action had been held, 1 = chosen this step),
    ``decided`` (a new action was chosen this step).
    """

    layer_names: tuple[str, ...]
    t_s: np.ndarray
    reference: np.ndarray
    x: np.ndarray
    x_next: np.ndarray
    u: np.ndarray  # [T_cmd lbf, delta_e_cmd deg]
    ref: np.ndarray
    obs: np.ndarray
    err: np.ndarray
    err_index: np.ndarray
    action_index: np.ndarray
    action_value: np.ndarray
    option_age: np.ndarray
    decided: np.ndarray
    termination: Termination = Termination.NONE
    plant_name: str = "?"
    meta: dict = field(default_factory=dict)

    @property
    def n_steps(self) -> int:
        return int(self.t_s.size)


def _observed_index(controller: Controller) -> list[int]:
    if isinstance(controller, FlatController):
        return [states.H]
    return [layer.observed for layer in controller.layers]


def fly(
    controller: Controller,
    plant: Plant,
    reference: np.ndarray,
    *,
    velocity_hold: bool = True,
    reset: bool = True,
) -> Flight:
    """Fly ``reference`` (of the controller's top variable, one value per step) on ``plant``.

    Stops early when the plant reports a termination (the step that crossed the limit
    is included). ``velocity_hold``: thrust from the paper's law, else thrust held at trim.
    """
    reference = np.asarray(reference, dtype=np.float64)
    n = reference.size
    n_layers = len(controller.layer_names)
    x = plant.reset() if reset else plant.state
    controller.reset()
    xs = np.zeros((n, states.N_STATES))
    xn = np.zeros((n, states.N_STATES))
    us = np.zeros((n, states.N_INPUTS))
    cols = {name: np.zeros((n, n_layers)) for name in ("ref", "obs", "err", "action_value")}
    icols = {name: np.zeros((n, n_layers), dtype=np.int64) for name in ("err_index", "action_index", "option_age")}
    decided = np.zeros((n, n_layers), dtype=bool)
    observed = _observed_index(controller)
    termination = Termination.NONE
    k_end = n
    for k in range(n):
        de_cmd = controller.act(x, float(reference[k]))
        thrust = velocity_hold_thrust_lbf(x) if velocity_hold else 0.0
        u = np.array([thrust, de_cmd])
        xs[k], us[k] = x, u
        cols["ref"][k] = controller.ref
        cols["err"][k] = controller.err
        cols["obs"][k] = [x[i] for i in observed]
        icols["err_index"][k] = controller.err_index
        icols["action_index"][k] = controller.action_index
        icols["option_age"][k] = controller.option_age
        cols["action_value"][k] = controller.value
        decided[k] = controller.decided
        x = plant.step(u)
        xn[k] = x
        termination = plant.termination
        if termination != Termination.NONE:
            k_end = k + 1
            break
    sl = slice(0, k_end)
    return Flight(
        layer_names=tuple(controller.layer_names),
        t_s=np.arange(k_end) * plant.dt_s,
        reference=reference[sl].copy(),
        x=xs[sl], x_next=xn[sl], u=us[sl],
        ref=cols["ref"][sl], obs=cols["obs"][sl], err=cols["err"][sl],
        err_index=icols["err_index"][sl], action_index=icols["action_index"][sl],
        action_value=cols["action_value"][sl], option_age=icols["option_age"][sl],
        decided=decided[sl], termination=Termination(termination), plant_name=plant.name,
    )


def bin_centres(disc: Discretiser) -> np.ndarray:
    """A representative value per bin: the midpoint of its bounds (0 for the centre bin)."""
    b = disc.bounds
    return 0.5 * (b[:-1] + b[1:])


def proportional_policy(state: Discretiser, action: Discretiser, gain: float) -> np.ndarray:
    """Stand-in policy table: in each error bin, the action nearest ``gain * bin centre``.

    A hand-built proportional law in table form, for lower layers that have not been
    trained yet and for tests; ``gain`` is in action units per error unit.
    """
    target = gain * bin_centres(state)
    return np.abs(action.values[None, :] - target[:, None]).argmin(axis=1).astype(np.int64)
