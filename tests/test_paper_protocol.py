"""The thesis protocol (issue 10 items 1, 2, 5): time-scales from the aircraft's own modes,
runs stopped by the 98 % rule with a safety budget (and labelled when they hit it), and the
thesis' conclusions checked against known inputs."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from f16rl.aircraft.modes import THESIS_TIMESCALES_S, rule_timescales
from f16rl.errors import ConfigError
from f16rl.learning import signals
from f16rl.learning.config import default_config
from f16rl.model.linear import LinearModel


def _oscillatory_wn(model: LinearModel) -> tuple[float, float]:
    lam = np.linalg.eigvals(model.A)
    osc = sorted((abs(x) for x in lam if x.imag > 1e-9), reverse=True)
    assert len(osc) == 2
    return osc[0], osc[1]


def _modal_model(modes: list[complex], reals: list[float]) -> LinearModel:
    """A 9-state model whose A has exactly these eigenvalues (2x2 rotation blocks, real diagonal)."""
    A = np.zeros((9, 9))
    i = 0
    for lam in modes:
        A[i:i + 2, i:i + 2] = [[lam.real, lam.imag], [-lam.imag, lam.real]]
        i += 2
    for r in reals:
        A[i, i] = r
        i += 1
    return LinearModel(A=A, B=np.zeros((9, 2)), h_trim_m=4572.0, V_trim_mps=152.4, alpha_trim_deg=4.0,
                       thrust_trim_lbf=2000.0, elevator_trim_deg=-1.0, description="modal test model")


def test_timescales_of_a_known_model_are_one_and_a_half_over_omega_n(hand_model):
    wn_sp, wn_ph = _oscillatory_wn(hand_model)
    got = rule_timescales(hand_model)
    fast, slow = 1.5 / wn_sp, 1.5 / wn_ph
    assert got == {"q_delta_e": round(fast, 2), "gamma_q": round((fast + slow) / 2, 2), "h_gamma": round(slow, 2),
                   "flat": round(slow, 2)}
    assert got["q_delta_e"] < got["gamma_q"] < got["h_gamma"]


def test_the_thesis_table2_gives_the_thesis_timescales():
    # Table 2 of the thesis: short period -0.7621 +/- 1.2051i, phugoid -0.0039 +/- 0.0843i
    model = _modal_model([complex(-0.7621, 1.2051), complex(-0.0039, 0.0843)], [-1, -2, -3, -20.2, 0.0])
    assert rule_timescales(model) == THESIS_TIMESCALES_S


def test_the_config_setting_drives_the_signals(hand_model):
    from f16rl.learning.config import derived_timescales
    from f16rl.learning.problem import build_problem
    from f16rl.model.trimfile import load_trim

    aircraft = default_config()
    assert aircraft.timescales == "aircraft"
    thesis = dataclasses.replace(aircraft, timescales="thesis")
    # "aircraft": this aircraft's (the committed trim's) modes, whatever model the problem is built on
    ours = rule_timescales(load_trim().linear_model)
    assert aircraft.timescales_s() == ours == derived_timescales()
    for task in ("q_delta_e", "flat"):
        strategy = "hrl" if task != "flat" else "frl97711"
        lower = {}
        pa = build_problem(aircraft, task, strategy, hand_model, lower)
        pt = build_problem(thesis, task, strategy, hand_model, lower)
        assert pa.timescale_s == ours[task] and pt.timescale_s == THESIS_TIMESCALES_S[task]
        assert pa.hold_steps == signals.hold_steps(ours[task]) != pt.hold_steps
    # a model without a short period and phugoid: one line, naming the way out
    flat_modes = _modal_model([], [-1, -2, -3, -4, -5, -6, -7, -8, -9])
    with pytest.raises(ConfigError, match="timescales = 'thesis'"):
        derived_timescales(flat_modes)
    with pytest.raises(ConfigError, match="outside"):  # the hand model's slow phugoid: 109 s
        derived_timescales(hand_model)


def test_a_config_without_the_setting_keeps_the_thesis_timescales():
    d = default_config().to_dict()
    del d["tasks"]["timescales"]  # run.json of a run made before the setting existed
    from f16rl.learning.config import config_from_dict

    c = config_from_dict(d)
    assert c.timescales == "thesis" and c.timescales_s() == THESIS_TIMESCALES_S
    d["tasks"]["timescales"] = "model"
    with pytest.raises(ConfigError, match=r"\[tasks\] timescales: expected one of aircraft, thesis, got .model."):
        config_from_dict(d)


# -- item 1: the stop rule and the "not converged" label ------------------------------------

def test_the_protocol_stops_are_the_budget_the_thesis_stop_or_an_explicit_cap():
    from f16rl.experiments.paper import protocol as paper

    cfg = default_config()
    full = paper.load_settings()
    assert full.capped() == {} and full.budget_factor == 5 and full.thesis_stop == ("frl25",)
    from f16rl.experiments.paper.results import paper_results

    t7 = paper_results()["table7"]
    for strategy, key in (("hrl", "HRL"), ("hybrid", "HRL"), ("hrl_options", "HRL_options")):
        for layer, lk in (("q_delta_e", "q_de"), ("gamma_q", "gamma_q"), ("h_gamma", "h_gamma")):
            stop = full.stop(strategy, layer, cfg)
            assert (stop.kind, stop.samples) == ("budget", 5 * t7[key][lk]["samples"])
    frl25 = full.stop("frl25", "flat", cfg)
    assert (frl25.kind, frl25.samples) == ("thesis_stop", 119_900_000)
    assert frl25.status(False) == "not converged (thesis stop 119.9 M)" and frl25.status(True) == "converged"
    assert full.stop("frl97711", "flat", cfg).samples == 5 * 6_965_348
    quick = paper.load_settings(quick=True)
    assert quick.capped() == {s: 1_500_000 for s in quick.strategies}
    assert quick.stop("hrl", "gamma_q", cfg).status(False) == "capped at 1.5 M (explicit setting)"
    # settings made before the protocol (a resumed run's run.json): the config's cap, as they ran
    # (their saved configs say 3 M); today's default config (0) asks for the protocol's own stop
    legacy = paper.settings_from_dict({"strategies": ["hrl"], "max_samples": {"hrl": 0}})
    old_cfg = dataclasses.replace(cfg, training=dataclasses.replace(cfg.training, max_samples=3_000_000))
    assert legacy.stop("hrl", "q_delta_e", old_cfg) == paper.RunStop(3_000_000, "config")
    assert cfg.training.max_samples == 0
    assert legacy.stop("hrl", "q_delta_e", cfg) == full.stop("hrl", "q_delta_e", cfg)
    with pytest.raises(ConfigError, match="budget_factor"):
        paper.settings_from_dict({"budget_factor": -1})
    with pytest.raises(ConfigError, match="thesis_stop"):
        paper.settings_from_dict({"thesis_stop": ["hybrid"]})


def test_train_stops_by_default_where_the_protocol_stops_the_same_run():
    """train() without max_samples: the 98 % rule, else the protocol's safety budget (not a
    fixed cap of the old capped protocol): a run that cannot converge ends exactly there."""
    from f16rl.experiments.paper import protocol as paper
    from f16rl.learning.trainer import train
    from f16rl.thesis import protocol_stop

    cfg = default_config()
    full = paper.load_settings()
    for strategy, task in (("hrl", "q_delta_e"), ("hrl_options", "gamma_q"), ("frl25", "flat"), ("frl97711", "flat")):
        at, stop = protocol_stop(strategy, task), full.stop(strategy, task, cfg)  # one rule, two callers
        assert (at.samples, at.kind) == (stop.samples, stop.kind)
    # the 98 % rule cannot fire before 10**6 evaluations: the run ends at HRL q-delta_e's 5 x 2.39 M
    never = dataclasses.replace(cfg, training=dataclasses.replace(cfg.training, min_evaluations=10**6))
    r = train("q_delta_e", "hrl", never, seed=0)
    assert not r.converged and r.samples >= 11_950_000 and r.samples < 11_950_000 + 12_000
    r = train("q_delta_e", "hrl", seed=0)  # converged by the rule, before its budget
    assert r.converged and r.samples < 11_950_000
    with pytest.raises(ConfigError, match="max_samples"):
        train("q_delta_e", "hrl", seed=0, max_samples=0)


@pytest.fixture(scope="module")
def unconverged_run(tmp_path_factory):
    """A protocol run whose safety budget (0.002 x the thesis' samples: below the three
    evaluations the 98 % rule needs) stops every run unconverged."""
    import io

    from f16rl.experiments.paper import protocol as paper

    settings = paper.PaperSettings(runs_per_layer=2, strategies=("frl97711", "hrl"), max_samples={},
                                   validation_plants=("linear",), validation_tasks=(3,), name="paper-budget",
                                   heldout_tasks=(7,), budget_factor=0.002)
    run = paper.prepare_run(tmp_path_factory.mktemp("budget"), seed=3, settings=settings)
    stream = io.StringIO()
    paper.execute(run, progress=False, record=False, stream=stream)
    return run, stream.getvalue()


def test_a_run_stopped_by_the_budget_is_labelled_not_converged(unconverged_run):
    import csv

    run, log = unconverged_run
    budget = 0.002 * 6_965_348
    st = run.best("frl97711", "flat")
    assert not st.converged and st.samples >= round(budget)
    label = f"not converged (safety budget {round(budget) / 1e6:.4g} M)"
    assert run.status(st) == label
    # the stage summary line says so
    assert f"frl97711: {st.samples} samples" in log and label.upper() in log
    # Table 6: status beside both counts
    t6 = list(csv.DictReader(open(run.run_dir / "table6.csv")))
    row = next(r for r in t6 if r["controller"] == "FRL97711")
    assert row["status"] == label and int(row["ours_steps"]) == st.steps and int(row["ours_samples"]) == st.samples
    # Table 7: every layer row counts its converged runs and names the stop
    t7 = [r for r in csv.DictReader(open(run.run_dir / "table7.csv")) if r["strategy"] == "HRL"]
    assert {r["converged"] for r in t7} == {"0"}
    assert all(r["status"].startswith("2 of 2 runs not converged (safety budget") for r in t7 if r["layer"] != "total")
    assert t7[-1]["layer"] == "total" and t7[-1]["status"] == "6 of 6 runs not converged (safety budget)"
    steps = sum(np.mean([s.steps for s in run.runs("hrl", lay)]) for lay in ("q_delta_e", "gamma_q", "h_gamma"))
    assert float(t7[-1]["ours_steps_mean"]) == pytest.approx(steps)
    # Table 9: both counts, samples to best, status; the report's first lines: the protocol
    t9 = {r["strategy"]: r for r in csv.DictReader(open(run.run_dir / "table9.csv")) if r["source"] == "ours"}
    assert t9["HRL"]["status"].startswith("6 of 6 runs not converged") and float(t9["HRL"]["steps"]) == steps
    assert int(t9["FRL97711"]["samples_to_best"]) == st.samples_to_best
    head = (run.run_dir / "report.md").read_text().splitlines()[:4]
    assert head[2].startswith("Thesis protocol") and "Runs converged: 0 of 7." in head[2]
    assert head[3].startswith("Time-scales") and "1.58 / 10.36 / 19.14" in head[3]
    stages = list(csv.DictReader(open(run.run_dir / "stages.csv")))
    assert {r["status"] for r in stages} == {label} | {f"not converged (safety budget {n / 1e6:.4g} M)" for n in
                                                        (round(0.002 * 2_390_000), round(0.002 * 4_290_000),
                                                         round(0.002 * 3_670_000))}


def test_a_capped_run_says_so_in_its_first_lines(tiny_paper_run):
    first = (tiny_paper_run.run_dir / "report.md").read_text().splitlines()[2]
    assert first.startswith("**Capped run, not the thesis protocol**") and "frl97711 0.024 M" in first


def test_the_multiseed_status_cell_counts_the_seeds():
    from f16rl.experiments.paper.multiseed_report import text_cell

    assert text_cell(["converged"] * 3) == "converged"
    assert (text_cell(["converged", "not converged (x)", "converged"])
            == "converged (2 seeds); not converged (x) (1 seed)")


# -- item 5 (issue 21): the thesis' claims from known inputs ----------------------------------

_T9 = ["strategy", "task_set", "plant", "samples", "error", "sample_efficiency", "steps", "samples_to_best", "status"]
_T7 = ["strategy", "layer", "runs", "ours_score_mean", "ours_score_std", "ours_samples_mean"]


def _per_seed(t9: dict, t7: dict, seeds, status: dict | None = None, status7: dict | None = None) -> dict:
    """seed -> tables from {(label, set, plant): (samples per seed, errors per seed)} and
    {(label, layer label): (scores per seed, samples per seed)}; ``status``: label -> its Table 9
    status per seed (else "converged"); ``status7``: (label, layer label) -> its Table 7 status
    per seed (then Table 7 has a status column, else none)."""
    status, status7 = status or {}, status7
    h7 = _T7 + ["status"] if status7 is not None else _T7
    out = {}
    for i, seed in enumerate(seeds):
        rows9 = [[lab, ts, pl, n[i], e[i], None, None, None, status.get(lab, ["converged"] * (i + 1))[i]]
                 for (lab, ts, pl), (n, e) in t9.items()]
        rows7 = [[lab, lay, 5, sc[i], 0.0, n[i]] + ([status7.get((lab, lay), ["converged"] * (i + 1))[i]]
                                                      if status7 is not None else [])
                 for (lab, lay), (sc, n) in t7.items()]
        out[seed] = {"table9_sets": (_T9, rows9), "table7": (h7, rows7)}
    return out


def _known():
    M = 1e6
    t9 = {}
    for ts, shift in (("heldout", 1.0), ("tuning", 0.0)):  # the held-out set one point worse for everyone
        t9.update({("HRL", ts, "linear"): ([10 * M, 11 * M, 12 * M], [-30.0 - shift, -28.0 - shift, -32.0 - shift]),
                   ("FRL25", ts, "linear"): ([119.9 * M] * 3, [-100.0 - shift, -110.0 - shift, -105.0 - shift]),
                   ("FRL97711", ts, "linear"): ([35 * M] * 3, [-200.0 - shift, -220.0 - shift, -210.0 - shift]),
                   ("HRL+options", ts, "linear"): ([2.3 * M, 2.4 * M, 2.5 * M],
                                                   [-20.0 - shift, -21.0 - shift, -19.0 - shift])})
    lay = {"q_delta_e": "q - delta_e", "gamma_q": "gamma - q", "h_gamma": "h - gamma"}
    t7 = {("HRL", lay["q_delta_e"]): ([-7.0, -6.0, -8.0], [2 * M, 2.2 * M, 2.4 * M]),
          ("HRL+options", lay["q_delta_e"]): ([-6.95, -6.05, -8.0], [1 * M, 1.1 * M, 1.2 * M]),
          ("HRL", lay["gamma_q"]): ([-9.0, -10.0, -11.0], [4 * M, 4.4 * M, 4.2 * M]),
          ("HRL+options", lay["gamma_q"]): ([-12.0, -13.0, -14.0], [0.4 * M, 0.5 * M, 0.45 * M]),
          ("HRL", lay["h_gamma"]): ([-24.0, -25.0, -23.0], [3.6 * M, 3.8 * M, 3.7 * M]),
          ("HRL+options", lay["h_gamma"]): ([-20.0, -22.0, -21.0], [3.9 * M, 4.1 * M, 4.0 * M])}
    return t9, t7


SAMPLES_VS_FRL25 = "HRL needs fewer samples than FRL (FRL25)"
RANKING = "ranking by tracking error: HRL, FRL97711, HRL+options, FRL25"


def test_claims_from_known_inputs():
    from scipy import stats

    from f16rl.experiments.common.verdicts import VERDICTS
    from f16rl.experiments.paper.claims import (CONTRADICTED, HEADER, REPRODUCED, UNDECIDABLE, check_claims,
                                                claims_table)

    t9, t7 = _known()
    claims = check_claims(_per_seed(t9, t7, (0, 1, 2)))
    assert all(c.verdict in VERDICTS for c in claims) and all(c.basis for c in claims)
    by = {(c.claim, c.where): c for c in claims}
    held, tuning = "held-out set, linear", "tuning set, linear (secondary)"
    # the held-out rows come first and carry the primary verdicts; the tuning rows are secondary
    tracked = [c for c in claims if c.claim == "HRL tracks better than FRL (FRL25)"]
    assert [(c.where, c.primary) for c in tracked] == [(held, True), (tuning, False)]
    c1 = by[("HRL tracks better than FRL (FRL25)", tuning)]
    assert c1.verdict == REPRODUCED and "shown above 0" in c1.basis  # 70-78 points better in each seed
    # the numbers beside it: mean and Student-t 95 % interval of HRL's error over the three seeds
    e = np.array([-30.0, -28.0, -32.0])
    half = stats.t.ppf(0.975, 2) * e.std(ddof=1) / np.sqrt(3)
    assert f"HRL -30.0 [{-30 - half:.1f}, {-30 + half:.1f}]" in c1.ours
    # options track 10 points better in each seed: the improvement is shown above the 1.765 margin
    c3 = by[("HRL+options does not improve tracking over HRL", held)]
    assert c3.verdict == CONTRADICTED and "above 1.765" in c3.basis
    rank = by[(RANKING, held)]
    assert rank.verdict == CONTRADICTED and "the opposite: " in rank.basis and "Holm" in rank.basis
    assert rank.ours.index("HRL+options") < rank.ours.index("HRL ") < rank.ours.index("FRL25") < rank.ours.index(
        "FRL97711")
    # FRL25 converged (at 119.9 M) here: the sample comparison is a test, not the protocol's construction
    assert by[(SAMPLES_VS_FRL25, "all layers (Table 9)")].verdict == REPRODUCED
    assert "HRL 11.00 M" in by[(SAMPLES_VS_FRL25, "all layers (Table 9)")].ours
    assert by[("HRL+options needs fewer samples than HRL", "all layers (Table 9)")].verdict == REPRODUCED
    # Table 7: options fewer samples in q-delta_e and gamma-q, more in h-gamma (contradicted)
    fewer = {c.where: c.verdict for c in claims if c.claim == "Table 7: HRL+options needs fewer samples than HRL"}
    assert fewer == {"q - delta_e": REPRODUCED, "gamma - q": REPRODUCED, "h - gamma": CONTRADICTED}
    # "roughly equal" by TOST against the thesis' own gap 0.30: differences -0.05, +0.05, 0 are inside it
    equal = by[("Table 7: HRL and HRL+options score roughly equal", "q - delta_e")]
    assert equal.verdict == REPRODUCED and "TOST" in equal.basis and "0.3" in equal.basis
    assert by[("Table 7: HRL scores better than HRL+options", "gamma - q")].verdict == REPRODUCED  # 3 points each
    assert by[("Table 7: HRL scores better than HRL+options", "h - gamma")].verdict == CONTRADICTED
    assert by[("Table 7: options save the most samples in the gamma - q layer",
               "options / HRL samples per layer")].verdict == REPRODUCED
    assert claims_table(_per_seed(t9, t7, (0, 1, 2))) == (HEADER, [c.row() for c in claims])

    # a difference within the noise: "does not improve" is not reproduced merely because nothing was
    # detected, and a ranking in the thesis' order by means is not reproduced where pairs are not separated
    for ts in ("heldout", "tuning"):
        t9[("HRL+options", ts, "linear")] = ([2.3e6] * 3, [-26.0, -36.0, -31.0])  # options - HRL: 4, -8, 1
        t9[("FRL97711", ts, "linear")] = ([35e6] * 3, [-20.0, -40.0, -31.5])  # mean -30.5: between them
    t7[("HRL+options", "q - delta_e")] = ([-7.5, -5.5, -8.0], [1e6, 1.1e6, 1.2e6])  # HRL - options 0.5, -0.5, 0
    c = {(x.claim, x.where): x for x in check_claims(_per_seed(t9, t7, (0, 1, 2)))}
    no_gain = c[("HRL+options does not improve tracking over HRL", tuning)]
    assert no_gain.verdict == UNDECIDABLE and "neither above nor below 1.765" in no_gain.basis
    loose = c[(RANKING, tuning)]
    assert loose.verdict == UNDECIDABLE and "not separated: " in loose.basis and "HRL / FRL97711" in loose.basis
    # a mean gap of 0 whose interval is wider than the margin: not decidable (it was "reproduced")
    assert c[("Table 7: HRL and HRL+options score roughly equal", "q - delta_e")].verdict == UNDECIDABLE
    # a gap shown larger than the margin: contradicted
    t7[("HRL+options", "q - delta_e")] = ([-8.0, -7.1, -8.9], [1e6, 1.1e6, 1.2e6])  # HRL - options 1.0, 1.1, 0.9
    c = {(x.claim, x.where): x for x in check_claims(_per_seed(t9, t7, (0, 1, 2)))}
    assert c[("Table 7: HRL and HRL+options score roughly equal", "q - delta_e")].verdict == CONTRADICTED


def test_claims_on_censored_counts_and_the_construction_label():
    from f16rl.experiments.paper.claims import CONSTRUCTION, REPRODUCED, UNDECIDABLE, check_claims

    t9, t7 = _known()
    stop = "not converged (thesis stop 119.9 M)"
    budget = "1 of 15 runs not converged (safety budget 2.15 M)"
    status = {"FRL25": [stop] * 3, "HRL+options": [budget] * 3}
    status7 = {("HRL+options", "gamma - q"): ["1 of 5 runs not converged (safety budget 2.15 M)"] * 3}
    c = {(x.claim, x.where): x for x in check_claims(_per_seed(t9, t7, (0, 1, 2), status, status7))}
    # FRL25 stopped at the thesis' fixed count in every seed, above HRL's budgets: the protocol's doing
    frl = c[(SAMPLES_VS_FRL25, "all layers (Table 9)")]
    assert frl.verdict == CONSTRUCTION and "119.9 M" in frl.basis and "51.75 M" in frl.basis
    assert "KM median not reached by 119.90 M, 3 of 3 censored" in frl.ours
    # options' counts are lower bounds (a run at its budget): "fewer than HRL" cannot be concluded
    opt = c[("HRL+options needs fewer samples than HRL", "all layers (Table 9)")]
    assert opt.verdict == UNDECIDABLE and "censored" in opt.basis
    assert "KM median not reached by 2.50 M, 3 of 3 censored" in opt.ours
    gq = c[("Table 7: HRL+options needs fewer samples than HRL", "gamma - q")]
    assert gq.verdict == UNDECIDABLE and "censored" in gq.basis  # its Table 7 status
    assert c[("Table 7: HRL+options needs fewer samples than HRL", "q - delta_e")].verdict == REPRODUCED
    # options' gamma-q count only a lower bound: its ratio could be higher, "most saved there" not shown
    assert c[("Table 7: options save the most samples in the gamma - q layer",
              "options / HRL samples per layer")].verdict == UNDECIDABLE
    # FRL25 converged in one seed: only that seed is a measurement (one seed: not decidable), the
    # others are left out as the protocol's construction
    mixed = check_claims(_per_seed(t9, t7, (0, 1, 2), {"FRL25": [stop, stop, "converged"]}))
    frl = next(x for x in mixed if x.claim == SAMPLES_VS_FRL25)
    assert frl.verdict == UNDECIDABLE and "1 seed" in frl.basis and "in 2 of 3 seeds" in frl.basis
    # HRL's count censored, the other side of the same claim: a bound that cannot overturn it
    status = {"HRL": [budget] * 3}
    c = {(x.claim, x.where): x for x in check_claims(_per_seed(t9, t7, (0, 1, 2), status))}
    assert c[("HRL+options needs fewer samples than HRL", "all layers (Table 9)")].verdict == REPRODUCED


def test_one_seed_decides_no_claim_and_shows_its_numbers():
    from f16rl.experiments.paper.claims import CONSTRUCTION, UNDECIDABLE, check_claims

    t9, t7 = _known()
    claims = check_claims(_per_seed(t9, t7, (4,)))
    assert claims and all(c.verdict == UNDECIDABLE for c in claims)
    c1 = next(c for c in claims if c.claim == SAMPLES_VS_FRL25)
    assert "HRL 10.00 M" in c1.ours and "1 seed" in c1.basis and "the seed's FRL25 - HRL samples (M) +110" in c1.basis
    rank = next(c for c in claims if c.claim == RANKING)
    assert "is not the claimed one" in rank.basis
    # the construction does not need seeds: it is the protocol's
    one = check_claims(_per_seed(t9, t7, (4,), {"FRL25": ["not converged (thesis stop 119.9 M)"]}))
    assert next(c for c in one if c.claim == SAMPLES_VS_FRL25).verdict == CONSTRUCTION


@pytest.mark.parametrize("name", [".hidden", "a/b", "x y", ""])
def test_a_settings_name_is_a_name_resume_accepts(name):
    """Issue 25 item 20: a name starting with a dot made a hidden run folder that --resume then
    refused; the settings' name rule is now the run id's."""
    from f16rl.experiments.common.runs import RUN_ID
    from f16rl.experiments.paper import protocol as paper

    with pytest.raises(ConfigError, match="plain name"):
        paper.settings_from_dict({"name": name, "runs_per_layer": 1, "strategies": ["hrl"]})
    ok = paper.settings_from_dict({"name": "paper-test.v2", "runs_per_layer": 1, "strategies": ["hrl"]})
    assert RUN_ID.fullmatch(ok.name + "_s0_20261225T000000Z")
