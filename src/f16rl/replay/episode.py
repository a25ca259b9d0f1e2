"""Exact replay of a logged episode, and the check that a logged greedy policy decides the same.

:func:`replay_episode` rebuilds the plant the log names, resets it with the logged
dynamics, and steps it with the logged actions mapped back to commands through the
logged action tables (velocity hold as logged). The regenerated series and return are then
compared bit for bit with the log; in a hierarchical training episode the upper layers'
logged decisions are checked along the replayed trajectory too (layers.py: the frozen
layers' policies, and the learning layer's option holds). Episodes of the compiled training kernels
(stepper "kernel-linear") are stepped with the kernels' own arithmetic, from the RK4
matrices stored in the log, after checking that the rebuilt plant has the same matrices.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from f16rl.errors import LogError, PlantError, ReplayMismatch
from f16rl.model import states
from f16rl.model.rk4 import blas_rk4_step
from f16rl.plants.linear import LinearPlant
from f16rl.recording.reader import LoggedEpisode, RunLog, open_log
from f16rl.recording.records import ReplayContext, thrust_cmd_of
from f16rl.recording.series import build_series, command_name, episode_return, logged_series_digest
from f16rl.replay.classical import ClassicalSpec, classical_of  # noqa: F401 (classical_of: re-exported)

PlantFactory = Callable[[ReplayContext], object]


@dataclass
class ReplayResult:
    episode: int
    info: dict
    context: ReplayContext
    x: np.ndarray  # (n+1, 9) states x_0..x_n
    u: np.ndarray  # (n, 2)
    series: dict[str, np.ndarray]
    termination: str
    replay_return: float | None
    checks: dict[str, bool] = field(default_factory=dict)
    mismatches: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)  # what could not be verified, and why

    @property
    def ok(self) -> bool:
        return not self.mismatches

    def raise_on_mismatch(self) -> None:
        if self.mismatches:
            raise ReplayMismatch(f"episode {self.episode}: " + "; ".join(self.mismatches))


def default_plant_factory(ctx: ReplayContext):
    """The plant the log names; a linear log that carries its model is rebuilt from it."""
    from f16rl.plants import PLANTS, make_plant

    extra = dict(ctx.extra)
    try:
        entry = PLANTS.get(ctx.plant)
        if entry is not None and not entry.needs_trim and "linear_model" in extra:
            from f16rl.recording.synthetic import model_from_extra

            return make_plant(ctx.plant, trim=model_from_extra(extra["linear_model"]), **dict(ctx.plant_options))
        return make_plant(ctx.plant, **dict(ctx.plant_options))
    except TypeError as exc:
        raise LogError(f"cannot rebuild plant {ctx.plant!r} with options {dict(ctx.plant_options)}: {exc}") from None


def _dynamics(ctx: ReplayContext, d: dict | None = None):
    from f16rl.plants.base import Dynamics

    try:
        return Dynamics(**(d if d is not None else dict(ctx.dynamics)))
    except TypeError as exc:
        raise LogError(f"logged dynamics {d or dict(ctx.dynamics)} are not f16rl Dynamics: {exc}") from None


class CascadeCommands:
    """The elevator command of step k of a flight whose layers may hand control to their
    classical loops: each layer's logged action is its table value, or, where it is the
    layer's loop, the loop's law on the replayed state; every loop's integrator runs at every
    step, as in the kernels and the controllers. Called in step order with the state x_k."""

    def __init__(self, ctx: ReplayContext, actions: np.ndarray, reference: np.ndarray, cl: ClassicalSpec) -> None:
        from f16rl.hierarchy import layer

        if reference is None or len(reference) < actions.shape[1]:
            raise LogError("a hybrid or classical flight needs its logged reference to be replayed")
        self.cl = cl
        self.levels = [layer(name).level for name in ctx.layers]
        self.observed = [states.STATE_NAMES.index(v) for v in ctx.tracked]
        self.values = [list(map(float, v)) for v in ctx.action_values]
        self.actions = actions.tolist()
        self.reference = np.asarray(reference, dtype=np.float64).tolist()
        self.integ = [0.0, 0.0, 0.0]
        #: (n_layers, n) the command each layer handed down, filled as the steps are taken
        self.values_used = np.full(actions.shape, np.nan)
        for i, vals in enumerate(self.values):
            top = len(vals) if cl.layer_actions[i] >= 0 else len(vals) - 1
            if actions.size and int(actions[i].max(initial=0)) > top:
                raise LogError("action index out of its table (corrupt log?)")

    def __call__(self, k: int, x) -> float:
        from f16rl.learning.plain_loop import classical_command

        cmd = self.reference[k]
        for i, lv in enumerate(self.levels):
            e = cmd - float(x[self.observed[i]])
            u = classical_command(lv, e, x, self.integ, self.cl)
            a = self.actions[i][k]
            cmd = u if a == self.cl.layer_actions[i] else self.values[i][a]
            self.values_used[i, k] = cmd
        return cmd


def _step_plant(plant, ctx: ReplayContext, x0_logged, de_cmd, changes, result_notes, thrust_cmd=None):
    """``de_cmd``: the elevator command per step, or a CascadeCommands (n = its steps)."""
    x = plant.reset(_dynamics(ctx))
    n = len(de_cmd.actions[0]) if isinstance(de_cmd, CascadeCommands) else de_cmd.shape[0]
    xs = np.empty((n + 1, states.N_STATES))
    us = np.empty((n, states.N_INPUTS))
    xs[0] = x
    at = {int(k): d for k, d in changes}
    early = None
    from f16rl.plants.base import Termination

    for k in range(n):
        if k in at:
            plant.set_dynamics(_dynamics(ctx, at[k]))
        thrust = -ctx.velocity_hold_gain * float(x[states.V]) if ctx.velocity_hold else 0.0
        if thrust_cmd is not None:  # open loop (f16rl compare): the logged command itself
            thrust = float(thrust_cmd[k]) + thrust if ctx.velocity_hold else float(thrust_cmd[k])
        u = np.array([thrust, de_cmd(k, x) if isinstance(de_cmd, CascadeCommands) else de_cmd[k]])
        us[k] = u
        x = plant.step(u)
        xs[k + 1] = x
        if early is None and plant.termination != Termination.NONE and k < n - 1:
            early = (k, plant.termination.name)
    if early is not None:
        result_notes.append(f"plant terminated ({early[1]}) at step {early[0]}, the log went on to step {n - 1}")
    return xs, us, plant.termination.name


def kernel_states(phi, gam, ctx: ReplayContext, x0, de_cmd) -> tuple[np.ndarray, np.ndarray]:
    """States x_0..x_n and inputs of the kernels' linear plant (their own plant_step) for
    elevator commands ``de_cmd`` (an array, or a CascadeCommands stepped with the states)."""
    from f16rl.learning.kernels import replay_linear

    # the kernels' actuator, as the context's plant options state it (none in older logs)
    opts = dict(ctx.plant_options)
    delay = int(opts.get("input_delay_steps", 0))
    de_step = float(opts.get("elevator_rate_limit_deg_s", 0.0)) * states.DT_S
    dq = np.zeros((max(delay, 1) + 1, 2))
    if not isinstance(de_cmd, CascadeCommands):
        return replay_linear(phi, gam, ctx.velocity_hold_gain, ctx.velocity_hold, x0, de_cmd, delay, de_step, dq)
    n = len(de_cmd.actions[0])
    xs = np.empty((n + 1, states.N_STATES))
    us = np.empty((n, states.N_INPUTS))
    xs[0] = x0
    one = np.empty(1)
    for k in range(n):
        one[0] = de_cmd(k, xs[k])
        x2, u = replay_linear(phi, gam, ctx.velocity_hold_gain, ctx.velocity_hold, xs[k], one, delay, de_step, dq)
        xs[k + 1], us[k] = x2[1], u[0]
    return xs, us


def _step_kernel(plant, ctx: ReplayContext, x0, de_cmd, mismatches, blas: bool = False):
    phi = np.asarray(ctx.phi).reshape(9, 9)
    gam = np.asarray(ctx.gam).reshape(9, 2)
    model = getattr(plant, "model", None)
    if model is None:
        mismatches.append(f"plant {ctx.plant!r} has no linear model to check the logged RK4 matrices against")
    else:
        p, g = blas_rk4_step(model.A, model.B, ctx.dt_s) if blas else model.rk4(ctx.dt_s)
        if not (np.array_equal(p, phi) and np.array_equal(g, gam)):
            mismatches.append("the rebuilt plant's RK4 matrices differ from the logged ones (other trim or dynamics)")
    xs, us = kernel_states(phi, gam, ctx, x0, de_cmd)
    term = "NONE"
    try:
        from f16rl.plants.linear import termination_of

        for k in range(1, xs.shape[0]):
            t = termination_of(xs[k], model, plant.limits) if model is not None else None
            if t is not None and t.name != "NONE":
                term = t.name
                break
    except (ImportError, AttributeError):
        pass
    return xs, us, term


def _equal(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and np.array_equal(a.view(np.uint64), b.view(np.uint64))


def replay_episode(log: RunLog | str, n: int, *, plant_factory: PlantFactory | None = None) -> ReplayResult:
    """Re-drive episode ``n`` of ``log`` and compare it with the log (see :class:`ReplayResult`)."""
    if not isinstance(log, RunLog):
        log = open_log(log)
    ep: LoggedEpisode = log.episode(n)
    ctx, rep = ep.context, ep.replay
    factory = plant_factory or default_plant_factory
    try:
        plant = factory(ctx)
    except PlantError as exc:
        raise LogError(f"cannot rebuild plant {ctx.plant!r} for episode {n}: {exc}") from None
    # before format 3.1 the linear plant stepped with numpy's BLAS products (model.rk4)
    blas = log.format_version < (3, 1)
    if blas and isinstance(plant, LinearPlant):
        plant.use_blas_arithmetic()
    classical = classical_of(ctx)
    if classical is not None:  # hybrid HRL or the classical cascade: commands from the loops' law
        try:
            de_cmd = CascadeCommands(ctx, rep.actions, rep.reference, classical)
        except LogError as exc:
            raise LogError(f"episode {n}: {exc}") from None
    else:
        bottom = np.asarray(ctx.action_values[-1])
        if rep.actions.size and int(rep.actions.max(initial=0)) >= bottom.size:
            raise LogError(f"episode {n}: action index out of its table (corrupt log?)")
        de_cmd = bottom[rep.actions[-1]].astype(np.float64)
    mismatches: list[str] = []
    changes = rep.extra.get("dynamics_changes", [])
    thrust_cmd = thrust_cmd_of(rep.extra, rep.actions.shape[1])
    if ctx.stepper == "kernel-linear":
        if thrust_cmd is not None:
            raise LogError(f"episode {n}: an open-loop thrust command is not replayable on the kernel stepper")
        if changes:
            raise LogError(f"episode {n}: mid-episode dynamics changes are not replayable on the kernel stepper")
        xs, us, term = _step_kernel(plant, ctx, rep.x0, de_cmd, mismatches, blas)
    else:
        xs, us, term = _step_plant(plant, ctx, rep.x0, de_cmd, changes, mismatches, thrust_cmd)
    checks: dict[str, bool] = {}
    checks["x0"] = _equal(xs[0], rep.x0)
    if not checks["x0"]:
        mismatches.append("the plant's reset state differs from the logged initial state")
    logged_len = int(ep.info.get("length", rep.actions.shape[1]))
    checks["length"] = logged_len == rep.actions.shape[1]
    if not checks["length"]:
        mismatches.append(f"info says {logged_len} steps, the replay record has {rep.actions.shape[1]}")
    # the kernels' envelope follows plants.linear.termination_of (same order and load
    # factor), so the kernel stepper's episodes are checked too
    if "termination" in ep.info:
        checks["termination"] = term == ep.info["termination"]
        if not checks["termination"]:
            mismatches.append(f"termination {term}, logged {ep.info.get('termination')}")
    notes: list[str] = []
    if ep.info.get("kind") == "training":
        _check_training_counts(log, n, ep.info, checks, mismatches)
    if ep.info.get("kind") == "training" and len(ctx.layers) > 1:
        # the plant only saw the bottom layer's actions: check the upper layers' decisions too
        from f16rl.replay.layers import check_training_layers

        check_training_layers(log, ep, xs, checks, mismatches, notes)
    series = build_series(ctx, xs, us, rep.reference, rep.actions, thrust_cmd,
                          de_cmd.values_used if isinstance(de_cmd, CascadeCommands) else None)
    ret = None
    if ctx.return_rule != "none" and rep.reference is not None:
        ret = episode_return(series["reward"])
        logged = ep.info.get("return")
        checks["return"] = (logged is None and not math.isfinite(ret)) or (logged is not None and ret == logged)
        if not checks["return"]:
            mismatches.append(f"return {ret!r}, logged {logged!r}")
    if ep.series is not None:
        for name, logged_col in ep.series.items():
            if name == "episode" or name not in series:
                continue
            ok = _equal(np.ascontiguousarray(series[name], dtype=np.float64), logged_col)
            checks[f"series.{name}"] = ok
            if not ok:
                d = np.abs(series[name] - logged_col) if series[name].shape == logged_col.shape else None
                where = "" if d is None else f" (max |diff| {np.nanmax(d):.3g} first at step {int(np.argmax(d > 0))})"
                mismatches.append(f"series column {name} differs{where}")
    digest = (ep.info.get("extra") or {}).get("series")
    if ep.series is None and isinstance(digest, dict) and "sha256" in digest:
        # the log kept only the series' digest (Recorder(store_series=False)): the same bit-for-bit check
        mine = logged_series_digest(series, digest.get("columns") or [])
        checks["series.sha256"] = mine == digest["sha256"]
        if not checks["series.sha256"]:
            missing = " (the replay lacks one of its columns)" if mine is None else ""
            mismatches.append(f"the series differs from the one whose digest the log kept{missing}")
    if blas and mismatches:
        major, minor = log.format_version
        mismatches.append(f"a format {major}.{minor} log steps with numpy's BLAS products, whose last bits are "
                          "those of the CPU that wrote it (docs/testing.md)")
    return ReplayResult(n, ep.info, ctx, xs, us, series, term, ret, checks, mismatches, notes)


def _check_training_counts(log: RunLog, n: int, info: dict, checks: dict, mismatches: list) -> None:
    """A training episode's ``samples`` (the stage's running count, a viewer's learning-curve
    x axis) and ``seed`` against its stage's previous episode in the log: the count grows by
    exactly this episode's ``episode_samples``, the seed is the stage's (issue 25 item 17).
    Logs without ``extra.stage_episode`` / ``episode_samples`` (older ones) are not checked."""
    extra = info.get("extra") or {}
    k, own = extra.get("stage_episode"), extra.get("episode_samples")
    if not isinstance(k, int) or not isinstance(own, int) or "samples" not in info:
        return
    before = 0
    if k > 0:
        prev = log.training_info(info.get("stage"), k - 1)
        if prev is None:
            return  # the previous episode is in another log of the run (a resumed run): not checkable here
        before = int(prev.get("samples", 0))
        checks["seed"] = prev.get("seed") == info.get("seed")
        if not checks["seed"]:
            mismatches.append(f"seed {info.get('seed')!r}, the stage's previous episode has {prev.get('seed')!r}")
    checks["samples"] = info["samples"] == before + own
    if not checks["samples"]:
        mismatches.append(f"samples {info['samples']!r}, the stage's count before it {before} plus its "
                          f"{own} episode samples is {before + own}")


# -- greedy policy check --------------------------------------------------------------

def check_policy(log: RunLog, result: ReplayResult) -> int:
    """Re-decide every step of an evaluation/validation episode with its logged greedy policy.

    The policy attachment (named by the episode info's ``extra.policy``) is an npz with, per
    layer L of the context, ``L/edges`` (error bin edges, bisect_right semantics like the
    kernels), ``L/policy`` (action index per bin) and optionally ``L/bound``, ``L/max_steps``
    (option terminations, as the kernels' drive_levels). Returns the steps checked; raises
    ReplayMismatch at the first differing decision.
    """
    name = (result.info.get("extra") or {}).get("policy")
    if not name:
        raise LogError(f"episode {result.episode} ({result.info.get('kind')}) has no policy attachment: "
                       "--check-policy needs an evaluation episode (training and paper validation "
                       "episodes carry none)")
    arrays = log.attachment(name).arrays()
    ctx = result.context
    ep = log.episode(result.episode)
    acts = ep.replay.actions
    ref = ep.replay.reference
    if ref is None:
        raise LogError(f"episode {result.episode} has no logged reference to re-decide on")
    if ctx.layers == ("flat",):
        return _check_flat(arrays, name, result, acts, ref)
    layers = []
    for i, layer in enumerate(ctx.layers):
        try:
            edges = [float(e) for e in arrays[f"{layer}/edges"]]
            pol = arrays[f"{layer}/policy"].astype(np.int64)
        except KeyError:
            raise LogError(f"policy attachment {name!r} lacks {layer}/edges or {layer}/policy") from None
        bound = float(arrays[f"{layer}/bound"]) if f"{layer}/bound" in arrays else None
        tmax = int(arrays[f"{layer}/max_steps"]) if f"{layer}/max_steps" in arrays else 0
        layers.append((states.STATE_NAMES.index(ctx.tracked[i]), edges, pol, np.asarray(ctx.action_values[i]),
                       bound, tmax, states.STATE_NAMES.index(_commanded(ctx, i))))
    hold = [None] * len(layers)  # (start bin, action, steps held)
    n = acts.shape[1]

    def value(i: int, action: int, k: int) -> float:
        """Layer i's command for ``action`` at step k: its table value, or (a hybrid's classical
        loop, the action after the table's) the command the replayed flight shows it handed down."""
        values = layers[i][3]
        if action < len(values):
            return float(values[action])
        column = result.series.get(command_name(ctx, i))
        if column is None:
            raise LogError(f"episode {result.episode}: layer {ctx.layers[i]} chose its classical loop, whose "
                           "command the replay does not show; --check-policy cannot re-decide below it")
        return float(column[k])

    for k in range(n):
        x = result.x[k]
        cmd = float(ref[k])
        for i, (obs, edges, pol, values, bound, tmax, out) in enumerate(layers):
            s = bisect.bisect_right(edges, cmd - float(x[obs]))
            h = hold[i]
            decide = (h is None or bound is None or s != h[0] or (tmax > 0 and h[2] >= tmax)
                      or abs(float(x[out]) - value(i, h[1], k)) <= bound)
            if decide:
                h = (s, int(pol[s]), 0)
            hold[i] = (h[0], h[1], h[2] + 1)
            if h[1] != int(acts[i, k]):
                raise ReplayMismatch(f"episode {result.episode}: at step {k} layer {ctx.layers[i]} policy "
                                     f"chooses action {h[1]}, the log has {int(acts[i, k])}")
            cmd = value(i, h[1], k)
    return n


def _commanded(ctx: ReplayContext, i: int) -> str:
    return ctx.tracked[i + 1] if i + 1 < len(ctx.tracked) else "delta_e"


def _check_flat(arrays, name, result, acts, ref) -> int:
    """Flat agent: state (h_err, q, gamma) bins flattened row-major, as the kernels index it."""
    try:
        edges = [[float(e) for e in arrays[f"flat/edges_{v}"]] for v in ("h", "q", "gamma")]
        pol = arrays["flat/policy"].astype(np.int64)
    except KeyError:
        raise LogError(f"policy attachment {name!r} lacks flat/edges_h, _q, _gamma or flat/policy") from None
    nq, ng = len(edges[1]) + 1, len(edges[2]) + 1
    for k in range(acts.shape[1]):
        x = result.x[k]
        ih = bisect.bisect_right(edges[0], float(ref[k]) - float(x[states.H]))
        iq = bisect.bisect_right(edges[1], float(x[states.Q]))
        ig = bisect.bisect_right(edges[2], float(x[states.GAMMA]))
        a = int(pol.ravel()[(ih * nq + iq) * ng + ig])
        if a != int(acts[0, k]):
            raise ReplayMismatch(f"episode {result.episode}: at step {k} the flat policy chooses action {a}, "
                                 f"the log has {int(acts[0, k])}")
    return acts.shape[1]
