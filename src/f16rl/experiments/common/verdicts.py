"""Verdicts on claims from per-seed numbers: the statistical rules, once (issue 21).

A claim about two strategies is decided on their per-seed numbers, paired by seed (every seed
trains every strategy from its own named stream). Every verdict is exactly one of
:data:`VERDICTS`:

- ``"reproduced"``: the data show what the claim says, at level alpha;
- ``"contradicted"``: the data show the claim's negation (beyond its margin);
- ``"not decidable with these seeds"``: neither is shown; the interval is in the basis, and
  more seeds may decide it;
- ``"holds by construction"``: the protocol makes the claim true whatever was learned (the
  caller marks it so and gives the reason); it is no evidence.

The rules (alpha, margins and thresholds from ``f16rl/data/verdicts.toml``, :func:`load_settings`,
fixed before the results they judge):

- :func:`equivalence` ("A and B roughly equal"): two one-sided tests (TOST,
  ``statsmodels.stats.weightstats.ttost_paired``) against +/- a margin. Reproduced when
  equivalence is shown at alpha (= the (1 - 2 alpha) interval of the difference inside the
  margin), contradicted when that interval lies wholly outside the margin, else not decidable.
- :func:`directional` ("A better than B": the difference is claimed above a margin; "A does not
  improve on B": the improvement is claimed below a margin, non-inferiority style): one-sided
  t-tests (``scipy.stats.ttest_1samp``) against the margin. Reproduced when the claimed side is
  shown at alpha, contradicted when the other side is. Censored inputs (a count that is only a
  lower bound) may forbid one of the two conclusions: then it is not decidable.
- :func:`ranking`: every pair of a claimed order by a paired t-test (``scipy.stats.ttest_rel``),
  the p-values adjusted over the ranking's pairs by Holm (``statsmodels`` ``multipletests``).
  Reproduced when every pair is separated in the claimed direction, contradicted when a pair is
  separated in the opposite one, else not decidable (the unseparated pairs named).
- :func:`km_median`: the Kaplan-Meier median of right-censored counts (a run stopped at its
  budget has not converged: its count is a lower bound), ``scipy.stats.ecdf`` on
  ``scipy.stats.CensoredData``; "not reached by B" when the survival stays above 0.5.
- :func:`samples_to_threshold`: the plant steps at which an evaluation curve first reaches a
  score (censored at the last evaluation when it never does); :func:`samples_to_score`: their
  Kaplan-Meier medians over runs.
- :func:`iqm`: the interquartile mean over runs with a stratified-bootstrap interval (rliable's
  ``get_interval_estimates`` with ``aggregate_iqm``), seeded: the same numbers, the same interval.
- :func:`by_construction`: the label, with the reason.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from functools import lru_cache
from itertools import combinations
from pathlib import Path
from typing import Callable, Mapping, Sequence

import numpy as np

from f16rl import settings as S
from f16rl.errors import ConfigError

__all__ = ["CONSTRUCTION", "CONTRADICTED", "CORRECTIONS", "REPRODUCED", "UNDECIDABLE", "VERDICTS", "Aggregate",
           "Crossing", "KMMedian", "PairTest", "Ranking", "Verdict", "VerdictSettings", "adjust_pvalues",
           "by_construction", "default_settings", "directional", "equivalence", "iqm", "km_median",
           "load_settings", "ranking", "samples_to_score", "samples_to_threshold", "settings_from_dict", "sooner"]

REPRODUCED = "reproduced"
CONTRADICTED = "contradicted"
UNDECIDABLE = "not decidable with these seeds"
CONSTRUCTION = "holds by construction"
#: every verdict is one of these
VERDICTS = (REPRODUCED, CONTRADICTED, UNDECIDABLE, CONSTRUCTION)

#: the family-wise corrections of a ranking's pairwise tests (statsmodels multipletests methods)
CORRECTIONS = ("holm", "bonferroni", "holm-sidak", "sidak")

_METHOD_NAMES = {"holm": "Holm", "bonferroni": "Bonferroni", "holm-sidak": "Holm-Sidak", "sidak": "Sidak"}

#: the packaged settings
RESOURCE = "data/verdicts.toml"


@dataclass(frozen=True)
class Verdict:
    """One of :data:`VERDICTS` and what it rests on (the test, its numbers, one line)."""

    verdict: str
    basis: str

    def __post_init__(self):
        if self.verdict not in VERDICTS:
            raise ValueError(f"a verdict is one of {VERDICTS}, not {self.verdict!r}")


def by_construction(reason: str) -> Verdict:
    """The label of a claim the protocol makes true whatever was learned; ``reason`` says why
    (shown beside it)."""
    if not isinstance(reason, str) or not reason.strip():
        raise ValueError("a claim that holds by construction needs the reason")
    return Verdict(CONSTRUCTION, reason.strip())


# -- settings ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class VerdictSettings:
    """``verdicts.toml``: the level, the correction, the margins by rule, the score thresholds,
    the aggregate's bootstrap."""

    alpha: float = 0.05
    correction: str = "holm"
    equivalence: Mapping[str, float] | None = None  # name -> margin (> 0)
    non_inferiority: Mapping[str, float] | None = None  # name -> margin (> 0)
    superiority: Mapping[str, float] | None = None  # name -> margin (>= 0)
    thresholds: tuple[float, ...] = (-40.0, -25.0, -15.0)
    confidence: float = 0.95
    bootstrap_reps: int = 50000
    bootstrap_seed: int = 0
    source: str = "verdicts.toml"

    def margin(self, rule: str, name: str) -> float:
        """The margin ``name`` of the rule's table (``equivalence``, ``non_inferiority``,
        ``superiority``): ConfigError, one line, if the file does not give it."""
        table = getattr(self, rule) or {}
        if name not in table:
            raise ConfigError(f"{self.source}: [{rule}] {name}: missing")
        return float(table[name])


_TOP = ("tests", "equivalence", "non_inferiority", "superiority", "samples_to_score", "aggregate")


def _margins(where: S.Where, raw: Mapping, key: str, spec: S.Spec) -> dict[str, float]:
    table = S.table(where, raw, key, required=False)
    w = where.at(key)
    return {k: spec.check(w, k, v) for k, v in table.items()}


def settings_from_dict(raw, source: str = "verdicts.toml") -> VerdictSettings:
    """The settings of a parsed ``verdicts.toml``: every value checked (ConfigError, one line,
    ``<file>: [section] key: expected ..., got ...``)."""
    where = S.Where(source)
    raw = S.document(where, raw)
    S.check_keys(where, raw, _TOP)
    tests = S.table(where, raw, "tests")
    wt = where.at("tests")
    S.check_keys(wt, tests, ("alpha", "correction"), required=("alpha", "correction"))
    alpha = S.value(wt, tests, "alpha", S.Num(0.0, 0.5, lo_open=True, hi_open=True))
    correction = S.value(wt, tests, "correction", S.Str(CORRECTIONS))
    eq = _margins(where, raw, "equivalence", S.Num(0.0, lo_open=True))
    ni = _margins(where, raw, "non_inferiority", S.Num(0.0, lo_open=True))
    sup = _margins(where, raw, "superiority", S.Num(0.0))
    sts = S.table(where, raw, "samples_to_score", required=False)
    ws = where.at("samples_to_score")
    S.check_keys(ws, sts, ("thresholds",))
    thresholds = tuple(S.value(ws, sts, "thresholds", _Scores(), (-40.0, -25.0, -15.0)))
    agg = S.table(where, raw, "aggregate", required=False)
    wa = where.at("aggregate")
    S.check_keys(wa, agg, ("confidence", "bootstrap_reps", "bootstrap_seed"))
    confidence = S.value(wa, agg, "confidence", S.Num(0.0, 1.0, lo_open=True, hi_open=True), 0.95)
    reps = S.value(wa, agg, "bootstrap_reps", S.Int(100, 1_000_000), 50000)
    seed = S.value(wa, agg, "bootstrap_seed", S.Int(0, 2**32 - 1), 0)
    return VerdictSettings(alpha, correction, eq, ni, sup, thresholds, confidence, reps, seed, source)


@dataclass(frozen=True)
class _Scores(S.Spec):
    """Score thresholds: a non-empty list of numbers <= 0 (Eq. 10 scores), none twice."""

    def describe(self) -> str:
        return "a non-empty list of numbers <= 0 (Eq. 10 scores), none twice"

    def accepts(self, v) -> bool:
        return (isinstance(v, (list, tuple)) and bool(v) and all(S.is_number(x) and x <= 0 for x in v)
                and len({float(x) for x in v}) == len(v))

    def convert(self, v) -> tuple[float, ...]:
        return tuple(float(x) for x in v)


def load_settings(path: str | Path | None = None) -> VerdictSettings:
    """``path`` (None: the packaged ``f16rl/data/verdicts.toml``) read and checked."""
    raw, source = S.load_toml(path, RESOURCE, "verdict settings")
    return settings_from_dict(raw, source)


@lru_cache(maxsize=1)
def default_settings() -> VerdictSettings:
    """The packaged settings (read once)."""
    return load_settings(None)


# -- helpers ----------------------------------------------------------------------------------

def _array(x, what: str = "values") -> np.ndarray:
    a = np.asarray(x, dtype=float).ravel()
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{what} must be finite numbers")
    return a


def _num(v: float) -> str:
    return f"{v:+.3g}" if math.isfinite(v) else str(v)


def _interval(lo: float, hi: float) -> str:
    return f"[{lo:.3g}, {hi:.3g}]"


def _seeds(n: int) -> str:
    return f"{n} seed{'s' if n != 1 else ''}"


def _mean_ci(d: np.ndarray, level: float) -> tuple[float, float, float]:
    """Mean and the two-sided ``level`` Student-t interval of ``d`` (n >= 2)."""
    m = float(d.mean())
    if np.ptp(d) == 0.0:
        return m, m, m
    from scipy import stats

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Precision loss occurred", category=RuntimeWarning)
        ci = stats.ttest_1samp(d, 0.0).confidence_interval(level)
    return m, float(ci.low), float(ci.high)


def _summary(what: str, m: float, lo: float, hi: float, level: float, n: int) -> str:
    return f"{what}: mean {_num(m)}, {level * 100:g} % CI {_interval(lo, hi)} over {_seeds(n)}"


def _one_sided(d: np.ndarray, value: float, alternative: str) -> float:
    """p of the one-sided t-test of mean(d) against ``value`` (``greater`` / ``less``)."""
    if np.ptp(d) == 0.0:  # every seed the same difference: no spread, the side is certain
        c = float(d[0])
        return 0.0 if (c > value if alternative == "greater" else c < value) else 1.0
    from scipy import stats

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Precision loss occurred", category=RuntimeWarning)
        return float(stats.ttest_1samp(d, value, alternative=alternative).pvalue)


# -- equivalence (TOST) -----------------------------------------------------------------------

def equivalence(a: Sequence[float], b: Sequence[float], margin: float, alpha: float = 0.05,
                what: str = "A - B") -> Verdict:
    """Are the paired ``a`` and ``b`` (one number each per seed) equal within +/- ``margin``?
    Two one-sided tests of mean(a - b) (statsmodels ``ttost_paired``): reproduced when
    equivalence is shown at ``alpha``, contradicted when the (1 - 2 alpha) interval of the
    difference lies wholly outside +/- margin, else not decidable (the interval shown)."""
    if not margin > 0:
        raise ValueError(f"an equivalence margin is > 0 (got {margin})")
    a, b = _array(a), _array(b)
    if a.shape != b.shape:
        raise ValueError("paired values: one of each per seed")
    d = a - b
    n = d.size
    band = f"+/- {margin:.3g}"
    if n < 2:
        seen = f"; the seed's difference {_num(float(d[0]))}" if n else ""
        return Verdict(UNDECIDABLE, f"{_seeds(n)}: no interval to test equivalence within {band}{seen}")
    level = 1 - 2 * alpha
    m, lo, hi = _mean_ci(d, level)
    ci = _summary(what, m, lo, hi, level, n)
    if np.ptp(d) == 0.0:  # the same difference in every seed: inside or outside for certain
        p = 0.0 if abs(m) < margin else 1.0
    else:
        from statsmodels.stats.weightstats import ttost_paired

        p = float(ttost_paired(a, b, -margin, margin)[0])
    if p < alpha:
        return Verdict(REPRODUCED, f"{ci}; equal within {band} (TOST p = {p:.2g} < {alpha:g})")
    if lo > margin or hi < -margin:
        return Verdict(CONTRADICTED, f"{ci}; wholly outside {band} (TOST p = {p:.2g})")
    return Verdict(UNDECIDABLE, f"{ci}; neither inside nor wholly outside {band} (TOST p = {p:.2g} >= {alpha:g})")


# -- directional (one-sided against a margin) -------------------------------------------------

def directional(diffs: Sequence[float], margin: float = 0.0, claim: str = "above", alpha: float = 0.05,
                what: str = "the difference", true_may_be_higher: bool = False,
                true_may_be_lower: bool = False) -> Verdict:
    """A directional claim on per-seed differences ``diffs``: ``claim="above"`` ("A better than
    B": the difference is claimed > ``margin``, margin 0 plain superiority) or ``claim="below"``
    ("A does not improve on B": the improvement is claimed < ``margin``, non-inferiority style).
    One-sided t-tests against the margin at ``alpha``: reproduced when the claimed side is
    shown, contradicted when the other side is, else not decidable (the interval shown).

    ``true_may_be_higher`` / ``true_may_be_lower``: the observed differences are bounds, not
    values (censored counts: a run stopped at its budget needed at least that many samples); a
    conclusion that the true differences could overturn is then not drawn."""
    if claim not in ("above", "below"):
        raise ValueError(f"claim is 'above' or 'below' (got {claim!r})")
    if not math.isfinite(margin):
        raise ValueError(f"a margin is a finite number (got {margin})")
    d = _array(diffs)
    n = d.size
    if n < 2:
        seen = f"; the seed's {what} {_num(float(d[0]))}" if n else ""
        return Verdict(UNDECIDABLE, f"{_seeds(n)}: no interval for a one-sided test against {margin:g}{seen}")
    level = 1 - 2 * alpha
    m, lo, hi = _mean_ci(d, level)
    p_above, p_below = _one_sided(d, margin, "greater"), _one_sided(d, margin, "less")
    ci = _summary(what, m, lo, hi, level, n)
    shown_above, shown_below = p_above < alpha, p_below < alpha
    censored = ""
    if shown_above and true_may_be_lower:
        shown_above, censored = False, f"above {margin:g} (p = {p_above:.2g}) on censored counts: the true " \
                                       "difference may be lower"
    if shown_below and true_may_be_higher:
        shown_below, censored = False, f"below {margin:g} (p = {p_below:.2g}) on censored counts: the true " \
                                       "difference may be higher"
    if shown_above or shown_below:
        side, p = ("above", p_above) if shown_above else ("below", p_below)
        verdict = REPRODUCED if shown_above == (claim == "above") else CONTRADICTED
        return Verdict(verdict, f"{ci}; shown {side} {margin:g} (one-sided t-test, p = {p:.2g} < {alpha:g})")
    if censored:
        return Verdict(UNDECIDABLE, f"{ci}; {censored}")
    return Verdict(UNDECIDABLE, f"{ci}; neither above nor below {margin:g} shown (one-sided t-tests, p = "
                                f"{p_above:.2g} / {p_below:.2g} >= {alpha:g})")


# -- rankings (pairwise, Holm) ----------------------------------------------------------------

def adjust_pvalues(pvalues: Sequence[float], alpha: float = 0.05, method: str = "holm") -> tuple[np.ndarray,
                                                                                                   np.ndarray]:
    """(rejected, adjusted p-values) of a family of tests (statsmodels ``multipletests``)."""
    from statsmodels.stats.multitest import multipletests

    if method not in CORRECTIONS:
        raise ValueError(f"method is one of {CORRECTIONS} (got {method!r})")
    p = np.asarray(pvalues, dtype=float)
    if p.size == 0:
        return np.zeros(0, bool), np.zeros(0)
    reject, adjusted, _, _ = multipletests(p, alpha=alpha, method=method)
    return np.asarray(reject, bool), np.asarray(adjusted, float)


@dataclass(frozen=True)
class PairTest:
    """One pair of a claimed order: ``better`` claimed above ``worse``."""

    better: str
    worse: str
    mean_diff: float  # mean over seeds of better - worse
    p: float  # two-sided paired t-test
    p_adjusted: float
    separated: bool  # p_adjusted < alpha
    as_claimed: bool  # separated and mean_diff > 0


@dataclass(frozen=True)
class Ranking:
    verdict: Verdict
    pairs: tuple[PairTest, ...]


def _paired_p(a: np.ndarray, b: np.ndarray) -> float:
    d = a - b
    if np.ptp(d) == 0.0:  # the same difference in every seed: certain (0: no difference at all)
        return 0.0 if d[0] != 0 else 1.0
    from scipy import stats

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Precision loss occurred", category=RuntimeWarning)
        return float(stats.ttest_rel(a, b).pvalue)


def ranking(values: Mapping[str, Sequence[float]], order: Sequence[str], alpha: float = 0.05,
            method: str = "holm") -> Ranking:
    """The claimed ``order`` (best first; higher values better) of ``values`` (name -> one
    number per seed, the same seeds in the same order for every name): every pair by a paired
    t-test (``scipy.stats.ttest_rel``), the p-values adjusted over the pairs by ``method``
    (Holm). Reproduced when every pair is separated as claimed, contradicted when a pair is
    separated the other way, else not decidable (the unseparated pairs named)."""
    order = list(order)
    if len(order) < 2 or len(set(order)) != len(order) or any(k not in values for k in order):
        raise ValueError("order names two or more of the values' keys, each once")
    arrays = {k: _array(values[k]) for k in order}
    n = arrays[order[0]].size
    if any(a.size != n for a in arrays.values()):
        raise ValueError("paired values: one of each per seed for every name")
    if n < 2:
        if n == 0:
            return Ranking(Verdict(UNDECIDABLE, "no seed"), ())
        seen = sorted(order, key=lambda k: -arrays[k][0])
        same = "is" if seen == order else "is not"
        return Ranking(Verdict(UNDECIDABLE, f"1 seed: no test; the seed's order ({' > '.join(seen)}) {same} the "
                                            "claimed one"), ())
    pairs = list(combinations(order, 2))  # (better, worse) as claimed
    p = [_paired_p(arrays[x], arrays[y]) for x, y in pairs]
    reject, adj = adjust_pvalues(p, alpha, method)
    tests = tuple(PairTest(x, y, float((arrays[x] - arrays[y]).mean()), pi, float(ai), bool(r),
                           bool(r) and float((arrays[x] - arrays[y]).mean()) > 0)
                  for (x, y), pi, ai, r in zip(pairs, p, adj, reject))
    agree = [t for t in tests if t.as_claimed]
    against = [t for t in tests if t.separated and not t.as_claimed]
    loose = [t for t in tests if not t.separated]
    parts = []
    if agree:
        parts.append("as claimed: " + ", ".join(f"{t.better} > {t.worse} (p {t.p_adjusted:.2g})" for t in agree))
    if against:
        parts.append("the opposite: " + ", ".join(f"{t.worse} > {t.better} (p {t.p_adjusted:.2g})" for t in against))
    if loose:
        parts.append("not separated: " + ", ".join(f"{t.better} / {t.worse} (p {t.p_adjusted:.2g})" for t in loose))
    basis = (f"paired t-tests of the {len(tests)} pairs over {_seeds(n)}, {_METHOD_NAMES[method]}-adjusted p, "
             f"alpha {alpha:g}: " + "; ".join(parts))
    verdict = CONTRADICTED if against else UNDECIDABLE if loose else REPRODUCED
    return Ranking(Verdict(verdict, basis), tests)


# -- censored counts (Kaplan-Meier) -----------------------------------------------------------

@dataclass(frozen=True)
class KMMedian:
    """The Kaplan-Meier median of right-censored counts."""

    median: float  # nan when not reached
    reached: bool  # the survival fell to 0.5 or below
    bound: float  # the largest count seen (the median is "not reached by" it); nan without data
    n: int
    censored: int

    def text(self, fmt: Callable[[float], str] = lambda v: f"{v:.3g}") -> str:
        if self.n == 0:
            return "no data"
        cens = f", {self.censored} of {self.n} censored" if self.censored else ""
        if self.reached:
            return f"KM median {fmt(self.median)}{cens}"
        return f"KM median not reached by {fmt(self.bound)}{cens}"


def km_median(values: Sequence[float], censored: Sequence[bool]) -> KMMedian:
    """The Kaplan-Meier median of ``values`` of which those flagged ``censored`` are right-censored
    (only a lower bound: a run stopped at its budget before converging):
    ``scipy.stats.ecdf(scipy.stats.CensoredData(uncensored=..., right=...))``; the median is the
    smallest count at which the survival is <= 0.5, "not reached" when it never falls that far."""
    x = _array(values, "counts")
    c = np.asarray(censored, dtype=bool).ravel()
    if c.shape != x.shape:
        raise ValueError("one censoring flag per count")
    n, k = int(x.size), int(c.sum())
    if n == 0:
        return KMMedian(float("nan"), False, float("nan"), 0, 0)
    bound = float(x.max())
    if k == n:  # no event: the survival never leaves 1
        return KMMedian(float("nan"), False, bound, n, k)
    from scipy import stats

    sf = stats.ecdf(stats.CensoredData(uncensored=x[~c], right=x[c])).sf
    below = np.nonzero(sf.probabilities <= 0.5 + 1e-12)[0]
    if below.size == 0:
        return KMMedian(float("nan"), False, bound, n, k)
    return KMMedian(float(sf.quantiles[below[0]]), True, bound, n, k)


@dataclass(frozen=True)
class Crossing:
    """Where an evaluation curve first reaches a score: its count, or the last count, censored."""

    count: float
    censored: bool


def samples_to_threshold(steps: Sequence[float], scores: Sequence[float], threshold: float) -> Crossing:
    """The first count of ``steps`` (plant steps at each evaluation, non-decreasing) whose
    ``scores`` entry reaches ``threshold`` (score >= threshold; Eq. 10 scores, higher is
    better); a curve that never reaches it is right-censored at its last count."""
    s = np.asarray(steps, dtype=float).ravel()
    y = np.asarray(scores, dtype=float).ravel()
    if s.size == 0 or s.shape != y.shape:
        raise ValueError("a curve is one score per evaluation, at least one evaluation")
    if not np.all(np.isfinite(s)) or np.any(np.diff(s) < 0):
        raise ValueError("a curve's counts are finite and non-decreasing")
    if not math.isfinite(threshold):
        raise ValueError(f"a threshold is a finite number (got {threshold})")
    hit = np.nonzero(y >= threshold)[0]  # (a NaN score reaches nothing)
    if hit.size:
        return Crossing(float(s[hit[0]]), False)
    return Crossing(float(s[-1]), True)


def samples_to_score(curves: Sequence[tuple[Sequence[float], Sequence[float]]],
                     thresholds: Sequence[float] | None = None) -> dict[float, KMMedian]:
    """Per threshold (None: the settings'), the Kaplan-Meier median over ``curves`` ((steps,
    scores) of each run) of the count at which a run first reaches it."""
    thresholds = default_settings().thresholds if thresholds is None else tuple(thresholds)
    out = {}
    for t in thresholds:
        cross = [samples_to_threshold(s, y, t) for s, y in curves]
        out[float(t)] = km_median([c.count for c in cross], [c.censored for c in cross])
    return out


def sooner(a: Sequence[float], a_censored: Sequence[bool], b: Sequence[float], b_censored: Sequence[bool],
           names: tuple[str, str] = ("A", "B"), alpha: float | None = None) -> Verdict:
    """"``names[0]`` reaches it with fewer samples than ``names[1]``" on right-censored counts
    (each seed's count to a score, censored at its whole cost when it never got there): the
    log-rank test (``scipy.stats.logrank`` on ``CensoredData``), one-sided each way. Reproduced
    when A's counts are shown smaller, contradicted when shown larger, else not decidable; when
    no seed of either reached it there is nothing to compare (not decidable)."""
    from scipy import stats

    alpha = default_settings().alpha if alpha is None else float(alpha)
    xa, xb = _array(a, "counts"), _array(b, "counts")
    ca, cb = np.asarray(a_censored, bool).ravel(), np.asarray(b_censored, bool).ravel()
    if ca.shape != xa.shape or cb.shape != xb.shape:
        raise ValueError("one censoring flag per count")
    what = f"{names[0]} against {names[1]}"
    if xa.size == 0 or xb.size == 0:
        return Verdict(UNDECIDABLE, f"{what}: no seeds")
    if ca.all() and cb.all():
        return Verdict(UNDECIDABLE, f"{what}: no seed of either reached it")
    da = stats.CensoredData(uncensored=xa[~ca], right=xa[ca])
    db = stats.CensoredData(uncensored=xb[~cb], right=xb[cb])
    # scipy's "greater": A's event (here: reaching the score) rate is the higher, A reaches it sooner
    p_less = float(stats.logrank(da, db, alternative="greater").pvalue)
    p_more = float(stats.logrank(da, db, alternative="less").pvalue)
    reached = f"{int((~ca).sum())} of {xa.size} and {int((~cb).sum())} of {xb.size} seeds reached it"
    if p_less < alpha:
        return Verdict(REPRODUCED, f"{what}: {reached}; {names[0]} sooner (log-rank, one-sided p = "
                                   f"{p_less:.2g} < {alpha:g})")
    if p_more < alpha:
        return Verdict(CONTRADICTED, f"{what}: {reached}; {names[0]} later (log-rank, one-sided p = "
                                     f"{p_more:.2g} < {alpha:g})")
    return Verdict(UNDECIDABLE, f"{what}: {reached}; not separated (log-rank, one-sided p = {p_less:.2g} / "
                                f"{p_more:.2g} >= {alpha:g})")


# -- the aggregate (rliable) ------------------------------------------------------------------

@dataclass(frozen=True)
class Aggregate:
    """An interquartile mean and its stratified-bootstrap interval."""

    point: float
    low: float
    high: float
    confidence: float

    def text(self, nd: int = 1) -> str:
        return f"IQM {self.point:.{nd}f} [{self.low:.{nd}f}, {self.high:.{nd}f}]"


def iqm(scores: Sequence[float] | np.ndarray, confidence: float | None = None, reps: int | None = None,
        seed: int | None = None) -> Aggregate:
    """The interquartile mean of ``scores`` (one per run, or runs x tasks) with its stratified
    bootstrap ``confidence`` interval (``rliable.library.get_interval_estimates`` with
    ``rliable.metrics.aggregate_iqm``, ``reps`` replications, seeded by ``seed``: deterministic);
    None: the settings' value."""
    st = default_settings()
    confidence = st.confidence if confidence is None else confidence
    reps = st.bootstrap_reps if reps is None else int(reps)
    seed = st.bootstrap_seed if seed is None else int(seed)
    x = np.asarray(scores, dtype=float)
    x = x.reshape(-1, 1) if x.ndim == 1 else x
    if x.ndim != 2 or x.shape[0] < 2 or not np.all(np.isfinite(x)):
        raise ValueError("scores: finite numbers of two or more runs (runs, or runs x tasks)")
    # rliable 1.2's stratified bootstrap draws its indices from numpy's global generator
    # (np.random.choice), whatever random_state says: that generator is seeded for the call and
    # given back its state after it
    state = np.random.get_state()
    try:
        with warnings.catch_warnings():  # arch's notice that it will move to numpy Generators
            warnings.simplefilter("ignore", FutureWarning)
            from rliable import library, metrics

            np.random.seed(seed)
            point, interval = library.get_interval_estimates(
                {"x": x}, lambda s: np.array([metrics.aggregate_iqm(s)]), reps=reps,
                confidence_interval_size=confidence, random_state=np.random.RandomState(seed))
    finally:
        np.random.set_state(state)
    lo, hi = np.asarray(interval["x"], dtype=float).ravel()
    return Aggregate(float(np.asarray(point["x"]).ravel()[0]), float(lo), float(hi), float(confidence))
