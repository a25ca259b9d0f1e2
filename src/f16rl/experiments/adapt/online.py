"""Online learning of a trained controller's layers: one :class:`~f16rl.learning.learner.Learner`
per layer, taking turns.

The paper trains the hierarchy bottom-up, one layer at a time, on top of frozen lower
policies; online, the learning layers take turns (round robin, bottom-up) for
``round_samples`` samples each. A turn is a short learning run of that layer's learner on
the current aircraft: the layer's deployed policy is scored first (its four evaluation
signals, as in training) and is the incumbent; then evaluations every
``eval_every_samples``; at the end of the turn the layer's best evaluated policy (the
deployed one included) is its candidate.

The safe rule (``safe=True``, the default): a layer's own signals do not say what its new
policy does to the whole controller (a q - delta_e table that tracks its q signals better
can still make the altitude loop above it diverge: measured, -54 -> -2880 on the six tasks,
issue 13). So a candidate is deployed only if the whole controller with it is at least as
good as the flying controller on the current aircraft on two tests: the top layer's four
evaluation signals (the altitude doublet, 3211, ramp and sine) and the six validation tasks
(the tuning set). On each, the one that flies all of it inside the envelope wins, then the
higher Eq. 10 mean (:func:`f16rl.learning.learner.better_evaluation`; ties go to the
candidate). The signals alone were not enough: they stay inside the 250 m domain with a slow
ramp, and a candidate better on them flew the six tasks 13 points worse (elevator 0.2, HRL,
seed 1, docs/results.md). With both, what flies never gets worse on either during online
learning on one aircraft (``gates`` records every decision); because the six tasks take part
in the decision, the held-out tasks (never used by it) are what an honest recovery is read
from (experiments.adapt flies both).

Layer order (``order``, :data:`ORDERS`): "bottom-up" (the default, as the paper trains): the
learning layers take turns from q - delta_e up, each candidate judged alone as above;
"top-down": the same turns from the top layer down; "coupled": one round is every learning layer's
turn bottom-up, each learning over the candidates of the layers below it in this round (not over
the policies flying), and the safe rule judges the whole new hierarchy at the round's end: all the
round's candidates fly together or none does. Judged one layer at a time, a lower layer's change
is refused when the layers above, trained over the old one, fly worse on it, and the layers above
cannot re-learn over a change that never flies; coupled, they learn over it before the judgement.

Exploration cost: the learning flights themselves (the layers' training episodes on the
changed aircraft, flown with exploration) are counted per layer in ``exploration``: episodes,
envelope exits and their mean tracking error in % of the layer's domain, separately from the
flying controller's scores.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from f16rl.experiments.adapt.aircraft import Aircraft
from f16rl.experiments.paper.controllers import TrainedController
from f16rl.learning.config import LearningConfig
from f16rl.learning.learner import (BestPolicy, Learner, ValueDifferenceExploration, better_evaluation,
                                   evaluator, higher_score)
from f16rl.learning.problem import greedy_policy


#: how the online learner explores (``exploration``): "decay", the training's Eq. 9 epsilon per
#: visit from its restart value; "vdbe", Tokic's value-difference based exploration
#: (learning.learner.ValueDifferenceExploration; Eq. 9's epsilon decay off)
EXPLORATIONS = ("decay", "vdbe")
#: its step size (``step_size``): "decay", Eq. 9's alpha per visit from its restart value;
#: "constant", alpha held at the restart value (a tracker of a world that changes)
STEP_SIZES = ("decay", "constant")
#: VDBE's sigma in units of the layer's domain (its tracking error's half-width): a value change of
#: 5 % of the domain per update gives f = 0.46, one of 0.5 % f = 0.05. Chosen on the toy of
#: tests/test_learner.py before any adaptation run used it, not on the scenarios reported
VDBE_SIGMA_DOMAIN = 0.05


def schedule_config(config: LearningConfig, strategy: str, task: str, exploration: str,
                    step_size: str) -> LearningConfig:
    """``config`` with the Eq. 9 decay rates of ``strategy``'s ``task`` agent set to 0 where the
    online setting replaces them (epsilon under "vdbe", alpha under "constant")."""
    from dataclasses import replace

    from f16rl.hierarchy import Strategy

    if exploration == "decay" and step_size == "decay":
        return config
    st = Strategy(strategy).agent_strategy
    agent = config.agent(strategy, task)
    agent = replace(agent, lambda_epsilon=0.0 if exploration == "vdbe" else agent.lambda_epsilon,
                    lambda_alpha=0.0 if step_size == "constant" else agent.lambda_alpha)
    agents = {k: dict(v) for k, v in config.agents.items()}
    agents[st][task] = agent
    return replace(config, agents=agents)


class OnlineLayer:
    """A layer's learner (created at its first turn) and its deployed policy."""

    def __init__(self, task: str, q0: np.ndarray, seed: int, learn: bool,
                 restart: tuple[float, float] | None = None, exploration: str = "decay",
                 step_size: str = "decay") -> None:
        if exploration not in EXPLORATIONS or step_size not in STEP_SIZES:
            from f16rl.errors import ConfigError

            raise ConfigError(f"exploration must be one of {', '.join(EXPLORATIONS)} and the step size one of "
                              f"{', '.join(STEP_SIZES)} (got {exploration!r}, {step_size!r})")
        self.task, self.learn, self.seed = task, learn, int(seed)
        self.restart = restart  # (alpha, epsilon) the Eq. 9 tables restart at; None: the config's
        self.exploration, self.step_size = exploration, step_size
        self.q0 = np.array(q0, dtype=np.float64)
        self.policy = greedy_policy(self.q0)
        self.learner: Learner | None = None
        self.vdbe: ValueDifferenceExploration | None = None

    def learner_on(self, aircraft: Aircraft, lower: dict[str, np.ndarray]) -> Learner:
        """The learner, set to learn this layer over ``lower`` on ``aircraft``."""
        cfg = schedule_config(aircraft.config, aircraft.strategy, self.task, self.exploration, self.step_size)
        p = aircraft.problem(self.task, lower, cfg)
        if self.learner is None:
            self.learner = Learner(p, self.seed, plant=aircraft.learning_plant, q0=self.q0, restart=self.restart)
            if self.exploration == "vdbe":
                self.vdbe = ValueDifferenceExploration(VDBE_SIGMA_DOMAIN * p.ref_domain)
        else:
            self.learner.retarget(p, aircraft.learning_plant)
        return self.learner


@dataclass(frozen=True)
class Gate:
    """One safe-rule decision: the flying controller's and the candidate's Eq. 10 means (and
    whether each flew all of it inside the envelope) on the top layer's evaluation signals
    and on the six validation tasks."""

    samples: int  # online samples when it was taken
    layer: str
    incumbent_score: float  # evaluation signals
    incumbent_completed: bool
    candidate_score: float
    candidate_completed: bool
    deployed: bool
    incumbent_tasks: float = float("nan")  # six validation tasks
    incumbent_tasks_completed: bool = False
    candidate_tasks: float = float("nan")
    candidate_tasks_completed: bool = False


@dataclass
class ExplorationCost:
    """A layer's learning flights (training episodes with exploration) on one aircraft."""

    episodes: int = 0
    exits: int = 0  # episodes that left the envelope
    steps: int = 0
    error_sum: float = 0.0  # sum of |tracking error| over the steps flown, unit of the layer's variable
    domain: float = 1.0  # the layer's domain half-width (the Eq. 10 normaliser)

    @property
    def mean_error_pct(self) -> float:
        """Mean |error| per step flown in % of the domain (Eq. 10's scale, sign flipped)."""
        return 100.0 * self.error_sum / max(self.steps, 1) / self.domain

    def as_dict(self) -> dict:
        return {"episodes": self.episodes, "exits": self.exits, "steps": self.steps,
                "mean_error_pct": self.mean_error_pct}


def controller_evaluation(config: LearningConfig, strategy: str, policies: dict[str, np.ndarray],
                          aircraft: Aircraft) -> tuple[tuple[float, bool], tuple[float, bool]]:
    """The whole controller ``policies`` flown on ``aircraft``: ((Eq. 10 mean, all flown inside
    the envelope) on the top layer's four evaluation signals, (the same) on the six validation
    tasks). On the linear plant both in the compiled evaluation kernel (which flies the tasks
    bit for bit as :func:`f16rl.tasks.flights.fly_validation`); on JSBSim the signals
    by the plain loop on the plant and the tasks by fly_validation."""
    from f16rl.tasks.flights import SCORE_DOMAIN_M
    from f16rl.hierarchy import Strategy
    from f16rl.learning.learner import KernelEvaluator
    from f16rl.learning.scoring import signal_score
    from f16rl.model.states import DT_S
    from f16rl.tasks.altitude_tasks import load_validation_tasks

    tasks = Strategy(strategy).tasks
    top = tasks[-1]
    p = aircraft.problem(top, {t: policies[t] for t in tasks[:-1]})
    ev = evaluator(p, aircraft.learning_plant)
    sc, terms = ev.evaluate(policies[top])
    signals = (float(np.mean(sc)), not any(terms))
    if isinstance(ev, KernelEvaluator):
        scores, done = [], True
        for task in load_validation_tasks():
            ref = task.reference_m(DT_S)
            r = ev.fly(np.asarray(policies[top], dtype=np.int64), ref,
                       np.zeros((p.n_levels, ref.size - 1), dtype=np.uint8))
            scores.append(signal_score(r.abs_error_sum, r.steps, ref.size - 1, SCORE_DOMAIN_M))
            done = done and r.termination == 0
        return signals, (float(np.mean(scores)), done)
    from f16rl.tasks.layers import strategy_controller

    v = aircraft.validate(strategy_controller(config, strategy, policies), strategy)
    return signals, (float(v.mean_score), all(r.termination == 0 for r in v.results))


def not_worse(candidate: tuple[float, bool], incumbent: tuple[float, bool]) -> bool:
    """(score, completed) at least as good: completing first, then the score (ties: True)."""
    return not better_evaluation(incumbent[1], incumbent[0], candidate[1], candidate[0])


#: the layer orders of online learning (module docstring)
ORDERS = ("bottom-up", "top-down", "coupled")


@dataclass
class OnlineLearner:
    """Round-robin online learning of a controller's layers (module docstring)."""

    config: LearningConfig
    strategy: str
    layers: dict[str, OnlineLayer]  # task -> layer, bottom-up order
    round_samples: int
    recorder: object = None
    stage: str = "adapt"
    samples: int = 0
    steps: int = 0  # plant steps of the learning flights (= samples without options)
    turns: int = 0
    evaluations: list = field(default_factory=list)  # (total samples, task, EvaluationPoint)
    safe: bool = True  # deploy a candidate only if the whole controller is not worse (module docstring)
    gates: list = field(default_factory=list)  # Gate per candidate that differed from the flying policy
    exploration: dict = field(default_factory=dict)  # task -> ExplorationCost (of the current aircraft)
    _flying: tuple | None = None  # (aircraft, policies key, (score, completed)) of the flying controller
    _on: object = None  # the aircraft of the last run (exploration is counted per aircraft)
    order: str = "bottom-up"  # one of ORDERS (module docstring)

    def __post_init__(self) -> None:
        if self.order not in ORDERS:
            from f16rl.errors import ConfigError

            raise ConfigError(f"unknown layer order {self.order!r}; allowed: {', '.join(ORDERS)}")

    def policies(self) -> dict[str, np.ndarray]:
        return {t: lay.policy.copy() for t, lay in self.layers.items()}

    def flying_evaluation(self, aircraft: Aircraft) -> tuple[tuple[float, bool], tuple[float, bool]]:
        """The flying controller's :func:`controller_evaluation` here (cached)."""
        pols = self.policies()
        key = tuple(pols[t].tobytes() for t in sorted(pols))
        if self._flying is None or self._flying[0] is not aircraft or self._flying[1] != key:
            self._flying = (aircraft, key, controller_evaluation(self.config, self.strategy, pols, aircraft))
        return self._flying[2]

    def offer(self, task: str, candidate: np.ndarray, aircraft: Aircraft) -> bool:
        """Deploy ``candidate`` as layer ``task``'s policy if the safe rule allows it (always
        without it); True if it flies now."""
        return self.offer_all({task: candidate}, aircraft)

    def offer_all(self, candidates: dict[str, np.ndarray], aircraft: Aircraft) -> bool:
        """Deploy every layer's candidate together if the safe rule allows the whole controller
        with all of them (always without it), else none; True if they fly now. The gate of a
        coupled decision names its layers joined by "+"."""
        cands = {t: np.asarray(c, dtype=np.int64) for t, c in candidates.items()}
        changed = {t: c for t, c in cands.items() if not np.array_equal(c, self.layers[t].policy)}
        if not changed:
            return True
        if not self.safe:
            for t, c in changed.items():
                self.layers[t].policy = c.copy()
            return True
        inc_sig, inc_tasks = self.flying_evaluation(aircraft)
        pols = self.policies() | changed
        cand_sig, cand_tasks = controller_evaluation(self.config, self.strategy, pols, aircraft)
        deploy = not_worse(cand_sig, inc_sig) and not_worse(cand_tasks, inc_tasks)
        self.gates.append(Gate(self.samples, "+".join(changed), *inc_sig, *cand_sig, deploy, *inc_tasks,
                               *cand_tasks))
        if deploy:
            for t, c in changed.items():
                self.layers[t].policy = c.copy()
            self._flying = (aircraft, tuple(pols[t].tobytes() for t in sorted(pols)), (cand_sig, cand_tasks))
        return deploy

    def _count(self, task: str, domain: float, log_on_episodes):
        cost = self.exploration.setdefault(task, ExplorationCost(domain=domain))

        def on_episodes(batch):
            n = len(batch)
            cost.episodes += n
            cost.exits += int(np.count_nonzero(batch.termination[:n]))
            cost.steps += int(batch.steps[:n].sum())
            cost.error_sum += float(-batch.returns[:n].sum())
            if log_on_episodes is not None:
                log_on_episodes(batch)
        return on_episodes

    def controller(self):
        from f16rl.tasks.layers import strategy_controller

        return strategy_controller(self.config, self.strategy, self.policies())

    def _turn(self, layer: OnlineLayer, aircraft: Aircraft, budget: int,
              round_candidates: dict[str, np.ndarray] | None = None) -> np.ndarray:
        """One layer's turn: learn, then offer its best policy (the candidate, returned); with
        ``round_candidates`` (a coupled round) over those lower candidates, and not offered."""
        from f16rl.experiments.adapt.report import turn_log

        tasks = list(self.layers)
        below = tasks[: tasks.index(layer.task)]
        lower = {t: (round_candidates or {}).get(t, self.layers[t].policy) for t in below}
        learner = layer.learner_on(aircraft, lower)
        stage = f"{self.stage}/turn{self.turns:03d}/{layer.task}"
        log = turn_log(self.recorder, self.config, self.strategy, layer, aircraft, lower, stage)
        sc, terms = learner.evaluate(layer.policy)
        incumbent = BestPolicy(float(np.mean(sc)), layer.policy.copy(), None, 0, not any(terms))
        count = self._count(layer.task, learner.problem.ref_domain, log.on_episodes if log is not None else None)
        run = learner.learn(budget, self.config.training.eval_every_samples, rule=higher_score, incumbent=incumbent,
                            previous_policy=layer.policy, sample_offset=self.samples, on_episodes=count,
                            on_evaluation=log.on_evaluation if log is not None else None, exploration=layer.vdbe)
        self.evaluations.extend((pt.samples, layer.task, pt) for pt in run.curve)
        self.samples += run.samples
        self.steps += run.steps
        self.turns += 1
        if round_candidates is None:
            self.offer(layer.task, run.best.policy, aircraft)
        return run.best.policy

    def run(self, aircraft: Aircraft, budget: int, on_turn: Callable[[str], bool] | None = None) -> None:
        """Learn for ``budget`` samples on ``aircraft``; ``on_turn(task)`` after each turn, True stops."""
        learning = [lay for lay in self.layers.values() if lay.learn]
        if not learning or budget <= 0:
            return
        if self._on is not aircraft:  # the cost is counted per aircraft
            self.exploration = {}
            self._on = aircraft
        end = self.samples + budget
        if self.order == "coupled":
            # the round is judged before its last turn's on_turn, so what on_turn sees flies; a
            # round that on_turn stops before its end drops its candidates (nothing judged)
            while self.samples < end:
                candidates: dict[str, np.ndarray] = {}
                for i, layer in enumerate(learning):
                    candidates[layer.task] = self._turn(layer, aircraft, min(self.round_samples, end - self.samples),
                                                        candidates)
                    if i == len(learning) - 1 or self.samples >= end:
                        self.offer_all(candidates, aircraft)
                    if on_turn is not None and on_turn(layer.task):
                        return
                    if self.samples >= end:
                        return
            return
        if self.order == "top-down":
            learning = learning[::-1]
        k = 0
        while self.samples < end:
            layer = learning[k % len(learning)]
            self._turn(layer, aircraft, min(self.round_samples, end - self.samples))
            k += 1
            if on_turn is not None and on_turn(layer.task):
                return


def make_layers(trained: TrainedController, learn: tuple[str, ...], seed: int, stream: str,
                fresh: bool = False, restart: tuple[float, float] | None = (0.05, 0.02),
                exploration: str = "decay", step_size: str = "decay") -> dict[str, OnlineLayer]:
    """Layers from the trained Q-tables (or zero tables for a fresh agent, which learns with the
    training's schedules), each with its own named random stream of ``seed``."""
    from f16rl.seeding import stage_seed

    out = {}
    for task in trained.tasks:
        q = np.zeros_like(trained.q[task]) if fresh else trained.q[task]
        out[task] = OnlineLayer(task, q, stage_seed(seed, f"{stream}/{task}"), task in learn,
                                None if fresh else restart, "decay" if fresh else exploration,
                                "decay" if fresh else step_size)
    return out
