"""The Python linear plant's step: index-order sums (plants.linear.ordered_step, the same bits on
every CPU) against numpy's BLAS products (the arithmetic of logs before format 3.1), medians of
interleaved repeats of CPU time per step.

Run: python benchmarks/bench_linear_step.py [--steps 20000] [--repeats 7]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from f16rl.plants import make_plant


def per_step_us(plant, u: np.ndarray, n: int) -> float:
    plant.reset()
    t0 = time.process_time()
    for _ in range(n):
        plant.step(u)
    return (time.process_time() - t0) / n * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20_000)
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    ordered, blas = make_plant("linear"), make_plant("linear")
    blas.use_blas_arithmetic()
    u = np.array([0.0, 0.1])
    for p in (ordered, blas):  # warm: numba's cache and numpy's dispatch
        per_step_us(p, u, 1000)
    times = {"ordered": [], "blas": []}
    for _ in range(args.repeats):  # interleaved: load on a shared host moves both alike
        times["ordered"].append(per_step_us(ordered, u, args.steps))
        times["blas"].append(per_step_us(blas, u, args.steps))
    for name, v in times.items():
        print(f"{name:8s} {statistics.median(v):6.2f} us/step (median of {args.repeats})")
    ratios = [a / b for a, b in zip(times["ordered"], times["blas"])]
    print(f"ordered / blas: {statistics.median(ratios):.2f} (median of per-repeat ratios)")


if __name__ == "__main__":
    main()
