"""The paper's experiment (Hoogvliet 2019, Part I sections V-VI) as resumable stages.

Stages, in order: ``frl25``, ``frl97711`` (one run each), then per strategy ``hrl`` and
``hrl_options`` the layers bottom-up, ``<strategy>/<layer>/run<k>`` for k < runs_per_layer;
each layer trains on top of the best run of the layer below (a run whose best policy flies all
four evaluation signals inside the envelope first, then the highest evaluation score).
Then ``validation/<plant>``: the six altitude tasks flown by every trained controller.

Every stage has its own seed from ``SeedSequence(seed)``, a stream named by the stage
(``spawn_key = (crc32(stage name),)``), so a stage's result does not depend on which
stages ran before it in this process. A finished training stage is persisted in
``<run>/stages/`` (Q-table npz + curve json, the json written last as the "done" marker);
a finished validation stage as its scores json (figures are drawn inside the stage).
``resume`` loads finished stages and runs the rest: the same policies and scores as an
uninterrupted run, because every stage is a pure function of (config, seed, lower policies).
"""

from __future__ import annotations

import json
import os
import sys
import time
import tomllib
import zlib
from dataclasses import asdict, dataclass, field
from importlib import resources
from pathlib import Path
from typing import Callable

import numpy as np

from f16rl.errors import ConfigError
from f16rl.hierarchy import FLAT_STRATEGIES, LAYER_STRATEGIES, LAYERS, PAPER_STRATEGIES, STRATEGIES, Strategy
from f16rl.learning.config import LearningConfig, check_plant, config_from_dict, load_config
from f16rl.learning.qtable_io import load_qtable, save_qtable
from f16rl.fileio import write_json_atomic



@dataclass(frozen=True)
class PaperSettings:
    runs_per_layer: int
    strategies: tuple[str, ...]
    max_samples: dict[str, int]  # strategy -> cap per run (0 = config's training.max_samples)
    validation_plants: tuple[str, ...]
    validation_tasks: tuple[int, ...] = ()  # empty = all
    name: str = "paper"

    def cap(self, strategy: str, config: LearningConfig) -> int:
        return int(self.max_samples.get(strategy, 0) or config.training.max_samples)


def settings_from_dict(raw: dict, name: str = "paper") -> PaperSettings:
    allowed = ("runs_per_layer", "strategies", "max_samples", "validation_plants", "validation_tasks", "name")
    for k in raw:
        if k not in allowed:
            raise ConfigError(f"unknown paper setting {k!r}; allowed: {', '.join(allowed)}")
    runs = raw.get("runs_per_layer", 5)
    if isinstance(runs, bool) or not isinstance(runs, int) or not 1 <= runs <= 100:
        raise ConfigError(f"runs_per_layer must be an integer in [1, 100] (got {runs!r})")
    strategies = tuple(raw.get("strategies", PAPER_STRATEGIES))
    for s in strategies:
        if s not in STRATEGIES:
            raise ConfigError(f"unknown strategy {s!r}; allowed: {', '.join(STRATEGIES)}")
    caps = dict(raw.get("max_samples", {}))
    for s, v in caps.items():
        if s not in STRATEGIES:
            raise ConfigError(f"max_samples.{s}: unknown strategy; allowed: {', '.join(STRATEGIES)}")
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise ConfigError(f"max_samples.{s} must be an integer >= 0 (got {v!r})")
    plants = tuple(raw.get("validation_plants", ("linear", "jsbsim")))
    for p in plants:
        check_plant(p)
    tasks = tuple(int(t) for t in raw.get("validation_tasks", ()))
    return PaperSettings(runs, strategies, caps, plants, tasks, str(raw.get("name", name)))


def load_settings(quick: bool = False) -> PaperSettings:
    name = "paper_quick" if quick else "paper_full"
    raw = tomllib.loads(resources.files("f16rl").joinpath(f"data/{name}.toml").read_text())
    return settings_from_dict(raw, "paper-quick" if quick else "paper")


def stage_seed(seed: int, stage: str) -> int:
    """The stage's own seed: a named stream of SeedSequence(seed)."""
    ss = np.random.SeedSequence(int(seed), spawn_key=(zlib.crc32(stage.encode()),))
    return int(ss.generate_state(1, np.uint32)[0])


def training_stages(settings: PaperSettings) -> list[tuple[str, str, str, int]]:
    """(stage name, strategy, task, run) in execution order."""
    out = []
    for s in settings.strategies:
        if s in FLAT_STRATEGIES:
            out.append((s, s, "flat", 0))
    for s in settings.strategies:
        if s in LAYER_STRATEGIES:
            for layer in LAYERS:
                out.extend((f"{s}/{layer}/run{k}", s, layer, k) for k in range(settings.runs_per_layer))
    return out


@dataclass(frozen=True, eq=False)
class StageResult:
    """A finished training stage, as persisted (enough for the tables, figures and controllers)."""

    name: str
    strategy: str
    task: str
    run: int
    seed: int
    best_score: float
    samples_to_best: int
    samples: int
    steps: int
    episodes: int
    converged: bool
    wall_time_s: float
    curve: tuple[dict, ...]
    best_policy: np.ndarray
    visits: np.ndarray
    best_completed: bool = False  # the best policy flew all four evaluation signals (TrainResult.best_completed)

    @property
    def samples_per_s(self) -> float:
        return self.samples / self.wall_time_s if self.wall_time_s > 0 else float("nan")

    def summary(self) -> dict:
        d = {k: getattr(self, k) for k in ("name", "strategy", "task", "run", "seed", "best_score",
                                           "samples_to_best", "samples", "steps", "episodes", "converged",
                                           "wall_time_s", "best_completed")}
        d["curve"] = list(self.curve)
        return d


def stage_path(run_dir: Path, name: str, ext: str) -> Path:
    return run_dir / "stages" / (name.replace("/", "__") + ext)


def save_stage(run_dir: Path, result, name: str, run: int) -> StageResult:
    """Persist a TrainResult (npz first, json last = done) and return its StageResult."""
    npz = stage_path(run_dir, name, ".npz")
    npz.parent.mkdir(parents=True, exist_ok=True)
    save_qtable(npz, result)
    st = StageResult(name, result.strategy, result.task, run, result.seed, float(result.best_score),
                     int(result.samples_to_best), int(result.samples), int(result.steps), int(result.episodes),
                     bool(result.converged), float(result.wall_time_s),
                     tuple(_point_dict(p) for p in result.curve), np.asarray(result.best_policy),
                     np.asarray(result.visits), bool(result.best_completed))
    write_json_atomic(stage_path(run_dir, name, ".json"), st.summary())
    return st


def _point_dict(p) -> dict:
    d = asdict(p)
    d["signal_scores"] = list(d["signal_scores"])
    return d


def load_stage(run_dir: Path, name: str) -> StageResult | None:
    js = stage_path(run_dir, name, ".json")
    if not js.exists():
        return None
    d = json.loads(js.read_text())
    saved = load_qtable(stage_path(run_dir, name, ".npz"))
    return StageResult(d["name"], d["strategy"], d["task"], int(d["run"]), int(d["seed"]), float(d["best_score"]),
                       int(d["samples_to_best"]), int(d["samples"]), int(d["steps"]), int(d["episodes"]),
                       bool(d["converged"]), float(d["wall_time_s"]), tuple(d["curve"]),
                       np.asarray(saved.policy), np.asarray(saved.visits),
                       # stage files written before the field existed: not known to complete
                       bool(d.get("best_completed", False)))


def selection_key(stage: StageResult) -> tuple:
    """Rank of a run among its layer's runs (max wins): the trainer's best-policy rule
    (trainer.better_evaluation) applied across runs, i.e. a run whose best policy flies all
    four evaluation signals inside the envelope beats every run whose best leaves it (Eq. 10
    is unbounded below, so a crashing policy can outscore one that flies on), then the higher
    score; on ties the first run, so the choice is deterministic and the same on resume."""
    return (bool(stage.best_completed), stage.best_score, -stage.run)


@dataclass
class PaperRun:
    """Everything the report needs; filled stage by stage."""

    run_id: str
    run_dir: Path
    seed: int
    plant: str
    settings: PaperSettings
    config: LearningConfig
    stages: dict[str, StageResult] = field(default_factory=dict)
    validation: dict[str, dict] = field(default_factory=dict)  # plant -> {"controllers": {...}, "wall_time_s"}
    resumed_stages: list[str] = field(default_factory=list)
    wall_time_s: float = 0.0

    def runs(self, strategy: str, task: str) -> list[StageResult]:
        return sorted((s for s in self.stages.values() if s.strategy == strategy and s.task == task),
                      key=lambda s: s.run)

    def best(self, strategy: str, task: str) -> StageResult | None:
        runs = self.runs(strategy, task)
        return max(runs, key=selection_key) if runs else None

    def controllers(self) -> list[str]:
        return [s for s in self.settings.strategies
                if (s in FLAT_STRATEGIES and self.best(s, "flat")) or (s in LAYER_STRATEGIES and self.best(s, LAYERS[-1]))]


# -- the run ---------------------------------------------------------------------------

RUN_FILE = "run.json"


class Progress:
    """tqdm bar per stage on a tty, and always a one-line summary per stage on stderr."""

    def __init__(self, enabled: bool, stream=None) -> None:
        self.stream = stream or sys.stderr
        self.enabled = enabled and hasattr(self.stream, "isatty") and self.stream.isatty()
        self.bar = None

    def start(self, name: str, total: int) -> None:
        if self.enabled:
            from tqdm import tqdm

            self.bar = tqdm(total=total, desc=name, unit="sample", unit_scale=True, file=self.stream,
                            leave=False, dynamic_ncols=True)

    def update(self, n: int) -> None:
        if self.bar is not None:
            self.bar.update(n)

    def score(self, score: float) -> None:
        if self.bar is not None:
            self.bar.set_postfix_str(f"eval {score:.2f}", refresh=False)

    def done(self, line: str) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None
        print(f"[paper] {line}", file=self.stream, flush=True)


def prepare_run(out: str | os.PathLike, *, seed: int = 0, plant: str = "linear",
                settings: PaperSettings | None = None, config: LearningConfig | None = None,
                resume: str | None = None, no_jsbsim: bool = False) -> PaperRun:
    """Create a new run folder (with run.json) or reopen ``resume``; validates everything first."""
    out = Path(out)
    if resume is not None:
        run_dir = out / resume
        meta_path = run_dir / RUN_FILE
        if not meta_path.exists():
            raise ConfigError(f"no run {resume!r} to resume in {out} (missing {meta_path})")
        try:
            meta = json.loads(meta_path.read_text())
            settings = settings_from_dict(meta["settings"])
            config = config_from_dict(meta["config"])
            return PaperRun(resume, run_dir, int(meta["seed"]), str(meta["plant"]), settings, config)
        except (KeyError, ValueError) as exc:
            raise ConfigError(f"{meta_path} is not a paper run description ({exc})") from None
    check_plant(plant)
    if plant != "linear":
        raise ConfigError(f"training on plant {plant!r} is not available; allowed: linear")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"seed must be an integer >= 0 (got {seed!r})")
    settings = settings or load_settings()
    if no_jsbsim:
        settings = PaperSettings(settings.runs_per_layer, settings.strategies, settings.max_samples,
                                 tuple(p for p in settings.validation_plants if p != "jsbsim"),
                                 settings.validation_tasks, settings.name)
    config = config or load_config(None)
    from f16rl.recording import new_run_dir

    run_id, run_dir = new_run_dir(settings.name, seed, out)
    write_json_atomic(run_dir / RUN_FILE, {"run_id": run_id, "seed": seed, "plant": plant,
                                           "settings": asdict(settings), "config": config.to_dict()})
    return PaperRun(run_id, run_dir, seed, plant, settings, config)


def _log_path(run_dir: Path) -> Path:
    path = run_dir / "run.mcap"
    k = 1
    while path.exists():  # a resumed run continues in a new file beside the first
        path = run_dir / f"run.resume{k}.mcap"
        k += 1
    return path


def execute(run: PaperRun, *, progress: bool = True, record: bool = True,
            on_stage_done: Callable[[str], None] | None = None, model=None, stream=None) -> PaperRun:
    """Run (or finish) every stage of ``run``, then write the report. ``on_stage_done(name)``
    is called after each stage is persisted (tests interrupt there)."""
    from contextlib import nullcontext

    from f16rl.recording import Recorder

    t0 = time.perf_counter()
    prog = Progress(progress, stream)
    if model is None:
        from f16rl.model.trimfile import load_trim

        model = load_trim().linear_model
    recorder = Recorder(_log_path(run.run_dir), {"run_id": run.run_id, "config": run.config.to_dict(),
                                                  "seed": run.seed, "settings": asdict(run.settings)}) \
        if record else nullcontext(None)
    kernels_loaded = run.plant != "linear"
    with recorder as rec:
        for name, strategy, task, k in training_stages(run.settings):
            done = load_stage(run.run_dir, name)
            if done is None:
                if not kernels_loaded:  # before the first stage's clock starts
                    _load_kernels(run, model)
                    kernels_loaded = True
                done = _train_stage(run, name, strategy, task, k, rec, prog, model)
            else:
                run.resumed_stages.append(name)
                prog.done(f"{name}: finished earlier, loaded from {run.run_dir.name}/stages")
            run.stages[name] = done
            if on_stage_done is not None:
                on_stage_done(name)
        from f16rl.experiments import paper_validate

        for plant in run.settings.validation_plants:
            name = f"validation/{plant}"
            path = stage_path(run.run_dir, name, ".json")
            if path.exists():
                run.validation[plant] = json.loads(path.read_text())
                run.resumed_stages.append(name)
                prog.done(f"{name}: finished earlier, loaded")
            else:
                rec and rec.event("stage_start", {"stage": name})
                res = paper_validate.validate(run, plant, rec, model)
                write_json_atomic(path, res)
                run.validation[plant] = res
                rec and rec.event("stage_done", {"stage": name})
                prog.done(f"{name}: {len(res['controllers'])} controllers, {res['steps']} steps in "
                          f"{res['wall_time_s']:.1f} s")
            if on_stage_done is not None:
                on_stage_done(name)
    run.wall_time_s = time.perf_counter() - t0
    from f16rl.experiments.report import write_report

    write_report(run)
    return run


def lower_policies(run: PaperRun, strategy: str, task: str) -> dict[str, np.ndarray]:
    if task == "flat":
        return {}
    out = {}
    for lower in LAYERS[: LAYERS.index(task)]:
        best = run.best(strategy, lower)
        if best is None:
            raise ConfigError(f"stage {strategy}/{task} needs a trained {lower} layer")
        out[lower] = best.best_policy
    return out


def _load_kernels(run: PaperRun, model) -> None:
    """Load numba's compiled kernels (about 0.5 s from its cache) with one tiny training run, so
    that the first stage's wall time and samples/s count training only. The trainer keeps no
    state between runs: the stages' results are unchanged."""
    from f16rl.learning.trainer import train

    train("q_delta_e", "hrl", run.config, seed=0, model=model, max_samples=1)


def _train_stage(run: PaperRun, name: str, strategy: str, task: str, k: int, rec, prog: Progress, model):
    from f16rl.learning.trainer import train
    from f16rl.recording.adapters import TrainingLog

    seed = stage_seed(run.seed, name)
    lower = lower_policies(run, strategy, task)
    cap = run.settings.cap(strategy, run.config)
    # every episode written and flushed as soon as the trainer hands it over (in bulk, per
    # kernel call), with the greedy policy and Q-table of every evaluation point
    log = TrainingLog(rec, task=task, strategy=strategy, config=run.config, seed=seed, model=model,
                      lower_policies=lower, stage=name) if rec is not None else None
    prog.start(name, cap)
    last = [0]

    def on_episodes(batch):
        total = int(batch.total_samples[-1])
        prog.update(total - last[0])
        last[0] = total
        if log is not None:
            log.on_episodes(batch)

    def on_evaluation(point, q=None, policy=None):
        prog.score(point.score)
        if log is not None:
            log.on_evaluation(point, q=q, policy=policy)

    result = train(task, strategy, run.config, seed=seed, plant=run.plant, lower_policies=lower, model=model,
                   max_samples=cap, on_episodes=on_episodes, on_evaluation=on_evaluation,
                   evaluation_tables=log is not None)
    st = save_stage(run.run_dir, result, name, k)
    if log is not None:
        log.finish(result)
        rec.event("stage_done", {"stage": name, "samples": st.samples, "best_score": st.best_score})
    prog.done(f"{name}: {st.samples} samples ({st.steps} steps) in {st.wall_time_s:.1f} s, "
              f"{st.samples_per_s / 1e6:.2f} M samples/s; best {st.best_score:.2f} at {st.samples_to_best}"
              f"{', converged' if st.converged else ''}")
    return st
