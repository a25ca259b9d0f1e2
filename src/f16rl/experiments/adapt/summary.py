"""What an ``f16rl adapt`` study found: the recovery curve and its summary, typed.

The recovery rules: the target is to get back within 5 % of the pre-change score (scores
are <= 0, so 5 % of its magnitude below it); the regained fraction is the share of the
score lost at the change that is back.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

#: "within 5 % of the pre-change score"
RECOVERY_TOLERANCE = 0.05


@dataclass(frozen=True)
class CurvePoint:
    samples: int  # online samples since the learner started (adaptation: since the change)
    score: float  # six-task validation mean, Eq. 10 %
    task_scores: tuple[float, ...]
    layer: str  # the layer whose turn just ended ("" for the first point)
    terminations: tuple[str, ...] = ()
    heldout_score: float | None = None  # mean over the held-out tasks (never used by the safe rule)


def samples_to_reach(curve: list[CurvePoint], target: float) -> int | None:
    """Samples of the first curve point at or above ``target`` (None: never)."""
    for pt in curve:
        if pt.score >= target:
            return pt.samples
    return None


def recovery_target(score_before: float) -> float:
    """Within 5 % of the pre-change score (scores are <= 0: 5 % of its magnitude below it)."""
    return score_before - RECOVERY_TOLERANCE * abs(score_before)


def recovered_fraction(score: float, before: float, after: float) -> float:
    """Share of the score lost at the change that is regained (1 when nothing was lost)."""
    lost = before - after
    if lost <= 0.0:
        return 1.0
    return float((score - after) / lost)


@dataclass(frozen=True)
class AdaptSummary:
    """The study's numbers (summary.json holds them, report.md shows them)."""

    scenario: dict  # Scenario.as_dict()
    controller: str
    from_run: str
    stages: dict[str, str]  # task -> the paper stage its Q-table came from
    settings: dict  # asdict(AdaptSettings)
    before: dict  # Condition.as_dict() before / after the change
    after: dict
    before_text: str
    after_text: str
    change_at_samples: int
    score_before: float
    score_before_tasks: list[float]
    score_right_after: float
    score_right_after_tasks: list[float]
    score_final: float
    score_best: float
    recovery_target: float
    recovered_fraction_final: float
    samples_to_recover: int | None  # None: not within the cap
    samples_to_90pct_recovered: int | None
    samples_online: int
    cap: int
    fresh_cap: int
    fresh_samples_to_target: int | None
    fresh_best_score: float | None
    faster_than_fresh: bool | None  # None: no fresh agent
    curve: tuple[CurvePoint, ...]
    fresh_curve: tuple[CurvePoint, ...]
    wall_time_s: float
    figures: tuple[str, ...] = ()
    #: the classical cascade's six-task score before / after the change (no learning)
    classical_before: float | None = None
    classical_after: float | None = None
    #: the safe rule's decisions after the change (experiments.online.Gate as dicts; () without it)
    gates: tuple = ()
    #: the learning flights after the change, per layer (ExplorationCost.as_dict())
    exploration: dict = field(default_factory=dict)
    #: the flying controller on the top layer's evaluation signals right after the change / at the end
    flying_signals_right_after: float | None = None
    flying_signals_final: float | None = None
    #: the held-out tasks (data/heldout_tasks.toml): before, right after, at the end
    heldout_before: float | None = None
    heldout_right_after: float | None = None
    heldout_final: float | None = None
    #: the yardsticks on the changed aircraft (experiments.adapt.yardsticks.Yardstick.as_dict():
    #: the fixed cascade, the cascade re-designed on the changed model), tuning and held-out tasks
    yardsticks: tuple = ()
    #: the online learning flights' plant steps after the change (samples_online counts decisions)
    steps_online: int | None = None

    def yardstick(self, name: str) -> dict | None:
        return next((y for y in self.yardsticks if y["name"] == name), None)

    def gap_shares(self, name: str) -> tuple[float | None, float | None]:
        """(six tasks, held-out tasks): the share of the gap from right after the change to the
        yardstick ``name`` that the adapting controller closed by the end (yardsticks.gap_share)."""
        from f16rl.experiments.adapt.yardsticks import gap_share

        y = self.yardstick(name)
        if y is None:
            return None, None
        tuning = None if y["tuning"] is None else gap_share(self.score_final, self.score_right_after, y["tuning"])
        held = None
        if y["heldout"] is not None and self.heldout_final is not None and self.heldout_right_after is not None:
            held = gap_share(self.heldout_final, self.heldout_right_after, y["heldout"])
        return tuning, held

    @property
    def heldout_recovered_fraction(self) -> float | None:
        if self.heldout_before is None or self.heldout_right_after is None or self.heldout_final is None:
            return None
        return recovered_fraction(self.heldout_final, self.heldout_before, self.heldout_right_after)

    @property
    def score_worst(self) -> float:
        """The lowest point of the recovery curve."""
        return min(p.score for p in self.curve)

    @property
    def safe(self) -> bool:
        return bool(self.settings.get("safe", False))

    def to_json(self) -> dict:
        """summary.json's content (curve points as objects)."""
        d = asdict(self)
        d["curve"] = [_point_json(p) for p in self.curve]
        d["fresh_curve"] = [_point_json(p) for p in self.fresh_curve]
        d["figures"] = list(self.figures)
        d["gates"] = list(self.gates)
        d["score_worst"] = self.score_worst
        d["heldout_recovered_fraction"] = self.heldout_recovered_fraction
        d["yardsticks"] = list(self.yardsticks)
        d["redesigned_gap_share"], d["heldout_redesigned_gap_share"] = self.gap_shares("re-designed cascade")
        return json.loads(json.dumps(d, default=_jsonable))

    def write(self, path: Path) -> None:
        from f16rl.fileio import write_json_atomic

        write_json_atomic(path, self.to_json())


def _point_json(p: CurvePoint) -> dict:
    return asdict(p) | {"task_scores": list(p.task_scores), "terminations": list(p.terminations)}


def _jsonable(v):
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    raise TypeError(f"not JSON serialisable: {type(v).__name__}")


def summarise(scenario, settings, trained, before_cond, after_cond, v_before, v_after0, curve, fresh_curve,
              samples_online: int, change_samples: int, wall_time_s: float) -> AdaptSummary:
    before, after = float(v_before.mean_score), float(v_after0.mean_score)
    target = recovery_target(before)
    final = curve[-1].score
    rec_samples = samples_to_reach(curve, target)
    fresh_samples = samples_to_reach(fresh_curve, target) if fresh_curve else None
    # the first curve point at which 90 % of the lost score is back
    frac90 = next((p.samples for p in curve if recovered_fraction(p.score, before, after) >= 0.9), None)
    return AdaptSummary(
        scenario=scenario.as_dict(), controller=str(trained.strategy), from_run=str(trained.run_dir),
        stages=dict(trained.stages), settings=asdict(settings),
        before=before_cond.as_dict(), after=after_cond.as_dict(),
        before_text=before_cond.describe(), after_text=after_cond.describe(),
        change_at_samples=int(change_samples),
        score_before=before, score_before_tasks=[float(r.score) for r in v_before.results],
        score_right_after=after, score_right_after_tasks=[float(r.score) for r in v_after0.results],
        score_final=final, score_best=max(p.score for p in curve), recovery_target=target,
        recovered_fraction_final=recovered_fraction(final, before, after),
        samples_to_recover=rec_samples, samples_to_90pct_recovered=frac90,
        samples_online=int(samples_online), cap=settings.max_samples, fresh_cap=settings.fresh_cap,
        fresh_samples_to_target=fresh_samples,
        fresh_best_score=max((p.score for p in fresh_curve), default=None),
        faster_than_fresh=(rec_samples is not None and (fresh_samples is None or rec_samples < fresh_samples))
        if fresh_curve else None,
        curve=tuple(curve), fresh_curve=tuple(fresh_curve), wall_time_s=wall_time_s,
    )
