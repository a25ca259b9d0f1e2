"""Adapters from the rest of f16rl to the Recorder.

- :class:`TrainingLog`: ``on_episode`` / ``on_evaluation`` callbacks for
  :func:`f16rl.learning.trainer.train`, recording every training episode of the compiled
  kernels (stepper "kernel-linear": the kernels' own arithmetic, bitwise replayable), and
  at :meth:`TrainingLog.finish` the policies and Q-tables and the four evaluation episodes of
  the best policy with their 100 Hz series. A stage with frozen lower layers attaches them
  when it starts (``<stage>/frozen.npz``, :meth:`TrainingLog.frozen_arrays`), so that replay
  can verify every layer's logged decisions of its training episodes (layers.py).
- :func:`record_flight`: one :class:`f16rl.tasks.controller.Flight` (validation on any
  plant) as an episode with series.

Use ``train(..., on_episodes=log.on_episodes, on_evaluation=log.on_evaluation,
evaluation_tables=True)``: the compiled trainer then stays batched and hands over the
episodes of each kernel call at once, which are written as one replay message and one
flush (one compressed chunk) as soon as they exist; see benchmarks/bench_recording.py for
the measured overhead. ``on_episode`` (one episode per call, e.g. from a Python loop) is
flushed after every episode.

Evaluation tables (``on_evaluation(point, q=..., policy=...)``): the greedy policy of every
evaluation point, and its Q-table when that is at most :data:`SMALL_Q_BYTES`, are stacked
in memory and attached as ``<stage>/evaluations<g>.npz`` (arrays ``samples`` (k,),
``policy`` (k, states) and ``q`` (k, states, actions)) every :data:`EVALUATIONS_PER_ATTACHMENT`
evaluations and at :meth:`TrainingLog.finish`: one npz costs ~0.2-0.7 ms here, one per
evaluation would be several per cent of training. A larger Q-table (FRL25: 3 MB) is
attached alone, as ``<stage>/eval<k>_q.npz``, at evaluations 1, 4, 16, 64, ... (4**j), and
at the end with the best and final policies. A mostly-zero float table is stored sparse in
the npz (recorder.npz_bytes; ``LoggedAttachment.arrays()`` restores it). Each evaluation event names the attachment
that holds its policy (``tables``, ``tables_index``). A SIGKILL can lose the tables of the
evaluations since the last attachment, never an episode.

Every replay context carries ``rng``: :func:`f16rl.seeding.stream_recipe`, the recipe (text and
numbers, written from the constants the draws use) of the random numbers the episodes drew,
from ``info.seed`` and ``info.extra.stage_episode`` (tests/test_seeding.py recomputes them).
"""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np

from f16rl import seeding
from f16rl.hierarchy import FLAT_STATE_VARIABLES, LEVELS, strategy_label
from f16rl.recording.recorder import Recorder
from f16rl.recording.records import EpisodeInfo, ReplayContext, ReplayRecord, dumps
from f16rl.learning.scoring import signal_score
from f16rl.recording.series import build_series, episode_return, rewards
from f16rl.recording.synthetic import linear_model_extra
from f16rl.plants.registry import LINEAR, Stepping, plant_entry

_TERMINATION_NAMES = ("NONE", "ALPHA_LIMIT", "LOAD_FACTOR", "SPEED", "GROUND", "NON_FINITE")


#: the extra of a training episode's info (stage episode index, samples of the episode)
_EXTRA = '{"stage_episode":%d,"episode_samples":%d}'
_POINT_INTS = ("samples", "steps", "episodes", "policy_change")
_POINT_FLOATS = ("score", "convergence", "exploration_pct", "td_error_mean", "alpha_mean", "alpha_min", "eps_mean",
                 "eps_min")


_KNOWN = frozenset(_POINT_INTS + _POINT_FLOATS + ("signal_scores",))
_POINT_TMPL: dict[tuple[type, int], tuple[str, tuple[str, ...]]] = {}


def _point_json(point) -> str:
    """An EvaluationPoint as JSON object members, from one %-template per point class
    (json.dumps of a dict per evaluation cost ~4x more). A non-finite number (a NaN
    convergence: no monitor) is left out, as the event schema types these fields as numbers;
    so is ``signal_scores`` when one of them is not finite, and a field that is None.
    Fields unknown here (added to the trainer later) go through json."""
    n_sc = len(point.signal_scores)
    hit = _POINT_TMPL.get((type(point), n_sc))
    if hit is None:
        other = tuple(f for f in point.__dataclass_fields__ if f not in _KNOWN)
        tmpl = (",".join(f'"{f}":%d' for f in _POINT_INTS) + "," + ",".join(f'"{f}":%r' for f in _POINT_FLOATS)
                + ',"signal_scores":[' + ",".join(["%r"] * n_sc) + "]")
        hit = _POINT_TMPL[(type(point), n_sc)] = (tmpl, other)
    tmpl, other = hit
    g = point.__getattribute__
    floats = tuple(float(g(f)) for f in _POINT_FLOATS)
    scores = tuple(float(v) for v in point.signal_scores)
    ints = tuple(int(g(f)) for f in _POINT_INTS)
    if all(map(math.isfinite, floats)) and all(map(math.isfinite, scores)):
        out = tmpl % (ints + floats + scores)
    else:
        members = [f'"{f}":{v}' for f, v in zip(_POINT_INTS, ints)]
        members += [f'"{f}":{v!r}' for f, v in zip(_POINT_FLOATS, floats) if math.isfinite(v)]
        if all(map(math.isfinite, scores)):
            members.append('"signal_scores":[' + ",".join(map(repr, scores)) + "]")
        out = ",".join(members)
    for f in other:
        v = g(f)
        if v is None:
            continue
        if isinstance(v, bool):
            out += f',"{f}":{"true" if v else "false"}'
        elif isinstance(v, int):
            out += f',"{f}":{v}'
        elif isinstance(v, float) and not math.isfinite(v):
            continue
        else:
            out += "," + dumps({f: v}).decode()[1:-1]
    return out


def termination_name(code: int) -> str:
    return _TERMINATION_NAMES[code] if 0 <= code < len(_TERMINATION_NAMES) else f"CODE_{code}"


def classical_extra(loops, layer_actions) -> dict:
    """The context entry (``extra["classical"]``) a flight with classical loops needs to be
    replayed (replay.episode.CascadeCommands): the law's parameters of ``loops`` per level
    (lowest first: attributes kp, ki, kd, damping, limit, i_limit, dt_s) and, per context layer
    (top first), the action index that selects its loop (-1: none)."""
    return {"kp": [float(v) for v in loops.kp], "ki": [float(v) for v in loops.ki],
            "kd": [float(v) for v in loops.kd], "damping": [int(v) for v in loops.damping],
            "limit": [float(v) for v in loops.limit], "i_limit": [float(v) for v in loops.i_limit],
            "dt_s": float(loops.dt_s), "actions": [int(a) for a in layer_actions]}


def _problem_loops(problem):
    """The classical loops of a hybrid problem, in classical_extra's attribute form."""
    from types import SimpleNamespace

    from f16rl.learning import kernels as K

    par = problem.classical.par
    return SimpleNamespace(kp=par[:, K.CL_KP], ki=par[:, K.CL_KI], kd=par[:, K.CL_KD],
                           damping=par[:, K.CL_DAMPING].astype(np.int64), limit=par[:, K.CL_LIMIT],
                           i_limit=par[:, K.CL_I_LIMIT], dt_s=float(par[0, K.CL_DT]))


def kernel_context(problem, model, action_counts: dict[int, int], trim_digest: str = "") -> ReplayContext:
    """The replay context of a :class:`f16rl.learning.problem.Problem` (layers top first).

    ``action_counts``: level -> number of actions (the problem pads lower levels' tables)."""
    from f16rl.learning import kernels as K

    if problem.kind == 3:
        layers, tracked, values = ("flat",), ("h",), (tuple(problem.act_vals),)
    else:
        levels = range(problem.kind, -1, -1)
        layers = tuple(LEVELS[lv].name for lv in levels)
        tracked = tuple(LEVELS[lv].observed for lv in levels)
        values = tuple(tuple(problem.act_vals) if lv == problem.kind
                       else tuple(problem.levels.values[lv, : action_counts[lv]])
                       for lv in levels)
    extra = (("linear_model", linear_model_extra(model)), ("task", problem.task), ("strategy", str(problem.strategy)),
             ("options", bool(problem.options)),
             ("rng", seeding.stream_recipe()))
    if problem.hybrid:
        levels = range(problem.kind, -1, -1)
        extra += (("classical", classical_extra(_problem_loops(problem),
                                                [int(problem.classical.action[lv]) for lv in levels])),)
    return ReplayContext(
        plant="linear", layers=layers, tracked=tracked, action_values=values, trim_digest=trim_digest,
        velocity_hold=True, velocity_hold_gain=float(problem.plant.par[K.PP_VH_GAIN]), stepper="kernel-linear",
        plant_options=actuator_options(problem.plant.par), phi=problem.plant.phi, gam=problem.plant.gam, extra=extra,
    )


def actuator_options(par) -> tuple:
    """The linear plant's options of the kernels' plant parameters: its input delay, and its
    elevator rate limit where it has one (absent when none: such contexts read as before)."""
    from f16rl.learning import kernels as K

    out = (("input_delay_steps", int(par[K.PP_DELAY])),)
    if par[K.PP_DE_RATE] > 0.0:
        out += (("elevator_rate_limit_deg_s", float(par[K.PP_DE_RATE])),)
    return out


def _action_counts(config) -> dict[int, int]:
    return {lay.level: config.discretisation[lay.commanded].discretiser().n_bins for lay in LEVELS}


#: Q-tables up to this size are kept at every evaluation point
SMALL_Q_BYTES = 64 * 1024
#: evaluation points stacked into one attachment (one npz costs ~0.2-0.7 ms here, whatever
#: its size for these tables: 64 keeps that under 0.5 % of training)
EVALUATIONS_PER_ATTACHMENT = 64


def _is_power_of_4(k: int) -> bool:
    return k > 0 and k & (k - 1) == 0 and (k.bit_length() - 1) % 2 == 0


class TrainingLog:
    """Records one :func:`~f16rl.learning.trainer.train` call: pass ``on_episode`` and ``on_evaluation``."""

    def __init__(self, recorder: Recorder, *, task: str, strategy: str, config, seed: int, model,
                 lower_policies: dict | None = None, stage: str | None = None, trim_digest: str = "",
                 plant: str = LINEAR, classical=None, timescale_model=None) -> None:
        from f16rl.learning.problem import build_problem

        self.rec = recorder
        self.problem = build_problem(config, task, strategy, model, lower_policies, classical=classical,
                                     timescale_model=timescale_model)
        self.context = kernel_context(self.problem, model, _action_counts(config), trim_digest)
        # flown on the plant (learning/stepped.py), not in the kernels: replay re-drives make_plant
        if plant_entry(plant).learns_by is not Stepping.KERNEL:
            self.context = replace(self.context, plant=plant, stepper="plant", phi=(), gam=(), plant_options=())
        self.task, self.strategy, self.seed, self.plant = task, strategy, int(seed), plant
        self.config, self.lower = config, dict(lower_policies or {})
        self.stage = stage or f"{strategy}/s{seed}/{task}"
        self._key = ("training", self.stage, strategy_label(strategy), task, plant, int(seed))
        p = self.problem
        n_starts = max(p.n_steps // max(p.hold_steps, 1) + 2, p.n_segments)
        self._starts = np.arange(n_starts, dtype=np.uint32) * np.uint32(p.hold_steps)
        self._evals = 0
        # evaluation tables, stacked in place (rows 0.._rows-1 not yet attached)
        self._rows = 0
        self._pol_stack: np.ndarray | None = None
        self._q_stack: np.ndarray | None = None
        self._samples_stack = np.zeros(EVALUATIONS_PER_ATTACHMENT, np.int64)
        self._stage_json = json.dumps(self.stage)
        self._tiles: dict[tuple[int, int], bytes] = {}
        self.episodes = 0
        self.recorder_episodes: list[int] = []
        self.rec.event("stage_start", {"stage": self.stage, "task": task, "strategy": strategy, "seed": int(seed)})
        if 0 < self.problem.kind < 3:  # frozen lower layers
            from f16rl.replay.layers import frozen_name

            # what replay needs to verify the upper layers' logged decisions (layers.py)
            self.rec.attach(frozen_name(self.stage), self.frozen_arrays())

    # -- trainer callbacks -------------------------------------------------------------
    def on_episode(self, ep) -> None:
        """Record one training episode (a learner TrainingEpisode; its action buffer may be reused)."""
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

    def on_episodes(self, batch) -> None:
        """Record every episode of a trainer :class:`~f16rl.learning.learner.EpisodeBatch`
        in one columnar replay message and one flush (they completed together in one kernel
        call): the batch's arrays are cut and concatenated by numpy in a few calls (one when
        every episode ran its full length), no per-episode arrays."""
        lengths = batch.steps.tolist()
        k = len(lengths)
        if k == 0:
            return
        hold = int(batch.hold_steps)
        acts, amps = batch.actions, batch.ref_amps
        n_levels = acts.shape[1]
        # top layer first (the trainer's rows are levels, bottom first); tobytes copies in C
        # order: episode, layer, step, detached from the trainer's reused buffers
        top_first = acts[:, ::-1] if n_levels > 1 else acts
        lmin = min(lengths)
        if lmin == max(lengths):  # the common case: every episode ran its full length
            s0 = lmin // hold + 1
            nseg = [s0] * k
            actions = top_first[:, :, :lmin].tobytes()
            ref_values = amps[:, :s0].tobytes()
            ref_starts = self._tiled_starts(k, s0)
        else:  # episodes of unequal length: the reference runs cut with one mask, the actions per episode
            nseg_a = batch.steps // hold + 1
            nseg = nseg_a.tolist()
            s_max = max(nseg)
            keep = np.arange(s_max) < nseg_a[:, None]
            ref_values = amps[:, :s_max][keep].tobytes()
            ref_starts = np.broadcast_to(self._starts[:s_max], keep.shape)[keep].tobytes()
            # a list: the recorder puts the parts into the chunk as they are (no joined copy)
            actions = [top_first[i, :, :n].tobytes() for i, n in enumerate(lengths)]
        first = int(batch.first_episode)
        names = _TERMINATION_NAMES
        term = [names[c] if 0 <= c < len(names) else termination_name(c) for c in batch.termination.tolist()]
        extras = [_EXTRA % a for a in zip(range(first, first + k), batch.samples.tolist())]
        ep0 = self.rec.bulk_episodes(self.context, self._key, lengths, batch.total_samples.tolist(),
                                     batch.returns.tolist(), term, extras, actions, ref_values, ref_starts, nseg)
        self.recorder_episodes.extend(range(ep0, ep0 + k))
        self.episodes += k

    def _tiled_starts(self, k: int, segments: int) -> bytes:
        """The run starts of k full-length episodes (u32 bytes), cached: they repeat every batch."""
        hit = self._tiles.get((k, segments))
        if hit is None:
            hit = self._tiles[(k, segments)] = np.tile(self._starts[:segments], k).tobytes()
        return hit

    def on_evaluation(self, point, q=None, policy=None) -> None:
        """Evaluation point: an event with the curve values; with ``policy`` (and ``q``) the
        evaluation tables as the module docstring describes."""
        self._evals += 1
        k = self._evals
        fields = [f'"stage":{self._stage_json}', _point_json(point)]
        q_name = None
        if policy is not None:
            g, row = divmod(k - 1, EVALUATIONS_PER_ATTACHMENT)
            pol = self._stack_row(row, int(point.samples), policy, q)
            fields.append(f'"tables":{json.dumps(self._tables_name(g))},"tables_index":{row}')
            if q is not None and self._q_stack is None and _is_power_of_4(k):
                q_name = f"{self.stage}/eval{k:05d}_q.npz"
                fields.append(f'"q_attachment":{json.dumps(q_name)}')
        # written with the next flush (the next episodes): one chunk fewer per evaluation; a
        # SIGKILL can lose the last evaluation event, never an episode
        self.rec.event_json("evaluation", ",".join(fields), flush=False)
        if q_name is not None:
            self.rec.attach(q_name, {"q": np.asarray(q, dtype=np.float64), "policy": pol,
                                     "samples": np.array(point.samples)}, compressed=True)
        if self._rows == EVALUATIONS_PER_ATTACHMENT:
            self._write_tables()

    def _stack_row(self, row: int, samples: int, policy, q) -> np.ndarray:
        """Row ``row`` of the preallocated evaluation stacks (policy, and Q when small)."""
        pol = np.asarray(policy)
        if self._pol_stack is None:
            dtype = np.uint8 if self.problem.n_actions <= 256 else np.int32
            self._pol_stack = np.zeros((EVALUATIONS_PER_ATTACHMENT,) + pol.shape, dtype)
            if q is not None and np.asarray(q).nbytes <= SMALL_Q_BYTES:
                self._q_stack = np.zeros((EVALUATIONS_PER_ATTACHMENT,) + np.shape(q))
        self._pol_stack[row] = pol
        if self._q_stack is not None:
            self._q_stack[row] = q
        self._samples_stack[row] = samples
        self._rows = row + 1
        return self._pol_stack[row]

    def _tables_name(self, g: int) -> str:
        return f"{self.stage}/evaluations{g:04d}.npz"

    def _write_tables(self) -> None:
        if not self._rows:
            return
        g = (self._evals - 1) // EVALUATIONS_PER_ATTACHMENT
        r = self._rows
        arrays = {"samples": self._samples_stack[:r], "policy": self._pol_stack[:r]}
        if self._q_stack is not None:
            arrays["q"] = self._q_stack[:r]
        self._rows = 0
        self.rec.attach(self._tables_name(g), arrays, compressed=True)

    # -- end of training ---------------------------------------------------------------
    def finish(self, result) -> dict[str, int]:
        """Policies and Q-tables as attachments, and the best policy's evaluation episodes with series."""
        self._write_tables()
        name = f"{self.stage}/best_policy.npz"
        self.rec.attach(name, self.policy_arrays(result.best_policy) | {"q": result.best_q})
        self.rec.attach(f"{self.stage}/final.npz", self.policy_arrays(result.final_policy) | {"q": result.final_q,
                        "visits": result.visits})
        return self.record_evaluations(result.best_policy, name)

    def policy_arrays(self, policy: np.ndarray) -> dict[str, np.ndarray]:
        """The layout :func:`f16rl.replay.episode.check_policy` reads."""
        p = self.problem
        out: dict[str, np.ndarray] = {}
        if p.kind == 3:
            for i, v in enumerate(FLAT_STATE_VARIABLES):
                out[f"flat/edges_{v}"] = p.flat.edges[i, : p.flat.n_edges[i]].copy()
            out["flat/nbins"] = p.flat.n_bins.copy()
            out["flat/policy"] = np.asarray(policy, dtype=np.int64)
            return out
        for lv in range(p.kind, -1, -1):
            layer = LEVELS[lv].name
            lev = p.levels
            out[f"{layer}/edges"] = lev.edges[lv, : lev.n_edges[lv]].copy()
            out[f"{layer}/policy"] = (np.asarray(policy, dtype=np.int64) if lv == p.kind
                                      else lev.policy[lv, : lev.n_edges[lv] + 1].copy())
            if p.options:
                out[f"{layer}/bound"] = np.array(lev.bound[lv])
                out[f"{layer}/max_steps"] = np.array(lev.max_steps[lv])
        return out

    def frozen_arrays(self) -> dict[str, np.ndarray]:
        """The stage's frozen lower layers (edges, policy, option bound and max_steps, the
        layout of :meth:`policy_arrays`), the learning layer's bins and its option
        terminations (``top/bound``, ``top/max_steps``; kernels' HY_BOUND, HY_MAX_STEPS), as
        :mod:`f16rl.replay.layers` reads them to verify every layer's logged decisions."""
        from f16rl.learning import kernels as K

        p = self.problem
        lev = p.levels
        out: dict[str, np.ndarray] = {"options": np.array(bool(p.options))}
        for lv in range(p.kind, -1, -1):
            layer = LEVELS[lv].name
            out[f"{layer}/edges"] = lev.edges[lv, : lev.n_edges[lv]].copy()
            if lv == p.kind:
                continue
            out[f"{layer}/policy"] = lev.policy[lv, : lev.n_edges[lv] + 1].copy()
            out[f"{layer}/bound"] = np.array(lev.bound[lv])
            out[f"{layer}/max_steps"] = np.array(lev.max_steps[lv])
        out["top/bound"] = np.array(p.hyper[K.HY_BOUND])
        out["top/max_steps"] = np.array(int(p.hyper[K.HY_MAX_STEPS]))
        return out

    def record_evaluations(self, policy: np.ndarray, attachment: str) -> dict[str, int]:
        """The four evaluation signals flown by ``policy`` with the kernel, logged with series."""
        from f16rl.learning import kernels as K
        from f16rl.learning import signals
        from f16rl.learning.learner import KernelEvaluator
        from f16rl.replay.classical import classical_of

        p = self.problem
        if plant_entry(self.plant).learns_by is not Stepping.KERNEL:
            return self._record_plant_evaluations(policy, attachment)
        flights = KernelEvaluator(p)
        policy = np.asarray(policy, dtype=np.int64)
        out_eps = {}
        ctx = self.context
        classical = classical_of(ctx)
        for sig, ref in signals.evaluation_set(p.ref_domain, p.timescale_s).items():
            acts = np.zeros((p.n_levels, ref.size - 1), dtype=np.uint8)
            rec = np.zeros((ref.size, K.N_REC))
            rec_i = np.zeros((max(ref.size - 1, 1), K.N_REC_I), dtype=np.int64)
            # the states, inputs and (hybrid) every layer's command as the flight made them:
            # the kernels' arithmetic, which a replay repeats (hybrid: through the loops' law)
            steps, term, err_sum = flights.record(policy, ref, acts, rec, rec_i)
            acts = np.ascontiguousarray(acts[::-1, :steps])
            xs = rec[: steps + 1, K.REC_X:K.REC_X + 9]
            us = np.column_stack([rec[:steps, K.REC_THRUST], rec[:steps, K.REC_CMD]])
            used = None
            if classical is not None:  # per layer (top first) the command it handed down
                used = rec[:steps, [K.REC_CMD + lv for lv in range(p.kind, -1, -1)]].T
            r = ref[: steps + 1]
            # the kernel's error sum leaves out the step that crossed a limit
            ret = -float(err_sum) if term == 0 else episode_return(rewards(ctx, r, xs))
            info = EpisodeInfo(
                kind="evaluation", stage=self.stage, strategy=strategy_label(self.strategy),
                layer=self.task, plant=self.plant, seed=self.seed, samples=0, length=int(steps), return_=ret,
                termination=termination_name(int(term)),
                # the signal's Eq. 10 score, as the stage's evaluation computed it (the table's "score")
                extra={"signal": sig, "policy": attachment,
                       "score": signal_score(float(err_sum), int(steps), ref.size - 1, p.ref_domain)})
            out_eps[sig] = self.rec.episode(info, ReplayRecord(ctx, np.zeros(9), acts, reference=r),
                                            build_series(ctx, xs, us, r, acts, layer_values=used))
        return out_eps

    def _record_plant_evaluations(self, policy: np.ndarray, attachment: str) -> dict[str, int]:
        """The four evaluation signals flown by ``policy`` (over the stage's frozen lower layers)
        on the stage's plant by :func:`f16rl.tasks.controller.fly` (the greedy controller the
        trainer's evaluator flew, stepped in Python), logged with series (stepper "plant":
        replay re-drives make_plant)."""
        from f16rl.hierarchy import Strategy
        from f16rl.learning import signals
        from f16rl.model import states
        from f16rl.plants import make_plant
        from f16rl.tasks.controller import FlatController, fly
        from f16rl.tasks.layers import flat_policy, hierarchy

        p = self.problem
        strategy = Strategy(self.strategy)
        policy = np.asarray(policy, dtype=np.int64)
        classical = dict(self.context.extra).get("classical")
        if p.kind == 3:
            controller = FlatController(flat_policy(self.config, strategy, policy))
        else:
            loops = None
            if strategy.hybrid:
                from f16rl.classical import load_loops

                loops = load_loops()
            controller = hierarchy(self.config, self.task, {**self.lower, self.task: policy},
                                   options=strategy.options, classical=loops)
        plant = make_plant(self.plant)
        top = states.STATE_NAMES.index(self.context.tracked[0])
        out_eps = {}
        for sig, ref in signals.evaluation_set(p.ref_domain, p.timescale_s).items():
            flight = fly(controller, plant, ref[:-1])  # the kernel's steps: reward k from ref[k + 1]
            n = flight.n_steps
            ret = -float(np.abs(ref[1: n + 1] - flight.x_next[:, top]).sum())
            out_eps[sig] = record_flight(
                self.rec, flight, stage=self.stage, strategy=strategy_label(self.strategy), layer=self.task,
                seed=self.seed, action_values=self.context.action_values, tracked=self.context.tracked,
                kind="evaluation", score=ret, classical=classical,
                extra={"signal": sig, "policy": attachment,
                       "score": signal_score(-ret, n, ref.size - 1, p.ref_domain)})  # Eq. 10, as evaluated
        return out_eps


def record_flight(recorder: Recorder, flight, *, stage: str, strategy: str, layer: str, seed: int,
                  action_values, tracked, kind: str = "validation", plant_options: dict | None = None,
                  trim_digest: str = "", score: float | None = None, extra: dict | None = None,
                  model=None, classical: dict | None = None) -> int:
    """Log a :class:`f16rl.tasks.controller.Flight` (stepper "plant": replay re-drives make_plant;
    a flight of the compiled kernels, ``flight.meta["stepper"] == "kernel-linear"``, replays
    on their arithmetic and the RK4 matrices in its meta). ``classical``: the controller's
    classical loops (:func:`classical_extra`), when it has any."""
    ctx_extra = (("linear_model", linear_model_extra(model)),) if model is not None else ()
    if classical is not None:
        ctx_extra += (("classical", classical),)
    meta = getattr(flight, "meta", None) or {}
    stepper = {}
    if meta.get("stepper") == "kernel-linear":
        stepper = dict(stepper="kernel-linear", phi=meta["phi"], gam=meta["gam"])
        plant_options = {"input_delay_steps": 0, **(plant_options or {})}
    ctx = ReplayContext(plant=flight.plant_name, layers=tuple(flight.layer_names), tracked=tuple(tracked),
                        action_values=tuple(tuple(v) for v in action_values), trim_digest=trim_digest,
                        plant_options=tuple((plant_options or {}).items()), return_rule="none", extra=ctx_extra,
                        **stepper)
    n = flight.n_steps
    acts = np.ascontiguousarray(flight.action_index.T.astype(np.uint8))
    xs = np.vstack([flight.x[:1], flight.x_next]) if n else np.zeros((1, 9))
    series = build_series(ctx, xs, flight.u, flight.reference, acts,
                          layer_values=flight.action_value.T if classical is not None else None)
    info = EpisodeInfo(kind=kind, stage=stage, strategy=strategy, layer=layer, plant=flight.plant_name, seed=seed,
                       samples=0, length=n, return_=float("nan") if score is None else float(score),
                       termination=flight.termination.name, extra=dict(extra or {}))
    return recorder.episode(info, ReplayRecord(ctx, xs[0], acts, reference=flight.reference), series)
