"""Training on the JSBSim plant beside JSBSim's raw ``fdm.run()`` rate, measured in one run.

For every layer (q_delta_e, gamma_q, h_gamma; flat frl25 / frl97711; HRL+options), in
interleaved repeats: a block of raw ``fdm.run()`` on the plant's own FGFDMExec, one training
episode with the compiled agent (:mod:`f16rl.learning.stepped`), a raw block, one episode
with the plain-Python reference (:mod:`f16rl.learning.plain_loop`), a raw block. Each ratio
is taken within its repeat against the mean of the raw blocks beside it (the host's speed
drifts), and the medians are printed (rates: medians too). Rates are plant steps
per CPU second (``time.process_time``: the host is shared). An options "sample" is one
completed option, so the ratio to raw is taken on plant steps for every strategy.

Each episode starts with the plant's reset, a JSBSim re-trim (a few ms, bitwise the same
start every time): the rate "with reset" is what training gets; "without" is the step
loop alone (the reset timed apart), the part the agent side decides.

Target (issue 13): training keeps >= 80 % of the raw rate, every layer.

    python benchmarks/bench_jsbsim_training.py [--repeats 5] [--raw-steps 4000]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from f16rl.learning import stepped
from f16rl.learning.config import default_config
from f16rl.learning.plain_loop import PlantStepper, make_agent, run_episode
from f16rl.learning.problem import build_problem
from f16rl.model.trimfile import load_trim
from f16rl.plants import make_plant

CASES = [("q_delta_e", "hrl"), ("gamma_q", "hrl"), ("h_gamma", "hrl"), ("flat", "frl25"), ("flat", "frl97711"),
         ("q_delta_e", "hrl_options"), ("gamma_q", "hrl_options"), ("h_gamma", "hrl_options")]
#: lower levels that fly (reversed for q_delta_e: positive elevator pitches down)
LOWER = {"q_delta_e": np.arange(25)[::-1].copy(), "gamma_q": np.arange(25)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--raw-steps", type=int, default=4000)
    args = ap.parse_args()
    trim = load_trim()
    cfg = default_config()
    plant = make_plant("jsbsim", trim=trim)
    fdm = plant.session.fdm
    stepper = PlantStepper(plant)
    print(f"{args.repeats} interleaved repeats, medians, plant steps per CPU second")
    print(f"{'task':10s} {'strategy':12s} {'raw run()':>10s} {'compiled':>10s} {'ratio':>6s} {'w/o reset':>10s}"
          f" {'plain':>10s} {'ratio':>6s} {'samples/s':>10s}")
    for task, strat in CASES:
        p = build_problem(cfg, task, strat, trim.linear_model,
                          {k: v for k, v in LOWER.items() if task != "flat" and k != task})
        fast, ref = stepped.SteppedAgent(p), make_agent(p)
        stepped.run_episode(p, fast, p.episode_inputs(0, 0), plant)  # compile / load the cache
        raw, comp, comp_loop, plain, samples = [], [], [], [], []
        r_comp, r_loop, r_plain = [], [], []

        def raw_rate() -> float:
            plant.reset()
            t0 = time.process_time()
            for _ in range(args.raw_steps):
                fdm.run()
            return args.raw_steps / (time.process_time() - t0)

        for rep in range(args.repeats):
            # raw blocks right before and after each training episode: the ratios are taken per
            # repeat against their mean (the host's speed drifts within a repeat), then medians
            raw0 = raw_rate()
            inp = p.episode_inputs(1, rep)
            t0 = time.process_time()
            plant.reset()
            t_reset = time.process_time() - t0
            t0 = time.process_time()
            n, _, ns, _ = stepped.run_episode(p, fast, inp, plant)  # resets again inside
            dt = time.process_time() - t0
            raw1 = raw_rate()
            t0 = time.process_time()
            n_p, _, _, _ = run_episode(p, ref, inp, plant=stepper)
            dt_p = time.process_time() - t0
            raw2 = raw_rate()
            raw.append(raw1)
            comp.append(n / dt)
            comp_loop.append(n / max(dt - t_reset, 1e-9))
            samples.append(ns / dt)
            plain.append(n_p / dt_p)
            r_comp.append(comp[-1] / (0.5 * (raw0 + raw1)))
            r_loop.append(comp_loop[-1] / (0.5 * (raw0 + raw1)))
            r_plain.append(plain[-1] / (0.5 * (raw1 + raw2)))
        r, c, pl, sm = (statistics.median(v) for v in (raw, comp, plain, samples))
        rc, rl, rp = (100 * statistics.median(v) for v in (r_comp, r_loop, r_plain))
        print(f"{task:10s} {strat:12s} {r:10,.0f} {c:10,.0f} {rc:5.1f}% {rl:9.1f}%"
              f" {pl:10,.0f} {rp:5.1f}% {sm:10,.0f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
