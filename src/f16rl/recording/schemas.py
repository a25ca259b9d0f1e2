"""Well-known strings of the f16rl MCAP log, its JSON schemas and the series' message definition.

Everything a reader needs to find a record kind lives here: topic names, schema names,
message encodings and the log format version. A reader refuses a log whose
``format_version`` major is not in :data:`READ_MAJORS`. Readers tell the record kinds
apart by schema name (the same in every format); the topics say what a channel holds.

Record kinds of format 3 (channel ids are 16-bit: one channel per kind of flight, never
one per episode):

==============================================  ============  ===============================================
topic                                           encoding      content
==============================================  ============  ===============================================
``/<kind>/<plant>/<strategy>/<layer>/episodes``  json          one :class:`~f16rl.recording.records.EpisodeInfo`
                                                              per episode of that kind of flight (e.g.
                                                              ``/training/linear/hrl/q_delta_e/episodes``)
``/<kind>/<plant>/<strategy>/<layer>/series``    ros1          one float64 row per 100 Hz step (evaluation,
                                                              validation, compare), units in the message
                                                              definition's comments and in the channel
                                                              metadata ``units`` (e.g.
                                                              ``/validation/jsbsim/hrl_options/h_gamma/series``)
``/context``                                    json          plant, dt, dynamics, layers, action tables
                                                              (once per change)
``/replay``                                     f16rl-replay  a batch of compact replay records (records.py)
``/event``                                      json          run events: stage start, evaluation point,
                                                              dynamics change, ...
==============================================  ============  ===============================================

``<kind>`` is the episode kind (:data:`EPISODE_KINDS`), ``<strategy>`` the strategy's label as
a lower-case identifier (``HRL+options`` -> ``hrl_options``), ``<layer>`` the layer that learns
or is scored (``flat``, ``h_gamma``...; left out when it repeats the strategy, as
``/compare/jsbsim/open_loop/series``).

Log times (and publish times) are nanoseconds since the Unix epoch: the run's start
(``log_time_origin_ns`` in the run metadata) plus simulated time, episodes laid back to back
with :data:`EPISODE_GAP_NS` between them, non-decreasing in file order. The simulated time
is in the messages too (``sim_time_s`` of infos and events, ``t`` of series rows).
No JSON message holds a non-finite number: a typed field that is not finite (a NaN return,
no convergence monitor) is left out, a free-form value becomes null.

Formats 1.x and 2.x (still read) had the topics ``/episode`` (every info), ``/series/<layers>``
(with ``episode`` as column 0 and the layer-named columns of :func:`f16rl.recording.series.legacy_names`),
sim-time log times from 0 and chunks without MessageIndex records.
"""

from __future__ import annotations

import json
import re

from f16rl.model import states

#: 3.1: the linear plant's Phi, Gam and steps summed in index order (model.rk4), the same bits
#: on every CPU; before, numpy's BLAS ``@`` (replayed with it: plants.linear.use_blas_arithmetic);
#: 3.0: epoch log times, topics per kind of flight, series without redundant columns and
#: with units, JSON schemas for every JSON channel, chunks with MessageIndex records;
#: 2.1: episode kind "compare" and open-loop thrust commands (replay extra
#: ``thrust_cmd_runs``); 2.0: columnar replay batches (``f16rl-replay-v2``, records.py);
#: 1.1: messages in zstd chunks; 1.0: first. This f16rl reads every major in READ_MAJORS.
FORMAT_VERSION = "3.1"
FORMAT_MAJOR = FORMAT_VERSION.split(".")[0]
READ_MAJORS = ("1", "2", "3")

PROFILE = ""  # not a ROS bag: no ROS profile, Foxglove still decodes the ros1 channels

TOPIC_CONTEXT = "/context"
TOPIC_REPLAY = "/replay"
TOPIC_EVENT = "/event"
#: formats 1-2: every episode info on one topic, series on /series/<layers>
LEGACY_TOPIC_EPISODE = "/episode"
LEGACY_TOPIC_SERIES_PREFIX = "/series/"
TOPIC_EPISODES_SUFFIX = "/episodes"
TOPIC_SERIES_SUFFIX = "/series"

SCHEMA_EPISODE = "f16rl.EpisodeInfo"
SCHEMA_CONTEXT = "f16rl.ReplayContext"
SCHEMA_EVENT = "f16rl.Event"
SCHEMA_REPLAY = "f16rl.ReplayBatch"
SCHEMA_SERIES_PREFIX = "f16rl/Series_"

ENCODING_JSON = "json"
ENCODING_ROS1 = "ros1"
ENCODING_REPLAY = "f16rl-replay-v2"
SCHEMA_ENCODING_JSON = "jsonschema"
SCHEMA_ENCODING_ROS1 = "ros1msg"
SCHEMA_ENCODING_REPLAY = "f16rl-replay-v2"
#: replay message encoding -> layout version (records.ReplayBatch; layout documented in records.py)
REPLAY_ENCODINGS = {"f16rl-replay-v1": 1, "f16rl-replay-v2": 2}

METADATA_RUN = "f16rl.run"  # format_version, run_id, created_utc, log_time_origin_ns, versions, git, trim digest
METADATA_CONFIG = "f16rl.config"  # the run's configuration (JSON strings)
METADATA_END = "f16rl.end"  # written by a clean close: status, episode count
METADATA_RECOVERED = "f16rl.recovered"  # written by `f16rl logs recover`

ATTACHMENT_MEDIA_NPZ = "application/x-npz"

#: "compare": an open-loop plant comparison (``f16rl compare``), one episode per plant
EPISODE_KINDS = ("training", "evaluation", "validation", "compare")

#: gap between episodes on the sim-time axis, so Foxglove shows them apart
EPISODE_GAP_NS = 1_000_000_000

_NOT_IDENT = re.compile(r"[^A-Za-z0-9_]")
_NOT_SLUG = re.compile(r"[^a-z0-9]+")


def field_name(name: str) -> str:
    """A column name as a ros1msg field: letters, digits, underscores, not starting with a digit."""
    out = _NOT_IDENT.sub("_", name)
    return out if out and not out[0].isdigit() else f"f_{out}"


def slug(name: str) -> str:
    """``name`` as a topic level: lower case, runs of other characters as one underscore
    (``HRL+options`` -> ``hrl_options``, ``open-loop`` -> ``open_loop``)."""
    return _NOT_SLUG.sub("_", str(name).lower()).strip("_") or "none"


def flight_topic(kind: str, plant: str, strategy: str, layer: str, what: str) -> str:
    """``/<kind>/<plant>/<strategy>/<layer>/<what>`` (the layer left out when it repeats the strategy)."""
    parts = [slug(kind), slug(plant), slug(strategy)]
    if slug(layer) != parts[-1]:
        parts.append(slug(layer))
    return "/" + "/".join(parts) + "/" + what


def episodes_topic(kind: str, plant: str, strategy: str, layer: str) -> str:
    return flight_topic(kind, plant, strategy, layer, TOPIC_EPISODES_SUFFIX[1:])


def series_topic(kind: str, plant: str, strategy: str, layer: str) -> str:
    return flight_topic(kind, plant, strategy, layer, TOPIC_SERIES_SUFFIX[1:])


# -- JSON schemas -------------------------------------------------------------------
# Written for Foxglove's JSON-schema reader as well as for validators: every property has
# one "type" (no unions: a value that may be missing is left out instead), objects list
# their "properties" (free-form ones an empty map), arrays' items have a scalar or object type.

def _num(description: str) -> dict:
    return {"type": "number", "description": description}


def _int(description: str, minimum: int | None = 0) -> dict:
    d = {"type": "integer", "description": description}
    if minimum is not None:
        d["minimum"] = minimum
    return d


def _str(description: str, enum=None) -> dict:
    d = {"type": "string", "description": description}
    if enum is not None:
        d["enum"] = list(enum)
    return d


def _free(description: str) -> dict:
    return {"type": "object", "description": description, "properties": {}, "additionalProperties": True}


EPISODE_SCHEMA = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": SCHEMA_EPISODE,
    "description": "One episode of an f16rl run (what replay needs is on /replay, its 100 Hz series on the "
                   "matching .../series topic)",
    "type": "object",
    "properties": {
        "run_id": _str("the run's id (its log folder)"),
        "episode": _int("index in the run, from 0 (f16rl replay LOG --episode N)"),
        "kind": _str("episode kind", EPISODE_KINDS),
        "stage": _str("stage of the run, e.g. hrl/q_delta_e/run0"),
        "strategy": _str("learning strategy (label), e.g. HRL+options"),
        "layer": _str("the layer that learns or is scored (q_delta_e, gamma_q, h_gamma, flat, ...)"),
        "plant": _str("plant flown: linear or jsbsim"),
        "seed": _int("the stage's seed", None),
        "samples": _int("the stage's sample counter after the episode (0 outside training)"),
        "length": _int("steps of 10 ms (the series has one row per step)"),
        "return": _num("sum of the step rewards (left out when not finite); unit of the top layer's state"),
        "termination": _str("why the episode ended (NONE: its full length)"),
        "t_start_ns": _int("log time of its first step [ns since the Unix epoch]"),
        "sim_time_s": _num("simulated time of its first step since the run started [s]"),
        "exploration": _free("exploration summary (epsilon/alpha)"),
        "extra": _free("kind-specific: stage_episode, episode_samples, signal, task, score, policy attachment..."),
    },
    "required": ["run_id", "episode", "kind", "stage", "strategy", "layer", "plant", "seed", "samples", "length",
                 "termination", "t_start_ns", "sim_time_s"],
    "additionalProperties": False,
}

CONTEXT_SCHEMA = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": SCHEMA_CONTEXT,
    "description": "What stays fixed over the episodes of a stage: enough to turn the replay records' action "
                   "indices into commands and re-drive the plant",
    "type": "object",
    "properties": {
        "id": _int("context id, referenced by replay records"),
        "plant": _str("plant: linear or jsbsim"),
        "layers": {"type": "array", "items": {"type": "string"}, "description": "layers, top first"},
        "tracked": {"type": "array", "items": {"type": "string", "enum": list(states.STATE_NAMES)},
                    "description": "per layer, the state it tracks (error = reference - state)"},
        "action_values": {
            "type": "array", "description": "per layer (top first), its action table",
            "items": {"type": "object", "properties": {
                "layer": _str("the layer"),
                "values": {"type": "array", "items": {"type": "number"},
                           "description": "action index -> value: the reference of the layer below [its "
                                          "unit], or the elevator command [deg] for the bottom layer"},
            }, "required": ["layer", "values"], "additionalProperties": False}},
        "trim_digest": _str("sha256 of the trim file"),
        "dt_s": _num("simulation step [s]"),
        "dynamics": {"type": "object", "description": "f16rl.plants.base.Dynamics at reset",
                     "properties": {"elevator_effectiveness": _num("factor on the elevator's effect [-]"),
                                    "cg_shift_in": _num("CG shift, positive aft [in]"),
                                    "mass_change_lb": _num("added mass [lb]")},
                     "additionalProperties": {"type": "number"}},
        "velocity_hold": {"type": "boolean", "description": "thrust follows the velocity-hold law"},
        "velocity_hold_gain": _num("velocity-hold gain [lbf per m/s]"),
        "stepper": _str("how replay steps the plant", ("plant", "kernel-linear")),
        "plant_options": _free("make_plant keyword arguments"),
        "phi": {"type": "array", "items": {"type": "number"}, "description": "9x9 RK4 state matrix, row-major"},
        "gam": {"type": "array", "items": {"type": "number"}, "description": "9x2 RK4 input matrix, row-major"},
        "return_rule": _str("how replay recomputes the return", ("next_abs_error", "none")),
        "extra": _free("linear model, task, strategy, options, rng rule..."),
    },
    "required": ["id", "plant", "layers", "tracked", "action_values", "trim_digest", "dt_s", "dynamics",
                 "velocity_hold", "velocity_hold_gain", "stepper", "plant_options", "phi", "gam", "return_rule",
                 "extra"],
    "additionalProperties": False,
}

EVENT_SCHEMA = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": SCHEMA_EVENT,
    "description": "A run event: stage_start, stage_done, evaluation (a learning-curve point), change, "
                   "adaptation_done, fresh_done, change_mid_flight, ...; the fields depend on the kind (those "
                   "typed here mean the same in every kind; 'task' is a layer name at stage_start, a validation "
                   "task number at change_mid_flight)",
    "type": "object",
    "properties": {
        "kind": _str("event kind"),
        "episode": _int("the number of episodes recorded before it"),
        "sim_time_s": _num("simulated time since the run started [s]"),
        "stage": _str("the stage it belongs to"),
        "strategy": _str("the stage's strategy"),
        "seed": _int("the stage's seed", None),
        "samples": _int("samples at the event"),
        "steps": _int("steps at the evaluation"),
        "episodes": _int("episodes at the evaluation"),
        "policy_change": _int("Eq. 11: greedy actions changed since the last evaluation"),
        "score": _num("evaluation score (Eq. 10) [% of the signal's range; 0 is best]"),
        "best_score": _num("best evaluation score of the stage [%]"),
        "convergence": _num("convergence monitor, 0..1 (left out when there is none)"),
        "exploration_pct": _num("share of exploratory decisions since the last evaluation [%]"),
        "td_error_mean": _num("mean |TD error| since the last evaluation"),
        "alpha_mean": _num("mean learning rate"), "alpha_min": _num("smallest learning rate"),
        "eps_mean": _num("mean exploration rate"), "eps_min": _num("smallest exploration rate"),
        "completed": {"type": "boolean", "description": "the greedy policy flew every signal inside the envelope"},
        "signal_scores": {"type": "array", "items": {"type": "number"},
                          "description": "scores per evaluation signal: doublet, 3211, ramp, sine [%]"},
        "tables": _str("attachment holding this evaluation's policy (and small Q-table)"),
        "tables_index": _int("row of this evaluation in that attachment"),
        "q_attachment": _str("attachment holding this evaluation's large Q-table"),
    },
    "required": ["kind", "episode", "sim_time_s"],
    "additionalProperties": True,
}


def _schema_bytes(schema: dict) -> bytes:
    return json.dumps(schema, indent=1).encode()


EPISODE_JSON_SCHEMA = _schema_bytes(EPISODE_SCHEMA)
CONTEXT_JSON_SCHEMA = _schema_bytes(CONTEXT_SCHEMA)
EVENT_JSON_SCHEMA = _schema_bytes(EVENT_SCHEMA)


# -- the series' ros1 message definition ---------------------------------------------

def series_definition(columns: tuple[str, ...], comments: dict[str, str], title: str = "") -> bytes:
    """A ros1msg definition of float64 fields (a message is then the packed little-endian
    row), each with its comment (meaning and unit)."""
    lines = [f"# {line}" for line in title.splitlines()] if title else []
    for c in columns:
        note = comments.get(c, "")
        lines.append(f"float64 {c}" + (f"  # {note}" if note else ""))
    return "\n".join(lines).encode()


def ros1_float64_schema(columns: tuple[str, ...]) -> bytes:
    """A ros1msg schema of float64 fields without comments (format 2)."""
    return "\n".join(f"float64 {c}" for c in columns).encode()


def definition_columns(definition: bytes | str) -> tuple[str, ...]:
    """The field names of a ros1msg definition of plain fields (comments and blank lines skipped)."""
    text = definition.decode() if isinstance(definition, bytes) else definition
    out = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            out.append(line.split()[1])
    return tuple(out)
