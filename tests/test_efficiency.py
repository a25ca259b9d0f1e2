"""Samples to a score (experiments/paper/efficiency.py, issue 21 item 1): the held-out rows along a
run, the controller's cost with every run it needed, thresholds reached or censored, and the
Kaplan-Meier median over seeds, on known inputs; and on the tiny paper run, that the curve's end
is the validation stage's held-out score of the same controller."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from f16rl.experiments.paper import efficiency as E


def _point(steps, samples, score, completed=True):
    return SimpleNamespace(steps=steps, samples=samples, score=score, completed=completed)


def test_the_tracker_flies_the_best_policy_so_far_once_per_grid_crossing_and_at_the_end():
    flown = []

    def fly(policy):
        flown.append(int(policy[0]))
        return -10.0 * int(policy[0]), True

    t = E.HeldoutTracker(fly)
    # evaluations at 6 k, 12 k (crosses 1e4), 30 k (crosses 2e4), 60 k (crosses 5e4), 130 k (crosses 1e5)
    t.on_evaluation(_point(6_000, 6_000, -50.0), np.array([1]))
    assert t.rows == []  # no grid value crossed yet
    t.on_evaluation(_point(12_000, 12_000, -60.0), np.array([2]))  # worse: policy 1 stays the best
    t.on_evaluation(_point(30_000, 30_000, -20.0), np.array([3]))  # better
    t.on_evaluation(_point(60_000, 60_000, -30.0, completed=True), np.array([4]))
    t.on_evaluation(_point(130_000, 130_000, -99.0, completed=True), np.array([5]))
    rows = t.finish(150_000, 150_000, -20.0, True, np.array([3]))
    assert [r["grid_steps"] for r in rows] == [10_000, 20_000, 50_000, 100_000, None]
    assert [r["steps"] for r in rows] == [12_000, 30_000, 60_000, 130_000, 150_000]
    assert [r["tuning_score"] for r in rows] == [-50.0, -20.0, -20.0, -20.0, -20.0]
    assert [r["heldout_score"] for r in rows] == [-10.0, -30.0, -30.0, -30.0, -30.0]
    assert flown == [1, 3] and t.flights == 2  # an unchanged best policy is not flown again
    # a policy that completes the four signals beats a higher score that crashed (better_evaluation)
    t = E.HeldoutTracker(lambda p: (float(p[0]), True))
    t.on_evaluation(_point(12_000, 12_000, -5.0, completed=False), np.array([1]))
    t.on_evaluation(_point(24_000, 24_000, -80.0, completed=True), np.array([2]))
    assert [r["heldout_score"] for r in t.rows] == [1.0, 2.0]
    # several grid values within one evaluation interval share its one row
    t = E.HeldoutTracker(lambda p: (0.0, True))
    t.on_evaluation(_point(250_000, 12_000, -5.0), np.array([1]))
    assert [r["grid_steps"] for r in t.rows] == [200_000]


def _stage(strategy, task, run, steps, samples, rows=()):
    return SimpleNamespace(strategy=strategy, task=task, run=run, steps=steps, samples=samples,
                           heldout_curve=tuple(rows))


def _row(grid, steps, tuning, heldout, samples=None):
    return {"grid_steps": grid, "steps": steps, "samples": steps if samples is None else samples,
            "tuning_score": tuning, "tuning_completed": True, "heldout_score": heldout, "heldout_completed": True}


def test_the_controller_costs_every_run_it_needed_and_is_chosen_by_the_training_signals():
    lower = [_stage("hrl", "q_delta_e", k, 1_000, 1_000) for k in range(2)] + \
            [_stage("hrl", "gamma_q", k, 2_000, 500) for k in range(2)]
    base = 2 * 1_000 + 2 * 2_000
    top = [_stage("hrl", "h_gamma", 0, 60_000, 60_000,
                  [_row(10_000, 12_000, -50, -40), _row(50_000, 55_000, -30, -35), _row(None, 60_000, -30, -35)]),
           # run 1 has the better held-out score at 5e4 but the worse training-signal score: not chosen
           _stage("hrl", "h_gamma", 1, 30_000, 30_000,
                  [_row(10_000, 12_000, -45, -60), _row(20_000, 24_000, -40, -10), _row(None, 30_000, -40, -10)])]
    curve = E.controller_curve(lower + top, "hrl")
    assert [(p.grid_steps, p.steps, p.heldout_score, p.run) for p in curve] == [
        (10_000, base + 24_000, -60.0, 1),  # run 1's -45 beats run 0's -50 on the training signals
        (20_000, base + 12_000 + 24_000, -10.0, 1),
        (50_000, base + 55_000 + 30_000, -35.0, 0),  # run 1 ended at 30 k: its end row
        (None, base + 60_000 + 30_000, -35.0, 0)]
    assert curve[0].decisions == 2 * 1_000 + 2 * 500 + 24_000
    # a strategy whose top runs predate the held-out rows has no curve
    assert E.controller_curve(lower + [_stage("hrl", "h_gamma", 0, 1, 1)], "hrl") == []
    hits = E.samples_to_score(curve, (-40.0, -10.0, -5.0))
    assert [(h.reached, h.steps) for h in hits] == [(True, base + 24_000 + 12_000), (True, base + 36_000),
                                                    (False, base + 90_000)]


def test_kaplan_meier_median_over_seeds_counts_censored_seeds_in_both_costs():
    def hit(steps, reached):
        return E.Reached(-25.0, reached, steps, steps // 10)

    # no censoring: the plain median of four (the smallest cost where the survival is <= 0.5)
    assert E.km_median([hit(c, True) for c in (10, 20, 30, 40)], "steps").median == 20
    # the seed at 20 censored: S(10) = 3/4, S(30) = 3/4 * 1/2 = 3/8, so the KM median is 30; counting the
    # censored seed as reached would give 20
    hits = [hit(10, True), hit(20, False), hit(30, True), hit(40, True)]
    km = E.km_median(hits, "steps")
    assert km.median == 30 and km.reached and km.censored == 1 and km.n == 4
    assert E.km_median(hits, "decisions").median == 3
    # most seeds never reach it: not reached by the largest cost
    km = E.km_median([hit(10, True), hit(50, False), hit(60, False), hit(70, False)], "steps")
    assert not km.reached and km.bound == 70


def test_the_thresholds_are_the_verdict_settings():
    from f16rl.experiments.common import verdicts as V

    assert E.score_thresholds() == V.default_settings().thresholds == (-40.0, -25.0, -15.0)


def test_a_damaged_heldout_curve_is_refused():
    with pytest.raises(TypeError):
        E.check_rows({"steps": 1})
    with pytest.raises(ValueError, match="not a count"):
        E.check_rows([_row(None, -1, 0.0, 0.0)])
    with pytest.raises(ValueError, match="end row"):
        E.check_rows([_row(10_000, 12_000, 0.0, 0.0)])
    assert E.check_rows([]) == ()


def test_the_curve_ends_at_the_validation_stages_heldout_score_of_the_same_controller(tiny_paper_run):
    tiny_run = tiny_paper_run
    """The end of each strategy's curve is the protocol's controller (the best run of each layer):
    its held-out score is the one the validation stage flew on the training plant, bit for bit."""
    curves = E.run_curves(tiny_run)
    assert set(curves) == set(tiny_run.settings.strategies)
    held = tiny_run.validation[tiny_run.plant]["heldout"]["controllers"]
    from f16rl.hierarchy import strategy_label

    for s, c in curves.items():
        assert c[-1].grid_steps is None and len(c) >= 2
        assert c[-1].heldout_score == held[strategy_label(s)]["mean"]
        assert [p.steps for p in c] == sorted(p.steps for p in c)
        lower = sum(st.steps for st in tiny_run.stages.values() if st.strategy == s and not st.heldout_curve)
        top = sum(st.steps for st in tiny_run.stages.values() if st.strategy == s and st.heldout_curve)
        assert c[-1].steps == lower + top  # the whole cost: every run of every layer
    md = (tiny_run.run_dir / "report.md").read_text()
    assert "## Samples to a held-out score" in md and (tiny_run.run_dir / E.FIGURE).exists()


def test_the_log_rank_rule_on_censored_counts():
    from f16rl.experiments.common import verdicts as V

    # every A seed reaches it before any B seed, and B never does: A sooner
    v = V.sooner([1, 2, 3, 4, 5], [False] * 5, [10, 11, 12, 13, 14], [True] * 5, ("A", "B"))
    assert v.verdict == V.REPRODUCED and "log-rank" in v.basis
    # the other way round: A later
    assert V.sooner([10, 11, 12, 13, 14], [False] * 5, [1, 2, 3, 4, 5], [False] * 5).verdict == V.CONTRADICTED
    # interleaved: not separated
    assert V.sooner([1, 5, 9], [False] * 3, [2, 6, 8], [False] * 3).verdict == V.UNDECIDABLE
    # nobody reached it: nothing to compare
    v = V.sooner([1, 5, 9], [True] * 3, [2, 6, 8], [True] * 3)
    assert v.verdict == V.UNDECIDABLE and "no seed" in v.basis


def test_the_sample_efficiency_claims_are_tested_on_samples_to_a_held_out_score():
    """claims.check_claims on per-seed samples-to-score tables: options reach -40 in fewer
    decisions but more plant steps than HRL, so the claim is reproduced in the thesis's count and
    contradicted in plant steps; a threshold nobody reached is not decidable."""
    from f16rl.experiments.common import verdicts as V
    from f16rl.experiments.paper.claims import _to_score_claims

    per_seed = {}
    for seed in range(6):
        rows = []
        for t in V.default_settings().thresholds:
            reached = t == -40.0
            rows += [["HRL", t, int(reached), 50e6 + seed, 50e6 + seed],
                     ["HRL+options", t, int(reached), 20e6 + seed, 70e6 + seed],
                     ["FRL25", t, 0, 119.9e6, 119.9e6]]
        per_seed[seed] = {"samples_to_score": (list(E.TABLE_HEADER), rows)}
    got = {(c.claim.split()[0], c.where.split(",")[0].split()[-1], c.where.split(" in ")[1].split(" (")[0]): c.verdict
           for c in _to_score_claims(per_seed)}
    assert got[("HRL+options", "-40", "decisions")] == V.REPRODUCED
    assert got[("HRL+options", "-40", "plant steps")] == V.CONTRADICTED
    assert got[("HRL", "-40", "decisions")] == V.REPRODUCED  # FRL25 never got there
    assert got[("HRL", "-25", "decisions")] == V.UNDECIDABLE  # nobody got there
    assert ("HRL", "-40", "plant steps") not in got  # one decision per step for both: one row
    assert _to_score_claims({0: {}}) == []  # runs without the held-out curves: no rows
