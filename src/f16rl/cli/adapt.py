"""``f16rl adapt``: change the aircraft under a trained controller, keep learning, measure recovery."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from f16rl.cli.output import add_json_flag, comma_names, emit_json, names_help
from f16rl.seeding import check_seed


def add_parser(sub) -> None:
    p = sub.add_parser("adapt", help="adaptation study: change the dynamics under a trained controller",
                       description="Take the trained controllers of an `f16rl paper` run, score them on the six "
                                   "validation tasks before and right after a dynamics change (scenario), keep "
                                   "learning online on the changed plant and report the recovery, beside a fresh "
                                   "agent. Writes <out>/<run-id>/report.md, summary.json, figures and run.mcap.")
    from f16rl.experiments.adapt.scenarios import load_scenarios
    from f16rl.hierarchy import STRATEGIES, TASKS
    from f16rl.plants import PLANT_NAMES

    controllers = [str(s) for s in STRATEGIES]
    shipped = ", ".join(load_scenarios())
    p.add_argument("--list", action="store_true",
                   help="list the scenarios with their measured cost (--costs) and exit")
    p.add_argument("--calibrate", action="store_true",
                   help="measure what every scenario costs the classical cascade and the --from run's hrl and "
                        "hrl_options controllers on the six tuning tasks (no learning); writes the JSON file --out "
                        "(default scenario_costs.json) that --list --costs reads")
    p.add_argument("--costs", metavar="FILE",
                   help="calibration file --list reads (default: the shipped data/scenario_costs.json)")
    p.add_argument("--from", dest="from_run", metavar="RUN", help="paper run folder (e.g. logs/paper_s0_...)")
    p.add_argument("--scenario", metavar="NAME",
                   help=f"scenario name: one of --scenarios (the shipped ones: {shipped}; see --list)")
    p.add_argument("--scenarios", metavar="FILE",
                   help="scenarios TOML (default: the packaged f16rl/data/scenarios.toml)")
    p.add_argument("--controller", default="hrl", choices=controllers, metavar="NAME",
                   help=f"the paper run's controller: {names_help(controllers)} (default hrl)")
    p.add_argument("--layers", default="all", type=comma_names(TASKS, ("all",)),
                   help="layers that keep learning: all or a comma list of the controller's layers "
                        f"({','.join(t for t in TASKS if t != 'flat')}; flat for FRL) (default all)")
    p.add_argument("--plant", default="linear", choices=PLANT_NAMES, metavar="PLANT",
                   help=f"plant flown before the change: {names_help(PLANT_NAMES)} (default linear)")
    p.add_argument("--max-samples", type=int, default=None,
                   help="online samples after the change (default 1000000 when the changed aircraft is the linear "
                        "plant, 200000 on JSBSim, e.g. --scenario to-jsbsim)")
    p.add_argument("--fresh-max-samples", type=int, default=None,
                   help="cap of the fresh comparison agent (default: --max-samples; 0 = no fresh agent)")
    p.add_argument("--round-samples", type=int, default=48_000, help="samples per layer turn (default 48000)")
    p.add_argument("--alpha-restart", type=float, default=0.05,
                   help="learning rate the adapting agent's Eq. 9 table restarts at (default 0.05)")
    p.add_argument("--eps-restart", type=float, default=0.02,
                   help="exploration rate the adapting agent's Eq. 9 table restarts at (default 0.02)")
    p.add_argument("--order", default="bottom-up", metavar="ORDER",
                   help="the layers' order online: bottom-up (turns from q_delta_e up, each new layer policy judged "
                        "alone), top-down, or coupled (a round of every layer's turn, each over the new policies "
                        "below it, judged and deployed together) (default bottom-up)")
    p.add_argument("--exploration", default="decay", metavar="RULE",
                   help="how the adapting layers explore: decay (the training's Eq. 9 epsilon per visit, from "
                        "--eps-restart) or vdbe (Tokic 2010's value-difference based exploration: epsilon rises where "
                        "the values move, starting from --eps-restart) (default decay)")
    p.add_argument("--step-size", default="decay", metavar="RULE",
                   help="the adapting layers' learning rate: decay (Eq. 9 per visit, from --alpha-restart) or "
                        "constant (held at --alpha-restart) (default decay)")
    p.add_argument("--seeds", metavar="SEEDS",
                   help="every listed seed of a multi-seed paper run (--from its folder; e.g. 10-19): each seed's "
                        "controller adapts with online seed K as one Dask task, and a report over the seeds gives "
                        "the held-out change with its 95 %% interval (the two-phase study: --scenario to-jsbsim); "
                        "--seed is not used then")
    p.add_argument("--workers", type=int, default=None,
                   help="with --seeds: local Dask worker processes (default: as many as the machine has, at most "
                        "one per seed)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="with --seeds: a running Dask scheduler (tcp://HOST:PORT)")
    p.add_argument("--unsafe", action="store_true",
                   help="deploy every layer's best policy on its own evaluation signals (the rule before the safe "
                        "one: a new layer policy flies only if the whole controller flies the altitude evaluation "
                        "signals at least as well); for comparison")
    p.add_argument("--seed", type=int, default=0, help="seed of the online learning streams")
    p.add_argument("--out", default=None,
                   help="folder of run folders (default logs); with --calibrate the JSON file to write")
    add_json_flag(p, "the summary (summary.json's content) and the paths of the files written (with --list: "
                     "the scenarios and their measured costs)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from f16rl.errors import ConfigError
    from f16rl.experiments.adapt import study as adapt
    from f16rl.experiments.paper.controllers import load_controller, parse_layers
    from f16rl.experiments.adapt import calibration as C
    from f16rl.experiments.adapt.scenarios import Condition, get_scenario, load_scenarios
    from f16rl.plants import Stepping, plant_entry

    check_seed(args.seed, "--seed")  # the one seed rule (f16rl.seeding)
    if args.list:
        scenarios = load_scenarios(args.scenarios)
        costs = _load_costs(C, args.costs)
        if args.json:
            emit_json(args, {"scenarios": [{"name": s.name, "description": s.description,
                                            "cost_pct": C.scenario_cost(s, costs)} for s in scenarios.values()]})
            return 0
        width = max(map(len, scenarios), default=0)
        for s in scenarios.values():
            print(f"{s.name:<{width}}  {s.description}; {C.cost_text(s, costs)}")
        return 0
    if args.calibrate:
        if not args.from_run:
            raise ConfigError("--calibrate needs --from RUN (a paper run with hrl and hrl_options controllers)")
        scenarios = {}
        for name, s in load_scenarios(args.scenarios).items():
            try:
                s.apply(Condition(plant=args.plant))  # e.g. to-jsbsim from jsbsim: not a change there
            except ConfigError as exc:
                print(f"[calibrate] {name}: skipped ({exc})", file=sys.stderr)
                continue
            scenarios[name] = s
        for c in C.CALIBRATION_CONTROLLERS:
            load_controller(Path(args.from_run), c)
        out = Path(args.out or "scenario_costs.json")
        from f16rl.fileio import check_output_path

        check_output_path(out)  # never /dev/null replaced by a file: OSError naming the path, one line
        if out.is_dir() or not out.parent.resolve().is_dir():
            raise ConfigError(f"--out {out}: give a JSON file in an existing folder")
        doc = C.measure_costs(scenarios, Path(args.from_run), args.plant, stream=sys.stderr)
        print(C.write_costs(out, doc))
        return 0
    if not args.from_run or not args.scenario:
        raise ConfigError("give --from RUN and --scenario NAME (or --list)")
    scenario = get_scenario(args.scenario, args.scenarios)
    if args.seeds is not None:
        return _run_seeds(args, scenario)
    if args.workers is not None or args.scheduler is not None:
        raise ConfigError("--workers and --scheduler go with --seeds")
    # the default budget goes by the plant learned on after the change (to-jsbsim: JSBSim)
    in_kernels = plant_entry(scenario.apply(Condition(plant=args.plant)).plant).learns_by is Stepping.KERNEL
    cap = args.max_samples if args.max_samples is not None else (1_000_000 if in_kernels else 200_000)
    from_run = Path(args.from_run)
    if from_run.name in ("", ".", ".."):  # "--from ." inside the run folder: name the folder itself
        from_run = from_run.resolve()
    trained = load_controller(from_run, args.controller)
    settings = adapt.AdaptSettings(strategy=args.controller, plant=args.plant,
                                   layers=parse_layers(args.layers, args.controller), max_samples=cap,
                                   fresh_max_samples=args.fresh_max_samples, round_samples=args.round_samples,
                                   seed=args.seed, alpha_restart=args.alpha_restart,
                                   eps_restart=args.eps_restart, safe=not args.unsafe,
                                   order=args.order, exploration=args.exploration, step_size=args.step_size)
    scenario.apply(Condition(plant=args.plant))  # e.g. to-jsbsim from jsbsim: refuse before any work
    from f16rl.experiments.common.runs import new_run_dir

    # only named here: run_adaptation creates it once everything is validated
    _, out_dir = new_run_dir(f"adapt-{scenario.name}-{args.controller}-{args.plant}", args.seed,
                             Path(args.out or "logs"),
                             create=False)
    print(f"[adapt] run {out_dir.name}: {scenario.name} on {args.controller} from {args.from_run}",
          file=sys.stderr, flush=True)
    s = adapt.run_adaptation(trained, scenario, settings, out_dir, stream=sys.stderr)
    back = "not within the cap" if s.samples_to_recover is None else s.samples_to_recover
    fresh = "not within its cap" if s.fresh_samples_to_target is None else s.fresh_samples_to_target
    print(f"[adapt] before {s.score_before:.2f}, right after {s.score_right_after:.2f}, final "
          f"{s.score_final:.2f}; back within 5 %: {back}; fresh: {fresh}", file=sys.stderr)
    if args.json:
        from f16rl.experiments.adapt.report import REPORT_FILE, SUMMARY_FILE

        emit_json(args, {"run_dir": str(out_dir), "report": str(out_dir / REPORT_FILE),
                         "summary_file": str(out_dir / SUMMARY_FILE), "log": str(out_dir / "run.mcap"),
                         "figures": [str(out_dir / f) for f in s.figures], "summary": s.to_json()})
        return 0
    print(out_dir / "report.md")
    return 0


def _run_seeds(args, scenario) -> int:
    """``--seeds``: the study for every seed of a multi-seed paper run (experiments.adapt.seeds)."""
    from f16rl.errors import ConfigError
    from f16rl.experiments.adapt import seeds as AS
    from f16rl.experiments.adapt import study as adapt
    from f16rl.experiments.adapt.scenarios import Condition
    from f16rl.experiments.common.runs import new_run_dir
    from f16rl.experiments.paper.controllers import load_controller, parse_layers
    from f16rl.experiments.paper.seeds import check_scheduler, dask_client, parse_seeds
    from f16rl.plants import Stepping, plant_entry

    seeds = parse_seeds(args.seeds)
    if args.workers is not None and args.workers < 1:
        raise ConfigError(f"--workers must be >= 1 (got {args.workers})")
    if args.scheduler is not None:
        check_scheduler(args.scheduler)
    multi = Path(args.from_run).resolve()
    folders = AS.seed_folders(multi, seeds)
    for f in folders.values():  # every seed's controller loads before any work
        load_controller(f, args.controller)
    in_kernels = plant_entry(scenario.apply(Condition(plant=args.plant)).plant).learns_by is Stepping.KERNEL
    cap = args.max_samples if args.max_samples is not None else (1_000_000 if in_kernels else 200_000)
    settings = adapt.AdaptSettings(strategy=args.controller, plant=args.plant,
                                   layers=parse_layers(args.layers, args.controller), max_samples=cap,
                                   fresh_max_samples=args.fresh_max_samples, round_samples=args.round_samples,
                                   seed=seeds[0], alpha_restart=args.alpha_restart, eps_restart=args.eps_restart,
                                   safe=not args.unsafe, order=args.order, exploration=args.exploration,
                                   step_size=args.step_size)
    scenario.apply(Condition(plant=args.plant))
    _, out_dir = new_run_dir(f"adapt-seeds-{scenario.name}-{args.controller}-{args.plant}", seeds[0],
                             Path(args.out or "logs"), create=False)
    print(f"[adapt] run {out_dir.name}: {scenario.name} on {args.controller}, seeds {args.seeds} of {multi.name}",
          file=sys.stderr, flush=True)
    out_dir.mkdir(parents=True)  # the first thing written, after every check; before the cluster starts
    with dask_client(args.scheduler, args.workers, len(seeds)) as client:
        doc = AS.run_seeds(multi, seeds, args.controller, args.scenario, args.scenarios, settings, out_dir, client,
                           stream=sys.stderr)
    if args.json:
        emit_json(args, {"run_dir": str(out_dir), "report": str(out_dir / AS.REPORT_FILE),
                         "summary_file": str(out_dir / AS.SEEDS_FILE), "summary": doc})
        return 0
    print(out_dir / AS.REPORT_FILE)
    return 0


def _load_costs(C, path: str | None) -> dict:
    """The calibration document ``--costs`` names (C.load_costs), checked first as a settings
    file is (a regular file of at most 1 MB of UTF-8: never /dev/zero read to the end) and then
    for what ``--list`` reads of it, so that a broken one is one line and exit 2, not a traceback
    (deep nesting, a cost that is not a number)."""
    from f16rl import settings as S
    from f16rl.errors import ConfigError

    what = f"scenario costs {path}"
    if path is not None:
        S.read_text(path, "scenario costs file")
    try:
        doc = C.load_costs(path)
    except ConfigError:
        raise
    except RecursionError:
        raise ConfigError(f"{what}: nests arrays or objects too deep: not a calibration file") from None
    except ValueError as exc:  # not a JSONDecodeError: an integer of more than 4300 digits
        raise ConfigError(f"{what}: not a readable calibration file ({str(exc).split(';')[0]})") from None
    for name, entry in doc.get("scenarios", {}).items():
        cost = entry.get("cost_pct", {}) if isinstance(entry, dict) else {}
        # (a calibration writes what it measured, NaN included: only a cost that is no number is refused)
        if not isinstance(cost, dict) or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                                 for v in cost.values()):
            raise ConfigError(f"{what}: scenario {name!r}: cost_pct: expected a table of controller -> "
                              f"percentage, got {str(cost)[:60]}")
    return doc
