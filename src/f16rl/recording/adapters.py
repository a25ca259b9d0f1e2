"""Adapters from the rest of f16rl to the Recorder.

- :class:`TrainingLog`: ``on_episode`` / ``on_evaluation`` callbacks for
  :func:`f16rl.learning.trainer.train`, recording every training episode of the compiled
  kernels (stepper "kernel-linear": the kernels' own arithmetic, bitwise replayable), and
  at :meth:`TrainingLog.finish` the policies and Q-tables and the four evaluation episodes of
  the best policy with their 100 Hz series.
- :func:`record_flight`: one :class:`f16rl.tasks.controller.Flight` (validation on any
  plant) as an episode with series.

Cost: every training episode is written and flushed as it ends (one replay record, one
info record; see benchmarks/bench_recording.py for the measured overhead). ``batch_until_
evaluation=True`` instead groups the episodes of an evaluation interval into one replay
message and one flush: cheaper still, but a crash then loses up to that interval.
"""

from __future__ import annotations

import numpy as np

from f16rl.model import states
from f16rl.recording.recorder import Recorder
from f16rl.recording.records import EpisodeInfo, ReplayContext, ReplayRecord
from f16rl.recording.series import build_series, episode_return, rewards
from f16rl.recording.synthetic import linear_model_extra

_TERMINATION_NAMES = ("NONE", "ALPHA_LIMIT", "LOAD_FACTOR", "SPEED", "GROUND", "NON_FINITE")
STRATEGY_NAMES = {"hrl": "HRL", "hrl_options": "HRL+options", "frl25": "FRL25", "frl97711": "FRL97711"}


def termination_name(code: int) -> str:
    return _TERMINATION_NAMES[code] if 0 <= code < len(_TERMINATION_NAMES) else f"CODE_{code}"


def kernel_context(problem, model, action_counts: dict[int, int], trim_digest: str = "") -> ReplayContext:
    """The replay context of a :class:`f16rl.learning.problem.Problem` (layers top first).

    ``action_counts``: level -> number of actions (the problem pads lower levels' tables)."""
    from f16rl.learning import kernels as K
    from f16rl.learning.config import LAYERS
    from f16rl.learning.problem import LEVEL_VARIABLES

    if problem.kind == 3:
        layers, tracked, values = ("flat",), ("h",), (tuple(problem.act_vals),)
    else:
        levels = range(problem.kind, -1, -1)
        layers = tuple(LAYERS[lv] for lv in levels)
        tracked = tuple(LEVEL_VARIABLES[lv][0] for lv in levels)
        values = tuple(tuple(problem.act_vals) if lv == problem.kind else tuple(problem.lv_vals[lv, : action_counts[lv]])
                       for lv in levels)
    return ReplayContext(
        plant="linear", layers=layers, tracked=tracked, action_values=values, trim_digest=trim_digest,
        velocity_hold=True, velocity_hold_gain=float(problem.pp[K.PP_VH_GAIN]), stepper="kernel-linear",
        plant_options=(("input_delay_steps", 0),), phi=problem.phi, gam=problem.gam,
        extra=(("linear_model", linear_model_extra(model)), ("task", problem.task), ("strategy", problem.strategy),
               ("options", bool(problem.options)),
               ("rng", "episode k: SeedSequence(seed, spawn_key=(0, k)), k = info.extra.stage_episode")),
    )


def _action_counts(config) -> dict[int, int]:
    from f16rl.learning.problem import LEVEL_VARIABLES

    return {lv: config.discretisation[av].discretiser().n_bins for lv, (_sv, av) in LEVEL_VARIABLES.items()}


class TrainingLog:
    """Records one :func:`~f16rl.learning.trainer.train` call: pass ``on_episode`` and ``on_evaluation``."""

    def __init__(self, recorder: Recorder, *, task: str, strategy: str, config, seed: int, model,
                 lower_policies: dict | None = None, stage: str | None = None, trim_digest: str = "",
                 batch_until_evaluation: bool = False, plant: str = "linear") -> None:
        from f16rl.learning.problem import build_problem

        self.rec = recorder
        self.problem = build_problem(config, task, strategy, model, lower_policies)
        self.context = kernel_context(self.problem, model, _action_counts(config), trim_digest)
        self.task, self.strategy, self.seed, self.plant = task, strategy, int(seed), plant
        self.stage = stage or f"{strategy}/s{seed}/{task}"
        self.batch_until_evaluation = bool(batch_until_evaluation)
        self._key = ("training", self.stage, STRATEGY_NAMES.get(strategy, strategy), task, plant, int(seed))
        p = self.problem
        self._starts = np.arange(p.n_steps // max(p.hold_steps, 1) + 2, dtype=np.uint32) * np.uint32(p.hold_steps)
        self._evals = 0
        self._batch = None
        self.episodes = 0
        self.recorder_episodes: list[int] = []
        self.rec.event("stage_start", {"stage": self.stage, "task": task, "strategy": strategy, "seed": int(seed)})

    # -- trainer callbacks -------------------------------------------------------------
    def on_episode(self, ep) -> None:
        """Record one training episode (the trainer's EpisodeInfo; its action buffer may be reused)."""
        if self._batch is None and self.batch_until_evaluation:
            self._batch = self.rec.batch()
            self._batch.__enter__()
        n = int(ep.steps)
        hold = int(ep.hold_steps)
        nseg = n // hold + 1
        acts = ep.actions
        # top layer first (the trainer's rows are levels, bottom first); the copy also detaches
        # the record from the trainer's reused buffer
        acts = np.ascontiguousarray(acts[::-1]) if acts.shape[0] > 1 else np.ascontiguousarray(acts)
        values = np.ascontiguousarray(ep.ref_amps[:nseg], dtype=np.float64)
        self.recorder_episodes.append(self.rec.compact_episode(
            self.context, self._key, int(ep.total_samples), float(ep.episode_return),
            termination_name(int(ep.termination)),
            f'{{"stage_episode":{int(ep.episode)},"episode_samples":{int(ep.samples)}}}',
            acts, values, self._starts[:nseg], n + 1))
        self.episodes += 1

    def on_evaluation(self, point, q=None, policy=None) -> None:
        """Evaluation point: an event with the curve values (and the policy/Q-table if given)."""
        self._evals += 1
        data = {k: getattr(point, k) for k in point.__dataclass_fields__}
        data["signal_scores"] = list(data["signal_scores"])
        self.rec.event("evaluation", {"stage": self.stage, **data})
        if q is not None or policy is not None:
            arrays = {k: np.asarray(v) for k, v in (("q", q), ("policy", policy)) if v is not None}
            self.rec.attach(f"{self.stage}/eval{self._evals:04d}.npz", arrays)
        self._close_batch()

    def _close_batch(self) -> None:
        if self._batch is not None:
            b, self._batch = self._batch, None
            b.__exit__(None, None, None)

    # -- end of training ---------------------------------------------------------------
    def finish(self, result) -> dict[str, int]:
        """Policies and Q-tables as attachments, and the best policy's evaluation episodes with series."""
        self._close_batch()
        p = self.problem
        name = f"{self.stage}/best_policy.npz"
        self.rec.attach(name, self.policy_arrays(result.best_policy) | {"q": result.best_q})
        self.rec.attach(f"{self.stage}/final.npz", self.policy_arrays(result.final_policy) | {"q": result.final_q,
                        "visits": result.visits})
        return self.record_evaluations(result.best_policy, name)

    def policy_arrays(self, policy: np.ndarray) -> dict[str, np.ndarray]:
        """The layout :func:`f16rl.recording.replay.check_policy` reads."""
        p = self.problem
        out: dict[str, np.ndarray] = {}
        if p.kind == 3:
            for i, v in enumerate(("h", "q", "gamma")):
                out[f"flat/edges_{v}"] = p.fl_edges[i, : p.fl_nedges[i]].copy()
            out["flat/nbins"] = p.fl_nbins.copy()
            out["flat/policy"] = np.asarray(policy, dtype=np.int64)
            return out
        from f16rl.learning.config import LAYERS

        for lv in range(p.kind, -1, -1):
            layer = LAYERS[lv]
            out[f"{layer}/edges"] = p.lv_edges[lv, : p.lv_nedges[lv]].copy()
            out[f"{layer}/policy"] = (np.asarray(policy, dtype=np.int64) if lv == p.kind
                                      else p.lv_pol[lv, : p.lv_nedges[lv] + 1].copy())
            if p.options:
                out[f"{layer}/bound"] = np.array(p.lv_bound[lv])
                out[f"{layer}/max_steps"] = np.array(p.lv_tmax[lv])
        return out

    def record_evaluations(self, policy: np.ndarray, attachment: str) -> dict[str, int]:
        """The four evaluation signals flown by ``policy`` with the kernel, logged with series."""
        from f16rl.learning import kernels as K
        from f16rl.learning import signals
        from f16rl.learning.trainer import _kernel_args
        from f16rl.recording._kernel_replay import replay_linear

        p = self.problem
        lv_pol = p.lv_pol.copy()
        fl_pol = np.zeros(1, dtype=np.int64)
        if p.kind == 3:
            fl_pol = np.asarray(policy, dtype=np.int64)
        else:
            lv_pol[p.kind, : p.n_states] = policy
        args = _kernel_args(p)
        args = args[:8] + (lv_pol,) + args[9:]
        out_eps = {}
        ctx = self.context
        de_vals = np.asarray(ctx.action_values[-1])
        for sig, ref in signals.evaluation_set(p.ref_domain, p.timescale_s).items():
            acts = np.zeros((p.n_levels, ref.size - 1), dtype=np.uint8)
            steps, term, err_sum = K.eval_episode(*args, p.act_vals, fl_pol, ref, acts)
            acts = np.ascontiguousarray(acts[::-1, :steps])
            xs, us = replay_linear(np.asarray(ctx.phi).reshape(9, 9), np.asarray(ctx.gam).reshape(9, 2),
                                   ctx.velocity_hold_gain, True, np.zeros(9), de_vals[acts[-1]])
            r = ref[: steps + 1]
            # the kernel's error sum leaves out the step that crossed a limit
            ret = -float(err_sum) if term == 0 else episode_return(rewards(ctx, r, xs))
            info = EpisodeInfo(
                kind="evaluation", stage=self.stage, strategy=STRATEGY_NAMES.get(self.strategy, self.strategy),
                layer=self.task, plant=self.plant, seed=self.seed, samples=0, length=int(steps), return_=ret,
                termination=termination_name(int(term)), extra={"signal": sig, "policy": attachment})
            out_eps[sig] = self.rec.episode(info, ReplayRecord(ctx, np.zeros(9), acts, reference=r),
                                            build_series(ctx, xs, us, r, acts))
        return out_eps


def record_flight(recorder: Recorder, flight, *, stage: str, strategy: str, layer: str, seed: int,
                  action_values, tracked, kind: str = "validation", plant_options: dict | None = None,
                  trim_digest: str = "", score: float | None = None, extra: dict | None = None,
                  model=None) -> int:
    """Log a :class:`f16rl.tasks.controller.Flight` (stepper "plant": replay re-drives make_plant)."""
    ctx = ReplayContext(plant=flight.plant_name, layers=tuple(flight.layer_names), tracked=tuple(tracked),
                        action_values=tuple(tuple(v) for v in action_values), trim_digest=trim_digest,
                        plant_options=tuple((plant_options or {}).items()), return_rule="none",
                        extra=(("linear_model", linear_model_extra(model)),) if model is not None else ())
    n = flight.n_steps
    acts = np.ascontiguousarray(flight.action_index.T.astype(np.uint8))
    xs = np.vstack([flight.x[:1], flight.x_next]) if n else np.zeros((1, 9))
    series = build_series(ctx, xs, flight.u, flight.reference, acts)
    info = EpisodeInfo(kind=kind, stage=stage, strategy=strategy, layer=layer, plant=flight.plant_name, seed=seed,
                       samples=0, length=n, return_=float("nan") if score is None else float(score),
                       termination=flight.termination.name, extra=dict(extra or {}))
    return recorder.episode(info, ReplayRecord(ctx, xs[0], acts, reference=flight.reference), series)
