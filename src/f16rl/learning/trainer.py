"""Train one HRL layer or the flat agent: compiled episodes, evaluation every 12000
samples, the 98 % convergence stop, a typed result.

A *sample* is one agent update: one 10 ms step for Q(lambda) (FRL, HRL), one completed
option for HRL+options (Eq. 5), as in the paper's sample counts. Evaluations happen at the
first episode boundary after every ``eval_every_samples`` samples (the default episode
lengths make that exact for Q(lambda): 6, 3 and 2 episodes).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from f16rl.errors import ConfigError
from f16rl.learning import kernels as K
from f16rl.learning import signals
from f16rl.learning.config import LearningConfig, check_plant, default_config
from f16rl.learning.problem import Problem, build_problem, greedy_policy
from f16rl.learning.scoring import ConvergenceMonitor, policy_change, signal_score
from f16rl.model.linear import LinearModel


@dataclass(frozen=True)
class EpisodeInfo:
    """One training episode, enough to log and replay it: regenerate the random inputs with
    ``problem.episode_inputs(seed, episode)``."""

    episode: int
    seed: int
    ref_amps: np.ndarray  # reference amplitude per segment of hold_steps steps
    hold_steps: int
    actions: np.ndarray  # uint8 (levels, steps): action index of every level at every step
    termination: int  # plants.base.Termination value
    episode_return: float
    steps: int
    samples: int
    total_samples: int


@dataclass(frozen=True)
class EvaluationPoint:
    samples: int
    steps: int
    episodes: int
    score: float  # mean Eq. 10 score over the four signals, %
    signal_scores: tuple[float, ...]  # doublet, 3211, ramp, sine
    policy_change: int  # Eq. 11
    convergence: float  # 0..1
    exploration_pct: float  # share of exploratory decisions since the last evaluation
    td_error_mean: float  # mean |TD error| since the last evaluation
    alpha_mean: float
    alpha_min: float
    eps_mean: float
    eps_min: float


@dataclass(frozen=True, eq=False)
class TrainResult:
    task: str
    strategy: str
    seed: int
    plant: str
    config: LearningConfig
    curve: tuple[EvaluationPoint, ...]
    visits: np.ndarray  # int64 (states, actions): times each pair was taken (and updated)
    best_policy: np.ndarray  # Eq. 3 policy of the best evaluation
    best_q: np.ndarray
    best_score: float
    samples_to_best: int
    final_q: np.ndarray
    final_policy: np.ndarray
    converged: bool
    samples: int
    steps: int
    episodes: int
    wall_time_s: float

    @property
    def state_visits(self) -> np.ndarray:
        return self.visits.sum(axis=1)

    def curve_array(self, field: str) -> np.ndarray:
        return np.array([getattr(p, field) for p in self.curve])


def _kernel_args(p: Problem) -> tuple:
    return (p.kind, p.options, p.phi, p.gam, p.pp, p.lv_edges, p.lv_nedges, p.lv_vals, p.lv_pol,
            p.lv_bound, p.lv_tmax, p.fl_edges, p.fl_nedges, p.fl_nbins)


def evaluate_policy(problem: Problem, policy: np.ndarray) -> tuple[float, ...]:
    """Eq. 10 score of ``policy`` (for the problem's learning level) on the four signals."""
    lv_pol = problem.lv_pol.copy()
    fl_pol = np.zeros(1, dtype=np.int64)
    if problem.kind == 3:
        fl_pol = np.asarray(policy, dtype=np.int64)
    else:
        lv_pol[problem.kind, : problem.n_states] = policy
    args = _kernel_args(problem)
    args = args[:8] + (lv_pol,) + args[9:]
    scores = []
    for name, ref in signals.evaluation_set(problem.ref_domain, problem.timescale_s).items():
        out = np.zeros((problem.n_levels, ref.size - 1), dtype=np.uint8)
        steps, _term, err = K.eval_episode(*args, problem.act_vals, fl_pol, ref, out)
        scores.append(signal_score(err, steps, ref.size - 1, problem.ref_domain))
    return tuple(scores)


def _schedule_stats(V: np.ndarray, Vs: np.ndarray, hy: np.ndarray) -> tuple[float, float, float, float]:
    def sched(base, floor, visits, lam):
        e = visits * lam
        with np.errstate(under="ignore"):
            val = np.where(e < 1000.0, base * 0.5 ** np.minimum(e, 1000.0), 0.0)
        return np.maximum(val, floor)

    alpha = sched(hy[K.HY_ALPHA0], hy[K.HY_ALPHA_MIN], V, hy[K.HY_LAM_ALPHA])
    eps = sched(hy[K.HY_EPS0], hy[K.HY_EPS_MIN], Vs / V.shape[1], hy[K.HY_LAM_EPS])
    return float(alpha.mean()), float(alpha.min()), float(eps.mean()), float(eps.min())


def train(task: str, strategy: str, config: LearningConfig | None = None, seed: int = 0,
          plant: str | None = None, lower_policies: dict[str, np.ndarray] | None = None,
          model: LinearModel | None = None, max_samples: int | None = None,
          on_episode: Callable[[EpisodeInfo], None] | None = None,
          on_evaluation: Callable[[EvaluationPoint], None] | None = None) -> TrainResult:
    """Train ``task`` (q_delta_e, gamma_q, h_gamma, flat) with ``strategy`` (hrl, hrl_options;
    frl25, frl97711 for flat). ``model`` defaults to the committed trim's linear model."""
    config = config or default_config()
    plant = plant or config.plant
    check_plant(plant)
    if plant != "linear":
        raise ConfigError(f"training on plant {plant!r} is not available yet; allowed here: linear")
    if model is None:
        from f16rl.model.trimfile import load_trim

        model = load_trim().linear_model
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError(f"seed must be an integer >= 0 (got {seed!r})")
    cap = int(max_samples if max_samples is not None else config.training.max_samples)
    if cap < 1:
        raise ConfigError(f"max_samples must be >= 1 (got {cap})")
    p = build_problem(config, task, strategy, model, lower_policies)
    t0 = time.perf_counter()
    Q = np.zeros((p.n_states, p.n_actions))
    V = np.zeros_like(Q)
    Vs = np.zeros(p.n_states)
    N = np.zeros((p.n_states, p.n_actions), dtype=np.int64)
    ts = np.zeros(p.trace_capacity, dtype=np.int64)
    ta = np.zeros(p.trace_capacity, dtype=np.int64)
    te = np.zeros(p.trace_capacity)
    kargs = _kernel_args(p)
    monitor = ConvergenceMonitor(config.training.convergence_threshold, config.training.min_evaluations)
    pi_prev = greedy_policy(Q)
    best = (-np.inf, pi_prev, Q.copy(), 0)
    curve: list[EvaluationPoint] = []
    samples = steps = ep = 0
    last_eval = 0
    win_expl = win_dec = 0
    win_td = 0.0
    win_samples = 0
    converged = False
    while samples < cap and not converged:
        inp = p.episode_inputs(int(seed), ep)
        acts = np.zeros((p.n_levels, p.n_steps), dtype=np.uint8)
        n, term, ns, nexp, ret, td = K.train_episode(
            *kargs, p.act_vals, Q, V, Vs, N, p.hyper, ts, ta, te,
            inp.ref_amps, p.hold_steps, p.n_steps, inp.u_explore, inp.u_action, acts)
        ep += 1
        samples += ns
        steps += n
        win_expl += nexp
        win_dec += ns if not p.options else max(ns, 1)
        win_td += td
        win_samples += ns
        if on_episode is not None:
            on_episode(EpisodeInfo(ep - 1, int(seed), inp.ref_amps, p.hold_steps, acts[:, :n], int(term),
                                   float(ret), int(n), int(ns), samples))
        if samples - last_eval >= config.training.eval_every_samples or samples >= cap:
            last_eval = samples
            pi = greedy_policy(Q)
            sc = evaluate_policy(p, pi)
            score = float(np.mean(sc))
            change = policy_change(pi, pi_prev)
            conv = monitor.update(change)
            a_mean, a_min, e_mean, e_min = _schedule_stats(V, Vs, p.hyper)
            point = EvaluationPoint(samples, steps, ep, score, sc, change, conv,
                                    100.0 * win_expl / max(win_dec, 1), win_td / max(win_samples, 1),
                                    a_mean, a_min, e_mean, e_min)
            curve.append(point)
            if score > best[0]:
                best = (score, pi, Q.copy(), samples)
            pi_prev = pi
            win_expl = win_dec = win_samples = 0
            win_td = 0.0
            converged = monitor.converged(conv)
            if on_evaluation is not None:
                on_evaluation(point)
    return TrainResult(task, strategy, int(seed), plant, config, tuple(curve), N, best[1], best[2], float(best[0]),
                       int(best[3]), Q, greedy_policy(Q), converged, samples, steps, ep,
                       time.perf_counter() - t0)
