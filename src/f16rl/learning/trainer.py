"""Train one HRL layer or the flat agent from empty tables: the paper's training run
(evaluation every 12000 samples, the 98 % convergence stop, the best policy), a typed
result. The loop itself is :meth:`f16rl.learning.learner.Learner.learn`.

A *sample* is one agent update: one 10 ms step for Q(lambda) (FRL, HRL), one completed
option for HRL+options (Eq. 5), as in the paper's sample counts. Evaluations happen at the
first episode boundary after every ``eval_every_samples`` samples (the default episode
lengths make that exact for Q(lambda): 6, 3 and 2 episodes).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from f16rl.errors import ConfigError
from f16rl.learning.config import LearningConfig, check_plant, check_task_strategy, default_config
from f16rl.learning.learner import (  # noqa: F401 (the trainer's result types, re-exported)
    EpisodeBatch, EvaluationPoint, Learner, TrainingEpisode, better_evaluation, evaluator,
)
from f16rl.learning.problem import Problem, build_problem, greedy_policy
from f16rl.learning.scoring import ConvergenceMonitor
from f16rl.model.linear import LinearModel
from f16rl.plants.registry import Stepping, plant_entry
from f16rl.thesis import protocol_stop


@dataclass(frozen=True, eq=False)
class TrainResult:
    task: str
    strategy: str
    seed: int
    plant: str
    config: LearningConfig
    curve: tuple[EvaluationPoint, ...]
    visits: np.ndarray  # int64 (states, actions): times each pair was taken (and updated)
    best_policy: np.ndarray  # Eq. 3 policy of the best evaluation
    best_q: np.ndarray
    best_score: float
    samples_to_best: int
    final_q: np.ndarray
    final_policy: np.ndarray
    converged: bool
    samples: int
    steps: int
    episodes: int
    wall_time_s: float
    best_completed: bool = False  # the best policy flew all four evaluation signals

    @property
    def state_visits(self) -> np.ndarray:
        return self.visits.sum(axis=1)

    def curve_array(self, field: str) -> np.ndarray:
        return np.array([getattr(p, field) for p in self.curve])


def evaluate_policy(problem: Problem, policy: np.ndarray) -> tuple[float, ...]:
    """Eq. 10 score of ``policy`` (for the problem's learning level) on the four signals."""
    return evaluator(problem).scores(policy)


def evaluate_policy_terminations(problem: Problem, policy: np.ndarray) -> tuple[tuple[float, ...], tuple[int, ...]]:
    """(Eq. 10 scores, termination code per signal; 0 = flown to the end) of ``policy``."""
    return evaluator(problem).evaluate(policy)


def evaluate_policy_on_plant(problem: Problem, policy: np.ndarray, plant) -> tuple[float, ...]:
    """Eq. 10 scores of ``policy`` on the four signals flown on ``plant`` (any
    :class:`f16rl.plants.base.Plant`, e.g. make_plant("jsbsim"))."""
    return evaluator(problem, plant).scores(policy)


def train(task: str, strategy: str, config: LearningConfig | None = None, seed: int = 0,
          plant: str | None = None, lower_policies: dict[str, np.ndarray] | None = None,
          model: LinearModel | None = None, max_samples: int | None = None,
          on_episode: Callable[[TrainingEpisode], None] | None = None,
          on_evaluation: Callable[[EvaluationPoint], None] | None = None,
          on_episodes: Callable[[EpisodeBatch], None] | None = None,
          evaluation_tables: bool = False, classical=None,
          timescale_model: LinearModel | None = None) -> TrainResult:
    """Train ``task`` (q_delta_e, gamma_q, h_gamma, flat) with ``strategy`` (hrl, hrl_options;
    frl25, frl97711 for flat). ``model`` defaults to the committed trim's linear model.
    ``plant`` "linear" runs compiled kernels; "jsbsim" steps the agent compiled one step at
    a time (:mod:`f16rl.learning.stepped`; bit for bit the plain-Python loop: same random
    stream, update and evaluation semantics) around the JSBSim F-16 at the committed trim,
    evaluations flown on JSBSim too.

    A run stops by the 98 % rule (Eq. 11) or at ``max_samples``; None takes the config's
    training.max_samples, whose default 0 stops the run where ``f16rl paper``'s protocol stops
    the same run (:func:`f16rl.thesis.protocol_stop`: 5 x the thesis' samples of that run, FRL25 at
    the thesis' 119.9 M); ``TrainResult.converged`` says which ended it.

    Callbacks: ``on_episodes(EpisodeBatch)`` with the episodes of each kernel call in bulk;
    ``on_episode(TrainingEpisode)`` after every episode (fed from the same batches);
    ``on_evaluation(point)`` at every evaluation, or, with ``evaluation_tables=True``,
    ``on_evaluation(point, q=Q, policy=pi)`` with the learner's live Q-table (copy to keep)
    and the evaluated greedy policy. ``classical``: the hybrids' classical loops
    (:class:`f16rl.classical.ClassicalLoops`; None: the packaged design for JSBSim's trim);
    ``timescale_model``: the nominal model whose modes give the "aircraft" time-scales (None:
    the committed JSBSim trim's)."""
    config = config or default_config()
    plant = plant or config.plant
    check_plant(plant)
    entry = plant_entry(plant)
    trim = None
    if model is None or entry.needs_trim:
        from f16rl.model.trimfile import load_trim
        from f16rl.plants.registry import default_trim_path

        # an aircraft flies from its own committed trim (the linear model's: JSBSim's)
        trim = load_trim(default_trim_path(plant) if entry.default_trim else None)
        model = model or trim.linear_model
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError(f"seed must be an integer >= 0 (got {seed!r})")
    cap = int(max_samples if max_samples is not None else config.training.max_samples)
    if cap < 0 or (max_samples is not None and cap < 1):
        raise ConfigError(f"max_samples must be >= 1 (got {cap})")
    if cap == 0:  # the config's 0: where the protocol of `f16rl paper` stops this run
        check_task_strategy(task, strategy)
        cap = protocol_stop(strategy, task).samples
    p = build_problem(config, task, strategy, model, lower_policies, classical=classical,
                      timescale_model=timescale_model)
    t0 = time.perf_counter()
    # a plant the learner trains on in the kernels (the problem's own linear model) is not built
    flying = None if entry.learns_by is Stepping.KERNEL else entry.make(trim=trim)
    learner = Learner(p, int(seed), plant=flying)

    def each_batch(batch: EpisodeBatch) -> None:
        if on_episodes is not None:
            on_episodes(batch)
        if on_episode is not None:
            for i in range(len(batch)):
                on_episode(batch.episode(i))

    logged = on_episodes is not None or on_episode is not None
    run = learner.learn(cap, config.training.eval_every_samples,
                        monitor=ConvergenceMonitor(config.training.convergence_threshold,
                                                   config.training.min_evaluations),
                        on_episodes=each_batch if logged else None, on_evaluation=on_evaluation,
                        evaluation_tables=evaluation_tables)
    tables = learner.tables()
    best = run.best
    return TrainResult(task, strategy, int(seed), plant, config, run.curve, tables.N, best.policy, best.q,
                       float(best.score), int(best.samples), tables.Q, greedy_policy(tables.Q), run.converged,
                       run.samples, run.steps, run.episodes, time.perf_counter() - t0, bool(best.completed))
