"""Dask overhead of `f16rl paper --seeds`: the same seeds run one by one in this process and as
tasks on an embedded LocalCluster of 1 and of 2 workers, medians of interleaved repeats.

Run: python benchmarks/bench_dask.py [--seeds 2] [--cap 300000] [--runs 1] [--repeats 5] [--split seeds|stages]
[--quick-protocol]
[--out /tmp/bench_dask]

The work is the same in every mode: per seed an ordinary paper run (HRL and HRL+options, --runs
runs per layer capped at --cap samples, validation on the linear plant, both task sets, MCAP
log, report), then the report over the seeds. One by one: ``prepare_run`` + ``execute`` per seed
in a plain spawned process (no Dask threads in it, as ``f16rl paper --seed K``), then the
aggregate report; Dask: ``prepare_multi`` + ``execute_multi`` (the
same runs as tasks, the aggregate report written from the seed folders). Every process is warm
before the clock starts (one tiny paper run in the plain process and in every worker: numba's
kernels and the modules loaded), and the clusters are started once, outside the
timing (their start-up is printed on its own).

overhead = t(Dask, 1 worker) / t(one by one) - 1 (target: at most 5 %), in wall time and in CPU
time (this process, which hosts the clusters' schedulers, plus every worker process and the
plain process: the CPU
time is the robust figure on a host shared with other jobs, whose load moves wall times by tens
of %); speed-up(k workers) = t(one by one) / t(Dask, k workers); ratios are medians of the
per-repeat ratios (each repeat runs the three modes back to back). On a machine whose vCPUs
share one core (2 vCPUs acting as one core, as here) 2 workers cannot be faster than one by one
on an idle host: the speed-up shows that limit (on a busy host a second process can win a larger
share of the machine from the other jobs, a speed-up that is not parallelism).
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import shutil
import statistics
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from f16rl.experiments.paper import protocol as paper

from f16rl.experiments.paper import seeds
from f16rl.experiments.paper.multiseed_report import write_multi_report


def _warm(out: str) -> int:
    """One tiny paper run (HRL and HRL+options, both task sets, log, report) in this process or a
    worker: numba's kernels, the validation, recording and report modules all loaded."""
    import os

    from f16rl.experiments.paper import protocol as paper

    tiny = paper.PaperSettings(runs_per_layer=1, strategies=("hrl", "hrl_options"),
                               max_samples={"hrl": 12_000, "hrl_options": 12_000}, validation_plants=("linear",),
                               validation_tasks=(3,), heldout_tasks=(7,), name="warm")
    paper.execute(paper.prepare_run(Path(out) / f"warm-{os.getpid()}", seed=0, settings=tiny), progress=False,
                  stream=open(os.devnull, "w"))
    return os.getpid()


class _Multi:  # what write_multi_report needs of a multi-seed run
    def __init__(self, run_id: str, run_dir: Path) -> None:
        self.run_id, self.run_dir = run_id, run_dir


def _cpu_s() -> float:
    """User + system CPU time of this process (all its threads), s."""
    t = os.times()
    return t.user + t.system


def _cpu_of(clients) -> float:
    """CPU time of this process (with the clusters' schedulers) and of every worker process."""
    return _cpu_s() + sum(sum(c.run(_cpu_s).values()) for c in clients)


def one_by_one(out: Path, seed_list, settings) -> tuple[float, float]:
    """The seeds one after the other in a plain process (no Dask threads in it): wall, CPU s."""
    t0, c0 = time.perf_counter(), _cpu_s()
    with open(os.devnull, "w") as devnull:
        runs = {s: paper.execute(paper.prepare_run(out, seed=s, settings=settings), progress=False, stream=devnull)
                for s in seed_list}
    write_multi_report(_Multi("one-by-one", out), runs)
    return time.perf_counter() - t0, _cpu_s() - c0


def on_dask(out: Path, seed_list, settings, client, split: str) -> float:
    t0 = time.perf_counter()
    multi = seeds.prepare_multi(out, tuple(seed_list), settings=settings)
    with open(os.devnull, "w") as devnull:
        seeds.execute_multi(multi, client, split=split, progress=False, stream=devnull)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--cap", type=int, default=300_000, help="samples per training run")
    ap.add_argument("--runs", type=int, default=1, help="runs per layer")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--split", choices=seeds.SPLITS, default="seeds", help="what one Dask task is")
    ap.add_argument("--out", default="/tmp/bench_dask")
    ap.add_argument("--quick-protocol", action="store_true",
                    help="each seed the whole `f16rl paper --quick` (about 35 s of CPU: its four strategies, "
                         "both plants' validation, every figure and log) instead of the small HRL workload")
    a = ap.parse_args()
    settings = paper.PaperSettings(runs_per_layer=a.runs, strategies=("hrl", "hrl_options"),
                                   max_samples={"hrl": a.cap, "hrl_options": a.cap}, validation_plants=("linear",),
                                   name="bench-dask")
    if a.quick_protocol:
        settings = paper.load_settings(quick=True)
    seed_list = list(range(a.seeds))
    out = Path(a.out)
    shutil.rmtree(out, ignore_errors=True)
    # one by one: in a plain spawned process (as `f16rl paper --seed K` runs), warm like the workers
    plain = ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn"))
    plain.submit(_warm, str(out)).result()
    modes = ("one by one", "Dask, 1 worker", "Dask, 2 workers")
    wall: dict[str, list[float]] = {m: [] for m in modes}
    cpu: dict[str, list[float]] = {m: [] for m in modes}
    with seeds.dask_client(None, workers=1) as c1, seeds.dask_client(None, workers=2) as c2:
        for name, c in (("1 worker", c1), ("2 workers", c2)):
            t0 = time.perf_counter()
            pids = set(c.run(_warm, str(out)).values())
            print(f"warm-up of the {name}' cluster: {time.perf_counter() - t0:.1f} s ({len(pids)} processes)")
        for r in range(a.repeats):
            for m in modes:
                c0 = _cpu_of((c1, c2))
                if m == "one by one":
                    t, extra = plain.submit(one_by_one, out / f"seq{r}", seed_list, settings).result()
                else:
                    c = c1 if m == "Dask, 1 worker" else c2
                    t, extra = on_dask(out / f"{m[-9:].strip().replace(' ', '')}_{r}", seed_list, settings, c,
                                       a.split), 0.0
                wall[m].append(t)
                cpu[m].append(_cpu_of((c1, c2)) - c0 + extra)
            print(f"repeat {r}: " + ", ".join(f"{m} {wall[m][-1]:.1f} s ({cpu[m][-1]:.1f} s CPU)" for m in modes),
                  flush=True)
    plain.shutdown()
    t0 = time.perf_counter()
    with seeds.dask_client(None, workers=2):
        started = time.perf_counter() - t0
    print(f"LocalCluster of 2 workers: start + close {started:.2f} s (outside the timings)")

    def paired(num: str, den: str, of: dict) -> float:  # median of the per-repeat ratios
        return statistics.median(x / y for x, y in zip(of[num], of[den]))

    work = ("the quick protocol (`f16rl paper --quick`)" if a.quick_protocol else
            f"HRL + HRL+options, {a.runs} run(s) per layer, {a.cap} samples per run, linear validation, both task sets")
    print(f"\n{a.seeds} seeds ({work}, MCAP log; one Dask task per {a.split[:-1]}), {a.repeats} interleaved "
          "repeats, medians (ratios: medians of the per-repeat ratios):")
    for m in modes:
        w = paired(m, modes[0], wall)
        extra = "" if m == modes[0] else f"  wall ratio {w:.3f}, CPU ratio {paired(m, modes[0], cpu):.3f}, " \
                                         f"speed-up {1 / w:.2f}x"
        print(f"  {m:16s} {statistics.median(wall[m]):7.1f} s wall {statistics.median(cpu[m]):7.1f} s CPU{extra}")
    print(f"Dask overhead (1 worker against one by one): wall {(paired(modes[1], modes[0], wall) - 1) * 100:+.1f} %, "
          f"CPU {(paired(modes[1], modes[0], cpu) - 1) * 100:+.1f} % (target: at most 5 %)")


if __name__ == "__main__":  # the clusters' workers are spawned processes: nothing runs on import
    main()
