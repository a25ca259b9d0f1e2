"""Gymnasium environments of the paper's tasks: the three HRL layers and the flat task.

One env step is one 100 Hz plant step with velocity hold on. The reference is the
learning engineer's training signal (:mod:`f16rl.learning.signals`: random amplitudes in
the layer's domain, each held for twice the time-scale), drawn from ``self.np_random`` at
every reset. Episodes end with ``terminated`` when the aircraft leaves its envelope
(reason in ``info["termination"]``) and with ``truncated`` by the registry's time limit
(20 / 40 / 60 s). The step semantics are those of the compiled training kernels: the
action is applied, the plant steps, and observation and reward come from the state
after the step against the next reference sample.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from f16rl.errors import ConfigError
from f16rl.learning import signals
from f16rl.learning.config import LearningConfig, default_config
from f16rl.model import states
from f16rl.plants import Plant, Termination, make_plant, velocity_hold_thrust_lbf
from f16rl.hierarchy import TOP_DOWN, layer as hierarchy_layer
from f16rl.tasks.layers import elevator_sign, hierarchy

#: reward for a non-finite error (the kernels' value): finite, and worse than any flight
NON_FINITE_REWARD = -1e300


def _plant(plant: str | Plant, trim, plant_kwargs: dict | None) -> Plant:
    if isinstance(plant, Plant):
        return plant
    if plant not in ("linear", "jsbsim"):
        raise ConfigError(f"unknown plant {plant!r}; allowed: linear, jsbsim")
    return make_plant(plant, trim=trim, **(plant_kwargs or {}))


class _PlantEnv(gym.Env):
    metadata = {"render_modes": []}

    def _init_common(self, task: str, plant, trim, plant_kwargs, config) -> None:
        self.config: LearningConfig = config or default_config()
        self.task = task
        self.plant = _plant(plant, trim, plant_kwargs)
        t = self.config.tasks[task]
        self.timescale_s = t.timescale_s
        self.episode_steps = int(round(t.episode_s / states.DT_S))
        self._hold = signals.hold_steps(t.timescale_s)
        self._ref = np.zeros(self.episode_steps + 1)
        self._k = 0
        self._x = np.zeros(states.N_STATES)

    def _new_reference(self, domain: float) -> None:
        amps = signals.training_amplitudes(self.np_random, domain, self.episode_steps, self._hold)
        self._ref = signals.training_reference(amps, self.episode_steps, self._hold)

    def _reference(self, k: int) -> float:
        # beyond the episode (an unwrapped env stepped past its time limit) the last value holds
        return float(self._ref[min(k, self._ref.size - 1)])

    def _step_plant(self, de_cmd: float) -> Termination:
        u = np.array([velocity_hold_thrust_lbf(self._x), de_cmd])
        self._x = self.plant.step(u)
        self._k += 1
        return self.plant.termination

    def close(self) -> None:
        close = getattr(self.plant, "close", None)
        if close is not None:
            close()


class LayerEnv(_PlantEnv):
    """One HRL layer (Fig. 4): ``q_delta_e``, ``gamma_q`` or ``h_gamma``.

    The agent's action is the reference of the layer below, which runs its frozen policy
    (``lower_policies[name]``: greedy action index per error bin); a layer whose policy is
    not given runs the proportional stand-in of :mod:`f16rl.tasks.layers`.

    ==========  ====================  =============================================
    layer       observation           action (Discrete, index -> value)
    ==========  ====================  =============================================
    q_delta_e   Discrete: bin of      delta_e_cmd, deg, 25 bins over +/-12.4
                q_err, deg/s (+/-10)
    gamma_q     Discrete: bin of      q_ref, deg/s, 25 bins over +/-10
                gamma_err, deg (+/-20)
    h_gamma     Discrete: bin of      gamma_ref, deg, 25 bins over +/-20
                h_err, m (+/-250)
    ==========  ====================  =============================================

    (bins and domains: the config's discretisation table, defaults of Table 4). Error =
    reference - state; reward = -|error| in the error's unit (Table 5). ``info``: error,
    reference, the commanded lower variable ("commanded", for an agent's beta_B),
    termination name, the 9-state deviation. Keyword arguments: ``plant`` ("linear",
    "jsbsim" or a Plant), ``trim``, ``plant_kwargs``, ``config`` (LearningConfig),
    ``lower_policies``, ``lower_options`` (lower layers hold actions as options, with the
    hrl_options terminations of the config).
    """

    def __init__(self, layer: str, plant: str | Plant = "linear", *, trim=None, plant_kwargs=None,
                 config: LearningConfig | None = None, lower_policies: dict | None = None,
                 lower_options: bool = False) -> None:
        lay = hierarchy_layer(layer)  # ConfigError for an unknown layer
        self._init_common(layer, plant, trim, plant_kwargs, config)
        self.state_disc = self.config.discretisation[lay.observed].discretiser()
        self.action_disc = self.config.discretisation[lay.commanded].discretiser()
        self.observed, self.commanded = lay.observed_index, lay.commanded_index
        self.observation_space = spaces.Discrete(self.state_disc.n_bins)
        self.action_space = spaces.Discrete(self.action_disc.n_bins)
        below = TOP_DOWN.index(layer) + 1
        self.lower = None
        if below < len(TOP_DOWN):
            self.lower = hierarchy(self.config, TOP_DOWN[below], lower_policies, options=lower_options,
                                   pitch_sign=elevator_sign(self.plant))
        elif lower_policies:
            raise ConfigError("q_delta_e is the lowest layer: it takes no lower_policies")

    def _obs_info(self, term: Termination) -> tuple[int, dict]:
        ref = self._reference(self._k)
        err = ref - float(self._x[self.observed])
        info = {"error": err, "reference": ref, "commanded": float(self._x[self.commanded]),
                "termination": term.name, "state": self._x.copy()}
        return int(self.state_disc.index(err)), info

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._new_reference(self.state_disc.domain)
        self._x = self.plant.reset()
        self._k = 0
        if self.lower is not None:
            self.lower.reset()
        return self._obs_info(Termination.NONE)

    def step(self, action):
        if not self.action_space.contains(action):
            raise ValueError(f"action {action!r} is not in {self.action_space}")
        value = float(self.action_disc.values[int(action)])
        de_cmd = value if self.lower is None else self.lower.act(self._x, value)
        term = self._step_plant(de_cmd)
        obs, info = self._obs_info(term)
        err = info["error"]
        reward = -abs(err) if np.isfinite(err) else NON_FINITE_REWARD
        return obs, reward, term != Termination.NONE, False, info


class FlatAltitudeEnv(_PlantEnv):
    """The flat altitude task (Fig. 3): state (h_err, q, gamma), action delta_e.

    ===========  ==============================================================
    observation  MultiDiscrete (bin of h_err m, bin of q deg/s, bin of gamma deg);
                 frl25: 25 x 25 x 25 over +/-250 m, +/-10 deg/s, +/-20 deg;
                 frl97711: 9 x 7 x 7
    action       Discrete: delta_e_cmd deg; frl25: 25 bins, frl97711: 11 bins,
                 both over +/-5 deg (section VI.A)
    reward       -|h_err|, m
    ===========  ==============================================================

    ``table`` picks the flat discretisation ("frl25" or "frl97711", config ``flat``
    tables). Other keyword arguments as :class:`LayerEnv`.
    """

    def __init__(self, plant: str | Plant = "linear", *, table: str = "frl25", trim=None, plant_kwargs=None,
                 config: LearningConfig | None = None) -> None:
        self._init_common("flat", plant, trim, plant_kwargs, config)
        if table not in self.config.flat:
            raise ConfigError(f"unknown flat table {table!r}; allowed: {', '.join(self.config.flat)}")
        v = self.config.flat[table]
        self.h_disc, self.q_disc, self.gamma_disc, self.action_disc = (
            v[k].discretiser() for k in ("h", "q", "gamma", "delta_e"))
        self.observation_space = spaces.MultiDiscrete(
            [self.h_disc.n_bins, self.q_disc.n_bins, self.gamma_disc.n_bins])
        self.action_space = spaces.Discrete(self.action_disc.n_bins)

    def _obs_info(self, term: Termination):
        ref = self._reference(self._k)
        x = self._x
        err = ref - float(x[states.H])
        obs = np.array([self.h_disc.index(err), self.q_disc.index(float(x[states.Q])),
                        self.gamma_disc.index(float(x[states.GAMMA]))], dtype=np.int64)
        info = {"error": err, "reference": ref, "commanded": float(x[states.DELTA_E]),
                "termination": term.name, "state": x.copy()}
        return obs, info

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._new_reference(self.h_disc.domain)
        self._x = self.plant.reset()
        self._k = 0
        return self._obs_info(Termination.NONE)

    def step(self, action):
        if not self.action_space.contains(action):
            raise ValueError(f"action {action!r} is not in {self.action_space}")
        term = self._step_plant(float(self.action_disc.values[int(action)]))
        obs, info = self._obs_info(term)
        err = info["error"]
        reward = -abs(err) if np.isfinite(err) else NON_FINITE_REWARD
        return obs, reward, term != Termination.NONE, False, info
