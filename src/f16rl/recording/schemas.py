"""Well-known strings of the f16rl MCAP log, and the two self-describing schemas.

Everything a reader needs to find a record kind lives here: topic names, schema names,
message encodings and the log format version. A reader refuses a log whose
``format_version`` major is not in :data:`READ_MAJORS`.

Record kinds (one MCAP channel each, never one channel per episode: ids are 16-bit):

=================  ==============  ==========================================================
topic              encoding        content
=================  ==============  ==========================================================
``/episode``       json            one :class:`~f16rl.recording.records.EpisodeInfo` per episode
``/context``       json            plant, dt, dynamics, layers, action tables (once per change)
``/replay``        f16rl-replay    a batch of compact replay records (binary, see records.py)
``/series/<L>``    ros1            one float64 row per 100 Hz step (evaluation/validation only)
``/event``         json            run events: stage start, dynamics change, ...
=================  ==============  ==========================================================
"""

from __future__ import annotations

import json
import re

#: 2.1: episode kind "compare" and open-loop thrust commands (replay extra
#: ``thrust_cmd_runs``); 2.0: columnar replay batches (``f16rl-replay-v2``, records.py);
#: 1.1: messages in zstd chunks; 1.0: first. This f16rl reads every major in READ_MAJORS.
FORMAT_VERSION = "2.1"
FORMAT_MAJOR = FORMAT_VERSION.split(".")[0]
READ_MAJORS = ("1", "2")

PROFILE = ""  # not a ROS bag: no ROS profile, Foxglove still decodes the ros1 channels

TOPIC_EPISODE = "/episode"
TOPIC_CONTEXT = "/context"
TOPIC_REPLAY = "/replay"
TOPIC_EVENT = "/event"
TOPIC_SERIES_PREFIX = "/series/"

SCHEMA_EPISODE = "f16rl.EpisodeInfo"
SCHEMA_CONTEXT = "f16rl.ReplayContext"
SCHEMA_EVENT = "f16rl.Event"
SCHEMA_REPLAY = "f16rl.ReplayBatch"
SCHEMA_SERIES_PREFIX = "f16rl/Series_"

ENCODING_JSON = "json"
ENCODING_ROS1 = "ros1"
ENCODING_REPLAY = "f16rl-replay-v2"
#: replay message encoding -> layout version (records.ReplayBatch)
REPLAY_ENCODINGS = {"f16rl-replay-v1": 1, "f16rl-replay-v2": 2}
SCHEMA_ENCODING_JSON = "jsonschema"
SCHEMA_ENCODING_ROS1 = "ros1msg"
SCHEMA_ENCODING_REPLAY = "f16rl-replay-v2"
#: replay message encoding -> layout version (records.ReplayBatch)
REPLAY_ENCODINGS = {"f16rl-replay-v1": 1, "f16rl-replay-v2": 2}  # layout documented in records.py

METADATA_RUN = "f16rl.run"  # format_version, run_id, created_utc, versions, git, trim digest
METADATA_CONFIG = "f16rl.config"  # the run's configuration (JSON strings)
METADATA_END = "f16rl.end"  # written by a clean close: status, episode count
METADATA_RECOVERED = "f16rl.recovered"  # written by `f16rl logs recover`

ATTACHMENT_MEDIA_NPZ = "application/x-npz"

#: "compare": an open-loop plant comparison (``f16rl compare``), one episode per plant
EPISODE_KINDS = ("training", "evaluation", "validation", "compare")

#: gap between episodes on the sim-time axis, so Foxglove shows them apart
EPISODE_GAP_NS = 1_000_000_000

EPISODE_JSON_SCHEMA = json.dumps(
    {
        "title": SCHEMA_EPISODE,
        "type": "object",
        "properties": {
            "run_id": {"type": "string"},
            "episode": {"type": "integer", "description": "index in the run, from 0"},
            "kind": {"type": "string", "enum": list(EPISODE_KINDS)},
            "stage": {"type": "string"},
            "strategy": {"type": "string"},
            "layer": {"type": "string"},
            "plant": {"type": "string"},
            "seed": {"type": "integer"},
            "samples": {"type": "integer", "description": "stage sample counter after the episode"},
            "length": {"type": "integer", "description": "steps of 10 ms"},
            "return": {"type": ["number", "null"]},
            "termination": {"type": "string"},
            "t_start_ns": {"type": "integer", "description": "log time of the first step"},
            "exploration": {"type": "object", "description": "epsilon/alpha summary"},
            "extra": {"type": "object"},
        },
    }
).encode()

CONTEXT_JSON_SCHEMA = json.dumps({"title": SCHEMA_CONTEXT, "type": "object"}).encode()
EVENT_JSON_SCHEMA = json.dumps({"title": SCHEMA_EVENT, "type": "object"}).encode()

_NOT_IDENT = re.compile(r"[^A-Za-z0-9_]")


def field_name(name: str) -> str:
    """A column name as a ros1msg field: letters, digits, underscores, not starting with a digit."""
    out = _NOT_IDENT.sub("_", name)
    return out if out and not out[0].isdigit() else f"f_{out}"


def ros1_float64_schema(columns: tuple[str, ...]) -> bytes:
    """A ros1msg schema of float64 fields: a message is then the packed little-endian row."""
    return "\n".join(f"float64 {c}" for c in columns).encode()
