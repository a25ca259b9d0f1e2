"""Dask overhead of `f16rl paper --seeds`: the same seeds run one by one in this process and as
tasks on an embedded LocalCluster of 1 and of 2 workers, medians of interleaved repeats.

Run: python benchmarks/bench_dask.py [--seeds 4] [--cap 300000] [--runs 1] [--repeats 2] [--out /tmp/bench_dask]

The work is the same in every mode: per seed an ordinary paper run (HRL and HRL+options, --runs
runs per layer capped at --cap samples, validation on the linear plant, both task sets, MCAP
log, report), then the report over the seeds. One by one: ``prepare_run`` + ``execute`` per seed
in this process, then the aggregate report; Dask: ``prepare_multi`` + ``execute_multi`` (the
same runs as tasks, the aggregate report written from the seed folders). Every process is warm
before the clock starts (one tiny paper run in this process and in every worker: numba's kernels
and the modules loaded), and the clusters are started once, outside the
timing (their start-up is printed on its own).

overhead = t(Dask, 1 worker) / t(one by one) - 1 (target: at most 5 %); speed-up(k workers) =
t(one by one) / t(Dask, k workers). On a machine whose vCPUs share one core (2 vCPUs acting as
one core, as here) 2 workers cannot be faster than one by one: the speed-up shows that limit.
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import time
from pathlib import Path

from f16rl.experiments import paper, seeds
from f16rl.experiments.multiseed_report import write_multi_report


def _warm(out: str) -> int:
    """One tiny paper run (HRL and HRL+options, both task sets, log, report) in this process or a
    worker: numba's kernels, the validation, recording and report modules all loaded."""
    import os

    from f16rl.experiments import paper

    tiny = paper.PaperSettings(runs_per_layer=1, strategies=("hrl", "hrl_options"),
                               max_samples={"hrl": 12_000, "hrl_options": 12_000}, validation_plants=("linear",),
                               validation_tasks=(3,), heldout_tasks=(7,), name="warm")
    paper.execute(paper.prepare_run(Path(out) / f"warm-{os.getpid()}", seed=0, settings=tiny), progress=False,
                  stream=open(os.devnull, "w"))
    return os.getpid()


class _Multi:  # what write_multi_report needs of a multi-seed run
    def __init__(self, run_id: str, run_dir: Path) -> None:
        self.run_id, self.run_dir = run_id, run_dir


def one_by_one(out: Path, seed_list, settings) -> float:
    t0 = time.perf_counter()
    runs = {s: paper.execute(paper.prepare_run(out, seed=s, settings=settings), progress=False) for s in seed_list}
    write_multi_report(_Multi("one-by-one", out), runs)
    return time.perf_counter() - t0


def on_dask(out: Path, seed_list, settings, client) -> float:
    t0 = time.perf_counter()
    multi = seeds.prepare_multi(out, tuple(seed_list), settings=settings)
    seeds.execute_multi(multi, client, progress=False, stream=open("/dev/null", "w"))
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--cap", type=int, default=300_000, help="samples per training run")
    ap.add_argument("--runs", type=int, default=1, help="runs per layer")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--out", default="/tmp/bench_dask")
    a = ap.parse_args()
    settings = paper.PaperSettings(runs_per_layer=a.runs, strategies=("hrl", "hrl_options"),
                                   max_samples={"hrl": a.cap, "hrl_options": a.cap}, validation_plants=("linear",),
                                   name="bench-dask")
    seed_list = list(range(a.seeds))
    out = Path(a.out)
    shutil.rmtree(out, ignore_errors=True)
    _warm(str(out))
    times: dict[str, list[float]] = {"one by one": [], "Dask, 1 worker": [], "Dask, 2 workers": []}
    with seeds.dask_client(None, workers=1) as c1, seeds.dask_client(None, workers=2) as c2:
        for name, c in (("1 worker", c1), ("2 workers", c2)):
            t0 = time.perf_counter()
            pids = set(c.run(_warm, str(out)).values())
            print(f"warm-up of the {name}' cluster: {time.perf_counter() - t0:.1f} s ({len(pids)} processes)")
        for r in range(a.repeats):
            times["one by one"].append(one_by_one(out / f"seq{r}", seed_list, settings))
            times["Dask, 1 worker"].append(on_dask(out / f"dask1_{r}", seed_list, settings, c1))
            times["Dask, 2 workers"].append(on_dask(out / f"dask2_{r}", seed_list, settings, c2))
            print(f"repeat {r}: " + ", ".join(f"{k} {v[-1]:.1f} s" for k, v in times.items()), flush=True)
    t0 = time.perf_counter()
    with seeds.dask_client(None, workers=2):
        started = time.perf_counter() - t0
    print(f"LocalCluster of 2 workers: start + close {started:.2f} s (outside the timings)")
    med = {k: statistics.median(v) for k, v in times.items()}
    base = med["one by one"]
    print(f"\n{a.seeds} seeds (HRL + HRL+options, {a.runs} run(s) per layer, {a.cap} samples per run, linear "
          f"validation, both task sets, MCAP log), medians of {a.repeats} interleaved repeats:")
    for k, v in med.items():
        extra = "" if k == "one by one" else f"  speed-up {base / v:.2f}x"
        print(f"  {k:16s} {v:7.1f} s{extra}")
    print(f"Dask overhead (1 worker against one by one): {(med['Dask, 1 worker'] / base - 1) * 100:+.1f} % "
          "(target: at most 5 %)")


if __name__ == "__main__":  # the clusters' workers are spawned processes: nothing runs on import
    main()
