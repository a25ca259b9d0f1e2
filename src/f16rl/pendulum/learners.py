"""The study's learners on the learning core: tables, training runs, greedy flights.

A :class:`Method` says which learner of chapter 5 runs (flat, hrl, hybrid) with how many
torques; :func:`train` runs one training of it from empty tables in chunks (a test-set
evaluation of the greedy policy after each: the learning curve) and returns a
:class:`TrainedRun`. The tables are the core's (:class:`f16rl.learning.kernels.Tables`,
alpha table constant at Table 5.2's 0.10: no Eq. 9 decay), the greedy policy the core's
Eq. 3 rule (:func:`f16rl.learning.problem.greedy_policy`), the episode loop
:mod:`f16rl.pendulum.kernels`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable, NamedTuple

import numpy as np

from f16rl.learning import kernels as K
from f16rl.learning.problem import empty_tables, greedy_policy
from f16rl.pendulum import kernels as PK
from f16rl.pendulum.config import LEARNERS, PendulumConfig
from f16rl.pendulum.dynamics import EPISODE_STEPS

#: SeedSequence spawn key of the pendulum study's streams: (this, table, method, torques, run)
STREAM_PENDULUM = 5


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
    """The arrays :mod:`f16rl.pendulum.kernels` takes for one method."""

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
    """The 64-bit key of one training run: a named SeedSequence stream of the study seed."""
    kind = LEARNERS.index(m.kind)
    return np.random.SeedSequence(int(seed), spawn_key=(STREAM_PENDULUM, table, kind, m.n_torques, run)
                                  ).generate_state(1, np.uint64)[0]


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
    policy: np.ndarray
    test_returns: np.ndarray  # greedy policy after training, per test seed
    curve: tuple[CurvePoint, ...]
    train_returns: np.ndarray  # every training episode's return

    @property
    def score(self) -> float:
        return float(self.test_returns.mean())


class EpisodeChunk(NamedTuple):
    """Training episodes first .. first+n-1 of a run, for a logger: pool index, greediness
    epsilon, return and option per step (views valid during the callback)."""

    first: int
    pool_index: np.ndarray
    epsilon: np.ndarray
    returns: np.ndarray
    actions: np.ndarray  # (n, steps) uint8


def epsilons(cfg: PendulumConfig, first: int, n: int, total: int) -> np.ndarray:
    """The per-episode epsilon (1 - greediness) the kernel uses (same arithmetic)."""
    k = np.arange(first, first + n, dtype=np.float64)
    frac = k / (total - 1.0) if total > 1 else np.zeros(n)
    return 1.0 - (cfg.greedy_start + (cfg.greedy_end - cfg.greedy_start) * frac)


def train(cfg: PendulumConfig, m: Method, episodes: int, key: np.uint64, pool_x0: np.ndarray, test_x0: np.ndarray,
          *, run: int = 0, curve_points: int | None = None,
          on_chunk: Callable[[EpisodeChunk], None] | None = None,
          on_progress: Callable[[int], None] | None = None) -> TrainedRun:
    """One training run of ``m`` for ``episodes`` episodes from empty tables on stream ``key``."""
    k = kernel_arrays(cfg, m)
    tables = new_tables(cfg.n_states, m.n_actions, cfg.alpha)
    guess = np.zeros(cfg.n_states, dtype=np.int64)
    points = max(1, min(int(curve_points or cfg.curve_points), episodes))
    bounds = np.linspace(0, episodes, points + 1).round().astype(np.int64)
    n_max = int(np.diff(bounds).max())
    rets, seeds, expl = np.zeros(n_max), np.zeros(n_max, dtype=np.int64), np.zeros(n_max, dtype=np.int64)
    acts = np.zeros((n_max, EPISODE_STEPS), dtype=np.int64)
    th, w, tq, ln = np.zeros(EPISODE_STEPS + 1), np.zeros(EPISODE_STEPS + 1), np.zeros(EPISODE_STEPS), np.zeros(
        EPISODE_STEPS, dtype=np.int64)
    train_returns = np.zeros(episodes)
    curve: list[CurvePoint] = []
    explorations = 0
    seconds = 0.0
    pool = np.ascontiguousarray(pool_x0)
    for a, b in zip(bounds[:-1], bounds[1:]):
        n = int(b - a)
        t0 = time.perf_counter()
        PK.train_episodes(*tables, k.tab, k.hy, guess, key, int(a), n, episodes, cfg.greedy_start, cfg.greedy_end,
                          pool, k.act_vals, k.n_torques, k.hybrid, k.opt, k.pd, k.th_edges, k.n_th_edges, k.v_edges,
                          k.n_v_edges, k.n_v_bins, EPISODE_STEPS, rets, seeds, acts, expl, th, w, tq, ln)
        seconds += time.perf_counter() - t0
        train_returns[a:b] = rets[:n]
        explorations += int(expl[:n].sum())
        if on_chunk is not None:
            on_chunk(EpisodeChunk(int(a), seeds[:n], epsilons(cfg, int(a), n, episodes), rets[:n],
                                  acts[:n].astype(np.uint8)))
        pol = greedy_policy(tables.Q)
        curve.append(CurvePoint(int(b), float(greedy_returns(cfg, m, pol, test_x0).mean()), float(rets[:n].mean())))
        if on_progress is not None:
            on_progress(n)
    policy = greedy_policy(tables.Q)
    test = greedy_returns(cfg, m, policy, test_x0)
    return TrainedRun(m, run, int(key), episodes, episodes * EPISODE_STEPS, int(tables.N.sum()), explorations,
                      seconds, tables.Q.copy(), tables.V.copy(), policy, test, tuple(curve), train_returns)
