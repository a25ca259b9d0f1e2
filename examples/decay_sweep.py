"""The decay-rate sweep of docs/results.md, "Robustness of the ranking" (issue 21 item 6): HRL and
HRL+options by the thesis protocol with lambda_alpha, then lambda_epsilon, of every one of their
layers at x0.5 and x2 (one at a time), validated on the linear plant; then HRL against HRL+options
on the held-out tasks per variant beside the default.

Run: python examples/decay_sweep.py [--seeds 10-14] [--out logs/sweep] [--workers 2] [--default DIR]
(``--default``: a multi-seed run folder of the default settings with the same seeds, e.g. the
ten-seed run of the README's results; without it the default row is left out). Each variant is an
ordinary ``f16rl paper --seeds`` run in ``--out/<variant>/`` (resumable: run the script again).
"""

from __future__ import annotations

import argparse
import csv
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
from scipy import stats

from f16rl.experiments.common.seedstats import seed_stats
from f16rl.experiments.paper.seeds import parse_seeds
from f16rl.settings import package_text

VARIANTS = [(key, factor) for key in ("lambda_alpha", "lambda_epsilon") for factor in (0.5, 2.0)]


def variant_config(key: str, factor: float) -> str:
    """The packaged learning config with ``key`` of every HRL and HRL+options layer times ``factor``."""
    out, section = [], ""
    for line in package_text("data/learning_default.toml").splitlines():
        m = re.match(r"^\[(.*)\]", line)
        if m:
            section = m.group(1)
        m = re.match(rf"^{key} = ([0-9.e-]+)(.*)$", line)
        if m and section.startswith(("agents.hrl.", "agents.hrl_options.")):
            line = f"{key} = {float(m.group(1)) * factor:g}{m.group(2)}  # decay sweep: x{factor:g}"
        out.append(line)
    return "\n".join(out) + "\n"


def sweep_settings() -> str:
    """The thesis protocol's settings (paper_full.toml) for HRL and HRL+options, linear validation."""
    text = package_text("data/paper_full.toml")
    text = re.sub(r"(?m)^strategies = .*$", 'strategies = ["hrl", "hrl_options"]', text)
    text = re.sub(r"(?m)^validation_plants = .*$", 'validation_plants = ["linear"]', text)
    return re.sub(r"(?m)^thesis_stop = .*$", "thesis_stop = []", text)


def heldout_errors(run_dir: Path) -> dict[str, dict[int, float]]:
    """strategy -> seed -> the held-out error on the linear plant, from a multi-seed run's table9_sets.csv."""
    out: dict[str, dict[int, float]] = {}
    for r in csv.DictReader(open(run_dir / "table9_sets.csv")):
        if r["stat"] == "value" and r["task_set"] == "heldout" and r["plant"] == "linear":
            out.setdefault(r["strategy"], {})[int(r["seed"])] = float(r["error"])
    return out


def row(name: str, errors: dict, seeds: set[int]) -> str:
    both = sorted(set(errors["HRL"]) & set(errors["HRL+options"]) & seeds)
    a = np.array([errors["HRL"][s] for s in both])
    b = np.array([errors["HRL+options"][s] for s in both])
    d = b - a
    p = stats.ttest_rel(b, a).pvalue
    st = seed_stats(d)
    lo, hi = st.ci_low, st.ci_high
    order = "HRL+options ahead" if p < 0.05 and d.mean() > 0 else "HRL ahead" if p < 0.05 else "not separated"
    return (f"| {name} | {a.mean():.1f} +- {a.std(ddof=1):.1f} | {b.mean():.1f} +- {b.std(ddof=1):.1f} | "
            f"{d.mean():+.1f} [{lo:+.1f}, {hi:+.1f}] | {p:.2g} | {order} (n = {len(both)}) |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="10-14")
    ap.add_argument("--out", default="logs/sweep")
    ap.add_argument("--workers", default="2")
    ap.add_argument("--default", type=Path, help="a multi-seed run of the default settings on the same seeds")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "sweep.toml").write_text(sweep_settings())
    seeds = set(parse_seeds(args.seeds))
    rows = [row("default (Table 5)", heldout_errors(args.default), seeds)] if args.default else []
    for key, factor in VARIANTS:
        name = f"{key}_x{factor:g}"
        cfg = out / f"{name}.toml"
        cfg.write_text(variant_config(key, factor))
        folder = out / name
        done = sorted(folder.glob("*/table9_sets.csv"))
        if not done:
            cmd = ["f16rl", "paper", "--seeds", args.seeds, "--settings", str(out / "sweep.toml"), "--config",
                   str(cfg), "--workers", args.workers, "--out", str(folder)]
            runs = sorted(p for p in folder.glob("*") if p.is_dir()) if folder.exists() else []
            if runs:  # an interrupted sweep: finish the variant's multi-seed run
                cmd = ["f16rl", "paper", "--resume", runs[-1].name, "--out", str(folder), "--workers", args.workers]
            print(" ".join(cmd), flush=True)
            if subprocess.run(cmd).returncode != 0:
                sys.exit(f"the variant {name} did not finish")
            done = sorted(folder.glob("*/table9_sets.csv"))
        rows.append(row(f"{key} x{factor:g}", heldout_errors(done[-1].parent), seeds))
    print("| variant | HRL | HRL+options | options - HRL [95 % CI] | paired t-test p | order |")
    print("|---|---:|---:|---:|---:|---|")
    print("\n".join(rows))


if __name__ == "__main__":
    main()
