"""``f16rl validate``: a paper run's controllers across the envelope, on JSBSim beside the linear model."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from f16rl import interrupts
from f16rl.cli.output import add_actuator_flags, add_json_flag, emit_json
from f16rl.errors import ConfigError
from f16rl.seeding import check_seed

#: the learned controllers flown by default when the run has them (the paper's two HRL strategies)
DEFAULT_LEARNED = ("hrl", "hrl_options")
CLASSICAL = "classical"


def add_parser(sub) -> None:
    from f16rl.experiments.envelope import study as E

    def axis(values):
        return ",".join(f"{v:g}" for v in values)

    p = sub.add_parser(
        "validate", help="fly a paper run's controllers across the envelope on JSBSim, beside the linear model",
        description=(
            "Fly the trained controllers of an `f16rl paper` run and the classical cascade on the JSBSim plant "
            "away from the training trim: (1) at every point of a grid of trim points (altitude x speed, trimmed "
            "and linearised there; an untrimmable point is a row of the table, not an error) and (2) over a sweep "
            "of task amplitudes at one trim (each validation task's reference scaled up; a controller's sweep "
            "stops at its first envelope exit, which is reported). Every flight is flown again on the linear "
            "model linearised at the same trim (the linear prediction of the same closed loop): the report gives "
            "the tracking score on both plants, the envelope exits, and per state the max and RMS difference "
            "between the JSBSim flight and the prediction. The learned controllers act on deviations from the "
            "trim they fly at (their tables were learned on deviations from 15000 ft / 500 ft/s); the classical "
            "cascade keeps its fixed gains. Writes <out>/validate-..._s<seed>_<utc>/: report.md, envelope.csv, "
            "summary.json, a heat map per controller, sweep.png and, unless --no-log, run.mcap (every flight, "
            "replayable with `f16rl replay`) with the trim files its JSBSim flights need (trims/)."),
        epilog=("Grid specs: a comma list (5000,15000,30000) or start:stop:count (5000:30000:6). "
                f"The default ({axis(E.DEFAULT_ALTITUDES_FT)} ft x {axis(E.DEFAULT_SPEEDS_FPS)} ft/s, scales "
                f"{axis(E.DEFAULT_SCALES)}, HRL, HRL+options and the classical cascade on tuning tasks "
                f"{DEFAULT_TUNING_TASKS}) takes about 3 minutes here; --tasks all about three times that. "
                "Bad input (no such run folder, a bad grid spec, an unknown or untrained controller, an "
                "untrimmable sweep point): one line, exit 2, nothing written."))
    p.add_argument("--from", dest="from_run", metavar="RUN", required=True,
                   help="paper run folder (logs/<run-id>/, as `f16rl paper` writes it; for a multi-seed run one "
                        "of its seed folders)")
    p.add_argument("--controllers", default=None, metavar="LIST",
                   help="comma list of the run's controllers (hrl, hrl_options, hybrid, hybrid_options, frl25, "
                        "frl97711) and classical, or all (every trained controller and classical); default: hrl and "
                        "hrl_options where trained, and classical")
    p.add_argument("--altitudes-ft", default=axis(E.DEFAULT_ALTITUDES_FT), metavar="SPEC",
                   help=f"trim altitudes of the grid, ft (default {axis(E.DEFAULT_ALTITUDES_FT)})")
    p.add_argument("--speeds-fps", default=axis(E.DEFAULT_SPEEDS_FPS), metavar="SPEC",
                   help=f"trim true airspeeds of the grid, ft/s (default {axis(E.DEFAULT_SPEEDS_FPS)})")
    p.add_argument("--scales", default=axis(E.DEFAULT_SCALES), metavar="SPEC",
                   help=f"task amplitude factors of the sweep (default {axis(E.DEFAULT_SCALES)}); none: no sweep")
    p.add_argument("--sweep-at", default=None, metavar="ALT_FT,SPEED_FPS",
                   help="trim point of the amplitude sweep (default: the training trim, 15000,500)")
    p.add_argument("--task-set", choices=("tuning", "heldout"), default="tuning",
                   help="validation tasks flown: the six tuning tasks (default) or the held-out set")
    p.add_argument("--tasks", default=None, metavar="IDS",
                   help="task ids of the set, comma list, or all; default: 3,6 of the tuning set (a step inside "
                        "the h layer's 250 m domain and the paper's hardest test, a step outside it and a climb), "
                        "all of the held-out set")
    from f16rl.plants.registry import AIRCRAFT

    p.add_argument("--aircraft", choices=AIRCRAFT, default=None,
                   help="the nonlinear aircraft flown and linearised at each point: jsbsim or stevens-lewis (the "
                        "thesis's own aircraft); default: the run's own aircraft")
    add_actuator_flags(p, "the linear prediction", "--linear-delay-steps",
                       "input delay of the linear prediction, steps (overrides --actuator's); the default mimics "
                       "the aircraft's timing as `f16rl compare` does (1 for jsbsim, 0 for stevens-lewis; 0 is the "
                       "plant the controllers were trained on)")
    p.add_argument("--out", default="logs", metavar="DIR", help="folder of run folders (default logs)")
    p.add_argument("--no-log", action="store_true", help="no MCAP log of the flights")
    p.add_argument("--no-progress", action="store_true", help="no progress bar (the summary lines stay)")
    add_json_flag(p, "the summary (summary.json's content) and the output folder")
    p.set_defaults(func=run)


#: the default tasks of the tuning set: a default run then takes a few minutes here (all six: ~3x)
DEFAULT_TUNING_TASKS = "3,6"


def _tasks(set_name: str, spec: str | None):
    from f16rl.tasks.altitude_tasks import load_task_set

    tasks = load_task_set(set_name)
    if spec is None:
        spec = DEFAULT_TUNING_TASKS if set_name == "tuning" else "all"
    if spec.strip() == "all":
        return tasks
    known = {t.id: t for t in tasks}
    try:
        ids = [int(s) for s in spec.split(",") if s.strip()]
    except ValueError:
        ids = []
    bad = [i for i in ids if i not in known]
    if not ids or bad:
        raise ConfigError(f"--tasks {spec!r}: give all or a comma list of the {set_name} set's ids "
                          f"({','.join(map(str, known))})")
    return tuple(known[i] for i in sorted(set(ids)))


def _flown(run_dir: Path, spec: str | None):
    """The controllers to fly (loaded: a missing or untrained one fails here, before any file)."""
    from f16rl.classical import ClassicalController
    from f16rl.experiments.paper import protocol as paper
    from f16rl.experiments.paper.controllers import check_controller, load_controller
    from f16rl.experiments.envelope.study import Flown

    if not (run_dir / paper.RUN_FILE).is_file():
        extra = " (a multi-seed run: give one of its seed folders)" if (run_dir / "seeds.json").is_file() else ""
        raise ConfigError(f"--from {run_dir}: not a paper run folder (no {paper.RUN_FILE}){extra}")
    run = paper.prepare_run(run_dir.parent, resume=run_dir.name)
    if spec is None or spec.strip() == "all":
        for name, *_ in paper.training_stages(run.settings):
            st = paper.load_stage(run_dir, name)
            if st is not None:
                run.stages[name] = st
        trained = run.controllers()
        names = ([s for s in DEFAULT_LEARNED if s in trained] if spec is None else trained) + [CLASSICAL]
    else:
        names = [s.strip() for s in spec.split(",") if s.strip()]
        if not names:
            raise ConfigError("--controllers: empty list")
        for n in names:
            if n != CLASSICAL:
                check_controller(n)
        names = list(dict.fromkeys(names))
    out = []
    for n in names:
        if n == CLASSICAL:
            out.append(Flown(CLASSICAL, CLASSICAL, ClassicalController(run.classical_loops())))
        else:
            out.append(Flown(n, n, load_controller(run_dir, n).controller()))
    return out, names


class _Bar:
    """A tqdm bar of flights on a tty (nothing otherwise)."""

    def __init__(self, total: int, enabled: bool) -> None:
        self.bar = None
        if enabled and sys.stderr.isatty():
            from tqdm import tqdm

            self.bar = tqdm(total=total, desc="validate", unit="flight", file=sys.stderr, leave=False,
                            dynamic_ncols=True)

    def __call__(self, n: int) -> None:
        if self.bar is not None:
            self.bar.update(n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def run(args: argparse.Namespace) -> int:
    from f16rl.cli.compare import _check_out
    from f16rl.errors import TrimError
    from f16rl.experiments.envelope import study as E
    from f16rl.experiments.envelope import report as R
    from f16rl.model.trimfile import load_trim

    # -- everything checked before the first file ------------------------------------------
    run_dir = Path(args.from_run)
    if run_dir.name in ("", ".", ".."):
        run_dir = run_dir.resolve()
    if not run_dir.is_dir():
        raise ConfigError(f"--from {args.from_run}: no such run folder")
    alts = E.parse_values(args.altitudes_ft, "--altitudes-ft", E.ALTITUDE_RANGE_FT)
    speeds = E.parse_values(args.speeds_fps, "--speeds-fps", E.SPEED_RANGE_FPS)
    scales = () if args.scales.strip() == "none" else E.parse_values(args.scales, "--scales", E.SCALE_RANGE)
    from f16rl.plants.registry import default_trim_path, linear_actuator

    aircraft = args.aircraft or _run_aircraft(run_dir)
    delay, rate = linear_actuator(aircraft, args.actuator, args.linear_delay_steps, args.rate_limit_deg_s)
    design_point = load_trim(default_trim_path(aircraft)).point
    design = (float(design_point.altitude_ft), float(design_point.speed_fps))
    sweep_at = design if args.sweep_at is None else E.parse_point(args.sweep_at, "--sweep-at")
    settings = E.EnvelopeSettings(alts, speeds, scales, sweep_at, delay, aircraft, rate)
    tasks = _tasks(args.task_set, args.tasks)
    _check_out(args.out)
    flown, names = _flown(run_dir, args.controllers)
    trims: dict = {}

    def trim(point):
        if point not in trims:
            try:
                trims[point] = E.default_trim(point, settings.aircraft)
            except TrimError as exc:
                trims[point] = exc
        if isinstance(trims[point], TrimError):
            raise trims[point]
        return trims[point]

    if scales:
        try:
            trim(sweep_at)
        except TrimError as exc:
            raise ConfigError(f"--sweep-at {sweep_at[0]:g},{sweep_at[1]:g}: {exc}") from None

    # -- the run ------------------------------------------------------------------------
    from f16rl.experiments.common.runs import new_run_dir
    from f16rl.recording import Recorder

    seed = _run_seed(run_dir)
    prefix = run_dir.name.split("_s")[0] or "paper"
    run_id, out_dir = new_run_dir(f"validate-{prefix}", seed, Path(args.out))
    meta = {"run_id": run_id, "from_run": str(run_dir), "task_set": args.task_set, "seed": seed}
    print(f"[validate] run {run_id}: {', '.join(names)} from {run_dir} on {len(settings.grid)} trim points and "
          f"{len(scales)} scales", file=sys.stderr, flush=True)
    bar = _Bar(2 * len(flown) * (len(settings.grid) + len(scales)), not args.no_progress)

    def line(kind, point, scale, op, f, pair):
        where = f"{point[0]:g} ft, {point[1]:g} ft/s" + ("" if kind == E.GRID else f", x{scale:g}")
        ex = [f"{r.task.id}:{r.termination.name}" for r in pair.nonlinear.results if r.termination.value]
        msg = (f"[validate] {kind} {where}: {f.name} {pair.nonlinear.mean_score:.2f} {settings.aircraft}, "
               f"{pair.linear.mean_score:.2f} linear" + (f"; exit {' '.join(ex)}" if ex else ""))
        if bar.bar is not None:
            bar.bar.write(msg, file=sys.stderr)
        else:
            print(msg, file=sys.stderr, flush=True)

    t0 = time.perf_counter()
    rec = None if args.no_log else Recorder(out_dir / "run.mcap", {**meta, "settings": _settings_meta(settings)})
    status = "complete"
    try:
        def on_point(kind, point, scale, op, f, pair):
            if rec is not None:
                R.log_pair(rec, out_dir, kind, point, scale, op, f, pair, seed, settings.linear_delay_steps,
                           settings.aircraft, settings.linear_rate_limit_deg_s)
            line(kind, point, scale, op, f, pair)
            # a safe point between flights: a Ctrl-C a finalizer swallowed (tqdm's) stops here,
            # so the log is closed "interrupted", never "complete"
            interrupts.check()

        res = E.run_envelope(flown, tasks, settings, trim=trim, on_point=on_point, progress=bar)
    except KeyboardInterrupt:
        # the log is closed below into a valid indexed file of the flights so far; say what is kept
        kept = f"the flights so far are in {out_dir / 'run.mcap'}" if rec is not None else "nothing was kept"
        print(f"[validate] interrupted before the report: {kept}", file=sys.stderr, flush=True)
        status = "interrupted"  # not "complete" (issue 25 item 23)
        raise
    except Exception as exc:
        status = f"error: {type(exc).__name__}"
        raise
    finally:
        bar.close()
        if rec is not None:
            rec.close(status)
    meta["wall_time_s"] = time.perf_counter() - t0
    doc = R.write_outputs(out_dir, res, meta, design)
    for u in res.untrimmable:
        print(f"[validate] untrimmable, skipped: {u['altitude_ft']:g} ft, {u['speed_fps']:g} ft/s",
              file=sys.stderr)
    for name in res.controllers:
        first = res.first_exit(name)
        if first is not None:
            print(f"[validate] sweep: {name} first left the envelope at x{first.scale:g} "
                  f"({', '.join(e.describe() for e in first.exits_nonlinear)})", file=sys.stderr)
    print(f"[validate] grid {res.grid_wall_time_s:.1f} s, sweep {res.sweep_wall_time_s:.1f} s, "
          f"{res.steps} plant steps; report {out_dir / R.REPORT_FILE}", file=sys.stderr, flush=True)
    if args.json:
        emit_json(args, {**doc, "out_dir": str(out_dir)})
    else:
        print(out_dir / R.REPORT_FILE)
    return 0


def _run_aircraft(run_dir: Path) -> str:
    """The aircraft of the paper run in ``run_dir`` (its run.json; JSBSim's if it names none)."""
    from f16rl.experiments.paper import protocol as paper

    try:
        return paper.prepare_run(run_dir.parent, resume=run_dir.name).aircraft
    except ConfigError:
        from f16rl.plants.registry import JSBSIM

        return JSBSIM  # _flown says what is wrong with the folder


def _run_seed(run_dir: Path) -> int:
    from f16rl.experiments.paper import protocol as paper

    path = run_dir / paper.RUN_FILE
    try:
        seed = json.loads(path.read_text(encoding="utf-8")).get("seed", 0)
    except (OSError, ValueError, TypeError, AttributeError):
        return 0
    return check_seed(seed, f"{path}: seed")  # the one seed rule (f16rl.seeding)


def _settings_meta(s) -> dict:
    from f16rl.plants.registry import JSBSIM

    return {"altitudes_ft": list(s.altitudes_ft), "speeds_fps": list(s.speeds_fps), "scales": list(s.scales),
            "sweep_at": list(s.sweep_at), "linear_input_delay_steps": s.linear_delay_steps,
            **({} if s.aircraft == JSBSIM and not s.linear_rate_limit_deg_s else
               {"aircraft": s.aircraft, "linear_rate_limit_deg_s": s.linear_rate_limit_deg_s})}
