"""Training speed on the linear plant: samples/s of the compiled episode kernel for each
layer and the flat agent, beside the plain-Python reference, interleaved, medians; the
same with the trainer's evaluations (one evaluation of the greedy policy on the four
signals per 12000 samples: "with eval" from a fresh evaluator, "learn loop" = Learner.learn
with its own evaluator); and one layer trained on the JSBSim plant. Rates are per CPU
second (time.process_time): the host is shared, and wall-clock rates swing with the other
jobs on it.

Measured here (--repeats 3; 10 runs alternating main's c4dde4b and this version, medians
of the runs, x = median of the per-pair ratios; the other vCPU was busy during most runs,
a quiet host gives up to 1.4x these rates; M samples per CPU second):
                  kernel                with eval             learn loop
  q_delta_e hrl   7.50 -> 15.90  1.93x  5.11 ->  8.68  1.75x  4.95 -> 10.54  1.98x
  gamma_q   hrl   6.76 -> 11.85  1.65x  2.04 ->  4.41  2.20x  2.23 ->  7.36  3.17x
  h_gamma   hrl   6.09 -> 13.76  1.94x  1.17 ->  2.88  2.50x  1.28 ->  2.60  1.95x
  flat frl25      6.74 -> 11.21  1.61x  0.99 ->  1.82  1.67x  1.00 ->  1.88  1.84x
  flat frl97711   8.74 -> 17.04  1.66x  3.60 ->  7.82  2.09x  2.53 ->  5.21  2.00x
  q_delta_e opt.  2.63 ->  5.13  1.99x  2.33 ->  4.54  2.06x  2.54 ->  4.69  1.87x
  h_gamma opt.    0.36 ->  0.70  1.94x  0.29 ->  0.55  1.93x  0.43 ->  0.81  1.89x
  plain-Python reference 70-95 k (unchanged), 140-190x below the kernel now;
  jsbsim q_delta_e ~38 k samples/s (unchanged: the plain loop around JSBSim)
What bought it (q_delta_e hrl against a bit-identical C version of its loop, the
kernel-limit tool, numba / C in one run: 0.39 before, 0.73 after): no array-taking
numba-inlined helpers in the hot loops (their arrays were reference-counted at every call),
the argmax checked from the state's last argmax, one trace slot per state, the next plant
step summed over Phi's columns before the step's branches, each bin checked from last step's
bin, options and classical loops as compile-time markers, flat unsigned table indices; the
per-option SMDP update written out (HRL+options 2x); evaluations flown by the same rules,
the four signals in one call, a signal flown again only if the policy changed in a state it
read. Earlier (commit 6eb988a -> 2x): the Q(lambda) update written out in the episode loop,
pow-free Eq. 9 tables, the in-kernel random stream, batches of episodes between evaluations.

Again 2026-12-15 after merging main (main 9ceefae, which already holds part of the above, then
this branch, one run each, --repeats 3, load average ~12 on the 2 vCPUs: kernel rates swung
12-21 M between identical runs, so only the evaluation columns say something; M samples/s):
                  kernel         with eval      learn loop
  q_delta_e hrl   13.5 / 13.0    7.29 / 8.61    7.56 / 8.48
  gamma_q   hrl   11.3 / 10.1    2.22 / 3.58    2.72 / 4.16
  h_gamma   hrl   10.2 /  9.9    1.32 / 2.06    1.30 / 1.96
  flat frl25      11.1 / 10.2    0.72 / 1.77    1.09 / 1.46
  flat frl97711   19.0 / 13.1    4.08 / 6.04    2.64 / 4.40
  q_delta_e opt.   2.73 / 4.66   2.36 / 3.80    2.57 / 4.13
  h_gamma opt.     0.57 / 0.63   0.40 / 0.49    0.46 / 0.75
Evaluation still costs more than training above q_delta_e, by the protocol: one evaluation
flies 36 k steps for gamma_q (3x the 12000 trained between evaluations), 67 k for h_gamma and
71 k for the flat agent (5.6-5.9x), each at about a training step's cost.
Measured and left: re-flying a signal from the first step that read a changed state (a
flight's prefix before it is the same) would save 2-16 % of the evaluation steps (first 60
evaluations of h_gamma, gamma_q, frl25; 10 % late in an frl25 run).

Run: /work/venv/bin/python benchmarks/bench_training.py [--repeats 5] [--no-jsbsim]
Uses the committed trim's linear model when available, else a stable stand-in.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from f16rl.learning import kernels as K
from f16rl.learning.config import default_config
from f16rl.learning.learner import Learner
from f16rl.learning.plain_loop import make_agent, run_episode
from f16rl.learning.problem import build_problem
from f16rl.learning.trainer import evaluate_policy, greedy_policy
from f16rl.model.trimfile import load_trim

#: an evaluation interval and cap the timed batches never reach
NEVER = 1 << 62
#: samples of one timed Learner.learn call (20 evaluations)
LEARN_SAMPLES = 240_000


def _kernel_run(learner: Learner, n_episodes: int, logged: bool = False) -> float:
    """Samples/s of n_episodes in one kernel call (the trainer's loop between evaluations);
    ``logged``: in calls of the logger's batch size, every episode kept."""
    t0 = time.process_time()
    ns = done = 0
    while done < n_episodes:
        res, _ = learner.run_batch(0, 0, NEVER, NEVER, logged=logged, max_episodes=n_episodes - done)
        ns += res.samples
        done += res.episodes
    return ns / (time.process_time() - t0)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--no-jsbsim", action="store_true", help="skip the JSBSim row")
    args = ap.parse_args()
    model, src = load_trim().linear_model, "trim file"
    cfg = default_config()
    lower = {"q_delta_e": np.arange(25)[::-1].copy(), "gamma_q": np.arange(25)}
    cases = [("q_delta_e", "hrl"), ("gamma_q", "hrl"), ("h_gamma", "hrl"), ("flat", "frl25"),
             ("flat", "frl97711"), ("q_delta_e", "hrl_options"), ("h_gamma", "hrl_options")]
    print(f"model: {src}; {args.repeats} interleaved repeats, medians")
    print(f"{'task':10s} {'strategy':12s} {'kernel samples/s':>17s} {'logged':>12s} {'python samples/s':>17s}"
          f" {'ratio':>7s} {'with eval':>12s} {'learn loop':>12s}")
    for task, strat in cases:
        p = build_problem(cfg, task, strat, model, {k: v for k, v in lower.items()
                                                    if task != "flat" and k != task})
        n_ep = max(1, 400_000 // p.n_steps)
        learner = Learner(p, 0)
        _kernel_run(learner, 1)  # compile / load cache, and warm the tables
        _kernel_run(learner, 1, logged=True)
        agent = make_agent(p)
        kern, logged, py = [], [], []
        for rep in range(args.repeats):
            kern.append(_kernel_run(learner, n_ep))
            logged.append(_kernel_run(learner, n_ep, logged=True))
            t0 = time.process_time()
            _, _, ns, _ = run_episode(p, agent, p.episode_inputs(1, rep))
            py.append(ns / (time.process_time() - t0))
        # the whole loop with one evaluation per 12000 samples (what the trainer does)
        t_eval = []
        for _ in range(3):
            t0 = time.process_time()
            evaluate_policy(p, greedy_policy(learner.q))
            t_eval.append(time.process_time() - t0)
        # the trainer's loop itself: Learner.learn, an evaluation (Eq. 10 on the four signals,
        # the learner's own evaluator) every 12000 samples
        learn = []
        for _ in range(args.repeats):
            t0 = time.process_time()
            run = learner.learn(LEARN_SAMPLES, 12000)
            learn.append(run.samples / (time.process_time() - t0))
        k_med, p_med = statistics.median(kern), statistics.median(py)
        with_eval = 12000 / (12000 / k_med + statistics.median(t_eval))
        print(f"{task:10s} {strat:12s} {k_med:17,.0f} {statistics.median(logged):12,.0f} {p_med:17,.0f}"
              f" {k_med / p_med:6.0f}x {with_eval:12,.0f} {statistics.median(learn):12,.0f}")
    if not args.no_jsbsim:
        bench_jsbsim(cfg, args.repeats)


def bench_jsbsim(cfg, repeats: int) -> None:
    """One layer (q_delta_e, Q(lambda)) trained on JSBSim: the Python agent around run()."""
    from f16rl.learning.plain_loop import PlantStepper
    from f16rl.plants import make_plant

    trim = load_trim()
    p = build_problem(cfg, "q_delta_e", "hrl", trim.linear_model)
    stepper = PlantStepper(make_plant("jsbsim", trim=trim))
    agent = make_agent(p)
    rates, plant_rates = [], []
    for rep in range(repeats):
        t0 = time.process_time()
        _, _, ns, _ = run_episode(p, agent, p.episode_inputs(0, rep), plant=stepper)
        rates.append(ns / (time.process_time() - t0))
        x = stepper.reset()
        t0 = time.process_time()
        for _ in range(2000):  # the plant alone under the same velocity-hold law, elevator fixed
            x, _ = stepper(-p.plant.par[K.PP_VH_GAIN] * x[2], 0.0)
        plant_rates.append(2000 / (time.process_time() - t0))
    print(f"{'q_delta_e':10s} {'hrl/jsbsim':12s} {statistics.median(rates):17,.0f}"
          f"   (JSBSim plant alone {statistics.median(plant_rates):,.0f} steps/s)")


if __name__ == "__main__":
    main()
