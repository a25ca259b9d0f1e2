"""``f16rl paper``: the thesis' experiment (FRL, HRL, HRL+options; validation on both plants)."""

from __future__ import annotations

import argparse
import sys
from contextlib import nullcontext

from f16rl.cli.output import add_json_flag, emit_json
from f16rl.errors import ConfigError
from f16rl.seeding import check_seed


def add_parser(sub) -> None:
    p = sub.add_parser("paper", help="run the paper's experiment and write logs/<run-id>/report.md",
                       description="Train FRL25, FRL97711, HRL and HRL+options (five runs per layer, bottom-up, "
                                   "each layer on the best run below) by the thesis protocol (every run stops by "
                                   "the 98 % rule of Eq. 11; one that has not converged by its safety budget, 5x "
                                   "the thesis' samples of the run, or FRL25 at the thesis' 119.9 M stop, is "
                                   "reported 'not converged'), fly the validation tasks (tuning and held-out) on "
                                   "the linear and the JSBSim plant, and write a report with the thesis' claims "
                                   "checked, Tables 6-9 beside the paper's numbers, figures and the MCAP log of "
                                   "every episode.")
    from f16rl.plants import PLANT_NAMES

    p.add_argument("--train-plant", "--plant", dest="plant", default=None, choices=PLANT_NAMES, metavar="PLANT",
                   help="the plant every strategy trains on: linear (default, the compiled kernels) or jsbsim (the "
                        "nonlinear F-16, the compiled agent stepping JSBSim: about 100x fewer samples/s, so give "
                        "--parallel stages or --seeds to spread it over workers); a jsbsim run also trains its "
                        "linear twin (same seed and settings, in <run>/trained-linear/) and reports the trained-on "
                        "x flown-on table (linear / jsbsim, tuning and held-out tasks). --plant is the old name")
    from f16rl.plants.registry import AIRCRAFT

    p.add_argument("--aircraft", choices=AIRCRAFT, default=None,
                   help="the aircraft whose packaged trim, linear model (the training model) and classical design "
                        "the run uses, and whose nonlinear plant it validates on: jsbsim (default, JSBSim's F-16) or "
                        "stevens-lewis (the thesis's own aircraft, docs/stevens-lewis-f16.md in the source "
                        "repository); the protocol is otherwise unchanged; --no-jsbsim then means: no nonlinear "
                        "validation")
    p.add_argument("--seed", type=int, default=None, help="run seed (default 0); every stage gets its own named stream")
    p.add_argument("--runs", type=int, default=None, help="runs per HRL layer, 1 to 100 (default 5, --quick 2)")
    p.add_argument("--quick", action="store_true",
                   help="HRL and HRL+options and their hybrids only, 2 runs per layer, runs capped at 1.5 M samples "
                        "(explicit caps, said in the report)")
    p.add_argument("--out", default="logs", help="folder of run folders (default logs)")
    p.add_argument("--resume", metavar="RUN_ID",
                   help="finish an interrupted run: the id of its folder inside --out; the run keeps its own "
                        "seed, runs, config and plants (--seed/--runs/--config/--quick/--no-jsbsim/--train-plant "
                        "may be given only with the run's values); a finished run is reported complete, nothing "
                        "written")
    p.add_argument("--config", metavar="FILE",
                   help="a complete learning config TOML, e.g. a copy of the packaged f16rl/data/learning_default.toml "
                        "with changed values (default: that file, the paper's Tables 4-5)")
    p.add_argument("--timescales", choices=("aircraft", "thesis"), default=None,
                   help="the tasks' time-scales (training step hold, evaluation signal length): aircraft = the "
                        "thesis' rule 1.5/omega_n on this aircraft's modes (the config's default, 1.58 / 10.36 / "
                        "19.14 s), thesis = the thesis' Table 5 numbers (1.05 / 9.41 / 17.77 s); overrides the "
                        "config's tasks.timescales")
    p.add_argument("--settings", metavar="FILE",
                   help="a paper settings TOML instead of the thesis protocol (the packaged "
                        "f16rl/data/paper_full.toml): strategies, runs, plants, and explicit [max_samples] caps "
                        "that end runs early, e.g. a copy of the packaged f16rl/data/paper_capped.toml (the report "
                        "then says so in its first lines)")
    p.add_argument("--no-jsbsim", action="store_true", help="validate on the linear plant only")
    p.add_argument("--no-log", action="store_true",
                   help="write no MCAP log (the tables, figures and report are written as always; the report "
                        "then names no log): for this invocation, so give it again with --resume to finish a "
                        "run without logging the rest; one seed in this process only (not with --seeds or "
                        "--parallel stages, whose tasks always log)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars (summary lines stay)")
    p.add_argument("--seeds", metavar="SPEC",
                   help="run many seeds, in parallel on Dask, and write one report over them: N (seeds 0..N-1), "
                        "a list 0,3,7 or a range 0-9; each seed is an ordinary run folder inside the multi-seed "
                        "run's folder; --resume with the multi-seed run's id finishes the seeds that did not")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="with --seeds or --parallel stages: run the tasks on an existing Dask cluster, "
                        "tcp://HOST:PORT (started with "
                        "`dask scheduler` and `dask worker tcp://HOST:PORT --nthreads 1`; the workers must see "
                        "--out at the same path); default: an embedded local cluster")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="the embedded cluster's worker processes (default: one per CPU; with --parallel seeds at "
                        "most one per seed)")
    p.add_argument("--parallel", choices=("seeds", "stages"), default=None,
                   help="what one Dask task is: a whole seed run (seeds, the default with --seeds) or one stage "
                        "(stages: the runs of one layer, the flat runs and the validation plants side by side, "
                        "layers bottom-up; each stage logs to its own run.<stage>.mcap); stages also runs one "
                        "seed (without --seeds) on Dask")
    add_json_flag(p, "the run's summary (training stages, validation records) and the paths of its files")
    p.epilog = ("Ctrl-C (SIGINT, exit status 130) and SIGTERM (exit status 143) stop the run cleanly: finished "
                "stages and episodes are kept and the message says how to resume; with --seeds every running seed "
                "stops at its next safe point. Bad input: one line, exit 2.")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from f16rl.plants.registry import LINEAR

    from dataclasses import replace

    from f16rl import interrupts
    from f16rl.errors import os_error_message
    from f16rl.experiments.paper import protocol as paper
    from f16rl.experiments.paper import seeds
    from f16rl.learning.config import load_config

    if args.seed is not None:
        check_seed(args.seed, "--seed")  # the one seed rule (f16rl.seeding), before anything starts
    if args.runs is not None:
        paper.check_runs(args.runs, "--runs")  # the settings loader's bound, so resume accepts the run
    config = load_config(args.config) if args.config else None
    if args.timescales is not None:
        config = replace(config or load_config(None), timescales=args.timescales)
    if args.settings is not None and args.quick:
        raise ConfigError("--quick and --settings exclude each other: --quick is the settings file paper_quick.toml")
    custom = paper.load_settings_file(args.settings) if args.settings is not None else None
    _check_dask_flags(args)
    if args.scheduler is not None:
        # the workers of an external cluster run in their own working directories: every path
        # they are given is the one resolved here, once (issue 25 item 2)
        from pathlib import Path

        args.out = str(Path(args.out).resolve())
    if args.seeds is not None or (args.resume is not None and seeds.is_multi(args.out, args.resume)):
        return _run_seeds(args, config, custom)
    stages = args.parallel == "stages"
    if args.resume is not None:  # "" too: an empty id is refused, not a new run
        r = paper.prepare_run(args.out, resume=args.resume)
        _check_resume_flags(args, r, config, custom)
        if paper.is_complete(r):
            print(f"[paper] run {r.run_id} is complete (all stages done, report written); nothing to resume",
                  file=sys.stderr)
            return _finished(args, r)
        new = None
    else:
        settings = custom or paper.load_settings(quick=args.quick)
        if args.runs is not None:
            settings = replace(settings, runs_per_layer=args.runs)
        new = dict(seed=0 if args.seed is None else args.seed, plant=args.plant or LINEAR, settings=settings,
                   config=config, no_jsbsim=args.no_jsbsim, aircraft=_aircraft(args))
        paper.check_train_plant(new["plant"], settings, args.no_jsbsim, new["aircraft"])  # before any folder
        if not stages:
            r = paper.prepare_run(args.out, **new)
    # --parallel stages: the cluster first (an unreachable scheduler: one line, nothing written)
    with seeds.dask_client(args.scheduler, args.workers, _MANY) if stages else nullcontext() as client:
        if new is not None and stages:
            r = paper.prepare_run(args.out, **new)
        on = f" on {client.f16rl_engine}, one task per stage" if stages else ""
        print(f"[paper] run {r.run_id} in {r.run_dir}{on} (trim {r.trim_digest})", file=sys.stderr, flush=True)
        hint = f"Resume with: f16rl paper --out {args.out} --resume {r.run_id}" + (" --no-log" if args.no_log else "")
        try:
            if stages:
                try:
                    seeds.execute_stages(r, client, progress=not args.no_progress)
                except ConfigError as exc:
                    raise ConfigError(f"{exc}. {hint}") from None
            else:
                paper.execute(r, progress=not args.no_progress, record=not args.no_log)
            interrupts.check()
        except KeyboardInterrupt as exc:
            interrupts.clear()  # reported here, once
            logs = "" if args.no_log else f" and finished episodes in its MCAP log{'s' if stages else ''}"
            print(f"f16rl paper: interrupted; finished stages are kept in {r.run_dir}/stages{logs}. {hint}",
                  file=sys.stderr)
            return interrupts.exit_status(exc)
        except OSError as exc:
            print(f"f16rl paper: error: {os_error_message(exc, str(r.run_dir))}; finished stages are kept in "
                  f"{r.run_dir}/stages. {hint}", file=sys.stderr)
            return 2
    return _finished(args, r)


def _finished(args: argparse.Namespace, run, multi: bool = False) -> int:
    """The report's path, or with --json the run's summary (experiments.paper_summary)."""
    if args.json:
        from f16rl.experiments.paper import summary as paper_summary

        emit_json(args, paper_summary.multi_summary(run) if multi else paper_summary.run_summary(run))
    else:
        print(run.run_dir / "report.md")
    return 0


#: the embedded cluster of --parallel stages: one worker per CPU (no seed count bounds it)
_MANY = 1 << 20


def _check_dask_flags(args: argparse.Namespace) -> None:
    """--seeds, --parallel, --scheduler, --workers: one-line errors before anything starts."""
    from f16rl.experiments.paper import seeds

    if args.seeds is not None:
        if args.seed is not None:
            raise ConfigError("--seed and --seeds exclude each other: give the seeds as --seeds (e.g. --seeds 3,5)")
        seeds.parse_seeds(args.seeds)
    if args.scheduler is not None:
        seeds.check_scheduler(args.scheduler)
        if args.workers is not None:
            raise ConfigError("--workers sets the embedded cluster's workers; a --scheduler cluster has its own")
    if args.workers is not None:
        seeds.local_workers(1, args.workers)
    multi = args.seeds is not None or (args.resume is not None and seeds.is_multi(args.out, args.resume))
    if args.no_log and (multi or args.parallel is not None):
        raise ConfigError("--no-log runs one seed in this process: not with --seeds, --parallel or the --resume of a "
                          "multi-seed run (their Dask tasks always log)")
    if args.parallel == "seeds" and not multi:
        raise ConfigError("--parallel seeds runs whole seeds as tasks: it needs --seeds (or --resume of a "
                          "multi-seed run)")
    if not multi and args.parallel != "stages":
        for flag, value in (("--scheduler", args.scheduler), ("--workers", args.workers)):
            if value is not None:
                raise ConfigError(f"{flag} runs on Dask: it needs --seeds or --parallel stages")


def _aircraft(args: argparse.Namespace) -> str:
    from f16rl.plants.registry import JSBSIM

    return args.aircraft or JSBSIM


def _check_resume_flags(args: argparse.Namespace, r, config, custom=None) -> None:
    """A resumed run keeps its own settings: a flag may repeat them, never change them."""
    from dataclasses import replace

    s = r.settings
    differ = []
    if args.seed is not None and args.seed != r.seed:
        differ.append(f"--seed {args.seed} (the run's seed is {r.seed})")
    if args.runs is not None and args.runs != s.runs_per_layer:
        differ.append(f"--runs {args.runs} (the run has {s.runs_per_layer} runs per layer)")
    if args.plant is not None and args.plant != r.plant:
        differ.append(f"--train-plant {args.plant} (the run trains on {r.plant})")
    if args.aircraft is not None and args.aircraft != r.aircraft:
        differ.append(f"--aircraft {args.aircraft} (the run's aircraft is {r.aircraft})")
    if config is not None and config != r.config:
        given = " ".join(f for f in (f"--config {args.config}" if args.config else "",
                                     f"--timescales {args.timescales}" if args.timescales else "") if f)
        differ.append(f"{given} (differs from the run's config in run.json)")
    if custom is not None and replace(custom, runs_per_layer=s.runs_per_layer) != s:
        differ.append(f"--settings {args.settings} (differs from the run's settings in run.json)")
    if args.quick and s.name != "paper-quick":
        differ.append(f"--quick (the run's settings are {s.name!r})")
    if args.no_jsbsim and r.aircraft in s.validation_plants:
        differ.append(f"--no-jsbsim (the run validates on {r.aircraft})")
    if differ:
        raise ConfigError(f"--resume {r.run_id} keeps the run's own settings; drop the flags that differ: "
                          + "; ".join(differ))


def _run_seeds(args: argparse.Namespace, config, custom=None) -> int:
    """``--seeds``: many seeds of the protocol as Dask tasks, one report over them."""
    from f16rl.plants.registry import LINEAR

    from dataclasses import replace

    from f16rl import interrupts
    from f16rl.errors import os_error_message
    from f16rl.experiments.paper import protocol as paper
    from f16rl.experiments.paper import seeds

    split = args.parallel or "seeds"
    if args.resume is not None:
        multi = seeds.open_multi(args.out, args.resume)
        if args.seeds is not None and seeds.parse_seeds(args.seeds) != multi.seeds:
            own = ", ".join(map(str, multi.seeds))
            raise ConfigError(f"--resume {multi.run_id} keeps the run's own seeds ({own}); drop --seeds {args.seeds}")
        _check_resume_flags(args, multi.seed_run(multi.seeds[0]), config, custom)
        if seeds.is_complete(multi):
            print(f"[paper] multi-seed run {multi.run_id} is complete (all seeds done, report written); nothing to "
                  "resume", file=sys.stderr)
            return _finished(args, multi, multi=True)
        todo = [s for s in multi.seeds if not paper.is_complete(multi.seed_run(s))]
        new = None
    else:
        todo = list(seeds.parse_seeds(args.seeds))
        settings = custom or paper.load_settings(quick=args.quick)
        if args.runs is not None:
            settings = replace(settings, runs_per_layer=args.runs)
        paper.check_train_plant(args.plant or LINEAR, settings, args.no_jsbsim, _aircraft(args))  # before any folder
        new = dict(plant=args.plant or LINEAR, settings=settings, config=config, no_jsbsim=args.no_jsbsim,
                   aircraft=_aircraft(args))
    # the cluster first (an unreachable scheduler: one line, nothing written), then the folders
    n_tasks = max(1, len(todo)) if split == "seeds" else _MANY
    with seeds.dask_client(args.scheduler, args.workers, n_tasks) as client:
        if new is not None:
            multi = seeds.prepare_multi(args.out, tuple(todo), **new)
        print(f"[paper] multi-seed run {multi.run_id} in {multi.run_dir}: seeds {', '.join(map(str, multi.seeds))} "
              f"on {client.f16rl_engine} (trim {multi.trim_digest})", file=sys.stderr, flush=True)
        hint = f"Resume with: f16rl paper --out {args.out} --resume {multi.run_id}"
        try:
            seeds.execute_multi(multi, client, split=split, progress=not args.no_progress)
            interrupts.check()
        except KeyboardInterrupt as exc:
            interrupts.clear()
            print(f"f16rl paper: interrupted; finished seeds and stages are kept in {multi.run_dir}. {hint}",
                  file=sys.stderr)
            return interrupts.exit_status(exc)
        except ConfigError as exc:
            raise ConfigError(f"{exc}. {hint}") from None
        except OSError as exc:
            print(f"f16rl paper: error: {os_error_message(exc, str(multi.run_dir))}; finished seeds are kept. {hint}",
                  file=sys.stderr)
            return 2
    return _finished(args, multi, multi=True)
