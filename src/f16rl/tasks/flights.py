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
from f16rl.learning import kernels as K
from f16rl.learning.problem import classical_arrays, plant_par
from f16rl.learning.scoring import signal_score
from f16rl.model import states
from f16rl.plants import Plant, Termination, make_plant
from f16rl.plants.linear import LinearPlant
from f16rl.tasks.altitude_tasks import AltitudeTask, load_validation_tasks
from f16rl.tasks.controller import Controller, FlatController, Flight, HierarchicalController, fly
from f16rl.fileio import pyplot, save_figure
from f16rl.recording.plot import plot_dense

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


# -- validation flights in the compiled kernels -----------------------------------------

@dataclass(frozen=True, eq=False)
class KernelController:
    """A controller as the kernels' evaluation flight flies it (kernels.record_flight):
    the frozen levels' arrays, the flat policy, and for each column of the controller's
    internals (layer_names order, top first) its level (-1: the flat policy)."""

    kind: int
    options: bool
    hybrid: bool
    levels: K.LevelArrays
    classical: K.ClassicalArrays
    flat: K.FlatArrays
    fl_vals: np.ndarray
    fl_pol: np.ndarray
    columns: tuple[int, ...]


def _edges_row(dst: np.ndarray, row: int, edges) -> int:
    edges = np.asarray(edges, dtype=np.float64)
    if edges.size > K.MAX_BINS:
        raise ValueError("more bins than the kernels hold")
    dst[row, : edges.size] = edges
    return edges.size


def kernel_controller(controller) -> KernelController | None:
    """The kernels' arrays that fly ``controller`` as it flies itself (a hierarchy, hybrid or
    not, with options on every layer or on none; the flat controller; the classical cascade,
    as a hybrid hierarchy whose every level holds its loop, one bin, action 0), or None
    when it is none of these (then it flies in Python)."""
    from f16rl.classical.controller import ClassicalController

    lv_edges, lv_vals = np.zeros((3, K.MAX_BINS)), np.zeros((3, K.MAX_BINS))
    lv_nedges, lv_pol = np.zeros(3, dtype=np.int64), np.zeros((3, K.MAX_BINS), dtype=np.int64)
    lv_bound, lv_tmax = np.full(3, -1.0), np.zeros(3, dtype=np.int64)  # beta_B off, beta_T off
    fl_edges, fl_nedges, fl_nbins = np.zeros((3, K.MAX_BINS)), np.zeros(3, dtype=np.int64), np.ones(3, dtype=np.int64)
    fl_vals, fl_pol = np.zeros(1), np.zeros(1, dtype=np.int64)
    loops, cl_action = None, [-1, -1, -1]
    options = hybrid = False
    try:
        if isinstance(controller, FlatController):
            f = controller.flat
            for i, d in enumerate((f.h_binning, f.q_binning, f.gamma_binning)):
                fl_nedges[i] = _edges_row(fl_edges, i, d.edges)
                fl_nbins[i] = d.n_bins
            kind, columns = 3, (-1,)
            fl_vals = np.asarray(f.action_values, dtype=np.float64)
            fl_pol = np.ascontiguousarray(f.policy, dtype=np.int64).reshape(-1)  # C order: the kernels' state
        elif isinstance(controller, ClassicalController):
            columns = tuple(lay.level for lay in controller.layers)
            kind, hybrid, loops = columns[0], True, controller.loops
            cl_action = [0, 0, 0]  # no edges: one bin, whose action 0 is the loop
        elif isinstance(controller, HierarchicalController):
            columns = tuple(layer(lay.name).level for lay in controller.layers)
            kind = columns[0]
            opts = {lay.options is not None for lay in controller.layers}
            if len(opts) != 1:
                return None
            options = opts.pop()
            hybrid, loops = controller.classical is not None, controller.classical
            for lay, lv in zip(controller.layers, columns):
                lv_nedges[lv] = _edges_row(lv_edges, lv, lay.binning.edges)
                lv_vals[lv, : lay.action_values.size] = lay.action_values
                lv_pol[lv, : lay.policy.size] = lay.policy
                cl_action[lv] = lay.classical_action
                if options:
                    lv_bound[lv], lv_tmax[lv] = lay.options.bound, lay.options.max_steps
        else:
            return None
    except ValueError:
        return None
    cl = classical_arrays(loops, [0, 0, 0])._replace(action=np.array(cl_action, dtype=np.int64))
    return KernelController(kind, options, hybrid, K.LevelArrays(lv_edges, lv_nedges, lv_vals, lv_pol, lv_bound,
                                                                lv_tmax),
                            cl, K.FlatArrays(fl_edges, fl_nedges, fl_nbins), fl_vals, fl_pol, columns)


def compiled_plant(plant) -> bool:
    """``plant`` is one the kernels step exactly as they train: the linear plant, no input
    delay, no elevator rate limit, 100 Hz, level trim (its reset re-trims, so no constant term)."""
    return (type(plant) is LinearPlant and plant.input_delay_steps == 0 and not plant.elevator_rate_limit_deg_s
            and plant.dt_s == states.DT_S
            and not (plant.model.meta or {}).get("gamma_trim_deg", 0.0))


def fly_compiled(kc: KernelController, plant: LinearPlant, reference: np.ndarray, layer_names) -> Flight:
    """:func:`f16rl.tasks.controller.fly` of the controller ``kc`` was made from on the
    linear ``plant`` (reset first), in the compiled evaluation flight: the kernels'
    arithmetic (the plant stepped as in training; a plain-Python flight on that arithmetic
    gives the same Flight bit for bit, tests/test_flights_compiled.py). The flight's
    ``meta`` names the stepper and its RK4 matrices, so its log replays on them."""
    plant.reset()
    phi, gam = plant.model.rk4(plant.dt_s)
    pa = K.PlantArrays(phi, gam, plant_par(plant.model, plant.limits))
    reference = np.asarray(reference, dtype=np.float64)
    n = reference.size
    ref = np.append(reference, reference[-1] if n else 0.0)  # the kernel reads one sample ahead
    acts = np.zeros((3, n), dtype=np.uint8)
    rec, rec_i = np.zeros((n + 1, K.N_REC)), np.zeros((max(n, 1), K.N_REC_I), dtype=np.int64)
    k, term, _ = K.record_flight(pa, kc.levels, kc.classical, kc.flat, kc.kind, kc.options, kc.hybrid, kc.fl_vals,
                                 kc.fl_pol, ref, acts, rec, rec_i)
    return _flight(kc, layer_names, plant, reference, k, term, rec[: k + 1, K.REC_X:K.REC_X + 9],
                   rec[:k, K.REC_THRUST], rec[:k, K.REC_CMD:K.REC_CMD + 3], rec_i[:k, K.REC_BIN:K.REC_BIN + 3],
                   rec_i[:k, K.REC_AGE:K.REC_AGE + 3], acts, {"stepper": "kernel-linear", "phi": phi, "gam": gam})


def fly_stepped(kc: KernelController, plant: Plant, reference: np.ndarray, layer_names) -> Flight:
    """:func:`fly_compiled` on any plant (JSBSim): the same flight by the plain-Python loop
    (:func:`f16rl.learning.plain_loop.record_flight`, the kernels' flight on lists) around
    ``plant``; on a linear plant in the kernels' arithmetic it is fly_compiled's Flight bit
    for bit (tests/test_flights_compiled.py)."""
    from f16rl.learning.plain_loop import PlantStepper, record_flight

    reference = np.asarray(reference, dtype=np.float64)
    n = reference.size
    ref = reference.tolist() + [float(reference[-1]) if n else 0.0]
    k, term, xs, u0s, rec, acts = record_flight(kc.kind, kc.options, kc.levels, kc.classical if kc.hybrid else None,
                                                kc.flat, kc.fl_vals, kc.fl_pol, ref, PlantStepper(plant),
                                                states.VELOCITY_HOLD_GAIN_LBF_PER_MPS)
    cmd, bins, ages = np.zeros((k, 3)), np.zeros((k, 3), dtype=np.int64), np.zeros((k, 3), dtype=np.int64)
    for lv, rows in enumerate(rec):
        if rows:
            c, b, a = zip(*rows)
            cmd[:, lv], bins[:, lv], ages[:, lv] = c, b, a
    return _flight(kc, layer_names, plant, reference, k, term, np.array(xs, dtype=np.float64).reshape(k + 1, 9),
                   np.array(u0s, dtype=np.float64), cmd, bins, ages, np.array(acts, dtype=np.int64).reshape(3, -1),
                   {})


def _flight(kc, layer_names, plant, reference, k, term, x, thrust, cmd, bins, ages, acts, meta) -> Flight:
    """The Flight of k steps from a recorded flight: states x_0..x_k, per step the thrust
    command, per level (lowest first) its command, bin and steps held, and its actions."""
    cols = kc.columns
    lv = [0 if c < 0 else c for c in cols]  # the flat policy's record is level 0's
    value = cmd[:, lv]
    ref_cols = np.empty((k, len(cols)))
    ref_cols[:, 0] = reference[:k]
    ref_cols[:, 1:] = value[:, :-1]  # each layer tracks the command of the one above
    obs = x[:k][:, [states.H if c < 0 else K.LEVEL_VAR_IN[c] for c in cols]]
    age = ages[:, lv]
    u = np.column_stack([thrust, value[:, -1]])
    return Flight(layer_names=tuple(layer_names), t_s=np.arange(k) * plant.dt_s, reference=reference[:k].copy(),
                  x=x[:k], x_next=x[1:], u=u, ref=ref_cols, obs=obs, err=ref_cols - obs, err_index=bins[:, lv],
                  action_index=acts[lv][:, :k].T.astype(np.int64), action_value=value, option_age=age,
                  decided=age == 1, termination=Termination(int(term)), plant_name=plant.name, meta=meta)


def fly_validation(
    controller: Controller,
    plant_name: str | Plant = "linear",
    tasks: Sequence[AltitudeTask] | None = None,
    *,
    controller_name: str = "controller",
    trim=None,
) -> ValidationResult:
    """Fly every task (default: the paper's six) from trim with velocity hold: the
    kernels' flight of the controller, compiled on the linear plant (:func:`fly_compiled`),
    around any other plant in plain Python (:func:`fly_stepped`); a controller the kernels
    do not fly by :func:`f16rl.tasks.controller.fly`."""
    tasks = load_validation_tasks() if tasks is None else tuple(tasks)
    plant = plant_name if isinstance(plant_name, Plant) else make_plant(plant_name, trim=trim)
    kc = kernel_controller(controller) if plant.dt_s == states.DT_S else None
    flown = fly_compiled if compiled_plant(plant) else fly_stepped
    try:
        results = []
        for task in tasks:
            ref = task.reference_m(plant.dt_s)
            n = ref.size - 1
            if kc is not None:
                flight = flown(kc, plant, ref[:n], controller.layer_names)
            else:
                flight = fly(controller, plant, ref[:n])
            results.append(TaskResult(task, task_score(flight, ref, n), flight, ref))
    finally:
        if not isinstance(plant_name, Plant) and hasattr(plant, "close"):
            plant.close()
    return ValidationResult(controller_name, plant.name, tuple(results))


# -- figures ---------------------------------------------------------------------------
# Drawn with fixed margins and legend corners: tight_layout draws the figure once more to
# measure it, and a legend's "best" place searches every vertex of every line (9000-step
# flights, six controllers a panel); the two were over half of a figure's time here.
_LEGEND = dict(fontsize=7, loc="upper left")
#: above the axes, off the data (for the rows whose lines fill the whole panel)
_LEGEND_OUT = dict(fontsize=7, loc="lower left", bbox_to_anchor=(0.0, 1.0), ncol=3, frameon=False)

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
        ax.legend(**_LEGEND)
    for j in range(len(tasks), nrow * ncol):
        axes[j // ncol][j % ncol].axis("off")
    fig.suptitle(title or f"Validation tasks, {validations[0].plant_name} plant")
    fig.subplots_adjust(left=0.06, right=0.98, bottom=0.08, top=0.9, wspace=0.25, hspace=0.45)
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
        a0.legend(**_LEGEND)
        a1.plot(t, f.err[:, i], lw=1.0, label=f"{var}_err")
        a1.set_ylabel(f"{var}_err [{unit}]")
        tw = a1.twinx()
        tw.step(t, f.err_index[:, i], where="post", color="tab:orange", lw=0.8, label="bin")
        tw.set_ylabel("discrete state", color="tab:orange")
        # a layer that switches its action every few steps draws a solid band at 100 Hz:
        # its block means and min-max instead (recording.plot.plot_dense says when)
        a2.set_ylabel(f"{act} [{act_unit}]")
        if plot_dense(a2, t, f.action_value[:, i], color="tab:blue", label=act, step=True):
            a2.legend(**_LEGEND_OUT)
        if i < len(classical_actions) and classical_actions[i] >= 0:
            on = f.action_index[:, i] == classical_actions[i]
            for ax in (a0, a1, a2):
                ax.fill_between(t, 0, 1, where=on, step="post", color="0.8", alpha=0.6, lw=0,
                                transform=ax.get_xaxis_transform(), label="classical loop" if ax is a2 else None)
            if on.any():
                a2.legend(**_LEGEND)
        a0.set_title(name if i else f"{name}  (score {result.score:.1f})", fontsize=9)
    b0, b1, b2 = axes[n_layers]
    plot_dense(b0, t, f.u[:, states.DELTA_E_CMD], color="k", label="delta_e_cmd", step=True, lw=0.8)
    plot_dense(b0, t, f.x[:, states.DELTA_E], color="tab:blue", label="delta_e")
    b0.set_ylabel("elevator [deg]")
    b0.legend(**_LEGEND_OUT)
    b1.plot(t, f.u[:, states.T_CMD], lw=1.0, label="T_cmd")
    b1.plot(t, f.x[:, states.T], lw=1.0, label="T")
    b1.set_ylabel("thrust [lbf]")
    b1.legend(**_LEGEND)
    b2.plot(t, f.x[:, states.V], lw=1.0)
    b2.set_ylabel("V [m/s]")
    for row in axes:
        for ax in row:
            ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    fig.suptitle(title or f"Test {result.task.id} internals ({f.plant_name} plant"
                 + (f", {f.termination.name}" if f.termination != Termination.NONE else "") + ")")
    fig.subplots_adjust(left=0.06, right=0.95, bottom=0.06, top=0.93, wspace=0.42, hspace=0.38)
    out = save_figure(fig, path)
    return out
