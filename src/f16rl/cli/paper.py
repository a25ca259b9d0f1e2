"""``f16rl paper``: the thesis' experiment (FRL, HRL, HRL+options; validation on both plants)."""

from __future__ import annotations

import argparse
import sys


def add_parser(sub) -> None:
    p = sub.add_parser("paper", help="run the paper's experiment and write logs/<run-id>/report.md",
                       description="Train FRL25, FRL97711, HRL and HRL+options (five runs per layer, bottom-up, "
                                   "each layer on the best run below), fly the six altitude validation tasks on "
                                   "the linear and the JSBSim plant, and write a report with Tables 6-9 beside "
                                   "the paper's numbers, figures and the MCAP log of every episode.")
    p.add_argument("--plant", default="linear", help="training plant (default linear; the only one trainable)")
    p.add_argument("--seed", type=int, default=0, help="run seed; every stage gets its own named stream")
    p.add_argument("--runs", type=int, default=None, help="runs per HRL layer (default 5, --quick 2)")
    p.add_argument("--quick", action="store_true", help="HRL and HRL+options only, fewer runs, lower caps")
    p.add_argument("--out", default="logs", help="folder of run folders (default logs)")
    p.add_argument("--resume", metavar="RUN_ID", help="finish an interrupted run (its settings are reused)")
    p.add_argument("--config", metavar="FILE", help="a complete learning config TOML, e.g. a copy of src/f16rl/data/learning_default.toml with changed values (default: that file, the paper's Tables 4-5)")
    p.add_argument("--no-jsbsim", action="store_true", help="validate on the linear plant only")
    p.add_argument("--no-progress", action="store_true", help="no progress bars (summary lines stay)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from f16rl.errors import ConfigError
    from f16rl.experiments import paper
    from f16rl.learning.config import load_config

    if args.resume:
        r = paper.prepare_run(args.out, resume=args.resume)
    else:
        settings = paper.load_settings(quick=args.quick)
        if args.runs is not None:
            if args.runs < 1:
                raise ConfigError(f"--runs must be >= 1 (got {args.runs})")
            settings = replace(settings, runs_per_layer=args.runs)
        config = load_config(args.config) if args.config else None
        r = paper.prepare_run(args.out, seed=args.seed, plant=args.plant, settings=settings, config=config,
                              no_jsbsim=args.no_jsbsim)
    print(f"[paper] run {r.run_id} in {r.run_dir}", file=sys.stderr, flush=True)
    try:
        paper.execute(r, progress=not args.no_progress)
    except KeyboardInterrupt:
        print(f"f16rl paper: interrupted; finished stages are kept in {r.run_dir}/stages and finished episodes "
              f"in its MCAP log. Resume with: f16rl paper --out {args.out} --resume {r.run_id}", file=sys.stderr)
        return 130
    print(r.run_dir / "report.md")
    return 0
