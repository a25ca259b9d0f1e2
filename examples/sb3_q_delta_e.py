"""Deep RL on the q -> delta_e layer: Stable-Baselines3's PPO and SAC beside tabular Q(lambda).

Trains PPO and SAC on ``f16rl/QDeltaE-Box-v0`` (the continuous variant, linear plant) and the
paper's tabular Watkins Q(lambda) agent on the same task (``f16rl.learning.trainer.train``,
compiled kernels), then flies each greedy / deterministic policy on the same evaluation
episodes (the same reset seeds draw the same training reference in the Box env and in its
discrete twin ``f16rl/QDeltaE-v0``) and prints a table: mean |q_err| (deg/s) over the steps
flown, the episode return, how many episodes left the envelope. "hold trim" (zero elevator)
is the floor any controller must beat.

Needs the optional extra: ``pip install -e '.[examples]'`` (stable-baselines3; its torch
dependency: on a CPU-only machine install a CPU build of torch first). Run::

    python examples/sb3_q_delta_e.py                  # the short default, a few minutes
    python examples/sb3_q_delta_e.py --ppo-steps 1000000 --sac-steps 200000
    python examples/sb3_q_delta_e.py --subproc        # PPO's envs in SubprocVecEnv workers

The environments are made by the ``"f16rl:f16rl/QDeltaE-Box-v0"`` id: the ``module:`` part
makes gymnasium import (and so register) f16rl, which is what a fresh worker process
(``SubprocVecEnv``) needs. SB3 is given the action rescaled to [-1, 1]
(``gymnasium.wrappers.RescaleAction``), as it advises; the env itself takes delta_e_cmd in deg.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

BOX_ID = "f16rl:f16rl/QDeltaE-Box-v0"
DISCRETE_ID = "f16rl:f16rl/QDeltaE-v0"
EVAL_SEED0 = 10_000  # evaluation episodes use reset seeds EVAL_SEED0, EVAL_SEED0 + 1, ...


def box_env() -> gym.Env:
    return gym.wrappers.RescaleAction(gym.make(BOX_ID, plant="linear"), np.float32(-1.0), np.float32(1.0))


def evaluate(make_env, act, episodes: int) -> dict:
    """Fly ``act(obs) -> action`` on ``episodes`` seeded episodes of a fresh env."""
    env = make_env()
    errors, returns, exits, steps = [], [], 0, 0
    for i in range(episodes):
        obs, _ = env.reset(seed=EVAL_SEED0 + i)
        total, abs_err = 0.0, []
        while True:
            obs, reward, term, trunc, info = env.step(act(obs))
            total += reward
            abs_err.append(abs(info["error"]))
            if term or trunc:
                break
        exits += bool(term)
        steps += len(abs_err)
        errors.append(float(np.mean(abs_err)))
        returns.append(total)
    env.close()
    return {"mean_abs_error_deg_s": float(np.mean(errors)), "return": float(np.mean(returns)),
            "exits": exits, "episodes": episodes, "steps": steps}


def train_sb3(algo: str, steps: int, seed: int, n_envs: int, subproc: bool):
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    vec_cls = SubprocVecEnv if subproc else DummyVecEnv
    env = make_vec_env(BOX_ID, n_envs=n_envs, seed=seed, vec_env_cls=vec_cls, env_kwargs={"plant": "linear"},
                       wrapper_class=gym.wrappers.RescaleAction,
                       wrapper_kwargs={"min_action": np.float32(-1.0), "max_action": np.float32(1.0)})
    if algo == "PPO":
        model = PPO("MlpPolicy", env, seed=seed, n_steps=1024, batch_size=256, gae_lambda=0.95,
                    gamma=0.99, verbose=0, device="cpu")
    else:
        # a small network and one update per two steps: a few minutes on two slow CPU cores
        model = SAC("MlpPolicy", env, seed=seed, learning_starts=2000, gamma=0.99, train_freq=2,
                    policy_kwargs={"net_arch": [64, 64]}, verbose=0, device="cpu")
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps)
    wall = time.perf_counter() - t0
    env.close()
    return model, wall


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--ppo-steps", type=int, default=200_000, help="PPO environment steps (default 200000)")
    parser.add_argument("--sac-steps", type=int, default=20_000, help="SAC environment steps (default 20000)")
    parser.add_argument("--q-samples", type=int, default=None,
                        help="tabular Q(lambda) sample cap (default: the config's, with its convergence stop)")
    parser.add_argument("--eval-episodes", type=int, default=10, help="evaluation episodes of 20 s (default 10)")
    parser.add_argument("--n-envs", type=int, default=4, help="PPO's parallel envs (default 4)")
    parser.add_argument("--subproc", action="store_true", help="PPO's envs in SubprocVecEnv worker processes")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    args = parser.parse_args(argv)

    import torch

    torch.set_num_threads(args.threads)
    from f16rl.learning.trainer import train

    rows = []
    t0 = time.perf_counter()
    q = train("q_delta_e", "hrl", seed=args.seed, max_samples=args.q_samples)
    q_wall = time.perf_counter() - t0
    policy = q.best_policy
    rows.append((f"Q(lambda), tabular ({q.samples / 1e6:.2f} M samples, best at {q.samples_to_best / 1e6:.2f} M)",
                 q_wall, evaluate(lambda: gym.make(DISCRETE_ID, plant="linear"), lambda s: int(policy[s]),
                                  args.eval_episodes)))
    print(f"Q(lambda): {q.samples} samples in {q_wall:.1f} s (incl. compiling)", flush=True)
    for algo, steps in (("PPO", args.ppo_steps), ("SAC", args.sac_steps)):
        if steps <= 0:
            continue
        model, wall = train_sb3(algo, steps, args.seed, args.n_envs if algo == "PPO" else 1, args.subproc)
        print(f"{algo}: {steps} steps in {wall:.1f} s", flush=True)
        rows.append((f"{algo} ({steps / 1e3:.0f} k steps)", wall,
                     evaluate(box_env, lambda o, m=model: m.predict(o, deterministic=True)[0], args.eval_episodes)))
    rows.append(("hold trim (delta_e = 0)", 0.0,
                 evaluate(lambda: gym.make(BOX_ID, plant="linear"), lambda o: np.zeros(1, np.float32),
                          args.eval_episodes)))

    print(f"\nq -> delta_e, linear plant, {args.eval_episodes} evaluation episodes of 20 s "
          f"(reset seeds {EVAL_SEED0}..{EVAL_SEED0 + args.eval_episodes - 1}), seed {args.seed}\n")
    print("| agent | training wall time | mean abs q error (deg/s) | return per episode | envelope exits |")
    print("|---|---:|---:|---:|---:|")
    for name, wall, r in rows:
        print(f"| {name} | {wall:.0f} s | {r['mean_abs_error_deg_s']:.3f} | {r['return']:.0f} | "
              f"{r['exits']}/{r['episodes']} |")


if __name__ == "__main__":
    main()
