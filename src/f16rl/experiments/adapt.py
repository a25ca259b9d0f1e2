"""Adaptation studies: change the aircraft under a trained controller, keep learning online,
measure the recovery (thesis Part I section VII's open question).

Online learning continues from the paper run's trained (best) Q-tables. ``train()`` always
starts from empty tables, so the continuation is written here on the same pieces it uses
(:func:`f16rl.learning.problem.build_problem`, the compiled ``kernels.train_batch`` on the
linear plant, the Python agent of ``learning.reference_episode`` around the JSBSim plant)
with the same random-stream rules, episode and sample semantics and layer evaluations.

Schedule. The paper trains the hierarchy bottom-up, one layer at a time, on top of frozen
lower policies; online, the learning layers take turns (round robin, bottom-up) for
``round_samples`` samples each. A turn is a short training run: the layer's deployed
policy is scored first (its four evaluation signals on the current plant, as in
training), then evaluations every ``eval_every_samples``; at the end of the turn the layer
deploys the best evaluated policy (the deployed one included, so a turn never makes the
layer worse by its own evaluation). The six-task validation score of the whole controller
is taken after every turn: that is the recovery curve.

Schedules of alpha and epsilon (Eq. 9). The trained visit counts leave the learning rate
of the visited states at its floor (0.01) and no exploration: the agent cannot adapt.
Restarting them at the config's alpha0 = epsilon0 = 1 overwrites the trained Q-values within
one evaluation interval (measured: the q_delta_e layer score fell from -12 to -30..-70 and
stayed there for 300k samples). So the adapting agent keeps its Q-values and restarts both
tables at ``alpha_restart`` / ``eps_restart`` (default 0.05 / 0.02; probed 0.1/0.1 and
0.02/0.05 as worse), from where Eq. 9 decays them per visit as in training. A fresh agent
uses the config's own schedules (training from scratch, as in the paper).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable

import numpy as np

from f16rl.errors import ConfigError
from f16rl.experiments.adapt_scenarios import Condition
from f16rl.learning import kernels as K
from f16rl.learning.config import LAYERS, LearningConfig
from f16rl.learning.problem import AgentArrays, Problem, build_problem, greedy_policy, run_key
from f16rl.learning.scoring import policy_change
from f16rl.plants.base import Plant
from f16rl.learning.trainer import EpisodeInfo, EvaluationPoint, evaluate_policy, evaluate_policy_on_plant

CONTROLLERS = ("hrl", "hrl_options", "frl25", "frl97711")
#: "within 5 % of the pre-change score"
RECOVERY_TOLERANCE = 0.05


# -- trained controllers of a paper run ------------------------------------------------

@dataclass(frozen=True, eq=False)
class TrainedController:
    strategy: str
    config: LearningConfig
    q: dict[str, np.ndarray]  # task -> best Q-table
    policy: dict[str, np.ndarray]  # task -> its policy
    stages: dict[str, str]  # task -> stage name it came from
    run_dir: Path
    seed: int

    @property
    def tasks(self) -> tuple[str, ...]:
        return ("flat",) if self.strategy in ("frl25", "frl97711") else LAYERS


def load_controller(run_dir: str | Path, strategy: str) -> TrainedController:
    """The best trained stages of ``strategy`` in paper run folder ``run_dir``."""
    from f16rl.experiments import paper
    from f16rl.learning.qtable_io import load_qtable

    if strategy not in CONTROLLERS:
        raise ConfigError(f"unknown controller {strategy!r}; allowed: {', '.join(CONTROLLERS)}")
    run_dir = Path(run_dir)
    if not (run_dir / paper.RUN_FILE).is_file():
        raise ConfigError(f"{run_dir} is not a paper run folder (no {paper.RUN_FILE}); run f16rl paper first")
    run = paper.prepare_run(run_dir.parent, resume=run_dir.name)
    for name, *_ in paper.training_stages(run.settings):
        st = paper.load_stage(run_dir, name)
        if st is not None:
            run.stages[name] = st
    tasks = ("flat",) if strategy in ("frl25", "frl97711") else LAYERS
    q, pol, names = {}, {}, {}
    for task in tasks:
        best = run.best(strategy, task)
        if best is None:
            have = ", ".join(run.controllers()) or "none"
            raise ConfigError(f"{run_dir} has no trained {strategy} controller ({task} not trained); "
                              f"trained controllers: {have}")
        saved = load_qtable(paper.stage_path(run_dir, best.name, ".npz"))
        q[task], pol[task], names[task] = np.asarray(saved.q), np.asarray(saved.policy), best.name
    return TrainedController(strategy, run.config, q, pol, names, run_dir, run.seed)


def parse_layers(spec: str, strategy: str) -> tuple[str, ...]:
    """``all`` or a comma list of layer names -> learning tasks, bottom-up."""
    tasks = ("flat",) if strategy in ("frl25", "frl97711") else LAYERS
    if spec == "all":
        return tasks
    names = [s.strip() for s in spec.split(",") if s.strip()]
    bad = [n for n in names if n not in tasks]
    if bad or not names:
        raise ConfigError(f"--layers for {strategy}: unknown {', '.join(bad) or '(empty)'}; "
                          f"allowed: all or {','.join(tasks)}")
    return tuple(t for t in tasks if t in names)


def build_controller(config: LearningConfig, strategy: str, policies: dict[str, np.ndarray]):
    from f16rl.tasks.controller import FlatController
    from f16rl.tasks.layers import flat_policy, hierarchy

    if strategy in ("frl25", "frl97711"):
        return FlatController(flat_policy(config, strategy, policies["flat"]))
    return hierarchy(config, "h_gamma", dict(policies), options=strategy == "hrl_options")


# -- plants ----------------------------------------------------------------------------

class Env:
    """One aircraft condition: its plant, the linear model the problems are built from, and
    the two scorers (layer evaluation, six-task validation)."""

    def __init__(self, cond: Condition, config: LearningConfig, strategy: str) -> None:
        from f16rl.model.trimfile import load_trim
        from f16rl.plants import make_plant

        self.cond, self.config, self.strategy = cond, config, strategy
        if cond.default_trim:
            base = load_trim().linear_model
        else:
            from f16rl.aircraft.operating import linear_model_for
            from f16rl.model.states import FT_TO_M

            # re-trimmed and re-linearised by JSBSim at the new altitude and speed
            base = linear_model_for(None, h_m=cond.altitude_ft * FT_TO_M, V_mps=cond.speed_fps * FT_TO_M)
        if cond.plant == "linear":
            self.plant = make_plant("linear", trim=base, dynamics=cond.dynamics)
            self.model = self.plant.model  # the model in effect: scaled / re-linearised
            self.stepper = None
        else:
            from f16rl.aircraft.trim import TrimCondition
            from f16rl.learning.reference_episode import PlantStepper

            trim = None if cond.default_trim else TrimCondition(cond.altitude_ft, cond.speed_fps)
            self.plant = make_plant("jsbsim", trim=trim, dynamics=cond.dynamics)
            # on JSBSim the Python loop takes only the velocity-hold gain from the problem's model
            self.model = base
            self.stepper = PlantStepper(self.plant)

    def problem(self, task: str, lower: dict[str, np.ndarray]) -> Problem:
        return build_problem(self.config, task, self.strategy, self.model, lower)

    def layer_scores(self, p: Problem, policy: np.ndarray) -> tuple[float, ...]:
        if self.stepper is None:
            return evaluate_policy(p, policy)
        return evaluate_policy_on_plant(p, policy, self.plant)

    def validate(self, controller, name: str = "controller"):
        from f16rl.experiments.validation import fly_validation

        return fly_validation(controller, self.plant, controller_name=name)

    def close(self) -> None:
        if hasattr(self.plant, "close"):
            self.plant.close()


# -- one learning layer ----------------------------------------------------------------

class Layer:
    """A layer's learner (tables, episode counter, random stream) and its deployed policy."""

    def __init__(self, task: str, q0: np.ndarray, seed: int, learn: bool,
                 restart: tuple[float, float] | None = None) -> None:
        self.task, self.learn, self.seed = task, learn, int(seed)
        self.restart = restart  # (alpha, epsilon) the Eq. 9 tables restart at; None: config's
        self.q0 = np.array(q0, dtype=np.float64)
        self.policy = greedy_policy(self.q0)
        self.key = run_key(self.seed)
        self.episodes = 0
        self._kernel: AgentArrays | None = None
        self._agent = None

    def _tables_for(self, p: Problem, python: bool) -> None:
        if self.q0.shape != (p.n_states, p.n_actions):
            raise ConfigError(f"Q-table of {self.task} has shape {self.q0.shape}, the config needs "
                              f"{(p.n_states, p.n_actions)}")
        if python and self._agent is None:
            from f16rl.learning.reference_episode import make_agent

            self._agent = make_agent(p)
            self._agent.Q = self.Q().tolist()
            if self.restart is not None:
                self._agent.A = [[self.restart[0]] * p.n_actions for _ in range(p.n_states)]
                self._agent.E = [self.restart[1]] * p.n_states
            self._kernel = None
        elif not python and self._kernel is None:
            q = self.Q()
            self._kernel = AgentArrays.new(p)  # fresh Eq. 9 schedules (module docstring)
            self._kernel.Q[:] = q
            if self.restart is not None:
                self._kernel.A[:] = self.restart[0]
                self._kernel.E[:] = self.restart[1]
            self._agent = None

    def Q(self) -> np.ndarray:
        if self._kernel is not None:
            return self._kernel.Q.copy()
        if self._agent is not None:
            return np.array(self._agent.Q)
        return self.q0.copy()

    def schedules(self) -> tuple[np.ndarray, np.ndarray]:
        if self._kernel is not None:
            return self._kernel.A, self._kernel.E
        return tuple(np.asarray(a) for a in self._agent.schedule_arrays())

    def episode(self, p: Problem, env: Env) -> tuple[EpisodeInfo, int, int, float]:
        """One training episode; (info, explorations, decisions, sum |td|)."""
        if env.stepper is None:
            self._tables_for(p, python=False)
            tables, traces = self._kernel.kernel_args()
            args = (p.kind, p.options, p.phi, p.gam, p.pp, p.lv_edges, p.lv_nedges, p.lv_vals, p.lv_pol, p.lv_bound,
                    p.lv_tmax, p.fl_edges, p.fl_nedges, p.fl_nbins, p.act_vals) + tables + (p.hyper, p.tab) + traces
            amps = np.zeros(p.n_segments)
            acts = np.zeros((p.n_levels, p.n_steps), dtype=np.uint8)
            big = 1 << 62
            _, ns, n, nexp, ndec, td, n, term, ns, ret = K.train_batch(
                *args, self.key, self.episodes, 1, p.ref_domain, p.hold_steps, p.n_steps, 0, 0, big, big, amps, acts)
            acts = acts[:, :n].copy()
        else:
            from f16rl.learning.reference_episode import run_episode

            self._tables_for(p, python=True)
            inp = p.episode_inputs(self.seed, self.episodes)
            st: dict = {}
            n, term, ns, acts_l = run_episode(p, self._agent, inp, plant=env.stepper, stats=st)
            nexp, td, ret, amps = st["explorations"], st["td_abs"], st["episode_return"], inp.ref_amps
            ndec = ns if not p.options else max(ns, 1)
            acts = np.array(acts_l, dtype=np.uint8)[:, :n]
        info = EpisodeInfo(self.episodes, self.seed, amps, p.hold_steps, acts, int(term), float(ret), int(n),
                           int(ns), 0)
        self.episodes += 1
        return info, int(nexp), int(ndec), float(td)


# -- online learning -------------------------------------------------------------------

@dataclass(frozen=True)
class CurvePoint:
    samples: int  # online samples since the learner started (adaptation: since the change)
    score: float  # six-task validation mean, Eq. 10 %
    task_scores: tuple[float, ...]
    layer: str  # the layer whose turn just ended ("" for the first point)
    terminations: tuple[str, ...] = ()


@dataclass
class OnlineLearner:
    """Round-robin online learning of a controller's layers (module docstring)."""

    config: LearningConfig
    strategy: str
    layers: dict[str, Layer]  # task -> layer, bottom-up order
    round_samples: int
    recorder: object = None
    stage: str = "adapt"
    samples: int = 0
    turns: int = 0
    evaluations: list = field(default_factory=list)  # (total samples, task, EvaluationPoint)

    def policies(self) -> dict[str, np.ndarray]:
        return {t: l.policy.copy() for t, l in self.layers.items()}

    def controller(self):
        return build_controller(self.config, self.strategy, self.policies())

    def _turn(self, layer: Layer, env: Env, budget: int) -> None:
        from f16rl.experiments.adapt_report import turn_log

        tasks = list(self.layers)
        lower = {t: self.layers[t].policy for t in tasks[: tasks.index(layer.task)]} if layer.task != "flat" else {}
        p = env.problem(layer.task, lower)
        stage = f"{self.stage}/turn{self.turns:03d}/{layer.task}"
        log = turn_log(self.recorder, self.config, self.strategy, layer, env, lower, stage)
        every = self.config.training.eval_every_samples
        sc = env.layer_scores(p, layer.policy)
        best = (float(np.mean(sc)), layer.policy.copy())
        pi_prev = layer.policy
        s = last = steps = 0
        win = [0, 0, 0.0]
        while s < budget:
            info, nexp, ndec, td = layer.episode(p, env)
            s += info.samples
            steps += info.steps
            self.samples += info.samples
            win[0] += nexp
            win[1] += ndec
            win[2] += td
            if log is not None:
                log.on_episode(replace(info, total_samples=self.samples))
            if s - last >= every or s >= budget:
                pi = greedy_policy(layer.Q())
                sc = env.layer_scores(p, pi)
                A, E = layer.schedules()
                hy = p.hyper
                alpha, eps = np.maximum(A, hy[K.HY_ALPHA_MIN]), np.maximum(E, hy[K.HY_EPS_MIN])
                pt = EvaluationPoint(self.samples, steps, layer.episodes, float(np.mean(sc)), sc,
                                     policy_change(pi, pi_prev), float("nan"), 100.0 * win[0] / max(win[1], 1),
                                     win[2] / max(s - last, 1), float(alpha.mean()), float(alpha.min()),
                                     float(eps.mean()), float(eps.min()))
                last, pi_prev, win = s, pi, [0, 0, 0.0]
                self.evaluations.append((self.samples, layer.task, pt))
                if log is not None:
                    log.on_evaluation(pt)
                if pt.score > best[0]:
                    best = (pt.score, pi)
        layer.policy = best[1]
        if log is not None:
            log._close_batch()
        self.turns += 1

    def run(self, env: Env, budget: int, on_turn: Callable[[str], bool] | None = None) -> None:
        """Learn for ``budget`` samples on ``env``; ``on_turn(task)`` after each turn, True stops."""
        learning = [l for l in self.layers.values() if l.learn]
        if not learning or budget <= 0:
            return
        end = self.samples + budget
        k = 0
        while self.samples < end:
            layer = learning[k % len(learning)]
            self._turn(layer, env, min(self.round_samples, end - self.samples))
            k += 1
            if on_turn is not None and on_turn(layer.task):
                return


def make_layers(trained: TrainedController, learn: tuple[str, ...], seed: int, stream: str,
                fresh: bool = False, restart: tuple[float, float] | None = (0.05, 0.02)) -> dict[str, Layer]:
    """Layers from the trained Q-tables (or zero tables for a fresh agent), each with its
    own named random stream of ``seed``."""
    from f16rl.experiments.paper import stage_seed

    out = {}
    for task in trained.tasks:
        q = np.zeros_like(trained.q[task]) if fresh else trained.q[task]
        out[task] = Layer(task, q, stage_seed(seed, f"{stream}/{task}"), task in learn, None if fresh else restart)
    return out


def samples_to_reach(curve: list[CurvePoint], target: float) -> int | None:
    """Samples of the first curve point at or above ``target`` (None: never)."""
    for pt in curve:
        if pt.score >= target:
            return pt.samples
    return None


def recovery_target(score_before: float) -> float:
    """Within 5 % of the pre-change score (scores are <= 0: 5 % of its magnitude below it)."""
    return score_before - RECOVERY_TOLERANCE * abs(score_before)


def recovered_fraction(score: float, before: float, after: float) -> float:
    """Share of the score lost at the change that is regained (1 when nothing was lost)."""
    lost = before - after
    if lost <= 0.0:
        return 1.0
    return float((score - after) / lost)


def summary_json(path: Path, data: dict) -> None:
    from f16rl.fileio import write_json_atomic

    write_json_atomic(path, json.loads(json.dumps(data, default=_jsonable)))


def _jsonable(v):
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    raise TypeError(f"not JSON serialisable: {type(v).__name__}")


# -- a change hitting mid-flight -------------------------------------------------------

class ChangeAtStep(Plant):
    """A plant proxy that applies ``dynamics`` (Plant.set_dynamics) before step ``at_step``
    of every flight: the transient of a change that hits in the air."""

    def __init__(self, plant: Plant, dynamics, at_step: int) -> None:
        self._plant, self._dyn, self.at_step = plant, dynamics, int(at_step)
        self._nominal = plant.dynamics
        self._k = 0
        self.name, self.dt_s = plant.name, plant.dt_s

    def reset(self, dynamics=None):
        self._k = 0
        return self._plant.reset(self._nominal)

    def step(self, u):
        if self._k == self.at_step:
            self._plant.set_dynamics(self._dyn)
        self._k += 1
        return self._plant.step(u)

    def set_dynamics(self, dynamics) -> None:
        self._plant.set_dynamics(dynamics)

    @property
    def state(self):
        return self._plant.state

    @property
    def termination(self):
        return self._plant.termination

    @property
    def dynamics(self):
        return self._plant.dynamics


# -- the study -------------------------------------------------------------------------

@dataclass(frozen=True)
class AdaptSettings:
    strategy: str = "hrl"
    plant: str = "linear"
    layers: tuple[str, ...] = ()  # learning tasks; () = all
    max_samples: int = 1_000_000  # online samples after the change (adapting agent)
    fresh_max_samples: int | None = None  # fresh agent's cap (None: max_samples; 0: no fresh agent)
    round_samples: int = 48_000  # samples per layer turn
    seed: int = 0
    alpha_restart: float = 0.05  # Eq. 9 tables of the adapting agent restart here (module docstring)
    eps_restart: float = 0.02
    trace_task: int = 6  # validation task of the time-trace figure

    def __post_init__(self) -> None:
        for name in ("max_samples", "round_samples"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ConfigError(f"{name.replace('_', '-')} must be an integer >= 1 (got {v!r})")
        if self.fresh_max_samples is not None and (not isinstance(self.fresh_max_samples, int)
                                                   or self.fresh_max_samples < 0):
            raise ConfigError(f"fresh-max-samples must be an integer >= 0 (got {self.fresh_max_samples!r})")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError(f"seed must be an integer >= 0 (got {self.seed!r})")
        for name in ("alpha_restart", "eps_restart"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ConfigError(f"{name.replace('_', '-')} must be within [0, 1] (got {v!r})")
        if self.plant not in ("linear", "jsbsim"):
            raise ConfigError(f"unknown plant {self.plant!r}; allowed: linear, jsbsim")

    @property
    def fresh_cap(self) -> int:
        return self.max_samples if self.fresh_max_samples is None else self.fresh_max_samples


def _point(samples: int, v, layer: str) -> CurvePoint:
    return CurvePoint(int(samples), float(v.mean_score), tuple(float(r.score) for r in v.results), layer,
                      tuple(r.termination.name for r in v.results))


class _Curve:
    """Validation after every turn, logged; an unchanged controller keeps its last score."""

    def __init__(self, learner: OnlineLearner, env: Env, base: int, label: str, log, stream) -> None:
        self.learner, self.env, self.base, self.label, self.log, self.stream = learner, env, base, label, log, stream
        self.points: list[CurvePoint] = []
        self._last: tuple | None = None
        self.last_validation = None

    def add(self, layer: str = ""):
        pols = self.learner.policies()
        key = tuple(pols[t].tobytes() for t in sorted(pols))
        if self._last is not None and self._last[0] == key:
            v = self._last[1]
        else:
            ctrl = self.learner.controller()
            v = self.env.validate(ctrl, self.label)
            self.log(v, ctrl, f"{self.learner.stage}/validation/{len(self.points):03d}", self.env)
            self._last = (key, v)
        self.last_validation = v
        pt = _point(self.learner.samples - self.base, v, layer)
        self.points.append(pt)
        if self.stream is not None:
            print(f"[adapt] {self.label}: {pt.samples} samples ({layer or 'start'}), validation {pt.score:.2f}",
                  file=self.stream, flush=True)
        return v


def run_adaptation(trained: TrainedController, scenario, settings: AdaptSettings, out_dir: Path,
                   stream=None) -> dict:
    """The whole study of ``scenario`` for ``trained`` (see the module docstring); writes the
    MCAP log, figures, report.md and summary.json into ``out_dir``; returns the summary."""
    import time

    from f16rl.experiments import adapt_report as R
    from f16rl.recording import Recorder

    t0 = time.perf_counter()
    before_cond = Condition(plant=settings.plant)
    after_cond = scenario.apply(before_cond)
    learn = settings.layers or trained.tasks
    cfg, strat = trained.config, trained.strategy
    # both aircraft first: an untrimmable condition fails before anything is written
    before = Env(before_cond, cfg, strat)
    after = Env(after_cond, cfg, strat)
    out_dir.mkdir(parents=True, exist_ok=True)
    meta = {"run_id": out_dir.name, "config": cfg.to_dict(), "seed": settings.seed,
            "scenario": scenario.as_dict(), "from_run": str(trained.run_dir), "controller": strat,
            "stages": trained.stages}
    with Recorder(out_dir / "run.mcap", meta) as rec:
        def log_val(v, ctrl, stage, env):
            R.log_validation(rec, v, stage, strat, ctrl, settings.seed, env.model if env.stepper is None else None)

        learner = OnlineLearner(cfg, strat, make_layers(trained, learn, settings.seed, "adapt",
                                                            restart=(settings.alpha_restart, settings.eps_restart)),
                                settings.round_samples, rec, "adapt")
        pre = _Curve(learner, before, 0, f"{strat} before the change", log_val, stream)
        pre.add()
        if scenario.at_samples:
            learner.run(before, scenario.at_samples, on_turn=lambda t: pre.add(t) and False)
        v_before = pre.last_validation
        ctrl_before = learner.controller()
        change_samples = learner.samples
        rec.event("change", {"scenario": scenario.name, "changes": [c.describe() for c in scenario.changes],
                             "at_samples": change_samples, "before": before_cond.as_dict(),
                             "after": after_cond.as_dict(), "description": scenario.description})
        curve = _Curve(learner, after, change_samples, f"{strat} after the change", log_val, stream)
        v_after0 = curve.add()
        target = recovery_target(v_before.mean_score)
        learner.run(after, settings.max_samples, on_turn=lambda t: curve.add(t) and False)
        v_final = curve.last_validation
        rec.event("adaptation_done", {"samples": learner.samples - change_samples, "score": v_final.mean_score})

        fresh_points: list[CurvePoint] = []
        if settings.fresh_cap > 0:
            fresh = OnlineLearner(cfg, strat, make_layers(trained, learn, settings.seed, "fresh", fresh=True),
                                  settings.round_samples, rec, "fresh")
            fc = _Curve(fresh, after, 0, f"fresh {strat}", log_val, stream)
            fc.add()
            if fc.points[-1].score < target:
                fresh.run(after, settings.fresh_cap, on_turn=lambda t: fc.add(t).mean_score >= target)
            fresh_points = fc.points
            rec.event("fresh_done", {"samples": fresh.samples, "score": fc.points[-1].score})

        mid = None
        if scenario.at_time_s is not None and before_cond.plant == after_cond.plant:
            from f16rl.experiments.validation import fly_validation
            from f16rl.tasks.altitude_tasks import load_validation_tasks

            plant = ChangeAtStep(before.plant, after_cond.dynamics, round(scenario.at_time_s / before.plant.dt_s))
            tasks = [t for t in load_validation_tasks() if t.id == settings.trace_task]
            mid = fly_validation(ctrl_before, plant, tasks, controller_name=f"change at {scenario.at_time_s:g} s")
            rec.event("change_mid_flight", {"task": settings.trace_task, "at_time_s": scenario.at_time_s,
                                            "after": after_cond.as_dict(), "score": mid.mean_score})
            log_val(mid, ctrl_before, "adapt/mid_flight_change", before)
        summary = R.summarise(scenario, settings, trained, before_cond, after_cond, v_before, v_after0,
                              curve.points, fresh_points, learner, change_samples, time.perf_counter() - t0)
        figs = R.figures(out_dir, summary, curve.points, fresh_points, v_before, v_after0, v_final, mid,
                         settings.trace_task)
        summary["figures"] = figs
        for env in (before, after):
            env.close()
    R.write_outputs(out_dir, summary)
    return summary
