"""The paper's experiment (Hoogvliet 2019, Part I sections V-VI) as resumable stages.

Stages, in order: ``frl25``, ``frl97711`` (one run each), then per strategy ``hrl`` and
``hrl_options`` the layers bottom-up, ``<strategy>/<layer>/run<k>`` for k < runs_per_layer;
each layer trains on top of the best run of the layer below (a run whose best policy flies all
four evaluation signals inside the envelope first, then the highest evaluation score).
Then ``validation/<plant>``: the six altitude tasks flown by every trained controller.

Every stage has its own seed, :func:`f16rl.seeding.stage_seed` (a stream of
``SeedSequence(seed)`` named by the stage, ``spawn_key = (crc32(stage name),)``), so a
stage's result does not depend on which stages ran before it in this process. A finished
training stage is persisted in ``<run>/stages/`` (Q-table npz + curve json, the json written last as the "done" marker;
it holds the npz's sha256, checked on every load: check_stage_file);
a finished validation stage as its scores json (figures are drawn inside the stage).
``resume`` loads finished stages and runs the rest: the same policies and scores as an
uninterrupted run, because every stage is a pure function of (config, seed, lower policies).
"""

from __future__ import annotations

import json
import math
import os
import re
import sys
import time
from contextlib import ExitStack, nullcontext
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Callable

import numpy as np

from f16rl import interrupts
from f16rl.errors import ConfigError
from f16rl.experiments.common.runs import fresh_run_dir, hold_run, next_log_path, run_file
from f16rl.experiments.paper.report import write_report
from f16rl.experiments.paper.results import TWIN_DIR
from f16rl import settings as S
from f16rl.hierarchy import FLAT_STRATEGIES, LAYER_STRATEGIES, LAYERS, PAPER_STRATEGIES, STRATEGIES, Strategy
from f16rl.learning.config import LearningConfig, check_plant, config_from_dict, load_config
from f16rl.plants.registry import AIRCRAFT, JSBSIM, LINEAR, PLANT_NAMES, Stepping, plant_entry
from f16rl.learning.qtable_io import load_qtable, save_qtable
from f16rl.fileio import write_json_atomic
#: the seed rule and the stage streams (re-exported: the paper protocol's names)
from f16rl.seeding import SEED_MAX, check_seed, stage_seed  # noqa: F401
from f16rl.settings import Where
from f16rl.thesis import protocol_stop



#: how a run's sample limit was set (RunStop.kind)
STOP_KINDS = ("budget", "thesis_stop", "cap", "config")


@dataclass(frozen=True)
class RunStop:
    """Where a training run stops if the 98 % rule (Eq. 11) has not stopped it first."""

    samples: int
    kind: str  # STOP_KINDS: "budget" the protocol's safety budget; "thesis_stop" the count the thesis
    #            stopped the same run at (FRL25, Table 6); "cap" an explicit setting that ends runs
    #            early; "config" the learning config's training.max_samples (runs made before the protocol)

    def status(self, converged: bool) -> str:
        """A finished run's status: converged by the 98 % rule, or which limit ended it (then its
        numbers are not a result of the method)."""
        if converged:
            return "converged"
        m = f"{self.samples / 1e6:.4g} M"
        return {"budget": f"not converged (safety budget {m})", "thesis_stop": f"not converged (thesis stop {m})",
                "cap": f"capped at {m} (explicit setting)", "config": f"not converged (config cap {m})"}[self.kind]

    @property
    def reason(self) -> str:
        """The status of a run it stopped, without the count (for several runs with different counts)."""
        return {"budget": "not converged (safety budget)", "thesis_stop": "not converged (thesis stop)",
                "cap": "capped (explicit setting)", "config": "not converged (config cap)"}[self.kind]


@dataclass(frozen=True)
class PaperSettings:
    runs_per_layer: int
    strategies: tuple[str, ...]
    max_samples: dict[str, int]  # strategy -> explicit cap per run, ends runs early (0 / absent = none)
    validation_plants: tuple[str, ...]
    validation_tasks: tuple[int, ...] = ()  # tuning-set task ids (data/validation_tasks.toml); empty = all
    name: str = "paper"
    heldout_tasks: tuple[int, ...] = ()  # held-out task ids (data/heldout_tasks.toml); empty = all
    #: the thesis protocol: a run stops by the 98 % rule; its safety budget is this factor times the
    #: thesis' samples of the same run (f16rl.thesis.protocol_stop). 0: no budget, the config's
    #: training.max_samples (settings made before the protocol, so their runs resume unchanged;
    #: a config whose max_samples is 0 asks for the protocol's own stop)
    budget_factor: float = 0.0
    #: strategies stopped where the thesis stopped them, unconverged (Table 6: FRL25 at 119.9 M)
    thesis_stop: tuple[str, ...] = ()

    def stop(self, strategy: str, task: str, config: LearningConfig) -> RunStop:
        """Where a run of ``strategy`` on ``task`` stops at the latest (RunStop)."""
        cap = int(self.max_samples.get(strategy, 0))
        if cap:
            return RunStop(cap, "cap")
        if strategy in self.thesis_stop or self.budget_factor > 0:
            at = protocol_stop(strategy, task, self.budget_factor, self.thesis_stop)
            return RunStop(at.samples, at.kind)
        if config.training.max_samples == 0:  # the learning config asks for the protocol's own stop
            at = protocol_stop(strategy, task)
            return RunStop(at.samples, at.kind)
        return RunStop(int(config.training.max_samples), "config")

    def capped(self) -> dict[str, int]:
        """The run strategies with an explicit cap that ends their runs early (strategy -> cap)."""
        return {s: int(self.max_samples[s]) for s in self.strategies if self.max_samples.get(s, 0)}


#: runs per HRL layer, for a new run (--runs, the settings files) and a resumed one alike
RUNS_PER_LAYER_RANGE = (1, 100)
#: a strategy's sample cap per run: the full FRL25 run takes 1.2e8; above 1e10 a run would
#: take days here and the samples counters approach their integer range
MAX_SAMPLES_CAP = 10_000_000_000
#: the safety budget's factor: 100 x the thesis' largest run (FRL25) is already 1.2e10 samples
BUDGET_FACTOR_MAX = 100.0


def check_runs(runs, where: str = "--runs") -> int:
    """``runs`` as the number of runs per layer, or ConfigError if outside [1, 100]."""
    return S.check_value(S.Int(*RUNS_PER_LAYER_RANGE), runs, where)


_SETTINGS_SPECS: dict[str, S.Spec] = {
    "runs_per_layer": S.Int(*RUNS_PER_LAYER_RANGE),
    "strategies": S.Names(STRATEGIES, nonempty=True),
    "max_samples": S.TABLE,
    "validation_plants": S.Names(PLANT_NAMES),
    "validation_tasks": S.Ints(),
    "name": S.PlainName(64),  # part of the run folder's name, which --resume must accept
    "heldout_tasks": S.Ints(),
    "budget_factor": S.Num(0.0, BUDGET_FACTOR_MAX),
    "thesis_stop": S.Names(PAPER_STRATEGIES),
}


def settings_from_dict(raw, name: str = "paper", source: str = "paper settings") -> PaperSettings:
    """Validate paper settings (a settings file, or run.json's ``settings`` of a resumed run:
    both pass here, so whatever a run accepts, its resume accepts); ``source`` names the file
    in the messages."""
    where = Where(source)
    raw = dict(S.document(where, raw))
    # runs of commit 3b9703d recorded the samples-to-a-score thresholds in their settings; they are
    # verdicts.toml's (the same values), read from there since: the key is dropped, not refused
    if raw.get("score_thresholds") == [-40.0, -25.0, -15.0]:
        raw.pop("score_thresholds")
    raw.setdefault("runs_per_layer", 5)
    raw.setdefault("strategies", list(PAPER_STRATEGIES))
    raw.setdefault("validation_plants", [LINEAR, JSBSIM])  # the protocol flies the linear model and JSBSim
    raw.setdefault("name", name)
    raw.setdefault("max_samples", {})
    settings = S.load_dataclass(PaperSettings, where, raw, _SETTINGS_SPECS)
    caps = settings.max_samples
    S.check_keys(where.at("max_samples"), caps, STRATEGIES)
    for s, v in caps.items():
        S.Int(0, MAX_SAMPLES_CAP).check(where.at("max_samples"), s, v)
    for key, task_set in (("validation_tasks", "tuning"), ("heldout_tasks", "heldout")):
        _check_task_ids(where, key, getattr(settings, key), task_set)
    return replace(settings, max_samples=dict(caps))


def _check_task_ids(where: Where, key: str, tasks: tuple[int, ...], task_set: str) -> None:
    """Each id of setting ``key`` a task of the packaged ``task_set``."""
    if tasks:
        from f16rl.tasks.altitude_tasks import load_task_set

        known = sorted(t.id for t in load_task_set(task_set))
        for t in tasks:
            if t not in known:
                what = "validation task" if task_set == "tuning" else f"{task_set} task"
                raise where.error(key, f"{what} {t} does not exist; allowed: {', '.join(map(str, known))}")


def load_settings_file(path) -> PaperSettings:
    """A paper settings TOML (``f16rl paper --settings``), validated; its ``name`` defaults to
    the file's stem."""
    return settings_from_dict(S.read_toml(path, "paper settings"),
                              re.sub(r"[^A-Za-z0-9._-]", "-", Path(path).stem)[:64] or "paper", str(path))


def load_settings(quick: bool = False) -> PaperSettings:
    resource = f"data/{'paper_quick' if quick else 'paper_full'}.toml"
    return settings_from_dict(S.package_toml(resource, "paper settings"), "paper-quick" if quick else "paper",
                              Path(resource).name)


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
    #: "sha256:<hex>" of the stage's Q-table file as save_stage wrote it (check_stage_file checks it
    #: on every load); None: a stage record written before it was kept (loaded unchecked)
    npz_digest: str | None = None
    #: a top-layer run's held-out score along its training (efficiency.HeldoutTracker's rows);
    #: () for lower layers and for stages recorded before it was measured
    heldout_curve: tuple[dict, ...] = ()

    @property
    def samples_per_s(self) -> float:
        return self.samples / self.wall_time_s if self.wall_time_s > 0 else float("nan")

    def summary(self) -> dict:
        d = {k: getattr(self, k) for k in ("name", "strategy", "task", "run", "seed", "best_score",
                                           "samples_to_best", "samples", "steps", "episodes", "converged",
                                           "wall_time_s", "best_completed")}
        d["curve"] = list(self.curve)
        if self.npz_digest is not None:
            d["npz_digest"] = self.npz_digest
        if self.heldout_curve:
            d["heldout_curve"] = list(self.heldout_curve)
        return d


def stage_path(run_dir: Path, name: str, ext: str) -> Path:
    return run_dir / "stages" / (name.replace("/", "__") + ext)


#: a stage record's npz_digest: recording.recorder.file_digest's form
_NPZ_DIGEST = re.compile(r"sha256:[0-9a-f]{64}")


def check_stage_file(npz: Path, digest: str | None) -> None:
    """The one check of a stage's Q-table file against its record, made by every loader of a
    stage's npz (load_stage, load_stage_qtable: resume, the report, f16rl validate and adapt):
    ``digest`` is the sha256 the stage record holds (StageResult.npz_digest, written when the
    stage was saved). A file changed since (a policy rewritten in range would otherwise be flown
    without notice) is a one-line ConfigError naming it. ``digest`` None, a stage record from
    before digests were kept: no check (old run folders still load). A missing or unreadable
    file is left to load_qtable's message."""
    if digest is None:
        return
    from f16rl.recording.recorder import file_digest

    try:
        got = file_digest(npz)
    except OSError:
        return
    if got != digest:
        raise ConfigError(f"{npz}: the Q-table file differs from what its stage record "
                          f"{npz.with_suffix('.json').name} says was saved ({got[:15]}... vs {digest[:15]}...): "
                          "changed after the stage finished; restore it, or delete both files to train the stage again")


def load_stage_qtable(run_dir: Path, name: str, digest: str | None):
    """The saved Q-table (learning.qtable_io.SavedQTable) of finished stage ``name``, checked
    against ``digest`` (:func:`check_stage_file`) before anything is read from it."""
    npz = stage_path(run_dir, name, ".npz")
    check_stage_file(npz, digest)
    return load_qtable(npz)


def save_stage(run_dir: Path, result, name: str, run: int, heldout_curve=()) -> StageResult:
    """Persist a TrainResult (npz first, json last = done) and return its StageResult;
    ``heldout_curve``: a top-layer run's held-out rows (efficiency.HeldoutTracker)."""
    from f16rl.recording.recorder import file_digest

    npz = stage_path(run_dir, name, ".npz")
    npz.parent.mkdir(parents=True, exist_ok=True)
    save_qtable(npz, result)
    st = StageResult(name, result.strategy, result.task, run, result.seed, float(result.best_score),
                     int(result.samples_to_best), int(result.samples), int(result.steps), int(result.episodes),
                     bool(result.converged), float(result.wall_time_s),
                     tuple(_point_dict(p) for p in result.curve), np.asarray(result.best_policy),
                     np.asarray(result.visits), bool(result.best_completed),
                     file_digest(npz),  # the record (written last) holds the digest of what was saved
                     tuple(heldout_curve))
    write_json_atomic(stage_path(run_dir, name, ".json"), st.summary())
    return st


def _point_dict(p) -> dict:
    d = asdict(p)
    d["signal_scores"] = list(d["signal_scores"])
    return d


def _read_json(path: Path, what: str):
    """A JSON file of ours (run.json, a stage record): ConfigError, one line, if not JSON."""
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except ValueError as exc:  # JSONDecodeError, UnicodeDecodeError (a binary file)
        reason = f"line {exc.lineno}" if isinstance(exc, json.JSONDecodeError) else "not UTF-8 text"
        raise ConfigError(f"{path} is not valid JSON ({what}; {reason})") from None
    except RecursionError:  # issue 25 item 13: nested deeper than the parser's recursion limit
        raise ConfigError(f"{path} is not {what}: nested too deep") from None


def _damaged(path: Path, exc: BaseException) -> ConfigError:
    detail = str(exc) if isinstance(exc, ConfigError) else f"{type(exc).__name__}: {exc}"
    return ConfigError(f"{path} is a damaged stage record ({detail}); delete it to run the stage again")


def load_stage(run_dir: Path, name: str, config: LearningConfig | None = None) -> StageResult | None:
    """The finished stage ``name`` of ``run_dir``, None if it has not finished; ConfigError
    (one line) if its record is damaged (wrong JSON shape, missing or corrupt Q-table, with
    ``config`` a Q-table of another shape than the run's config makes for the stage) or its
    Q-table file is not the one the record says was saved (:func:`check_stage_file`)."""
    js = stage_path(run_dir, name, ".json")
    if not js.exists():
        return None
    d = _read_json(js, "a finished stage's record")
    try:
        if not isinstance(d, dict):
            raise TypeError(f"a JSON {type(d).__name__}, not an object")
        if d["name"] != name:
            raise ValueError(f"it records stage {d['name']!r}")
        curve = d["curve"]
        if not isinstance(curve, list) or not all(isinstance(p, dict) for p in curve):
            raise TypeError("curve must be a list of evaluation points")
        for key in ("run", "seed", "samples_to_best", "samples", "steps", "episodes"):
            # counts: JSON integers of the int64 range the kernels count in (10**400 overflowed)
            v = d[key]
            if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= np.iinfo(np.int64).max:
                raise ValueError(f"{key} {str(v)[:40]!r} is not a count")
        for key in ("best_score", "wall_time_s"):
            v = d[key]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"{key} {str(v)[:40]!r} is not a finite number")
        values = (d["name"], str(d["strategy"]), str(d["task"]), int(d["run"]), int(d["seed"]),
                  float(d["best_score"]), int(d["samples_to_best"]), int(d["samples"]), int(d["steps"]),
                  int(d["episodes"]), bool(d["converged"]), float(d["wall_time_s"]), tuple(curve))
        from f16rl.experiments.paper.efficiency import check_rows

        heldout = check_rows(d.get("heldout_curve", []))  # absent: a lower layer, or an older record
        digest = d.get("npz_digest")  # absent in stage records written before it was kept
        if digest is not None and not (isinstance(digest, str) and _NPZ_DIGEST.fullmatch(digest)):
            raise ValueError(f"npz_digest {str(digest)[:40]!r} is not a sha256 digest")
    except (KeyError, TypeError, ValueError, AttributeError, OverflowError) as exc:
        raise _damaged(js, exc) from None
    npz = stage_path(run_dir, name, ".npz")
    check_stage_file(npz, digest)  # a changed file: its own one-line error, not a damaged record
    try:
        saved = load_qtable(npz)
        q, pol = np.asarray(saved.q), np.asarray(saved.policy)
        if q.ndim != 2 or pol.shape != (q.shape[0],) or np.asarray(saved.visits).shape != q.shape:
            raise ValueError(f"its Q-table {q.shape}, policy {pol.shape} and visits do not fit together")
        if config is not None:
            from f16rl.learning.problem import table_shape

            want = table_shape(config, values[2], values[1])
            if q.shape != want:  # a table of (3, 25) flew and was reported (issue 25 item 15)
                raise ValueError(f"its Q-table has shape {q.shape}, the run's config makes {want} for {values[2]}")
    except (KeyError, TypeError, ValueError, AttributeError, OverflowError) as exc:
        raise _damaged(js, exc) from None
    return StageResult(*values, np.asarray(saved.policy), np.asarray(saved.visits),
                       # stage files written before the field existed: not known to complete
                       bool(d.get("best_completed", False)), digest, heldout)


def load_validation_stage(path: Path) -> dict:
    """A finished validation stage's scores json (ConfigError, one line, if damaged)."""
    d = _read_json(path, "a finished validation stage's record")

    def scored(part) -> bool:
        return isinstance(part, dict) and isinstance(part.get("controllers"), dict) and all(
            isinstance(c, dict) and isinstance(c.get("scores"), dict) for c in part["controllers"].values())

    # the held-out set (paper_validate.HELDOUT), in the same shape; absent in runs made before it
    if not scored(d) or ("heldout" in d and not scored(d["heldout"])):
        raise _damaged(path, ValueError("expected {'controllers': {name: {'scores': ...}}, "
                                        "'heldout': {'controllers': ...}}"))
    return d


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
    trim_digest: str = ""  # trim_digest(): of what the results depend on in the run's trim file
    twin: PaperRun | None = None  # trained on a nonlinear plant: the same run trained on linear (twin_run)
    #: the aircraft (a nonlinear plant of the registry) whose committed trim, linear model and
    #: classical design the run uses: JSBSim's F-16 or the thesis's Stevens & Lewis F-16
    aircraft: str = JSBSIM

    @property
    def on_thesis_aircraft(self) -> bool:
        return self.aircraft != JSBSIM

    def classical_loops(self):
        """The classical loops of the run's aircraft (None: the packaged default, JSBSim's)."""
        from f16rl.classical.loops import aircraft_loops

        return aircraft_loops(self.aircraft) if self.aircraft != JSBSIM else None

    def linear_model(self):
        """The linear model of the run's aircraft's committed trim."""
        from f16rl.model.trimfile import load_trim
        from f16rl.plants.registry import default_trim_path

        return load_trim(default_trim_path(self.aircraft)).linear_model

    def runs(self, strategy: str, task: str) -> list[StageResult]:
        return sorted((s for s in self.stages.values() if s.strategy == strategy and s.task == task),
                      key=lambda s: s.run)

    def best(self, strategy: str, task: str) -> StageResult | None:
        runs = self.runs(strategy, task)
        return max(runs, key=selection_key) if runs else None

    def stop(self, stage: StageResult) -> RunStop:
        return self.settings.stop(stage.strategy, stage.task, self.config)

    def status(self, stage: StageResult) -> str:
        """The stage's status: "converged", or the limit that ended it (RunStop.status)."""
        return self.stop(stage).status(stage.converged)

    def controllers(self) -> list[str]:
        return [s for s in self.settings.strategies
                if self.best(s, Strategy(s).tasks[-1])]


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




def trim_digest(path: str | os.PathLike | None = None, aircraft: str = JSBSIM) -> str:
    """The digest of what a run's results depend on in its trim file (default: the committed
    trim of ``aircraft``): the trim point, the linear model (A, B, its meta), the JSBSim version
    and the aircraft files' digest. Not the eigenmodes or the notes: LAPACK picks their last
    digits per CPU, so a trim file regenerated on another machine with the same model keeps every
    run resumable. ConfigError if the file is missing or is not a trim file."""
    import hashlib

    from f16rl.model.trimfile import load_trim
    from f16rl.plants.registry import default_trim_path

    path = Path(path) if path is not None else default_trim_path(aircraft)
    t = load_trim(path)  # a missing or malformed trim file fails here, before any folder is made
    m = t.linear_model
    facts = {"trim_point": asdict(t.point), "model_meta": m.meta, "jsbsim_version": t.jsbsim_version,
             "aircraft_digest": t.aircraft_digest}
    h = hashlib.sha256(json.dumps(facts, sort_keys=True).encode())
    h.update(np.ascontiguousarray(m.A, dtype="<f8").tobytes())
    h.update(np.ascontiguousarray(m.B, dtype="<f8").tobytes())
    return "model-sha256:" + h.hexdigest()


def trim_unchanged(recorded: str, aircraft: str = JSBSIM) -> bool:
    """Whether the trim a run recorded (its :func:`trim_digest`, or for runs before it the
    sha256 of the whole file) is the committed one of ``aircraft`` now."""
    from f16rl.plants.registry import default_trim_path
    from f16rl.recording.recorder import file_digest

    if recorded.startswith("model-sha256:"):
        return recorded == trim_digest(aircraft=aircraft)
    return recorded == file_digest(default_trim_path(aircraft))


def _resume_meta(out: Path, resume: str) -> PaperRun:
    meta_path = run_file(out, resume, RUN_FILE)
    run_dir = meta_path.parent
    if not meta_path.is_file():
        raise ConfigError(f"no run {resume!r} to resume in {out} (missing {meta_path})")
    meta = _read_json(meta_path, "a paper run description")
    try:
        if not isinstance(meta, dict):
            raise TypeError(f"a JSON {type(meta).__name__}, not an object")
        settings = settings_from_dict(meta["settings"])
        config = config_from_dict(meta["config"])
        seed = check_seed(meta["seed"])
        plant = meta["plant"]
        check_plant(plant)
        digest = meta.get("trim_digest", "")
        if not isinstance(digest, str):
            raise TypeError(f"trim_digest {digest!r}")
        aircraft = check_aircraft(meta.get("aircraft", JSBSIM))
    except ConfigError as exc:
        raise ConfigError(f"{meta_path} is not a valid paper run description: {exc}") from None
    except (KeyError, TypeError, ValueError) as exc:
        raise ConfigError(f"{meta_path} is not a paper run description ({type(exc).__name__}: {exc})") from None
    return PaperRun(resume, run_dir, seed, plant, settings, config, trim_digest=digest, aircraft=aircraft)


def check_aircraft(aircraft) -> str:
    """``aircraft`` if it names an aircraft of the registry (a nonlinear plant), else ConfigError."""
    if aircraft not in AIRCRAFT:
        raise ConfigError(f"unknown aircraft {aircraft!r}; allowed: {', '.join(AIRCRAFT)}")
    return aircraft


def on_aircraft(settings: PaperSettings, aircraft: str) -> PaperSettings:
    """``settings`` for a run on ``aircraft``: the settings' nonlinear validation plant (the
    packaged files name JSBSim's) becomes that aircraft."""
    check_aircraft(aircraft)
    if aircraft == JSBSIM:
        return settings
    plants = tuple(aircraft if plant_entry(p).nonlinear else p for p in settings.validation_plants)
    return replace(settings, validation_plants=tuple(dict.fromkeys(plants)))


def check_train_plant(plant: str, settings: PaperSettings, no_jsbsim: bool = False,
                      aircraft: str = JSBSIM) -> PaperSettings:
    """The settings a new run trained on ``plant`` validates with (``no_jsbsim``: linear only);
    ConfigError if a run trained on a nonlinear plant would not fly both plants (its
    trained-on x flown-on table needs them) or is not the run's aircraft."""
    check_plant(plant)
    settings = on_aircraft(settings, aircraft)
    if plant_entry(plant).nonlinear and plant != aircraft:
        raise ConfigError(f"a run on the {aircraft} aircraft trains on {LINEAR} or {aircraft}, not {plant}")
    if no_jsbsim:
        settings = replace(settings, validation_plants=tuple(p for p in settings.validation_plants if p != aircraft))
    if plant_entry(plant).nonlinear and set(settings.validation_plants) != {LINEAR, plant}:
        raise ConfigError(f"a run trained on {plant} is validated on {LINEAR} and {plant} (its trained-on x flown-on "
                          f"table); these settings validate on {', '.join(settings.validation_plants) or 'nothing'}"
                          + (" (--no-jsbsim)" if no_jsbsim else ""))
    return settings


def prepare_run(out: str | os.PathLike, *, seed: int = 0, plant: str = LINEAR,
                settings: PaperSettings | None = None, config: LearningConfig | None = None,
                resume: str | None = None, no_jsbsim: bool = False, aircraft: str = JSBSIM) -> PaperRun:
    """Create a new run folder (with run.json) or reopen ``resume`` (read only: nothing is
    written until :func:`execute`); validates everything before the folder is made."""
    out = Path(out)
    if resume is not None:
        return _resume_meta(out, resume)
    check_seed(seed)
    settings = check_train_plant(plant, settings or load_settings(), no_jsbsim, aircraft)
    # run.json must read back on resume: validate what is written the way resume reads it
    settings = settings_from_dict(json.loads(json.dumps(asdict(settings))), settings.name)
    config = config or load_config(None)
    config_from_dict(config.to_dict())
    digest = trim_digest(aircraft=aircraft)
    # JSBSim's runs keep the run.json they always had; another aircraft is named in it
    extra = {} if aircraft == JSBSIM else {"aircraft": aircraft}
    # no run folder without its run.json is left behind (e.g. a full disk)
    with fresh_run_dir(settings.name, seed, out) as (run_id, run_dir):
        write_json_atomic(run_dir / RUN_FILE, {"run_id": run_id, "seed": seed, "plant": plant,
                                               "settings": asdict(settings), "config": config.to_dict(),
                                               "trim_digest": digest, **extra})
    return PaperRun(run_id, run_dir, seed, plant, settings, config, trim_digest=digest, aircraft=aircraft)


def is_complete(run: PaperRun) -> bool:
    """Every stage finished and the report written: resuming it would do nothing."""
    names = [n for n, *_ in training_stages(run.settings)] + [f"validation/{p}" for p in run.settings.validation_plants]
    return (run.run_dir / "report.md").is_file() and all(stage_path(run.run_dir, n, ".json").is_file() for n in names)


def load_finished(run: PaperRun) -> PaperRun:
    """A finished paper run with its stages and validation read from its folder."""
    for name, *_ in training_stages(run.settings):
        st = load_stage(run.run_dir, name, run.config)
        if st is None:
            raise ConfigError(f"stage {name} of run {run.run_id} (seed {run.seed}) has not finished")
        run.stages[name] = st
    for p in run.settings.validation_plants:
        run.validation[p] = load_validation_stage(stage_path(run.run_dir, f"validation/{p}", ".json"))
    twin = twin_run(run)
    if twin is not None:
        run.twin = load_finished(twin)
    return run


def twin_run(run: PaperRun) -> PaperRun | None:
    """The linear-trained twin of a run trained on JSBSim (None for a linear-trained run): the
    same seed, settings, config and trim, trained on the linear model, in
    ``<run>/trained-linear/`` (an ordinary run folder). Its stages draw the same named streams
    as the run's (stage_seed), so it is bit for bit ``f16rl paper --seed K`` with these
    settings, and the report's trained-on x flown-on table compares the two plants' training
    with everything else equal. Made (run.json only) on first use, reopened after."""
    if not plant_entry(run.plant).nonlinear:  # trained on the linear model: it is its own twin
        return None
    folder = run.run_dir / TWIN_DIR
    if not (folder / RUN_FILE).is_file():
        folder.mkdir(exist_ok=True)
        extra = {} if run.aircraft == JSBSIM else {"aircraft": run.aircraft}
        write_json_atomic(folder / RUN_FILE, {"run_id": TWIN_DIR, "seed": run.seed, "plant": LINEAR,
                                              "settings": asdict(run.settings), "config": run.config.to_dict(),
                                              "trim_digest": run.trim_digest, **extra})
    return _resume_meta(run.run_dir, TWIN_DIR)


def stage_log_name(stage: str) -> str:
    """The MCAP log (without .mcap) of one stage run on its own (``execute(only=...)``)."""
    return "run." + stage.replace("/", "__")


def execute(run: PaperRun, *, progress: bool = True, record: bool = True,
            on_stage_done: Callable[[str], None] | None = None, model=None, stream=None,
            only: frozenset[str] | set[str] | None = None) -> PaperRun:
    """Run (or finish) every stage of ``run``, then write the report. ``on_stage_done(name)``
    is called after each stage is persisted (tests interrupt there).

    The run folder is locked meanwhile (ConfigError if another process holds it); temp files
    that a killed process's atomic writes left are removed first. The MCAP log of this call is
    opened when the first stage has to run, so finishing a run whose stages are all done
    writes no empty log. Interrupts (f16rl.interrupts) are raised between stages and kernel
    batches, never inside a stage or log write.

    ``only`` (the hook of f16rl.experiments.paper.seeds, which runs the independent stages of a run
    side by side): run just these stages (training or ``validation/<plant>``) on top of the
    finished ones, skip the others, write no report. The caller holds the run for these calls
    (no lock, no temp-file clean-up here: the stages of one run run concurrently), and each
    call logs to its own file, ``run.<stage>.mcap`` (:func:`stage_log_name`)."""
    from f16rl.recording import Recorder

    t0 = time.perf_counter()
    if only is not None:
        known = {n for n, *_ in training_stages(run.settings)}
        known |= {f"validation/{p}" for p in run.settings.validation_plants}
        if not only or set(only) - known:
            raise ConfigError(f"run {run.run_id} has no stages {sorted(set(only) - known) or '(none given)'}")
    with hold_run(run.run_dir, run.run_id, "stages") if only is None else nullcontext():
        if model is None:
            current = trim_digest(aircraft=run.aircraft)
            if run.trim_digest and not trim_unchanged(run.trim_digest, run.aircraft):
                raise ConfigError(f"run {run.run_id} was made with trim {run.trim_digest[:30]}..., the trim file now "
                                  f"is {current[:30]}...: restore that trim file to resume it")
            run.trim_digest = current
            model = run.linear_model()
        prog = Progress(progress, stream)
        twin = twin_run(run) if only is None else None
        if twin is not None and is_complete(twin):
            run.twin = load_finished(twin)
        elif twin is not None:  # the linear-trained row of the report's trained-on x flown-on table
            prog.done(f"the linear-trained twin first ({run.run_id}/{TWIN_DIR}, seconds to minutes):")
            run.twin = execute(twin, progress=progress, record=record, model=model, stream=stream)
            prog.done(f"the linear-trained twin: done; now the protocol on {run.plant}")
        with ExitStack() as stack:
            log: list = []

            def recorder():
                if record and not log:
                    meta = {"run_id": run.run_id, "config": run.config.to_dict(), "seed": run.seed,
                            "settings": asdict(run.settings), "trim_digest": run.trim_digest}
                    name = "run" if only is None else stage_log_name(sorted(only)[0])
                    # no 100 Hz series in run.mcap, their digests only (replay checks them): the
                    # flights a viewer shows are in the flight logs beside it (validate.py)
                    log.append(stack.enter_context(Recorder(next_log_path(run.run_dir, name), meta,
                                                            store_series=False)))
                return log[0] if log else None

            kernels_loaded = plant_entry(run.plant).learns_by is not Stepping.KERNEL
            for name, strategy, task, k in training_stages(run.settings):
                interrupts.check()
                done = load_stage(run.run_dir, name, run.config)
                if done is None and only is not None and name not in only:
                    continue  # another call's stage
                if done is None:
                    if not kernels_loaded:  # before the first stage's clock starts
                        _load_kernels(run, model)
                        kernels_loaded = True
                    done = _train_stage(run, name, strategy, task, k, recorder(), prog, model)
                else:
                    run.resumed_stages.append(name)
                    if only is None:  # (a stage run on its own loads the stages below it: not news)
                        prog.done(f"{name}: finished earlier, loaded from {run.run_dir.name}/stages")
                run.stages[name] = done
                if on_stage_done is not None:
                    on_stage_done(name)
            from f16rl.experiments.paper import validate as paper_validate

            for plant in run.settings.validation_plants:
                interrupts.check()
                name = f"validation/{plant}"
                path = stage_path(run.run_dir, name, ".json")
                if only is not None and name not in only:
                    continue
                if only is not None and len(run.stages) < len(training_stages(run.settings)):
                    raise ConfigError(f"stage {name} of run {run.run_id} needs every training stage finished")
                if path.exists():
                    run.validation[plant] = load_validation_stage(path)
                    run.resumed_stages.append(name)
                    prog.done(f"{name}: finished earlier, loaded")
                else:
                    rec = recorder()
                    rec and rec.event("stage_start", {"stage": name})
                    res = paper_validate.validate(run, plant, rec, model)
                    with interrupts.deferred():
                        write_json_atomic(path, res)
                        run.validation[plant] = res
                        rec and rec.event("stage_done", {"stage": name})
                    prog.done(f"{name}: {len(res['controllers'])} controllers, {res['steps']} steps in "
                              f"{res['wall_time_s']:.1f} s")
                if on_stage_done is not None:
                    on_stage_done(name)
            interrupts.check()
        run.wall_time_s = time.perf_counter() - t0
        if only is None:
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


def _heldout_tracker(run: PaperRun, strategy: str, task: str, lower: dict, model):
    """(efficiency.HeldoutTracker, its plant) for a top-layer stage: its best policy so far flies
    the run's held-out tasks on the training plant along its training (samples to a score);
    (None, None) for a lower layer or a run without held-out tasks."""
    from f16rl.experiments.paper.efficiency import HeldoutTracker, is_curve_stage
    from f16rl.experiments.paper.validate import HELDOUT, selected_tasks, validation_plant
    from f16rl.tasks.flights import fly_validation
    from f16rl.tasks.layers import strategy_controller

    tasks = selected_tasks(run, HELDOUT)
    if not is_curve_stage(strategy, task) or not tasks:
        return None, None
    plant, _options = validation_plant(run, run.plant, model)
    classical = run.classical_loops()

    def fly(policy):
        ctrl = strategy_controller(run.config, strategy, {**lower, task: policy}, classical=classical)
        v = fly_validation(ctrl, plant, tasks, controller_name=strategy)
        return v.mean_score, all(r.termination.name == "NONE" for r in v.results)

    return HeldoutTracker(fly), plant


def _train_stage(run: PaperRun, name: str, strategy: str, task: str, k: int, rec, prog: Progress, model):
    from f16rl.learning.trainer import train
    from f16rl.replay.training_log import TrainingLog

    seed = stage_seed(run.seed, name)
    lower = lower_policies(run, strategy, task)
    stop = run.settings.stop(strategy, task, run.config)
    cap = stop.samples
    # every episode written and flushed as soon as the trainer hands it over (in bulk, per
    # kernel call), with the greedy policy and Q-table of every evaluation point
    # the thesis's aircraft: its own classical loops (hybrids) and its own modes for the
    # "aircraft" time-scales; JSBSim's runs pass None, the packaged defaults, as they always did
    classical = run.classical_loops()
    timescale_model = model if run.on_thesis_aircraft else None
    log = TrainingLog(rec, task=task, strategy=strategy, config=run.config, seed=seed, model=model,
                      lower_policies=lower, stage=name, plant=run.plant, classical=classical,
                      timescale_model=timescale_model) if rec is not None else None
    tracker, plant = _heldout_tracker(run, strategy, task, lower, model)
    prog.start(name, cap)
    last = [0]

    # the trainer calls these after every kernel batch: the safe points of a long stage
    def on_episodes(batch):
        interrupts.check()
        total = int(batch.total_samples[-1])
        prog.update(total - last[0])
        last[0] = total
        if log is not None:
            with interrupts.deferred():
                log.on_episodes(batch)

    def on_evaluation(point, q=None, policy=None):
        interrupts.check()
        prog.score(point.score)
        if tracker is not None:
            tracker.on_evaluation(point, policy)
        if log is not None:
            with interrupts.deferred():
                log.on_evaluation(point, q=q, policy=policy)

    try:
        result = train(task, strategy, run.config, seed=seed, plant=run.plant, lower_policies=lower, model=model,
                       max_samples=cap, on_episodes=on_episodes, on_evaluation=on_evaluation,
                       evaluation_tables=log is not None or tracker is not None, classical=classical,
                       timescale_model=timescale_model)
        heldout = () if tracker is None else tracker.finish(result.steps, result.samples, result.best_score,
                                                            result.best_completed, result.best_policy)
    finally:
        if plant is not None and hasattr(plant, "close"):
            plant.close()
    with interrupts.deferred():  # the stage's files and its last log records, whole
        # the log's last records first (flushed with the event), the stage's files last: a stage
        # is done only when its records are (issue 25 item 7: a full disk between the two left
        # a finished stage whose last evaluation episodes and tables a resume never wrote)
        if log is not None:
            log.finish(result)
            rec.event("stage_done", {"stage": name, "samples": int(result.samples),
                                     "best_score": float(result.best_score)})
        st = save_stage(run.run_dir, result, name, k, heldout)
    prog.done(f"{name}: {st.samples} samples ({st.steps} plant steps) in {st.wall_time_s:.1f} s, "
              f"{st.samples_per_s / 1e6:.2f} M samples/s; best {st.best_score:.2f} at {st.samples_to_best}; "
              f"{stop.status(st.converged).upper() if not st.converged else 'converged'}")
    return st
