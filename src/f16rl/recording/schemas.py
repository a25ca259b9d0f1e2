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
``/<kind>/<plant>/<strategy>/<layer>[/<flight>]``  ros1          one float64 row per 100 Hz step (evaluation,
``/series``                                                   validation, compare): the flight's ``episode``
                                                              and ``task`` (:func:`series_task`), then ``t``
                                                              and the columns of series.py, units in the
                                                              message definition's comments and in the
                                                              channel metadata ``units``; a flight of a task
                                                              on its task's topic (:func:`flight_level`, e.g.
                                                              ``/validation/jsbsim/hrl_options/h_gamma/task06/series``,
                                                              ``/evaluation/linear/hrl/h_gamma/3211/series``)
``/<kind>/<plant>/flights``                     json          a flight log's table of its flights of that
                                                              kind (:data:`FLIGHTS_SCHEMA`), at its first time
``/<kind>/<plant>/<task>/clock``                ros1          a flight log's clock of a task
                                                              (:data:`CLOCK_DEFINITION`): a viewer's x axis
``/context``                                    json          plant, dt, dynamics, layers, action tables
                                                              (once per change)
``/replay``                                     ros1          a batch of compact replay records (records.py,
                                                              :data:`REPLAY_DEFINITION`)
``/event``                                      json          run events: stage start, evaluation point,
                                                              dynamics change, ...
==============================================  ============  ===============================================

Every channel's message encoding is one a viewer decodes (json, ros1: MCAP's well-known
encodings); the series of one layer stack share one schema (``f16rl/Series_<layers>``), the facts of
a channel's flights (kind, plant, strategy, layer) are in its metadata.

``<kind>`` is the episode kind (:data:`EPISODE_KINDS`), ``<strategy>`` the strategy's label as
a lower-case identifier (``HRL+options`` -> ``hrl_options``), ``<layer>`` the layer that learns
or is scored (``flat``, ``h_gamma``...; left out when it repeats the strategy, as
``/compare/jsbsim/open_loop/series``).

Log times (and publish times) are nanoseconds since the Unix epoch: the run's start
(``log_time_origin_ns`` in the run metadata) plus simulated time, episodes laid back to back
with :data:`EPISODE_GAP_NS` between them, non-decreasing in file order; flights recorded in a
:meth:`~f16rl.recording.recorder.Recorder.flights` block are laid out side by side instead:
those of one task (:func:`flight_slot`) start at the same log time (the paper's validation
flights, and its flight logs ``validation_<plant>.mcap`` and ``evaluation.mcap``), so a
viewer overlays them. The simulated time is in the messages too (``sim_time_s`` of infos and
events, ``t`` of series rows); a series row names its episode, so flights may share log times.
No JSON message holds a non-finite number: a typed field that is not finite (a NaN return,
no convergence monitor) is left out, a free-form value becomes null.

Format 3.0-3.1 series rows had no ``episode`` and ``task``, a kind of flight's series were on
one topic (``/<kind>/<plant>/<strategy>/<layer>/series``) (a row belonged to the episode whose
time window held it; one schema per kind of flight) and replay batches were in the message
encoding ``f16rl-replay-v2`` (its bytes, without ros1's array counts).
Formats 1.x and 2.x (still read) had the topics ``/episode`` (every info), ``/series/<layers>``
(with ``episode`` as column 0 and the layer-named columns of :func:`f16rl.recording.series.legacy_names`),
sim-time log times from 0 and chunks without MessageIndex records.
"""

from __future__ import annotations

import json
import re

from f16rl.model import states

#: 3.2: logs a viewer shows (issue 24 item 2): series rows start with ``episode`` and ``task``
#: (flights may share log times: a Recorder.flights block lays flight k of every controller at one
#: log time), one series schema per layer stack (the per-flight facts in channel metadata), replay
#: batches as ros1 messages (REPLAY_DEFINITION: the v2 columns with ros1's array counts), flight
#: tables (/<kind>/<plant>/flights); the paper writes the flight logs validation_<plant>.mcap
#: and evaluation.mcap beside run.mcap, and its run.mcap keeps each flight's series as a digest
#: only (Recorder(store_series=False), info ``extra.series``; replay checks it);
#: 3.1: the linear plant's Phi, Gam and steps summed in index order (model.rk4), the same bits
#: on every CPU; before, numpy's BLAS ``@`` (replayed with it: plants.linear.use_blas_arithmetic);
#: 3.0: epoch log times, topics per kind of flight, series without redundant columns and
#: with units, JSON schemas for every JSON channel, chunks with MessageIndex records;
#: 2.1: episode kind "compare" and open-loop thrust commands (replay extra
#: ``thrust_cmd_runs``); 2.0: columnar replay batches (``f16rl-replay-v2``, records.py);
#: 1.1: messages in zstd chunks; 1.0: first. This f16rl reads every major in READ_MAJORS.
FORMAT_VERSION = "3.2"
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
SCHEMA_FLIGHTS = "f16rl.Flights"
SCHEMA_CLOCK = "f16rl/FlightClock"
#: a flight log's table of its flights of one kind: ``/<kind>/<plant>/flights``
TOPIC_FLIGHTS_SUFFIX = "/flights"

ENCODING_JSON = "json"
ENCODING_ROS1 = "ros1"
ENCODING_REPLAY = "ros1"
SCHEMA_ENCODING_JSON = "jsonschema"
SCHEMA_ENCODING_ROS1 = "ros1msg"
SCHEMA_ENCODING_REPLAY = "ros1msg"
#: replay message encoding -> layout version (records.ReplayBatch; layout documented in records.py):
#: version 2, the columnar batch, either as its bare bytes (encoding ``f16rl-replay-v2``, formats
#: 2.0-3.1) or as the ros1 message of REPLAY_DEFINITION (format 3.2: the same columns, each
#: variable-length one after its u32 count; ReplayBatch tells the two apart by their length)
REPLAY_ENCODINGS = {"f16rl-replay-v1": 1, "f16rl-replay-v2": 2, "ros1": 2}
#: the message encodings an MCAP viewer decodes (MCAP's well-known ones); every channel of a
#: format-3.2 log uses one of them
WELL_KNOWN_ENCODINGS = ("json", "ros1", "protobuf", "cdr", "flatbuffer", "cbor")

METADATA_RUN = "f16rl.run"  # format_version, run_id, created_utc, log_time_origin_ns, versions, git, trim digest
METADATA_CONFIG = "f16rl.config"  # the run's configuration (JSON strings)
METADATA_END = "f16rl.end"  # written by a clean close: status, episode count
METADATA_RECOVERED = "f16rl.recovered"  # written by `f16rl logs recover`

ATTACHMENT_MEDIA_NPZ = "application/x-npz"

#: "compare": an open-loop plant comparison (``f16rl compare``), one episode per plant
EPISODE_KINDS = ("training", "evaluation", "validation", "compare")

#: gap between episodes on the sim-time axis, so Foxglove shows them apart
EPISODE_GAP_NS = 1_000_000_000

#: the evaluation signals (learning.signals.EVAL_SIGNALS) as the task numbers of their series rows
SIGNAL_TASKS = {"doublet": 1, "3211": 2, "ramp": 3, "sine": 4}
#: the first columns of every series row (format 3.2): the flight it belongs to, then its time
SERIES_LEAD = ("episode", "task", "t")


def series_task(extra: dict | None) -> int:
    """The ``task`` of an episode's series rows, from its info's ``extra``: a validation task's id
    (``extra["task"]``, 1-12), an evaluation signal's number (``extra["signal"]``: 1 doublet,
    2 3211, 3 ramp, 4 sine), else 0."""
    extra = extra or {}
    task = extra.get("task")
    if isinstance(task, (int, float)) and not isinstance(task, bool) and float(task).is_integer():
        return int(task)
    return SIGNAL_TASKS.get(str(extra.get("signal")), 0)


def flight_slot(kind: str, plant: str, tracked: str, extra: dict | None) -> tuple:
    """The flights laid side by side in a :meth:`~f16rl.recording.recorder.Recorder.flights` block:
    those of one kind, plant, tracked top state and task (validation task, evaluation signal) start
    at one log time. A flight without a task has a slot of its own (None)."""
    task = series_task(extra)
    return (kind, plant, tracked, task) if task else None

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


def series_topic(kind: str, plant: str, strategy: str, layer: str, flight: str | None = None) -> str:
    """The series topic of one kind of flight, or (``flight``: :func:`flight_level`) of its
    flights of one task: ``/<kind>/<plant>/<strategy>/<layer>[/<flight>]/series``."""
    if flight:
        return flight_topic(kind, plant, strategy, layer, f"{slug(flight)}/{TOPIC_SERIES_SUFFIX[1:]}")
    return flight_topic(kind, plant, strategy, layer, TOPIC_SERIES_SUFFIX[1:])


def flight_level(extra: dict | None) -> str | None:
    """The topic level of a flight's series (format 3.2): ``task06`` for validation task 6,
    the signal's name (``doublet``, ``3211``, ``ramp``, ``sine``) for an evaluation flight, None
    for a flight of no task (an open-loop comparison's signal is none). A flight's series is on a
    topic of its task, so that a topic holds a small share of a short log's steps (a viewer warns
    of topics above 60 messages per second of the log: a 100 Hz series covering the log is one)
    and a task's flights are plotted by topic."""
    extra = extra or {}
    task = extra.get("task")
    if isinstance(task, (int, float)) and not isinstance(task, bool) and float(task).is_integer():
        return f"task{int(task):02d}"
    signal = str(extra.get("signal"))
    return slug(signal) if signal in SIGNAL_TASKS else None


def flights_topic(kind: str, plant: str) -> str:
    """``/<kind>/<plant>/flights``: a flight log's table of its flights of that kind."""
    return f"/{slug(kind)}/{slug(plant)}{TOPIC_FLIGHTS_SUFFIX}"


def clock_topic(kind: str, plant: str, flight: str) -> str:
    """``/<kind>/<plant>/<flight>/clock``: a flight log's clock of one task (:func:`flight_level`)."""
    return f"/{slug(kind)}/{slug(plant)}/{slug(flight)}/clock"


#: a flight log's clock of one task: a row per step of its longest flight, at that step's log
#: time (Recorder.flights(viewer=True)); a viewer's x axis for the task's flights (a Plot's custom x
#: axis pairs its rows with the series rows of the flights by index: row k is step k of each)
CLOCK_DEFINITION = b"""\
# f16rl flight clock (log format 3.2): the steps of one task's longest flight in a flight log;
# plot a task's flights against its t (row k here is step k of every flight of the task)
float64 task  # validation task id, evaluation signal (1 doublet, 2 3211, 3 ramp, 4 sine) [-]
float64 t  # time since the flights' start [s]
"""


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


FLIGHTS_SCHEMA = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": SCHEMA_FLIGHTS,
    "description": "A flight log's flights of one kind, one row each (a viewer's table: written at the log's "
                   "first time, so it is there when the log opens); the flights of one task start at one log "
                   "time",
    "type": "object",
    "properties": {
        "kind": _str("episode kind of the flights", EPISODE_KINDS),
        "plant": _str("plant flown"),
        "flights": {"type": "array", "description": "the flights, in the order they were recorded", "items": {
            "type": "object", "properties": {
                "episode": _int("index in the log (f16rl replay LOG --episode N)"),
                "task": _int("validation task id, evaluation signal number (1 doublet, 2 3211, 3 ramp, 4 sine), "
                             "0: none (the task column of its series rows)"),
                "strategy": _str("controller (strategy label, or classical)"),
                "layer": _str("the layer scored"),
                "stage": _str("stage of the run"),
                "signal": _str("evaluation signal (evaluation flights)"),
                "score": _num("validation score (Eq. 10) [% of the signal's range; 0 is best]; for an evaluation "
                              "flight its return"),
                "termination": _str("why the flight ended (NONE: its full length)"),
                "length": _int("steps of 10 ms"),
                "t_start_ns": _int("log time of its first step [ns since the Unix epoch]"),
            }, "required": ["episode", "task", "strategy", "layer", "stage", "termination", "length",
                            "t_start_ns"], "additionalProperties": False}},
    },
    "required": ["kind", "plant", "flights"],
    "additionalProperties": False,
}


def _schema_bytes(schema: dict) -> bytes:
    return json.dumps(schema, indent=1).encode()


EPISODE_JSON_SCHEMA = _schema_bytes(EPISODE_SCHEMA)
CONTEXT_JSON_SCHEMA = _schema_bytes(CONTEXT_SCHEMA)
EVENT_JSON_SCHEMA = _schema_bytes(EVENT_SCHEMA)
FLIGHTS_JSON_SCHEMA = _schema_bytes(FLIGHTS_SCHEMA)


# -- the replay batch's ros1 message definition (format 3.2) ----------------------------

#: the ros1msg definition of a replay batch message: records.py's v2 columns, each variable-length
#: column after its u32 count (ros1's array layout), so that a viewer decodes it (the bytes: the
#: v2 batch with four counts inserted, records.encode_rows(..., ros1=True))
REPLAY_DEFINITION = b"""\
# f16rl replay batch (log format 3.2, f16rl.recording.records): the episodes of one flush, what
# `f16rl replay` needs to re-fly them bit for bit; episode i's reference runs, actions and extra
# start at the sums of the earlier episodes' n_ref_runs, n_layers * length and extra_len
f16rl/ReplayEpisode[] episodes
float64[] ref_values  # reference run values, episode after episode [unit of the top layer's state]
uint32[] ref_starts  # reference run start steps, each episode's from 0
uint8[] actions  # action index per layer and step (layer-major, top layer first), episode after episode
uint8[] extra  # UTF-8 JSON per episode (reference parameters, rng, dynamics changes, thrust command)
================================================================================
MSG: f16rl/ReplayEpisode
uint64 episode  # index in the log
uint32 context_id  # the /context record it refers to
uint32 length  # steps
uint32 n_ref_runs
uint32 extra_len
uint8 n_layers
uint32 ref_len  # reference length: length or length + 1
float64[9] x0  # initial state, deviation from trim (f16rl.model.states)
"""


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
    """The field names of a ros1msg definition of plain fields (comments and blank lines skipped;
    the root message's only, up to a sub-message's ``====`` separator)."""
    text = definition.decode() if isinstance(definition, bytes) else definition
    out = []
    for line in text.splitlines():
        if line.startswith("=="):
            break
        line = line.split("#", 1)[0].strip()
        if line:
            out.append(line.split()[1])
    return tuple(out)
