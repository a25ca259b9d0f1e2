"""Thin glue from the paper's stages to the recording layer's adapters.

Training stages use :class:`f16rl.replay.training_log.TrainingLog` (every training episode,
replayable on the kernel stepper; every evaluation as an event; at the end the best and
final policies and the best policy's four evaluation episodes with series). Validation
flights use :func:`f16rl.replay.training_log.record_flight` (stepper "plant", with series).

Flights meant to be compared in a viewer are recorded in a
:meth:`~f16rl.recording.recorder.Recorder.flights` block: every controller's flight of one task
starts at the same log time, the tasks follow each other. :func:`flight_log` writes a small
log of such flights only (a *flight log*, e.g. the paper's ``validation_<plant>.mcap`` beside
``run.mcap``): an f16rl log like any other (replayable bit for bit), whose time axis is its
flights' and whose flight tables are there when it opens (docs/viewer.md).
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

from f16rl.fileio import check_target, mkstemp, replace_into
from f16rl.model import states
from f16rl.plants.registry import PLANTS
from f16rl.recording.recorder import Recorder
from f16rl.replay.training_log import classical_extra, record_flight


def log_validation(recorder, validation, stage: str, strategy: str, controller, seed: int, model=None,
                   plant_options: dict | None = None) -> list[int]:
    """Every task flight of a :class:`~f16rl.tasks.flights.ValidationResult` as a
    ``validation`` episode with its series, in one batch (one flush; inside a flights block,
    laid out by task when the block ends). ``plant_options``: what replay passes to
    ``make_plant`` besides the name (a trim file, the linear input delay). Returns the
    flights' episode numbers."""
    if recorder is None:
        return []
    classical = None
    if hasattr(controller, "loops"):  # the classical cascade: every layer is its loop (action 0 of none)
        values = [() for _ in controller.layers]
        tracked = [states.STATE_NAMES[layer.observed] for layer in controller.layers]
        classical = classical_extra(controller.loops, [0] * len(controller.layers))
    elif hasattr(controller, "layers"):
        values = [layer.action_values for layer in controller.layers]
        tracked = [states.STATE_NAMES[layer.observed] for layer in controller.layers]
        if getattr(controller, "classical", None) is not None:  # hybrid HRL
            classical = classical_extra(controller.classical, [lay.classical_action for lay in controller.layers])
    else:
        values, tracked = [controller.flat.action_values], ["h"]
    out = []
    with recorder.batch():
        for r in validation.results:
            out.append(record_flight(
                recorder, r.flight, stage=stage, strategy=strategy, layer=r.flight.layer_names[0], seed=int(seed),
                action_values=values, tracked=tracked, score=float(r.score),
                extra={"task": int(r.task.id), "score": float(r.score)},
                model=None if PLANTS[validation.plant_name].nonlinear else model, classical=classical,
                plant_options=plant_options))
    return out


@contextlib.contextmanager
def flight_log(path: str | os.PathLike, run_meta: dict):
    """A :class:`Recorder` of a flight log at ``path``, written into a temporary file beside it
    (``.<name>.<random>.tmp``, what fileio.remove_stale_temp_files clears) and renamed over
    ``path`` when the block ends without an error: a flight log is there whole or not at all
    (the stage that writes it writes it again when it runs again). Record its flights in one
    ``rec.flights(viewer=True)`` block."""
    path = check_target(Path(path))
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = mkstemp(path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        with Recorder(tmp, dict(run_meta)) as rec:
            yield rec
        replace_into(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
