"""The study's learners on the learning core: the Learner, its tables, greedy flights.

A :class:`Method` says which learner of chapter 5 runs (flat, hrl, hybrid) with how many
torques; :func:`train` runs one training of it from empty tables as a
:class:`PendulumLearner`, the core's :class:`~f16rl.learning.learner.Learner` (its training
loop ``learn``: batches of episodes between evaluations, the curve of evaluation points, the
kept policy) with the pendulum's episode kernel, and returns a :class:`TrainedRun`. The protocol
is the F-16's: at every evaluation point the greedy policy is flown from the validation set,
and the run keeps the one with the best validation mean (the core's ``higher_score`` rule: the
earliest on ties); it is scored on the test set, which selects nothing. The test set is flown
at every point too, for the learning curve and the final greedy policy's score (kept beside).
The tables are the core's (:class:`f16rl.learning.kernels.Tables`, built by
:func:`f16rl.learning.problem.empty_tables`; alpha constant at Table 5.2's 0.10: no Eq. 9
decay), the greedy policy the core's Eq. 3 rule, the update the core's ``smdp_update``
(:mod:`f16rl.experiments.pendulum.kernels`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable, NamedTuple

import numpy as np

from f16rl import seeding
from f16rl.learning import kernels as K
from f16rl.learning.learner import LearningLoop, higher_score
from f16rl.learning.problem import empty_tables
from f16rl.experiments.pendulum import kernels as PK
from f16rl.experiments.pendulum.config import LEARNERS, PendulumConfig
from f16rl.experiments.pendulum.dynamics import EPISODE_STEPS

#: SeedSequence spawn key of the pendulum study's streams: (this, table, method, torques, run)
STREAM_PENDULUM = seeding.STREAM_PENDULUM


@dataclass(frozen=True)
class Method:
    """A learner of chapter 5: ``kind`` flat / hrl / hybrid, over ``n_torques`` torques."""

    kind: str
    n_torques: int

    def __post_init__(self) -> None:
        if self.kind not in LEARNERS:
            raise ValueError(f"unknown learner {self.kind!r}")

    @property
    def n_actions(self) -> int:
        return self.n_torques + (1 if self.kind == "hybrid" else 0)

    @property
    def pd_action(self) -> int:
        """Action index of the PD balance option (hybrid; -1 otherwise)."""
        return self.n_torques if self.kind == "hybrid" else -1


class Kernel(NamedTuple):
    """The arrays :mod:`f16rl.experiments.pendulum.kernels` takes for one method."""

    act_vals: np.ndarray
    n_torques: int
    hybrid: bool
    opt: np.ndarray  # int64 OPT_* layout
    pd: np.ndarray
    th_edges: np.ndarray
    n_th_edges: int
    v_edges: np.ndarray
    n_v_edges: int
    n_v_bins: int
    hy: np.ndarray
    tab: np.ndarray


def kernel_arrays(cfg: PendulumConfig, m: Method) -> Kernel:
    th, v = cfg.theta_discretiser(), cfg.thdot_discretiser()
    opt = np.zeros(3, dtype=np.int64)
    if m.kind == "flat":
        opt[PK.OPT_MAX_STEPS] = 1
    else:
        opt[:] = (cfg.max_steps, int(cfg.slope_sign_change), int(cfg.slope_peak))
    hy = np.zeros(K.N_HYPER)
    hy[K.HY_ALPHA0] = hy[K.HY_ALPHA_MIN] = cfg.alpha
    hy[K.HY_DISCOUNT] = cfg.discount
    # schedule factors 1: the alpha and epsilon tables never decay (Table 5.2: constant alpha)
    tab = np.ones((3, 1))
    return Kernel(cfg.torques(m.n_torques), m.n_torques, m.kind == "hybrid", opt, cfg.pd_array(),
                  np.array(th.edges), th.edges.size, np.array(v.edges), v.edges.size, v.n_bins, hy, tab)


def new_tables(n_states: int, n_actions: int, alpha: float) -> K.Tables:
    """Empty core tables: Q 0, no visits, alpha(s,a) = alpha (constant: the schedule factors are
    1), the epsilon table unused (the greediness is the per-episode schedule)."""
    return empty_tables(n_states, n_actions, alpha, 1.0)


def stream_key(seed: int, table: int, m: Method, run: int) -> np.uint64:
    """The 64-bit key of one training run: the named stream (STREAM_PENDULUM, table, method,
    torques, run) of the study seed (:func:`f16rl.seeding.stream_key`)."""
    return seeding.stream_key(seed, STREAM_PENDULUM, table, LEARNERS.index(m.kind), m.n_torques, run)


class Flight(NamedTuple):
    """One flown episode: option per step, torque, states (steps+1), option length per step."""

    total: float
    action: np.ndarray
    torque: np.ndarray
    theta: np.ndarray
    thdot: np.ndarray
    option_len: np.ndarray


def greedy_returns(cfg: PendulumConfig, m: Method, policy: np.ndarray, x0: np.ndarray,
                   actions_out: np.ndarray | None = None) -> np.ndarray:
    """Total reward of ``policy`` (options as trained) from every x0 row."""
    k = kernel_arrays(cfg, m)
    n = x0.shape[0]
    out = np.zeros(n)
    acts = actions_out if actions_out is not None else np.zeros((n, EPISODE_STEPS), dtype=np.int64)
    PK.greedy_returns(np.ascontiguousarray(policy, dtype=np.int64), np.ascontiguousarray(x0), k.act_vals,
                      k.n_torques, k.hybrid, k.opt, k.pd, k.th_edges, k.n_th_edges, k.v_edges, k.n_v_edges,
                      k.n_v_bins, EPISODE_STEPS, out, acts, np.zeros(EPISODE_STEPS + 1), np.zeros(EPISODE_STEPS + 1),
                      np.zeros(EPISODE_STEPS), np.zeros(EPISODE_STEPS, dtype=np.int64), k.hy)
    return out


def greedy_flight(cfg: PendulumConfig, m: Method, policy: np.ndarray, x0: np.ndarray) -> Flight:
    """One greedy episode from x0 = [theta, thdot] with its per-step trace."""
    k = kernel_arrays(cfg, m)
    n = EPISODE_STEPS
    act, tq, th, w, ln = (np.zeros((1, n), dtype=np.int64), np.zeros(n), np.zeros(n + 1), np.zeros(n + 1),
                          np.zeros(n, dtype=np.int64))
    out = np.zeros(1)
    PK.greedy_returns(np.ascontiguousarray(policy, dtype=np.int64), np.asarray(x0, dtype=np.float64)[None], k.act_vals,
                      k.n_torques, k.hybrid, k.opt, k.pd, k.th_edges, k.n_th_edges, k.v_edges, k.n_v_edges,
                      k.n_v_bins, n, out, act, th, w, tq, ln, k.hy)
    return Flight(float(out[0]), act[0], tq, th, w, ln)


def pd_returns(cfg: PendulumConfig, x0: np.ndarray) -> np.ndarray:
    """Section 5.1's controller's total reward from every x0 row."""
    pd = cfg.pd_array()
    n = EPISODE_STEPS
    mode, tq, th, w = np.zeros(n, dtype=np.int64), np.zeros(n), np.zeros(n + 1), np.zeros(n + 1)
    return np.array([PK.pd_episode(float(a), float(b), pd, n, mode, tq, th, w) for a, b in x0])


def pd_flight(cfg: PendulumConfig, x0: np.ndarray) -> Flight:
    """The PD controller's episode from x0; ``action`` 1 where the balance PD is in control."""
    n = EPISODE_STEPS
    mode, tq, th, w = np.zeros(n, dtype=np.int64), np.zeros(n), np.zeros(n + 1), np.zeros(n + 1)
    total = PK.pd_episode(float(x0[0]), float(x0[1]), cfg.pd_array(), n, mode, tq, th, w)
    return Flight(float(total), mode, tq, th, w, np.ones(n, dtype=np.int64))


@dataclass(frozen=True, eq=False)
class CurvePoint:
    episodes: int
    test_mean: float  # mean total reward of the greedy policy over the test set
    train_mean: float  # mean training return of the chunk
    validation_mean: float = float("nan")  # the same policy's mean over the validation set (selects)


@dataclass(frozen=True, eq=False)
class TrainedRun:
    method: Method
    run: int
    key: int
    episodes: int
    steps: int  # plant steps = samples in the thesis's count (episodes x 200)
    updates: int  # core updates: one per step (flat), one per option (HRL, hybrid)
    explorations: int
    seconds: float  # training wall time (kernels only; evaluation and logging excluded)
    q: np.ndarray
    visits: np.ndarray  # v(s, a)
    policy: np.ndarray  # the selected policy: the evaluated greedy policy with the best validation mean
    test_returns: np.ndarray  # the selected policy's total reward per test seed
    curve: tuple[CurvePoint, ...]
    train_returns: np.ndarray  # every training episode's return
    selected: int  # index into curve of the evaluation point whose policy was selected
    final_policy: np.ndarray  # the greedy policy after training (the last evaluation point's)
    final_test_returns: np.ndarray  # the final policy's total reward per test seed

    @property
    def score(self) -> float:
        """The protocol's score: the selected policy's mean over the test set."""
        return float(self.test_returns.mean())

    @property
    def final_score(self) -> float:
        """The final greedy policy's mean over the test set (the study's score before issue 21)."""
        return float(self.final_test_returns.mean())

    @property
    def validation_score(self) -> float:
        """The selected policy's validation mean (the best of the curve's)."""
        return self.curve[self.selected].validation_mean

    @property
    def selected_episodes(self) -> int:
        """Training episodes after which the selected policy was evaluated."""
        return self.curve[self.selected].episodes


class EpisodeChunk(NamedTuple):
    """Training episodes first .. first+n-1 of a run, for a logger: pool index, greediness
    epsilon, return and option per step (views valid during the callback)."""

    first: int
    pool_index: np.ndarray
    epsilon: np.ndarray
    returns: np.ndarray
    actions: np.ndarray  # (n, steps) uint8
    explorations: int  # exploratory decisions of these episodes


def epsilons(cfg: PendulumConfig, first: int, n: int, total: int) -> np.ndarray:
    """The per-episode epsilon (1 - greediness) the kernel uses (same arithmetic)."""
    k = np.arange(first, first + n, dtype=np.float64)
    frac = k / (total - 1.0) if total > 1 else np.zeros(n)
    return 1.0 - (cfg.greedy_start + (cfg.greedy_end - cfg.greedy_start) * frac)


class PendulumLearner(LearningLoop):
    """The core's training loop (:class:`~f16rl.learning.learner.LearningLoop`, whose
    :meth:`~f16rl.learning.learner.LearningLoop.learn` the F-16's Learner runs too) on the
    pendulum: its tables, episode counter, greedy policy, with the pendulum's episodes
    (:func:`f16rl.experiments.pendulum.kernels.train_episodes`) and evaluation (the greedy options
    flown from every initial state of ``eval_x0``, the validation set in :func:`train`: the
    evaluation the core's best-policy rule selects on). A *sample* here is one plant step, the
    thesis's count (chapter 5: episodes x 200 = state-action pairs x s/sap); each evaluation's
    ``signal_scores`` are the seeds' total rewards, its score their mean."""

    def __init__(self, cfg: PendulumConfig, m: Method, episodes: int, key: np.uint64, pool_x0: np.ndarray,
                 eval_x0: np.ndarray) -> None:
        # the stream is the study's named SeedSequence stream (stream_key), so seed and key are one
        super().__init__(int(key), np.uint64(key))
        self.cfg, self.method, self.total_episodes = cfg, m, int(episodes)
        self._k = kernel_arrays(cfg, m)
        self._tables = new_tables(cfg.n_states, m.n_actions, cfg.alpha)
        self._guess = np.zeros(cfg.n_states, dtype=np.int64)
        self._pool = np.ascontiguousarray(pool_x0)
        self._eval_x0 = np.ascontiguousarray(eval_x0)
        self._bufs: tuple | None = None
        self.kernel_seconds = 0.0

    def tables(self) -> K.Tables:
        return self._tables

    @property
    def hyper(self) -> np.ndarray:
        return self._k.hy

    def evaluate(self, policy: np.ndarray) -> tuple[tuple[float, ...], tuple[int, ...]]:
        r = greedy_returns(self.cfg, self.method, policy, self._eval_x0)
        return tuple(float(x) for x in r), (0,) * r.size

    def run_batch(self, samples: int, last_eval: int, every: int, cap: int, td0: float = 0.0,
                  logged: bool = False, sample_offset: int = 0,
                  max_episodes: int | None = None) -> tuple[K.BatchResult, EpisodeChunk]:
        """Episodes from the counter on until the next evaluation is due (or the cap): one
        kernel call; the chunk (for ``learn``'s on_episodes) holds their seeds, epsilons,
        returns and options."""
        n = max(1, -(-(min(last_eval + every, cap) - samples) // EPISODE_STEPS))
        n = min(n, self.total_episodes - self.episodes) if self.episodes < self.total_episodes else n
        if max_episodes is not None:
            n = min(n, int(max_episodes))
        if self._bufs is None or self._bufs[0].size < n:
            self._bufs = (np.zeros(n), np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64),
                          np.zeros(n, dtype=np.int64), np.zeros((n, EPISODE_STEPS), dtype=np.int64),
                          np.zeros(EPISODE_STEPS + 1), np.zeros(EPISODE_STEPS + 1), np.zeros(EPISODE_STEPS),
                          np.zeros(EPISODE_STEPS, dtype=np.int64))
        rets, seeds, expl, dec, acts, th, w, tq, ln = self._bufs
        k, cfg = self._k, self.cfg
        t0 = time.perf_counter()
        PK.train_episodes(*self._tables, k.tab, k.hy, self._guess, self.key, self.episodes, n, self.total_episodes,
                          cfg.greedy_start, cfg.greedy_end, self._pool, k.act_vals, k.n_torques, k.hybrid, k.opt, k.pd,
                          k.th_edges, k.n_th_edges, k.v_edges, k.n_v_edges, k.n_v_bins, EPISODE_STEPS, rets, seeds,
                          acts, expl, dec, th, w, tq, ln)
        self.kernel_seconds += time.perf_counter() - t0
        n_expl = int(expl[:n].sum())
        chunk = EpisodeChunk(self.episodes, seeds[:n], epsilons(cfg, self.episodes, n, self.total_episodes), rets[:n],
                             acts[:n].astype(np.uint8), n_expl)
        self.episodes += n
        steps = n * EPISODE_STEPS
        res = K.BatchResult(n, steps, steps, n_expl, int(dec[:n].sum()), td0, EPISODE_STEPS, 0, EPISODE_STEPS,
                            float(rets[n - 1]))
        return res, chunk


#: the study's best-policy rule: the higher validation mean (strictly: the earliest of equals)
SELECTION_RULE = higher_score


def train(cfg: PendulumConfig, m: Method, episodes: int, key: np.uint64, pool_x0: np.ndarray, test_x0: np.ndarray,
          *, val_x0: np.ndarray | None = None, run: int = 0, curve_points: int | None = None,
          on_chunk: Callable[[EpisodeChunk], None] | None = None,
          on_progress: Callable[[int], None] | None = None) -> TrainedRun:
    """One training run of ``m`` for ``episodes`` episodes from empty tables on stream ``key``:
    :meth:`PendulumLearner.learn`, the greedy policy evaluated every ``episodes / curve_points``
    episodes and at the end (the learning curve) on the validation set ``val_x0`` (default the
    config's, :func:`f16rl.experiments.pendulum.env.validation_set`), which selects the run's
    policy (:data:`SELECTION_RULE`), and on the test set ``test_x0``, which scores it and the
    final greedy policy."""
    if val_x0 is None:
        from f16rl.experiments.pendulum.env import validation_set

        val_x0 = validation_set(cfg)[1]
    learner = PendulumLearner(cfg, m, episodes, key, pool_x0, val_x0)
    points = max(1, min(int(curve_points or cfg.curve_points), episodes))
    every = max(1, episodes // points) * EPISODE_STEPS
    train_returns = np.zeros(episodes)
    chunk_means: list[float] = []
    explorations = [0]

    def on_episodes(c: EpisodeChunk) -> None:
        train_returns[c.first:c.first + c.returns.size] = c.returns
        chunk_means.append(float(c.returns.mean()))
        explorations[0] += c.explorations
        if on_chunk is not None:
            on_chunk(c)
        if on_progress is not None:
            on_progress(int(c.returns.size))

    tests: list[np.ndarray] = []  # the test set's returns of every evaluation point's policy
    policies: list[np.ndarray] = []

    def on_evaluation(point, q, policy) -> None:
        policies.append(np.array(policy, dtype=np.int64))
        tests.append(greedy_returns(cfg, m, policy, test_x0))

    run_ = learner.learn(episodes * EPISODE_STEPS, every, rule=SELECTION_RULE, on_episodes=on_episodes,
                         on_evaluation=on_evaluation, evaluation_tables=True)
    curve = tuple(CurvePoint(p.episodes, float(t.mean()), cm, p.score)
                  for p, t, cm in zip(run_.curve, tests, chunk_means))
    sel = [p.samples for p in run_.curve].index(run_.best.samples)
    if not np.array_equal(policies[sel], run_.best.policy):  # the loop kept another policy than point sel's
        raise RuntimeError(f"{m}: the selected policy is not the one evaluated at point {sel}")
    tables = learner.tables()
    return TrainedRun(m, run, int(key), run_.episodes, run_.steps, int(tables.N.sum()), explorations[0],
                      learner.kernel_seconds, tables.Q.copy(), tables.V.copy(), policies[sel], tests[sel], curve,
                      train_returns, sel, policies[-1], tests[-1])
