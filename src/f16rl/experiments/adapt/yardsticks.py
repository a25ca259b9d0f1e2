"""What an adapting controller is measured against, flown on the same plant and tasks as it.

- the **fixed cascade**: the classical loops designed for the nominal aircraft
  (:mod:`f16rl.classical`, the packaged design), flown on the changed one, never changed;
- the **re-designed cascade**: the same design rules (python-control, the margins of
  :class:`f16rl.classical.design.DesignSpec`) applied to the changed aircraft's linear model:
  the model-based answer, what a designer who knows the new model would fly. On the linear
  plant that model is the plant's own; on JSBSim it is JSBSim's linearisation of the changed
  aircraft (the linear plant built with the same changes), so the design is as good as the
  linearisation there;
- the **fresh agent** trained on the changed aircraft (experiments.adapt.study runs it).

Recovery against a yardstick (:func:`gap_share`): the share of the gap between the score right
after the change and the yardstick's that the adapting controller has closed: 0 = no better than
right after, 1 = as good as the yardstick, above 1 = better than it.
"""

from __future__ import annotations

from dataclasses import dataclass

from f16rl.errors import ConfigError


@dataclass(frozen=True)
class Yardstick:
    """One yardstick's scores (Eq. 10 means) on the changed aircraft."""

    name: str
    tuning: float | None  # the six validation tasks
    heldout: float | None  # the held-out tasks
    note: str = ""  # why a score is missing (e.g. the design fails on the changed model)

    def as_dict(self) -> dict:
        return {"name": self.name, "tuning": self.tuning, "heldout": self.heldout, "note": self.note}


def gap_share(score: float, right_after: float, yardstick: float) -> float | None:
    """Share of the gap from ``right_after`` up to ``yardstick`` closed at ``score`` (scores <= 0,
    higher is better). None when there is no gap to close (the yardstick is not better than the
    controller right after the change): the share is undefined then, not 1."""
    gap = yardstick - right_after
    if not gap > 0.0:
        return None
    return float((score - right_after) / gap)


def changed_model(aircraft):
    """The linear model of ``aircraft`` (experiments.adapt.aircraft.Aircraft) with its changes:
    the plant's own on the linear plant; on another plant the linear plant's model built with the
    same trim and dynamics (JSBSim's linearisation of the changed aircraft)."""
    from f16rl.plants.registry import LINEAR, plant_entry

    if aircraft.learning_plant is None:  # the kernels fly this model: it is the changed aircraft
        return aircraft.model
    return plant_entry(LINEAR).make(trim=aircraft.model, dynamics=aircraft.cond.dynamics).model


def redesigned_cascade(aircraft, config):
    """(ClassicalController designed on the changed model, "") or (None, why not): the design
    refuses a model it cannot meet its margins on (ConfigError), which is a finding, not an error."""
    from f16rl.classical import ClassicalController
    from f16rl.classical.design import design
    from f16rl.learning.config import command_limits

    try:
        d = design(changed_model(aircraft), limits=command_limits(config), trim_name="changed aircraft")
    except ConfigError as exc:
        return None, f"no re-design: {exc}"
    return ClassicalController(d.loops), ""


def fly_yardsticks(aircraft, config, heldout_tasks, log=None) -> tuple[Yardstick, Yardstick]:
    """(fixed cascade, re-designed cascade) flown on ``aircraft``'s plant on the six validation
    tasks and ``heldout_tasks``; ``log(validation, controller, stage)`` gets each flight set."""
    from f16rl.classical import ClassicalController

    out = []
    for name, (ctrl, note) in (("fixed cascade", (ClassicalController(), "")),
                               ("re-designed cascade", redesigned_cascade(aircraft, config))):
        if ctrl is None:
            out.append(Yardstick(name, None, None, note))
            continue
        v = aircraft.validate(ctrl, name)
        vh = aircraft.validate(ctrl, name, heldout_tasks)
        if log is not None:
            log(v, ctrl, f"yardstick/{name.replace(' ', '_')}")
        out.append(Yardstick(name, float(v.mean_score), float(vh.mean_score), note))
    return out[0], out[1]
