"""The validation stage of `f16rl paper`: every trained controller flies the altitude tasks
(Fig. 10) on one plant; its flights are logged and drawn (Fig. 18 traces, Fig. 19-22
internals of test 6) inside the stage, so a resumed run need not fly them again."""

from __future__ import annotations

import time

from f16rl.errors import ConfigError
from f16rl.experiments.paper_log import log_validation
from f16rl.hierarchy import Strategy, strategy_label
from f16rl.experiments.validation import fly_validation, plot_internals, plot_validation_traces
from f16rl.plants import make_plant
from f16rl.tasks.altitude_tasks import load_validation_tasks
from f16rl.tasks.layers import strategy_controller

#: Fig. 19-22 show the internals of this task
INTERNALS_TASK = 6
#: the classical cascade's row (f16rl.classical; flown in every validation, trained on nothing)
CLASSICAL = "classical"


def build_controller(run, strategy: str):
    """The greedy controller of ``strategy`` from the run's best policies."""
    policies = {task: run.best(strategy, task).best_policy for task in Strategy(strategy).tasks}
    return strategy_controller(run.config, strategy, policies)


def selected_tasks(run):
    tasks = load_validation_tasks()
    if not run.settings.validation_tasks:
        return tasks
    known = {t.id for t in tasks}
    for t in run.settings.validation_tasks:
        if t not in known:
            raise ConfigError(f"validation task {t} does not exist; allowed: {', '.join(map(str, sorted(known)))}")
    return tuple(t for t in tasks if t.id in run.settings.validation_tasks)


def validate(run, plant_name: str, recorder, model=None) -> dict:
    t0 = time.perf_counter()
    tasks = selected_tasks(run)
    plant = make_plant(plant_name)
    out: dict = {"plant": plant_name, "controllers": {}, "steps": 0, "figures": []}
    vals = []
    from f16rl.classical import ClassicalController

    try:
        flown = [(s, strategy_label(s), build_controller(run, s)) for s in run.controllers()]
        flown.append((CLASSICAL, CLASSICAL, ClassicalController()))
        for strategy, label, ctrl in flown:
            tc = time.perf_counter()
            v = fly_validation(ctrl, plant, tasks, controller_name=label)
            vals.append(v)
            steps = sum(r.flight.n_steps for r in v.results)
            out["steps"] += steps
            out["controllers"][label] = {
                "strategy": strategy,
                "scores": {str(r.task.id): float(r.score) for r in v.results},
                "terminations": {str(r.task.id): r.termination.name for r in v.results},
                "mean": v.mean_score, "steps": steps, "wall_time_s": time.perf_counter() - tc,
            }
            log_validation(recorder, v, f"validation/{plant_name}/{strategy}", label, ctrl, run.seed, model)
            for r in v.results:
                if r.task.id == INTERNALS_TASK:
                    name = f"fig_internals_test{INTERNALS_TASK}_{strategy}_{plant_name}.png"
                    plot_internals(r, run.run_dir / name,
                                   title=f"Test {INTERNALS_TASK} internals, {label}, {plant_name} plant",
                                   classical_actions=[getattr(lay, "classical_action", -1) for lay in ctrl.layers]
                                   if hasattr(ctrl, "layers") else ())
                    out["figures"].append(name)
    finally:
        if hasattr(plant, "close"):
            plant.close()
    if vals:
        name = f"fig18_validation_{plant_name}.png"
        plot_validation_traces(vals, run.run_dir / name)
        out["figures"].append(name)
    out["wall_time_s"] = time.perf_counter() - t0
    return out
