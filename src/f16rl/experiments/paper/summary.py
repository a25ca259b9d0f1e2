"""``f16rl paper --json``: a finished paper run (or multi-seed run) as one JSON-ready dict.

Read back from the run folder (run.json, the stage records, the validation records), so a run
just finished and a finished run named by ``--resume`` give the same document: the training
stages (best score, samples to it, samples, convergence; the curves stay in the stage records),
the validation records per plant and task set (the numbers of Tables 8-9) and the paths of
every file the report step wrote (report, CSV tables, figures, MCAP logs).
"""

from __future__ import annotations

from pathlib import Path

from f16rl.experiments.paper import protocol as paper
from f16rl.plants.registry import plant_entry

#: a stage record's fields in the summary (its curve is left in the stage file)
_STAGE_FIELDS = ("name", "strategy", "task", "run", "seed", "best_score", "samples_to_best", "samples", "steps",
                 "episodes", "converged", "best_completed", "wall_time_s")


def _files(run_dir: Path) -> dict:
    """The files of a finished run folder, by kind (paths as given, sorted)."""
    def glob(pattern: str) -> list[str]:
        return [str(p) for p in sorted(run_dir.glob(pattern)) if p.is_file()]

    report = run_dir / "report.md"
    return {"report": str(report) if report.is_file() else None, "run_json": str(run_dir / paper.RUN_FILE),
            "tables": glob("*.csv"), "figures": glob("*.png"), "logs": glob("*.mcap")}


def run_summary(run: paper.PaperRun) -> dict:
    """One seed's run: settings, training stages, validation records and files."""
    stages = []
    for name, *_ in paper.training_stages(run.settings):
        st = run.stages.get(name) or paper.load_stage(run.run_dir, name, run.config)
        if st is not None:
            stages.append({k: getattr(st, k) for k in _STAGE_FIELDS})
    validation = {}
    for plant in run.settings.validation_plants:
        rec = run.validation.get(plant)
        path = paper.stage_path(run.run_dir, f"validation/{plant}", ".json")
        if rec is None and path.is_file():
            rec = paper.load_validation_stage(path)
        if rec is not None:
            validation[plant] = rec
    out = {"run_id": run.run_id, "run_dir": str(run.run_dir), "complete": paper.is_complete(run),
           "seed": run.seed, "plant": run.plant, "settings": run.settings.name, "trim_digest": run.trim_digest,
           "stages": stages, "validation": validation, "files": _files(run.run_dir)}
    if plant_entry(run.plant).nonlinear:  # its linear-trained twin (paper.twin_run), summarised the same way
        twin = run.twin or paper.twin_run(run)
        out["linear_twin"] = run_summary(twin)
    return out


def multi_summary(multi) -> dict:
    """A multi-seed run (experiments.seeds.MultiRun): its files and each seed's run summary."""
    return {"run_id": multi.run_id, "run_dir": str(multi.run_dir), "seeds": list(multi.seeds),
            "settings": multi.settings.name, "plant": multi.plant, "trim_digest": multi.trim_digest,
            "files": _files(multi.run_dir),
            "seed_runs": {str(s): run_summary(multi.runs.get(s) or multi.seed_run(s)) for s in multi.seeds}}
