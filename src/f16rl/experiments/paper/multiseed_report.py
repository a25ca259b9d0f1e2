"""The report of a multi-seed `f16rl paper` run: every table over seeds.

Each seed is an ordinary paper run (its own folder, report, tables, MCAP log); its tables are
:func:`f16rl.experiments.paper.tables.seed_tables`, the rows its own report writes. Here the same
tables are combined over seeds, row by row (rows matched by their key columns, e.g. strategy
and layer):

- per seed, the row as the seed's own table has it (``stat`` = ``value``, ``seed`` = the seed);
- per row, over the seeds that have a number in a column: ``n``, ``mean``, ``std`` (sample
  standard deviation, ddof = 1) and the 95 % confidence interval of the mean,
  ``ci95_low`` / ``ci95_high`` = mean -/+ t * std / sqrt(n), t the Student t quantile
  (0.975, n - 1 degrees of freedom) (:func:`f16rl.experiments.common.seedstats.seed_stats`);
- the paper's rows (``source`` = ``paper``) once, as published (``stat`` = ``paper``).

report.md shows each cell as ``mean +/- std [ci95_low, ci95_high]`` (one seed, or the same
value in every seed: the value alone), and links the figures over seeds
(:func:`write_seed_figures`): the learning curves with their band over seeds, the validation
scores of every seed per strategy, task set and plant, and the flat agents' per-seed scores
against the thesis's one run of each (:func:`flat_scores`; the thesis's run at its percentile
among our seeds, f16rl.experiments.paper.claims.single_run).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from f16rl.experiments.common.seedstats import CONFIDENCE, SeedStats, seed_stats, t_quantile
from f16rl.experiments.paper import efficiency
from f16rl.experiments.paper.claims import FLAT, ordinal, single_run, thesis_single_runs
from f16rl.experiments.paper.figures import (plot_flat_distributions, plot_heldout_curves, plot_seed_curves,
                                             plot_seed_scores, score_domain)
from f16rl.experiments.paper.sections import aircraft_lines, claims_section, protocol_lines
from f16rl.experiments.paper.tables import COUNT_COLUMNS, md_table, seed_tables, write_csv
from f16rl.fileio import write_text_atomic

__all__ = ["FIGURES", "FLAT_FIGURE", "KEYS", "STATS", "TEXT_COLUMNS", "TITLES", "SeedTable", "combine", "csv_rows",
           "flat_notes", "flat_scores", "md_rows", "seed_scores", "text_cell", "write_multi_report",
           "write_seed_figures"]

#: the aggregate rows of a table row, in CSV order
STATS = ("n", "mean", "std", "ci95_low", "ci95_high")


# -- tables over seeds -----------------------------------------------------------------

#: key columns of each table (the rest are values), in the order of tables.TABLE_NAMES
KEYS = {
    "table6": ("controller",),
    "table7": ("strategy", "layer"),
    "table8": ("strategy", "source", "plant"),
    "table9": ("strategy", "source"),
    "table8_heldout": ("strategy", "plant"),
    "table9_sets": ("strategy", "task_set", "plant"),
    "validation_plants": ("strategy", "test"),
    "train_fly": ("strategy", "trained_on"),  # runs trained on JSBSim only
}


def _number(v) -> float | None:
    if v is None or isinstance(v, (bool, np.bool_, str)):
        return None
    try:
        return float(v)
    except (TypeError, ValueError):
        return None


@dataclass(frozen=True)
class SeedTable:
    """One table over seeds: per key, the per-seed rows and per value column its statistics."""

    name: str
    header: list[str]  # the per-seed table's columns
    keys: tuple[str, ...]
    rows: list[tuple[tuple, dict[int, list], list | None]]  # (key, {seed: row}, paper row or None)

    @property
    def value_columns(self) -> list[str]:
        return [c for c in self.header if c not in self.keys]

    def stats(self, key_rows: dict[int, list]) -> dict[str, SeedStats]:
        out = {}
        for c in self.value_columns:
            i = self.header.index(c)
            out[c] = seed_stats([_number(r[i]) for r in key_rows.values()])
        return out


def combine(name: str, tables: dict[int, tuple[list[str], list[list]]]) -> SeedTable:
    """Combine one table of every seed (seed -> (header, rows)); rows matched by key columns,
    in the order of their first appearance; the paper's rows kept once."""
    keys = KEYS[name]
    header = next(iter(tables.values()))[0]
    for s, (h, _) in tables.items():
        if h != header:
            raise ValueError(f"{name}: seed {s} has columns {h}, another seed {header}")
    idx = [header.index(k) for k in keys]
    order: list[tuple] = []
    per: dict[tuple, dict[int, list]] = {}
    paper: dict[tuple, list] = {}
    for s, (_, rows) in tables.items():
        for r in rows:
            key = tuple(r[i] for i in idx)
            if key not in per and key not in paper:
                order.append(key)
            if "source" in keys and r[header.index("source")] == "paper":
                paper.setdefault(key, r)
            else:
                per.setdefault(key, {})[s] = r
    return SeedTable(name, header, keys, [(k, per.get(k, {}), paper.get(k)) for k in order])


def csv_rows(table: SeedTable) -> tuple[list[str], list[list]]:
    """The CSV of a table over seeds: columns ``seed``, ``stat`` and the table's own."""
    header = ["seed", "stat"] + table.header
    out = []
    for key, by_seed, paper_row in table.rows:
        if paper_row is not None:
            out.append(["", "paper"] + list(paper_row))
        if not by_seed:
            continue
        for s, r in by_seed.items():
            out.append([s, "value"] + list(r))
        st = table.stats(by_seed)
        for stat in STATS:
            row = []
            for c in table.header:
                if c in table.keys:
                    row.append(key[table.keys.index(c)])
                else:
                    v = st[c].value(stat)
                    row.append(None if st[c].n == 0 or (isinstance(v, float) and math.isnan(v)) else v)
            out.append(["", stat] + row)
    return header, out


def _cell(st: SeedStats, count: bool) -> str:
    if st.n == 0:
        return "-"

    def f(v: float) -> str:
        if not math.isfinite(v):
            return str(v)
        return f"{round(v):,d}" if count else f"{v:.2f}"

    if st.n == 1 or st.std == 0.0:  # one seed, or the same value in every seed
        return f(st.mean)
    return f"{f(st.mean)} +/- {f(st.std)} [{f(st.ci_low)}, {f(st.ci_high)}]"


#: text columns (a run's status): shown as their distinct values with the number of seeds each
TEXT_COLUMNS = frozenset({"status"})


def text_cell(values: list) -> str:
    """A text column's cell over seeds: its one value, or each value with its number of seeds."""
    counts: dict[str, int] = {}
    for v in values:
        if isinstance(v, str) and v:
            counts[v] = counts.get(v, 0) + 1
    if len(counts) == 1:
        return next(iter(counts))
    return "; ".join(f"{v} ({n} seed{'s' if n != 1 else ''})" for v, n in counts.items()) or "-"


def md_rows(table: SeedTable) -> tuple[list[str], list[list]]:
    """The report.md view: one row per key; every value cell ``mean +/- std [ci]`` over seeds,
    the paper's rows and paper_* columns (the same in every seed) as their value, a text
    column (status) as its values with their seed counts."""
    header = list(table.header)
    out = []
    for key, by_seed, paper_row in table.rows:
        if paper_row is not None:
            out.append(list(paper_row))
        if not by_seed:
            continue
        st = table.stats(by_seed)
        first = next(iter(by_seed.values()))
        row = []
        for i, c in enumerate(table.header):
            if c in table.keys:
                row.append(key[table.keys.index(c)])
            elif c.startswith("paper_"):
                row.append(first[i])
            elif c in TEXT_COLUMNS:
                row.append(text_cell([r[i] for r in by_seed.values()]))
            else:
                row.append(_cell(st[c], c in COUNT_COLUMNS))
        out.append(row)
    return header, out


TITLES = {
    "table6": "Table 6: FRL, policy evaluation score and samples",
    "table7": "Table 7: HRL and HRL+options per layer (per seed: mean over the layer's runs)",
    "table8": "Table 8: validation tracking scores (Eq. 10, % of 250 m), tuning set, training plant",
    "table9": "Table 9: samples, tracking error (tuning set, training plant), sample efficiency",
    "table8_heldout": "Table 8, held-out tasks: validation tracking scores on every validation plant",
    "table9_sets": "Table 9 by task set and plant: samples, tracking error, sample efficiency",
    "validation_plants": "Validation scores by plant, tuning set (same controllers)",
    "train_fly": "Trained on linear / JSBSim x flown on linear / JSBSim (Eq. 10 mean over each task set; "
                 "_exits: tasks that left the envelope)",
}


# -- figures over seeds ------------------------------------------------------------------

#: the figures of the multi-seed report: file name -> what report.md says of it
FIGURES = {
    "seeds_learning_curves.png": "Learning curves over the seeds, per layer and strategy (the flat agents in their "
                                 "own panel): the line is the mean over the seeds of each seed's mean over its runs, "
                                 "the band the min-max over the seeds; scores in Eq. 10's unit, % of the layer's "
                                 "domain half-width (axis labels).",
    "seeds_validation_scores.png": "Validation scores of every seed (Table 9 by task set and plant, `error` column: "
                                   "the Eq. 10 mean over the set's tasks, % of 250 m): one point per seed, the box "
                                   "its median and quartiles, per strategy, task set and plant.",
    "seeds_flat_distributions.png": "The flat agents against the thesis's one run of each (Table 8/9: FRL97711 "
                                    "-47.7, FRL25 -103.9, one trained agent each, so no mean to compare ours with): "
                                    "per strategy, task set and plant one point per seed (Table 9 by task set and "
                                    "plant, `error`), the box its median and quartiles, the dashed line the thesis's "
                                    "run; under each set its percentile among our seeds (scipy percentileofscore, "
                                    "kind \"weak\": the % of our seeds at or below it) and the verdict (reproduced "
                                    "inside the central 90 % of at least 10 seeds; the claims table above).",
}
#: the flat agents' figure (written when a flat strategy has scores)
FLAT_FIGURE = "seeds_flat_distributions.png"


def seed_scores(table: SeedTable, column: str = "error") -> dict[str, dict[str, dict[str, dict[int, float]]]]:
    """plant -> strategy -> task set -> seed -> ``column`` of the table9_sets table over seeds."""
    out: dict = {}
    i = table.header.index(column)
    for key, by_seed, _ in table.rows:
        k = dict(zip(table.keys, key))
        vals = {s: _number(r[i]) for s, r in by_seed.items()}
        out.setdefault(k["plant"], {}).setdefault(k["strategy"], {})[k["task_set"]] = {
            s: v for s, v in vals.items() if v is not None}
    return out


def flat_scores(scores: dict) -> dict:
    """The flat strategies' part of :func:`seed_scores` (plant -> label -> task set -> seed ->
    score), plants without one left out."""
    out = {plant: {lab: by[lab] for lab in FLAT if lab in by and any(by[lab].values())}
           for plant, by in scores.items()}
    return {plant: by for plant, by in out.items() if by}


def flat_notes(flat: dict, thesis: dict[str, float] | None = None) -> dict[tuple[str, str, str], str]:
    """(plant, label, task set) -> "thesis at the Pth pct" and the verdict of
    f16rl.experiments.paper.claims.single_run, for the figure's ticks."""
    thesis = thesis_single_runs() if thesis is None else thesis
    out = {}
    for plant, by in flat.items():
        for lab, sets in by.items():
            for ts, vals in sets.items():
                if vals and lab in thesis:
                    r = single_run(list(vals.values()), thesis[lab])
                    out[(plant, lab, ts)] = f"thesis at the {ordinal(r.percentile)} pct\n{r.verdict.verdict}"
    return out


def write_seed_figures(d: Path, runs: dict[int, object], tables: dict[str, SeedTable]) -> list[str]:
    """The figures over seeds into ``d``; the names of those written (report.md links only these)."""
    names = []
    first = next(iter(runs.values()))
    curves: dict[tuple[str, str], dict[int, list]] = {}
    for s, r in runs.items():
        for st in r.stages.values():
            curves.setdefault((st.strategy, st.task), {}).setdefault(s, [])
    for (strategy, task), per_seed in curves.items():
        for s in per_seed:
            per_seed[s] = runs[s].runs(strategy, task)
    curves = {k: v for k, v in curves.items() if any(any(st.curve for st in runs_) for runs_ in v.values())}
    if curves:
        name = "seeds_learning_curves.png"
        domains = {k: score_domain(k[1], k[0], first.config) for k in curves}
        plot_seed_curves(curves, d / name, f"Learning curves over {len(runs)} seeds, trained on {first.plant}", domains)
        names.append(name)
    if "table9_sets" in tables:
        scores = seed_scores(tables["table9_sets"])
        if any(v for by in scores.values() for sets in by.values() for v in sets.values()):
            name = "seeds_validation_scores.png"
            plot_seed_scores(scores, d / name, f"Validation scores of {len(runs)} seeds, trained on {first.plant}")
            names.append(name)
        flat = flat_scores(scores)
        if flat:
            thesis = thesis_single_runs()
            plot_flat_distributions(flat, thesis, d / FLAT_FIGURE,
                                    f"Flat agents: {len(runs)} seeds, trained on {first.plant}, against the thesis's "
                                    "one run of each", flat_notes(flat, thesis))
            names.append(FLAT_FIGURE)
    return names


def write_multi_report(multi, runs: dict[int, object], *, wall_time_s: float = 0.0, engine: str = "") -> Path:
    """Write ``report.md``, one CSV per table (per-seed rows + statistics) and ``stages.csv``
    (every seed's stages) into the multi-seed run folder; ``runs``: seed -> finished PaperRun."""
    d = Path(multi.run_dir)
    per_seed = {s: seed_tables(r) for s, r in runs.items()}
    tables = {name: combine(name, {s: t[name] for s, t in per_seed.items()}) for name in KEYS
              if all(name in t for t in per_seed.values())}
    for name, table in tables.items():
        write_csv(d / f"{name}.csv", *csv_rows(table))
    stage_header = ["seed", "stage", "strategy", "task", "run", "stage_seed", "samples", "steps", "episodes",
                    "wall_time_s", "best_score", "samples_to_best", "converged", "status"]
    stage_rows = [[s, st.name, st.strategy, st.task, st.run, st.seed, st.samples, st.steps, st.episodes,
                   st.wall_time_s, st.best_score, st.samples_to_best, st.converged, r.status(st)]
                  for s, r in runs.items() for st in r.stages.values()]
    write_csv(d / "stages.csv", stage_header, stage_rows)
    seeds = list(runs)
    first = next(iter(runs.values()))
    settings = first.settings
    plants = list(first.validation)
    seed_rows = []
    for s, r in runs.items():
        samples = sum(st.samples for st in r.stages.values())
        train = sum(st.wall_time_s for st in r.stages.values())
        seed_rows.append([s, f"[{r.run_id}]({r.run_id}/report.md)", samples, train])
    seed_header = ["seed", "run", "samples", "training wall time [s]"]
    write_csv(d / "seeds.csv", ["seed", "run_id", "samples", "training_wall_time_s"],
                [[s, r.run_id, row[2], row[3]] for (s, r), row in zip(runs.items(), seed_rows)])
    n = len(seeds)
    t = t_quantile(CONFIDENCE, n - 1) if n > 1 else float("nan")
    every_stage = [st for r in runs.values() for st in r.stages.values()]
    md = [f"# f16rl paper over {n} seed{'s' if n != 1 else ''}: run {multi.run_id}", ""]
    md += protocol_lines(settings, first.config, every_stage,
                         first.linear_model() if first.on_thesis_aircraft else None) + [""]
    md += aircraft_lines(first)
    md += [f"Seeds {', '.join(map(str, seeds))} (n = {n}), training plant {first.plant}, settings "
          f"`{settings.name}` ({settings.runs_per_layer} runs per layer, strategies {', '.join(settings.strategies)}), "
          f"validation on {', '.join(plants) or 'no plant'}, tuning and held-out task sets.",
          f"Trim file digest {first.trim_digest or 'unknown'}.",
          f"Each seed is an ordinary paper run in its own folder (report, tables, figures, MCAP log, stages); "
          f"this invocation's wall time {wall_time_s:.1f} s" + (f", {engine}" if engine else "") + ".", "",
          "Every cell: mean +/- std over the seeds [95 % confidence interval of the mean]; std is the sample "
          "standard deviation (ddof 1), the interval mean -/+ t * std / sqrt(n) with Student's t quantile "
          + (f"t(0.975, {n - 1}) = {t:.4f}" if n > 1 else "(one seed: no spread, no interval)")
          + "; a cell with the same value in every seed shows it alone. The paper's rows and columns are its "
          "published numbers. The CSVs beside this report hold one "
          "row per seed (stat `value`) and the rows n, mean, std, ci95_low, ci95_high of every table row.", "",
          "## Seeds", "", md_table(seed_header, seed_rows),
          "", "## The thesis' conclusions checked", ""] + claims_section(per_seed, n)
    for name, table in tables.items():
        h, rows = md_rows(table)
        md += ["", f"## {TITLES[name]}", "", md_table(h, rows) if rows else "(no rows)"]
    md += ["", "The held-out tasks (data/heldout_tasks.toml) were fixed before any further tuning and never used "
           "to choose a setting; every setting was chosen on the tuning set (the paper's six tests)."]
    md += ["", "## Samples to a held-out score (the primary efficiency measure)", "", *efficiency.seeds_section(runs)]
    curves: dict[str, dict[int, list]] = {}
    for seed, r in runs.items():
        for strategy, c in efficiency.run_curves(r).items():
            curves.setdefault(strategy, {})[seed] = c
    if curves:
        plot_heldout_curves(curves, d / efficiency.SEEDS_FIGURE,
                                f"Samples to a held-out score over {n} seeds, trained on {first.plant}",
                                efficiency.score_thresholds())
    figures = write_seed_figures(d, runs, tables)
    if figures:
        md += ["", "## Figures over the seeds", "", "Each seed's own figures are in its report (## Seeds above)."]
        for name in figures:
            md += ["", FIGURES[name], "", f"![{name}]({name})"]
    path = d / "report.md"
    write_text_atomic(path, "\n".join(md) + "\n")
    return path
