"""Adaptation studies: change the aircraft under a trained controller, keep learning online,
measure the recovery (thesis Part I section VII's open question).

The pieces, one module each: the paper run's trained controller
(:mod:`~f16rl.experiments.paper.controllers`), the aircraft before and after the change
(:mod:`~f16rl.experiments.adapt.aircraft`), online learning by one learner per layer in turns
(:mod:`~f16rl.experiments.adapt.online`), a change that hits mid-flight
(:class:`f16rl.plants.change.ChangeAtStep`), the summary (:mod:`~f16rl.experiments.adapt.summary`)
and its report (:mod:`~f16rl.experiments.adapt.report`). This module runs the study.

The six-task validation score of the whole controller is taken after every layer turn:
that is the recovery curve.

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

from dataclasses import asdict, dataclass, replace
from pathlib import Path

from f16rl.experiments.adapt.scenarios import Condition
from f16rl.experiments.adapt.summary import AdaptSummary, CurvePoint, recovery_target, summarise
from f16rl.experiments.adapt.aircraft import Aircraft
from f16rl.experiments.paper.controllers import TrainedController
from f16rl.errors import ConfigError
from f16rl.experiments.adapt.online import EXPLORATIONS, ORDERS, STEP_SIZES, OnlineLearner, make_layers
from f16rl.plants.registry import LINEAR, check_plant_name
from f16rl.seeding import check_seed
from f16rl.settings import Int, Num, check_value


# -- the study -------------------------------------------------------------------------

@dataclass(frozen=True)
class AdaptSettings:
    strategy: str = "hrl"
    plant: str = LINEAR
    layers: tuple[str, ...] = ()  # learning tasks; () = all
    max_samples: int = 1_000_000  # online samples after the change (adapting agent)
    fresh_max_samples: int | None = None  # fresh agent's cap (None: max_samples; 0: no fresh agent)
    round_samples: int = 48_000  # samples per layer turn
    seed: int = 0
    alpha_restart: float = 0.05  # Eq. 9 tables of the adapting agent restart here (module docstring)
    eps_restart: float = 0.02
    trace_task: int = 6  # validation task of the time-trace figure
    safe: bool = True  # the safe rule of experiments.online (False: every layer deploys its own best)
    order: str = "bottom-up"  # the adapting learner's layer order (online.ORDERS); the fresh agent: bottom-up
    exploration: str = "decay"  # the adapting learner's exploration (online.EXPLORATIONS)
    step_size: str = "decay"  # and its step size (online.STEP_SIZES); the fresh agent: the training's

    def __post_init__(self) -> None:
        for name in ("max_samples", "round_samples"):
            check_value(Int(1), getattr(self, name), f"--{name.replace('_', '-')}")
        if self.fresh_max_samples is not None:
            check_value(Int(0), self.fresh_max_samples, "--fresh-max-samples")
        check_seed(self.seed, "--seed")
        for name in ("alpha_restart", "eps_restart"):
            check_value(Num(0.0, 1.0), getattr(self, name), f"--{name.replace('_', '-')}")
        check_plant_name(self.plant)
        for flag, value, allowed in (("--order", self.order, ORDERS), ("--exploration", self.exploration, EXPLORATIONS),
                                     ("--step-size", self.step_size, STEP_SIZES)):
            if value not in allowed:
                raise ConfigError(f"{flag} must be one of {', '.join(allowed)} (got {value!r})")

    @property
    def fresh_cap(self) -> int:
        return self.max_samples if self.fresh_max_samples is None else self.fresh_max_samples


def _point(samples: int, v, layer: str, heldout=None) -> CurvePoint:
    return CurvePoint(int(samples), float(v.mean_score), tuple(float(r.score) for r in v.results), layer,
                      tuple(r.termination.name for r in v.results),
                      None if heldout is None else float(heldout.mean_score))


class _Curve:
    """Validation after every turn, logged; an unchanged controller keeps its last score."""

    def __init__(self, learner: OnlineLearner, aircraft: Aircraft, base: int, label: str, log, stream) -> None:
        self.learner, self.aircraft = learner, aircraft
        self.base, self.label, self.log, self.stream = base, label, log, stream
        self.points: list[CurvePoint] = []
        self._last: tuple | None = None
        self.last_validation = None

    def add(self, layer: str = ""):
        from f16rl.tasks.altitude_tasks import load_heldout_tasks

        pols = self.learner.policies()
        key = tuple(pols[t].tobytes() for t in sorted(pols))
        if self._last is not None and self._last[0] == key:
            v, vh = self._last[1]
        else:
            ctrl = self.learner.controller()
            v = self.aircraft.validate(ctrl, self.label)
            self.log(v, ctrl, f"{self.learner.stage}/validation/{len(self.points):03d}", self.aircraft)
            vh = self.aircraft.validate(ctrl, self.label, load_heldout_tasks())
            self._last = (key, (v, vh))
        self.last_validation = v
        pt = _point(self.learner.samples - self.base, v, layer, vh)
        self.points.append(pt)
        if self.stream is not None:
            print(f"[adapt] {self.label}: {pt.samples} samples ({layer or 'start'}), validation {pt.score:.2f}",
                  file=self.stream, flush=True)
        return v


def run_adaptation(trained: TrainedController, scenario, settings: AdaptSettings, out_dir: Path,
                   stream=None) -> AdaptSummary:
    """The whole study of ``scenario`` for ``trained`` (see the module docstring); writes the
    MCAP log, figures, report.md and summary.json into ``out_dir``; returns the summary."""
    import time

    from f16rl.experiments.adapt import report as R
    from f16rl.recording import Recorder

    t0 = time.perf_counter()
    before_cond = Condition(plant=settings.plant)
    after_cond = scenario.apply(before_cond)
    learn = settings.layers or trained.tasks
    cfg, strat = trained.config, trained.strategy
    # both aircraft first: an untrimmable condition fails before anything is written
    before = Aircraft(before_cond, cfg, strat)
    after = Aircraft(after_cond, cfg, strat)
    out_dir.mkdir(parents=True, exist_ok=True)
    meta = {"run_id": out_dir.name, "config": cfg.to_dict(), "seed": settings.seed,
            "scenario": scenario.as_dict(), "from_run": str(trained.run_dir), "controller": strat,
            "stages": trained.stages}
    with Recorder(out_dir / "run.mcap", meta) as rec:
        def log_val(v, ctrl, stage, env):
            R.log_validation(rec, v, stage, strat, ctrl, settings.seed,
                             env.model if env.learning_plant is None else None)

        learner = OnlineLearner(cfg, strat, make_layers(trained, learn, settings.seed, "adapt",
                                                            restart=(settings.alpha_restart, settings.eps_restart),
                                                            exploration=settings.exploration,
                                                            step_size=settings.step_size),
                                settings.round_samples, rec, "adapt", safe=settings.safe, order=settings.order)
        pre = _Curve(learner, before, 0, f"{strat} before the change", log_val, stream)
        pre.add()
        if scenario.at_samples:
            learner.run(before, scenario.at_samples, on_turn=lambda t: pre.add(t) and False)
        v_before = pre.last_validation
        ctrl_before = learner.controller()
        change_samples, change_steps = learner.samples, learner.steps
        rec.event("change", {"scenario": scenario.name, "changes": [c.describe() for c in scenario.changes],
                             "at_samples": change_samples, "before": before_cond.as_dict(),
                             "after": after_cond.as_dict(), "description": scenario.description})
        curve = _Curve(learner, after, change_samples, f"{strat} after the change", log_val, stream)
        v_after0 = curve.add()
        target = recovery_target(v_before.mean_score)
        n_gates = len(learner.gates)
        flying_after0 = learner.flying_evaluation(after) if settings.safe else None
        learner.run(after, settings.max_samples, on_turn=lambda t: curve.add(t) and False)
        v_final = curve.last_validation
        flying_final = learner.flying_evaluation(after) if settings.safe else None
        gates = tuple(asdict(g) for g in learner.gates[n_gates:])
        exploration = {t: c.as_dict() for t, c in learner.exploration.items()}
        rec.event("adaptation_done", {"samples": learner.samples - change_samples, "score": v_final.mean_score})

        fresh_points: list[CurvePoint] = []
        if settings.fresh_cap > 0:
            fresh = OnlineLearner(cfg, strat, make_layers(trained, learn, settings.seed, "fresh", fresh=True),
                                  settings.round_samples, rec, "fresh", safe=settings.safe)
            fc = _Curve(fresh, after, 0, f"fresh {strat}", log_val, stream)
            fc.add()
            if fc.points[-1].score < target:
                fresh.run(after, settings.fresh_cap, on_turn=lambda t: fc.add(t).mean_score >= target)
            fresh_points = fc.points
            rec.event("fresh_done", {"samples": fresh.samples, "score": fc.points[-1].score})

        mid = None
        if scenario.at_time_s is not None and before_cond.plant == after_cond.plant:
            from f16rl.tasks.flights import fly_validation
            from f16rl.plants.change import ChangeAtStep
            from f16rl.tasks.altitude_tasks import load_validation_tasks

            plant = ChangeAtStep(before.plant, after_cond.dynamics, round(scenario.at_time_s / before.plant.dt_s))
            tasks = [t for t in load_validation_tasks() if t.id == settings.trace_task]
            mid = fly_validation(ctrl_before, plant, tasks, controller_name=f"change at {scenario.at_time_s:g} s")
            plant.restore()
            rec.event("change_mid_flight", {"task": settings.trace_task, "at_time_s": scenario.at_time_s,
                                            "after": after_cond.as_dict(), "score": mid.mean_score})
            log_val(mid, ctrl_before, "adapt/mid_flight_change", before)
        # what a fixed classical design loses: the cascade (f16rl.classical) before and after,
        # never learning (logged like the learned controller's flights); and the cascade
        # re-designed on the changed model (experiments.adapt.yardsticks), on the same tasks
        from f16rl.classical import ClassicalController
        from f16rl.experiments.adapt.yardsticks import Yardstick, fly_yardsticks
        from f16rl.tasks.altitude_tasks import load_heldout_tasks

        classical = ClassicalController()
        v_classical = before.validate(classical, "classical")
        log_val(v_classical, classical, "classical/before", before)
        fixed, redesigned = fly_yardsticks(after, cfg, load_heldout_tasks(),
                                           lambda v, c, stage: log_val(v, c, stage, after))
        cl_scores = [float(v_classical.mean_score), fixed.tuning]
        summary = summarise(scenario, settings, trained, before_cond, after_cond, v_before, v_after0,
                            curve.points, fresh_points, learner.samples - change_samples, change_samples,
                            time.perf_counter() - t0)
        summary = replace(summary, classical_before=cl_scores[0], classical_after=cl_scores[1], gates=gates,
                          exploration=exploration,
                          flying_signals_right_after=None if flying_after0 is None else flying_after0[0][0],
                          flying_signals_final=None if flying_final is None else flying_final[0][0],
                          heldout_before=pre.points[-1].heldout_score,
                          heldout_right_after=curve.points[0].heldout_score,
                          heldout_final=curve.points[-1].heldout_score,
                          steps_online=learner.steps - change_steps,
                          yardsticks=(fixed.as_dict(), redesigned.as_dict())
                          + ((Yardstick(f"fresh agent ({fresh_points[-1].samples:,} samples)", fresh_points[-1].score,
                                        fresh_points[-1].heldout_score).as_dict(),) if fresh_points else ()))
        figs = R.figures(out_dir, summary, curve.points, fresh_points, v_before, v_after0, v_final, mid,
                         settings.trace_task)
        summary = replace(summary, figures=tuple(figs))
        for env in (before, after):
            env.close()
    R.write_outputs(out_dir, summary)
    return summary
