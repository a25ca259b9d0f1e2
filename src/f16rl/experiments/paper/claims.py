"""The thesis' conclusions (Part I sections VI-VII) checked against a run's numbers.

Each claim is decided on the per-seed numbers of the report's tables (one number per seed and
strategy, from :func:`f16rl.experiments.paper.tables.seed_tables`), paired by seed (every seed
trains every strategy, each from its own named stream), by the rules of
:mod:`f16rl.experiments.common.verdicts` with the level and margins of
``f16rl/data/verdicts.toml`` (fixed before the results they judge). Every verdict is exactly
one of "reproduced", "contradicted", "not decidable with these seeds", "holds by construction";
the ``basis`` column says what it rests on (the test, the margin, the interval, the seeds):

- **"A better than B"**, **"A needs fewer samples than B"**: the per-seed difference one-sided
  against a margin (``[superiority]``, 0: plain superiority): reproduced when it is shown above,
  contradicted when shown below, else not decidable.
- **"A does not improve on B"**: the improvement of A over B shown *smaller* than a margin
  (``[non_inferiority]``: 5 % of the thesis' score), not merely "no improvement detected".
- **"roughly equal"**: two one-sided tests (TOST) against the thesis' own gap (``[equivalence]``):
  reproduced when equivalence is shown, contradicted when the 90 % interval lies wholly outside.
- **the ranking**: every pair by a paired t-test, Holm-adjusted over the ranking's six pairs; its
  order is reproduced only where pairs are separated, and the unseparated pairs are named.
- **"HRL needs fewer samples than FRL25"** holds by construction when FRL25 stopped at the
  thesis' fixed 119.9 M in every seed: HRL's runs stop at safety budgets that sum below it
  (under the thesis protocol 5 x 10.35 M = 51.75 M), so the comparison cannot fail; it is
  labelled so, not counted as evidence.
- **Censored counts**: a run stopped by a limit (not converged) needed at least the samples it
  was stopped at; such counts are right-censored. Their Kaplan-Meier median is shown, and a
  conclusion the censoring could overturn is not drawn (not decidable).
- **the flat agents' scores** (FRL97711 -47.7, FRL25 -103.9: Table 8/9 give ONE trained agent
  each, no spread): a single run is not a mean to test ours against, so the claim is where it
  lies in our seeds' distribution, "the thesis's run is at the Pth percentile of ours"
  (``scipy.stats.percentileofscore``, ``kind="weak"``: the % of our seeds scoring at or below
  it), decided by :func:`single_run_verdict` (the rule at :data:`SINGLE_RUN_CENTRAL`):
  reproduced inside the central 90 % of our seeds, contradicted outside, not decidable with
  fewer than 10 seeds.

The held-out rows (task set ``heldout``, never used to choose a setting) carry the primary
verdicts; the tuning rows (the thesis' six tasks, on which settings were chosen) are shown as
secondary. With one seed nothing is decidable (the seed's own numbers are shown). Samples are the
thesis' count (agent decisions); a strategy whose runs did not converge is named beside the
numbers (its sample count is then where its runs were stopped).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from f16rl.experiments.common import verdicts as V
from f16rl.experiments.common.seedstats import seed_stats
from f16rl.experiments.paper.results import paper_results
from f16rl.hierarchy import LAYERS, layer_label
from f16rl.plants.registry import PLANTS

__all__ = ["CONSTRUCTION", "CONTRADICTED", "FLAT", "FRL25", "FRL97711", "HEADER", "HRL", "METHOD", "OPTIONS",
           "REPRODUCED", "SINGLE_RUN_CENTRAL", "SINGLE_RUN_MIN_SEEDS", "THESIS_RANKING", "UNDECIDABLE", "Claim",
           "SingleRun", "check_claims", "claims_table", "ordinal", "percentile_phrase", "single_run",
           "single_run_claim", "single_run_verdict", "thesis_single_runs", "weak_percentile"]

#: the strategies' display names as the tables write them (f16rl.hierarchy)
FRL25, FRL97711, HRL, OPTIONS = "FRL25", "FRL97711", "HRL", "HRL+options"
#: the thesis' ranking by tracking error, best first (Table 8 averages)
THESIS_RANKING = (HRL, FRL97711, OPTIONS, FRL25)

REPRODUCED, CONTRADICTED, UNDECIDABLE, CONSTRUCTION = V.REPRODUCED, V.CONTRADICTED, V.UNDECIDABLE, V.CONSTRUCTION

#: one line on how the verdicts are reached (for a report's text)
METHOD = ("each claim decided on the per-seed numbers, paired by seed (f16rl.experiments.common.verdicts, margins "
          "from f16rl/data/verdicts.toml): directional claims one-sided against a margin, \"does not improve\" as the "
          "improvement shown below a margin, \"roughly equal\" by two one-sided tests against the thesis' own gap, "
          "the ranking by Holm-adjusted paired t-tests, censored sample counts (runs stopped by a limit) by "
          "Kaplan-Meier; the flat agents' single thesis runs by their percentile among our seeds (reproduced "
          "inside the central 90 %, at least 10 seeds); claims the protocol makes true are labelled \"holds by "
          "construction\"; held-out rows primary, tuning rows secondary")

#: the thesis protocol's safety budget (paper_full.toml: budget_factor x the thesis' samples of the same run)
_THESIS_BUDGET_FACTOR = 5


@dataclass(frozen=True)
class Claim:
    claim: str  # the thesis' statement
    where: str  # task set and plant (the tuning set: "(secondary)"), or the layer
    thesis: str  # the thesis' numbers
    ours: str  # ours: mean [95 % CI] over seeds (one seed: its value); censored counts: their KM median
    verdict: str  # one of verdicts.VERDICTS
    basis: str = ""  # what the verdict rests on: the test, the margin, the interval, the seeds
    primary: bool = True  # False: a tuning-set row (settings were chosen on it)

    def row(self) -> list[str]:
        return [self.claim, self.where, self.thesis, self.ours, self.verdict, self.basis]


HEADER = ["claim", "where", "thesis", "ours", "verdict", "basis"]

Values = dict[int, float]  # seed -> number
Flags = dict[int, bool]  # seed -> censored (a run stopped by a limit, not converged)


# -- per-seed numbers out of the tables --------------------------------------------------

def _row(per_seed: dict, seed: int, table: str, match: dict[str, str]) -> tuple[list, list] | None:
    if table not in per_seed[seed]:
        return None
    header, rows = per_seed[seed][table]
    if any(k not in header for k in match):
        return None
    for r in rows:
        if all(r[header.index(k)] == v for k, v in match.items()):
            return header, r
    return None


def _column(per_seed: dict, table: str, match: dict[str, str], column: str) -> Values:
    out: Values = {}
    for seed in per_seed:
        hr = _row(per_seed, seed, table, match)
        if hr is None or column not in hr[0]:
            continue
        v = hr[1][hr[0].index(column)]
        if v is not None and not isinstance(v, str):
            out[seed] = float(v)
    return out


def _status(per_seed: dict, table: str, match: dict[str, str]) -> dict[int, str]:
    out = {}
    for seed in per_seed:
        hr = _row(per_seed, seed, table, match)
        if hr is not None and "status" in hr[0]:
            out[seed] = str(hr[1][hr[0].index("status")])
    return out


def _censored(per_seed: dict, table: str, match: dict[str, str]) -> Flags:
    """Per seed: the count is censored (a run of it stopped by a limit before converging); a
    row without a status is taken as converged."""
    return {s: st != "converged" for s, st in _status(per_seed, table, match).items()}


def _not_converged(per_seed: dict, label: str) -> str:
    st = list(_status(per_seed, "table9_sets", {"strategy": label}).values())
    bad = [s for s in st if s != "converged"]
    return f"; {label}: {bad[0]} in {len(bad)} of {len(st)} seeds" if bad else ""


# -- formatting ------------------------------------------------------------------------

def _fmt(values: Values, unit: str = "", scale: float = 1.0, nd: int = 1) -> str:
    st = seed_stats([v / scale for v in values.values()])
    if st.n == 0:
        return "-"
    if st.n == 1:
        return f"{st.mean:.{nd}f}{unit}"
    return f"{st.mean:.{nd}f}{unit} [{st.ci_low:.{nd}f}, {st.ci_high:.{nd}f}]"


def _fmt_samples(values: Values, cens: Flags) -> str:
    """Samples in M; with censored seeds, their Kaplan-Meier median beside the mean."""
    text = _fmt(values, " M", 1e6, 2)
    seeds = sorted(values)
    if values and any(cens.get(s, False) for s in seeds):
        km = V.km_median([values[s] / 1e6 for s in seeds], [cens.get(s, False) for s in seeds])
        text += f" ({km.text(lambda v: f'{v:.2f} M')})"
    return text


def _diff(a: Values, b: Values) -> Values:
    return {s: a[s] - b[s] for s in sorted(a) if s in b}


# -- the rules on per-seed values ------------------------------------------------------

def _missing(*named: tuple[str, Values]) -> V.Verdict | None:
    absent = [name for name, v in named if not v]
    if absent:
        return V.Verdict(UNDECIDABLE, f"not run: no seed has {' and '.join(absent)}")
    return None


def _directional(a: Values, b: Values, margin: float, claim: str, what: str, scale: float = 1.0,
                 cens_a: Flags | None = None, cens_b: Flags | None = None, names=("A", "B")) -> V.Verdict:
    """The claim on the per-seed difference ``a - b`` (divided by ``scale``); ``cens_a`` / ``cens_b``:
    seeds whose ``a`` / ``b`` is a lower bound (censored count)."""
    gone = _missing((names[0], a), (names[1], b))
    if gone:
        return gone
    seeds = [s for s in sorted(a) if s in b]
    st = V.default_settings()
    return V.directional([(a[s] - b[s]) / scale for s in seeds], margin, claim, st.alpha, what,
                         true_may_be_higher=any((cens_a or {}).get(s, False) for s in seeds),
                         true_may_be_lower=any((cens_b or {}).get(s, False) for s in seeds))


def _fewer_samples(fewer: Values, more: Values, cens_fewer: Flags, cens_more: Flags,
                   names: tuple[str, str]) -> V.Verdict:
    """"``names[0]`` needs fewer samples than ``names[1]``": ``more - fewer`` (M) above the margin."""
    margin = V.default_settings().margin("superiority", "samples")
    return _directional(more, fewer, margin, "above", f"{names[1]} - {names[0]} samples (M)", 1e6,
                        cens_a=cens_more, cens_b=cens_fewer, names=(names[1], names[0]))


# -- the claims ------------------------------------------------------------------------

def _sets(per_seed: dict) -> list[tuple[str, str]]:
    """(task set, plant) pairs present: per plant (the linear model first) the held-out set
    (primary), then the tuning set (secondary)."""
    seen: list[tuple[str, str]] = []
    for tables in per_seed.values():
        header, rows = tables.get("table9_sets", ([], []))
        if "task_set" not in header or "plant" not in header:
            continue
        for r in rows:
            k = (r[header.index("task_set")], r[header.index("plant")])
            if k not in seen:
                seen.append(k)
    order = {"heldout": 0, "tuning": 1}
    return sorted(seen, key=lambda k: (PLANTS[k[1]].nonlinear if k[1] in PLANTS else True, k[1],
                                       order.get(k[0], 2), k))


def _where(ts: str, plant: str) -> str:
    if ts == "heldout":
        return f"held-out set, {plant}"
    return f"{ts} set, {plant} (secondary)"


def check_claims(per_seed: dict) -> list[Claim]:
    """The thesis' claims checked on ``per_seed`` (seed -> {table name: (header, rows)} as
    tables.seed_tables makes them), in the order of the report's table."""
    st = V.default_settings()
    out: list[Claim] = []

    def error(label: str, ts: str, plant: str) -> Values:
        return _column(per_seed, "table9_sets", {"strategy": label, "task_set": ts, "plant": plant}, "error")

    for ts, plant in _sets(per_seed):
        where, primary = _where(ts, plant), ts == "heldout"
        e_hrl, e_frl, e_opt = error(HRL, ts, plant), error(FRL25, ts, plant), error(OPTIONS, ts, plant)
        # HRL tracks better than FRL25 (Table 9, Sec. VII)
        v = _directional(e_hrl, e_frl, st.margin("superiority", "tracking"), "above", "HRL - FRL25 error",
                         names=(HRL, FRL25))
        out.append(Claim("HRL tracks better than FRL (FRL25)", where, "HRL -35.3; FRL25 -103.9 (unconverged)",
                         f"HRL {_fmt(e_hrl)}; FRL25 {_fmt(e_frl)}; HRL - FRL25 {_fmt(_diff(e_hrl, e_frl))}"
                         + _not_converged(per_seed, FRL25), v.verdict, v.basis, primary))
        # options do not improve tracking over HRL (Table 8: -62.8 against -35.3)
        margin = st.margin("non_inferiority", "options_tracking")
        v = _directional(e_opt, e_hrl, margin, "below", "improvement of options (options - HRL)",
                         names=(OPTIONS, HRL))
        out.append(Claim("HRL+options does not improve tracking over HRL", where, "HRL -35.3; HRL+options -62.8",
                         f"HRL {_fmt(e_hrl)}; HRL+options {_fmt(e_opt)}; options - HRL {_fmt(_diff(e_opt, e_hrl))}",
                         v.verdict, v.basis, primary))
        # the ranking by tracking error
        out.append(_ranking({lab: error(lab, ts, plant) for lab in THESIS_RANKING}, where, primary))
        # the flat agents: the thesis' one run of each against our seeds' distribution
        for lab in FLAT:
            out.append(single_run_claim(lab, error(lab, ts, plant), where, primary,
                                        _not_converged(per_seed, lab)))
    out.append(_hrl_vs_frl25_samples(per_seed))
    # HRL+options: fewer samples than HRL (Table 9: 2.45 M against 10.35 M)
    n_hrl, n_opt = (_column(per_seed, "table9_sets", {"strategy": lab}, "samples") for lab in (HRL, OPTIONS))
    c_hrl, c_opt = (_censored(per_seed, "table9_sets", {"strategy": lab}) for lab in (HRL, OPTIONS))
    v = _fewer_samples(n_opt, n_hrl, c_opt, c_hrl, (OPTIONS, HRL))
    out.append(Claim("HRL+options needs fewer samples than HRL", "all layers (Table 9)",
                     "HRL 10.35 M; HRL+options 2.45 M",
                     f"HRL {_fmt_samples(n_hrl, c_hrl)}; HRL+options {_fmt_samples(n_opt, c_opt)}",
                     v.verdict, v.basis))
    out += _layer_claims(per_seed)
    out += _to_score_claims(per_seed)
    return out


def _to_score(per_seed: dict, label: str, threshold: float, cost: str) -> tuple[Values, Flags]:
    """Per seed: ``label``'s cost (``decisions`` or ``steps``) to a held-out score of
    ``threshold`` (efficiency.table), and whether it is censored (never reached: its whole cost)."""
    vals, cens = {}, {}
    for seed, tables in per_seed.items():
        hr = tables.get("samples_to_score")
        if hr is None:
            continue
        h, rows = hr
        for r in rows:
            if r[h.index("strategy")] == label and float(r[h.index("threshold")]) == float(threshold):
                vals[seed], cens[seed] = float(r[h.index(cost)]), not bool(r[h.index("reached")])
    return vals, cens


def _to_score_claims(per_seed: dict) -> list[Claim]:
    """The thesis's sample-efficiency claims tested on samples to a held-out score (issue 21
    item 1; efficiency.py): per threshold of verdicts.toml, the seeds' costs to reach it,
    censored where a controller never did, compared by the log-rank test (verdicts.sooner). In
    decisions (the thesis's count) and, where they differ (options), in plant steps. Seeds
    without the held-out curves (runs trained before them): no rows."""
    if not any("samples_to_score" in t for t in per_seed.values()):
        return []
    out = []
    pairs = ((HRL, FRL25, "HRL needs fewer samples than FRL (FRL25)", "HRL 10.35 M; FRL25 119.9 M (unconverged)"),
             (OPTIONS, HRL, "HRL+options needs fewer samples than HRL", "HRL 10.35 M; HRL+options 2.45 M"))
    for fewer, more, claim, thesis in pairs:
        for t in V.default_settings().thresholds:
            for cost in ("decisions", "steps"):
                if cost == "steps" and OPTIONS not in (fewer, more):
                    continue  # one decision per plant step for both: the same numbers
                a, ca = _to_score(per_seed, fewer, t, cost)
                b, cb = _to_score(per_seed, more, t, cost)
                seeds = sorted(set(a) & set(b))
                if not seeds:
                    continue
                v = V.sooner([a[s] for s in seeds], [ca[s] for s in seeds], [b[s] for s in seeds],
                             [cb[s] for s in seeds], (fewer, more))
                ka = V.km_median([a[s] for s in seeds], [ca[s] for s in seeds])
                kb = V.km_median([b[s] for s in seeds], [cb[s] for s in seeds])
                unit = "decisions" if cost == "decisions" else "plant steps"
                where = f"to a held-out score of {t:g}, in {unit} (training plant)"
                ours = f"{fewer} {ka.text(_millions)}; {more} {kb.text(_millions)}"
                out.append(Claim(claim, where, thesis, ours, v.verdict, v.basis))
    return out


def _millions(v: float) -> str:
    return f"{v / 1e6:.1f} M"


# -- the flat agents: one thesis run against our seeds' distribution (issue 21 item 5) -----

#: the flat strategies, whose thesis scores are one run each (Table 8/9), in the report's order
FLAT = (FRL97711, FRL25)

# The rule for the flat agents, fixed by issue 21 item 5 before the verdicts it gives were computed
# (like the margins of f16rl/data/verdicts.toml; that file's loader accepts no key for it, so it is
# here). The thesis trained ONE agent of each flat strategy (Table 8/9: FRL97711 -47.7, FRL25
# -103.9); comparing that one run with our ten-seed mean tests nothing (one run has no spread), so
# the question is whether it is a run our seeds' distribution would produce. With
#   P_weak   = scipy.stats.percentileofscore(ours, thesis, kind="weak")    (% of seeds <= thesis)
#   P_strict = scipy.stats.percentileofscore(ours, thesis, kind="strict")  (% of seeds <  thesis)
# (Eq. 10 scores: higher is better; P_weak is the percentile the claim names):
#   "reproduced"   the thesis's run lies within the central SINGLE_RUN_CENTRAL (90 %) of our seeds,
#                  the 5th-95th percentile: at least 5 % of our seeds score at or below it
#                  (P_weak >= 5) and at least 5 % at or above it (100 - P_strict >= 5; a tie with a
#                  seed counts on both sides, so the rule is the same read from either end);
#   "contradicted" outside it: the thesis's run worse (P_weak < 5) or better (100 - P_strict < 5)
#                  than more than 95 % of our seeds;
#   "not decidable with these seeds" with fewer than SINGLE_RUN_MIN_SEEDS (10) seeds.
# What the rule costs: with n seeds the central 90 % is at most the seeds' range (at 10 to 20
# seeds exactly min .. max), and a run drawn from our own distribution falls outside the range of
# n exchangeable seeds with probability 2 / (n + 1): 18 % at 10 seeds, 9.5 % at 20. Below 10 seeds
# that false "contradicted" rate passes 20 %, hence the minimum. "Reproduced" says the thesis's run
# is a plausible draw of our training, not that the two distributions are the same.
SINGLE_RUN_CENTRAL = 0.90
SINGLE_RUN_MIN_SEEDS = 10


def _finite(values) -> np.ndarray:
    x = np.asarray(values, dtype=float).ravel()
    if not np.all(np.isfinite(x)):
        raise ValueError("per-seed scores must be finite numbers")
    return x


def thesis_single_runs() -> dict[str, float]:
    """The thesis's one run of each flat strategy: its Table 8/9 tracking error (data/paper_results.toml,
    ``[table9]`` ``error``, the average of Table 8's six tests), by display label."""
    t9 = paper_results()["table9"]
    return {lab: float(t9[lab]["error"]) for lab in FLAT}


def weak_percentile(values: Sequence[float], score: float) -> float:
    """The percentile of ``score`` among ``values``: the % of them at or below it
    (``scipy.stats.percentileofscore``, ``kind="weak"``)."""
    from scipy import stats

    return float(stats.percentileofscore(_finite(values), float(score), kind="weak"))


def ordinal(p: float) -> str:
    """A percentile as an ordinal, rounded to a whole number: 90 -> "90th", 1 -> "1st", 33.3 -> "33rd"."""
    k = int(round(p))
    suffix = "th" if 10 <= k % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(k % 10, "th")
    return f"{k}{suffix}"


def percentile_phrase(values: Sequence[float], thesis: float) -> str:
    """"the thesis's run is at the Pth percentile of ours" (P: :func:`weak_percentile`)."""
    return f"the thesis's run is at the {ordinal(weak_percentile(values, thesis))} percentile of ours"


@dataclass(frozen=True)
class SingleRun:
    """Where one thesis run lies among our seeds."""

    n: int  # seeds
    at_or_below: int  # seeds scoring at or below the thesis's run
    at_or_above: int  # seeds scoring at or above it
    percentile: float  # weak: 100 * at_or_below / n (nan without seeds)
    verdict: V.Verdict


def single_run(values: Sequence[float], thesis: float, central: float = SINGLE_RUN_CENTRAL,
               min_seeds: int = SINGLE_RUN_MIN_SEEDS) -> SingleRun:
    """The thesis's one run (``thesis``) among our per-seed ``values`` and the verdict of the rule
    above: reproduced inside the central ``central`` of our seeds, contradicted outside, not
    decidable with fewer than ``min_seeds`` seeds."""
    from scipy import stats

    if not 0.0 < central < 1.0:
        raise ValueError(f"the central share is in (0, 1) (got {central})")
    x = _finite(values)
    n = int(x.size)
    if not np.isfinite(thesis):
        raise ValueError(f"the thesis's score is a finite number (got {thesis})")
    if n == 0:
        return SingleRun(0, 0, 0, float("nan"), V.Verdict(UNDECIDABLE, "not run: no seed"))
    p_weak = float(stats.percentileofscore(x, thesis, kind="weak"))
    p_strict = float(stats.percentileofscore(x, thesis, kind="strict"))
    below, above = int((x <= thesis).sum()), int((x >= thesis).sum())
    tail = round(100.0 * (1.0 - central) / 2.0, 9)  # 5 (not 4.999...) for 0.90
    lo_pct, hi_pct = tail, 100.0 - tail
    where = (f"{ordinal(p_weak)} percentile (percentileofscore, kind=\"weak\"): {below} of {n} seeds score at or "
             f"below the thesis's {thesis:g}, {above} at or above it; our seeds {x.min():.1f} .. {x.max():.1f}, "
             f"median {float(np.median(x)):.1f}")
    rule = (f"rule (fixed before the results): reproduced inside the central {central * 100:g} % of our seeds "
            f"({lo_pct:g}th-{hi_pct:g}th percentile), contradicted outside, at least {min_seeds} seeds")
    if n < min_seeds:
        return SingleRun(n, below, above, p_weak, V.Verdict(
            UNDECIDABLE, f"{n} seed{'s' if n != 1 else ''}, fewer than {min_seeds}: {where}; {rule}"))
    if p_weak < tail:  # hardly a seed at or below it: the thesis's run worse than nearly all of ours
        verdict = V.Verdict(CONTRADICTED, f"{where}: below the central {central * 100:g} %, worse than more than "
                                          f"{hi_pct:g} % of our seeds; {rule}")
    elif 100.0 - p_strict < tail:  # hardly a seed at or above it: better than nearly all of ours
        verdict = V.Verdict(CONTRADICTED, f"{where}: above the central {central * 100:g} %, better than more than "
                                          f"{hi_pct:g} % of our seeds; {rule}")
    else:
        verdict = V.Verdict(REPRODUCED, f"{where}: inside the central {central * 100:g} %; {rule}")
    return SingleRun(n, below, above, p_weak, verdict)


def single_run_verdict(values: Sequence[float], thesis: float, central: float = SINGLE_RUN_CENTRAL,
                       min_seeds: int = SINGLE_RUN_MIN_SEEDS) -> V.Verdict:
    """The verdict of :func:`single_run`."""
    return single_run(values, thesis, central, min_seeds).verdict


def single_run_claim(label: str, errors: Values, where: str, primary: bool = True, note: str = "",
                     thesis: float | None = None) -> Claim:
    """The claim on a flat strategy's thesis score (one run) against our per-seed ``errors``
    (seed -> Table 9 ``error``) in one task set and plant; ``note``: e.g. its runs' status."""
    thesis = thesis_single_runs()[label] if thesis is None else float(thesis)
    title = f"{label}: the thesis's one run lies within our seeds' distribution"
    theirs = f"{label} {thesis:g} (one run; Table 8 average over its six tests, linear model)"
    if not errors:
        return Claim(title, where, theirs, "not run", UNDECIDABLE, f"not run: no seed has {label}", primary)
    r = single_run(list(errors.values()), thesis)
    ours = (f"{percentile_phrase(list(errors.values()), thesis)} ({r.at_or_below} of {r.n} seeds at or below it); "
            f"{label} {_fmt(errors)}" + note)
    return Claim(title, where, theirs, ours, r.verdict.verdict, r.verdict.basis, primary)


def _hrl_vs_frl25_samples(per_seed: dict) -> Claim:
    """HRL: fewer samples than FRL25 (Table 9). In a seed where FRL25 stopped at its fixed thesis
    stop the comparison holds by construction (HRL's safety budgets sum below that stop): such
    seeds are no evidence and are left out of the test; every seed so: the construction label."""
    n_hrl, n_frl = (_column(per_seed, "table9_sets", {"strategy": lab}, "samples") for lab in (HRL, FRL25))
    c_hrl, c_frl = (_censored(per_seed, "table9_sets", {"strategy": lab}) for lab in (HRL, FRL25))
    frl_status = _status(per_seed, "table9_sets", {"strategy": FRL25})
    ours = f"HRL {_fmt_samples(n_hrl, c_hrl)}; FRL25 {_fmt_samples(n_frl, c_frl)}" + _not_converged(per_seed, FRL25)
    seeds = [s for s in sorted(n_hrl) if s in n_frl]
    built = [s for s in seeds if "thesis stop" in frl_status.get(s, "") and n_hrl[s] < n_frl[s]]
    claim = ("HRL needs fewer samples than FRL (FRL25)", "all layers (Table 9)",
             "HRL 10.35 M; FRL25 119.9 M (unconverged)", ours)
    if not built:
        v = _fewer_samples(n_hrl, n_frl, c_hrl, c_frl, (HRL, FRL25))
        return Claim(*claim, v.verdict, v.basis)
    budgets = _THESIS_BUDGET_FACTOR * sum(n for (_, n), _ in _T7.values())
    stop = max(n_frl[s] for s in built) / 1e6
    reason = (f"FRL25 stops at the thesis' fixed {stop:.4g} M (Table 6), where it stopped unconverged in "
              f"{len(built)} of {len(seeds)} seeds; HRL's runs stop by the 98 % rule or at their safety budgets, whose "
              f"sum under the thesis protocol ({_THESIS_BUDGET_FACTOR} x the thesis' layer samples: {budgets:.4g} M) "
              "is below it, so there HRL's count cannot reach FRL25's whatever HRL learns")
    if len(built) == len(seeds):
        v = V.by_construction(reason)
        return Claim(*claim, v.verdict, v.basis)
    rest = [s for s in seeds if s not in built]  # the seeds where the comparison is a measurement
    v = _fewer_samples({s: n_hrl[s] for s in rest}, {s: n_frl[s] for s in rest}, c_hrl, c_frl, (HRL, FRL25))
    return Claim(*claim, v.verdict, f"{v.basis}; the other seeds left out: {reason}")


def _ranking(errs: dict[str, Values], where: str, primary: bool) -> Claim:
    title = "ranking by tracking error: HRL, FRL97711, HRL+options, FRL25"
    thesis = "HRL -35.3 > FRL97711 -47.7 > HRL+options -62.8 > FRL25 -103.9"
    absent = [k for k in THESIS_RANKING if not errs.get(k)]
    if absent:
        return Claim(title, where, thesis, "not every strategy run", UNDECIDABLE,
                     f"not run: no seed has {', '.join(absent)}", primary)
    means = {k: seed_stats(list(v.values())).mean for k, v in errs.items()}
    text = " > ".join(f"{k} {_fmt(errs[k])}" for k in sorted(THESIS_RANKING, key=lambda k: -means[k]))
    seeds = sorted(set.intersection(*(set(errs[k]) for k in THESIS_RANKING)))
    st = V.default_settings()
    r = V.ranking({k: [errs[k][s] for s in seeds] for k in THESIS_RANKING}, THESIS_RANKING, st.alpha, st.correction)
    return Claim(title, where, thesis, text, r.verdict.verdict, r.verdict.basis, primary)


#: Table 7 of the thesis: (score, samples M) per layer, HRL and HRL+options
_T7 = {"q_delta_e": ((-6.93, 2.39), (-6.63, 1.27)), "gamma_q": ((-9.82, 4.29), (-11.69, 0.43)),
       "h_gamma": ((-24.33, 3.67), (-28.79, 0.75))}


def _layer_claims(per_seed: dict) -> list[Claim]:
    st = V.default_settings()
    out = []

    def t7(label: str, layer: str, column: str) -> Values:
        return _column(per_seed, "table7", {"strategy": label, "layer": layer_label(layer)}, column)

    def cens(label: str, layer: str) -> Flags:
        return _censored(per_seed, "table7", {"strategy": label, "layer": layer_label(layer)})

    ratio: dict[str, Values] = {}
    for layer in LAYERS:
        lab = layer_label(layer)
        (ts_h, tn_h), (ts_o, tn_o) = _T7[layer]
        nh, no = t7(HRL, layer, "ours_samples_mean"), t7(OPTIONS, layer, "ours_samples_mean")
        sh, so = t7(HRL, layer, "ours_score_mean"), t7(OPTIONS, layer, "ours_score_mean")
        ch, co = cens(HRL, layer), cens(OPTIONS, layer)
        ratio[layer] = {s: no[s] / nh[s] for s in sorted(no) if s in nh and nh[s]}
        v = _fewer_samples(no, nh, co, ch, (OPTIONS, HRL))
        out.append(Claim("Table 7: HRL+options needs fewer samples than HRL", lab,
                         f"HRL {tn_h} M; HRL+options {tn_o} M",
                         f"HRL {_fmt_samples(nh, ch)}; HRL+options {_fmt_samples(no, co)}", v.verdict, v.basis))
        ours = f"HRL {_fmt(sh, nd=2)}; HRL+options {_fmt(so, nd=2)}; HRL - options {_fmt(_diff(sh, so), nd=2)}"
        if layer == "q_delta_e":  # "roughly equal on the first layer"
            margin = st.margin("equivalence", "table7_q_delta_e_score")
            seeds = [s for s in sorted(sh) if s in so]
            v = _missing((HRL, sh), (OPTIONS, so)) or V.equivalence(
                [sh[s] for s in seeds], [so[s] for s in seeds], margin, st.alpha, "HRL - options score")
            out.append(Claim("Table 7: HRL and HRL+options score roughly equal", lab, f"HRL {ts_h}; HRL+options {ts_o}",
                             ours, v.verdict, v.basis))
        else:  # "options scores lower across the board"
            v = _directional(sh, so, st.margin("superiority", "table7_score"), "above", "HRL - options score",
                             names=(HRL, OPTIONS))
            out.append(Claim("Table 7: HRL scores better than HRL+options", lab, f"HRL {ts_h}; HRL+options {ts_o}",
                             ours, v.verdict, v.basis))
    # "the large decrease in samples with options, most apparent in the second layer": the
    # gamma - q ratio options / HRL below the smaller of the other two
    gq, others = ratio["gamma_q"], (ratio["q_delta_e"], ratio["h_gamma"])
    smaller = {s: min(o[s] for o in others) for s in gq if all(s in o for o in others)}
    c_opt = {layer: cens(OPTIONS, layer) for layer in LAYERS}
    c_hrl = {layer: cens(HRL, layer) for layer in LAYERS}
    # a censored count is a lower bound: options' in gamma - q (HRL's elsewhere) can only lower the
    # true difference, options' elsewhere (HRL's in gamma - q) only raise it
    lower = {s: c_opt["gamma_q"].get(s, False) or any(c_hrl[x].get(s, False) for x in ("q_delta_e", "h_gamma"))
             for s in smaller}
    higher = {s: c_hrl["gamma_q"].get(s, False) or any(c_opt[x].get(s, False) for x in ("q_delta_e", "h_gamma"))
              for s in smaller}
    v = _directional(smaller, gq, st.margin("superiority", "samples_ratio"), "above",
                     "smaller other layer's ratio - gamma - q ratio", cens_a=higher, cens_b=lower,
                     names=("the other layers' ratios", "the gamma - q ratio"))
    out.append(Claim("Table 7: options save the most samples in the gamma - q layer", "options / HRL samples per layer",
                     "0.53 (q - delta_e), 0.10 (gamma - q), 0.20 (h - gamma)",
                     ", ".join(f"{_fmt(ratio[lay], nd=2)} ({layer_label(lay)})" for lay in LAYERS),
                     v.verdict, v.basis))
    return out


def claims_table(per_seed: dict) -> tuple[list[str], list[list[str]]]:
    return HEADER, [c.row() for c in check_claims(per_seed)]
