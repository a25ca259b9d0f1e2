"""The paper's tasks as gymnasium environments, and trained controllers flown on any plant.

Importing this package registers the environments (``gymnasium.make(id, plant="linear" |
"jsbsim", ...)``); episode lengths come from the default learning config (20/40/60 s):

=======================  ==============================  ==================
id                       task                            max_episode_steps
=======================  ==============================  ==================
f16rl/QDeltaE-v0         q -> delta_e layer              2000 (20 s)
f16rl/GammaQ-v0          gamma -> q layer                4000 (40 s)
f16rl/HGamma-v0          h -> gamma layer                6000 (60 s)
f16rl/FlatAltitude-v0    (h_err, q, gamma) -> delta_e    6000 (60 s)
=======================  ==============================  ==================
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from f16rl.model import states

ENV_IDS: dict[str, str] = {
    "f16rl/QDeltaE-v0": "q_delta_e",
    "f16rl/GammaQ-v0": "gamma_q",
    "f16rl/HGamma-v0": "h_gamma",
    "f16rl/FlatAltitude-v0": "flat",
}

__all__ = ["ENV_IDS", "register_envs"]


def register_envs() -> None:
    """Register the environments (idempotent)."""
    from f16rl.learning.config import default_config

    tasks = default_config().tasks
    for env_id, task in ENV_IDS.items():
        if env_id in registry:
            continue
        steps = int(round(tasks[task].episode_s / states.DT_S))
        if task == "flat":
            register(id=env_id, entry_point="f16rl.tasks.envs:FlatAltitudeEnv", max_episode_steps=steps)
        else:
            register(id=env_id, entry_point="f16rl.tasks.envs:LayerEnv", max_episode_steps=steps,
                     kwargs={"layer": task})


register_envs()
