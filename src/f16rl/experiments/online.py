"""Online learning of a trained controller's layers: one :class:`~f16rl.learning.learner.Learner`
per layer, taking turns.

The paper trains the hierarchy bottom-up, one layer at a time, on top of frozen lower
policies; online, the learning layers take turns (round robin, bottom-up) for
``round_samples`` samples each. A turn is a short learning run of that layer's learner on
the current aircraft: the layer's deployed policy is scored first (its four evaluation
signals, as in training) and is the incumbent; then evaluations every
``eval_every_samples``; at the end of the turn the layer deploys the best evaluated policy
(the deployed one included, so a turn never makes the layer worse by its own evaluation).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from f16rl.experiments.aircraft import Aircraft
from f16rl.experiments.controllers import TrainedController
from f16rl.learning.config import LearningConfig
from f16rl.learning.learner import BestPolicy, Learner, higher_score
from f16rl.learning.problem import greedy_policy


class OnlineLayer:
    """A layer's learner (created at its first turn) and its deployed policy."""

    def __init__(self, task: str, q0: np.ndarray, seed: int, learn: bool,
                 restart: tuple[float, float] | None = None) -> None:
        self.task, self.learn, self.seed = task, learn, int(seed)
        self.restart = restart  # (alpha, epsilon) the Eq. 9 tables restart at; None: the config's
        self.q0 = np.array(q0, dtype=np.float64)
        self.policy = greedy_policy(self.q0)
        self.learner: Learner | None = None

    def learner_on(self, aircraft: Aircraft, lower: dict[str, np.ndarray]) -> Learner:
        """The learner, set to learn this layer over ``lower`` on ``aircraft``."""
        p = aircraft.problem(self.task, lower)
        if self.learner is None:
            self.learner = Learner(p, self.seed, plant=aircraft.learning_plant, q0=self.q0, restart=self.restart)
        else:
            self.learner.retarget(p, aircraft.learning_plant)
        return self.learner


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
    turns: int = 0
    evaluations: list = field(default_factory=list)  # (total samples, task, EvaluationPoint)

    def policies(self) -> dict[str, np.ndarray]:
        return {t: lay.policy.copy() for t, lay in self.layers.items()}

    def controller(self):
        from f16rl.tasks.layers import strategy_controller

        return strategy_controller(self.config, self.strategy, self.policies())

    def _turn(self, layer: OnlineLayer, aircraft: Aircraft, budget: int) -> None:
        from f16rl.experiments.adapt_report import turn_log

        tasks = list(self.layers)
        lower = {t: self.layers[t].policy for t in tasks[: tasks.index(layer.task)]}
        learner = layer.learner_on(aircraft, lower)
        stage = f"{self.stage}/turn{self.turns:03d}/{layer.task}"
        log = turn_log(self.recorder, self.config, self.strategy, layer, aircraft, lower, stage)
        sc, terms = learner.evaluate(layer.policy)
        incumbent = BestPolicy(float(np.mean(sc)), layer.policy.copy(), None, 0, not any(terms))
        run = learner.learn(budget, self.config.training.eval_every_samples, rule=higher_score, incumbent=incumbent,
                            previous_policy=layer.policy, sample_offset=self.samples,
                            on_episodes=log.on_episodes if log is not None else None,
                            on_evaluation=log.on_evaluation if log is not None else None)
        self.evaluations.extend((pt.samples, layer.task, pt) for pt in run.curve)
        self.samples += run.samples
        layer.policy = run.best.policy
        self.turns += 1

    def run(self, aircraft: Aircraft, budget: int, on_turn: Callable[[str], bool] | None = None) -> None:
        """Learn for ``budget`` samples on ``aircraft``; ``on_turn(task)`` after each turn, True stops."""
        learning = [lay for lay in self.layers.values() if lay.learn]
        if not learning or budget <= 0:
            return
        end = self.samples + budget
        k = 0
        while self.samples < end:
            layer = learning[k % len(learning)]
            self._turn(layer, aircraft, min(self.round_samples, end - self.samples))
            k += 1
            if on_turn is not None and on_turn(layer.task):
                return


def make_layers(trained: TrainedController, learn: tuple[str, ...], seed: int, stream: str,
                fresh: bool = False, restart: tuple[float, float] | None = (0.05, 0.02)) -> dict[str, OnlineLayer]:
    """Layers from the trained Q-tables (or zero tables for a fresh agent), each with its
    own named random stream of ``seed``."""
    from f16rl.experiments.paper import stage_seed

    out = {}
    for task in trained.tasks:
        q = np.zeros_like(trained.q[task]) if fresh else trained.q[task]
        out[task] = OnlineLayer(task, q, stage_seed(seed, f"{stream}/{task}"), task in learn,
                                None if fresh else restart)
    return out
