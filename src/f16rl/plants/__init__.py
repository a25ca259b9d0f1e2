"""Plants by name: "linear" (the paper's 9-state model, RK4) and "jsbsim" (6-DoF F-16).

Both implement :class:`f16rl.plants.base.Plant`. The JSBSim plant is imported only when
asked for, so the linear plant (the training workhorse) never loads JSBSim.
"""

from __future__ import annotations

from pathlib import Path

from f16rl.errors import PlantError
from f16rl.model.linear import LinearModel
from f16rl.plants.base import Dynamics, Limits, Plant, Termination, velocity_hold_thrust_lbf

PLANT_NAMES: tuple[str, ...] = ("linear", "jsbsim")

__all__ = [
    "PLANT_NAMES", "make_plant", "Plant", "Dynamics", "Limits", "Termination",
    "velocity_hold_thrust_lbf",
]


def make_plant(name: str, *, trim=None, dynamics: Dynamics | None = None, **options) -> Plant:
    """Build the plant called ``name`` at ``trim`` with ``dynamics`` applied.

    ``trim``: None (the committed default trim file), a path to a trim file, a loaded trim
    (anything with ``.linear_model``) or, for "linear" only, a :class:`LinearModel`.
    ``options`` go to the plant's constructor (e.g. ``input_delay_steps`` for "linear").
    """
    if name == "linear":
        from f16rl.plants.linear import LinearPlant

        return LinearPlant(_linear_model(trim), dynamics=dynamics, **options)
    if name == "jsbsim":
        from f16rl.plants.jsbsim import JSBSimPlant

        if isinstance(trim, LinearModel):
            raise PlantError("the jsbsim plant needs a trim (file or loaded trim), not a LinearModel")
        if isinstance(trim, (str, Path)):
            trim = _load_trim(trim)
        return JSBSimPlant(trim=trim, dynamics=dynamics, **options)
    raise PlantError(f"unknown plant {name!r}; choose one of {', '.join(PLANT_NAMES)}")


def _load_trim(path):
    from f16rl.model.trimfile import load_trim

    return load_trim(path)


def _linear_model(trim) -> LinearModel:
    if isinstance(trim, LinearModel):
        return trim
    if trim is None or isinstance(trim, (str, Path)):
        trim = _load_trim(trim)
    model = getattr(trim, "linear_model", None)
    if not isinstance(model, LinearModel):
        raise PlantError(f"trim {trim!r} carries no linear model")
    return model
