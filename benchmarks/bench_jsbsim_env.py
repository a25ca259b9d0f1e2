"""The Gymnasium envs on JSBSim beside JSBSim's raw ``fdm.run()`` rate, measured in one run.

Interleaved repeats of: raw ``fdm.run()`` on the env's own FGFDMExec; ``env.step`` of the
unwrapped env and of ``gymnasium.make``'s (TimeLimit, OrderEnforcing, PassiveEnvChecker);
the same with ``action_repeat=12`` (the frames per decision jsbgym and gymnasium-jsbsim run);
``env.reset``; a raw block beside each, every ratio taken within its repeat against the raw
blocks around it. Medians; rates per CPU second (the host is shared). Frames/s is plant
steps per second (for action_repeat 12, twelve per env step); the ratio is to raw run().
Actions are drawn before the timed loops (making them is the caller's cost).

Target (issue 13): an env step keeps >= 80 % of raw.

    python benchmarks/bench_jsbsim_env.py [--repeats 7] [--steps 3000]
"""

from __future__ import annotations

import argparse
import statistics
import time

import gymnasium as gym
import numpy as np

import f16rl  # noqa: F401  (registers the envs)

IDS = ("f16rl/QDeltaE-v0", "f16rl/FlatAltitude-v0", "f16rl/QDeltaE-Box-v0", "f16rl/GammaQ-v0")


def _steps(env, actions) -> float:
    """Frames per CPU second of env.step over ``actions`` (reset when an episode ends)."""
    step, reset = env.step, env.reset
    t0 = time.process_time()
    frames = 0
    t_reset = 0.0
    for a in actions:
        _, _, term, trunc, _ = step(a)
        frames += 1
        if term or trunc:
            t1 = time.process_time()
            reset()
            t_reset += time.process_time() - t1
    return frames / (time.process_time() - t0 - t_reset)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--steps", type=int, default=3000)
    args = ap.parse_args()
    print(f"{args.repeats} interleaved repeats, medians, plant frames per CPU second")
    print(f"{'env':24s} {'raw run()':>10s} {'unwrapped':>10s} {'ratio':>6s} {'gym.make':>10s} {'ratio':>6s}"
          f" {'repeat 12':>10s} {'ratio':>6s} {'resets/s':>9s}")
    for env_id in IDS:
        made = gym.make(env_id, plant="jsbsim")
        env = made.unwrapped
        rep12 = gym.make(env_id, plant="jsbsim", action_repeat=12).unwrapped
        fdm = env.plant.session.fdm
        made.reset(seed=0)
        rep12.reset(seed=0)
        env.action_space.seed(0)
        # small actions: the aircraft stays in its envelope (a termination would time resets)
        if isinstance(env.action_space, gym.spaces.Discrete):
            mid = env.action_space.n // 2
            actions = [mid + (1 if (k // 100) % 2 else -1) for k in range(args.steps)]
        else:
            hi = float(env.action_space.high[0])
            actions = [np.array([0.02 * hi if (k // 100) % 2 else -0.02 * hi], dtype=np.float32)
                       for k in range(args.steps)]
        raw, unw, mk, r12, resets = [], [], [], [], []
        ratios: dict[str, list[float]] = {"unw": [], "mk": [], "r12": []}

        def raw_rate() -> float:
            env.reset(seed=1)
            t0 = time.process_time()
            for _k in range(args.steps):
                fdm.run()
            return args.steps / (time.process_time() - t0)

        for _ in range(args.repeats):
            # a raw block beside every measurement; ratios per repeat against the mean of the
            # two raw blocks around it (the host's speed drifts), then medians
            r0 = raw_rate()
            env.reset(seed=1)
            unw.append(_steps(env, actions))
            r1 = raw_rate()
            made.reset(seed=1)
            mk.append(_steps(made, actions))
            r2 = raw_rate()
            rep12.reset(seed=1)
            r12.append(12 * _steps(rep12, actions[: args.steps // 12]))
            r3 = raw_rate()
            raw.append(r1)
            ratios["unw"].append(unw[-1] / (0.5 * (r0 + r1)))
            ratios["mk"].append(mk[-1] / (0.5 * (r1 + r2)))
            ratios["r12"].append(r12[-1] / (0.5 * (r2 + r3)))
            t0 = time.process_time()
            for _k in range(5):
                env.reset()
            resets.append(5 / (time.process_time() - t0))
        r, u, m, q, rs = (statistics.median(v) for v in (raw, unw, mk, r12, resets))
        pu, pm, pq = (100 * statistics.median(ratios[k]) for k in ("unw", "mk", "r12"))
        print(f"{env_id:24s} {r:10,.0f} {u:10,.0f} {pu:5.1f}% {m:10,.0f} {pm:5.1f}%"
              f" {q:10,.0f} {pq:5.1f}% {rs:9,.0f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
