"""The study: Table 5.3's torque sweep and Table 5.4's four methods, five runs each.

:func:`run_study` trains every run (flat RL for each torque count of the sweep at 400
samples per state-action pair; flat RL, HRL and hybrid HRL at Table 5.4's 10000 episodes),
keeps each run's greedy policy with the best mean over the 200-seed validation set among its
evaluation points and scores it on the 200-seed test set (the F-16 protocol; the final greedy
policy's test score is kept beside it), scores the PD controller on the test set and on
``pd_test_sets`` disjoint sets like it, and returns a :class:`StudyResult` the report
(:mod:`f16rl.experiments.pendulum.report`) turns into tables and figures. A ``logger``
(:class:`f16rl.experiments.pendulum.log.PendulumLog`) receives every training episode and every
test episode (of each run's selected policy, and of PD).
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass

import numpy as np

from f16rl.errors import ConfigError
from f16rl.experiments.pendulum import env as E
from f16rl.experiments.pendulum import learners as L
from f16rl.experiments.pendulum import config as C
from f16rl.experiments.pendulum.config import PendulumConfig

#: stream "table" ids (the SeedSequence spawn key names the table a run belongs to); FIGURE54:
#: the one flat run of Fig. 5.4's many-torque trace
TABLE53, TABLE54, FIGURE54 = 3, 4, 5


@dataclass(frozen=True)
class Job:
    table: int
    method: L.Method
    episodes: int
    run: int

    @property
    def label(self) -> str:
        t = {TABLE53: "table 5.3", TABLE54: "table 5.4"}.get(self.table, "fig. 5.4")
        return f"{t} {self.method.kind} {self.method.n_torques} torques run {self.run}"


def plan(cfg: PendulumConfig, quick: bool = False, runs: int | None = None) -> list[Job]:
    """Every training run of the study, in the order they run."""
    n_runs = int(runs if runs is not None else (cfg.quick_runs if quick else cfg.runs))
    if not 1 <= n_runs <= 100:
        raise ConfigError(f"--runs must be 1 .. 100 (got {n_runs})")
    frac = cfg.quick_episode_fraction if quick else 1.0

    def eps(n: int) -> int:
        return max(1, int(math.ceil(n * frac)))

    jobs = [Job(TABLE53, L.Method("flat", n), eps(cfg.episodes_for(n)), r)
            for n in cfg.sweep_torque_bins for r in range(n_runs)]
    jobs += [Job(TABLE54, L.Method(kind, cfg.torque_bins), eps(cfg.table54_episodes), r)
             for kind in ("flat", "hrl", "hybrid") for r in range(n_runs)]
    jobs.append(Job(FIGURE54, L.Method("flat", cfg.figure_torque_bins), eps(cfg.episodes_for(cfg.figure_torque_bins)),
                    0))
    return jobs


@dataclass(frozen=True, eq=False)
class StudyResult:
    cfg: PendulumConfig
    seed: int
    quick: bool
    runs: int
    jobs: tuple[Job, ...]
    results: tuple[L.TrainedRun, ...]  # one per job, same order
    pd_returns: np.ndarray  # PD's total reward per test seed
    test_seeds: np.ndarray
    test_x0: np.ndarray
    train_seeds: np.ndarray
    seconds: float
    val_seeds: np.ndarray
    pd_set_means: np.ndarray  # PD's mean over each of the pd_test_sets disjoint test-size sets ([0]: the test set)
    pd_set_seeds: np.ndarray  # (sets, test_size) seeds of those sets

    def of(self, table: int, kind: str, n_torques: int) -> list[L.TrainedRun]:
        return [r for j, r in zip(self.jobs, self.results)
                if j.table == table and j.method.kind == kind and j.method.n_torques == n_torques]


class _Progress:
    """One line per finished run on stderr, with the share of all episodes done."""

    def __init__(self, total: int, enabled: bool) -> None:
        self.total, self.done, self.enabled, self.t0 = total, 0, enabled, time.perf_counter()

    def runs(self, job: Job, r: L.TrainedRun) -> None:
        self.done += job.episodes
        if self.enabled:
            pct = 100.0 * self.done / max(self.total, 1)
            print(f"[pendulum] {pct:5.1f} % {job.label}: test score {r.score:8.1f} (final policy "
                  f"{r.final_score:.1f}; selected after {r.selected_episodes} episodes; {job.episodes} episodes, "
                  f"{r.seconds:.2f} s training, "
                  f"{time.perf_counter() - self.t0:.0f} s so far)",
                  file=sys.stderr, flush=True)


def run_study(cfg: PendulumConfig, seed: int = 0, *, quick: bool = False, runs: int | None = None,
              logger=None, progress: bool = True) -> StudyResult:
    """Run the whole study (module docstring); deterministic in ``seed``. Within
    config.check_plan's limits: the Python API is bounded like the command line."""
    C.check_plan(cfg, "the pendulum config", quick, runs)
    t0 = time.perf_counter()
    jobs = plan(cfg, quick, runs)
    (train_seeds, pool_x0), (test_seeds, test_x0) = E.study_sets(cfg)
    val_seeds, val_x0 = E.validation_set(cfg)
    pd = L.pd_returns(cfg, test_x0)
    set_seeds, set_x0 = E.pd_test_sets(cfg)
    pd_sets = np.array([L.pd_returns(cfg, x).mean() for x in set_x0])
    if logger is not None:
        logger.test_set("pd", -1, None, test_seeds, test_x0, pd, None)
    prog = _Progress(sum(j.episodes for j in jobs), progress)
    results = []
    for j in jobs:
        key = L.stream_key(seed, j.table, j.method, j.run)
        on_chunk = None
        if logger is not None:
            on_chunk = logger.training_run(j, key, train_seeds)
        r = L.train(cfg, j.method, j.episodes, key, pool_x0, test_x0, val_x0=val_x0, run=j.run, on_chunk=on_chunk)
        if logger is not None:
            logger.test_set(j.method.kind, j.run, j, test_seeds, test_x0, r.test_returns, r.policy)
        results.append(r)
        prog.runs(j, r)
    return StudyResult(cfg, int(seed), quick, len({j.run for j in jobs}), tuple(jobs), tuple(results), pd,
                       test_seeds, test_x0, train_seeds, time.perf_counter() - t0, val_seeds, pd_sets, set_seeds)
