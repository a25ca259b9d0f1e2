"""Issue 21 item 5: the flat agents (FRL97711, FRL25) shown as distributions.

The thesis trained one agent of each flat strategy (Table 8/9: FRL97711 -47.7, FRL25 -103.9), so
its number is compared with our seeds' distribution, not with their mean: "the thesis's run is at
the Pth percentile of ours" (scipy percentileofscore, kind "weak"), reproduced inside the central
90 % of at least 10 seeds, contradicted outside, not decidable with fewer; and the multi-seed
report draws the per-seed scores with the thesis's run as a line, linked from report.md."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from scipy import stats

from f16rl.experiments.paper import claims as C
from f16rl.experiments.paper import figures as F
from f16rl.experiments.paper import multiseed_report as M

#: ten known seeds' scores, -10 (best) .. -100 (worst), in a shuffled seed order
TEN = dict(zip(range(10), [-30.0, -100.0, -10.0, -60.0, -80.0, -20.0, -90.0, -50.0, -40.0, -70.0]))


def test_the_thesis_values_are_the_published_single_runs():
    assert C.thesis_single_runs() == {"FRL97711": -47.7, "FRL25": -103.9}


@pytest.mark.parametrize("thesis, pct, below", [(-47.7, 60, 6), (-40.0, 70, 7), (-5.0, 100, 10), (-100.0, 10, 1),
                                                (-101.0, 0, 0), (-10.0, 100, 10), (-95.0, 10, 1)])
def test_the_percentile_of_the_thesis_run_among_ten_known_seeds(thesis, pct, below):
    values = list(TEN.values())
    assert C.weak_percentile(values, thesis) == pytest.approx(pct)
    assert C.weak_percentile(values, thesis) == pytest.approx(stats.percentileofscore(values, thesis, kind="weak"))
    assert C.percentile_phrase(values, thesis) == f"the thesis's run is at the {pct}th percentile of ours"
    r = C.single_run(values, thesis)
    assert (r.n, r.at_or_below, r.percentile) == (10, below, pytest.approx(pct))
    claim = C.single_run_claim("FRL97711", TEN, "held-out set, linear", thesis=thesis)
    assert claim.ours.startswith(f"the thesis's run is at the {pct}th percentile of ours ({below} of 10 seeds at "
                                 "or below it)")
    assert claim.verdict == r.verdict.verdict and claim.basis == r.verdict.basis
    assert f"{pct}th percentile" in claim.basis and 'kind="weak"' in claim.basis


@pytest.mark.parametrize("p, text", [(1, "1st"), (2, "2nd"), (3, "3rd"), (4, "4th"), (11, "11th"), (12, "12th"),
                                     (13, "13th"), (21, "21st"), (22, "22nd"), (33.3, "33rd"), (90, "90th"),
                                     (100, "100th"), (0, "0th")])
def test_percentiles_read_as_ordinals(p, text):
    assert C.ordinal(p) == text


def test_the_rule_reproduced_inside_the_central_90_percent():
    values = list(TEN.values())
    for thesis in (-47.7, -10.0, -100.0, -95.0, -15.0):  # inside the seeds' range, its ends included (ties)
        v = C.single_run_verdict(values, thesis)
        assert v.verdict == C.REPRODUCED, thesis
        assert "inside the central 90 %" in v.basis and "5th-95th percentile" in v.basis
        assert "at least 10 seeds" in v.basis


def test_the_rule_contradicted_outside_on_either_side():
    values = list(TEN.values())
    better = C.single_run_verdict(values, -5.0)  # better than every seed: 100th percentile
    assert better.verdict == C.CONTRADICTED
    assert "100th percentile" in better.basis and "above the central 90 %, better than more than 95 %" in better.basis
    worse = C.single_run_verdict(values, -101.0)  # worse than every seed: 0th percentile
    assert worse.verdict == C.CONTRADICTED
    assert "0th percentile" in worse.basis and "below the central 90 %, worse than more than 95 %" in worse.basis


def test_the_rule_is_not_decidable_with_fewer_than_ten_seeds():
    nine = list(TEN.values())[:9]
    for thesis in (-47.7, -5.0, -200.0):  # inside and outside alike
        v = C.single_run_verdict(nine, thesis)
        assert v.verdict == C.UNDECIDABLE and "9 seeds, fewer than 10" in v.basis
    assert C.single_run_verdict([-40.0], -47.7).verdict == C.UNDECIDABLE
    assert C.single_run([], -47.7).verdict.verdict == C.UNDECIDABLE
    claim = C.single_run_claim("FRL25", {}, "held-out set, linear")
    assert claim.verdict == C.UNDECIDABLE and "not run" in claim.basis


def test_the_tails_are_5_percent_of_the_seeds():
    # 20 seeds: one seed is 5 %, so a run with one seed at or below it is inside; 40 seeds: it is 2.5 %, outside
    twenty = [-float(k) for k in range(1, 21)]
    assert C.single_run_verdict(twenty, -19.5).verdict == C.REPRODUCED  # 1 of 20 below: the 5th percentile
    forty = [-float(k) for k in range(1, 41)]
    assert C.single_run_verdict(forty, -39.5).verdict == C.CONTRADICTED  # 1 of 40 below: 2.5th
    assert C.single_run_verdict(forty, -38.5).verdict == C.REPRODUCED  # 2 of 40: 5th
    assert C.single_run_verdict(forty, -1.5).verdict == C.CONTRADICTED  # 1 of 40 at or above
    assert C.single_run_verdict(forty, -2.0).verdict == C.REPRODUCED  # 2 of 40 at or above (a tie)
    assert C.SINGLE_RUN_CENTRAL == 0.90 and C.SINGLE_RUN_MIN_SEEDS == 10


# -- the claims table on per-seed tables --------------------------------------------------------

_T9 = ["strategy", "task_set", "plant", "samples", "error", "sample_efficiency", "steps", "samples_to_best", "status"]


def _per_seed(errors: dict[tuple[str, str, str], list[float]], seeds) -> dict:
    """seed -> {"table9_sets": ...} from {(label, task set, plant): errors per seed}."""
    return {seed: {"table9_sets": (_T9, [[lab, ts, pl, 1e6, e[i], None, None, None, "converged"]
                                         for (lab, ts, pl), e in errors.items()])}
            for i, seed in enumerate(seeds)}


def _ten_seed_errors() -> dict:
    ten = [TEN[s] for s in range(10)]
    return {("HRL", "heldout", "linear"): [v / 3 for v in ten],
            ("HRL+options", "heldout", "linear"): [v / 2 for v in ten],
            ("FRL97711", "heldout", "linear"): ten,  # -47.7 inside: the 60th percentile
            ("FRL25", "heldout", "linear"): [v - 200.0 for v in ten],  # -103.9 better than every seed
            ("FRL97711", "tuning", "linear"): [v - 200.0 for v in ten],
            ("FRL25", "tuning", "linear"): [v - 50.0 for v in ten]}  # -60 .. -150: the 50th percentile


def test_the_flat_claims_in_the_claims_table():
    claims = C.check_claims(_per_seed(_ten_seed_errors(), range(10)))
    flat = {(c.claim.split(":")[0], c.where): c for c in claims if "one run lies within" in c.claim}
    held, tuning = "held-out set, linear", "tuning set, linear (secondary)"
    assert set(flat) == {(lab, w) for lab in ("FRL97711", "FRL25") for w in (held, tuning)}
    assert flat[("FRL97711", held)].verdict == C.REPRODUCED and flat[("FRL97711", held)].primary
    assert "the thesis's run is at the 60th percentile of ours" in flat[("FRL97711", held)].ours
    assert flat[("FRL97711", held)].thesis.startswith("FRL97711 -47.7 (one run")
    assert flat[("FRL25", held)].verdict == C.CONTRADICTED and "100th percentile" in flat[("FRL25", held)].ours
    assert flat[("FRL97711", tuning)].verdict == C.CONTRADICTED and not flat[("FRL97711", tuning)].primary
    assert flat[("FRL25", tuning)].verdict == C.REPRODUCED and "50th percentile" in flat[("FRL25", tuning)].ours
    # three of the same seeds: nothing decidable, the percentile still shown
    three = {(c.claim, c.where): c for c in C.check_claims(_per_seed(_ten_seed_errors(), range(3)))}
    c = three[("FRL97711: the thesis's one run lies within our seeds' distribution", held)]
    assert c.verdict == C.UNDECIDABLE and "3 seeds, fewer than 10" in c.basis and "percentile of ours" in c.ours


# -- the figure ---------------------------------------------------------------------------------

def _scores() -> dict:
    """plant -> label -> task set -> seed -> score, as multiseed_report.seed_scores makes them."""
    ten = dict(TEN)
    return {"linear": {"FRL25": {"tuning": {s: v - 60 for s, v in ten.items()}, "heldout": {s: v - 50 for s, v in
                                                                                            ten.items()}},
                       "FRL97711": {"tuning": ten, "heldout": {s: v - 5 for s, v in ten.items()}}},
            "jsbsim": {"FRL97711": {"tuning": {s: v * 2 for s, v in ten.items()}}}}


def _thesis_lines(ax) -> list:
    return [ln for ln in ax.get_lines() if ln.get_gid() == F.THESIS_LINE_GID]


def test_the_figure_draws_every_seed_and_the_thesis_line_at_its_value():
    thesis = {"FRL97711": -47.7, "FRL25": -103.9}
    fig = F.flat_distribution_figure(_scores(), thesis, "flat", {("linear", "FRL97711", "tuning"): "note here"})
    try:
        axes = {ax.get_title(loc="left").split(";")[0]: ax for ax in fig.axes if ax.get_title(loc="left")}
        assert set(axes) == {"FRL97711, linear plant", "FRL25, linear plant", "FRL97711, jsbsim plant",
                             "FRL25, jsbsim plant"}
        for name, ax in axes.items():
            label = name.split(",")[0]
            (line,) = _thesis_lines(ax)
            assert np.allclose(line.get_ydata(), [thesis[label]] * 2)
            assert line.get_xdata()[0] == 0 and line.get_xdata()[1] == 1  # across the panel (axes fraction)
            lo, hi = ax.get_ylim()
            assert lo <= thesis[label] <= hi
            assert f"thesis's run {thesis[label]:g}" in ax.get_title(loc="left")
            drawn = sorted(float(y) for coll in ax.collections for y in coll.get_offsets()[:, 1])
            want = sorted(v for by in _scores()[name.split(", ")[1].split(" ")[0]].get(label, {}).values()
                          for v in by.values())
            assert drawn == pytest.approx(want), name  # one point per seed and task set
        ticks = [t.get_text() for t in axes["FRL97711, linear plant"].get_xticklabels()]
        assert ticks == ["tuning set\nnote here", "held-out set"]
        assert fig.legends and "the thesis's one run" in " ".join(t.get_text() for t in fig.legends[0].get_texts())
    finally:
        import matplotlib.pyplot as plt

        plt.close(fig)


def test_the_figure_file_is_written(tmp_path):
    path = F.plot_flat_distributions(_scores(), C.thesis_single_runs(), tmp_path / "flat.png", "flat")
    assert path.is_file() and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _table9_sets(errors: dict, seeds) -> M.SeedTable:
    per = _per_seed(errors, seeds)
    return M.combine("table9_sets", {s: t["table9_sets"] for s, t in per.items()})


def test_the_multi_seed_figures_include_the_flat_agents_with_the_published_values(tmp_path, monkeypatch):
    seen = []
    real = F._save

    def looking(fig, path, *a, **kw):
        seen.append((path, {ax.get_title(loc="left"): [tuple(ln.get_ydata()) for ln in _thesis_lines(ax)]
                            for ax in fig.axes}))
        return real(fig, path, *a, **kw)

    monkeypatch.setattr(F, "_save", looking)
    runs = {s: SimpleNamespace(stages={}, plant="linear", config=None) for s in range(10)}
    names = M.write_seed_figures(tmp_path, runs, {"table9_sets": _table9_sets(_ten_seed_errors(), range(10))})
    assert M.FLAT_FIGURE in names and M.FLAT_FIGURE in M.FIGURES
    assert (tmp_path / M.FLAT_FIGURE).stat().st_size > 0
    (lines,) = [lines for path, lines in seen if path.name == M.FLAT_FIGURE]
    assert lines == {"FRL97711, linear plant; thesis's run -47.7": [(-47.7, -47.7)],
                     "FRL25, linear plant; thesis's run -103.9": [(-103.9, -103.9)]}
    notes = M.flat_notes(M.flat_scores(M.seed_scores(_table9_sets(_ten_seed_errors(), range(10)))))
    assert notes[("linear", "FRL97711", "heldout")] == "thesis at the 60th pct\nreproduced"
    assert notes[("linear", "FRL25", "heldout")] == "thesis at the 100th pct\ncontradicted"
    # no flat strategy run: no flat figure (report.md links only the figures written)
    no_flat = {k: v for k, v in _ten_seed_errors().items() if not k[0].startswith("FRL")}
    other = tmp_path / "other"
    other.mkdir()
    assert M.FLAT_FIGURE not in M.write_seed_figures(other, runs, {"table9_sets": _table9_sets(no_flat, range(10))})
    assert not (other / M.FLAT_FIGURE).exists()


def test_the_multi_seed_report_links_the_flat_figure(tiny_paper_run, tmp_path):
    """The tiny run (FRL97711 and HRL) twice as two seeds: report.md links the flat figure, which
    exists, and its claims table carries the flat agent's percentile row (two seeds: not decidable)."""
    import os

    d = tmp_path / "multi"
    d.mkdir()
    os.symlink(tiny_paper_run.run_dir, d / tiny_paper_run.run_id)
    report = M.write_multi_report(SimpleNamespace(run_dir=d, run_id="multi-test"), {7: tiny_paper_run,
                                                                                   8: tiny_paper_run})
    text = report.read_text(encoding="utf-8")
    assert f"![{M.FLAT_FIGURE}]({M.FLAT_FIGURE})" in text and M.FIGURES[M.FLAT_FIGURE] in text
    assert (d / M.FLAT_FIGURE).stat().st_size > 0
    rows = [line for line in text.splitlines() if line.startswith("| FRL97711: the thesis's one run lies within")]
    assert rows and all("the thesis's run is at the" in r and "| not decidable with these seeds |" in r
                        and "2 seeds, fewer than 10" in r for r in rows)
