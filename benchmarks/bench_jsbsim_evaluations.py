"""Training on JSBSim with the protocol's evaluations: PlantEvaluator flying a signal again
only where the policy changed on states its last flight read (the default) against flying
all four signals for every changed policy, interleaved repeats in one process, same seeds.

A training run of the upper layers on JSBSim spends most of its plant steps in evaluations
(every 12 000 samples four signals of 10x the time-scale: 4 x 10 360 steps for gamma-q,
4 x 19 140 for h-gamma). The two modes must give the same run bit for bit (checked).

    python benchmarks/bench_jsbsim_evaluations.py [--samples 120000] [--repeats 3] [--cases h_gamma/hrl,...]

Prints per layer: median wall and CPU seconds per run in each mode, the ratio (old / new),
and the signals flown in each.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from f16rl.learning import learner as L
from f16rl.learning.config import default_config
from f16rl.learning.trainer import train
from f16rl.model.trimfile import load_trim

LOWER = {"q_delta_e": np.arange(25)[::-1].copy(), "gamma_q": np.arange(25)}
CASES = (("gamma_q", "hrl"), ("h_gamma", "hrl"), ("gamma_q", "hrl_options"))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=120_000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--cases", default=",".join(f"{t}/{s}" for t, s in CASES), help="layer/strategy,...")
    a = ap.parse_args()
    cases = [tuple(c.split("/")) for c in a.cases.split(",")]
    cfg, model = default_config(), load_trim().linear_model
    flights: dict[bool, int] = {}
    made = L.PlantEvaluator.__init__

    def counting(self, *args, **kw):  # every evaluator made, to count its flights
        made(self, *args, **kw)
        evaluators.append(self)

    L.PlantEvaluator.__init__ = counting
    print(f"{a.samples} samples per run, {a.repeats} interleaved repeats (medians)")
    print(f"{'layer/strategy':<22}{'all s':>8}{'cpu':>8}{'reuse s':>9}{'cpu':>8}{'ratio':>7}{'flights all':>12}"
          f"{'reuse':>7}")
    for task, strategy in cases:
        lower = {k: v for k, v in LOWER.items() if k != task and (task != "gamma_q" or k == "q_delta_e")}
        times = {True: [], False: []}
        results = {}
        for r in range(a.repeats):
            for reuse in (False, True):
                L.PlantEvaluator.reuse_flights = reuse
                evaluators: list = []
                t0, c0 = time.perf_counter(), time.process_time()
                res = train(task, strategy, cfg, seed=r, plant="jsbsim", model=model, lower_policies=lower,
                            max_samples=a.samples)
                times[reuse].append((time.perf_counter() - t0, time.process_time() - c0))
                flights[reuse] = sum(e.flights for e in evaluators)
                results[reuse] = res
            x, y = results[False], results[True]
            assert [p.score for p in x.curve] == [p.score for p in y.curve] and np.array_equal(x.final_q, y.final_q)
        med = {k: (statistics.median(t for t, _ in v), statistics.median(c for _, c in v)) for k, v in times.items()}
        print(f"{task + '/' + strategy:<22}{med[False][0]:>8.1f}{med[False][1]:>8.1f}{med[True][0]:>9.1f}"
              f"{med[True][1]:>8.1f}{med[False][1] / med[True][1]:>7.2f}{flights[False]:>12}{flights[True]:>7}")
    L.PlantEvaluator.reuse_flights = True


if __name__ == "__main__":
    main()
