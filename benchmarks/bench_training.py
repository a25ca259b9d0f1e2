"""Training speed on the linear plant: samples/s of the compiled episode kernel for each
layer and the flat agent, beside the plain-Python reference, interleaved, medians; and one
layer trained on the JSBSim plant. Rates are per CPU second (time.process_time): the host
is shared, and wall-clock rates swing with the other jobs on it.

Measured here (--repeats 3, samples per CPU second, medians; q_delta_e / gamma_q /
h_gamma / flat frl25 / flat frl97711, Q(lambda)):
  before (commit 6eb988a): 3.56 / 3.45 / 3.39 / 3.25 / 3.80 M, 35-40x the reference
  after:                   8.8 / 7.7 / 7.2 / 7.3 / 9.9 M, 82-100x the reference
  jsbsim q_delta_e: ~42 k samples/s (the plant alone ~63 k steps/s)
The 2x step came from writing the Q(lambda) update out inside the episode loop instead
of calling it (even numba-inlined); pow-free Eq. 9 tables, the in-kernel random stream and
batching episodes between evaluations gave the rest.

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
from f16rl.learning.problem import AgentArrays, build_problem, run_key
from f16rl.learning.reference_episode import make_agent, run_episode
from f16rl.learning.trainer import evaluate_policy, greedy_policy


def _model():
    try:
        from f16rl.model.trimfile import load_trim

        return load_trim().linear_model, "trim file"
    except Exception:  # noqa: BLE001 - the benchmark still runs before the trim lands
        import sys
        from pathlib import Path

        sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
        from test_trainer import hand_model

        return hand_model(), "hand-built stand-in"


def _kernel_run(p, n_episodes, ag, ep0):
    """n_episodes in one train_batch call (the trainer's loop between evaluations)."""
    tables, traces = ag.kernel_args()
    amps = np.zeros(p.n_segments)
    acts = np.zeros((p.n_levels, p.n_steps), dtype=np.uint8)
    t0 = time.process_time()
    _, ns, *_ = K.train_batch(p.kind, p.options, p.phi, p.gam, p.pp, p.lv_edges, p.lv_nedges, p.lv_vals,
                              p.lv_pol, p.lv_bound, p.lv_tmax, p.fl_edges, p.fl_nedges, p.fl_nbins, p.act_vals,
                              *tables, p.hyper, p.tab, *traces, run_key(0), ep0, n_episodes, p.ref_domain,
                              p.hold_steps, p.n_steps, 0, 0, 1 << 62, 1 << 62, amps, acts)
    return ns / (time.process_time() - t0)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--no-jsbsim", action="store_true", help="skip the JSBSim row")
    args = ap.parse_args()
    model, src = _model()
    cfg = default_config()
    lower = {"q_delta_e": np.arange(25)[::-1].copy(), "gamma_q": np.arange(25)}
    cases = [("q_delta_e", "hrl"), ("gamma_q", "hrl"), ("h_gamma", "hrl"), ("flat", "frl25"),
             ("flat", "frl97711"), ("q_delta_e", "hrl_options"), ("h_gamma", "hrl_options")]
    print(f"model: {src}; {args.repeats} interleaved repeats, medians")
    print(f"{'task':10s} {'strategy':12s} {'kernel samples/s':>17s} {'python samples/s':>17s} {'ratio':>7s}"
          f" {'with eval':>12s}")
    for task, strat in cases:
        p = build_problem(cfg, task, strat, model, {k: v for k, v in lower.items()
                                                    if task != "flat" and k != task})
        n_ep = max(1, 400_000 // p.n_steps)
        ag = AgentArrays.new(p)
        _kernel_run(p, 1, ag, 0)  # compile / load cache, and warm the tables
        agent = make_agent(p)
        kern, py = [], []
        for rep in range(args.repeats):
            kern.append(_kernel_run(p, n_ep, ag, 1 + rep * n_ep))
            t0 = time.process_time()
            _, _, ns, _ = run_episode(p, agent, p.episode_inputs(1, rep))
            py.append(ns / (time.process_time() - t0))
        # the whole loop with one evaluation per 12000 samples (what the trainer does)
        t_eval = []
        for _ in range(3):
            t0 = time.process_time()
            evaluate_policy(p, greedy_policy(ag.Q))
            t_eval.append(time.process_time() - t0)
        k_med, p_med = statistics.median(kern), statistics.median(py)
        with_eval = 12000 / (12000 / k_med + statistics.median(t_eval))
        print(f"{task:10s} {strat:12s} {k_med:17,.0f} {p_med:17,.0f} {k_med / p_med:6.0f}x {with_eval:12,.0f}")
    if not args.no_jsbsim:
        bench_jsbsim(cfg, args.repeats)


def bench_jsbsim(cfg, repeats: int) -> None:
    """One layer (q_delta_e, Q(lambda)) trained on JSBSim: the Python agent around run()."""
    from f16rl.learning.reference_episode import PlantStepper
    from f16rl.model.trimfile import load_trim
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
            x, _ = stepper(-p.pp[K.PP_VH_GAIN] * x[2], 0.0)
        plant_rates.append(2000 / (time.process_time() - t0))
    print(f"{'q_delta_e':10s} {'hrl/jsbsim':12s} {statistics.median(rates):17,.0f}"
          f"   (JSBSim plant alone {statistics.median(plant_rates):,.0f} steps/s)")


if __name__ == "__main__":
    main()
