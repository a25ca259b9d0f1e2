"""The pendulum study (thesis chapter 5) over study seeds never used to choose anything, on Dask
(issue 21 item 3; the README's pendulum table and docs/results.md section 17).

Run: python examples/pendulum_seeds.py [--seeds 10-19] [--workers 2] [--out logs/pendulum-seeds]

Each seed is one whole ``f16rl pendulum --seed K --no-log`` study (Table 5.3's sweep and Table 5.4's
four methods, five runs each, every run's policy selected on the validation set and scored on the
test set), run as one Dask task; the seeds' run scores go to ``<out>/pendulum_seeds.json`` and the
table, over every run of every seed, with the spread of the seed means, to ``<out>/pendulum_seeds.md``.
The study's settings (validation set, test set, episodes) were fixed on seeds 0-2; seeds 10 on were
not looked at before this script ran them. A seed's numbers are the same here as from
``f16rl pendulum --seed K`` (run_study is deterministic in its seed).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from f16rl.errors import ConfigError
from f16rl.experiments.common.seedstats import seed_stats
from f16rl.experiments.paper.seeds import dask_client, parse_seeds
from f16rl.fileio import write_json_atomic

#: (label, table, learner kind, torques) of each row, Table 5.4 then Table 5.3's sweep
ROWS = [("flat Q-learning, 4 torques", 4, "flat", 4), ("HRL, 4 torque options", 4, "hrl", 4),
        ("hybrid HRL, + PD option", 4, "hybrid", 4)] + [
    (f"Table 5.3: flat, {n} torques", 3, "flat", n) for n in (15, 10, 6, 4)]


def seed_scores(seed: int) -> dict:
    """One seed's whole study: PD's test mean and every run's selected and final test scores."""
    from f16rl.experiments.pendulum import config as C
    from f16rl.experiments.pendulum.study import run_study

    t0 = time.process_time()
    res = run_study(C.load_config(), seed, progress=False)
    out = {"seed": seed, "pd": float(res.pd_returns.mean()), "cpu_s": 0.0}
    for label, table, kind, n in ROWS:
        runs = res.of(table, kind, n)
        out[label] = {"selected": [r.score for r in runs], "final": [r.final_score for r in runs],
                      "plant_steps": [int(r.steps) for r in runs]}
    out["cpu_s"] = time.process_time() - t0
    return out


def interval(values) -> str:
    """mean [95 % t interval] of the seed means (common.seedstats; the seeds are the independent units)."""
    st = seed_stats(values)
    return f"{st.mean:.1f} [{st.ci_low:.1f}, {st.ci_high:.1f}]"


def table(per_seed: list[dict], thesis: dict) -> str:
    seeds = [d["seed"] for d in per_seed]
    lines = [f"Pendulum study, study seeds {seeds[0]}-{seeds[-1]} ({len(seeds)} seeds x 5 runs per learner), "
             "policy selected on the validation set, scored on the test set. Runs: mean +/- std over every run of "
             "every seed; seeds: the mean of each seed's runs, its mean and 95 % t interval over the seeds.", "",
             "| method | thesis | selected: runs | selected: seed means | final: runs (median) | failing final runs |",
             "|---|---:|---:|---:|---:|---:|"]
    pd = [d["pd"] for d in per_seed]
    lines.append(f"| PD with switch logic | {thesis.get('pd', '')} | {np.mean(pd):.1f} (deterministic) | - | - | - |")
    for label, *_ in ROWS:
        sel = np.concatenate([d[label]["selected"] for d in per_seed])
        fin = np.concatenate([d[label]["final"] for d in per_seed])
        means = [np.mean(d[label]["selected"]) for d in per_seed]
        # a failing policy: one whose test mean is below PD's by more than 100 (it lets the pendulum fall)
        failing = int(np.sum(fin < np.mean(pd) - 100.0))
        lines.append(f"| {label} | {thesis.get(label, '')} | {sel.mean():.1f} +/- {sel.std(ddof=1):.1f} | "
                     f"{interval(means)} | {fin.mean():.1f} +/- {fin.std(ddof=1):.1f} ({np.median(fin):.1f}) | "
                     f"{failing} of {len(fin)} |")
    cpu = sum(d["cpu_s"] for d in per_seed)
    lines += ["", f"CPU: {cpu:.0f} s over the seeds ({cpu / len(seeds):.0f} s per seed's study)."]
    return "\n".join(lines) + "\n"


def thesis_numbers() -> dict:
    from f16rl.experiments.pendulum import config as C

    cfg = C.load_config()
    out = {}
    t4 = {m: (mean, std) for m, _, mean, std in cfg.thesis_table54}
    t3 = {n: (mean, std) for n, _, mean, std in cfg.thesis_table53}
    out["pd"] = f"{t4['pd'][0]:g} +/- {t4['pd'][1]:g}"
    for label, table_, kind, n in ROWS:
        row = t4.get(kind) if table_ == 4 else t3.get(n)
        if row is not None:
            out[label] = f"{row[0]:g} +/- {row[1]:g}"
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", default="10-19", help="study seeds, e.g. 10-19 or 10,12 (default 10-19)")
    ap.add_argument("--workers", type=int, default=2, help="local Dask worker processes (default 2)")
    ap.add_argument("--scheduler", default=None, help="a running Dask scheduler's address instead")
    ap.add_argument("--out", default="logs/pendulum-seeds", help="folder of the JSON and the table")
    a = ap.parse_args(argv)
    try:
        seeds = parse_seeds(a.seeds)
        if a.workers < 1:
            raise ConfigError(f"--workers must be >= 1 (got {a.workers})")
    except ConfigError as e:
        print(f"pendulum_seeds: {e}", file=sys.stderr)
        return 2
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    with dask_client(a.scheduler, a.workers, len(seeds)) as client:
        print(f"[pendulum-seeds] {len(seeds)} seeds on {client.f16rl_engine}", file=sys.stderr, flush=True)
        futures = client.map(seed_scores, seeds, pure=False)
        per_seed = []
        for f in futures:
            per_seed.append(f.result())
            print(f"[pendulum-seeds] seed {per_seed[-1]['seed']} done ({per_seed[-1]['cpu_s']:.0f} s CPU, "
                  f"{time.perf_counter() - t0:.0f} s so far)", file=sys.stderr, flush=True)
    write_json_atomic(out / "pendulum_seeds.json", {"seeds": list(seeds), "per_seed": per_seed})
    text = table(per_seed, thesis_numbers())
    (out / "pendulum_seeds.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
