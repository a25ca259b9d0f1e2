"""Statistics of one number over seeds: mean, sample std and the Student-t confidence interval.

Every study that repeats a run over seeds reports a cell the same way (the paper's tables over
seeds, the thesis' claims checked on them), so the arithmetic lives here once: the mean, the
sample standard deviation (ddof = 1) and the confidence interval of the mean from
``scipy.stats.ttest_1samp(values, 0).confidence_interval(confidence)`` (Student t, n - 1 degrees
of freedom: ``mean -/+ t * std / sqrt(n)``, t the quantile ``(1 + confidence) / 2`` of
``scipy.stats.t``). The decisions taken on such numbers (the thesis' claims) are
:mod:`f16rl.experiments.common.verdicts`'.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Sequence

import numpy as np

__all__ = ["CONFIDENCE", "SeedStats", "seed_stats", "t_quantile"]

#: the confidence level of the intervals
CONFIDENCE = 0.95


@dataclass(frozen=True)
class SeedStats:
    """Mean, sample std and Student-t confidence interval of one table cell over seeds."""

    n: int
    mean: float
    std: float  # ddof = 1; nan for n < 2
    ci_low: float  # nan for n < 2
    ci_high: float
    t: float  # the t quantile used; nan for n < 2

    @property
    def half_width(self) -> float:
        return (self.ci_high - self.ci_low) / 2

    def value(self, stat: str) -> float | int:
        return {"n": self.n, "mean": self.mean, "std": self.std, "ci95_low": self.ci_low,
                "ci95_high": self.ci_high}[stat]


def t_quantile(confidence: float, dof: int) -> float:
    """Student's t quantile of the two-sided ``confidence`` interval: t_{(1+confidence)/2, dof}
    (``scipy.stats.t.ppf``)."""
    from scipy import stats

    return float(stats.t.ppf(0.5 + confidence / 2.0, dof))


def seed_stats(values: Sequence[float], confidence: float = CONFIDENCE) -> SeedStats:
    """Statistics of ``values`` (one number per seed; None and NaN are left out):
    mean, sample std (ddof 1), and the Student-t confidence interval of the mean
    (``scipy.stats.ttest_1samp(...).confidence_interval(confidence)``)."""
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1) (got {confidence})")
    x = np.array([float(v) for v in values if v is not None and not (isinstance(v, float) and math.isnan(v))],
                 dtype=float)
    n = int(x.size)
    nan = float("nan")
    if n == 0:
        return SeedStats(0, nan, nan, nan, nan, nan)
    mean = float(x.mean())
    if n < 2:
        return SeedStats(1, mean, nan, nan, nan, nan)
    std = float(x.std(ddof=1))
    t = t_quantile(confidence, n - 1)
    if np.ptp(x) == 0.0:  # every seed the same number: the interval is that number (scipy would warn)
        return SeedStats(n, mean, 0.0, mean, mean, t)
    from scipy import stats

    with warnings.catch_warnings():  # nearly identical values: scipy's notice; its interval is still right
        warnings.filterwarnings("ignore", message="Precision loss occurred", category=RuntimeWarning)
        ci = stats.ttest_1samp(x, 0.0).confidence_interval(confidence)
    return SeedStats(n, mean, std, float(ci.low), float(ci.high), t)
