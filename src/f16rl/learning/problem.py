"""A training problem as flat arrays: the one description both the compiled kernels and
the plain-Python reference run from (discretisers, frozen lower policies, hyper-parameters,
plant matrices), plus the per-episode random inputs drawn from the run's seed.

Random streams (:mod:`f16rl.seeding`, where the derivation is written once): a run with
seed ``seed`` has the 64-bit key ``seeding.run_key(seed)``; episode ``k`` draws from the
counter-based splitmix64 stream ``kernels.episode_key(key, k)`` (decision d: u_explore =
u(2d), u_action = u(2d+1); reference segment j: u(AMP_COUNTER+j)). The kernels draw these
numbers in place; :meth:`Problem.episode_inputs` draws the same ones with numpy
(``seeding.episode_key`` / ``seeding.uniforms``), so any single episode can be regenerated
from (seed, k).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from f16rl import seeding
from f16rl.errors import ConfigError
from f16rl.learning import kernels as K
from f16rl.learning import signals
from f16rl.hierarchy import FLAT_STATE_VARIABLES, FLAT_TASK, LAYERS, LEVELS, Strategy
from f16rl.learning.config import LearningConfig, check_task_strategy
from f16rl.learning.discretise import Discretiser
from f16rl.learning.plain_agents import schedule_tables
from f16rl.model import states
from f16rl.model.linear import LinearModel
from f16rl.plants.base import Limits

from f16rl.seeding import STREAM_EPISODES, run_key  # noqa: F401  (this module's names before f16rl.seeding)

#: the numpy twins of the kernels' stream, under their names before f16rl.seeding
_episode_key_np = seeding.episode_key
_uniforms_np = seeding.uniforms


@dataclass(frozen=True)
class EpisodeInputs:
    seed: int
    episode: int
    ref_amps: np.ndarray  # training reference amplitude per segment, unit of the reference
    u_explore: np.ndarray  # uniform [0,1) per decision: explore if < epsilon
    u_action: np.ndarray  # uniform [0,1) per decision: which random action


@dataclass(frozen=True, eq=False)
class Problem:
    """Everything the kernels (and the plain-Python path) need to train or evaluate one
    task with one strategy, grouped as the kernels take it."""

    task: str
    strategy: Strategy
    plant: K.PlantArrays
    levels: K.LevelArrays
    classical: K.ClassicalArrays
    flat: K.FlatArrays
    spec: K.LearnerSpec
    n_states: int
    n_actions: int
    state_discretisers: tuple[Discretiser, ...]
    action_discretiser: Discretiser
    timescale_s: float
    trace_capacity: int

    # the spec's scalars, read by name everywhere
    @property
    def kind(self) -> int:
        """0..2: the HRL level learned (lower levels frozen); 3: the flat task."""
        return self.spec.kind

    @property
    def options(self) -> bool:
        return self.spec.options

    @property
    def hybrid(self) -> bool:
        """The learner's last action (and each level's) is its classical loop."""
        return self.spec.hybrid

    @property
    def act_vals(self) -> np.ndarray:
        return self.spec.act_vals

    @property
    def hyper(self) -> np.ndarray:
        return self.spec.hyper

    @property
    def ref_domain(self) -> float:
        """Half-width of the tracked variable (score normaliser)."""
        return self.spec.ref_domain

    @property
    def n_steps(self) -> int:
        return self.spec.n_steps

    @property
    def hold_steps(self) -> int:
        return self.spec.hold_steps

    @property
    def n_segments(self) -> int:
        """Training reference amplitudes per episode."""
        return self.n_steps // self.hold_steps + 1

    @property
    def n_levels(self) -> int:
        """Rows of the per-step action-index array (levels 0..kind, or 1 for flat)."""
        return 1 if self.kind == 3 else self.kind + 1

    def episode_inputs(self, seed: int, episode: int) -> EpisodeInputs:
        """The random numbers the kernels draw in episode ``episode`` of run ``seed``."""
        key = seeding.episode_key(run_key(seed), episode)
        u = seeding.uniforms(key, np.arange(2 * (self.n_steps + 1), dtype=np.uint64))
        amps = self.ref_domain * (2.0 * seeding.uniforms(key, seeding.AMP_COUNTER
                                                         + np.arange(self.n_segments, dtype=np.uint64)) - 1.0)
        return EpisodeInputs(seed, episode, amps, u[0::2].copy(), u[1::2].copy())


def plant_par(model: LinearModel, limits: Limits, actuator: str = "none") -> np.ndarray:
    from f16rl.plants.registry import actuator_preset

    pp = np.zeros(K.N_PLANT_PAR)
    act = actuator_preset(actuator)
    pp[K.PP_DELAY] = act["input_delay_steps"]
    pp[K.PP_DE_RATE] = act["elevator_rate_limit_deg_s"]
    pp[K.PP_VH_GAIN] = states.VELOCITY_HOLD_GAIN_LBF_PER_MPS
    pp[K.PP_ALPHA_TRIM] = model.alpha_trim_deg
    pp[K.PP_V_TRIM] = model.V_trim_mps
    pp[K.PP_H_TRIM] = model.h_trim_m
    pp[K.PP_ALPHA_MIN] = limits.alpha_min_deg
    pp[K.PP_ALPHA_MAX] = limits.alpha_max_deg
    pp[K.PP_NZ_MIN] = limits.nz_min_g
    pp[K.PP_NZ_MAX] = limits.nz_max_g
    pp[K.PP_V_MIN] = limits.v_min_mps
    pp[K.PP_V_MAX] = limits.v_max_mps
    pp[K.PP_H_MIN] = limits.h_min_m
    return pp


def classical_arrays(loops, action_counts: list[int]) -> K.ClassicalArrays:
    """The kernels' view of classical loops ``loops`` (None: no loops, every action a
    plain one); level l's loop is action ``action_counts[l]`` (the one after its values)."""
    par = np.zeros((3, K.N_CL_PAR))
    par[:, K.CL_DT] = states.DT_S
    if loops is None:
        return K.ClassicalArrays(par, np.full(3, -1, dtype=np.int64))
    for col, name in ((K.CL_KP, "kp"), (K.CL_KI, "ki"), (K.CL_KD, "kd"), (K.CL_DAMPING, "damping"),
                      (K.CL_LIMIT, "limit"), (K.CL_I_LIMIT, "i_limit")):
        par[:, col] = np.asarray(getattr(loops, name), dtype=np.float64)
    par[:, K.CL_DT] = float(loops.dt_s)
    return K.ClassicalArrays(par, np.asarray(action_counts, dtype=np.int64))


def build_problem(config: LearningConfig, task: str, strategy: str, model: LinearModel,
                  lower_policies: dict[str, np.ndarray] | None = None, limits: Limits | None = None,
                  classical=None, timescale_model: LinearModel | None = None) -> Problem:
    """Arrays for training ``task`` with ``strategy``; lower HRL levels run ``lower_policies``
    (task name -> policy array of action indices, e.g. ``TrainResult.best_policy``). A
    hybrid strategy adds each level's classical loop of ``classical`` (per-level arrays
    ``kp, ki, kd, damping, limit, i_limit`` lowest level first and ``dt_s``, as
    :mod:`f16rl.classical` designs them; None: the shipped default design)."""
    check_task_strategy(task, strategy)
    strategy = Strategy(strategy)
    agent = config.agent(strategy, task)
    options = strategy.options
    hybrid = strategy.hybrid
    if hybrid and classical is None:
        from f16rl.classical import load_loops

        classical = load_loops()
    kind = 3 if task == FLAT_TASK else LAYERS.index(task)
    lower_policies = dict(lower_policies or {})
    phi, gam = model.rk4(states.DT_S)

    lv_edges = np.zeros((3, K.MAX_BINS))
    lv_nedges = np.zeros(3, dtype=np.int64)
    lv_vals = np.zeros((3, K.MAX_BINS))
    lv_pol = np.zeros((3, K.MAX_BINS), dtype=np.int64)
    lv_bound = np.zeros(3)
    lv_tmax = np.zeros(3, dtype=np.int64)
    for lay in LEVELS:
        level = lay.level
        sd = config.discretisation[lay.observed].discretiser()
        ad = config.discretisation[lay.commanded].discretiser()
        lv_edges[level, : sd.n_bins - 1] = sd.edges
        lv_nedges[level] = sd.n_bins - 1
        lv_vals[level, : ad.n_bins] = ad.values
        if kind != 3 and level < kind:
            name = lay.name
            pol = lower_policies.get(name)
            if pol is None:
                raise ConfigError(f"task {task!r} needs lower_policies[{name!r}] (train {name} first)")
            pol = np.asarray(pol)
            n_act = ad.n_bins + (1 if hybrid else 0)  # hybrid: + the classical loop
            if pol.shape != (sd.n_bins,) or pol.min() < 0 or pol.max() >= n_act:
                raise ConfigError(f"lower_policies[{name!r}] must be {sd.n_bins} action indices in [0, {n_act})")
            lv_pol[level, : sd.n_bins] = pol
            if options:
                lower = config.agent(strategy, name)
                lv_bound[level] = lower.bound
                lv_tmax[level] = lower.max_steps

    fl_edges = np.zeros((3, K.MAX_BINS))
    fl_nedges = np.zeros(3, dtype=np.int64)
    fl_nbins = np.ones(3, dtype=np.int64)
    if kind == 3:
        fv = config.flat[strategy]
        state_d = tuple(fv[v].discretiser() for v in FLAT_STATE_VARIABLES)
        action_d = fv["delta_e"].discretiser()
        for i, d in enumerate(state_d):
            fl_edges[i, : d.n_bins - 1] = d.edges
            fl_nedges[i] = d.n_bins - 1
            fl_nbins[i] = d.n_bins
        ref_domain = fv["h"].domain
    else:
        lay = LEVELS[kind]
        state_d = (config.discretisation[lay.observed].discretiser(),)
        action_d = config.discretisation[lay.commanded].discretiser()
        ref_domain = config.discretisation[lay.observed].domain
    n_states = int(np.prod([d.n_bins for d in state_d]))

    hy = np.zeros(K.N_HYPER)
    hy[K.HY_ALPHA0] = agent.alpha0
    hy[K.HY_ALPHA_MIN] = agent.alpha_min
    hy[K.HY_LAM_ALPHA] = agent.lambda_alpha
    hy[K.HY_EPS0] = agent.eps0
    hy[K.HY_EPS_MIN] = agent.eps_min
    hy[K.HY_LAM_EPS] = agent.lambda_epsilon
    hy[K.HY_DISCOUNT] = agent.discount
    hy[K.HY_TRACE_LAMBDA] = agent.trace_lambda
    hy[K.HY_TRACE_CUT] = config.training.trace_cut
    # a bound of 0 means beta_B is off: -1 can never be reached by |error| <= bound
    hy[K.HY_BOUND] = agent.bound if (options and agent.bound > 0.0) else -1.0
    hy[K.HY_MAX_STEPS] = agent.max_steps if options else 0
    hy[K.HY_MAX_ERR] = ref_domain
    hy[K.HY_TERM_PENALTY] = 1.0 if config.training.termination_penalty == "remaining" else 0.0
    lv_bound = np.where(lv_bound > 0.0, lv_bound, -1.0)

    n_actions = action_d.n_bins + (1 if hybrid else 0)  # hybrid: + the classical loop
    tab = np.array(schedule_tables(agent.lambda_alpha, agent.lambda_epsilon, n_actions,
                                   hy[K.HY_DISCOUNT] * hy[K.HY_TRACE_LAMBDA], config.training.trace_cut),
                   dtype=np.float64)
    task_cfg = config.tasks[task]
    # Table 5's, or the thesis' rule on the modes of the aircraft's nominal model (``timescale_model``,
    # None: the committed JSBSim trim's; never the changed model of an adaptation study)
    timescale_s = config.timescale_s(task, timescale_model)
    n_steps = int(round(task_cfg.episode_s / states.DT_S))
    spec = K.LearnerSpec(kind, options, hybrid, np.array(action_d.values, dtype=np.float64), hy, tab,
                         float(ref_domain), int(signals.hold_steps(timescale_s)), n_steps)
    counts = [config.discretisation[lay.commanded].bins for lay in LEVELS]
    return Problem(
        task, strategy, K.PlantArrays(phi, gam, plant_par(model, limits or Limits(), config.actuator)),
        K.LevelArrays(lv_edges, lv_nedges, lv_vals, lv_pol, lv_bound, lv_tmax),
        classical_arrays(classical if hybrid else None, counts), K.FlatArrays(fl_edges, fl_nedges, fl_nbins),
        spec, n_states, n_actions, state_d, action_d, timescale_s,
        config.training.trace_capacity,
    )


def table_shape(config: LearningConfig, task: str, strategy: str) -> tuple[int, int]:
    """(states, actions) of the Q-table of ``task`` trained with ``strategy`` under ``config``:
    what :func:`build_problem` makes, without a model (a saved table is checked against it)."""
    check_task_strategy(task, strategy)
    strategy = Strategy(strategy)
    if task == FLAT_TASK:
        fv = config.flat[strategy]
        n_states = int(np.prod([fv[v].discretiser().n_bins for v in FLAT_STATE_VARIABLES]))
        n_actions = fv["delta_e"].discretiser().n_bins
    else:
        lay = LEVELS[LAYERS.index(task)]
        n_states = config.discretisation[lay.observed].discretiser().n_bins
        n_actions = config.discretisation[lay.commanded].discretiser().n_bins
    return n_states, n_actions + (1 if strategy.hybrid else 0)  # hybrid: + the classical loop


def new_tables(p: Problem, q0: np.ndarray | None = None,
               restart: tuple[float, float] | None = None) -> K.Tables:
    """A learner's tables for ``p``: Q zero (or a copy of ``q0``), no visits, the Eq. 9
    schedules at the config's alpha0 / epsilon0 (or at ``restart`` = (alpha, epsilon))."""
    shape = (p.n_states, p.n_actions)
    alpha0, eps0 = restart if restart is not None else (p.hyper[K.HY_ALPHA0], p.hyper[K.HY_EPS0])
    t = empty_tables(p.n_states, p.n_actions, alpha0, eps0)
    if q0 is not None:
        q0 = np.asarray(q0, dtype=np.float64)
        if q0.shape != shape:
            raise ConfigError(f"Q-table of {p.task} has shape {q0.shape}, the config needs {shape}")
        t.Q[:] = q0
    return t


def empty_tables(n_states: int, n_actions: int, alpha0: float, eps0: float) -> K.Tables:
    """Tables with Q 0, no visits and the schedules at alpha0 / eps0 (also the pendulum study's)."""
    shape = (n_states, n_actions)
    return K.Tables(np.zeros(shape), np.zeros(shape), np.zeros(n_states), np.zeros(shape, dtype=np.int64),
                    np.full(shape, float(alpha0)), np.full(n_states, float(eps0)))


def new_traces(p: Problem) -> K.Traces:
    cap = p.trace_capacity
    return K.Traces(np.zeros(cap, dtype=np.int64), np.zeros(cap, dtype=np.int64), np.zeros(cap),
                    np.zeros(cap, dtype=np.int64))


def greedy_policy(Q: np.ndarray) -> np.ndarray:
    """Eq. 3: per state the best action among the non-zero (explored) Q-values; action 0
    where nothing was explored."""
    Q = np.ascontiguousarray(Q, dtype=np.float64)
    out = np.empty(Q.shape[0], dtype=np.int64)
    K.greedy_masked(Q, out)  # np.argmax(np.where(Q != 0.0, Q, -np.inf), axis=1), compiled
    return out
