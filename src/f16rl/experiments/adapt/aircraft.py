"""The aircraft a study flies at one :class:`~f16rl.experiments.adapt.scenarios.Condition`:
its plant, the linear model learners' problems are built from, and its validation."""

from __future__ import annotations

import numpy as np

from f16rl.experiments.adapt.scenarios import Condition
from f16rl.learning.config import LearningConfig
from f16rl.learning.problem import Problem, build_problem


class Aircraft:
    """One aircraft condition. On the linear plant the learners run the compiled kernels on
    the model in effect (scaled or re-linearised); on JSBSim they fly the plant itself
    (``learning_plant``), and the problem takes only the velocity-hold gain and the
    discretisation from the linear model."""

    def __init__(self, cond: Condition, config: LearningConfig, strategy: str) -> None:
        from f16rl.model.trimfile import load_trim
        from f16rl.plants import Stepping, plant_entry

        self.cond, self.config, self.strategy = cond, config, strategy
        if cond.default_trim:
            base = load_trim().linear_model
        else:
            from f16rl.aircraft.operating import linear_model_for
            from f16rl.model.states import FT_TO_M

            # re-trimmed and re-linearised by JSBSim at the new altitude and speed
            base = linear_model_for(None, h_m=cond.altitude_ft * FT_TO_M, V_mps=cond.speed_fps * FT_TO_M)
        entry = plant_entry(cond.plant)
        if entry.learns_by is Stepping.KERNEL:
            self.plant = entry.make(trim=base, dynamics=cond.dynamics)
            self.model = self.plant.model  # the model in effect: scaled / re-linearised
            self.learning_plant = None  # the kernels step self.model
        else:
            from f16rl.aircraft.trim import TrimCondition
            from f16rl.learning.plain_loop import PlantStepper

            trim = None if cond.default_trim else TrimCondition(cond.altitude_ft, cond.speed_fps)
            self.plant = entry.make(trim=trim, dynamics=cond.dynamics)
            self.model = base
            self.learning_plant = PlantStepper(self.plant)

    def problem(self, task: str, lower: dict[str, np.ndarray], config: LearningConfig | None = None) -> Problem:
        """``task``'s problem here over ``lower`` (``config``: another learning config, e.g. the
        online learner's schedules; default the aircraft's)."""
        return build_problem(config or self.config, task, self.strategy, self.model, lower)

    def validate(self, controller, name: str = "controller", tasks=None):
        """The six validation tasks (the tuning set), or ``tasks`` (e.g. load_heldout_tasks())."""
        from f16rl.tasks.flights import fly_validation

        return fly_validation(controller, self.plant, tasks, controller_name=name)

    def close(self) -> None:
        if hasattr(self.plant, "close"):
            self.plant.close()
