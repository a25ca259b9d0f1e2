"""The record types of an f16rl log and their byte encodings.

An episode is logged as three records:

- :class:`EpisodeInfo`, JSON, what a person or Foxglove wants to see (return, length...);
- :class:`ReplayRecord`, binary, what a deterministic plant needs to play it again:
  initial state, the top layer's reference (run-length encoded, exact float64; or the
  generator parameters) and every layer's action index per step as uint8. The parts that
  stay fixed over a stage (plant, trim digest, dt, dynamics, layers and the action tables
  that map indices to commands) are a :class:`ReplayContext`, written once;
- for evaluation/validation episodes, the 100 Hz series (see recorder.py).

Decoding by documented means: the messages sit in standard zstd-compressed MCAP chunks (any
MCAP reader, e.g. ``mcap.reader.make_reader(f).iter_messages()``, hands out the plain bytes
below); a trainer's bulk delivery (the episodes of one kernel call) is one message.
Actions are one uint8 per layer and step (an index into the context's action table); the
chunk compression takes them to ~4.8 bits per learning-layer step (25 actions, exploring)
and far less for held options and frozen layers, so no bit packing is done here.

Replay batch message, encoding ``f16rl-replay-v2`` (log formats 2.0-3.1), little-endian,
one message per batch of episodes, columnar so that a whole batch is built with a few
numpy calls::

    u32 n_episodes
    n_episodes x EPISODE_ROW (packed, 101 bytes; numpy dtype REPLAY_ROW_DTYPE) {
        u64 episode, u32 context_id, u32 length, u32 n_ref_runs, u32 extra_len, u8 n_layers,
        u32 ref_len, f64[9] x0
    }
    f64[sum n_ref_runs] ref_values      (episode after episode)
    u32[sum n_ref_runs] ref_starts      (episode after episode, each from 0)
    u8[sum n_layers * length] actions   (episode after episode, each layer-major, top layer first)
    u8[sum extra_len] extra             (episode after episode, UTF-8 JSON: reference parameters,
                                         rng, dynamics changes, open-loop thrust; empty = {})

Episode i's parts start at the exclusive cumulative sums of the columns above.

Log format 3.2 writes the same batch as a ros1 message (message encoding ``ros1``, schema
:data:`f16rl.recording.schemas.REPLAY_DEFINITION`, which a viewer decodes): the columns above
in the same order, each variable-length one after its u32 element count (ros1's array layout;
the rows' array already starts with its count, ``n_episodes``)::

    u32 n_episodes, n_episodes x EPISODE_ROW,
    u32 n, f64[n] ref_values, u32 n, u32[n] ref_starts, u32 m, u8[m] actions, u32 k, u8[k] extra

:class:`ReplayBatch` (version 2) reads both forms: the rows fix every column's size, so the
batch's length says which one it is (the ros1 form is 16 bytes longer), and the counts are
checked.

The reference of an episode is ``np.repeat(values, np.diff([*starts, ref_len]))``; an extra
``{"no_reference": true}`` means none was logged. Format 2.1 adds the extra
``{"thrust_cmd_runs": {"values": [...], "starts": [...], "length": n}}``: an open-loop thrust
command (lbf) per step, run-length encoded the same way (JSON floats round-trip exactly),
added to the thrust input (``f16rl compare``'s thrust step).

Encoding ``f16rl-replay-v1`` (log format 1.x, still read) was row-wise::

    u32 n_episodes
    n_episodes x {
        u64 episode, u32 context_id, u32 length, u32 n_ref_runs, u32 extra_len, u8 n_layers, u32 ref_len,
        f64[9] x0, f64[n_ref_runs] ref_values, u32[n_ref_runs] ref_starts,
        u8[n_layers * length] actions (layer-major, top layer first),
        u8[extra_len] extra (UTF-8 JSON: reference parameters, rng, dynamics changes)
    }
"""

from __future__ import annotations

import json
import math
import struct
from dataclasses import dataclass, field

import numpy as np

from f16rl.errors import LogError
from f16rl.model import states

STEPPERS = ("plant", "kernel-linear")
RETURN_RULES = ("next_abs_error", "none")

_BATCH_HEAD = struct.Struct("<I")
_EP_HEAD = struct.Struct("<QIIIIBI")

#: one episode's fixed part in a v2 replay batch (numpy packs it: no padding, 101 bytes)
REPLAY_ROW_DTYPE = np.dtype([("episode", "<u8"), ("context_id", "<u4"), ("length", "<u4"), ("n_ref_runs", "<u4"),
                             ("extra_len", "<u4"), ("n_layers", "u1"), ("ref_len", "<u4"),
                             ("x0", "<f8", (states.N_STATES,))])
assert REPLAY_ROW_DTYPE.itemsize == 101


def finite_json(value):
    """``value`` with every non-finite float replaced by None (Foxglove rejects NaN in JSON)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): finite_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite_json(v) for v in value]
    if isinstance(value, np.generic):
        return finite_json(value.item())
    if isinstance(value, np.ndarray):
        return finite_json(value.tolist())
    return value


def finite_members(d: dict) -> dict:
    """``d`` without its top-level members that are non-finite numbers (or None): a JSON
    schema types them as numbers (schemas.py), so a missing value is left out."""
    out = {}
    for k, v in d.items():
        if v is None:
            continue
        if isinstance(v, (float, np.floating)) and not math.isfinite(v):
            continue
        out[k] = v
    return out


def dumps(value) -> bytes:
    try:  # the common case has nothing to replace: skip the recursive walk
        return json.dumps(value, allow_nan=False, separators=(",", ":")).encode()
    except (ValueError, TypeError):
        return json.dumps(finite_json(value), allow_nan=False, separators=(",", ":")).encode()


@dataclass(frozen=True)
class EpisodeInfo:
    """What the run reports about one episode; ``episode`` and ``run_id`` are set by the Recorder."""

    kind: str  # "training", "evaluation" or "validation"
    stage: str  # e.g. "hrl/run0/q-delta_e"
    strategy: str  # "FRL", "HRL", "HRL+options", ...
    layer: str  # the layer that learns or is scored ("q-delta_e", "flat", ...)
    plant: str  # "linear" or "jsbsim"
    seed: int
    samples: int  # the stage's sample counter after this episode
    length: int  # steps played
    return_: float
    termination: str = "NONE"
    exploration: dict = field(default_factory=dict)  # epsilon/alpha summary (mean, min, max...)
    extra: dict = field(default_factory=dict)  # e.g. {"signal": "3211", "policy": "<attachment>"}

    def to_json(self, run_id: str, episode: int, t_start_ns: int, sim_time_s: float = 0.0) -> bytes:
        """The info message (format 3): a non-finite return is left out (schemas.EPISODE_SCHEMA)."""
        d = {
            "run_id": run_id, "episode": episode, "kind": self.kind, "stage": self.stage,
            "strategy": self.strategy, "layer": self.layer, "plant": self.plant,
            "seed": int(self.seed), "samples": int(self.samples), "length": int(self.length),
            "return": float(self.return_), "termination": str(self.termination),
            "t_start_ns": t_start_ns, "sim_time_s": float(sim_time_s), "exploration": self.exploration,
            "extra": self.extra,
        }
        if not math.isfinite(d["return"]):
            del d["return"]
        return dumps(d)


@dataclass(frozen=True)
class ReplayContext:
    """What stays fixed over the episodes of a stage: enough to turn action indices into commands.

    ``layers`` is ordered top first; the bottom layer's action value is the elevator command
    (deg), every other layer's action value is the reference of the layer below. ``tracked``
    names, per layer, the state of :mod:`f16rl.model.states` it tracks (error = reference - state).
    """

    plant: str
    layers: tuple[str, ...]
    tracked: tuple[str, ...]
    action_values: tuple[tuple[float, ...], ...]  # per layer: index -> command/reference value
    trim_digest: str = ""
    dt_s: float = states.DT_S
    dynamics: tuple[tuple[str, float], ...] = ()  # Dynamics fields at reset, as (name, value)
    velocity_hold: bool = True
    velocity_hold_gain: float = states.VELOCITY_HOLD_GAIN_LBF_PER_MPS  # lbf per m/s
    #: "plant": re-drive make_plant(plant, **plant_options); "kernel-linear": x+ = phi x + gam u
    #: summed in index order, as the compiled training kernels do (phi, gam given here)
    stepper: str = "plant"
    plant_options: tuple[tuple[str, object], ...] = ()
    phi: tuple[float, ...] = ()  # (81,) row-major RK4 state matrix, for stepper "kernel-linear"
    gam: tuple[float, ...] = ()  # (18,) row-major RK4 input matrix
    #: "next_abs_error": reward_k = -|r[k+1] - x[k+1][tracked top]|, summed in step order;
    #: "none": the return is not recomputed by replay
    return_rule: str = "next_abs_error"
    extra: tuple[tuple[str, object], ...] = ()

    def __post_init__(self) -> None:
        n = len(self.layers)
        if n == 0 or len(self.tracked) != n or len(self.action_values) != n:
            raise ValueError("ReplayContext needs one tracked state and one action table per layer")
        for name in self.tracked:
            if name not in states.STATE_NAMES:
                raise ValueError(f"tracked state {name!r} is not one of {states.STATE_NAMES}")
        object.__setattr__(self, "action_values", tuple(tuple(float(v) for v in t) for t in self.action_values))
        object.__setattr__(self, "dynamics", tuple((str(k), float(v)) for k, v in dict(self.dynamics).items()))
        object.__setattr__(self, "plant_options", tuple((str(k), v) for k, v in dict(self.plant_options).items()))
        object.__setattr__(self, "extra", tuple((str(k), v) for k, v in dict(self.extra).items()))
        object.__setattr__(self, "phi", tuple(float(v) for v in np.ravel(self.phi)))
        object.__setattr__(self, "gam", tuple(float(v) for v in np.ravel(self.gam)))
        if self.stepper not in STEPPERS:
            raise ValueError(f"stepper must be one of {STEPPERS} (got {self.stepper!r})")
        if self.stepper == "kernel-linear" and (len(self.phi) != 81 or len(self.gam) != 18):
            raise ValueError("stepper 'kernel-linear' needs phi (9x9) and gam (9x2)")
        if self.return_rule not in RETURN_RULES:
            raise ValueError(f"return_rule must be one of {RETURN_RULES} (got {self.return_rule!r})")

    def to_json(self, context_id: int) -> bytes:
        """The context message (format 3: ``action_values`` as [{"layer", "values"}], schemas.CONTEXT_SCHEMA)."""
        return dumps(
            {
                "id": context_id, "plant": self.plant, "layers": list(self.layers),
                "tracked": list(self.tracked),
                "action_values": [{"layer": lay, "values": list(t)} for lay, t in zip(self.layers, self.action_values)],
                "trim_digest": self.trim_digest, "dt_s": self.dt_s, "dynamics": dict(self.dynamics),
                "velocity_hold": self.velocity_hold, "velocity_hold_gain": self.velocity_hold_gain,
                "stepper": self.stepper, "plant_options": dict(self.plant_options), "phi": list(self.phi),
                "gam": list(self.gam), "return_rule": self.return_rule, "extra": dict(self.extra),
            }
        )

    @classmethod
    def from_json(cls, data: bytes) -> tuple[int, "ReplayContext"]:
        d = json.loads(data)
        # JSON floats are written with repr, which round-trips float64 exactly; formats 1-2
        # wrote action_values as a list of lists
        values = tuple(tuple(t["values"] if isinstance(t, dict) else t) for t in d["action_values"])
        return int(d["id"]), cls(
            plant=d["plant"], layers=tuple(d["layers"]), tracked=tuple(d["tracked"]),
            action_values=values, trim_digest=d["trim_digest"],
            dt_s=float(d["dt_s"]), dynamics=tuple(d["dynamics"].items()),
            velocity_hold=bool(d["velocity_hold"]), velocity_hold_gain=float(d["velocity_hold_gain"]),
            stepper=d["stepper"], plant_options=tuple(d["plant_options"].items()), phi=tuple(d["phi"]),
            gam=tuple(d["gam"]), return_rule=d["return_rule"], extra=tuple(d.get("extra", {}).items()),
        )


@dataclass(frozen=True)
class ReplayRecord:
    """Everything needed to play one episode again on a deterministic plant."""

    context: ReplayContext
    x0: np.ndarray  # (9,) initial state, deviation from trim
    actions: np.ndarray  # (n_layers, length) uint8, top layer first
    #: top layer reference r[k] per step index, k = 0..length (length + 1 values: the reward
    #: of step k uses r[k+1]) or 0..length-1
    reference: np.ndarray | None = None
    reference_params: dict | None = None  # generator parameters, when the reference is generated
    #: the same reference as run-length (values, start steps, total length): what a held-step
    #: generator gives directly, without building the per-step array
    reference_runs: tuple | None = None
    rng: dict | None = None  # random state used by the episode (e.g. SeedSequence entropy, spawn key)
    dynamics_changes: tuple = ()  # ((step, {field: value}), ...) applied before that step
    #: open-loop thrust command T_cmd (lbf) per step, shape (length,), added to the thrust
    #: input (velocity hold, if any, on top); None = no thrust command
    thrust_cmd: np.ndarray | None = None

    @property
    def length(self) -> int:
        return int(self.actions.shape[1])


@dataclass(frozen=True)
class DecodedReplay:
    episode: int
    context_id: int
    x0: np.ndarray
    actions: np.ndarray
    reference: np.ndarray | None
    extra: dict


def _rle(ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    # exact for any float64 signal (runs compare bits, so -0.0/0.0 and NaNs stay apart);
    # a held step signal shrinks to its few steps
    bits = np.ascontiguousarray(ref).view(np.uint64)
    change = np.flatnonzero(bits[1:] != bits[:-1]) + 1
    starts = np.concatenate(([0], change)).astype(np.uint32)
    return ref[starts].astype(np.float64), starts


def episode_parts(episode: int, context_id: int, rec: ReplayRecord) -> tuple:
    """One episode's (row, ref values, ref starts, actions bytes, extra bytes), checked."""
    actions = rec.actions
    if actions.dtype != np.uint8 or actions.ndim != 2 or actions.shape[0] != len(rec.context.layers):
        raise ValueError("ReplayRecord.actions must be uint8 of shape (n_layers, length)")
    n = actions.shape[1]
    values, starts, ref_len = np.empty(0), np.empty(0, np.uint32), 0
    if rec.reference_runs is not None:
        values, starts, ref_len = rec.reference_runs
        values = np.ascontiguousarray(values, dtype=np.float64)
        starts = np.ascontiguousarray(starts, dtype=np.uint32)
        if values.shape != starts.shape or ref_len not in (n, n + 1) or (starts.size and starts[0] != 0):
            raise ValueError("reference_runs must be (values, starts from 0, length n or n + 1)")
    elif rec.reference is not None:
        ref = np.asarray(rec.reference, dtype=np.float64)
        if ref.shape not in ((n,), (n + 1,)):
            raise ValueError(f"reference has shape {ref.shape}, expected ({n},) or ({n + 1},)")
        if ref.size:
            values, starts = _rle(ref)
            ref_len = ref.shape[0]
    extra = {}
    if rec.reference_params is not None:
        extra["reference_params"] = rec.reference_params
    if rec.reference is None and rec.reference_runs is None:
        extra["no_reference"] = True
    if rec.rng is not None:
        extra["rng"] = rec.rng
    if rec.dynamics_changes:
        extra["dynamics_changes"] = [[int(k), dict(d)] for k, d in rec.dynamics_changes]
    if rec.thrust_cmd is not None:
        thrust = np.ascontiguousarray(rec.thrust_cmd, dtype=np.float64)
        if thrust.shape != (n,) or not np.isfinite(thrust).all():
            raise ValueError(f"thrust_cmd must be {n} finite values (got shape {thrust.shape})")
        t_values, t_starts = _rle(thrust) if n else (np.empty(0), np.empty(0, np.uint32))
        extra["thrust_cmd_runs"] = {"values": t_values.tolist(), "starts": t_starts.tolist(), "length": n}
    extra_b = dumps(extra) if extra else b""
    x0 = np.ascontiguousarray(rec.x0, dtype=np.float64)
    if x0.shape != (states.N_STATES,):
        raise ValueError(f"x0 has shape {x0.shape}, expected ({states.N_STATES},)")
    row = (episode, context_id, n, len(values), len(extra_b), actions.shape[0], int(ref_len), x0)
    return row, values, starts, np.ascontiguousarray(actions).tobytes(), extra_b


def encode_rows(rows: np.ndarray, ref_values: np.ndarray, ref_starts: np.ndarray, actions, extra: bytes = b"",
                ros1: bool = False) -> bytes:
    """A v2 replay batch from its columns (``rows`` of REPLAY_ROW_DTYPE; the others concatenated
    over the episodes in row order; ``actions`` any bytes-like object); ``ros1``: in its ros1
    form (format 3.2: each variable-length column after its u32 count)."""
    values = np.ascontiguousarray(ref_values, dtype="<f8").tobytes()
    starts = np.ascontiguousarray(ref_starts, dtype="<u4").tobytes()
    if not ros1:
        return b"".join((_BATCH_HEAD.pack(rows.shape[0]), rows.tobytes(), values, starts, actions, extra))
    count = _BATCH_HEAD.pack
    return b"".join((count(rows.shape[0]), rows.tobytes(), count(len(values) // 8), values, count(len(starts) // 4),
                     starts, count(len(actions)), actions, count(len(extra)), extra))


def encode_parts(parts: list[tuple], ros1: bool = False) -> bytes:
    """A v2 replay batch of :func:`episode_parts` results (``ros1``: its format-3.2 ros1 form)."""
    rows = np.array([p[0] for p in parts], dtype=REPLAY_ROW_DTYPE)
    cat = np.concatenate
    return encode_rows(rows, cat([p[1] for p in parts]) if parts else np.empty(0),
                       cat([p[2] for p in parts]) if parts else np.empty(0, np.uint32),
                       b"".join(p[3] for p in parts), b"".join(p[4] for p in parts), ros1)


def encode_episode(episode: int, context_id: int, rec: ReplayRecord) -> bytes:
    """One episode in the v1 row layout (format 1.x; kept to test reading old logs)."""
    (ep, cid, n, n_runs, n_extra, n_layers, ref_len, x0), values, starts, acts, extra_b = \
        episode_parts(episode, context_id, rec)
    return b"".join((_EP_HEAD.pack(ep, cid, n, n_runs, n_extra, n_layers, ref_len), x0.tobytes(),
                     values.tobytes(), starts.tobytes(), acts, extra_b))


def encode_batch(parts: list[bytes]) -> bytes:
    """A v1 replay batch of :func:`encode_episode` results."""
    return _BATCH_HEAD.pack(len(parts)) + b"".join(parts)


def thrust_cmd_of(extra: dict, n: int) -> np.ndarray | None:
    """The open-loop thrust command (lbf per step) a decoded replay's extra carries, or None."""
    runs = extra.get("thrust_cmd_runs")
    if runs is None:
        return None
    try:
        values = np.asarray(runs["values"], dtype=np.float64)
        starts = np.asarray(runs["starts"], dtype=np.int64)
        length = int(runs["length"])
        if values.shape != starts.shape or length != n or (starts.size and starts[0] != 0):
            raise ValueError("runs do not cover the episode")
        return np.repeat(values, np.diff(np.concatenate((starts, [length]))))
    except (KeyError, TypeError, ValueError) as exc:
        raise _corrupt(f"thrust_cmd_runs: {exc}") from None


def _corrupt(exc) -> LogError:
    return LogError(f"corrupt replay record ({exc})")


class ReplayBatch:
    """One replay batch message, parsed down to per-episode offsets (nothing else decoded);
    version 2 in either form (``ros1``: the format-3.2 ros1 message, module docstring)."""

    def __init__(self, data: bytes, version: int) -> None:
        self.data, self.version = data, version
        self.ros1 = False
        try:
            if version == 1:
                self._parse_v1(data)
            elif version == 2:
                self._parse_v2(data)
            else:
                raise ValueError(f"unknown replay encoding version {version}")
        except (struct.error, ValueError, TypeError) as exc:
            raise _corrupt(exc) from None

    def _parse_v2(self, data: bytes) -> None:
        (count,) = _BATCH_HEAD.unpack_from(data, 0)
        off = _BATCH_HEAD.size
        rows = np.frombuffer(data, REPLAY_ROW_DTYPE, count, off)
        off += rows.nbytes
        runs = rows["n_ref_runs"].astype(np.int64)
        acts = rows["n_layers"].astype(np.int64) * rows["length"].astype(np.int64)
        extra = rows["extra_len"].astype(np.int64)

        def starts(sizes, base):  # exclusive cumulative sums, shifted to ``base``
            out = np.empty(count + 1, np.int64)
            out[0] = base
            np.cumsum(sizes, out=out[1:])
            out[1:] += base
            return out

        n_runs, n_acts, n_extra = int(runs.sum()), int(acts.sum()), int(extra.sum())
        bare = off + 12 * n_runs + n_acts + n_extra
        # the ros1 form: a u32 count before each of the four columns after the rows
        ros1 = len(data) == bare + 4 * _BATCH_HEAD.size
        if ros1:
            counts = (n_runs, n_runs, n_acts, n_extra)
            at = (off, off + 4 + 8 * n_runs, off + 8 + 12 * n_runs, off + 12 + 12 * n_runs + n_acts)
            for k, (want, pos) in enumerate(zip(counts, at)):
                if _BATCH_HEAD.unpack_from(data, pos)[0] != want:
                    raise ValueError(f"ros1 array count {k + 1} does not match the episode rows")
        c = _BATCH_HEAD.size if ros1 else 0
        v = starts(8 * runs, off + c)
        s = starts(4 * runs, off + 2 * c + 8 * n_runs)
        a = starts(acts, off + 3 * c + 12 * n_runs)
        e = starts(extra, int(a[-1]) + c)
        if int(e[-1]) != len(data):
            raise ValueError(f"{len(data) - int(e[-1])} stray bytes")
        self.rows = rows
        self.ros1 = ros1
        self._off = (v[:-1], s[:-1], a[:-1], e[:-1])

    def _parse_v1(self, data: bytes) -> None:
        (count,) = _BATCH_HEAD.unpack_from(data, 0)
        off = _BATCH_HEAD.size
        rows = np.zeros(count, REPLAY_ROW_DTYPE)
        offs = np.zeros((4, count), np.int64)
        self._spans = []
        for i in range(count):
            head = _EP_HEAD.unpack_from(data, off)
            ep, cid, n, n_runs, n_extra, n_layers, ref_len = head
            start = off
            off += _EP_HEAD.size
            rows[i] = (ep, cid, n, n_runs, n_extra, n_layers, ref_len,
                       np.frombuffer(data, np.float64, states.N_STATES, off))
            off += 8 * states.N_STATES
            offs[:, i] = (off, off + 8 * n_runs, off + 12 * n_runs, off + 12 * n_runs + n_layers * n)
            off += 12 * n_runs + n_layers * n + n_extra
            self._spans.append((start, off))
        if off != len(data):
            raise ValueError(f"{len(data) - off} stray bytes")
        self.rows = rows
        self._off = tuple(offs)

    @property
    def episodes(self) -> np.ndarray:
        return self.rows["episode"]

    def __len__(self) -> int:
        return int(self.rows.shape[0])

    def decode(self, i: int) -> DecodedReplay:
        r = self.rows[i]
        n, n_runs, n_layers = int(r["length"]), int(r["n_ref_runs"]), int(r["n_layers"])
        n_extra, ref_len = int(r["extra_len"]), int(r["ref_len"])
        v, s, a, e = (int(o[i]) for o in self._off)
        d = self.data
        try:
            values = np.frombuffer(d, "<f8", n_runs, v)
            starts = np.frombuffer(d, "<u4", n_runs, s).astype(np.int64)
            actions = np.frombuffer(d, np.uint8, n_layers * n, a).reshape(n_layers, n).copy()
            extra = json.loads(d[e:e + n_extra]) if n_extra else {}
            ref = None
            if not extra.get("no_reference"):
                ref = np.repeat(values, np.diff(np.concatenate((starts, [ref_len]))))
        except ValueError as exc:
            raise _corrupt(exc) from None
        return DecodedReplay(int(r["episode"]), int(r["context_id"]), np.array(r["x0"], dtype=np.float64),
                             actions, ref, extra)

    def subset(self, keep: np.ndarray) -> bytes | None:
        """The batch re-encoded (same version) with only the episodes where ``keep`` is true."""
        idx = np.flatnonzero(keep)
        if idx.size == 0:
            return None
        d = self.data
        if self.version == 1:
            return encode_batch([d[self._spans[i][0]:self._spans[i][1]] for i in idx])
        rows = self.rows
        v, s, a, e = self._off

        def cut(off, size):
            return b"".join(d[int(off[i]):int(off[i]) + int(size[i])] for i in idx)

        runs = rows["n_ref_runs"].astype(np.int64)
        sub = rows[idx].copy()
        return encode_rows(sub, np.frombuffer(cut(v, 8 * runs), "<f8"), np.frombuffer(cut(s, 4 * runs), "<u4"),
                           cut(a, rows["n_layers"].astype(np.int64) * rows["length"]),
                           cut(e, rows["extra_len"].astype(np.int64)), self.ros1)


def scan_batch(data: bytes) -> list[tuple[int, int]]:
    """(episode, offset) of every episode in a v1 batch, reading only the fixed headers."""
    out = []
    try:
        (count,) = _BATCH_HEAD.unpack_from(data, 0)
        off = _BATCH_HEAD.size
        for _ in range(count):
            ep, _cid, n, n_runs, n_extra, n_layers, _ref_len = _EP_HEAD.unpack_from(data, off)
            out.append((ep, off))
            off += _EP_HEAD.size + 8 * states.N_STATES + 12 * n_runs + n_layers * n + n_extra
        if off != len(data):
            raise ValueError(f"{len(data) - off} stray bytes")
    except (struct.error, ValueError) as exc:
        raise _corrupt(exc) from None
    return out
