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
from f16rl.learning.problem import AgentArrays, Problem, build_problem, greedy_policy, run_key
from f16rl.learning.scoring import ConvergenceMonitor, policy_change, signal_score
from f16rl.model.linear import LinearModel


@dataclass(frozen=True)
class EpisodeInfo:
    """One training episode, enough to log and replay it: regenerate the random inputs with
    ``problem.episode_inputs(seed, episode)``. On the linear plant the kernels run a batch
    of episodes per call when no callback is given; with one, one episode per call (the
    result is the same)."""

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
    return _Evaluator(problem).scores(policy)


class _Evaluator:
    """evaluate_policy with the signals and buffers built once per run, and the scores of
    the last policy kept: an evaluation is deterministic, so an unchanged greedy policy
    (common near convergence) has the same scores without flying it again."""

    def __init__(self, problem: Problem) -> None:
        self.p = problem
        self.refs = list(signals.evaluation_set(problem.ref_domain, problem.timescale_s).values())
        self.outs = [np.zeros((problem.n_levels, r.size - 1), dtype=np.uint8) for r in self.refs]
        self.lv_pol = problem.lv_pol.copy()
        args = _kernel_args(problem)
        self.args = args[:8] + (self.lv_pol,) + args[9:]
        self._last: tuple[np.ndarray, tuple[float, ...]] | None = None

    def scores(self, policy: np.ndarray) -> tuple[float, ...]:
        p = self.p
        policy = np.asarray(policy, dtype=np.int64)
        if self._last is not None and np.array_equal(self._last[0], policy):
            return self._last[1]
        fl_pol = np.zeros(1, dtype=np.int64)
        if p.kind == 3:
            fl_pol = policy
        else:
            self.lv_pol[p.kind, : p.n_states] = policy
        out = []
        for ref, buf in zip(self.refs, self.outs):
            steps, _term, err = K.eval_episode(*self.args, p.act_vals, fl_pol, ref, buf)
            out.append(signal_score(err, steps, ref.size - 1, p.ref_domain))
        res = tuple(out)
        self._last = (policy.copy(), res)
        return res


def _schedule_stats(A: np.ndarray, E: np.ndarray, hy: np.ndarray) -> tuple[float, float, float, float]:
    """Mean and minimum of the floored Eq. 9 alpha(s,a) and epsilon(s) tables."""
    alpha = np.maximum(A, hy[K.HY_ALPHA_MIN])
    eps = np.maximum(E, hy[K.HY_EPS_MIN])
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
    ag = AgentArrays.new(p)
    tables, traces = ag.kernel_args()
    kargs = _kernel_args(p)
    key = run_key(int(seed))
    every = config.training.eval_every_samples
    # without a per-episode callback the kernel runs all episodes up to the next evaluation
    batch = 1 if on_episode is not None else 1 << 62
    amps = np.zeros(p.n_segments)
    acts = np.zeros((p.n_levels, p.n_steps), dtype=np.uint8)
    evaluator = _Evaluator(p)
    monitor = ConvergenceMonitor(config.training.convergence_threshold, config.training.min_evaluations)
    pi_prev = greedy_policy(ag.Q)
    best = (-np.inf, pi_prev, ag.Q.copy(), 0)
    curve: list[EvaluationPoint] = []
    samples = steps = ep = 0
    last_eval = 0
    win_expl = win_dec = 0
    win_td = 0.0
    win_samples = 0
    converged = False
    while samples < cap and not converged:
        n_ep, ns, n, nexp, ndec, td, last_n, term, last_ns, ret = K.train_batch(
            *kargs, p.act_vals, *tables, p.hyper, p.tab, *traces, key, ep, batch, p.ref_domain, p.hold_steps,
            p.n_steps, samples, last_eval, every, cap, amps, acts)
        ep += n_ep
        samples += ns
        steps += n
        win_expl += nexp
        win_dec += ndec
        win_td += td
        win_samples += ns
        if on_episode is not None:
            on_episode(EpisodeInfo(ep - 1, int(seed), amps.copy(), p.hold_steps, acts[:, :last_n].copy(), int(term),
                                   float(ret), int(last_n), int(last_ns), samples))
        if samples - last_eval >= every or samples >= cap:
            last_eval = samples
            pi = greedy_policy(ag.Q)
            sc = evaluator.scores(pi)
            score = float(np.mean(sc))
            change = policy_change(pi, pi_prev)
            conv = monitor.update(change)
            a_mean, a_min, e_mean, e_min = _schedule_stats(ag.A, ag.E, p.hyper)
            point = EvaluationPoint(samples, steps, ep, score, sc, change, conv,
                                    100.0 * win_expl / max(win_dec, 1), win_td / max(win_samples, 1),
                                    a_mean, a_min, e_mean, e_min)
            curve.append(point)
            if score > best[0]:
                best = (score, pi, ag.Q.copy(), samples)
            pi_prev = pi
            win_expl = win_dec = win_samples = 0
            win_td = 0.0
            converged = monitor.converged(conv)
            if on_evaluation is not None:
                on_evaluation(point)
    Q = ag.Q
    return TrainResult(task, strategy, int(seed), plant, config, tuple(curve), ag.N, best[1], best[2], float(best[0]),
                       int(best[3]), Q, greedy_policy(Q), converged, samples, steps, ep,
                       time.perf_counter() - t0)
