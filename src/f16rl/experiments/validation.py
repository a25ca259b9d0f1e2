"""The six altitude validation tasks (Fig. 10) flown by a controller on a plant; Fig. 18-22.

Score per task: Eq. 10 over the h-gamma layer's 250 m domain
(:func:`f16rl.learning.scoring.signal_score`), with the compiled evaluation's
convention: the error after each step against the next reference sample, and every step
not flown after an envelope exit counted at the full domain.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from f16rl.hierarchy import FLAT_TASK, LEVELS, layer
from f16rl.learning.scoring import signal_score
from f16rl.model import states
from f16rl.plants import Plant, Termination, make_plant
from f16rl.tasks.altitude_tasks import AltitudeTask, load_validation_tasks
from f16rl.tasks.controller import Controller, Flight, fly
from f16rl.fileio import pyplot, save_figure

#: Eq. 10 domain of the validation score (section VI.B: "percentage of 250 m")
SCORE_DOMAIN_M = 250.0


@dataclass(frozen=True)
class TaskResult:
    task: AltitudeTask
    score: float  # Eq. 10, % of 250 m (0 = perfect, more negative = worse)
    flight: Flight
    reference_m: np.ndarray  # n_steps + 1 samples

    @property
    def termination(self) -> Termination:
        return self.flight.termination


@dataclass(frozen=True)
class ValidationResult:
    controller_name: str
    plant_name: str
    results: tuple[TaskResult, ...]

    @property
    def scores(self) -> dict[int, float]:
        return {r.task.id: r.score for r in self.results}

    @property
    def mean_score(self) -> float:
        """The paper's 'average tracking error' (Table 8, last column)."""
        return float(np.mean([r.score for r in self.results]))


def task_score(flight: Flight, reference_m: np.ndarray, n_steps: int) -> float:
    """Eq. 10 of one task flight (see the module docstring for the convention)."""
    flown = flight.n_steps
    counted = flown - 1 if flight.termination != Termination.NONE else flown
    err = np.abs(reference_m[1:counted + 1] - flight.x_next[:counted, states.H])
    return signal_score(float(err.sum()), flown, n_steps, SCORE_DOMAIN_M)


def fly_validation(
    controller: Controller,
    plant_name: str | Plant = "linear",
    tasks: Sequence[AltitudeTask] | None = None,
    *,
    controller_name: str = "controller",
    trim=None,
) -> ValidationResult:
    """Fly every task (default: the paper's six) from trim with velocity hold."""
    tasks = load_validation_tasks() if tasks is None else tuple(tasks)
    plant = plant_name if isinstance(plant_name, Plant) else make_plant(plant_name, trim=trim)
    try:
        results = []
        for task in tasks:
            ref = task.reference_m(plant.dt_s)
            n = ref.size - 1
            flight = fly(controller, plant, ref[:n])
            results.append(TaskResult(task, task_score(flight, ref, n), flight, ref))
    finally:
        if not isinstance(plant_name, Plant) and hasattr(plant, "close"):
            plant.close()
    return ValidationResult(controller_name, plant.name, tuple(results))


# -- figures ---------------------------------------------------------------------------

def plot_validation_traces(validations: Sequence[ValidationResult], path: str | Path, title: str = "") -> Path:
    """Fig. 18: altitude reference and each controller's response, one panel per task."""
    plt = pyplot()
    tasks = validations[0].results
    ncol = 3
    nrow = -(-len(tasks) // ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(5 * ncol, 3.2 * nrow), squeeze=False)
    for i, base in enumerate(tasks):
        ax = axes[i // ncol][i % ncol]
        t_ref = np.arange(base.reference_m.size) * states.DT_S
        ax.plot(t_ref, base.reference_m, "k--", lw=1.2, label="reference")
        for v in validations:
            r = v.results[i]
            f = r.flight
            label = f"{v.controller_name} ({r.score:.1f})"
            if r.termination != Termination.NONE:
                label += f" {r.termination.name}"
            ax.plot(f.t_s + states.DT_S, f.x_next[:, states.H], lw=1.0, label=label)
        ax.set_title(f"Test {base.task.id}: {base.task.name}")
        ax.set_xlabel("t [s]")
        ax.set_ylabel("h - h_trim [m]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    for j in range(len(tasks), nrow * ncol):
        axes[j // ncol][j % ncol].axis("off")
    fig.suptitle(title or f"Validation tasks, {validations[0].plant_name} plant")
    fig.tight_layout()
    out = save_figure(fig, path)
    return out


def _layer_axes(name: str) -> tuple[str, str, str, str]:
    """(tracked variable, its unit, command, its unit) of a layer, or of the flat agent."""
    if name == FLAT_TASK:  # tracks h like the top layer, commands the elevator like the lowest
        top, bottom = LEVELS[-1], LEVELS[0]
        return top.observed, top.observed_unit, bottom.command_name, bottom.commanded_unit
    lay = layer(name)
    return lay.observed, lay.observed_unit, lay.command_name, lay.commanded_unit


def plot_internals(result: TaskResult, path: str | Path, title: str = "",
                   classical_actions: Sequence[int] = ()) -> Path:
    """Fig. 19-22: per layer reference & response, error & discrete value, action; last
    row elevator command/response, thrust, velocity (all relative to trim).
    ``classical_actions`` (hybrid HRL, per layer top first, -1: none): the steps in which a
    layer handed control to its classical loop are shaded grey, as the thesis's Fig. 5.8."""
    plt = pyplot()
    f = result.flight
    t = f.t_s
    n_layers = len(f.layer_names)
    fig, axes = plt.subplots(n_layers + 1, 3, figsize=(14, 2.6 * (n_layers + 1)), squeeze=False)
    for i, name in enumerate(f.layer_names):
        var, unit, act, act_unit = _layer_axes(name)
        a0, a1, a2 = axes[i]
        a0.plot(t, f.ref[:, i], "k--", lw=1.0, label=f"{var}_ref")
        a0.plot(t, f.obs[:, i], lw=1.0, label=var)
        a0.set_ylabel(f"{var} [{unit}]")
        a0.legend(fontsize=7)
        a1.plot(t, f.err[:, i], lw=1.0, label=f"{var}_err")
        a1.set_ylabel(f"{var}_err [{unit}]")
        tw = a1.twinx()
        tw.step(t, f.err_index[:, i], where="post", color="tab:orange", lw=0.8, label="bin")
        tw.set_ylabel("discrete state", color="tab:orange")
        a2.step(t, f.action_value[:, i], where="post", lw=1.0)
        a2.set_ylabel(f"{act} [{act_unit}]")
        if i < len(classical_actions) and classical_actions[i] >= 0:
            on = f.action_index[:, i] == classical_actions[i]
            for ax in (a0, a1, a2):
                ax.fill_between(t, 0, 1, where=on, step="post", color="0.8", alpha=0.6, lw=0,
                                transform=ax.get_xaxis_transform(), label="classical loop" if ax is a2 else None)
            if on.any():
                a2.legend(fontsize=7)
        a0.set_title(name if i else f"{name}  (score {result.score:.1f})", fontsize=9)
    b0, b1, b2 = axes[n_layers]
    b0.plot(t, f.u[:, states.DELTA_E_CMD], "k--", lw=1.0, label="delta_e_cmd")
    b0.plot(t, f.x[:, states.DELTA_E], lw=1.0, label="delta_e")
    b0.set_ylabel("elevator [deg]")
    b0.legend(fontsize=7)
    b1.plot(t, f.u[:, states.T_CMD], lw=1.0, label="T_cmd")
    b1.plot(t, f.x[:, states.T], lw=1.0, label="T")
    b1.set_ylabel("thrust [lbf]")
    b1.legend(fontsize=7)
    b2.plot(t, f.x[:, states.V], lw=1.0)
    b2.set_ylabel("V [m/s]")
    for row in axes:
        for ax in row:
            ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    fig.suptitle(title or f"Test {result.task.id} internals ({f.plant_name} plant"
                 + (f", {f.termination.name}" if f.termination != Termination.NONE else "") + ")")
    fig.tight_layout()
    out = save_figure(fig, path)
    return out
