"""Issue 21: the statistical rules of f16rl.experiments.common.verdicts on known inputs.

Every rule is checked on numbers whose answer is known by hand (or by the textbook formula it
implements), so that each test fails if its rule breaks: TOST (equivalent, contradicted,
undecidable, and the same decision as the 90 % interval), the one-sided directional rule with a
margin and with censored inputs, Holm's adjusted p-values and the pairwise ranking, the
Kaplan-Meier median with censoring (reached and not reached), samples-to-threshold on a synthetic
curve, the interquartile mean, the construction label, and the settings file's checks."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from f16rl.errors import ConfigError
from f16rl.experiments.common import verdicts as V


def _paired(diffs, base=None):
    """(a, b) with a - b = diffs (b an arbitrary per-seed baseline: pairing removes it)."""
    d = np.asarray(diffs, float)
    b = np.linspace(-30.0, -10.0, d.size) if base is None else np.asarray(base, float)
    return b + d, b


# -- the verdicts ------------------------------------------------------------------------------

def test_the_four_verdicts_and_the_construction_label():
    assert V.VERDICTS == ("reproduced", "contradicted", "not decidable with these seeds", "holds by construction")
    v = V.by_construction("FRL25's fixed stop is above the sum of HRL's budgets")
    assert v.verdict == V.CONSTRUCTION == "holds by construction"
    assert v.basis == "FRL25's fixed stop is above the sum of HRL's budgets"  # the reason is shown
    with pytest.raises(ValueError, match="reason"):
        V.by_construction("  ")
    with pytest.raises(ValueError, match="verdict is one of"):
        V.Verdict("not reproduced (no difference shown)", "")


# -- equivalence (TOST) --------------------------------------------------------------------------

def test_tost_equivalent_contradicted_and_undecidable():
    # differences 0.01 .. 0.02 around 0: well inside +/- 0.3
    a, b = _paired([0.01, -0.01, 0.02, -0.02, 0.0])
    assert V.equivalence(a, b, 0.3).verdict == V.REPRODUCED
    # a gap of about 1 with little spread: its 90 % interval lies wholly outside +/- 0.3
    a, b = _paired([1.0, 1.1, 0.9, 1.05, 0.95])
    v = V.equivalence(a, b, 0.3)
    assert v.verdict == V.CONTRADICTED and "wholly outside +/- 0.3" in v.basis
    # mean 0 but a wide interval: the old rule ("the 95 % CI contains 0") called this reproduced
    d = [0.5, -0.5, 0.2, -0.3, 0.1]
    a, b = _paired(d)
    v = V.equivalence(a, b, 0.3)
    assert v.verdict == V.UNDECIDABLE
    lo, hi = stats.ttest_1samp(d, 0.0).confidence_interval(0.90)  # the interval shown is the 90 % one
    assert f"90 % CI [{lo:.3g}, {hi:.3g}]" in v.basis and lo < -0.3 and hi > 0.3 > 0 > lo


def test_tost_decides_as_the_90_percent_interval_inside_the_margin():
    d = np.array([0.12, 0.05, 0.2, 0.08, 0.15, 0.1])
    lo, hi = stats.ttest_1samp(d, 0.0).confidence_interval(0.90)
    a, b = _paired(d)
    assert V.equivalence(a, b, hi * 1.001).verdict == V.REPRODUCED  # the interval just inside
    assert V.equivalence(a, b, hi * 0.999).verdict == V.UNDECIDABLE  # just not inside (and not wholly outside)
    assert V.equivalence(a, b, lo * 0.999).verdict == V.CONTRADICTED  # wholly above the margin
    # statsmodels' TOST p is the larger of the two one-sided t-tests' p
    from statsmodels.stats.weightstats import ttost_paired

    p_low = stats.ttest_1samp(d, -0.3, alternative="greater").pvalue
    p_upp = stats.ttest_1samp(d, 0.3, alternative="less").pvalue
    assert ttost_paired(a, b, -0.3, 0.3)[0] == pytest.approx(max(p_low, p_upp), rel=1e-9)


def test_more_seeds_do_not_turn_a_small_gap_into_not_equal():
    """A gap well inside the margin stays "equal" as seeds are added (under the old rule, whether
    the interval contains 0, every equality claim fails once there are enough seeds)."""
    rng = np.random.default_rng(21)
    d = 0.1 + rng.normal(0.0, 0.2, 200)  # a real gap of 0.1, margin 0.3
    a, b = _paired(d)
    assert stats.ttest_1samp(d, 0.0).confidence_interval(0.95).low > 0  # "the CI excludes 0"
    assert V.equivalence(a, b, 0.3).verdict == V.REPRODUCED


def test_tost_degenerate_inputs():
    a, b = _paired([0.1, 0.1, 0.1])  # no spread: inside for certain
    assert V.equivalence(a, b, 0.3).verdict == V.REPRODUCED
    a, b = _paired([0.5, 0.5, 0.5])
    assert V.equivalence(a, b, 0.3).verdict == V.CONTRADICTED
    v = V.equivalence([1.0], [1.2], 0.3)  # one seed: no interval
    assert v.verdict == V.UNDECIDABLE and "1 seed" in v.basis and "-0.2" in v.basis
    with pytest.raises(ValueError, match="> 0"):
        V.equivalence([1.0, 2.0], [1.0, 2.0], 0.0)
    with pytest.raises(ValueError, match="paired"):
        V.equivalence([1.0, 2.0], [1.0], 0.3)


# -- directional (one-sided against a margin) ------------------------------------------------

def test_directional_better_than():
    v = V.directional([1.0, 2.0, 3.0], 0.0, "above")  # t = 2 / (1 / sqrt 3) = 3.464, 2 dof: p = 0.0371
    assert v.verdict == V.REPRODUCED and "p = 0.037" in v.basis
    assert stats.ttest_1samp([1.0, 2.0, 3.0], 0.0, alternative="greater").pvalue == pytest.approx(0.03709, abs=1e-5)
    assert V.directional([-1.0, -2.0, -3.0], 0.0, "above").verdict == V.CONTRADICTED
    assert V.directional([2.0, -1.0, 0.5, -0.8], 0.0, "above").verdict == V.UNDECIDABLE
    # against a margin: 0.4-0.6 better is shown above 0 but below a margin of 1
    assert V.directional([0.5, 0.6, 0.4], 0.0, "above").verdict == V.REPRODUCED
    assert V.directional([0.5, 0.6, 0.4], 1.0, "above").verdict == V.CONTRADICTED
    # level: p = 0.037 passes at alpha 0.05, not at 0.01
    assert V.directional([1.0, 2.0, 3.0], 0.0, "above", alpha=0.01).verdict == V.UNDECIDABLE


def test_does_not_improve_needs_the_improvement_shown_below_the_margin():
    # improvements within +/- 0.1: shown below a margin of 1
    assert V.directional([0.1, -0.1, 0.05, 0.0, -0.05], 1.0, "below").verdict == V.REPRODUCED
    # improved by about 3: shown above the margin
    v = V.directional([3.0, 3.5, 2.5, 3.2, 2.8], 1.0, "below")
    assert v.verdict == V.CONTRADICTED and "shown above 1" in v.basis
    # nothing detected (the interval contains 0) is not "does not improve": the interval reaches past 1
    d = [0.5, 2.5, -1.0, 1.5, 0.3]
    lo, hi = stats.ttest_1samp(d, 0.0).confidence_interval(0.90)
    assert lo < 0 < 1 < hi
    assert V.directional(d, 1.0, "below").verdict == V.UNDECIDABLE


def test_directional_on_censored_differences():
    d = [1.0, 2.0, 3.0]  # shown above 0
    # the true differences may be lower (the claimed-smaller count is a lower bound): not concluded
    v = V.directional(d, 0.0, "above", true_may_be_lower=True)
    assert v.verdict == V.UNDECIDABLE and "censored" in v.basis
    # may only be higher: the conclusion stands
    assert V.directional(d, 0.0, "above", true_may_be_higher=True).verdict == V.REPRODUCED
    # the mirror: shown below, the true ones may be higher
    assert V.directional([-1.0, -2.0, -3.0], 0.0, "above", true_may_be_higher=True).verdict == V.UNDECIDABLE
    assert V.directional([-1.0, -2.0, -3.0], 0.0, "above", true_may_be_lower=True).verdict == V.CONTRADICTED


def test_directional_degenerate_inputs():
    assert V.directional([0.3, 0.3, 0.3], 0.0, "above").verdict == V.REPRODUCED  # no spread
    assert V.directional([0.0, 0.0, 0.0], 0.0, "above").verdict == V.UNDECIDABLE  # exactly on the margin
    v = V.directional([4.0], 0.0, "above", what="HRL - FRL25")
    assert v.verdict == V.UNDECIDABLE and "the seed's HRL - FRL25 +4" in v.basis
    assert V.directional([], 0.0).verdict == V.UNDECIDABLE
    with pytest.raises(ValueError, match="above"):
        V.directional([1.0, 2.0], 0.0, "greater")


# -- Holm and the ranking ------------------------------------------------------------------------

def test_holm_adjusted_p_values_by_hand():
    # sorted 0.005, 0.01, 0.03, 0.04 times 4, 3, 2, 1 = 0.02, 0.03, 0.06, 0.04; then the running
    # maximum: 0.02, 0.03, 0.06, 0.06; back in the input's order
    reject, adj = V.adjust_pvalues([0.01, 0.04, 0.03, 0.005])
    np.testing.assert_allclose(adj, [0.03, 0.06, 0.06, 0.02], rtol=1e-12)
    assert reject.tolist() == [True, False, False, True]
    reject, adj = V.adjust_pvalues([0.001, 0.2, 0.02])  # 0.003, 0.04, 0.2
    np.testing.assert_allclose(adj, [0.003, 0.2, 0.04], rtol=1e-12)
    assert reject.tolist() == [True, False, True]
    np.testing.assert_allclose(V.adjust_pvalues([0.6, 0.9])[1], [1.0, 1.0])  # capped at 1
    with pytest.raises(ValueError, match="method"):
        V.adjust_pvalues([0.01], method="fdr_bh")


def _ranked():
    a = np.array([10.0, 11.0, 12.0, 13.0, 14.0])
    b = a - np.array([1.0, 0.3, 1.5, 0.2, 0.9])  # a > b, raw p 0.031
    c = b - np.array([5.0, 5.1, 4.9, 5.05, 4.95])  # b >> c
    d = c - np.array([1.0, 0.2, 1.5, 0.1, 0.9])  # c > d, raw p 0.048
    return {"a": a, "b": b, "c": c, "d": d}


def test_ranking_separates_pairs_by_holm_adjusted_paired_tests():
    vals = _ranked()
    r = V.ranking(vals, ["a", "b", "c", "d"])
    by = {(t.better, t.worse): t for t in r.pairs}
    assert len(r.pairs) == 6
    for (x, y), t in by.items():  # each pair's p is scipy's paired t-test
        assert t.p == pytest.approx(stats.ttest_rel(vals[x], vals[y]).pvalue, rel=1e-12)
    np.testing.assert_allclose([t.p_adjusted for t in r.pairs], V.adjust_pvalues([t.p for t in r.pairs])[1])
    # a > b and c > d pass at 0.05 alone (p 0.031, 0.048) but not after Holm (both 2 x 0.031 = 0.062)
    assert by[("a", "b")].p < 0.05 and by[("c", "d")].p < 0.05
    assert by[("a", "b")].p_adjusted == pytest.approx(2 * by[("a", "b")].p, rel=1e-12)
    assert not by[("a", "b")].separated and not by[("c", "d")].separated
    assert r.verdict.verdict == V.UNDECIDABLE
    assert "not separated: a / b" in r.verdict.basis and "c / d" in r.verdict.basis
    assert all(t.as_claimed for k, t in by.items() if k not in (("a", "b"), ("c", "d")))


def test_ranking_verdicts():
    vals = _ranked()
    vals["a"] = vals["a"] + 2.0  # a clearly above b now
    vals["d"] = vals["d"] - 2.0
    assert V.ranking(vals, ["a", "b", "c", "d"]).verdict.verdict == V.REPRODUCED
    r = V.ranking(vals, ["b", "a", "c", "d"])  # claims b above a: separated the other way
    assert r.verdict.verdict == V.CONTRADICTED and "the opposite: a > b" in r.verdict.basis
    one = V.ranking({"a": [1.0], "b": [2.0]}, ["a", "b"])
    assert one.verdict.verdict == V.UNDECIDABLE and "(b > a) is not the claimed one" in one.verdict.basis
    with pytest.raises(ValueError, match="order"):
        V.ranking(vals, ["a", "a"])


# -- Kaplan-Meier -----------------------------------------------------------------------------

def test_kaplan_meier_median_with_censoring():
    # times 1..7, censored at 2, 5, 7. S: 1 -> 6/7; 3 -> 6/7 * 4/5 = 0.686; 4 -> * 3/4 = 0.514;
    # 6 -> * 1/2 = 0.257: the median is 6 (the plain median of the numbers, ignoring censoring, is 4)
    km = V.km_median([1, 2, 3, 4, 5, 6, 7], [False, True, False, False, True, False, True])
    assert km.reached and km.median == 6.0 and km.n == 7 and km.censored == 3
    assert km.text() == "KM median 6, 3 of 7 censored"
    # no censoring: the ordinary one, the smallest count with S <= 0.5 (S(2) = 0.5)
    assert V.km_median([4.0, 1.0, 3.0, 2.0], [False] * 4).median == 2.0


def test_kaplan_meier_median_not_reached():
    # one event at 1 of four: S stays 3/4, the median is not reached by the largest count, 4
    km = V.km_median([1.0, 2.0, 3.0, 4.0], [False, True, True, True])
    assert not km.reached and math.isnan(km.median) and km.bound == 4.0
    assert km.text(lambda v: f"{v:.2f} M") == "KM median not reached by 4.00 M, 3 of 4 censored"
    every = V.km_median([119.9, 119.9, 119.9], [True] * 3)  # FRL25 at its stop in every seed
    assert not every.reached and every.text() == "KM median not reached by 120, 3 of 3 censored"
    assert V.km_median([], []).text() == "no data"
    with pytest.raises(ValueError, match="flag"):
        V.km_median([1.0, 2.0], [True])


# -- samples to threshold ---------------------------------------------------------------------

def test_samples_to_threshold_on_a_synthetic_curve():
    steps = [0, 100_000, 200_000, 300_000, 400_000]
    scores = [-80.0, -50.0, -39.9, -30.0, -41.0]  # reaches -40 at 200,000, dips back later
    assert V.samples_to_threshold(steps, scores, -40.0) == V.Crossing(200_000.0, False)
    assert V.samples_to_threshold(steps, scores, -30.0) == V.Crossing(300_000.0, False)  # reaching = equal too
    assert V.samples_to_threshold(steps, scores, -90.0) == V.Crossing(0.0, False)
    assert V.samples_to_threshold(steps, scores, -25.0) == V.Crossing(400_000.0, True)  # never: censored
    with pytest.raises(ValueError, match="one score per evaluation"):
        V.samples_to_threshold(steps, scores[:-1], -40.0)
    with pytest.raises(ValueError, match="non-decreasing"):
        V.samples_to_threshold([0, 200, 100], [-50.0, -40.0, -30.0], -40.0)


def test_samples_to_score_is_the_kaplan_meier_median_over_runs():
    curves = [([0, 10, 20, 30], [-60.0, -45.0, -35.0, -20.0]),  # -40 at 20, -25 at 30
              ([0, 10, 20, 30], [-50.0, -38.0, -30.0, -28.0]),  # -40 at 10, -25 never (censored at 30)
              ([0, 10, 20, 30, 40], [-70.0, -60.0, -50.0, -45.0, -41.0])]  # neither (censored at 40)
    out = V.samples_to_score(curves, [-40.0, -25.0])
    # -40: 10 (event), 20 (event), 40 (censored): S(10) = 2/3, S(20) = 1/3 -> median 20
    assert out[-40.0].reached and out[-40.0].median == 20.0 and out[-40.0].censored == 1
    # -25: 30 (event), 30 (censored), 40 (censored): S(30) = 2/3 -> not reached by 40
    assert not out[-25.0].reached and out[-25.0].bound == 40.0
    assert sorted(V.samples_to_score(curves)) == [-40.0, -25.0, -15.0]  # the settings' thresholds


# -- the aggregate ----------------------------------------------------------------------------

def test_iqm_of_a_known_array_and_its_seeded_interval():
    x = np.arange(1.0, 9.0)  # 1..8: the middle half 3, 4, 5, 6, mean 4.5
    a = V.iqm(x, reps=500, seed=3)
    assert a.point == pytest.approx(4.5) == pytest.approx(stats.trim_mean(x, 0.25))
    assert a.low <= a.point <= a.high and a.low >= 1.0 and a.high <= 8.0
    np.random.seed(99)  # whatever numpy's global generator holds before: the same interval, its state kept
    assert V.iqm(x, reps=500, seed=3) == a
    np.random.seed(99)
    drawn = np.random.random()
    np.random.seed(99)
    V.iqm(x, reps=500, seed=3)
    assert np.random.random() == drawn
    other = [V.iqm(x, reps=500, seed=s) for s in range(4, 10)]  # the seed is what sets the interval
    assert any((o.low, o.high) != (a.low, a.high) for o in other)
    assert V.iqm(x[::-1], reps=500, seed=3).point == a.point
    runs_tasks = np.array([[1.0, 10.0], [2.0, 20.0], [3.0, 30.0], [4.0, 40.0]])  # runs x tasks: over all cells
    assert V.iqm(runs_tasks, reps=200, seed=0).point == pytest.approx(stats.trim_mean(runs_tasks.ravel(), 0.25))
    assert a.text() == f"IQM 4.5 [{a.low:.1f}, {a.high:.1f}]"
    with pytest.raises(ValueError, match="two or more runs"):
        V.iqm([1.0], reps=200)


# -- the settings file ------------------------------------------------------------------------

def test_the_packaged_settings():
    st = V.load_settings()
    assert st.alpha == 0.05 and st.correction == "holm" and st.thresholds == (-40.0, -25.0, -15.0)
    assert st.margin("equivalence", "table7_q_delta_e_score") == 0.30  # the thesis' own gap 6.93 - 6.63
    assert st.margin("non_inferiority", "options_tracking") == pytest.approx(0.05 * 35.3)
    assert st.margin("superiority", "tracking") == 0.0
    assert (st.confidence, st.bootstrap_seed) == (0.95, 0)
    with pytest.raises(ConfigError, match=r"\[equivalence\] nothing: missing"):
        st.margin("equivalence", "nothing")


_GOOD = """[tests]
alpha = 0.05
correction = "holm"
[equivalence]
x = 0.3
"""


@pytest.mark.parametrize("edit, message", [
    (("alpha = 0.05", "alpha = 0.7"), r"\[tests\] alpha: expected a number in \(0.0, 0.5\), got 0.7"),
    (("alpha = 0.05", "alpha = true"), r"\[tests\] alpha: expected a number"),
    (('correction = "holm"', 'correction = "fdr"'), r"\[tests\] correction: expected one of holm"),
    (("x = 0.3", "x = 0.0"), r"\[equivalence\] x: expected a number > 0.0, got 0.0"),
    (("x = 0.3", "x = nan"), r"\[equivalence\] x: expected a number > 0.0, got nan"),
    (("[equivalence]", "[superiority]\ny = -0.1\n[equivalence]"), r"\[superiority\] y: expected a number >= 0.0"),
    (("[equivalence]", "[samples_to_score]\nthresholds = [-40, 15]\n[equivalence]"),
     r"\[samples_to_score\] thresholds: expected a non-empty list of numbers <= 0"),
    (("[equivalence]", "[samples_to_score]\nthresholds = [-40, -40]\n[equivalence]"), r"none twice"),
    (("[equivalence]", "[aggregate]\nbootstrap_reps = 5\n[equivalence]"),
     r"\[aggregate\] bootstrap_reps: expected an integer in \[100, 1000000\]"),
    (("[equivalence]", "[aggregate]\nconfidence = 1.0\n[equivalence]"), r"\[aggregate\] confidence"),
    (("[tests]", "[margins]\nz = 1\n[tests]"), r"margins: unknown key"),
    (('correction = "holm"\n', ""), r"\[tests\] correction: missing"),
    (("alpha = 0.05", "alpha = 0.05\nlevel = 2"), r"\[tests\] level: unknown key"),
    (('[tests]\nalpha = 0.05\ncorrection = "holm"', "tests = 1"), r"verdicts.toml: tests: expected a table, got 1"),
])
def test_bad_settings_are_one_line_config_errors(tmp_path, edit, message):
    p = tmp_path / "verdicts.toml"
    p.write_text(_GOOD.replace(*edit))
    with pytest.raises(ConfigError, match=message) as info:
        V.load_settings(p)
    assert "\n" not in str(info.value) and str(p) in str(info.value)


def test_good_settings_from_a_file(tmp_path):
    p = tmp_path / "verdicts.toml"
    p.write_text(_GOOD)
    st = V.load_settings(p)
    assert st.alpha == 0.05 and st.margin("equivalence", "x") == 0.3 and st.thresholds == (-40.0, -25.0, -15.0)
    assert st.source == str(p)
