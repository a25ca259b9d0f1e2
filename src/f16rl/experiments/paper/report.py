"""The report of one `f16rl paper` run: logs/<run-id>/report.md, one CSV per table, the figures.

The tables are the run's own rows of :func:`f16rl.experiments.paper.tables.seed_tables` (the
same rows the report over seeds combines: one seed is its N = 1 case), written as CSV (keys as
column names, whole counts as integers) and as markdown (readable titles, counts as
``1,234,567``); the thesis' conclusions are checked on the same rows (:mod:`.sections`). Besides
them: the stages (wall time, samples/s), the classical cascade beside the learned controllers,
the trained-on x flown-on section of a run trained on JSBSim, our model's evidence on why the
numbers differ from the thesis', and the figures.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from f16rl.experiments.common.tables import cell
from f16rl.experiments.paper import efficiency
from f16rl.experiments.paper.figures import (plot_flat_curve, plot_flat_visits, plot_heldout_curves, plot_layer_curves,
                                             plot_layer_visits, score_domain)
from f16rl.experiments.paper.results import TWIN_DIR, paper_results
from f16rl.experiments.paper.sections import aircraft_lines, claims_section, protocol_lines
from f16rl.experiments.paper.tables import (CLASSICAL, LAYER_STRATEGIES, TABLE_NAMES, TRAIN_FLY_PLANTS,
                                            TRAIN_FLY_SETS, RunTables, extra_strategies, hier_samples, md_table,
                                            seed_tables, validation_scores, write_csv)
from f16rl.fileio import write_text_atomic
from f16rl.hierarchy import FLAT_TASK, Strategy, layer_label, strategy_label
from f16rl.plants.registry import Stepping, plant_entry

__all__ = ["classical_section", "model_evidence", "train_fly_section", "write_report"]


# -- evidence on the model differences -------------------------------------------------

def model_evidence(paper, run=None) -> list[str]:
    """Our linear model's longitudinal modes and elevator sign beside the thesis' Table 2
    (``run``'s aircraft's model; None: the committed JSBSim trim's)."""
    try:
        from f16rl.model import states
        from f16rl.model.trimfile import load_trim

        model = run.linear_model() if run is not None else load_trim().linear_model
    except Exception as exc:  # noqa: BLE001 - the report still gets written without the trim
        return [f"- (trim file unavailable: {exc})"]
    idx = [states.V, states.ALPHA, states.THETA, states.Q]
    ev = np.linalg.eigvals(model.A[np.ix_(idx, idx)])
    pairs = sorted({(round(e.real, 6), round(abs(e.imag), 6)) for e in ev if abs(e.imag) > 1e-9},
                   key=lambda p: -np.hypot(*p))
    lines = []
    t2 = paper["table2"]
    if len(pairs) >= 2:
        (sr, si), (pr, pi) = pairs[0], pairs[1]
        wn_sp, wn_ph = np.hypot(sr, si), np.hypot(pr, pi)
        lines.append(f"- short period: ours {sr:.4f} +/- {si:.4f}j (wn {wn_sp:.3f} rad/s, zeta {-sr / wn_sp:.3f}); "
                     f"thesis {t2['short_period']['real']} +/- {t2['short_period']['imag']}j "
                     f"(wn {t2['short_period']['wn']}, zeta {t2['short_period']['damping']}): natural frequency "
                     f"{(wn_sp / t2['short_period']['wn'] - 1) * 100:+.0f} %")
        lines.append(f"- phugoid: ours {pr:.4f} +/- {pi:.4f}j (zeta {-pr / wn_ph:.3f}); thesis "
                     f"{t2['phugoid']['real']} +/- {t2['phugoid']['imag']}j (zeta {t2['phugoid']['damping']})")
    else:
        lines.append(f"- eigenvalues of our 4-state (V, alpha, theta, q) model: {np.round(ev, 4).tolist()}")
    a_qde = model.A[states.Q, states.DELTA_E]
    if run is not None and run.on_thesis_aircraft:
        lines.append(f"- pitch acceleration per elevator, A[q, delta_e] = {a_qde:.3f} 1/s^2: the thesis's own "
                     "aircraft (docs/stevens-lewis-f16.md reproduces its Tables 1-2)")
        return lines
    lines.append(f"- pitch acceleration per elevator, A[q, delta_e] = {a_qde:.3f} 1/s^2 "
                 f"({'positive' if a_qde > 0 else 'negative'}): JSBSim's F-16 lift falls with positive elevator "
                 "(dCL/d(de) ~ -0.19 /rad), the opposite sign to the thesis' Stevens & Lewis model, so a learned "
                 "elevator policy does not carry over between the two models and the per-layer difficulty differs")
    return lines


# -- the report ------------------------------------------------------------------------

def write_report(run) -> Path:
    paper = paper_results()
    d = run.run_dir
    tables = seed_tables(run, paper)
    for name in TABLE_NAMES:
        if name in tables:
            write_csv(d / f"{name}.csv", *tables[name])
    if "samples_to_score" in tables:  # per seed only: over seeds it is read with its censoring (Kaplan-Meier)
        write_csv(d / "samples_to_score.csv", *tables["samples_to_score"])
    h6, r6 = tables["table6"]
    h7, r7 = tables["table7"]
    h8, r8 = tables["table8"]
    h9, r9 = tables["table9"]
    h8h, r8h = tables["table8_heldout"]
    h9s, r9s = tables["table9_sets"]
    hv, vrows = tables["validation_plants"]
    base_note, sets_note = tables.notes["table9"], tables.notes["table9_sets"]
    stage_rows = [[s.name, s.strategy, s.task, s.run, s.seed, s.samples, s.steps, s.episodes, s.wall_time_s,
                   s.samples_per_s, s.best_score, s.samples_to_best, s.converged, run.status(s)]
                  for s in run.stages.values()]
    stage_header = ["stage", "strategy", "task", "run", "seed", "samples", "steps", "episodes", "wall_time_s",
                    "samples_per_s", "best_score", "samples_to_best", "converged", "status"]
    write_csv(d / "stages.csv", stage_header, stage_rows)
    plants = list(run.validation)
    figs = _figures(run)

    total_samples = sum(s.samples for s in run.stages.values())
    train_time = sum(s.wall_time_s for s in run.stages.values())
    md = [f"# f16rl paper: run {run.run_id}", ""] + protocol_lines(
          run.settings, run.config, run.stages.values(), run.linear_model() if run.on_thesis_aircraft else None) + [
          "",
          *aircraft_lines(run),
          f"Seed {run.seed}, training plant {run.plant}, settings `{run.settings.name}` "
          f"({run.settings.runs_per_layer} runs per layer, strategies {', '.join(run.settings.strategies)}), "
          f"validation on {', '.join(plants) or 'no plant'}.",
          f"Trim file digest {getattr(run, 'trim_digest', '') or 'unknown'} (the linear model the agents trained on).",
          f"Total training samples {total_samples:,d} in {train_time:.1f} s of training "
          f"({total_samples / train_time / 1e6 if train_time else float('nan'):.2f} M samples/s); "
          f"this invocation's wall time {run.wall_time_s:.1f} s"
          + (f" (resumed: {len(run.resumed_stages)} stages loaded from disk)" if run.resumed_stages else "") + ".",
          "", "## The thesis' conclusions checked", ""]
    md += claims_section({run.seed: tables}, 1)
    md += ["", "## Table 6: FRL, policy evaluation score and samples", "", md_table(h6, r6),
           "", "## Table 7: HRL and HRL+options per layer (mean and std over runs)", "", md_table(h7, r7),
           "", f"## Table 8: validation tracking scores (Eq. 10, % of 250 m) on the {run.plant} plant", "",
           md_table(h8, r8),
           "", f"## Table 9: samples, tracking error, sample efficiency (baseline: {base_note})", "",
           md_table(h9, r9),
           "", "## Table 8, held-out tasks: validation tracking scores on every validation plant", "",
           "The held-out tasks (data/heldout_tasks.toml: other step sizes, ramp rates, sine periods and mixes) "
           "were fixed before any further tuning and never used to choose a setting; every setting was chosen on "
           "the tuning set (the paper's six tests above).", "",
           md_table(h8h, r8h) if r8h else "(not flown: this run's validation predates the held-out set)",
           "", f"## Table 9 by task set and plant (sample efficiency baseline: {sets_note})", "",
           md_table(h9s, r9s),
           "", "## Samples to a held-out score (the primary efficiency measure)", "",
           *efficiency.run_section(run),
           "", "## Validation scores by plant (same controllers)", "", md_table(hv, vrows),
           ] + train_fly_section(run, tables) + [
           "", "## The classical cascade and hybrid HRL", ""] + classical_section(run, plants) + [
           "", "## Wall time and samples/s per stage", "", md_table(
               ["stage", "samples", "steps", "samples_to_best", "wall_time_s", "M samples/s", "M steps/s",
                "best_score", "status"],
               [[s.name, s.samples, s.steps, s.samples_to_best, s.wall_time_s, s.samples_per_s / 1e6,
                 s.steps / s.wall_time_s / 1e6 if s.wall_time_s else None, s.best_score, run.status(s)]
                for s in run.stages.values()]
               + [[f"validation/{p}", "-", run.validation[p].get("steps"), None, run.validation[p].get("wall_time_s"),
                   None, None, None, "-"] for p in plants]),
           "", "## Why our numbers differ from the paper's", "",
           ("This run trained on the thesis's own aircraft, the Stevens & Lewis F-16 linearised at its trim "
            "(docs/stevens-lewis-f16.md: its Tables 1-2 reproduced): a difference from the thesis here is not the "
            "aircraft's. Measured on its model:" if run.on_thesis_aircraft else
            "The thesis trained on the Stevens & Lewis F-16 linearised at its trim; we train on the linearisation "
            "of JSBSim's F-16 at h = 15000 ft, V = 500 ft/s (docs/jsbsim-f16.md). Measured on our model:"), ""]
    md += model_evidence(paper, run if run.on_thesis_aircraft else None)
    md += ["- the thesis' episode details (training signal generator, test signals, validation tasks of Fig. 10, "
           "discount, initial Q) are only partly specified: ours are documented in data/learning_default.toml, "
           "learning/signals.py and data/validation_tasks.toml, so test-by-test comparisons are indicative only",
           "- JSBSim validation adds what the linear model lacks: the one-sample input delay of JSBSim's "
           "run() (docs/jsbsim-f16.md), the elevator actuator's 60 deg/s rate limit (the linear model's actuator "
           "is a pure 20.2 rad/s lag; `f16rl compare --actuator jsbsim` flies the linear model with both), the "
           "aerodynamic tables' nonlinearity and kinks, the engine's rate limits (the flaps are fixed retracted in "
           "our aircraft: their switch at alpha = 5 deg is gone)", "",
           "## Figures", ""] + [f"![{f}]({f})" for f in figs]
    in_kernels = plant_entry(run.plant).learns_by is Stepping.KERNEL
    stepper = "the kernel stepper" if in_kernels else f"{run.plant}, re-driven"
    logs = sorted(p.name for p in d.glob("*.mcap"))
    if logs:
        md += ["", f"Every training episode (replayable on {stepper}), every evaluation (event) and every "
               "validation flight (with its 100 Hz series) is in the run's MCAP log(s): " + ", ".join(logs) + "."]
    else:
        md += ["", "This run wrote no MCAP log (`f16rl paper --no-log`): its episodes cannot be replayed or "
               "browsed; rerun without `--no-log` to record them."]
    path = d / "report.md"
    write_text_atomic(path, "\n".join(md) + "\n")
    return path



def train_fly_section(run, tables: RunTables) -> list[str]:
    """The report's trained-on x flown-on section (issue 13 item 2) of the run's ``train_fly``
    table; nothing for a linear-trained run (it has none)."""
    if "train_fly" not in tables:
        return []
    _, rows = tables["train_fly"]
    md_header = ["strategy", "trained on", "samples", "plant steps"] + [
        f"{set_label}, flown on {p}" for set_label, _ in TRAIN_FLY_SETS for p in TRAIN_FLY_PLANTS]
    md_rows = []
    for row in rows:
        cells = []
        for i in range(4, len(row), 2):
            mean, exits = row[i], row[i + 1]
            cells.append("-" if mean is None else f"{mean:.2f}" + (f" ({exits} left the envelope)" if exits else ""))
        md_rows.append(row[:2] + [cell(row[2], count=True), cell(row[3], count=True)] + cells)
    return ["", f"## Trained on linear / {run.plant} x flown on linear / JSBSim", "",
            f"Every strategy trained twice by the same protocol, stage seeds and stopping rules: on the linear "
            f"model (the linear-trained twin, `{TWIN_DIR}/`, bit for bit `f16rl paper --seed {run.seed}` "
            f"with these settings) and on {run.plant}; each greedy controller flies the tuning tasks (the paper's "
            f"six tests, used to choose settings) and the held-out tasks (never used) on both plants. Cells: the "
            f"Eq. 10 mean over the set's tasks (% of 250 m, higher is better); train_fly.csv has the numbers.", "",
            md_table(md_header, md_rows)]


def classical_section(run, plants: list[str]) -> list[str]:
    """What a flight-control engineer's cascade (f16rl.classical, designed on the linear model,
    trained on nothing) scores beside the learned controllers, on every validation plant."""
    rows = []
    for s in [s for s in run.controllers() if not Strategy(s).flat] + [CLASSICAL]:
        label = CLASSICAL if s == CLASSICAL else strategy_label(s)
        samples = 0 if s == CLASSICAL else hier_samples(run, s)
        rows.append([label, samples] + [validation_scores(run, p).get(label, {}).get("mean") for p in plants])
    return ["The classical cascade (`f16rl design`, docs/classical.md) was designed on the linear model alone, "
            "not on these tasks; hybrid HRL (thesis section 5.4) adds each layer's classical loop to the layer's "
            "actions and learns when to hand over to it.", "",
            md_table(["strategy", "samples"] + plants, rows)]


def _figures(run) -> list[str]:
    d = run.run_dir
    names = []
    for layer, fig in (("q_delta_e", 15), ("gamma_q", 16), ("h_gamma", 17)):
        by = {s: run.runs(s, layer) for s in LAYER_STRATEGIES + extra_strategies(run)}
        if any(by.values()):
            n = f"fig{fig}_curves_{layer}.png"
            plot_layer_curves(by, d / n, f"Fig. {fig}: {layer_label(layer)} learning curves",
                              domain=score_domain(layer, config=run.config))
            names.append(n)
    for s, fig, hfig in (("frl25", 11, 12), ("frl97711", 13, 14)):
        st = run.best(s, "flat")
        if st is not None:
            n = f"fig{fig}_curve_{s}.png"
            plot_flat_curve(st, d / n, f"Fig. {fig}: {strategy_label(s)} learning process",
                            domain=score_domain(FLAT_TASK, s, run.config))
            names.append(n)
            v = run.config.flat[s]
            shape = (v["h"].bins, v["q"].bins, v["gamma"].bins)
            n = f"fig{hfig}_visits_{s}.png"
            plot_flat_visits(st, shape, d / n, f"Fig. {hfig}: {strategy_label(s)} state and action visits")
            names.append(n)
    bottoms = {strategy_label(s): run.best(s, "q_delta_e") for s in LAYER_STRATEGIES if run.best(s, "q_delta_e")}
    if bottoms:
        q = run.config.discretisation["q"].discretiser()
        n = "fig6_visits_q_err.png"
        plot_layer_visits(bottoms, np.asarray(q.values), d / n,
                                  "Fig. 6: q_err state visits of the best q - delta_e runs", "q_err bin centre [deg/s]")
        names.append(n)
    curves = efficiency.run_curves(run)
    if curves:
        plot_heldout_curves({s: {run.seed: c} for s, c in curves.items()}, d / efficiency.FIGURE,
                                f"Samples to a held-out score: seed {run.seed}, trained on {run.plant}",
                                efficiency.score_thresholds())
        names.append(efficiency.FIGURE)
    for p in run.validation.values():
        names += p.get("figures", [])
    return names
