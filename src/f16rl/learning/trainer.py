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
from f16rl.learning.reference_episode import PlantStepper, make_agent, run_episode
from f16rl.learning.reference_episode import eval_episode as eval_episode_py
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


@dataclass(frozen=True, eq=False)
class EpisodeBatch:
    """Consecutive training episodes ``first_episode ..`` as one kernel call left them, for a
    logger (``train(on_episodes=...)``): per episode i its step count, termination, samples,
    return and the stage's sample counter after it, reference amplitudes ``ref_amps[i]`` and
    action indices ``actions[i, :, :steps[i]]`` (levels bottom first, as EpisodeInfo). The
    arrays are the trainer's reused buffers: valid during the callback only (copy to keep)."""

    first_episode: int
    seed: int
    hold_steps: int
    steps: np.ndarray  # int64 (k,)
    termination: np.ndarray  # int64 (k,) plants.base.Termination values
    samples: np.ndarray  # int64 (k,) samples of each episode
    total_samples: np.ndarray  # int64 (k,) stage sample counter after each episode
    returns: np.ndarray  # float64 (k,)
    ref_amps: np.ndarray  # float64 (k, segments)
    actions: np.ndarray  # uint8 (k, levels, >= max steps)

    def __len__(self) -> int:
        return int(self.steps.shape[0])

    def episode(self, i: int) -> EpisodeInfo:
        """Episode i of the batch as the per-episode callback gets it (arrays copied)."""
        n = int(self.steps[i])
        return EpisodeInfo(self.first_episode + i, self.seed, self.ref_amps[i].copy(), self.hold_steps,
                           self.actions[i, :, :n].copy(), int(self.termination[i]), float(self.returns[i]), n,
                           int(self.samples[i]), int(self.total_samples[i]))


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
    #: the greedy policy flew all four signals without leaving the envelope (None: not
    #: recorded, e.g. points made outside the trainer)
    completed: bool | None = None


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
    best_completed: bool = False  # the best policy flew all four evaluation signals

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


def evaluate_policy_terminations(problem: Problem, policy: np.ndarray) -> tuple[tuple[float, ...], tuple[int, ...]]:
    """(Eq. 10 scores, termination code per signal; 0 = flown to the end) of ``policy``."""
    return _Evaluator(problem).evaluate(policy)


def better_evaluation(completed: bool, score: float, best_completed: bool, best_score: float) -> bool:
    """Best-policy rule: a policy that flies all four evaluation signals inside the envelope
    beats every one that leaves it; between equals the higher Eq. 10 score wins. (Eq. 10
    alone would not do: it is unbounded below, so a policy that flies the whole signal
    more than one domain off scores below one that crashes early.)"""
    if completed != best_completed:
        return completed
    return score > best_score


class _CachedEvaluation:
    """The scores of the last policy kept: an evaluation is deterministic, so an unchanged
    greedy policy (common near convergence) has the same scores without flying it again.
    Subclasses fly the four signals in ``_fly``."""

    _last: tuple[np.ndarray, tuple] | None = None

    def scores(self, policy: np.ndarray) -> tuple[float, ...]:
        return self.evaluate(policy)[0]

    def evaluate(self, policy: np.ndarray) -> tuple[tuple[float, ...], tuple[int, ...]]:
        """(scores, termination code per signal)."""
        policy = np.asarray(policy, dtype=np.int64)
        if self._last is not None and np.array_equal(self._last[0], policy):
            return self._last[1]
        res = self._fly(policy)
        self._last = (policy.copy(), res)
        return res

    def _fly(self, policy: np.ndarray) -> tuple[tuple[float, ...], tuple[int, ...]]:
        raise NotImplementedError


class _Evaluator(_CachedEvaluation):
    """evaluate_policy in the compiled kernel, signals and buffers built once per run."""

    def __init__(self, problem: Problem) -> None:
        self.p = problem
        self.refs = list(signals.evaluation_set(problem.ref_domain, problem.timescale_s).values())
        self.outs = [np.zeros((problem.n_levels, r.size - 1), dtype=np.uint8) for r in self.refs]
        self.lv_pol = problem.lv_pol.copy()
        args = _kernel_args(problem)
        self.args = args[:8] + (self.lv_pol,) + args[9:]

    def _fly(self, policy: np.ndarray) -> tuple[tuple[float, ...], tuple[int, ...]]:
        p = self.p
        fl_pol = np.zeros(1, dtype=np.int64)
        if p.kind == 3:
            fl_pol = policy
        else:
            self.lv_pol[p.kind, : p.n_states] = policy
        out, terms = [], []
        for ref, buf in zip(self.refs, self.outs):
            steps, term, err = K.eval_episode(*self.args, p.act_vals, fl_pol, ref, buf)
            out.append(signal_score(err, steps, ref.size - 1, p.ref_domain))
            terms.append(int(term))
        return tuple(out), tuple(terms)


def _schedule_stats(A: np.ndarray, E: np.ndarray, hy: np.ndarray) -> tuple[float, float, float, float]:
    """Mean and minimum of the floored Eq. 9 alpha(s,a) and epsilon(s) tables."""
    alpha = np.maximum(A, hy[K.HY_ALPHA_MIN])
    eps = np.maximum(E, hy[K.HY_EPS_MIN])
    return float(alpha.mean()), float(alpha.min()), float(eps.mean()), float(eps.min())


#: episodes one logged kernel call keeps at most (its action buffer is this many episodes)
LOGGED_BATCH_EPISODES = 64


class _kernel_runner:
    """Compiled episodes on the linear plant: without a per-episode callback one call runs
    every episode up to the next evaluation; with a bulk logger (``logged``) too, keeping
    up to LOGGED_BATCH_EPISODES episodes' actions per call."""

    def __init__(self, p: Problem, seed: int, every: int, cap: int, per_episode: bool,
                 logged: bool = False) -> None:
        self.p, self.every, self.cap, self.seed = p, every, cap, seed
        self.ag = AgentArrays.new(p)
        self.key = run_key(seed)
        self.batch = 1 if per_episode and not logged else 1 << 62
        self.logged = self.td_is_total = logged
        self.amps = np.zeros(p.n_segments)
        self.acts = np.zeros((p.n_levels, p.n_steps), dtype=np.uint8)
        if logged:
            k = LOGGED_BATCH_EPISODES
            self.b_amps = np.zeros((k, p.n_segments))
            self.b_acts = np.zeros((k, p.n_levels, p.n_steps), dtype=np.uint8)
            self.b_stats = np.zeros((k, 3), dtype=np.int64)
            self.b_ret = np.zeros(k)
        tables, traces = self.ag.kernel_args()
        self.args = _kernel_args(p) + (p.act_vals,) + tables + (p.hyper, p.tab) + traces

    def __call__(self, ep: int, samples: int, last_eval: int, win_td: float = 0.0) -> tuple:
        """(episodes, samples, steps, explorations, decisions, td, last steps, last termination,
        last samples, last return, last amps, last actions, EpisodeBatch or None); ``td`` is
        the window's new |td| total when logged (see ``td_is_total``), else this call's sum."""
        p = self.p
        if self.logged:
            out = K.train_batch_logged(*self.args, self.key, ep, p.ref_domain, p.hold_steps, p.n_steps, samples,
                                       last_eval, self.every, self.cap, self.b_amps, self.b_acts, self.b_stats,
                                       self.b_ret, win_td)
            k = out[0]
            ns = self.b_stats[:k, 2]
            batch = EpisodeBatch(ep, self.seed, p.hold_steps, self.b_stats[:k, 0], self.b_stats[:k, 1], ns,
                                 samples + np.cumsum(ns), self.b_ret[:k], self.b_amps[:k], self.b_acts[:k])
            return out + (self.b_amps[k - 1].copy(), self.b_acts[k - 1, :, : out[6]].copy(), batch)
        out = K.train_batch(*self.args, self.key, ep, self.batch, p.ref_domain, p.hold_steps, p.n_steps, samples,
                            last_eval, self.every, self.cap, self.amps, self.acts)
        return out + (self.amps.copy(), self.acts[:, : out[6]].copy(), None)

    def tables(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.ag.Q, self.ag.A, self.ag.E

    def visits(self) -> np.ndarray:
        return self.ag.N


class _python_runner:
    """One episode per call of the Python agent around a plant (JSBSim): the same random
    stream, step order and update as the kernels."""

    def __init__(self, p: Problem, seed: int, stepper: PlantStepper) -> None:
        self.p, self.seed, self.stepper = p, seed, stepper
        self.agent = make_agent(p)

    td_is_total = False

    def __call__(self, ep: int, samples: int, last_eval: int, win_td: float = 0.0) -> tuple:
        p = self.p
        inp = p.episode_inputs(self.seed, ep)
        st: dict = {}
        n, term, ns, acts = run_episode(p, self.agent, inp, plant=self.stepper, stats=st)
        ndec = ns if not p.options else max(ns, 1)
        acts = np.array(acts, dtype=np.uint8)[:, :n]
        batch = EpisodeBatch(ep, self.seed, p.hold_steps, np.array([n]), np.array([int(term)]), np.array([ns]),
                             np.array([samples + ns]), np.array([float(st["episode_return"])]),
                             np.asarray(inp.ref_amps, dtype=np.float64)[None], acts[None])
        return (1, ns, n, st["explorations"], ndec, st["td_abs"], n, term, ns, st["episode_return"],
                inp.ref_amps, acts, batch)

    def tables(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        Q = self.agent.arrays()[0]
        A, E = self.agent.schedule_arrays()
        return Q, A, E

    def visits(self) -> np.ndarray:
        return self.agent.arrays()[3]


class _PlantEvaluator(_CachedEvaluation):
    """evaluate_policy flown on a plant (JSBSim) by the Python greedy loop."""

    def __init__(self, p: Problem, stepper: PlantStepper) -> None:
        self.p, self.stepper = p, stepper
        self.refs = [r.tolist() for r in signals.evaluation_set(p.ref_domain, p.timescale_s).values()]

    def _fly(self, policy: np.ndarray) -> tuple[tuple[float, ...], tuple[int, ...]]:
        p = self.p
        lv_pol = p.lv_pol.copy()
        fl_pol = [0]
        if p.kind == 3:
            fl_pol = policy.tolist()
        else:
            lv_pol[p.kind, : p.n_states] = policy
        lv = lv_pol.tolist()
        out, terms = [], []
        for ref in self.refs:
            steps, term, err = eval_episode_py(p, lv, fl_pol, ref, self.stepper)
            out.append(signal_score(err, steps, len(ref) - 1, p.ref_domain))
            terms.append(int(term))
        return tuple(out), tuple(terms)


def evaluate_policy_on_plant(problem: Problem, policy: np.ndarray, plant) -> tuple[float, ...]:
    """Eq. 10 scores of ``policy`` on the four signals flown on ``plant`` (any
    :class:`f16rl.plants.base.Plant`, e.g. make_plant("jsbsim"))."""
    return _PlantEvaluator(problem, PlantStepper(plant)).scores(policy)


def train(task: str, strategy: str, config: LearningConfig | None = None, seed: int = 0,
          plant: str | None = None, lower_policies: dict[str, np.ndarray] | None = None,
          model: LinearModel | None = None, max_samples: int | None = None,
          on_episode: Callable[[EpisodeInfo], None] | None = None,
          on_evaluation: Callable[[EvaluationPoint], None] | None = None,
          on_episodes: Callable[[EpisodeBatch], None] | None = None,
          evaluation_tables: bool = False) -> TrainResult:
    """Train ``task`` (q_delta_e, gamma_q, h_gamma, flat) with ``strategy`` (hrl, hrl_options;
    frl25, frl97711 for flat). ``model`` defaults to the committed trim's linear model.
    ``plant`` "linear" runs compiled kernels; "jsbsim" steps the Python agent (same random
    stream, update and evaluation semantics) around the JSBSim F-16 at the committed trim,
    evaluations flown on JSBSim too.

    Callbacks: ``on_episode(EpisodeInfo)`` after every episode (alone, it makes the linear
    path call the kernel once per episode); ``on_episodes(EpisodeBatch)`` with the episodes
    of each kernel call in bulk (the kernel path stays batched; with both, on_episode is fed
    from the batches); ``on_evaluation(point)`` at every evaluation, or, with
    ``evaluation_tables=True``, ``on_evaluation(point, q=Q, policy=pi)`` with the learner's
    live Q-table (copy to keep) and the evaluated greedy policy."""
    config = config or default_config()
    plant = plant or config.plant
    check_plant(plant)
    trim = None
    if model is None or plant == "jsbsim":
        from f16rl.model.trimfile import load_trim

        trim = load_trim()
        model = model or trim.linear_model
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError(f"seed must be an integer >= 0 (got {seed!r})")
    cap = int(max_samples if max_samples is not None else config.training.max_samples)
    if cap < 1:
        raise ConfigError(f"max_samples must be >= 1 (got {cap})")
    p = build_problem(config, task, strategy, model, lower_policies)
    t0 = time.perf_counter()
    every = config.training.eval_every_samples
    if plant == "jsbsim":
        from f16rl.plants import make_plant

        stepper = PlantStepper(make_plant("jsbsim", trim=trim))
        run, evaluator = _python_runner(p, int(seed), stepper), _PlantEvaluator(p, stepper)
    else:
        run = _kernel_runner(p, int(seed), every, cap, on_episode is not None, on_episodes is not None)
        evaluator = _Evaluator(p)
    monitor = ConvergenceMonitor(config.training.convergence_threshold, config.training.min_evaluations)
    Q = np.zeros((p.n_states, p.n_actions))
    pi_prev = greedy_policy(Q)
    best = (-np.inf, pi_prev, Q.copy(), 0, False)
    curve: list[EvaluationPoint] = []
    samples = steps = ep = 0
    last_eval = 0
    win_expl = win_dec = 0
    win_td = 0.0
    win_samples = 0
    converged = False
    while samples < cap and not converged:
        n_ep, ns, n, nexp, ndec, td, last_n, term, last_ns, ret, amps, acts, batch = run(ep, samples, last_eval, win_td)
        ep += n_ep
        samples += ns
        steps += n
        win_expl += nexp
        win_dec += ndec
        win_td = td if run.td_is_total else win_td + td
        win_samples += ns
        if on_episodes is not None:
            on_episodes(batch)
            if on_episode is not None:
                for i in range(len(batch)):
                    on_episode(batch.episode(i))
        elif on_episode is not None:
            on_episode(EpisodeInfo(ep - 1, int(seed), amps, p.hold_steps, acts[:, :last_n], int(term),
                                   float(ret), int(last_n), int(last_ns), samples))
        if samples - last_eval >= every or samples >= cap:
            last_eval = samples
            Q, A, E = run.tables()
            pi = greedy_policy(Q)
            sc, terms = evaluator.evaluate(pi)
            score = float(np.mean(sc))
            completed = not any(terms)
            change = policy_change(pi, pi_prev)
            conv = monitor.update(change)
            a_mean, a_min, e_mean, e_min = _schedule_stats(A, E, p.hyper)
            point = EvaluationPoint(samples, steps, ep, score, sc, change, conv,
                                    100.0 * win_expl / max(win_dec, 1), win_td / max(win_samples, 1),
                                    a_mean, a_min, e_mean, e_min, completed)
            curve.append(point)
            if better_evaluation(completed, score, best[4], best[0]):
                best = (score, pi, Q.copy(), samples, completed)
            pi_prev = pi
            win_expl = win_dec = win_samples = 0
            win_td = 0.0
            converged = monitor.converged(conv)
            if on_evaluation is not None:
                if evaluation_tables:
                    on_evaluation(point, q=Q, policy=pi)
                else:
                    on_evaluation(point)
    Q, _, _ = run.tables()
    return TrainResult(task, strategy, int(seed), plant, config, tuple(curve), run.visits(), best[1], best[2],
                       float(best[0]),
                       int(best[3]), Q, greedy_policy(Q), converged, samples, steps, ep,
                       time.perf_counter() - t0, bool(best[4]))
