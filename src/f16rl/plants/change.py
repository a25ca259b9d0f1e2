"""A dynamics change that hits in the air: a plant proxy for transient studies."""

from __future__ import annotations

from f16rl.plants.base import Plant


class ChangeAtStep(Plant):
    """Wraps ``plant`` and applies ``dynamics`` (Plant.set_dynamics) before step
    ``at_step`` of every flight; every reset returns to the plant's nominal dynamics."""

    def __init__(self, plant: Plant, dynamics, at_step: int) -> None:
        self._plant, self._dyn, self.at_step = plant, dynamics, int(at_step)
        self._nominal = plant.dynamics
        self._k = 0
        self.name, self.dt_s = plant.name, plant.dt_s

    def reset(self, dynamics=None):
        self._k = 0
        return self._plant.reset(self._nominal)

    def step(self, u):
        if self._k == self.at_step:
            self._plant.set_dynamics(self._dyn)
        self._k += 1
        return self._plant.step(u)

    def set_dynamics(self, dynamics) -> None:
        self._plant.set_dynamics(dynamics)

    def restore(self) -> None:
        """Put the wrapped plant back to its nominal dynamics: after the last flight it keeps the
        changed ones (a reset without dynamics keeps the current), which would leak into the
        plant's next user."""
        self._plant.reset(self._nominal)

    @property
    def state(self):
        return self._plant.state

    @property
    def termination(self):
        return self._plant.termination

    @property
    def dynamics(self):
        return self._plant.dynamics
