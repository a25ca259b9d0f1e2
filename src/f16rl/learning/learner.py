"""The one learner: tables, schedules, random stream, episode and evaluation loop.

A :class:`Learner` learns one task (an HRL layer over frozen lower layers, or the flat
task) of one :class:`~f16rl.learning.problem.Problem`. It owns

* its tables (Q, visits, the Eq. 9 alpha / epsilon schedules), started empty or from given
  Q-tables and schedules;
* its random stream: the run seed's key and an episode counter (episode k of a learner
  always draws ``kernels.episode_key(key, k)``, whatever ran before);
* the way its episodes are flown: the compiled kernels on the problem's linear model, or
  the plain-Python loop (:mod:`f16rl.learning.plain_loop`) around any
  :class:`~f16rl.plants.base.Plant` (JSBSim) - the same step order, update and counting;
* the evaluation of its greedy policy on the four evaluation signals (Eq. 10).

:meth:`LearningLoop.learn` (every learner's) is the training loop: episodes in kernel batches until an evaluation
is due (every ``eval_every`` samples, at the first episode boundary after it), then an
evaluation point (Eq. 10 score, Eq. 11 policy change, the 98 % convergence of
``monitor``), the best policy kept by ``rule``. :func:`f16rl.learning.trainer.train` runs it
once from empty tables; ``f16rl adapt`` starts learners from trained Q-tables, moves them
to a changed aircraft with :meth:`Learner.retarget` and runs them in turns.

A *sample* is one agent update: one 10 ms step for Q(lambda) (FRL, HRL), one completed
option for HRL+options (Eq. 5), as in the paper's sample counts.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Callable

import numpy as np

from f16rl.errors import ConfigError
from f16rl.learning import kernels as K
from f16rl.learning import signals
from f16rl.learning.plain_loop import PlantStepper, eval_episode, make_agent, run_episode
from f16rl.plants.registry import Stepping
from f16rl.learning.problem import Problem, greedy_policy, new_tables, new_traces, run_key
from f16rl.learning.scoring import ConvergenceMonitor, policy_change, signal_score

#: episodes one logged kernel call keeps at most (its buffers hold this many episodes)
LOGGED_BATCH_EPISODES = 64
#: "no limit" for a kernel's episode count
_UNLIMITED = 1 << 62


@dataclass(frozen=True)
class TrainingEpisode:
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


@dataclass(frozen=True, eq=False)
class EpisodeBatch:
    """Consecutive training episodes ``first_episode ..`` as one kernel call left them, for a
    logger: per episode i its step count, termination, samples, return and the stage's
    sample counter after it, reference amplitudes ``ref_amps[i]`` and action indices
    ``actions[i, :, :steps[i]]`` (levels bottom first, as TrainingEpisode). The arrays are the
    learner's reused buffers: valid during the callback only (copy to keep)."""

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

    def episode(self, i: int) -> TrainingEpisode:
        """Episode i of the batch as a TrainingEpisode (arrays copied)."""
        n = int(self.steps[i])
        return TrainingEpisode(self.first_episode + i, self.seed, self.ref_amps[i].copy(), self.hold_steps,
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
    convergence: float  # 0..1 (nan: no convergence monitor)
    exploration_pct: float  # share of exploratory decisions since the last evaluation
    td_error_mean: float  # mean |TD error| since the last evaluation
    alpha_mean: float
    alpha_min: float
    eps_mean: float
    eps_min: float
    #: the greedy policy flew all four signals without leaving the envelope (None: not
    #: recorded, e.g. points made outside the learner)
    completed: bool | None = None


@dataclass(frozen=True, eq=False)
class BestPolicy:
    """The policy a learning run keeps (and where it was found)."""

    score: float
    policy: np.ndarray
    q: np.ndarray | None  # its Q-table (None: an incumbent given without one)
    samples: int
    completed: bool


@dataclass(frozen=True, eq=False)
class LearningRun:
    """What one :meth:`Learner.learn` call did."""

    curve: tuple[EvaluationPoint, ...]
    best: BestPolicy
    converged: bool
    samples: int
    steps: int
    episodes: int


def better_evaluation(completed: bool, score: float, best_completed: bool, best_score: float) -> bool:
    """Best-policy rule: a policy that flies all four evaluation signals inside the envelope
    beats every one that leaves it; between equals the higher Eq. 10 score wins. (Eq. 10
    alone would not do: it is unbounded below, so a policy that flies the whole signal
    more than one domain off scores below one that crashes early.)"""
    if completed != best_completed:
        return completed
    return score > best_score


def completed_first(point: EvaluationPoint, best: BestPolicy) -> bool:
    """The training rule (:func:`better_evaluation`) as a :meth:`Learner.learn` rule."""
    return better_evaluation(bool(point.completed), point.score, best.completed, best.score)


def higher_score(point: EvaluationPoint, best: BestPolicy) -> bool:
    """Keep the higher Eq. 10 score (online learning's rule: the deployed policy is the incumbent)."""
    return point.score > best.score


# -- evaluation of a greedy policy on the four signals --------------------------------

class _CachedEvaluation:
    """The scores of the last policy kept: an evaluation is deterministic, so an unchanged
    greedy policy (common near convergence) has the same scores without flying it again.
    Subclasses fly the four signals in ``_fly``."""

    _last: tuple[np.ndarray, tuple] | None = None

    def scores(self, policy: np.ndarray) -> tuple[float, ...]:
        return self.evaluate(policy)[0]

    def evaluate(self, policy: np.ndarray) -> tuple[tuple[float, ...], tuple[int, ...]]:
        """(Eq. 10 score, termination code per signal; 0 = flown to the end)."""
        policy = np.asarray(policy, dtype=np.int64)
        if self._last is not None and np.array_equal(self._last[0], policy):
            return self._last[1]
        res = self._fly(policy)
        self._last = (policy.copy(), res)
        return res

    def _fly(self, policy: np.ndarray) -> tuple[tuple[float, ...], tuple[int, ...]]:
        raise NotImplementedError


#: the evaluation signals per (domain, time-scale), built once per process (read-only)
_EVALUATION_REFS: dict[tuple[float, float], tuple[np.ndarray, ...]] = {}


def _evaluation_refs(domain: float, timescale_s: float) -> tuple[np.ndarray, ...]:
    key = (float(domain), float(timescale_s))
    refs = _EVALUATION_REFS.get(key)
    if refs is None:
        refs = tuple(signals.evaluation_set(domain, timescale_s).values())
        for r in refs:
            r.setflags(write=False)
        _EVALUATION_REFS[key] = refs
    return refs


class KernelEvaluator(_CachedEvaluation):
    """Greedy flights in the compiled kernel on the problem's linear model; the signals
    and buffers are built once per learner, the four signals flown in one kernel call.

    A signal is flown again only if the policy changed in a state its last flight read: a
    flight is deterministic and reads the policy only at the top level's decisions, so a
    policy that agrees with the one last flown on every state that flight read flies it
    the same way (same Eq. 10 score, termination and action indices). Near convergence
    the greedy policy changes in a few states, often ones a signal never visits."""

    def __init__(self, problem: Problem) -> None:
        self.p = problem
        self.refs = list(_evaluation_refs(problem.ref_domain, problem.timescale_s))
        n, width = len(self.refs), max(r.size for r in self.refs)
        self._refs = np.zeros((n, width))
        for i, r in enumerate(self.refs):
            self._refs[i, : r.size] = r
        self._n_steps = np.array([r.size - 1 for r in self.refs], dtype=np.int64)
        self._outs = np.zeros((n, problem.n_levels, width - 1), dtype=np.uint8)
        self.outs = [self._outs[i, :, : r.size - 1] for i, r in enumerate(self.refs)]
        # read[i, s]: the last flight of signal i read the policy of state s; flown[i]: the
        # policy it flew (its read row all True until it flew)
        self._read = np.ones((n, max(K.MAX_BINS, problem.n_states)), dtype=np.bool_)
        self._flown = np.full((n, problem.n_states), -1, dtype=np.int64)
        self._res_int = np.zeros((n, 2), dtype=np.int64)
        self._res_err = np.zeros(n)
        # the learning level's row is overwritten with the policy under evaluation
        self.levels = problem.levels._replace(policy=problem.levels.policy.copy())
        self._no_flat = np.zeros(1, dtype=np.int64)

    def fly(self, policy: np.ndarray, ref: np.ndarray, out_actions: np.ndarray) -> K.EvalResult:
        """One greedy flight of ``policy`` (the learning level's, over the frozen lower
        levels) on reference ``ref``; every level's action indices go to ``out_actions``."""
        p = self.p
        return K.EvalResult(*K.eval_episode(p.plant, self.levels, p.classical, p.flat, p.spec, self._place(policy),
                                            ref, out_actions))

    def _place(self, policy: np.ndarray) -> np.ndarray:
        """Put ``policy`` where the kernels read it: the flat table argument (returned) for the
        flat agent, the learning level's row of the level policies otherwise (the flat argument
        then unused)."""
        p = self.p
        if p.kind == 3:
            return policy
        self.levels.policy[p.kind, : p.n_states] = policy
        return self._no_flat

    def record(self, policy: np.ndarray, ref: np.ndarray, out_actions: np.ndarray, rec: np.ndarray,
               rec_i: np.ndarray) -> K.EvalResult:
        """:meth:`fly` with the flight's internals written to ``rec`` and ``rec_i``
        (kernels.record_flight: the states, thrust and every level's command and bin)."""
        p = self.p
        return K.EvalResult(*K.record_flight(p.plant, self.levels, p.classical, p.flat, p.kind, p.options, p.hybrid,
                                             p.act_vals, self._place(policy), ref, out_actions, rec, rec_i))

    def _fly(self, policy: np.ndarray) -> tuple[tuple[float, ...], tuple[int, ...]]:
        p = self.p
        # a signal whose last flight read no state where the policy changed flies as last
        # time: its results stand
        fly = (self._read[:, : p.n_states] & (self._flown != policy)).any(axis=1)
        if fly.any():
            K.eval_flights(p.plant, self.levels, p.classical, p.flat, p.spec, self._place(policy), self._refs,
                           np.where(fly, self._n_steps, -1), self._outs, self._read, self._res_int, self._res_err)
            self._flown[fly] = policy
        out, terms = [], []
        for i, ref in enumerate(self.refs):
            out.append(signal_score(float(self._res_err[i]), int(self._res_int[i, 0]), ref.size - 1, p.ref_domain))
            terms.append(int(self._res_int[i, 1]))
        return tuple(out), tuple(terms)


class PlantEvaluator(_CachedEvaluation):
    """Greedy flights on a plant (JSBSim): compiled one step at a time
    (:mod:`f16rl.learning.stepped`) when the plant allows it and ``compiled``, else by the
    plain-Python loop (same flights, bit for bit).

    Compiled, a signal is flown again only if the policy changed in a state where its last
    flight's top level was (``SteppedAgent.read``), as :class:`KernelEvaluator` does: a flight
    from the plant's reset (a re-trim) is deterministic and reads the policy only there. The
    upper layers' signals are long (10x the time-scale: 4 x 19 140 steps for h-gamma every
    12 000 samples), so on JSBSim they were most of a training run's plant steps."""

    #: False: every changed policy flies all four signals (benchmarks/bench_jsbsim_evaluations.py)
    reuse_flights = True

    def __init__(self, p: Problem, stepper: PlantStepper, compiled: bool = True) -> None:
        self.p, self.stepper = p, stepper
        refs = list(signals.evaluation_set(p.ref_domain, p.timescale_s).values())
        self.refs = [r.tolist() for r in refs]
        self._arrays = refs
        self._fast = None
        # per signal: (the policy last flown, the states its flight read, (steps, term, err))
        self._flown: list[tuple[np.ndarray, np.ndarray, tuple[int, int, float]] | None] = [None] * len(refs)
        self.flights = 0  # signals flown (the rest were the same flight as the last)
        if path_for(stepper, plain=not compiled) is Stepping.FRAME:
            from f16rl.learning import stepped

            self._fast = stepped.SteppedAgent(p, max_ref_steps=max(r.size for r in refs))

    def _fly(self, policy: np.ndarray) -> tuple[tuple[float, ...], tuple[int, ...]]:
        p = self.p
        lv_pol = p.levels.policy.copy()
        fl_pol = [0]
        if p.kind == 3:
            fl_pol = policy.tolist()
        else:
            lv_pol[p.kind, : p.n_states] = policy
        lv = lv_pol.tolist()
        out, terms = [], []
        for i, (ref, ref_arr) in enumerate(zip(self.refs, self._arrays)):
            last = self._flown[i] if self.reuse_flights else None
            if last is not None and np.array_equal(policy[last[1]], last[0][last[1]]):
                steps, term, err = last[2]
            elif self._fast is not None:
                steps, term, err = self._fast.eval_episode(self.stepper.plant, lv_pol, np.asarray(policy), ref_arr)
                self._flown[i] = (policy.copy(), self._fast.read != 0, (steps, term, err))
                self.flights += 1
            else:
                steps, term, err = eval_episode(p, lv, fl_pol, ref, self.stepper)
                self.flights += 1
            out.append(signal_score(err, steps, len(ref) - 1, p.ref_domain))
            terms.append(int(term))
        return tuple(out), tuple(terms)


def path_for(stepper: PlantStepper | None, plain: bool = False) -> Stepping:
    """How a learner flies episodes around ``stepper``, by its declared stepping (never by the
    plant's attributes): no plant, the kernels on the problem's linear model; a plant declared
    "frame" (JSBSim), the agent compiled per frame (learning.stepped, imported only then: it
    loads JSBSim); anything else, or ``plain``, the plain-Python loop."""
    if stepper is None:
        return Stepping.KERNEL
    if plain:
        return Stepping.PYTHON
    return Stepping(stepper.stepping)


def evaluator(problem: Problem, plant=None, compiled: bool = True) -> _CachedEvaluation:
    """The evaluator of ``problem``: compiled on its linear model, or flown on ``plant``
    (a :class:`~f16rl.plants.base.Plant` or a PlantStepper around one; ``compiled`` False:
    by the plain-Python loop)."""
    if plant is None:
        return KernelEvaluator(problem)
    return PlantEvaluator(problem, plant if isinstance(plant, PlantStepper) else PlantStepper(plant), compiled)


def _schedule_stats(A: np.ndarray, E: np.ndarray, hy: np.ndarray,
                    scratch: dict | None = None) -> tuple[float, float, float, float]:
    """Mean and minimum of the floored Eq. 9 alpha(s,a) and epsilon(s) tables. ``scratch``
    keeps the floored copies' buffers between calls (a trainer takes these at every
    evaluation; a fresh 19 MB temporary for FRL97711's table each time cost more than the
    sums); the values and numpy's reductions over them are the same either way."""
    scratch = {} if scratch is None else scratch
    out = []
    for name, table, floor in (("alpha", A, hy[K.HY_ALPHA_MIN]), ("eps", E, hy[K.HY_EPS_MIN])):
        buf = scratch.get(name)
        if buf is None or buf.shape != table.shape:
            buf = scratch[name] = np.empty(table.shape)
        np.maximum(table, floor, out=buf)
        out += [float(buf.mean()), float(buf.min())]
    return out[0], out[1], out[2], out[3]


class _GreedyPolicy:
    """Eq. 3's greedy policy of a learner's tables, kept between evaluations: each update
    recomputes only the rows whose state visits moved (kernels.greedy_masked_moved, exact),
    and returns a new array (the caller keeps the old one)."""

    def __init__(self, tables: K.Tables) -> None:
        self.policy = greedy_policy(tables.Q)
        self._seen = np.array(tables.Vs, dtype=np.float64)

    def update(self, tables: K.Tables) -> np.ndarray:
        pi = self.policy.copy()
        K.greedy_masked_moved(np.ascontiguousarray(tables.Q, dtype=np.float64),
                              np.ascontiguousarray(tables.Vs, dtype=np.float64), self._seen, pi)
        self.policy = pi
        return pi


class ValueDifferenceExploration:
    """Tokic (2010) value-difference based exploration (VDBE; the thesis's recommendation for a
    learner that must explore again when the world changes), kept between a learner's batches
    (:func:`f16rl.learning.kernels.vdbe_update`: a state's epsilon rises when its Q-values move
    and decays where they settle). The learner's own Eq. 9 epsilon decay should be off under it
    (lambda_epsilon = 0, :func:`f16rl.experiments.adapt.online` does so), or both would act.

    ``sigma``: Tokic's inverse sensitivity, in the unit of the values (the layer's reward: its
    tracking error); ``delta``: the weight of one update (Tokic: 1 / number of actions, the
    default). The window form: at the end of each evaluation window (every ``every`` samples of
    :meth:`LearningLoop.learn`), every visit of the window gets the window's mean value
    difference. A per-visit update would change the kernels' arithmetic, and a per-batch one
    would depend on how episodes are batched (logged or not, compiled or plain-Python); the
    windows end at the same sample on every path."""

    def __init__(self, sigma: float, delta: float | None = None) -> None:
        if not sigma > 0.0:
            raise ConfigError(f"the value-difference exploration's sigma must be > 0 (got {sigma})")
        if delta is not None and not 0.0 < delta <= 1.0:
            raise ConfigError(f"the value-difference exploration's delta must be in (0, 1] (got {delta})")
        self.sigma, self.delta = float(sigma), delta
        self._q: np.ndarray | None = None
        self._n: np.ndarray | None = None

    def start(self, tables: K.Tables) -> None:
        self._q = np.array(tables.Q, dtype=np.float64)
        self._n = np.asarray(tables.N, dtype=np.int64).sum(axis=1)

    def after_window(self, learner: "Learner") -> int:
        """Update the learner's epsilon table from its last window (returns the states updated)."""
        t = learner.tables()
        if self._q is None or self._q.shape != t.Q.shape:
            self.start(t)
            return 0
        E = np.array(t.E, dtype=np.float64)
        delta = self.delta if self.delta is not None else 1.0 / t.Q.shape[1]
        moved = K.vdbe_update(np.ascontiguousarray(t.Q, dtype=np.float64), self._q,
                              np.ascontiguousarray(t.N, dtype=np.int64), self._n, E, self.sigma, delta)
        if moved:
            learner.write_epsilon(E)
        return int(moved)


# -- the learner -----------------------------------------------------------------------

class LearningLoop(ABC):
    """The training loop every tabular learner of the package runs (:meth:`learn`), over what
    a learner provides: its episodes in batches (:meth:`run_batch`), the evaluation of a
    greedy policy (:meth:`evaluate`), its tables (:meth:`tables`) and hyper-parameters
    (:attr:`hyper`, the kernels' HY_* layout). The F-16's :class:`Learner` and the pendulum's
    learner (f16rl.experiments.pendulum.learners) are the two; each calls this constructor."""

    def __init__(self, seed: int, key: np.uint64) -> None:
        self.seed = int(seed)
        self.key = np.uint64(key)
        self.episodes = 0  # the stream's episode counter

    @abstractmethod
    def run_batch(self, samples: int, last_eval: int, every: int, cap: int, td0: float = 0.0,
                  logged: bool = False, sample_offset: int = 0, max_episodes: int | None = None):
        """Episodes until an evaluation is due: (K.BatchResult, the batch for a logger or None)."""

    @abstractmethod
    def evaluate(self, policy: np.ndarray) -> tuple[tuple[float, ...], tuple[int, ...]]:
        """(score per evaluation flight, termination code per flight; 0 = flown to the end)."""

    @abstractmethod
    def tables(self) -> K.Tables:
        """The learner's tables (Q, visits, alpha and epsilon schedules)."""

    @property
    @abstractmethod
    def hyper(self) -> np.ndarray:
        """The hyper-parameters in the kernels' HY_* layout (the schedule floors the loop reports)."""

    @property
    def q(self) -> np.ndarray:
        return self.tables().Q

    def learn(self, budget: int, every: int, *, monitor: ConvergenceMonitor | None = None,
              rule: Callable[[EvaluationPoint, BestPolicy], bool] = completed_first,
              incumbent: BestPolicy | None = None, previous_policy: np.ndarray | None = None,
              sample_offset: int = 0, on_episodes: Callable[[EpisodeBatch], None] | None = None,
              on_evaluation: Callable | None = None, evaluation_tables: bool = False,
              exploration: "ValueDifferenceExploration | None" = None) -> LearningRun:
        """Learn for ``budget`` samples (or until ``monitor`` says converged), evaluating the
        greedy policy every ``every`` samples and at the end. The best policy starts as
        ``incumbent`` (default: the current greedy policy at -inf) and is replaced when
        ``rule(point, best)`` says so; Eq. 11 compares each policy with the one evaluated
        before it (first: ``previous_policy``, default the current greedy policy).
        Evaluation points count samples from ``sample_offset``. Callbacks: ``on_episodes``
        with every kernel call's episodes; ``on_evaluation(point)``, or with
        ``evaluation_tables`` ``on_evaluation(point, q=Q, policy=pi)`` (Q live: copy to keep).
        ``exploration``: a :class:`ValueDifferenceExploration` updated at the end of every
        evaluation window, before the evaluation (None: the tables' Eq. 9 epsilon alone)."""
        q = self.q
        start = self.tables()  # (a copy on the plain-Python and stepped paths: taken once)
        greedy = _GreedyPolicy(start)
        scratch: dict = {}
        if exploration is not None:
            exploration.start(start)
        pi_prev = greedy.policy.copy() if previous_policy is None else np.asarray(previous_policy)
        best = incumbent or BestPolicy(-np.inf, greedy.policy.copy(), q.copy(), 0, False)
        curve: list[EvaluationPoint] = []
        samples = steps = episodes = last_eval = 0
        win_expl = win_dec = win_samples = 0
        win_td = 0.0
        converged = False
        logged = on_episodes is not None
        while samples < budget and not converged:
            res, batch = self.run_batch(samples, last_eval, every, budget, win_td, logged, sample_offset)
            episodes += res.episodes
            samples += res.samples
            steps += res.steps
            win_expl += res.explorations
            win_dec += res.decisions
            win_td = res.td_abs
            win_samples += res.samples
            if batch is not None:
                on_episodes(batch)
            if samples - last_eval >= every or samples >= budget:
                last_eval = samples
                if exploration is not None:  # at the evaluation windows' ends: the same on every path
                    exploration.after_window(self)
                tables = self.tables()
                pi = greedy.update(tables)
                sc, terms = self.evaluate(pi)
                change = policy_change(pi, pi_prev)
                conv = monitor.update(change) if monitor is not None else float("nan")
                a_mean, a_min, e_mean, e_min = _schedule_stats(tables.A, tables.E, self.hyper, scratch)
                point = EvaluationPoint(sample_offset + samples, steps, self.episodes, float(np.mean(sc)), sc, change,
                                        conv, 100.0 * win_expl / max(win_dec, 1), win_td / max(win_samples, 1),
                                        a_mean, a_min, e_mean, e_min, not any(terms))
                curve.append(point)
                if rule(point, best):
                    best = BestPolicy(point.score, pi, tables.Q.copy(), samples, bool(point.completed))
                pi_prev = pi
                win_expl = win_dec = win_samples = 0
                win_td = 0.0
                converged = monitor is not None and monitor.converged(conv)
                if on_evaluation is not None:
                    if evaluation_tables:
                        on_evaluation(point, q=tables.Q, policy=pi)
                    else:
                        on_evaluation(point)
        return LearningRun(tuple(curve), best, converged, samples, steps, episodes)


class Learner(LearningLoop):
    """One tabular learner (module docstring). ``plant`` None: the compiled kernels on the
    problem's linear model; a :class:`~f16rl.plants.base.Plant`: the agent compiled one step
    at a time around it (:mod:`f16rl.learning.stepped`, JSBSim), or with ``plain`` (or a
    plant it cannot step) the plain-Python loop - the same episodes bit for bit. ``q0`` /
    ``restart`` = (alpha, epsilon): start from these Q-values and Eq. 9 schedule values
    instead of empty tables at the config's alpha0 / epsilon0."""

    def __init__(self, problem: Problem, seed: int, *, plant=None, q0: np.ndarray | None = None,
                 restart: tuple[float, float] | None = None, plain: bool = False) -> None:
        super().__init__(seed, run_key(int(seed)))
        self.plain = bool(plain)
        self._tables = new_tables(problem, q0, restart)
        self._agent = None
        self._problem: Problem = problem
        self.retarget(problem, plant)

    # -- where it learns ---------------------------------------------------------------
    def retarget(self, problem: Problem, plant=None) -> None:
        """Learn ``problem`` (new lower policies, a changed linear model) on ``plant`` from
        now on, keeping the tables, schedules and random stream."""
        if (problem.n_states, problem.n_actions) != self._problem_shape():
            raise ConfigError(f"{problem.task}: the problem has {problem.n_states} states x {problem.n_actions} "
                              f"actions, the learner's tables {self._problem_shape()}")
        tables = self.tables()
        self._problem = problem
        self.stepper = None if plant is None else (plant if isinstance(plant, PlantStepper) else PlantStepper(plant))
        self.path = path_for(self.stepper, self.plain)
        if self.path is Stepping.KERNEL:
            self._tables, self._agent = tables, None
            self._traces = new_traces(problem)
            self._buffers: dict[int, K.EpisodeBuffers] = {}
        elif self.path is Stepping.FRAME:
            from f16rl.learning import stepped

            self._agent = stepped.SteppedAgent(problem, tables)
        else:
            self._agent = make_agent(problem, tables)
        self._evaluator = evaluator(problem, self.stepper, compiled=not self.plain)

    def _problem_shape(self) -> tuple[int, int]:
        return self._tables.Q.shape if self._agent is None else (len(self._agent.Q), self._agent.n_actions)

    @property
    def problem(self) -> Problem:
        return self._problem

    @property
    def hyper(self) -> np.ndarray:
        return self._problem.hyper

    @property
    def compiled(self) -> bool:
        return self.stepper is None

    # -- its tables ----------------------------------------------------------------------
    def tables(self) -> K.Tables:
        """The tables (live arrays on the compiled path, copies on the plain-Python path)."""
        return self._tables if self._agent is None else self._agent.tables()

    @property
    def q(self) -> np.ndarray:
        return self._tables.Q if self._agent is None else np.array(self._agent.Q)

    def greedy_policy(self) -> np.ndarray:
        return greedy_policy(self.q)

    def write_epsilon(self, E: np.ndarray) -> None:
        """Set the Eq. 9 epsilon table (before its floor) on whichever path learns."""
        E = np.asarray(E, dtype=np.float64)
        if self._agent is None:
            self._tables.E[:] = E
        elif self.path is Stepping.FRAME:
            self._agent.set_epsilon(E)
        else:
            self._agent.E[:] = E.tolist()

    def evaluate(self, policy: np.ndarray) -> tuple[tuple[float, ...], tuple[int, ...]]:
        """(Eq. 10 score, termination code) per evaluation signal of ``policy`` here."""
        return self._evaluator.evaluate(policy)

    # -- episodes ------------------------------------------------------------------------
    def _episode_buffers(self, k: int) -> K.EpisodeBuffers:
        b = self._buffers.get(k)
        if b is None:
            p = self._problem
            b = self._buffers[k] = K.EpisodeBuffers(np.zeros((k, p.n_segments)),
                                                    np.zeros((k, p.n_levels, p.n_steps), dtype=np.uint8),
                                                    np.zeros((k, 3), dtype=np.int64), np.zeros(k))
        return b

    def run_batch(self, samples: int, last_eval: int, every: int, cap: int, td0: float = 0.0,
                  logged: bool = False, sample_offset: int = 0,
                  max_episodes: int | None = None) -> tuple[K.BatchResult, EpisodeBatch | None]:
        """Episodes from the learner's episode counter on, until an evaluation is due
        (``samples - last_eval >= every``) or ``samples >= cap``: one kernel call (at most
        LOGGED_BATCH_EPISODES episodes when ``logged``, at most ``max_episodes``), or one
        plain-Python episode. The
        batch (for a logger; None when not ``logged``) counts ``total_samples`` from
        ``sample_offset + samples``. ``td_abs`` of the result continues from ``td0``."""
        p = self._problem
        if self._agent is None:
            k, max_ep = (LOGGED_BATCH_EPISODES, LOGGED_BATCH_EPISODES) if logged else (1, _UNLIMITED)
            if max_episodes is not None:
                max_ep = min(max_ep, int(max_episodes))
            out = self._episode_buffers(k)
            limits = K.BatchLimits(self.key, self.episodes, samples, last_eval, every, cap, max_ep)
            res = K.BatchResult(*K.train_batch(p.plant, p.levels, p.classical, p.flat, p.spec, self._tables,
                                               self._traces, limits, out, td0))
            batch = None
            if logged:
                n = res.episodes
                ns = out.stats[:n, 2]
                batch = EpisodeBatch(self.episodes, self.seed, p.hold_steps, out.stats[:n, 0], out.stats[:n, 1], ns,
                                     sample_offset + samples + np.cumsum(ns), out.returns[:n], out.amps[:n],
                                     out.actions[:n])
        else:
            inp = p.episode_inputs(self.seed, self.episodes)
            st: dict = {}
            if self.path is Stepping.FRAME:  # a stepped.SteppedAgent
                from f16rl.learning import stepped

                n, term, ns, acts = stepped.run_episode(p, self._agent, inp, self.stepper.plant, stats=st)
            else:
                n, term, ns, acts = run_episode(p, self._agent, inp, plant=self.stepper, stats=st)
            ndec = ns if not p.options else max(ns, 1)
            res = K.BatchResult(1, ns, n, st["explorations"], ndec, td0 + st["td_abs"], n, term, ns,
                                st["episode_return"])
            batch = None
            if logged:
                batch = EpisodeBatch(self.episodes, self.seed, p.hold_steps, np.array([n]), np.array([int(term)]),
                                     np.array([ns]), np.array([sample_offset + samples + ns]),
                                     np.array([float(st["episode_return"])]),
                                     np.asarray(inp.ref_amps, dtype=np.float64)[None],
                                     np.array(acts, dtype=np.uint8)[None, :, :n])
        self.episodes += res.episodes
        return res, batch
