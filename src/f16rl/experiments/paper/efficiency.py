"""Samples to a score: the thesis's question measured (issue 21 item 1).

The 98 % rule says when a run's greedy policy stopped changing on the training signals, not how
much experience a strategy needs to fly well. This module measures that on the held-out tasks
(data/heldout_tasks.toml, never used to choose a setting):

- **Along training.** Every run of a strategy's top layer (h_gamma; a flat agent's one layer)
  flies the held-out tasks with its *best policy so far* (the one the protocol would deploy if
  the run stopped there: best by the training signals' evaluation, learning.learner's
  better_evaluation) at the first evaluation point at or after each value of :data:`GRID_STEPS`
  plant steps of the run, and at its end (:class:`HeldoutTracker`; the rows go into the stage
  record, ``heldout_curve``). The held-out score never chooses anything: it is only measured.
- **The controller's cost.** A controller is the best of N runs of every layer, so its cost at a
  grid value g is every lower-layer run's whole cost (each was needed to pick the layer below)
  plus each top-layer run's cost up to g (:func:`controller_curve`); the controller at g is the
  top run whose best policy so far has the best training-signal evaluation, scored by its
  held-out score. Costs are stated in plant steps (100 Hz) and in decisions (the agent's samples,
  the thesis's count).
- **Samples to a score.** The first cost at which the controller's held-out score reaches each
  threshold of data/verdicts.toml (``[samples_to_score] thresholds``, fixed with their reasons
  before any curve was measured); a controller that never reaches it is *censored* at its whole
  cost (:func:`samples_to_score`). Over seeds: the Kaplan-Meier median, or "not reached by B"
  (:func:`km_median`). The statistics are common.verdicts' (samples_to_threshold, km_median:
  scipy.stats.ecdf on CensoredData).

The lower layers are not scored on the held-out tasks along their own training: a q - delta_e
policy alone flies no altitude task; their cost enters every point of the curve.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from f16rl.experiments.common.tables import md_table
from f16rl.hierarchy import Strategy
from f16rl.learning.learner import better_evaluation

#: plant steps of a run at which its best policy so far flies the held-out tasks: a 1-2-5
#: series from 1e4 to 1e10 (fixed before any curve was measured; a 1.5 M-step run gets 7 points
#: and its end, the protocol's longest, FRL25 at 119.9 M samples, 21). Several values that fall
#: within one evaluation interval (12 000 decisions; an options layer's are ~10 plant steps each)
#: share that evaluation's row.
GRID_STEPS: tuple[int, ...] = tuple(m * 10 ** e for e in range(4, 10) for m in (1, 2, 5)) + (10 ** 10,)


def is_curve_stage(strategy: str, task: str) -> bool:
    """Whether a stage flies the held-out tasks along its training: its strategy's top layer."""
    return task == Strategy(strategy).tasks[-1]


class HeldoutTracker:
    """Collects one top-layer run's held-out rows. ``fly(policy) -> (score, completed)``
    flies the held-out tasks with the run's policy as its top layer (the lower layers fixed);
    its result is cached per policy (a flight is deterministic). Feed :meth:`on_evaluation`
    every evaluation point with its greedy policy, then :meth:`finish` with the run's end."""

    def __init__(self, fly: Callable[[np.ndarray], tuple[float, bool]]):
        self._fly = fly
        self.rows: list[dict] = []
        self._best: tuple[float, bool, np.ndarray] | None = None
        self._next = 0
        self._cached: tuple[np.ndarray, tuple[float, bool]] | None = None
        self.flights = 0  # held-out flights flown (each: every held-out task once)

    def _flown(self, policy: np.ndarray) -> tuple[float, bool]:
        if self._cached is None or not np.array_equal(self._cached[0], policy):
            self._cached = (np.array(policy, copy=True), self._fly(policy))
            self.flights += 1
        return self._cached[1]

    def on_evaluation(self, point, policy) -> None:
        completed = bool(point.completed)
        if self._best is None or better_evaluation(completed, point.score, self._best[1], self._best[0]):
            self._best = (float(point.score), completed, np.array(policy, copy=True))
        grid = None
        while self._next < len(GRID_STEPS) and point.steps >= GRID_STEPS[self._next]:
            grid = GRID_STEPS[self._next]
            self._next += 1
        if grid is not None:
            self._row(grid, int(point.steps), int(point.samples), *self._best)

    def finish(self, steps: int, samples: int, best_score: float, best_completed: bool, best_policy) -> list[dict]:
        """The end row (the run's best policy, what the protocol keeps) and every row."""
        self._row(None, int(steps), int(samples), float(best_score), bool(best_completed), np.asarray(best_policy))
        return self.rows

    def _row(self, grid, steps, samples, tuning, completed, policy) -> None:
        score, flew_all = self._flown(policy)
        self.rows.append({"grid_steps": grid, "steps": steps, "samples": samples, "tuning_score": tuning,
                          "tuning_completed": completed, "heldout_score": score, "heldout_completed": flew_all})


def check_rows(rows) -> tuple[dict, ...]:
    """A stage record's ``heldout_curve`` (ValueError/TypeError if it is not one)."""
    if not isinstance(rows, list):
        raise TypeError("heldout_curve must be a list")
    for r in rows:
        if not isinstance(r, dict):
            raise TypeError("heldout_curve rows must be objects")
        for k in ("steps", "samples"):
            if isinstance(r[k], bool) or not isinstance(r[k], int) or r[k] < 0:
                raise ValueError(f"heldout_curve {k} {str(r[k])[:40]!r} is not a count")
        for k in ("tuning_score", "heldout_score"):
            if isinstance(r[k], bool) or not isinstance(r[k], (int, float)) or math.isnan(r[k]):
                raise ValueError(f"heldout_curve {k} {str(r[k])[:40]!r} is not a number")
    if rows and rows[-1]["grid_steps"] is not None:
        raise ValueError("heldout_curve must end with the run's end row")
    return tuple(rows)


@dataclass(frozen=True)
class CurvePoint:
    """The controller of one strategy at one grid value: its whole cost so far and its score."""

    grid_steps: int | None  # None: every run at its end (the protocol's controller)
    steps: int  # plant steps of every run it needed
    decisions: int  # the agents' samples (the thesis's count)
    heldout_score: float
    run: int  # the top-layer run it flies


def controller_curve(stages: Sequence, strategy: str) -> list[CurvePoint]:
    """The held-out score of ``strategy``'s controller against its whole cost (module
    docstring), from a run's StageResults; [] if its top-layer runs have no held-out rows
    (stages trained before they were recorded)."""
    tasks = Strategy(strategy).tasks
    mine = [s for s in stages if s.strategy == strategy]
    top = sorted((s for s in mine if s.task == tasks[-1]), key=lambda s: s.run)
    if not top or not all(s.heldout_curve for s in top):
        return []
    lower = [s for s in mine if s.task in tasks[:-1]]
    base_steps = sum(int(s.steps) for s in lower)
    base_decisions = sum(int(s.samples) for s in lower)
    grids = sorted({r["grid_steps"] for s in top for r in s.heldout_curve if r["grid_steps"] is not None})
    out: list[CurvePoint] = []

    def point(grid, rows) -> CurvePoint:
        pick = 0
        for i, r in enumerate(rows[1:], start=1):
            b = rows[pick]
            if better_evaluation(bool(r["tuning_completed"]), r["tuning_score"], bool(b["tuning_completed"]),
                                 b["tuning_score"]):
                pick = i
        return CurvePoint(grid, base_steps + sum(r["steps"] for r in rows),
                          base_decisions + sum(r["samples"] for r in rows), float(rows[pick]["heldout_score"]),
                          int(top[pick].run))

    for g in grids:
        rows = []
        for s in top:
            end = s.heldout_curve[-1]
            # a run that ended before g: its end; else its latest row at a grid value <= g (none yet:
            # the run's first evaluation came after g, and the controller does not exist at g)
            at = [r for r in s.heldout_curve[:-1] if r["grid_steps"] <= g]
            rows.append(end if end["steps"] < g else at[-1] if at else None)
        if all(r is not None for r in rows):
            out.append(point(g, rows))
    out.append(point(None, [s.heldout_curve[-1] for s in top]))
    # the costs along the grid never decrease; a point that costs no more than the one before
    # (a run already at its end) replaces it
    dedup: list[CurvePoint] = []
    for p in out:
        while dedup and dedup[-1].steps >= p.steps:
            dedup.pop()
        dedup.append(p)
    return dedup


@dataclass(frozen=True)
class Reached:
    """Samples to one threshold for one controller: the cost where its held-out score first
    reached it, or (``reached`` False) its whole cost, where it is censored."""

    threshold: float
    reached: bool
    steps: int
    decisions: int


def samples_to_score(curve: Sequence[CurvePoint], thresholds: Sequence[float] | None = None) -> list[Reached]:
    """Per threshold (None: verdicts.toml's ``[samples_to_score] thresholds``), where the
    controller's curve first reaches it (common.verdicts.samples_to_threshold), in plant steps
    and in decisions; censored at its whole cost when it never does."""
    from f16rl.experiments.common import verdicts as V

    thresholds = V.default_settings().thresholds if thresholds is None else tuple(thresholds)
    steps = [p.steps for p in curve]
    decisions = [p.decisions for p in curve]
    scores = [p.heldout_score for p in curve]
    out = []
    for t in thresholds:
        a, b = V.samples_to_threshold(steps, scores, t), V.samples_to_threshold(decisions, scores, t)
        out.append(Reached(float(t), not a.censored, int(a.count), int(b.count)))
    return out


def km_median(hits: Sequence[Reached], cost: str):
    """The Kaplan-Meier median over seeds of ``cost`` ("steps" or "decisions") to one threshold
    (common.verdicts.km_median: a seed that never reached it is censored at its whole cost)."""
    from f16rl.experiments.common import verdicts as V

    return V.km_median([getattr(h, cost) for h in hits], [not h.reached for h in hits])


# -- report sections ---------------------------------------------------------------------

#: the single-seed and multi-seed figures of the held-out curves
FIGURE = "fig_heldout_curves.png"
SEEDS_FIGURE = "seeds_heldout_curves.png"

_INTRO = ("The primary measure of sample efficiency (the thesis's question): the cost at which a strategy's "
          "controller first reaches a held-out score (Eq. 10, the mean over the held-out tasks, "
          "data/heldout_tasks.toml, never used to choose a setting). The cost is that of every run the controller "
          "needed: all runs of every lower layer (the best of N picks each) and every top-layer run up to that "
          "point, in plant steps (100 Hz) and in decisions (the agents' samples, the thesis's count). Along "
          "training each top-layer run flies the held-out tasks with its best policy so far (chosen by the "
          "training signals) at 1, 2, 5 x 10^k plant steps and at its end; the controller at a point is the run "
          "whose policy the training signals rank first. Thresholds {t} (`src/f16rl/data/verdicts.toml`, "
          "`[samples_to_score]`, with their reasons), fixed before any curve was measured. A controller "
          "that never reaches a threshold is censored at its whole "
          "cost: \"not reached by B\". Runs the protocol ended at a cap or budget end the curve there: their "
          "costs are a setting, not a result.")


def run_curves(run) -> dict[str, list[CurvePoint]]:
    """strategy -> its controller curve in one paper run (strategies without held-out rows left out)."""
    stages = list(run.stages.values())
    out = {s: controller_curve(stages, s) for s in run.settings.strategies}
    return {s: c for s, c in out.items() if c}


#: the per-seed table of samples to a score (tables.seed_tables, claims.py), one row per strategy and threshold
TABLE_HEADER = ["strategy", "threshold", "reached", "decisions", "steps"]


def table(run) -> tuple[list[str], list[list]]:
    """(header, rows) of :data:`TABLE_HEADER`: per strategy with a curve and threshold, whether
    its controller reached it (1/0) and the cost where it did, or its whole cost."""
    from f16rl.hierarchy import strategy_label

    rows = [[strategy_label(s), r.threshold, int(r.reached), r.decisions, r.steps]
            for s, c in run_curves(run).items() for r in samples_to_score(c)]
    return list(TABLE_HEADER), rows


def score_thresholds() -> tuple[float, ...]:
    """The held-out scores of samples-to-a-score: verdicts.toml's, fixed with their reasons
    before any curve was measured, the same for every strategy and aircraft."""
    from f16rl.experiments.common import verdicts as V

    return V.default_settings().thresholds


def run_section(run) -> list[str]:
    """The single-seed report's section (markdown lines)."""
    from f16rl.hierarchy import strategy_label

    curves = run_curves(run)
    thresholds = score_thresholds()
    md = [_INTRO.format(t=", ".join(f"{t:g}" for t in thresholds)), ""]
    if not curves:
        return md + ["(not measured: this run's top-layer stages were trained before the held-out curves were "
                     "recorded, or it has no held-out tasks)"]
    rows = []
    for s, c in curves.items():
        for r in samples_to_score(c, thresholds):
            rows.append([strategy_label(s), f"{r.threshold:g}",
                         (f"{r.steps:,d}" if r.reached else f"not reached by {r.steps:,d}"),
                         (f"{r.decisions:,d}" if r.reached else f"not reached by {r.decisions:,d}")])
    md += [md_table(["strategy", "held-out score", "plant steps to reach it", "decisions to reach it"], rows), "",
           "The controllers at their end (the protocol's, every run finished):", "",
           md_table(["strategy", "held-out score", "plant steps", "decisions", "points on its curve"],
                  [[strategy_label(s), f"{c[-1].heldout_score:.2f}", f"{c[-1].steps:,d}", f"{c[-1].decisions:,d}",
                    len(c)] for s, c in curves.items()]), "", f"![{FIGURE}]({FIGURE})"]
    return md


def seeds_section(runs: dict) -> list[str]:
    """The multi-seed report's section: Kaplan-Meier medians over the seeds (markdown lines)."""
    from f16rl.hierarchy import strategy_label

    per_seed = {seed: run_curves(r) for seed, r in runs.items()}
    first = next(iter(runs.values()))
    thresholds = score_thresholds()
    md = [_INTRO.format(t=", ".join(f"{t:g}" for t in thresholds)), "",
          "Over the seeds: the Kaplan-Meier median of the cost (scipy.stats.ecdf on right-censored data; a seed "
          "that never reached the threshold is censored at its whole cost), \"not reached by B\" when fewer than "
          "half of the seeds are estimated to reach it by the largest cost B; the range is over the seeds that "
          "reached it.", ""]
    strategies = [s for s in first.settings.strategies if any(s in c for c in per_seed.values())]
    if not strategies:
        return md + ["(not measured: the seeds' top-layer stages were trained before the held-out curves were "
                     "recorded)"]
    rows = []
    for s in strategies:
        crossings = [samples_to_score(c[s], thresholds) for c in per_seed.values() if s in c]
        for i, t in enumerate(thresholds):
            hits = [x[i] for x in crossings]
            cells = [strategy_label(s), f"{t:g}", f"{sum(h.reached for h in hits)} / {len(hits)}"]
            for cost in ("steps", "decisions"):
                km = km_median(hits, cost)
                got = [getattr(h, cost) for h in hits if h.reached]
                cells += [f"{km.median:,.0f}" if km.reached else f"not reached by {km.bound:,.0f}",
                          f"{min(got):,d} - {max(got):,d}" if got else "-"]
            rows.append(cells)
    md += [md_table(["strategy", "held-out score", "seeds that reached it", "median plant steps (KM)",
                   "plant steps, range", "median decisions (KM)", "decisions, range"], rows), "",
           f"![{SEEDS_FIGURE}]({SEEDS_FIGURE})"]
    return md


