"""The validation stage of `f16rl paper`: every trained controller flies the altitude tasks
on one plant, both task sets: the tuning set (the paper's six tests, Fig. 10) and the
held-out set (data/heldout_tasks.toml, never used to choose a setting); its flights are
logged and drawn (Fig. 18 traces per set, Fig. 19-22 internals of test 6) inside the stage,
so a resumed run need not fly them again.

The stage's record keeps the tuning set where it always was (``controllers``: per controller
its scores, terminations and mean) and the held-out set beside it in the same shape
(``heldout``: ``tasks``, ``controllers``, ``steps``, ``wall_time_s``); ``steps`` counts both.

The flights go into the run's log (``run.mcap``) in one flights block (flight k of every
controller at one log time) and, as a flight log a viewer opens on its own (docs/viewer.md),
into ``validation_<plant>.mcap`` beside it; the validation stage of the plant the run trained on
also writes ``evaluation.mcap``: the four evaluation flights of every controller's best policy
(the best top layer's, flown again as its stage flew them, bit for bit the flights at the end
of that stage in run.mcap), signal k of every controller at one log time."""

from __future__ import annotations

import time
from dataclasses import asdict

from f16rl.errors import ConfigError
from f16rl.experiments.common.flight_log import flight_log, log_validation
from f16rl.hierarchy import Strategy, strategy_label
from f16rl.tasks.flights import fly_validation, plot_internals, plot_validation_traces
from f16rl.plants import default_trim_path, make_plant, plant_entry
from f16rl.tasks.altitude_tasks import load_task_set
from f16rl.tasks.layers import strategy_controller

#: Fig. 19-22 show the internals of this task
INTERNALS_TASK = 6
#: the classical cascade's row (f16rl.classical; flown in every validation, trained on nothing)
CLASSICAL = "classical"


def build_controller(run, strategy: str):
    """The greedy controller of ``strategy`` from the run's best policies."""
    policies = {task: run.best(strategy, task).best_policy for task in Strategy(strategy).tasks}
    return strategy_controller(run.config, strategy, policies, classical=run.classical_loops())


#: the held-out set's key in a validation stage's record
HELDOUT = "heldout"
#: the flight logs beside run.mcap (docs/viewer.md)
EVALUATION_LOG = "evaluation.mcap"


def validation_log_name(plant_name: str) -> str:
    """``validation_<plant>.mcap``: the validation stage's flight log."""
    return f"validation_{plant_name}.mcap"


def flight_log_meta(run, what: str) -> dict:
    """The run metadata of a flight log of ``run`` (the run's, and what the log holds)."""
    return {"run_id": run.run_id, "config": run.config.to_dict(), "seed": run.seed, "settings": asdict(run.settings),
            "trim_digest": run.trim_digest, "flight_log": what}


def log_evaluation_flights(run, recorder, model) -> list[int]:
    """The four evaluation flights of every controller's best top-layer policy (and its lower
    layers' best, as its stage trained over them), flown as the stage's end flew them
    (TrainingLog.record_evaluations on the run's training plant), in one flights block with a
    flight table; the best policies attached (``<stage>/best_policy.npz``: ``replay --check-policy``)."""
    from f16rl.replay.training_log import TrainingLog

    logs = []
    for strategy in run.controllers():
        layers = Strategy(strategy).tasks
        best = run.best(strategy, layers[-1])
        lower = {t: run.best(strategy, t).best_policy for t in layers[:-1]}
        tl = TrainingLog(recorder, task=layers[-1], strategy=strategy, config=run.config, seed=best.seed, model=model,
                         lower_policies=lower, stage=best.name, plant=run.plant, classical=run.classical_loops(),
                         timescale_model=model if run.on_thesis_aircraft else None)
        name = f"{best.name}/best_policy.npz"
        recorder.attach(name, tl.policy_arrays(best.best_policy))
        logs.append((tl, best, name))
    out = []
    with recorder.flights(viewer=True):
        for tl, best, name in logs:
            out += tl.record_evaluations(best.best_policy, name).values()
    return out


def selected_tasks(run, task_set: str = "tuning"):
    """The run's tasks of ``task_set`` (settings validation_tasks / heldout_tasks; empty = all)."""
    tasks = load_task_set(task_set)
    chosen = run.settings.validation_tasks if task_set == "tuning" else run.settings.heldout_tasks
    if not chosen:
        return tasks
    known = {t.id for t in tasks}
    for t in chosen:
        if t not in known:
            what = "validation task" if task_set == "tuning" else f"{task_set} task"
            raise ConfigError(f"{what} {t} does not exist; allowed: {', '.join(map(str, sorted(known)))}")
    return tuple(t for t in tasks if t.id in chosen)


def _summary(strategy: str, v, wall_time_s: float) -> dict:
    """One controller's flights of one task set, as the stage's record keeps them."""
    return {"strategy": strategy,
            "scores": {str(r.task.id): float(r.score) for r in v.results},
            "terminations": {str(r.task.id): r.termination.name for r in v.results},
            "mean": v.mean_score, "steps": sum(r.flight.n_steps for r in v.results), "wall_time_s": wall_time_s}


def validation_plant(run, plant_name: str, model=None):
    """(the plant a validation of ``run`` flies, the make_plant options replay passes): the linear
    plant is the training model with the actuator the run trained with; the thesis's aircraft
    flies from its own trim."""
    from f16rl.plants.registry import NO_ACTUATOR, actuator_preset

    actuator = run.config.actuator
    options = {} if plant_entry(plant_name).nonlinear or actuator == NO_ACTUATOR else actuator_preset(actuator)
    if not run.on_thesis_aircraft:
        return make_plant(plant_name, **options), options  # the committed JSBSim trim, as always
    if plant_entry(plant_name).nonlinear:
        return make_plant(plant_name, trim=default_trim_path(run.aircraft)), options
    return make_plant(plant_name, trim=model if model is not None else run.linear_model(), **options), options


def validate(run, plant_name: str, recorder, model=None) -> dict:
    t0 = time.perf_counter()
    tasks = selected_tasks(run)
    heldout = selected_tasks(run, HELDOUT)
    plant, options = validation_plant(run, plant_name, model)
    out: dict = {"plant": plant_name, "controllers": {}, "steps": 0, "figures": [],
                 HELDOUT: {"tasks": [t.id for t in heldout], "controllers": {}, "steps": 0, "wall_time_s": 0.0}}
    vals, held = [], []
    logged = []  # (validation, stage, label, controller): what the logs get, in flight order
    from f16rl.classical import ClassicalController

    try:
        flown = [(s, strategy_label(s), build_controller(run, s)) for s in run.controllers()]
        flown.append((CLASSICAL, CLASSICAL, ClassicalController(run.classical_loops())))
        for strategy, label, ctrl in flown:
            tc = time.perf_counter()
            v = fly_validation(ctrl, plant, tasks, controller_name=label)
            vals.append(v)
            logged.append((v, f"validation/{plant_name}/{strategy}", label, ctrl))
            for r in v.results:
                if r.task.id == INTERNALS_TASK:
                    name = f"fig_internals_test{INTERNALS_TASK}_{strategy}_{plant_name}.png"
                    plot_internals(r, run.run_dir / name,
                                   title=f"Test {INTERNALS_TASK} internals, {label}, {plant_name} plant",
                                   classical_actions=[getattr(lay, "classical_action", -1) for lay in ctrl.layers]
                                   if hasattr(ctrl, "layers") else ())
                    out["figures"].append(name)
            out["controllers"][label] = _summary(strategy, v, time.perf_counter() - tc)
            th = time.perf_counter()
            h = fly_validation(ctrl, plant, heldout, controller_name=label)
            held.append(h)
            logged.append((h, f"validation/{plant_name}/{HELDOUT}/{strategy}", label, ctrl))
            out[HELDOUT]["controllers"][label] = c = _summary(strategy, h, time.perf_counter() - th)
            out[HELDOUT]["steps"] += c["steps"]
            out[HELDOUT]["wall_time_s"] += c["wall_time_s"]
            out["steps"] += out["controllers"][label]["steps"] + c["steps"]
    finally:
        if hasattr(plant, "close"):
            plant.close()
    if recorder is not None:  # no log (paper --no-log): no flight logs either
        def log_flights(rec):
            for v, stage, label, ctrl in logged:
                log_validation(rec, v, stage, label, ctrl, run.seed, model, plant_options=options or None)

        with recorder.flights():  # the tuning tasks' flights, then the held-out ones: task k side by side
            log_flights(recorder)
        with flight_log(run.run_dir / validation_log_name(plant_name),
                        flight_log_meta(run, f"validation flights on {plant_name}")) as rec:
            with rec.flights(viewer=True):
                log_flights(rec)
        out["flight_logs"] = [validation_log_name(plant_name)]
        if plant_name == run.plant and run.controllers():
            with flight_log(run.run_dir / EVALUATION_LOG,
                            flight_log_meta(run, f"the best policies' evaluation flights on {run.plant}")) as rec:
                log_evaluation_flights(run, rec, model if model is not None else run.linear_model())
            out["flight_logs"].append(EVALUATION_LOG)
    if vals:
        name = f"fig18_validation_{plant_name}.png"
        plot_validation_traces(vals, run.run_dir / name)
        out["figures"].append(name)
    if held and held[0].results:
        name = f"fig18_validation_{HELDOUT}_{plant_name}.png"
        plot_validation_traces(held, run.run_dir / name, title=f"Held-out tasks, {plant_name} plant")
        out["figures"].append(name)
    out["wall_time_s"] = time.perf_counter() - t0
    return out
