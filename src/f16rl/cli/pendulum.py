"""``f16rl pendulum``: the thesis's inverted-pendulum study (Part II chapter 5)."""

from __future__ import annotations

import argparse
import sys

from f16rl.errors import ConfigError
from f16rl.seeding import check_seed
from f16rl.settings import Int, check_value


def add_parser(sub) -> None:
    p = sub.add_parser("pendulum", help="run the thesis's pendulum study and write logs/<run-id>/report.md",
                       description="Chapter 5 of the thesis on Gymnasium's Pendulum-v1: the PD controller with "
                                   "switch logic, flat Q-learning (Table 5.3's sweep over 15, 10, 6 and 4 torques at "
                                   "400 samples per state-action pair), HRL with the four torques as options and "
                                   "hybrid HRL with the PD balance as a fifth option (Table 5.4, 10000 episodes), "
                                   "five runs each; each run's policy selected on the 200-seed validation set among "
                                   "its evaluated greedy policies and scored on the 200-seed test set, the final "
                                   "greedy policy's test score beside it. Writes a report with both "
                                   "tables beside the thesis's numbers, CSVs, the chapter's figures and an MCAP "
                                   "log of every training and test episode (f16rl replay re-flies any of them).")
    p.add_argument("--seed", type=int, default=0, help="study seed (default 0); every run gets its own named stream")
    p.add_argument("--runs", type=int, default=None, help="runs per learner, 1 to 100 (default 5, --quick 1)")
    p.add_argument("--quick", action="store_true",
                   help="one run per learner and a fifth of the episodes (a smoke test, not the thesis's numbers)")
    p.add_argument("--out", default="logs", help="folder of run folders (default logs)")
    p.add_argument("--config", metavar="FILE",
                   help="a complete pendulum config TOML, e.g. a copy of the packaged f16rl/data/pendulum.toml "
                        "with changed values (default: that file)")
    p.add_argument("--no-log", action="store_true", help="no MCAP log of the episodes (report, CSVs, figures only)")
    p.add_argument("--no-figures", action="store_true", help="no figures")
    p.add_argument("--no-progress", action="store_true", help="no per-run progress lines")
    p.epilog = "Bad input: one line on stderr, exit status 2, nothing written. Ctrl-C stops with exit status 130."
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from f16rl.experiments.pendulum.config import check_plan, config_text, load_config_text
    from f16rl.experiments.pendulum.env import study_sets
    from f16rl.experiments.pendulum.study import plan

    # everything validated before the run folder exists
    source = args.config or "pendulum.toml"
    text = config_text(args.config)
    cfg = load_config_text(text, source)
    if args.runs is not None:
        check_value(Int(1, 100), args.runs, "--runs")
    check_seed(args.seed, "--seed")
    plan(cfg, args.quick, args.runs)
    # the plan this command runs (--quick, --runs) within the study's size limits (config.py)
    check_plan(cfg, source if args.runs is None else f"{source} with --runs {args.runs}", args.quick, args.runs)
    study_sets(cfg)  # the seed sets: pairwise disjoint or ConfigError (checked at load; cached: the study reuses them)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} is a file, not a folder")

    from f16rl.experiments.pendulum import figures, report
    from f16rl.experiments.pendulum.log import PendulumLog
    from f16rl.experiments.pendulum.study import run_study
    from f16rl.experiments.common.runs import new_run_dir

    run_id, run_dir = new_run_dir("pendulum-quick" if args.quick else "pendulum", args.seed, out)
    print(f"[pendulum] run {run_id} in {run_dir}", file=sys.stderr, flush=True)
    meta = {"run_id": run_id, "seed": args.seed, "quick": args.quick, "runs": args.runs}
    log = None if args.no_log else PendulumLog(run_dir / "run.mcap", cfg, meta, text)
    try:
        res = run_study(cfg, args.seed, quick=args.quick, runs=args.runs, logger=log, progress=not args.no_progress)
    except BaseException:
        if log is not None:
            log.close("stopped")
        raise
    if log is not None:
        log.close()
    names = [] if args.no_figures else figures.write_figures(res, run_dir)
    path = report.write_report(res, run_dir, run_id, names, None if log is None else "run.mcap")
    print(path)
    return 0
