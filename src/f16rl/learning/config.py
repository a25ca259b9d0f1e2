"""Learning configuration: frozen dataclasses loaded from TOML and validated at load.

The default (``f16rl/data/learning_default.toml``) is the paper's Table 4 and Table 5.
Every user mistake (unknown key, even or zero bins, empty domain, lambda outside [0, 1],
unknown plant, strategy or task) raises :class:`f16rl.errors.ConfigError` naming the file,
the section and the key and what was expected (the one loader, :mod:`f16rl.settings`).
"""

from __future__ import annotations

import copy
import functools
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from f16rl import settings as S
from f16rl.errors import ConfigError
from f16rl.plants.registry import ACTUATOR_PRESETS, NO_ACTUATOR, PLANT_NAMES, check_plant_name
from f16rl.settings import Where
from f16rl.hierarchy import AGENT_STRATEGIES, FLAT_STRATEGIES, FLAT_TASK, LAYER_STRATEGIES, LAYERS, TASKS, Strategy
from f16rl.learning.discretise import Discretiser

PLANTS: tuple[str, ...] = PLANT_NAMES  # the registry's names (f16rl.plants.registry)
VARIABLES: tuple[str, ...] = ("h", "gamma", "q", "delta_e")
#: Bounds of the config numbers (a value outside gives ConfigError at load, before any run folder
#: exists; without them a tiny episode hung the trainer and huge values exhausted memory):
#: half-width of a variable's domain, in its unit: altitude 10 km, flight path angle 90 deg,
#: pitch rate 180 deg/s, elevator 25 deg (the actuator's limit)
DOMAIN_MAX: dict[str, float] = {"h": 10_000.0, "gamma": 90.0, "q": 180.0, "delta_e": 25.0}
#: a task's time-scale: at least one 10 ms step; at most 60 s, as the evaluation signals last
#: 10 time-scales (10 minutes of flight per signal at the bound)
TIMESCALE_S = (0.01, 60.0)
#: an episode: at least 1 s (100 steps; 0.001 s rounds to 0 steps and no sample is ever counted,
#: so training never ends), at most 10 minutes (60000 steps of arrays per episode)
EPISODE_S = (1.0, 600.0)
#: sample counts: an evaluation (four signals of 10 time-scales) at most every 1000 samples;
#: a training cap up to 1e10 (the full FRL25 run is 1.2e8)
EVAL_EVERY_SAMPLES = (1000, 1_000_000_000)
MAX_SAMPLES = (0, 10_000_000_000)  # 0: the thesis protocol's stop (f16rl.thesis.protocol_stop)
MIN_EVALUATIONS = (1, 10_000)
#: trace buffer entries: a trace lives log(cut)/log(discount*lambda) steps (44 at the defaults,
#: ~4600 at discount*lambda = 0.999); 1e9 would allocate gigabytes per agent
TRACE_CAPACITY = (1, 10_000)
#: Eq. 9 decay exponents per visit: 1 halves alpha/epsilon at every visit already
DECAY_LAMBDA_MAX = 1.0
#: beta_B in the commanded variable's unit (deg, deg/s); beta_T in steps, at most an episode
OPTION_BOUND_MAX = 100.0
OPTION_MAX_STEPS = 60_000
#: training.termination_penalty: what an envelope exit bootstraps in the learner's update
#: ("remaining": the discounted return of the rest of the episode at the maximum error, as
#: Eq. 10 scores the steps not flown, and every step's reward bounded at that maximum error,
#: so that no flight beyond the domain is worse than a crash; "none": 0, the plain terminal
#: update, rewards unbounded)
TERMINATION_PENALTIES: tuple[str, ...] = ("remaining", "none")
#: tasks.timescales: where each task's time-scale (training step hold, evaluation signal length)
#: comes from. "aircraft": the thesis' rule 1.5/omega_n (Sec. IV.A) on the modes of this aircraft,
#: the committed trim's linear model (f16rl.aircraft.modes.rule_timescales), whatever model a
#: problem is then built on (a controller keeps its signals when an adaptation study changes the
#: aircraft under it; the tests' hand-built models fly the same signals); "thesis": the numbers of
#: the tasks.<task>.timescale_s entries (the packaged config holds the thesis' Table 5 values,
#: derived from its own aircraft). A config without the key (run.json of runs made before it)
#: is "thesis": those runs resume as they were made.
TIMESCALE_SETTINGS: tuple[str, ...] = ("aircraft", "thesis")


@dataclass(frozen=True)
class VariableConfig:
    bins: int
    domain: float  # half-width, in the variable's unit (m, deg, deg/s)
    scale: float = 1.0  # Fig. 5 scaling factor d

    def discretiser(self) -> Discretiser:
        return Discretiser(self.bins, self.domain, self.scale)


@dataclass(frozen=True)
class AgentConfig:
    alpha0: float
    alpha_min: float
    lambda_alpha: float
    eps0: float
    eps_min: float
    lambda_epsilon: float
    discount: float = 0.99
    trace_lambda: float = 0.9  # Q(lambda); unused with options
    bound: float = 0.0  # beta_B, unit of the commanded variable; 0 = off
    max_steps: int = 0  # beta_T in 10 ms steps; 0 = off


@dataclass(frozen=True)
class TaskConfig:
    timescale_s: float
    episode_s: float


@dataclass(frozen=True)
class TrainingConfig:
    eval_every_samples: int = 12000
    convergence_threshold: float = 0.98
    min_evaluations: int = 3
    max_samples: int = 0  # 0: the thesis protocol's stop (f16rl.thesis.protocol_stop); else a cap
    trace_cut: float = 0.01
    trace_capacity: int = 64
    termination_penalty: str = "none"  # one of TERMINATION_PENALTIES (docs/results.md section 8)


@dataclass(frozen=True)
class LearningConfig:
    training: TrainingConfig
    discretisation: dict[str, VariableConfig]  # h, gamma, q, delta_e (HRL layers)
    flat: dict[str, dict[str, VariableConfig]]  # flat strategy -> h, q, gamma, delta_e
    tasks: dict[str, TaskConfig]
    agents: dict[str, dict[str, AgentConfig]]  # strategy -> task -> agent
    plant: str = PLANT_NAMES[0]  # the registry's default, the linear training model
    timescales: str = "thesis"  # one of TIMESCALE_SETTINGS
    #: the linear training model's actuator (plants.registry.actuator_preset): "none" (the
    #: thesis's model, the default) or an aircraft's input delay and elevator rate limit
    actuator: str = "none"

    def timescale_s(self, task: str, model=None) -> float:
        """The time-scale (s) of ``task`` by the ``timescales`` setting (TIMESCALE_SETTINGS); with
        "aircraft", from ``model``'s modes (None: the committed JSBSim trim's linear model)."""
        if self.timescales == "thesis":
            return self.tasks[task].timescale_s
        return derived_timescales(model)[task]

    def timescales_s(self, model=None) -> dict[str, float]:
        """Every task's time-scale (s) (see :meth:`timescale_s`)."""
        return {t: self.timescale_s(t, model) for t in self.tasks}

    def agent(self, strategy: str, task: str) -> AgentConfig:
        """The agent settings ``strategy`` learns ``task`` with (a hybrid strategy: its HRL
        counterpart's, :attr:`f16rl.hierarchy.Strategy.agent_strategy`)."""
        check_task_strategy(task, strategy)
        strategy = Strategy(strategy).agent_strategy
        try:
            return self.agents[strategy][task]
        except KeyError:
            raise ConfigError(f"config has no agents.{strategy}.{task} table") from None

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        for name, strat in d["agents"].items():
            for a in strat.values():
                if name != "hrl_options":
                    del a["bound"], a["max_steps"]
                a["alpha"] = [a.pop("alpha0"), a.pop("alpha_min")]
                a["epsilon"] = [a.pop("eps0"), a.pop("eps_min")]
        d["run"] = {"plant": d.pop("plant")}
        actuator = d.pop("actuator")
        if actuator != NO_ACTUATOR:  # (absent when none: such configs write what they always wrote)
            d["run"]["actuator"] = actuator
        d["tasks"]["timescales"] = d.pop("timescales")
        return d


def derived_timescales(model=None) -> dict[str, float]:
    """The tasks' time-scales by the thesis' rule on ``model``'s modes (None: the committed
    trim's linear model, read once per trim file version); ConfigError if the model has no
    short period and phugoid or a time-scale falls outside TIMESCALE_S."""
    if model is None:
        from f16rl.model.trimfile import default_trim_path

        st = default_trim_path().stat()
        return dict(_committed_timescales(st.st_mtime_ns, st.st_size))
    return _derive(model)


@functools.lru_cache(maxsize=4)
def _committed_timescales(mtime_ns: int, size: int) -> tuple[tuple[str, float], ...]:
    from f16rl.model.trimfile import load_trim

    return tuple(_derive(load_trim().linear_model).items())


def _derive(model) -> dict[str, float]:
    from f16rl.aircraft.modes import rule_timescales

    try:
        out = rule_timescales(model)
    except ValueError as exc:
        raise ConfigError(f"tasks.timescales = 'aircraft': {exc}; set tasks.timescales = 'thesis'") from None
    lo, hi = TIMESCALE_S
    for t, v in out.items():
        if not lo <= v <= hi:
            raise ConfigError(f"tasks.timescales = 'aircraft': the {t} time-scale 1.5/omega_n = {v} s of this "
                              f"model is outside [{lo}, {hi}] s; set tasks.timescales = 'thesis'")
    return out


def check_task_strategy(task: str, strategy: str) -> None:
    if task not in TASKS:
        raise ConfigError(f"unknown task {task!r}; allowed: {', '.join(TASKS)}")
    allowed = FLAT_STRATEGIES if task == FLAT_TASK else LAYER_STRATEGIES
    if strategy not in allowed:
        raise ConfigError(f"strategy {strategy!r} does not apply to task {task!r}; allowed: {', '.join(allowed)}")


def check_plant(plant: str) -> None:
    if plant not in PLANTS:
        check_plant_name(plant, "plant")


def _variable(where: Where, d: dict, variable: str) -> VariableConfig:
    return S.load_dataclass(VariableConfig, where, d, {
        "bins": S.Int(1, 255, odd=True),  # odd: a bin centred on zero
        "domain": S.Num(0.0, DOMAIN_MAX[variable], lo_open=True),
        "scale": S.Num(0.0, 1.0, lo_open=True)})


_AGENT_KEYS = ("alpha", "lambda_alpha", "epsilon", "lambda_epsilon", "discount", "trace_lambda", "bound", "max_steps")
_AGENT_SPECS: dict[str, S.Spec] = {
    "alpha": S.Pair(0.0, 1.0), "epsilon": S.Pair(0.0, 1.0),
    "lambda_alpha": S.Num(0.0, DECAY_LAMBDA_MAX), "lambda_epsilon": S.Num(0.0, DECAY_LAMBDA_MAX),
    "discount": S.Num(0.0, 1.0), "trace_lambda": S.Num(0.0, 1.0),
    "bound": S.Num(0.0, OPTION_BOUND_MAX), "max_steps": S.Int(0, OPTION_MAX_STEPS),
}


def _agent(where: Where, d: dict, options: bool) -> AgentConfig:
    S.check_keys(where, d, _AGENT_KEYS, ("alpha", "lambda_alpha", "epsilon", "lambda_epsilon"))
    v = {k: _AGENT_SPECS[k].check(where, k, d[k]) for k in _AGENT_KEYS if k in d}
    for k in ("bound", "max_steps"):
        if k in v and not options:
            raise where.error(k, f"{'beta_B' if k == 'bound' else 'beta_T'} applies only to strategy hrl_options")
    (a0, amin), (e0, emin) = v.pop("alpha"), v.pop("epsilon")
    return AgentConfig(alpha0=a0, alpha_min=amin, eps0=e0, eps_min=emin, **v)


_TRAINING_SPECS: dict[str, S.Spec] = {
    "eval_every_samples": S.Int(*EVAL_EVERY_SAMPLES), "convergence_threshold": S.Num(0.0, 1.0),
    "min_evaluations": S.Int(*MIN_EVALUATIONS), "max_samples": S.Int(*MAX_SAMPLES),
    "trace_cut": S.Num(0.0, 1.0, lo_open=True), "trace_capacity": S.Int(*TRACE_CAPACITY),
    "termination_penalty": S.Str(TERMINATION_PENALTIES),
}
_TASK_SPECS: dict[str, S.Spec] = {"timescale_s": S.Num(*TIMESCALE_S), "episode_s": S.Num(*EPISODE_S)}


def config_from_dict(raw: dict[str, Any], source: str = "config") -> LearningConfig:
    """Validate a parsed TOML document (``source``: its file, for the messages) into a
    :class:`LearningConfig`."""
    top = Where(source)
    raw = copy.deepcopy(S.document(top, raw))
    S.check_keys(top, raw, ("training", "discretisation", "flat", "tasks", "agents", "run"),
                 ("discretisation", "flat", "tasks", "agents"))
    training = S.load_dataclass(TrainingConfig, top.at("training"), S.table(top, raw, "training", False),
                                _TRAINING_SPECS)

    where = top.at("discretisation")
    disc_raw = S.table(top, raw, "discretisation")
    S.check_keys(where, disc_raw, VARIABLES, VARIABLES)
    disc = {k: _variable(where.at(k), S.table(where, disc_raw, k), k) for k in disc_raw}

    where = top.at("flat")
    flat_raw = S.table(top, raw, "flat")
    S.check_keys(where, flat_raw, FLAT_STRATEGIES, FLAT_STRATEGIES)
    flat = {}
    for s in flat_raw:
        tab = S.table(where, flat_raw, s)
        S.check_keys(where.at(s), tab, VARIABLES, VARIABLES)
        flat[s] = {k: _variable(where.at(s).at(k), S.table(where.at(s), tab, k), k) for k in tab}
    for s, tab in flat.items():
        n = tab["h"].bins * tab["q"].bins * tab["gamma"].bins * tab["delta_e"].bins
        if n > 50_000_000:
            raise where.error(s, f"a Q-table of {n} entries is too large (at most 50000000)")

    where = top.at("tasks")
    tasks_raw = S.table(top, raw, "tasks")
    S.check_keys(where, tasks_raw, TASKS + ("timescales",), TASKS)
    timescales = S.value(where, tasks_raw, "timescales", S.Str(TIMESCALE_SETTINGS), "thesis")
    tasks = {t: S.load_dataclass(TaskConfig, where.at(t), S.table(where, tasks_raw, t), _TASK_SPECS)
             for t in tasks_raw if t != "timescales"}

    where = top.at("agents")
    agents_raw = S.table(top, raw, "agents")
    S.check_keys(where, agents_raw, AGENT_STRATEGIES, AGENT_STRATEGIES)
    agents = {}
    for s in agents_raw:
        tab = S.table(where, agents_raw, s)
        allowed = ("flat",) if s in FLAT_STRATEGIES else LAYERS
        S.check_keys(where.at(s), tab, allowed, allowed)
        agents[s] = {t: _agent(where.at(s).at(t), S.table(where.at(s), tab, t), Strategy(s).options) for t in tab}

    run = S.table(top, raw, "run", False)
    S.check_keys(top.at("run"), run, ("plant", "actuator"))
    plant = S.value(top.at("run"), run, "plant", S.Str(PLANTS), PLANT_NAMES[0])
    actuator = S.value(top.at("run"), run, "actuator", S.Str(ACTUATOR_PRESETS), NO_ACTUATOR)
    return LearningConfig(training, disc, flat, tasks, agents, plant, timescales, actuator)


#: a config file is a few kB; anything past this is not one (f16rl.settings.MAX_BYTES)
MAX_CONFIG_BYTES = S.MAX_BYTES


def load_config(path: str | Path | None = None) -> LearningConfig:
    """Load and validate a TOML file (default: the paper's Table 4-5 configuration); every
    mistake is a one-line ConfigError naming the file, section and key (f16rl.settings)."""
    raw, source = S.load_toml(path, "data/learning_default.toml", "learning config")
    return config_from_dict(raw, source)


def default_config() -> LearningConfig:
    return load_config(None)


def command_limits(config: LearningConfig | None = None) -> tuple[float, ...]:
    """The hierarchy's command ranges, level order: the learning config's action domains
    (delta_e deg for q_delta_e, q deg/s for gamma_q, gamma deg for h_gamma); what the classical
    design (:func:`f16rl.classical.design.design`) limits each loop's command to."""
    from f16rl.hierarchy import LEVELS

    cfg = config or default_config()
    return tuple(float(cfg.discretisation[lay.commanded].domain) for lay in LEVELS)
