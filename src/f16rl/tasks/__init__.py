"""The paper's tasks as gymnasium environments, and trained controllers flown on any plant.

``import f16rl`` (or this package) registers the environments (``gymnasium.make(id,
plant="linear" | "jsbsim", ...)``). In a process that has not imported f16rl (a vector
env's or a multiprocessing worker, a config file naming the env), the ``module:id`` form
imports and registers them first: ``gymnasium.make("f16rl:f16rl/QDeltaE-v0")``
(gymnasium 1.x has no entry-point plugin mechanism that could do it by the id alone).
Episode lengths come from the default learning config (20/40/60 s):

===========================  ==============================  ================  ==================
id                           task                            spaces            max_episode_steps
===========================  ==============================  ================  ==================
f16rl/QDeltaE-v0             q -> delta_e layer              Discrete          2000 (20 s)
f16rl/GammaQ-v0              gamma -> q layer                Discrete          4000 (40 s)
f16rl/HGamma-v0              h -> gamma layer                Discrete          6000 (60 s)
f16rl/FlatAltitude-v0        (h_err, q, gamma) -> delta_e    MultiDiscrete     6000 (60 s)
f16rl/QDeltaE-Box-v0         q -> delta_e layer              Box (float32)     2000 (20 s)
f16rl/GammaQ-Box-v0          gamma -> q layer                Box (float32)     4000 (40 s)
f16rl/HGamma-Box-v0          h -> gamma layer                Box (float32)     6000 (60 s)
f16rl/FlatAltitude-Box-v0    h -> delta_e, flat              Box (float32)     6000 (60 s)
===========================  ==============================  ================  ==================

The spaces, units and scales are tabulated in the env classes of :mod:`f16rl.tasks.envs`.
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from f16rl.model import states

#: the discrete envs (the tabular agents'): id -> task
ENV_IDS: dict[str, str] = {
    "f16rl/QDeltaE-v0": "q_delta_e",
    "f16rl/GammaQ-v0": "gamma_q",
    "f16rl/HGamma-v0": "h_gamma",
    "f16rl/FlatAltitude-v0": "flat",
}
#: their continuous (Box) variants for deep RL: id -> task
BOX_ENV_IDS: dict[str, str] = {
    "f16rl/QDeltaE-Box-v0": "q_delta_e",
    "f16rl/GammaQ-Box-v0": "gamma_q",
    "f16rl/HGamma-Box-v0": "h_gamma",
    "f16rl/FlatAltitude-Box-v0": "flat",
}
#: every registered id -> task
ALL_ENV_IDS: dict[str, str] = {**ENV_IDS, **BOX_ENV_IDS}

__all__ = ["ENV_IDS", "BOX_ENV_IDS", "ALL_ENV_IDS", "register_envs"]


def register_envs() -> None:
    """Register the environments (idempotent)."""
    from f16rl.learning.config import default_config

    tasks = default_config().tasks
    for env_id, task in ALL_ENV_IDS.items():
        if env_id in registry:
            continue
        steps = int(round(tasks[task].episode_s / states.DT_S))
        box = "Box" if env_id in BOX_ENV_IDS else ""
        if task == "flat":
            register(id=env_id, entry_point=f"f16rl.tasks.envs:FlatAltitude{box}Env", max_episode_steps=steps)
        else:
            register(id=env_id, entry_point=f"f16rl.tasks.envs:Layer{box}Env", max_episode_steps=steps,
                     kwargs={"layer": task})


register_envs()
