"""The trained controllers of a finished ``f16rl paper`` run, as a study loads them."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from f16rl.errors import ConfigError
from f16rl.hierarchy import STRATEGIES, Strategy
from f16rl.learning.config import LearningConfig


@dataclass(frozen=True, eq=False)
class TrainedController:
    strategy: Strategy
    config: LearningConfig
    q: dict[str, np.ndarray]  # task -> best Q-table
    policy: dict[str, np.ndarray]  # task -> its policy
    stages: dict[str, str]  # task -> stage name it came from
    run_dir: Path
    seed: int
    #: the run's aircraft's classical loops for a hybrid (None: the packaged default, JSBSim's)
    classical: object = None

    @property
    def tasks(self) -> tuple[str, ...]:
        return self.strategy.tasks

    def controller(self, policies: dict[str, np.ndarray] | None = None):
        """The greedy controller of these (or the given) policies."""
        from f16rl.tasks.layers import strategy_controller

        return strategy_controller(self.config, self.strategy, self.policy if policies is None else policies,
                                   classical=self.classical)


def check_controller(name: str) -> Strategy:
    if name not in STRATEGIES:
        raise ConfigError(f"unknown controller {name!r}; allowed: {', '.join(STRATEGIES)}")
    return Strategy(name)


def load_controller(run_dir: str | Path, strategy: str) -> TrainedController:
    """The best trained stages of ``strategy`` in paper run folder ``run_dir``."""
    from f16rl.experiments.paper import protocol as paper

    strategy = check_controller(strategy)
    run_dir = Path(run_dir)
    if not (run_dir / paper.RUN_FILE).is_file():
        raise ConfigError(f"{run_dir} is not a paper run folder (no {paper.RUN_FILE}); run f16rl paper first")
    run = paper.prepare_run(run_dir.parent, resume=run_dir.name)
    for name, *_ in paper.training_stages(run.settings):
        st = paper.load_stage(run_dir, name, run.config)
        if st is not None:
            run.stages[name] = st
    q, pol, names = {}, {}, {}
    for task in strategy.tasks:
        best = run.best(strategy, task)
        if best is None:
            have = ", ".join(run.controllers()) or "none"
            raise ConfigError(f"{run_dir} has no trained {strategy} controller ({task} not trained); "
                              f"trained controllers: {have}")
        # checked against the digest its stage record holds: a file changed since is not flown
        saved = paper.load_stage_qtable(run_dir, best.name, best.npz_digest)
        q[task], pol[task], names[task] = np.asarray(saved.q), np.asarray(saved.policy), best.name
    return TrainedController(strategy, run.config, q, pol, names, run_dir, run.seed, run.classical_loops())


def parse_layers(spec: str, strategy: str) -> tuple[str, ...]:
    """``all`` or a comma list of layer names -> learning tasks, in training order."""
    tasks = check_controller(strategy).tasks
    if spec == "all":
        return tasks
    names = [s.strip() for s in spec.split(",") if s.strip()]
    bad = [n for n in names if n not in tasks]
    if bad or not names:
        raise ConfigError(f"--layers for {strategy}: unknown {', '.join(bad) or '(empty)'}; "
                          f"allowed: all or {','.join(tasks)}")
    return tuple(t for t in tasks if t in names)
