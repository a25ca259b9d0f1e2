"""Gymnasium's Pendulum-v1 as the study's environment, and the seed sets of chapter 5.

Every initial state comes from ``Pendulum-v1``'s own ``reset(seed=...)``; the learners
step the compiled copy of its dynamics (:mod:`f16rl.experiments.pendulum.dynamics`, tested equal to the
env step for step). The sets (``[seeds]`` of data/pendulum.toml): seeds whose initial angle
lies in the lower half of the circle (|theta| > pi/2 from upright), the test set the first
``test_size`` such seeds from ``test_first`` on, the validation set (which selects each run's
policy) the first ``validation_size`` from ``validation_first`` on, the training pool the first
``train_size`` from ``train_first`` on; the three pairwise disjoint (:func:`check_seed_sets`, at
config load).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from f16rl.errors import ConfigError
from f16rl.experiments.pendulum.dynamics import ENV_ID


def make_env():
    """``gymnasium.make("Pendulum-v1")`` (TimeLimit 200 steps, the registry's wrappers)."""
    import gymnasium as gym

    return gym.make(ENV_ID)


def initial_state(env, seed: int) -> np.ndarray:
    """[theta rad, thdot rad/s] (Gymnasium's angle: 0 upright) after ``env.reset(seed=seed)``."""
    env.reset(seed=int(seed))
    return np.array(env.unwrapped.state, dtype=np.float64)


def lower_half(theta_rad: float) -> bool:
    """The initial angle lies in the lower half of the circle (|theta| > pi/2 from upright)."""
    return abs(math.remainder(theta_rad, 2.0 * math.pi)) > math.pi / 2.0


@lru_cache(maxsize=8)
def seed_set(first: int, size: int) -> tuple[np.ndarray, np.ndarray]:
    """The first ``size`` lower-half seeds from ``first`` on: (seeds int64, x0 (size, 2)).
    Read-only arrays (cached: the resets cost ~80 us each)."""
    if size < 1 or first < 0:
        raise ConfigError(f"a seed set needs first >= 0 and size >= 1 (got {first}, {size})")
    env = make_env()
    seeds, states = [], []
    s = int(first)
    while len(seeds) < size:
        x0 = initial_state(env, s)
        if lower_half(float(x0[0])):
            seeds.append(s)
            states.append(x0)
        s += 1
    env.close()
    a, b = np.array(seeds, dtype=np.int64), np.array(states)
    a.setflags(write=False)
    b.setflags(write=False)
    return a, b


def check_seed_sets(cfg, source: str = "pendulum.toml") -> None:
    """The training pool, the validation set and the test set of ``cfg`` pairwise disjoint, or a
    one-line ConfigError naming ``source``, the two sets and where they meet."""
    sets = {"training": (cfg.train_first, seed_set(cfg.train_first, cfg.train_size)[0], "train_first"),
            "validation": (cfg.validation_first, seed_set(cfg.validation_first, cfg.validation_size)[0],
                           "validation_first"),
            "test": (cfg.test_first, seed_set(cfg.test_first, cfg.test_size)[0], "test_first")}
    for a, b in (("training", "test"), ("validation", "test"), ("training", "validation")):
        (fa, sa, ka), (fb, sb, _kb) = sets[a], sets[b]
        common = np.intersect1d(sa, sb)
        if common.size:
            raise ConfigError(f"{source}: [seeds] the {a} seeds ({fa} .. {sa[-1]}) overlap the {b} seeds ({fb} .. "
                              f"{sb[-1]}) in {common.size} seed{'s' if common.size != 1 else ''} (first {common[0]}): "
                              f"move seeds.{ka} above the {b} set's last seed ({sb[-1]}) or below its first")


def study_sets(cfg) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """(training pool, test set) of a :class:`~f16rl.experiments.pendulum.config.PendulumConfig`, each
    (seeds, x0); pairwise disjoint with the validation set or ConfigError."""
    check_seed_sets(cfg)
    return seed_set(cfg.train_first, cfg.train_size), seed_set(cfg.test_first, cfg.test_size)


def validation_set(cfg) -> tuple[np.ndarray, np.ndarray]:
    """The validation set (seeds, x0) of a config: it selects each run's policy; the test set scores it."""
    check_seed_sets(cfg)
    return seed_set(cfg.validation_first, cfg.validation_size)


def pd_test_sets(cfg) -> tuple[np.ndarray, np.ndarray]:
    """``cfg.pd_test_sets`` disjoint sets of ``test_size`` lower-half seeds from ``test_first`` on,
    consecutive (the first is the test set): (seeds (sets, size), x0 (sets, size, 2)). PD's mean
    over them is the spread the choice of test set alone gives a deterministic controller."""
    seeds, x0 = seed_set(cfg.test_first, cfg.pd_test_sets * cfg.test_size)
    return seeds.reshape(cfg.pd_test_sets, cfg.test_size), x0.reshape(cfg.pd_test_sets, cfg.test_size, 2)
