"""One paper run's tables, as rows: the one code path of every table both reports show.

:func:`seed_tables` computes every table of one run (one seed) from its persisted stages and
the thesis' published numbers (:mod:`.results`); the gaps are computed, never written by
hand. The one-seed report (:mod:`.report`) writes exactly these rows (CSV and markdown); the
report over many seeds (:mod:`.multiseed_report`) combines them row by row over the seeds,
and the thesis' claims (:mod:`.claims`) are checked on them: the one-seed report is the N = 1
case of the same tables.

Sample counts: a run's *samples* are all agent updates until it stopped, as the paper's
Table 7 counts them (one 10 ms step for Q(lambda), one completed option for HRL+options:
agent decisions); its *plant steps* the 10 ms training steps flown (evaluation flights not
counted); *samples to best* the count at its best evaluation. A run stops by the 98 % rule
(Eq. 11) or at its limit (protocol.RunStop: the safety budget, the thesis' own stop, an explicit
cap); its *status* says which, and a run stopped by a limit is "not converged".
Table 9 follows the paper: HRL samples = sum over layers of the mean samples
of the runs of that layer; error = the Table 8 average; sample efficiency =
(samples_FRL25 / samples) * (error_FRL25 / error), with our FRL25 when it ran, else the
paper's FRL25 (said in the table).

The CSVs keep machine-readable keys as column names and write counts (samples, steps,
episodes) as integers whenever they are whole; report.md shows the same tables with readable
titles (:data:`COLUMN_TITLES`) and counts as ``1,234,567`` (:func:`write_csv`, :func:`md_table`:
:mod:`f16rl.experiments.common.tables` with the paper's columns).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from f16rl.experiments.common import tables as common_tables
from f16rl.experiments.paper.results import paper_results
from f16rl.hierarchy import LAYERS, PAPER_STRATEGIES, Strategy, layer_key, layer_label, strategy_label
from f16rl.hierarchy import STRATEGIES as STRATEGIES_ALL
from f16rl.plants.registry import JSBSIM, LINEAR

__all__ = ["CLASSICAL", "COLUMN_TITLES", "COUNT_COLUMNS", "FLAT_STRATEGIES", "LAYER_STRATEGIES", "STRATEGIES",
           "TABLE_NAMES", "TASK_SETS", "TRAIN_FLY_PLANTS", "TRAIN_FLY_SETS", "RunTables", "extra_strategies",
           "hier_samples", "layer_stats", "md_table", "runs_status", "seed_tables", "strategy_counts", "table6",
           "table7", "table8", "table8_heldout", "table9", "table9_sets", "train_fly_table", "validated_labels",
           "validation_plants_table", "validation_scores", "write_csv"]

#: the paper's strategies (Table 3) by kind: the report compares them with its numbers
FLAT_STRATEGIES = tuple(s for s in PAPER_STRATEGIES if s.flat)
LAYER_STRATEGIES = tuple(s for s in PAPER_STRATEGIES if not s.flat)
STRATEGIES = PAPER_STRATEGIES
#: the validation row of the classical cascade (experiments.paper_validate.CLASSICAL)
CLASSICAL = "classical"


def extra_strategies(run) -> tuple[Strategy, ...]:
    """The run's strategies the paper has no numbers for (hybrid HRL), in table order."""
    return tuple(Strategy(s) for s in STRATEGIES_ALL if s in run.settings.strategies and s not in PAPER_STRATEGIES)



#: columns that hold counts (samples, steps, episodes, runs): integers in the CSVs when they
#: are whole (a mean of counts may not be), ``1,234,567`` in report.md
COUNT_COLUMNS = frozenset({"runs", "samples", "steps", "episodes", "samples_to_best", "ours_samples",
                           "ours_samples_to_best", "paper_samples", "ours_samples_mean", "ours_samples_std",
                           "paper_samples_std", "ours_steps", "ours_steps_mean", "ours_samples_to_best_mean"})

#: report.md column titles of the CSV keys (a key not listed is its own title). A run's "samples"
#: are its count when the 98 % rule fired (or when a limit ended it: the status column says which),
#: the thesis's measure; samples to a held-out score (efficiency.py) is the primary one (issue 21)
COLUMN_TITLES = {
    "samples": "samples when the 98 % rule fired",
    "ours_score": "score (ours)", "ours_samples_to_best": "samples to best (ours)",
    "ours_samples": "samples when the 98 % rule fired (ours)",
    "paper_score": "score (paper)", "paper_samples": "samples (paper)", "ours_score_mean": "score mean (ours)",
    "ours_score_std": "score std (ours)", "ours_samples_mean": "samples when the 98 % rule fired, mean (ours)",
    "ours_samples_std": "samples std (ours)", "paper_score_std": "score std (paper)",
    "paper_samples_std": "samples std (paper)", "sample_efficiency": "sample efficiency",
    "samples_to_best": "samples to best", "wall_time_s": "wall time [s]", "samples_per_s": "samples/s",
    "best_score": "best score", "task_set": "task set", "steps": "plant steps", "ours_steps": "plant steps (ours)",
    "ours_steps_mean": "plant steps mean (ours)", "ours_samples_to_best_mean": "samples to best mean (ours)",
    "converged": "runs converged", **{f"test{i}": f"test {i}" for i in range(1, 100)},
}

#: the task sets of a validation stage (f16rl.tasks.altitude_tasks.TASK_SETS): the tuning set
#: (the paper's six tests, settings were chosen on it) and the held-out set (never used to choose)
TASK_SETS = ("tuning", "heldout")


def write_csv(path: Path, header: list[str], rows: list[list]) -> Path:
    """A table's CSV (:func:`f16rl.experiments.common.tables.write_csv` with the paper's count columns)."""
    return common_tables.write_csv(path, header, rows, counts=COUNT_COLUMNS)


def md_table(header: list[str], rows: list[list]) -> str:
    """A markdown table of CSV-keyed columns: readable titles, counts as whole numbers."""
    return common_tables.md_table(header, rows, titles=COLUMN_TITLES, counts=COUNT_COLUMNS)


# -- tables ----------------------------------------------------------------------------

def table6(run, paper) -> tuple[list[str], list[list]]:
    header = ["controller", "ours_score", "ours_samples_to_best", "ours_samples", "paper_score", "paper_samples",
              "ours_steps", "status"]
    rows = []
    for s in FLAT_STRATEGIES:
        st = run.best(s, "flat")
        p = paper["table6"][Strategy(s).paper_key]
        rows.append([strategy_label(s), st.best_score if st else None, st.samples_to_best if st else None,
                     st.samples if st else None, p["score"], p["samples"], st.steps if st else None,
                     run.status(st) if st else "not run"])
    return header, rows


def runs_status(run, stages) -> str:
    """One status for several runs: "converged" if all were, else how many were stopped and by what."""
    stages = list(stages)
    bad = [st for st in stages if not st.converged]
    if not bad:
        return "converged" if stages else "not run"
    texts = {run.status(st) for st in bad}
    what = texts.pop() if len(texts) == 1 else "; ".join(sorted({run.stop(st).reason for st in bad}))
    return f"{len(bad)} of {len(stages)} runs {what}"


def layer_stats(run, strategy: str, layer: str) -> dict | None:
    runs = run.runs(strategy, layer)
    if not runs:
        return None
    sc = np.array([r.best_score for r in runs])
    sa = np.array([r.samples for r in runs], float)
    return {"n": len(runs), "score": float(sc.mean()), "score_std": float(sc.std(ddof=1)) if len(runs) > 1 else 0.0,
            "samples": float(sa.mean()), "samples_std": float(sa.std(ddof=1)) if len(runs) > 1 else 0.0,
            "best": max(r.best_score for r in runs), "steps": float(np.mean([r.steps for r in runs])),
            "samples_to_best": float(np.mean([r.samples_to_best for r in runs])),
            "converged": sum(bool(r.converged) for r in runs), "status": runs_status(run, runs)}


def table7(run, paper) -> tuple[list[str], list[list]]:
    header = ["strategy", "layer", "runs", "ours_score_mean", "ours_score_std", "ours_samples_mean",
              "ours_samples_std", "paper_score", "paper_score_std", "paper_samples", "paper_samples_std",
              "ours_steps_mean", "ours_samples_to_best_mean", "converged", "status"]
    rows = []
    for s in LAYER_STRATEGIES + extra_strategies(run):
        p = paper["table7"].get(Strategy(s).paper_key, {}) if Strategy(s) in PAPER_STRATEGIES else {}
        tot, tot_std, tot_steps, tot_best, tot_conv = 0.0, 0.0, 0.0, 0.0, 0
        have = True
        for layer in reversed(LAYERS):
            st = layer_stats(run, s, layer)
            pl = p.get(layer_key(layer), {})
            if st is None:
                have = False
            else:
                tot += st["samples"]
                tot_std += st["samples_std"]  # the paper's total std is the sum of the layer stds
                tot_steps += st["steps"]
                tot_best += st["samples_to_best"]
                tot_conv += st["converged"]
            rows.append([strategy_label(s), layer_label(layer), st["n"] if st else 0, st and st["score"],
                         st and st["score_std"], st and st["samples"], st and st["samples_std"], pl.get("score"),
                         pl.get("score_std"), pl.get("samples"), pl.get("samples_std"), st and st["steps"],
                         st and st["samples_to_best"], st and st["converged"], st["status"] if st else "not run"])
        every = [r for layer in LAYERS for r in run.runs(s, layer)]
        rows.append([strategy_label(s), "total", "", None, None, tot if have else None, tot_std if have else None,
                     None, None, p.get("total_samples"), p.get("total_samples_std"), tot_steps if have else None,
                     tot_best if have else None, tot_conv if have else None,
                     runs_status(run, every) if have else "not run"])
    return header, rows


def validation_scores(run, plant: str, task_set: str = "tuning") -> dict[str, dict]:
    """controller label -> its record (scores, terminations, mean) of ``task_set`` on ``plant``
    (empty if not flown: a run validated before the held-out set existed has none)."""
    stage = run.validation.get(plant, {})
    part = stage if task_set == "tuning" else stage.get(task_set, {})
    return part.get("controllers", {})


def validated_labels(run) -> list[str]:
    """The validated controllers' labels in table order (paper strategies, hybrids, classical)."""
    return [strategy_label(s) for s in STRATEGIES + extra_strategies(run)] + [CLASSICAL]


def table8(run, paper) -> tuple[list[str], list[list]]:
    header = ["strategy", "source", "plant"] + [f"test{i}" for i in range(1, 7)] + ["average"]
    rows = []
    plant = run.plant if run.plant in run.validation else next(iter(run.validation), run.plant)
    scores = validation_scores(run, plant)
    for s in STRATEGIES:
        label = strategy_label(s)
        c = scores.get(label)
        if c is not None:
            rows.append([label, "ours", plant] + [c["scores"].get(str(i)) for i in range(1, 7)] + [c["mean"]])
        rows.append([label, "paper", "Stevens&Lewis linear"] + list(paper["table8"][Strategy(s).paper_key]))
    for label in [strategy_label(s) for s in extra_strategies(run)] + [CLASSICAL]:
        c = scores.get(label)
        if c is not None:
            rows.append([label, "ours", plant] + [c["scores"].get(str(i)) for i in range(1, 7)] + [c["mean"]])
    return header, rows


def hier_samples(run, s: str, what: str = "samples") -> float | None:
    """A hierarchical strategy's count (``samples``, ``steps`` or ``samples_to_best``) as
    Table 9 adds it: the sum over layers of the mean over the layer's runs."""
    stats = [layer_stats(run, s, layer) for layer in LAYERS]
    return None if any(x is None for x in stats) else float(sum(x[what] for x in stats))


def strategy_counts(run, s: str) -> tuple[float | None, float | None, float | None, str]:
    """(samples, plant steps, samples to best, status) of strategy ``s`` as Table 9 counts them."""
    if Strategy(s).flat:
        st = run.best(s, "flat")
        if st is None:
            return None, None, None, "not run"
        return float(st.samples), float(st.steps), float(st.samples_to_best), run.status(st)
    every = [r for layer in LAYERS for r in run.runs(s, layer)]
    return (hier_samples(run, s), hier_samples(run, s, "steps"), hier_samples(run, s, "samples_to_best"),
            runs_status(run, every))


#: the thesis' status of its Table 9 rows (Table 6: FRL25 stopped at 119.9 M, unconverged)
_PAPER_STATUS = {"FRL25": "not converged (thesis stop 119.9 M)"}


def table9(run, paper) -> tuple[list[str], list[list], str]:
    header = ["strategy", "source", "samples", "error", "sample_efficiency", "steps", "samples_to_best", "status"]
    plant = run.plant if run.plant in run.validation else next(iter(run.validation), run.plant)
    scores = validation_scores(run, plant)
    ours = {}
    for s in STRATEGIES + extra_strategies(run):
        c = scores.get(strategy_label(s))
        samples, steps, to_best, status = strategy_counts(run, s)
        if samples is not None and c is not None:
            ours[s] = (samples, c["mean"], steps, to_best, status)
    if "frl25" in ours:
        base, base_note = ours["frl25"], "our FRL25"
    else:
        p = paper["table9"]["FRL25"]
        base, base_note = (float(p["samples"]), p["error"]), "the paper's FRL25 (ours not run)"
    rows = []
    for s in STRATEGIES:
        if s in ours:
            n, e, steps, to_best, status = ours[s]
            rows.append([strategy_label(s), "ours", n, e, (base[0] / n) * (base[1] / e), steps, to_best, status])
        key = Strategy(s).paper_key
        p = paper["table9"][key]
        rows.append([strategy_label(s), "paper", float(p["samples"]), p["error"], p["efficiency"], None, None,
                     _PAPER_STATUS.get(key, "converged")])
    for s in extra_strategies(run):
        if s in ours:
            n, e, steps, to_best, status = ours[s]
            rows.append([strategy_label(s), "ours", n, e, (base[0] / n) * (base[1] / e), steps, to_best, status])
    c = scores.get(CLASSICAL)
    if c is not None:  # designed, not trained: no samples, no sample efficiency
        rows.append([CLASSICAL, "ours", 0, c["mean"], None, 0, 0, "designed"])
    return header, rows, base_note


def table8_heldout(run) -> tuple[list[str], list[list]]:
    """Table 8 on the held-out set: every controller's scores on every validation plant (the
    paper has no such tasks: ours only)."""
    plants = list(run.validation)
    ids = sorted({int(k) for p in plants for c in validation_scores(run, p, "heldout").values() for k in c["scores"]})
    header = ["strategy", "plant"] + [f"test{i}" for i in ids] + ["average"]
    rows = []
    for label in validated_labels(run):
        for p in plants:
            c = validation_scores(run, p, "heldout").get(label)
            if c is not None:
                rows.append([label, p] + [c["scores"].get(str(i)) for i in ids] + [c["mean"]])
    return header, rows


def table9_sets(run, paper) -> tuple[list[str], list[list], str]:
    """Table 9 by task set and plant: samples, average tracking error, sample efficiency
    against our FRL25 on the same set and plant (tuning set without our FRL25: the paper's,
    as Table 9; held-out set without our FRL25: none)."""
    header = ["strategy", "task_set", "plant", "samples", "error", "sample_efficiency", "steps", "samples_to_best",
              "status"]
    plants = list(run.validation)
    samples, counts = {}, {}
    for s in STRATEGIES + extra_strategies(run):
        n, steps, to_best, status = strategy_counts(run, s)
        samples[strategy_label(s)] = n
        counts[strategy_label(s)] = (steps, to_best, status)
    samples[CLASSICAL] = 0
    counts[CLASSICAL] = (0, 0, "designed")
    p25 = paper["table9"]["FRL25"]
    rows = []
    for label in validated_labels(run):
        for task_set in TASK_SETS:
            for p in plants:
                c = validation_scores(run, p, task_set).get(label)
                n = samples.get(label)
                if c is None or n is None:
                    continue
                ours25 = validation_scores(run, p, task_set).get("FRL25")
                if ours25 is not None and samples.get("FRL25") is not None:
                    base = (samples["FRL25"], ours25["mean"])
                elif task_set == "tuning":
                    base = (float(p25["samples"]), p25["error"])
                else:
                    base = None
                eff = (base[0] / n) * (base[1] / c["mean"]) if base is not None and label != CLASSICAL else None
                rows.append([label, task_set, p, n, c["mean"], eff, *counts[label]])
    note = ("our FRL25 on the same task set and plant" if "frl25" in run.settings.strategies else
            "the paper's FRL25 on the tuning set (ours not run), none on the held-out set")
    return header, rows, note



def validation_plants_table(run) -> tuple[list[str], list[list]]:
    """The tuning set's scores per task and their average, one column per validation plant."""
    plants = list(run.validation)
    vrows = []
    labels = [strategy_label(s) for s in run.controllers()] + [CLASSICAL]
    for label in labels:
        for t in sorted({int(k) for p in plants for k in validation_scores(run, p).get(label, {}).get("scores", {})}):
            vrows.append([label, t] + [validation_scores(run, p).get(label, {}).get("scores", {}).get(str(t))
                                       for p in plants])
        vrows.append([label, "average"] + [validation_scores(run, p).get(label, {}).get("mean") for p in plants])
    return ["strategy", "test"] + plants, vrows


#: the trained-on x flown-on table's task sets and plants (columns, in this order)
TRAIN_FLY_SETS = (("tuning", "tuning"), ("held-out", "heldout"))
TRAIN_FLY_PLANTS = (LINEAR, JSBSIM)  # the linear model and the nonlinear aircraft a run trained on flies


def train_fly_table(run) -> tuple[list[str], list[list]]:
    """A run trained on JSBSim beside its linear-trained twin (paper.twin_run): per strategy,
    one row per training plant (samples and plant steps as Table 9 counts them), one column
    per task set x flight plant: the Eq. 10 mean over the set's tasks and, beside it, how many
    of them left the envelope. Empty for a linear-trained run (it has no twin)."""
    twin = getattr(run, "twin", None)
    if twin is None:
        return [], []
    header = ["strategy", "trained_on", "samples", "steps"]
    for set_label, _ in TRAIN_FLY_SETS:
        for p in TRAIN_FLY_PLANTS:
            header += [f"{set_label}_on_{p}", f"{set_label}_on_{p}_exits"]
    rows = []
    for s in run.controllers():
        label = strategy_label(s)
        for trained in (twin, run):
            samples, steps, _, _ = strategy_counts(trained, s)
            row = [label, trained.plant, samples, steps]
            for _, key in TRAIN_FLY_SETS:
                for p in TRAIN_FLY_PLANTS:
                    rec = validation_scores(trained, p, key).get(label)
                    exits = None if rec is None else sum(t != "NONE" for t in rec["terminations"].values())
                    row += [None if rec is None else rec["mean"], exits]
            rows.append(row)
    return header, rows


# -- every table of one run ------------------------------------------------------------

#: the tables of :func:`seed_tables`, in order (``train_fly``: runs trained on JSBSim only); each is
#: ``<name>.csv`` in a run folder, one-seed and multi-seed alike
TABLE_NAMES = ("table6", "table7", "table8", "table9", "table8_heldout", "table9_sets", "validation_plants",
               "train_fly")

@dataclass(frozen=True, eq=False)
class RunTables(Mapping):
    """Every table of one run: table name -> (header, rows), as the CSVs hold them; ``notes``:
    table name -> what its sample efficiency is measured against (Table 9 and by set)."""

    tables: dict[str, tuple[list[str], list[list]]]
    notes: dict[str, str] = field(default_factory=dict)

    def __getitem__(self, name: str) -> tuple[list[str], list[list]]:
        return self.tables[name]

    def __iter__(self):
        return iter(self.tables)

    def __len__(self) -> int:
        return len(self.tables)


def seed_tables(run, paper: dict | None = None) -> RunTables:
    """Every table of one seed's run (``paper``: the thesis' numbers, read if not given); a run
    trained on JSBSim also has ``train_fly`` (beside its linear-trained twin)."""
    paper = paper_results() if paper is None else paper
    h9, r9, base_note = table9(run, paper)
    h9s, r9s, sets_note = table9_sets(run, paper)
    out = {"table6": table6(run, paper), "table7": table7(run, paper), "table8": table8(run, paper),
           "table9": (h9, r9), "table8_heldout": table8_heldout(run), "table9_sets": (h9s, r9s),
           "validation_plants": validation_plants_table(run)}
    from f16rl.experiments.paper import efficiency

    hs, rs = efficiency.table(run)
    if rs:  # samples to a held-out score (top-layer stages trained with the held-out curves)
        out["samples_to_score"] = (hs, rs)
    htf, rtf = train_fly_table(run)
    if rtf:  # trained on JSBSim: beside its linear-trained twin
        out["train_fly"] = (htf, rtf)
    return RunTables(out, {"table9": base_note, "table9_sets": sets_note})
