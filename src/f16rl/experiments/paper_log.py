"""Adapter from the trainer's callbacks and validation flights to the run's MCAP Recorder.

The trainer reports a training episode as :class:`f16rl.learning.trainer.EpisodeInfo`
(action indices bottom level first, reference as segment amplitudes); the recorder wants
:class:`f16rl.recording.EpisodeInfo` + :class:`f16rl.recording.ReplayRecord` (layers top
first, the per-step reference). This module does that translation, once per stage for the
fixed part (:class:`f16rl.recording.ReplayContext`), so the per-episode cost stays small.

Training episodes are logged for replay on the kernel stepper (no series: full-rate
series of every training step would cost more than the training itself, see
shared/notes/mcap.md); evaluations become ``evaluation`` events with the scores;
validation flights are logged as ``validation`` episodes with their 100 Hz series.
"""

from __future__ import annotations

import numpy as np

from f16rl.learning import signals
from f16rl.learning.problem import LEVEL_VARIABLES, Problem
from f16rl.model import states
from f16rl.recording import EpisodeInfo as LogInfo
from f16rl.recording import Recorder, ReplayContext, ReplayRecord, build_series
from f16rl.recording.series import episode_return

#: trainer level (0 = bottom) -> (layer name, tracked state)
_LEVELS = (("q_delta_e", "q"), ("gamma_q", "gamma"), ("h_gamma", "h"))
STRATEGY_LABEL = {"frl25": "FRL25", "frl97711": "FRL97711", "hrl": "HRL", "hrl_options": "HRL+options"}


def training_context(problem: Problem, config) -> ReplayContext:
    """The fixed part of every training episode of one stage (kernel-linear stepper)."""
    if problem.kind == 3:
        layers, tracked = ("flat",), ("h",)
        values = (tuple(problem.act_vals),)
    else:
        levels = list(range(problem.kind, -1, -1))  # top first
        layers = tuple(_LEVELS[lv][0] for lv in levels)
        tracked = tuple(_LEVELS[lv][1] for lv in levels)
        # the learning level's actions are act_vals; frozen lower levels command the
        # variable of their action column in the config's discretisation
        values = tuple(tuple(problem.act_vals) if lv == problem.kind else
                       tuple(config.discretisation[LEVEL_VARIABLES[lv][1]].discretiser().values)
                       for lv in levels)
    return ReplayContext(plant="linear", layers=layers, tracked=tracked, action_values=values,
                         stepper="kernel-linear", phi=problem.phi, gam=problem.gam,
                         extra=(("task", problem.task), ("strategy", problem.strategy)))


class StageLogger:
    """``on_episode`` / ``on_evaluation`` callbacks of one training stage writing to ``recorder``."""

    def __init__(self, recorder: Recorder | None, problem: Problem, config, stage: str, seed: int) -> None:
        self.rec = recorder
        self.problem = problem
        self.stage = stage
        self.seed = int(seed)
        self.ctx = training_context(problem, config) if recorder is not None else None
        self.strategy = STRATEGY_LABEL[problem.strategy]
        self._zeros = np.zeros(states.N_STATES)

    def episode(self, info) -> None:
        if self.rec is None:
            return
        p = self.problem
        ref = signals.training_reference(info.ref_amps, p.n_steps, info.hold_steps)[: info.steps + 1]
        acts = np.ascontiguousarray(info.actions[::-1], dtype=np.uint8)  # trainer: bottom first
        rec = ReplayRecord(context=self.ctx, x0=self._zeros, actions=acts, reference=ref,
                           reference_params={"ref_amps": [float(a) for a in info.ref_amps],
                                             "hold_steps": int(info.hold_steps)},
                           rng={"seed": self.seed, "episode": int(info.episode)})
        self.rec.episode(LogInfo(kind="training", stage=self.stage, strategy=self.strategy, layer=p.task,
                                 plant="linear", seed=self.seed, samples=int(info.total_samples),
                                 length=int(info.steps), return_=float(info.episode_return),
                                 termination=_term_name(info.termination)), rec)

    def evaluation(self, point) -> None:
        if self.rec is None:
            return
        self.rec.event("evaluation", {"stage": self.stage, "samples": int(point.samples), "score": point.score,
                                      "signal_scores": list(point.signal_scores),
                                      "convergence": point.convergence, "policy_change": int(point.policy_change)})


def _term_name(value: int) -> str:
    from f16rl.plants.base import Termination

    try:
        return Termination(int(value)).name
    except ValueError:
        return str(value)


def log_validation(recorder: Recorder | None, validation, stage: str, strategy: str, controller,
                   seed: int) -> None:
    """Every task flight of a :class:`~f16rl.experiments.validation.ValidationResult` as a
    ``validation`` episode with its series."""
    if recorder is None:
        return
    layers = tuple(validation.results[0].flight.layer_names)
    if hasattr(controller, "layers"):
        values = tuple(tuple(layer.action_values) for layer in controller.layers)
        tracked = tuple(states.STATE_NAMES[layer.observed] for layer in controller.layers)
    else:
        values = (tuple(controller.flat.action_values),)
        tracked = ("h",)
    ctx = ReplayContext(plant=validation.plant_name, layers=layers, tracked=tracked, action_values=values)
    with recorder.batch():
        for r in validation.results:
            f = r.flight
            n = f.n_steps
            acts = np.ascontiguousarray(f.action_index.T, dtype=np.uint8)
            x = np.vstack([f.x, f.x_next[-1:]]) if n else f.x
            ref = r.reference_m[: n + 1]
            rec = ReplayRecord(context=ctx, x0=f.x[0] if n else np.zeros(states.N_STATES), actions=acts,
                               reference=ref)
            series = build_series(ctx, x, f.u, ref, acts) if n else None
            recorder.episode(LogInfo(kind="validation", stage=stage, strategy=strategy, layer=layers[0],
                                     plant=validation.plant_name, seed=int(seed), samples=0, length=n,
                                     return_=episode_return(series["reward"]) if n else 0.0,
                                     termination=f.termination.name,
                                     extra={"task": int(r.task.id), "score": float(r.score)}), rec, series)
