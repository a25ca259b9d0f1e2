"""The study's report: logs/<run-id>/report.md, Tables 5.3 and 5.4 as CSV, the figures.

Scores are the benchmark of chapter 5: the mean total reward over the 200-seed test set of a
run's policy. Two columns: the *selected* policy (the F-16 protocol, the thesis's best evaluated
policy: of the greedy policies evaluated during the run, the one with the best validation-set
mean; the test set selects nothing) and the *final* greedy policy (the study's score before).
A table cell is the mean +- sample std (ddof 1) of the runs' scores, beside the thesis's number
and the difference ours - thesis.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from f16rl.experiments.common.tables import dict_rows, md_lines, write_csv
from f16rl.fileio import write_text_atomic
from f16rl.experiments.pendulum.dynamics import EPISODE_STEPS
from f16rl.experiments.pendulum.study import FIGURE54, TABLE53, TABLE54, StudyResult

_NAMES = {"pd": "PD control", "flat": "Flat-RL", "hrl": "HRL", "hybrid": "Hybrid HRL"}
_SECTION = {"pd": "5.1", "flat": "5.2", "hrl": "5.3", "hybrid": "5.4"}


def _std(x) -> float:
    x = np.asarray(x, dtype=np.float64)
    return float(x.std(ddof=1)) if x.size > 1 else 0.0


def table53_rows(res: StudyResult) -> list[dict]:
    cfg = res.cfg
    thesis = {n: (e, m, s) for n, e, m, s in cfg.thesis_table53}
    rows = []
    for case, n in enumerate(cfg.sweep_torque_bins, 1):
        runs = res.of(TABLE53, "flat", n)
        sc = [r.score for r in runs]
        fs = [r.final_score for r in runs]
        te, tm, ts = thesis.get(n, (0, float("nan"), float("nan")))
        rows.append({
            "case": case, "theta_bins": cfg.theta_bins, "thdot_bins": cfg.thdot_bins, "torque_bins": n,
            "search_space": cfg.n_states * n, "samples_per_pair": cfg.samples_per_pair,
            "episodes": runs[0].episodes, "thesis_episodes": te, "runs": len(runs),
            "plant_steps": runs[0].steps, "updates_mean": float(np.mean([r.updates for r in runs])),
            "score_mean": float(np.mean(sc)), "score_std": _std(sc), "final_mean": float(np.mean(fs)),
            "final_std": _std(fs), "thesis_mean": tm, "thesis_std": ts, "difference": float(np.mean(sc)) - tm,
            "final_difference": float(np.mean(fs)) - tm,
            "selected_episodes_mean": float(np.mean([r.selected_episodes for r in runs])),
            "training_s_mean": float(np.mean([r.seconds for r in runs])),
        })
    return rows


def table54_rows(res: StudyResult) -> list[dict]:
    cfg = res.cfg
    thesis = {m: (e, mm, s) for m, e, mm, s in cfg.thesis_table54}
    torques = " ".join(f"{v:.2g}" for v in cfg.torques())
    space = {"pd": "continuous, swing-up and balance mode", "flat": f"[{torques}]",
             "hrl": f"[{torques}] (temp. extended)", "hybrid": f"[{torques}] + PD (temp. extended)"}
    rows = []
    for kind in ("pd", "flat", "hrl", "hybrid"):
        te, tm, ts = thesis[kind]
        if kind == "pd":  # it does not learn: nothing to select, both columns its one score
            sc, eps, steps, upd, secs, n = [float(res.pd_returns.mean())], 0, 0, 0.0, 0.0, 1
            fs, sel_eps = sc, 0.0
        else:
            runs = res.of(TABLE54, kind, cfg.torque_bins)
            sc = [r.score for r in runs]
            fs = [r.final_score for r in runs]
            sel_eps = float(np.mean([r.selected_episodes for r in runs]))
            eps, steps, n = runs[0].episodes, runs[0].steps, len(runs)
            upd = float(np.mean([r.updates for r in runs]))
            secs = float(np.mean([r.seconds for r in runs]))
        rows.append({
            "method": kind, "name": _NAMES[kind], "section": _SECTION[kind], "action_space": space[kind],
            "episodes": eps, "thesis_episodes": te, "runs": n, "plant_steps": steps, "updates_mean": upd,
            "score_mean": float(np.mean(sc)), "score_std": _std(sc), "final_mean": float(np.mean(fs)),
            "final_std": _std(fs), "thesis_mean": tm, "thesis_std": ts, "difference": float(np.mean(sc)) - tm,
            "final_difference": float(np.mean(fs)) - tm, "selected_episodes_mean": sel_eps, "training_s_mean": secs,
        })
    return rows


def _table(t: int) -> str:
    return {TABLE53: "5.3", TABLE54: "5.4", FIGURE54: "fig5.4"}[t]


def runs_rows(res: StudyResult) -> list[dict]:
    return [{"table": _table(j.table), "method": j.method.kind,
             "torque_bins": j.method.n_torques, "run": j.run, "stream_key": r.key, "episodes": r.episodes,
             "plant_steps": r.steps, "updates": r.updates, "explorations": r.explorations,
             "training_s": round(r.seconds, 4), "score": r.score, "score_std_over_seeds": _std(r.test_returns),
             "final_score": r.final_score, "final_score_std_over_seeds": _std(r.final_test_returns),
             "validation_score": r.validation_score, "final_validation_score": r.curve[-1].validation_mean,
             "selected_episodes": r.selected_episodes, "visited_states": int((r.visits.sum(axis=1) > 0).sum())}
            for j, r in zip(res.jobs, res.results)]


def curve_rows(res: StudyResult) -> list[dict]:
    return [{"table": _table(j.table), "method": j.method.kind,
             "torque_bins": j.method.n_torques, "run": j.run, "episodes": p.episodes,
             "validation_mean": p.validation_mean, "test_mean": p.test_mean, "train_mean": p.train_mean,
             "selected": int(i == r.selected)}
            for j, r in zip(res.jobs, res.results) for i, p in enumerate(r.curve)]


def _pm(m: float, s: float) -> str:
    return f"{m:.0f} +/- {s:.0f}"


def _set(name: str, seeds: np.ndarray) -> str:
    return f"{name}: {seeds.size} lower-half seeds ({seeds[0]} .. {seeds[-1]})"


def write_report(res: StudyResult, run_dir: Path, run_id: str, figures: list[str], log_name: str | None) -> Path:
    """The CSVs and report.md into ``run_dir`` (atomically); returns the report's path."""
    cfg = res.cfg
    t53, t54 = table53_rows(res), table54_rows(res)
    for name, rows in (("table53.csv", t53), ("table54.csv", t54), ("runs.csv", runs_rows(res)),
                       ("curves.csv", curve_rows(res))):
        write_csv(run_dir / name, *dict_rows(rows), line_end="\n")
    out = [f"# Pendulum study (thesis Part II chapter 5): run {run_id}", "",
           f"Seed {res.seed}, {res.runs} run(s) per learner{' (--quick: fewer episodes)' if res.quick else ''}, "
           f"whole study {res.seconds:.1f} s. Environment: Gymnasium's {cfg.env_id} ({EPISODE_STEPS} steps per "
           f"episode); {_set('test set', res.test_seeds)}, {_set('validation set', res.val_seeds)}, "
           f"{_set('training pool', res.train_seeds)} (pairwise disjoint). Benchmark: mean total reward over the "
           "test set; mean +/- std over the runs. *Selected*: each run's policy chosen on the validation set (the "
           "greedy policy evaluated after every "
           f"1/{cfg.curve_points} of the run's episodes and at its end, the one with the best validation mean, the "
           "earliest of equals; the F-16 protocol, which keeps each run's best evaluated policy as the thesis "
           "does), scored on the test set, which selects nothing. *Final*: the greedy policy after the last "
           "training episode (alpha constant, greediness ending at "
           f"{cfg.greedy_end:g}), scored on the test set. Settings and every choice the chapter leaves open: "
           "src/f16rl/data/pendulum.toml. Samples = plant steps (the thesis's count, episodes x 200); updates = "
           "the learner's Q updates (one per step for flat RL, one per option for HRL and hybrid).", "",
           "## Table 5.3: flat RL, torque bins at 400 samples per state-action pair", ""]
    out += md_lines(["case", "dtheta", "dthetadot", "dT", "search space", "s/sap", "episodes (thesis)", "plant steps",
                     "updates", "ours: selected", "ours: final", "thesis", "selected - thesis", "final - thesis",
                     "selected at episode (mean)", "training s"],
                    [[r["case"], r["theta_bins"], r["thdot_bins"], r["torque_bins"], r["search_space"],
                      r["samples_per_pair"], f"{r['episodes']} ({r['thesis_episodes']})", r["plant_steps"],
                      f"{r['updates_mean']:.0f}", _pm(r["score_mean"], r["score_std"]),
                      _pm(r["final_mean"], r["final_std"]), _pm(r["thesis_mean"], r["thesis_std"]),
                      f"{r['difference']:+.0f}", f"{r['final_difference']:+.0f}", f"{r['selected_episodes_mean']:.0f}",
                      f"{r['training_s_mean']:.2f}"]
                     for r in t53], "r" * 16)
    out += ["", "## Table 5.4: the four methods", ""]
    out += md_lines(["method", "section", "action space", "episodes (thesis)", "plant steps", "updates",
                     "ours: selected", "ours: final", "thesis", "selected - thesis", "final - thesis",
                     "selected at episode (mean)", "training s"],
                    [[r["name"], r["section"], r["action_space"],
                      "N/A" if r["method"] == "pd" else f"{r['episodes']} ({r['thesis_episodes']})", r["plant_steps"],
                      f"{r['updates_mean']:.0f}", _pm(r["score_mean"], r["score_std"]),
                      _pm(r["final_mean"], r["final_std"]), _pm(r["thesis_mean"], r["thesis_std"]),
                      f"{r['difference']:+.0f}", f"{r['final_difference']:+.0f}",
                      "N/A" if r["method"] == "pd" else f"{r['selected_episodes_mean']:.0f}",
                      f"{r['training_s_mean']:.2f}"]
                     for r in t54], "lll" + "r" * 10)
    pd_std = _std(res.pd_returns)
    fig = [r for j, r in zip(res.jobs, res.results) if j.table == FIGURE54]
    if fig:
        f = fig[0]
        out += ["", f"Fig. 5.4's left trace: one flat-RL run with {f.method.n_torques} torques ({f.episodes} episodes, "
                f"400 s/sap): test score {f.score:.0f} selected, {f.final_score:.0f} final (the thesis gives no number "
                "for it)."]
    sets = res.pd_set_means
    out += ["", f"PD's +/- 0 is over runs (it does not learn: nothing to select, both columns its one score); over "
            f"the test seeds its total reward has std {pd_std:.0f}. Over {sets.size} disjoint sets of "
            f"{res.pd_set_seeds.shape[1]} lower-half seeds ({res.pd_set_seeds[0, 0]} .. {res.pd_set_seeds[-1, -1]}, "
            f"the first the test set) PD's mean is {sets.mean():.1f} +/- {_std(sets):.1f} (std of the set means; "
            f"{sets.min():.1f} .. {sets.max():.1f}): the spread the choice of test set alone gives. Training s: "
            "the compiled training episodes only (evaluations and logging not counted).", ""]
    if figures:
        out += ["## Figures", ""] + [f"![{f}]({f})" for f in figures] + [""]
    out += ["## Files", "", "table53.csv, table54.csv (the tables: score_* the selected policy, final_* the final "
            "one), runs.csv (every run: both scores, the validation scores, where the policy was selected), "
            "curves.csv (learning curves: validation- and test-set means of the greedy policy at every "
            "evaluation point, the selected point marked, and the mean training return per chunk)"
            + (f"; {log_name}: every training episode and every test episode of each run's selected policy and "
               f"of PD (replay one with `f16rl replay {log_name} --episode N`)" if log_name else "") + ".", ""]
    return write_text_atomic(run_dir / "report.md", "\n".join(out))
