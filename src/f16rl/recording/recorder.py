"""The one recording path of every f16rl run: ``Recorder`` writes logs/<run-id>/run.mcap.

The file (mcapfile.py) is written as a stream of zstd-compressed chunks, each followed by its
MessageIndex records, one chunk per flush, and flushed after every episode, or after every
batch of episodes that completed together (a bulk delivery of the compiled trainer), so a
run killed at any moment leaves every completed episode readable by MCAP's stream reader
and by ``f16rl logs recover``. A clean close (also on an exception or Ctrl-C, through the
context manager) writes the summary and index, which Foxglove's indexed reader needs.

Log and publish times are nanoseconds since the Unix epoch: the run's start
(``log_time_origin_ns``, run metadata) plus simulated time, episodes laid back to back with
:data:`~f16rl.recording.schemas.EPISODE_GAP_NS` between them. Messages are written in
log-time order: a flush writes the replay batch, then per episode its info and its series
rows; contexts and events come before the episodes after them. Flights recorded in a
:meth:`Recorder.flights` block (the paper's validation flights, its flight logs) are laid out
side by side: flight k of every controller (the same task, :func:`~f16rl.recording.schemas.flight_slot`)
starts at one log time, so that a viewer overlays them, and each task's flights follow the
longest of the task before; they are written when the block ends, task by task, in log-time
order (one chunk per task).
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import hashlib
import io
import json
import math
import os
import re
import struct
import subprocess
import time
import zipfile
from dataclasses import replace
from importlib import metadata as _md
from pathlib import Path

import numpy as np
from mcap.writer import CompressionType, Writer

from f16rl.errors import LogError
from f16rl.recording import schemas as S
from f16rl.recording.mcapfile import MSG_HEAD, MSG_OVERHEAD, LogWriter
from f16rl.recording.records import (REPLAY_ROW_DTYPE, EpisodeInfo, ReplayContext, ReplayRecord, dumps, encode_parts,
                                     episode_parts, finite_members)
from f16rl.recording.series import column_notes, column_units, series_digest

_ZERO_X0 = np.zeros(9)
_BATCH_HEAD = struct.Struct("<I")
#: the ros1 form's count of a column that is empty (a trainer batch's extras)
_NO_EXTRA = _BATCH_HEAD.pack(0)
#: a records.REPLAY_ROW_DTYPE row with x0 = 0 (the trim): 72 pad bytes are zeros
_ROW_TRIM = struct.Struct("<QIIIIBI72x")
assert _ROW_TRIM.size == REPLAY_ROW_DTYPE.itemsize

_MSG_HEAD = MSG_HEAD

_PACKAGES = ("f16rl", "numpy", "numba", "jsbsim", "mcap", "zstandard", "lz4", "scipy", "gymnasium", "control")


def make_run_id(what: str, seed: int, now: _dt.datetime | None = None) -> str:
    """A run id that says what ran, with which seed and when (UTC): ``paper-quick_s0_20261213T214120Z``."""
    now = now or _dt.datetime.now(_dt.timezone.utc)
    slug = re.sub(r"[^A-Za-z0-9.+-]+", "-", what).strip("-") or "run"
    return f"{slug}_s{int(seed)}_{now.astimezone(_dt.timezone.utc):%Y%m%dT%H%M%SZ}"


def run_log_path(run_id: str, root: str | os.PathLike = "logs") -> Path:
    return Path(root) / run_id / "run.mcap"


def new_run_dir(what: str, seed: int, root: str | os.PathLike = "logs", *, create: bool = True) -> tuple[str, Path]:
    """A fresh ``<root>/<run id>`` folder (run id from :func:`make_run_id`): two runs started
    in the same second get ``-1``, ``-2``... suffixes, so no run ever overwrites another.
    With ``create`` the folder is made here (atomically claimed); otherwise only named."""
    root = Path(root)
    base = make_run_id(what, seed)
    run_id, k = base, 0
    while True:
        run_dir = root / run_id
        try:
            if create:
                run_dir.mkdir(parents=True)
            elif run_dir.exists():
                raise FileExistsError(run_dir)
            return run_id, run_dir
        except FileExistsError:
            if not os.path.lexists(run_dir):
                # not this run id but a parent that exists without being a folder (a dangling
                # link, a file): every other id would fail the same way, so say so once
                raise _not_a_folder(run_dir.parent) from None
            k += 1
            run_id = f"{base}-{k}"


def _not_a_folder(path: Path) -> OSError:
    """NotADirectoryError naming the first part of ``path`` that exists and is no folder."""
    import errno

    for p in reversed((path, *path.parents)):
        if os.path.lexists(p) and not p.is_dir():
            what = "a link to nothing" if p.is_symlink() and not p.exists() else "not a folder"
            return NotADirectoryError(errno.ENOTDIR, what, str(p))
    return NotADirectoryError(errno.ENOTDIR, "not a folder", str(path))


def package_versions() -> dict[str, str]:
    out = {}
    for name in _PACKAGES:
        try:
            out[name] = _md.version(name)
        except _md.PackageNotFoundError:
            out[name] = "absent"
    return out


def git_revision(cwd: str | os.PathLike | None = None) -> str:
    """HEAD of the source tree (with '+dirty' for uncommitted changes), or 'unknown'."""
    cwd = cwd or Path(__file__).resolve().parent
    try:
        rev = subprocess.run(["git", "rev-parse", "HEAD"], cwd=cwd, capture_output=True, text=True, timeout=5)
        if rev.returncode != 0:
            return "unknown"
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=cwd,
                               capture_output=True, text=True, timeout=5)
        return rev.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def file_digest(path: str | os.PathLike) -> str:
    return "sha256:" + hashlib.sha256(Path(path).read_bytes()).hexdigest()


#: member suffixes of a sparse float array in a compressed npz (see npz_bytes)
SPARSE_MASK, SPARSE_VALUES, SPARSE_SHAPE = ".nonzero_mask", ".nonzero_values", ".shape"


def npz_bytes(arrays: dict[str, np.ndarray], compressed: bool = False) -> bytes:
    """npz bytes, ``compressed``: integer members deflated at level 1 (np.load reads it; MCAP
    never compresses attachments itself), dense float members stored, and a float member
    that is mostly zeros (an early Q-table) stored sparse as three members ``<k>.nonzero_mask``
    (np.packbits of ``a != 0`` over the flattened array), ``<k>.nonzero_values`` (those
    elements, in order) and ``<k>.shape``: deflating a 3 MB table of zeros cost ~8 ms here,
    the mask ~0.5 ms. :func:`unpack_sparse` (used by the log reader) restores ``<k>``."""
    buf = io.BytesIO()
    if not compressed:
        np.savez(buf, **arrays)
        return buf.getvalue()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED, compresslevel=1) as z:
        def put(name, v, kind):
            member = io.BytesIO()
            np.lib.format.write_array(member, v, allow_pickle=False)
            z.writestr(zipfile.ZipInfo(name + ".npy", (1980, 1, 1, 0, 0, 0)), member.getvalue(), compress_type=kind,
                       compresslevel=1)

        for k, v in arrays.items():
            v = np.asanyarray(v)
            if v.dtype.kind == "f" and v.size > 4096:
                nz = v != 0
                if np.count_nonzero(nz) <= v.size // 2:
                    put(k + SPARSE_MASK, np.packbits(nz, axis=None), zipfile.ZIP_STORED)
                    put(k + SPARSE_VALUES, v[nz], zipfile.ZIP_STORED)
                    put(k + SPARSE_SHAPE, np.array(v.shape, np.int64), zipfile.ZIP_STORED)
                    continue
                put(k, v, zipfile.ZIP_STORED)  # dense floats deflate by ~10 % at ~40 MB/s: stored
                continue
            put(k, v, zipfile.ZIP_DEFLATED)
    return buf.getvalue()


def unpack_sparse(arrays: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """``arrays`` with every sparse member triple of :func:`npz_bytes` turned back into its array."""
    out = {}
    for k, v in arrays.items():
        if k.endswith(SPARSE_MASK):
            base = k[: -len(SPARSE_MASK)]
            shape = tuple(int(x) for x in arrays[base + SPARSE_SHAPE])
            size = int(np.prod(shape))
            vals = arrays[base + SPARSE_VALUES]
            mask = np.unpackbits(v, count=size).astype(bool)
            full = np.zeros(size, dtype=vals.dtype)
            full[mask] = vals
            out[base] = full.reshape(shape)
        elif not (k.endswith(SPARSE_VALUES) or k.endswith(SPARSE_SHAPE)):
            out[k] = v
    return out


class _McapWriter:
    """mcap's own ``Writer`` (chunked, one chunk per flush) behind :class:`~f16rl.recording.mcapfile.LogWriter`'s
    interface: the reference path (``Recorder(..., reference_writer=True)``), message by message."""

    def __init__(self, stream, *, profile: str, library: str) -> None:
        self._w = Writer(stream, chunk_size=1 << 40, compression=CompressionType.ZSTD, enable_data_crcs=True)
        self._w.start(profile=profile, library=library)
        self.register_schema = self._w.register_schema
        self.register_channel = self._w.register_channel
        self.add_metadata = self._w.add_metadata

    def flush(self, may_store: bool = False) -> None:
        self._w.flush()

    def add_attachment(self, create_time, log_time, name, media_type, data) -> None:
        self._w.flush()
        self._w.add_attachment(create_time, log_time, name, media_type, data)

    def add_messages(self, msgs) -> None:
        for ch, t, data in msgs:
            self._w.add_message(ch, t, data, t)

    def add_packed(self, parts: list[bytes], size: int, index, n: int, t_min: int, t_max: int) -> None:
        records = b"".join(parts)
        for off in sorted(o for _times, offsets in index.values() for o in offsets):
            _, length, ch, seq, t, pub = MSG_HEAD.unpack_from(records, off)
            self._w.add_message(ch, t, records[off + MSG_OVERHEAD:off + 9 + length], pub, seq)

    def add_rows(self, ch: int, times: np.ndarray, table: np.ndarray) -> None:
        for t, row in zip(times.tolist(), table):
            self._w.add_message(ch, t, row.tobytes(), t)

    def finish(self) -> None:
        self._w.finish()


def _origin_now() -> int:
    """The run's log-time origin: now, in whole milliseconds since the Unix epoch, as ns."""
    return time.time_ns() // 1_000_000 * 1_000_000


class Recorder:
    """Context manager writing one run's MCAP log.

    ``run_meta`` is stored as metadata; its keys ``run_id``, ``config`` (dict of sections),
    ``trim_digest`` (or ``trim_path``, digested here) and ``git_revision`` are recognised,
    every other value is stored as text (JSON for non-strings). ``log_time_origin_ns`` (default:
    now) is the log time of the run's simulated time 0, in ns since the Unix epoch.
    ``reference_writer=True`` writes through mcap's own ``Writer`` (message by message: slower,
    the same messages; kept as a reference for tests).
    """

    @classmethod
    def for_run(cls, what: str, seed: int, run_meta: dict | None = None, root: str | os.PathLike = "logs",
                **kwargs) -> "Recorder":
        """The recorder of a new run: ``<root>/<run id>/run.mcap`` with a run id from :func:`make_run_id`."""
        run_id, run_dir = new_run_dir(what, seed, root)
        return cls(run_dir / "run.mcap", {**(run_meta or {}), "run_id": run_id, "seed": int(seed)}, **kwargs)

    def __init__(self, path: str | os.PathLike, run_meta: dict | None = None, *, reference_writer: bool = False,
                 log_time_origin_ns: int | None = None, store_series: bool = True):
        self.path = Path(path)
        #: False: an episode's 100 Hz series is not written, only its digest (info ``extra.series``:
        #: ``sha256`` and ``columns``, series.series_digest), which replay checks; a paper run's
        #: run.mcap, whose flights' series are in the flight logs beside it (docs/viewer.md)
        self.store_series = bool(store_series)
        meta = dict(run_meta or {})
        self.run_id = str(meta.pop("run_id", self.path.parent.name or self.path.stem))
        self._batch_depth = 0
        self._closed = False
        self._episode = 0
        self._origin = int(_origin_now() if log_time_origin_ns is None else log_time_origin_ns)
        if self._origin < 0:
            raise ValueError("log_time_origin_ns must be >= 0")
        self._t_ns = self._origin
        self._contexts: list[ReplayContext] = []
        self._ctx_by_id: dict[int, tuple[ReplayContext, int]] = {}
        self._episode_channels: dict[tuple, int] = {}
        self._series_channels: dict[tuple, int] = {}
        self._series_schemas: dict[bytes, int] = {}
        self._series_names: set[str] = set()
        self._topics: set[str] = set()
        self._pending: list[tuple] = []  # records.episode_parts of the episodes not yet written
        #: what follows their replay batch, in log-time order: ("m", channel, t, data) or ("r", channel, times, table)
        self._pending_msgs: list[tuple] = []
        self._pending_t_ns = 0
        self._info_tmpl: dict[tuple, tuple[str, int, str]] = {}
        self._info_tmpl_finite: dict[tuple, str] = {}  # the same with the return as %r
        self._dt_ns: dict[int, tuple[ReplayContext, int]] = {}
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            self._file = open(self.path, "wb")
        except OSError as exc:
            raise LogError(f"cannot write log {self.path}: {exc.strerror}") from None
        library = f"f16rl {package_versions()['f16rl']}"
        self._w = (_McapWriter if reference_writer else LogWriter)(self._file, profile=S.PROFILE, library=library)
        self._sid_episode = self._w.register_schema(S.SCHEMA_EPISODE, S.SCHEMA_ENCODING_JSON, S.EPISODE_JSON_SCHEMA)
        self._ch_context = self._channel(S.TOPIC_CONTEXT, S.SCHEMA_CONTEXT, S.SCHEMA_ENCODING_JSON,
                                         S.CONTEXT_JSON_SCHEMA, S.ENCODING_JSON)
        self._ch_event = self._channel(S.TOPIC_EVENT, S.SCHEMA_EVENT, S.SCHEMA_ENCODING_JSON,
                                       S.EVENT_JSON_SCHEMA, S.ENCODING_JSON)
        self._ch_replay = self._channel(S.TOPIC_REPLAY, S.SCHEMA_REPLAY, S.SCHEMA_ENCODING_REPLAY,
                                        S.REPLAY_DEFINITION, S.ENCODING_REPLAY)
        #: a flights block's buffered flights (None outside one), and its flight-table channels
        self._flights: list | None = None
        self._flight_tables: dict[tuple[str, str], int] = {}
        self._sid_flights: int | None = None
        self._clocks: dict[tuple, int] = {}
        self._sid_clock: int | None = None
        config = meta.pop("config", {})
        trim_path = meta.pop("trim_path", None)
        if trim_path is not None and "trim_digest" not in meta:
            try:
                meta["trim_digest"] = file_digest(trim_path)
            except OSError as exc:
                raise LogError(f"cannot read trim file {trim_path}: {exc.strerror}") from None
        run = {
            "format_version": S.FORMAT_VERSION, "run_id": self.run_id,
            "created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            "log_time_origin_ns": str(self._origin),
            "git_revision": str(meta.pop("git_revision", git_revision())),
            "trim_digest": str(meta.pop("trim_digest", "")),
            "package_versions": json.dumps(package_versions()),
        }
        run.update({str(k): v if isinstance(v, str) else dumps(v).decode() for k, v in meta.items()})
        self._w.add_metadata(S.METADATA_RUN, run)
        self._w.add_metadata(S.METADATA_CONFIG, {str(k): v if isinstance(v, str) else dumps(v).decode()
                                                 for k, v in dict(config).items()})
        self._w.flush()

    # -- lifecycle -----------------------------------------------------------------
    def __enter__(self) -> "Recorder":
        self._guard()
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        status = "complete" if exc_type is None else (
            "interrupted" if issubclass(exc_type, KeyboardInterrupt) else f"error: {exc_type.__name__}")
        self.close(status)

    def close(self, status: str = "complete") -> None:
        """Write the summary and index; idempotent."""
        if self._closed:
            return
        self._write_pending()
        self._w.add_metadata(S.METADATA_END, {"status": status, "episodes": str(self._episode)})
        self._w.finish()
        self._file.close()
        self._closed = True

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def episodes_written(self) -> int:
        return self._episode

    @property
    def log_time_origin_ns(self) -> int:
        return self._origin

    def _guard(self) -> None:
        if self._closed:
            raise LogError(f"recorder for {self.path} is already closed")

    def _channel(self, topic, schema_name, schema_encoding, schema, encoding, metadata=None) -> int:
        sid = self._w.register_schema(schema_name, schema_encoding, schema)
        self._topics.add(topic)
        return self._w.register_channel(topic, encoding, sid, metadata or {})

    def _unique_topic(self, topic: str) -> str:
        base, k = topic, 2
        while topic in self._topics:
            topic, k = f"{base}_{k}", k + 1
        self._topics.add(topic)
        return topic

    def _episode_channel(self, kind: str, plant: str, strategy: str, layer: str) -> int:
        """The info channel of one kind of flight (``/<kind>/<plant>/<strategy>/<layer>/episodes``)."""
        key = (kind, plant, strategy, layer)
        ch = self._episode_channels.get(key)
        if ch is None:
            topic = self._unique_topic(S.episodes_topic(*key))
            ch = self._episode_channels[key] = self._w.register_channel(topic, S.ENCODING_JSON, self._sid_episode, {})
        return ch

    # -- writing -------------------------------------------------------------------
    @contextlib.contextmanager
    def batch(self):
        """Episodes recorded inside share one replay message and one flush (they complete together)."""
        self._guard()
        self._batch_depth += 1
        try:
            yield self
        finally:
            self._batch_depth -= 1
            if self._batch_depth == 0 and not self._closed:
                self._write_pending()

    def _write_pending(self) -> None:
        """The pending episodes into the chunk, then one flush (chunk, message indexes, file
        flushed): a reader (and recover) counts an episode only when its info is there, and then
        its replay is too."""
        self._queue_pending()
        self._w.flush()

    def _queue_pending(self) -> None:
        """The pending episodes' replay batch, then their infos and series rows in log-time
        order, into the open chunk (no flush)."""
        w = self._w
        if self._pending:
            w.add_messages([(self._ch_replay, self._pending_t_ns, encode_parts(self._pending, ros1=True))])
            self._pending = []
        msgs = []
        for item in self._pending_msgs:
            if item[0] == "m":
                msgs.append(item[1:])
                continue
            if msgs:
                w.add_messages(msgs)
                msgs = []
            w.add_rows(*item[1:])
        if msgs:
            w.add_messages(msgs)
        self._pending_msgs = []

    def _context_id(self, ctx: ReplayContext) -> int:
        # by identity first: callers reuse one context object per stage, and hashing it
        # (its tables) on every episode would cost more than the rest of the record
        hit = self._ctx_by_id.get(id(ctx))
        if hit is not None and hit[0] is ctx:
            return hit[1]
        for cid, known in enumerate(self._contexts):
            if known == ctx:
                break
        else:
            cid = len(self._contexts)
            self._contexts.append(ctx)
            # at the start of the pending episodes (it comes before their replay batch in the file)
            t = self._pending_t_ns if self._pending else self._t_ns
            self._w.add_messages([(self._ch_context, t, ctx.to_json(cid))])
        self._ctx_by_id[id(ctx)] = (ctx, cid)
        return cid

    def _sim_s(self, t_ns: int) -> float:
        return (t_ns - self._origin) / 1e9

    def episode(self, info: EpisodeInfo, replay: ReplayRecord,
                series: dict[str, np.ndarray] | None = None) -> int:
        """Record one finished episode; returns its index in the run (what ``replay --episode`` takes)."""
        self._guard()
        if info.kind not in S.EPISODE_KINDS:
            raise ValueError(f"episode kind {info.kind!r} is not one of {S.EPISODE_KINDS}")
        ep = self._episode
        t0 = self._t_ns
        cid = self._context_id(replay.context)
        dt_ns = int(round(replay.context.dt_s * 1e9))
        parts = episode_parts(ep, cid, replay)
        if series is not None and not self.store_series:
            names, table = self._table(info, ep, replay.context, series)
            digest = {"sha256": series_digest(names[2:], table[:, 2:].T), "columns": list(names[2:])}
            info = replace(info, extra={**(info.extra or {}), "series": digest})
            series = None
        if self._flights is not None:  # laid out and written when the block ends
            table = self._series_table(info, ep, replay.context, series) if series is not None else None
            steps = max(info.length, replay.length, 1)
            slot = S.flight_slot(info.kind, info.plant, replay.context.tracked[0], info.extra)
            self._flights.append((ep, info, parts, table, dt_ns, steps, slot, replay.context))
            self._episode += 1
            return ep
        rows = self._series(info, ep, t0, dt_ns, replay.context, series) if series is not None else None
        ch = self._episode_channel(info.kind, info.plant, info.strategy, info.layer)
        if not self._pending:
            self._pending_t_ns = t0
        self._pending.append(parts)
        self._pending_msgs.append(("m", ch, t0, self._info_json(info, ep, t0)))
        if rows is not None:
            self._pending_msgs.append(rows)
        self._episode += 1
        self._t_ns = t0 + max(info.length, replay.length, 1) * dt_ns + S.EPISODE_GAP_NS
        if self._batch_depth == 0:
            self._write_pending()
        return ep

    def compact_episode(self, ctx: ReplayContext, key: tuple, samples: int, ret: float, termination: str,
                        extra_json: str, actions: np.ndarray, ref_values: np.ndarray, ref_starts: np.ndarray,
                        ref_len: int) -> int:
        """:meth:`episode` for the hot training loop, without the intermediate record objects.

        ``key = (kind, stage, strategy, layer, plant, seed)``; ``actions`` (n_layers, n) uint8
        C-contiguous, top layer first; the reference as runs (values f64, starts u32 from 0);
        x0 is the trim (zeros). Writes the same bytes :meth:`episode` would."""
        self._guard()
        ep = self._episode
        t0 = self._t_ns
        hit = self._ctx_by_id.get(id(ctx))
        cid = hit[1] if hit is not None and hit[0] is ctx else self._context_id(ctx)
        n_layers, n = actions.shape
        if actions.dtype != np.uint8 or n_layers != len(ctx.layers):
            raise ValueError("actions must be uint8 of shape (n_layers, length)")
        rep = ((ep, cid, n, ref_values.shape[0], 0, n_layers, ref_len, _ZERO_X0), ref_values, ref_starts,
               actions.tobytes(), b"")
        tmpl, ch, _ = self._info_template(key)
        ret = float(ret)
        ret_member = f'"return":{ret!r},' if math.isfinite(ret) else ""
        info = (tmpl % (ep, samples, n, ret_member, termination, t0, self._sim_s(t0), extra_json)).encode()
        self._episode = ep + 1
        self._t_ns = t0 + max(n, 1) * self._dt_ns_of(ctx) + S.EPISODE_GAP_NS
        if not self._pending:
            self._pending_t_ns = t0
        self._pending.append(rep)
        self._pending_msgs.append(("m", ch, t0, info))
        if self._batch_depth == 0:
            self._write_pending()
        return ep

    def bulk_episodes(self, ctx: ReplayContext, key: tuple, lengths: list[int], samples: list[int],
                      returns: list[float], terminations: list[str], extras: list[str], actions,
                      ref_values: bytes, ref_starts: bytes, ref_runs: list[int]) -> int:
        """Episodes that completed together (a trainer's kernel call), written as one columnar
        replay message (records.py) and one info per episode from a string template, then one
        flush. Returns the index of the first.

        ``key = (kind, stage, strategy, layer, plant, seed)``; per episode: ``lengths`` steps,
        ``samples`` stage sample counter after it, ``returns``, ``terminations`` (names, no
        JSON escaping needed), ``extras`` (JSON object text, trusted as is), ``ref_runs``
        (runs of its reference, which has length + 1 values); ``actions``: every episode's
        (n_layers, length) uint8 block, top layer first, concatenated (bytes-like);
        ``ref_values``/``ref_starts``: the runs' f64 values and u32 starts, concatenated. x0 is
        the trim (zeros). Per episode only a few small Python calls run (row pack, info
        template, message head): numpy's per-call overhead is larger than that for batches
        of a few episodes."""
        self._guard()
        k = len(lengths)
        if k == 0:
            return self._episode
        hit = self._ctx_by_id.get(id(ctx))
        cid = hit[1] if hit is not None and hit[0] is ctx else self._context_id(ctx)
        n_layers = len(ctx.layers)
        n_runs = sum(ref_runs)
        n_actions = sum(map(len, actions)) if isinstance(actions, list) else len(actions)
        if n_actions != n_layers * sum(lengths) or len(ref_values) != 8 * n_runs or len(ref_starts) != 4 * n_runs:
            raise ValueError("bulk_episodes: actions or reference runs do not match the lengths")
        if self._pending or self._pending_msgs:
            self._queue_pending()  # episodes queued before these stay before them
        tmpl, ch_e, _ = self._info_tmpl.get(key) or self._info_template(key)
        if all(map(math.isfinite, returns)):  # the return rendered by the template itself
            tmpl = self._info_tmpl_finite[key]
        else:
            returns = [f'"return":{r!r},' if math.isfinite(r) else "" for r in returns]
        ep0 = self._episode
        t0 = self._t_ns
        step, gap, origin = self._dt_ns_of(ctx), S.EPISODE_GAP_NS, self._origin
        # the replay batch's ros1 form (records.py): the v2 columns, each after its u32 count
        size = 5 * _BATCH_HEAD.size + REPLAY_ROW_DTYPE.itemsize * k + len(ref_values) + len(ref_starts) + n_actions
        head = [_MSG_HEAD.pack(5, MSG_OVERHEAD - 9 + size, self._ch_replay, 0, t0, t0), _BATCH_HEAD.pack(k)]
        rows, infos, times, offsets, t = self._bulk_parts(tmpl, ch_e, cid, n_layers, ep0, t0, step, gap, origin,
                                                          lengths, samples, returns, terminations, extras, ref_runs,
                                                          MSG_OVERHEAD + size)
        parts = head + rows
        count = _BATCH_HEAD.pack(n_runs)
        parts += (count, ref_values, count, ref_starts, _BATCH_HEAD.pack(n_actions))
        if isinstance(actions, list):
            parts += actions
        else:
            parts.append(actions)
        parts.append(_NO_EXTRA)
        parts += infos
        self._episode = ep0 + k
        self._t_ns = t
        w = self._w
        end = offsets[-1] + len(infos[-1]) + MSG_OVERHEAD
        w.add_packed(parts, end, {self._ch_replay: ([t0], [0]), ch_e: (times, offsets)}, k + 1, t0, times[-1])
        if self._batch_depth == 0:
            w.flush(may_store=True)  # a chunk of near-random actions may be stored (mcapfile.py)
        return ep0

    @staticmethod
    def _bulk_parts(tmpl, ch_e, cid, n_layers, ep, t, step, gap, origin, lengths, samples, returns, terminations,
                    extras, ref_runs, off):
        """The episodes' replay rows, info messages (head, body), their log times and offsets, one
        by one (~3 us per episode here: numpy's per-call overhead made a vectorised version slower
        up to 128 episodes)."""
        pack_row, pack_msg, head = _ROW_TRIM.pack, _MSG_HEAD.pack, MSG_OVERHEAD - 9
        rows, infos, times, offsets = [], [], [], []
        for n, smp, ret, term, extra, runs in zip(lengths, samples, returns, terminations, extras, ref_runs):
            rows.append(pack_row(ep, cid, n, runs, 0, n_layers, n + 1))
            body = (tmpl % (ep, smp, n, ret, term, t, (t - origin) / 1e9, extra)).encode()
            infos += (pack_msg(5, head + len(body), ch_e, 0, t, t), body)
            times.append(t)
            offsets.append(off)
            off += MSG_OVERHEAD + len(body)
            ep += 1
            t += (n if n > 1 else 1) * step + gap
        return rows, infos, times, offsets, t

    def _info_template(self, key: tuple) -> tuple[str, int, str]:
        """(the %-template of an episode info, its channel, the template's fixed prefix): the
        fields fixed over a stage rendered once (json.dumps of a dict per episode was the largest
        per-episode cost). The template takes episode, samples, length, the return member
        (``"return":x,`` or nothing), termination, t_start_ns, sim_time_s and the extra JSON."""
        hit = self._info_tmpl.get(key)
        if hit is None:
            kind, stage, strategy, layer, plant, seed = key
            prefix = dumps({"run_id": self.run_id, "kind": kind, "stage": stage, "strategy": strategy,
                            "layer": layer, "plant": plant, "seed": int(seed)}).decode()[:-1]
            tmpl = (prefix.replace("%", "%%") + ',"episode":%d,"samples":%d,"length":%d,%s"termination":"%s",'
                    '"t_start_ns":%d,"sim_time_s":%r,"exploration":{},"extra":%s}')
            self._info_tmpl_finite[key] = tmpl.replace(',%s"termination"', ',"return":%r,"termination"')
            hit = self._info_tmpl[key] = (tmpl, self._episode_channel(kind, plant, strategy, layer), prefix)
        return hit

    def _dt_ns_of(self, ctx: ReplayContext) -> int:
        dt = self._dt_ns.get(id(ctx))
        if dt is None or dt[0] is not ctx:
            dt = self._dt_ns[id(ctx)] = (ctx, round(ctx.dt_s * 1e9))
        return dt[1]

    def _info_json(self, info: EpisodeInfo, ep: int, t0: int) -> bytes:
        """``info.to_json`` with the fields fixed over a stage rendered once (JSON is the largest
        per-episode cost otherwise); the bytes decode to the same object."""
        key = (info.kind, info.stage, info.strategy, info.layer, info.plant, int(info.seed))
        prefix = self._info_template(key)[2]
        ret = float(info.return_)
        ret_member = f'"return":{ret!r},' if math.isfinite(ret) else ""
        return (f'{prefix},"episode":{ep},"samples":{int(info.samples)},"length":{int(info.length)},{ret_member}'
                f'"termination":{json.dumps(str(info.termination))},"t_start_ns":{t0},'
                f'"sim_time_s":{self._sim_s(t0)!r},'
                f'"exploration":{dumps(info.exploration).decode() if info.exploration else "{}"},'
                f'"extra":{dumps(info.extra).decode() if info.extra else "{}"}}}').encode()

    def _series(self, info: EpisodeInfo, ep: int, t0: int, dt_ns: int, ctx: ReplayContext, series: dict) -> tuple:
        """The ("r", channel, times, table) item of an episode's series."""
        ch, table = self._series_table(info, ep, ctx, series)
        # row k is step k, at time k dt from the episode's start (the state the controller saw)
        return ("r", ch, t0 + np.arange(table.shape[0], dtype=np.int64) * dt_ns, table)

    def _series_table(self, info: EpisodeInfo, ep: int, ctx: ReplayContext, series: dict) -> tuple[int, np.ndarray]:
        """(channel, rows) of an episode's series (:meth:`_table`)."""
        names, table = self._table(info, ep, ctx, series)
        flight = S.flight_level(info.extra)
        key = (info.kind, info.plant, info.strategy, info.layer, flight, names)
        ch = self._series_channels.get(key)
        if ch is None:
            ch = self._series_channels[key] = self._series_channel(info, ctx, names, flight)
        return ch, table

    def _table(self, info: EpisodeInfo, ep: int, ctx: ReplayContext,
               series: dict) -> tuple[tuple[str, ...], np.ndarray]:
        """(column names, rows) of an episode's series: the columns as given after ``episode``,
        ``task`` and ``t`` (schemas.SERIES_LEAD)."""
        cols = {S.field_name(k): np.asarray(v, dtype=np.float64) for k, v in series.items()}
        for lead in S.SERIES_LEAD[:2]:
            cols.pop(lead, None)
        n = len(next(iter(cols.values()))) if cols else 0
        t_s = cols.pop("t", None)
        if t_s is None:
            t_s = np.arange(n) * ctx.dt_s
        names = (*S.SERIES_LEAD, *cols)
        table = np.empty((n, len(names)), dtype="<f8")
        table[:, 0] = ep
        table[:, 1] = S.series_task(info.extra)
        table[:, 2] = t_s
        for j, v in enumerate(cols.values(), start=3):
            if v.shape != (n,):
                raise ValueError(f"series column {names[j]!r} has shape {v.shape}, expected ({n},)")
            table[:, j] = v
        return names, table

    def _series_channel(self, info: EpisodeInfo, ctx: ReplayContext, names: tuple[str, ...],
                        flight: str | None = None) -> int:
        """A series channel; its schema is the layer stack's (one per set of columns), what its
        flights are (kind, plant, strategy, layer) is in the channel's metadata."""
        title = (f"f16rl 100 Hz series (log format {S.FORMAT_VERSION}) of flights through the layers "
                 f"{' -> '.join(ctx.layers)}:\none message per step, row k at log time t_start_ns + k dt of its "
                 f"episode (the row's episode and task name its flight).\nStates are deviations from trim; the "
                 f"channel metadata says whose flights a topic holds (kind, plant, strategy, layer, task).")
        definition = S.series_definition(names, column_notes(ctx, names), title)
        sid = self._series_schemas.get(definition)
        if sid is None:
            name = base = S.SCHEMA_SERIES_PREFIX + "_".join(S.field_name(x) for x in ctx.layers)
            k = 2
            while name in self._series_names:
                name, k = f"{base}_{k}", k + 1
            self._series_names.add(name)
            sid = self._series_schemas[definition] = self._w.register_schema(name, S.SCHEMA_ENCODING_ROS1, definition)
        topic = self._unique_topic(S.series_topic(info.kind, info.plant, info.strategy, info.layer, flight))
        meta = {"units": json.dumps(column_units(ctx, names)), "layers": json.dumps(list(ctx.layers)),
                "dt_s": repr(float(ctx.dt_s)), "kind": info.kind, "plant": info.plant, "strategy": info.strategy,
                "layer": info.layer}
        if flight:
            meta["task"] = str(S.series_task(info.extra))
            meta["flight"] = flight
        return self._w.register_channel(topic, S.ENCODING_ROS1, sid, meta)

    # -- flights side by side ------------------------------------------------------
    @contextlib.contextmanager
    def flights(self, viewer: bool = False):
        """Flights recorded inside (:meth:`episode`) are laid out side by side: those of one
        task (schemas.flight_slot: kind, plant, tracked state, validation task or evaluation
        signal) start at the same log time, so that a viewer overlays every controller's flight
        k; the tasks follow each other in the order they first came, each after the longest
        flight of the one before (+ EPISODE_GAP_NS), from the log time the block ends at. The
        episode numbers are handed out as they are recorded; the flights are written when the
        block ends, task by task in log-time order (a replay batch, the infos, the series rows
        merged by log time: one chunk per task). Events and attachments inside come at the log
        time the block starts at; training episodes (compact, bulk) are not for a block.

        ``viewer`` (a flight log, docs/viewer.md): also what a viewer shows it with: first a
        flight table per kind and plant (``/<kind>/<plant>/flights``, schemas.FLIGHTS_SCHEMA) at
        the block's first log time, there when the log opens; and per task a clock
        (``/<kind>/<plant>/<task>/clock``, schemas.CLOCK_DEFINITION: ``t`` of every step of the
        task's longest flight, at its log time), the x axis a viewer plots the task's flights on
        (Lichtblick's and Foxglove's Plot pair a custom x axis with the series by row); and at
        the end an event ``flights_done``, at least twice the widest task after the block's start
        (no topic then holds more than half of the log's time: a viewer warns of topics above 60
        messages per second of the log)."""
        self._guard()
        if self._flights is not None:
            raise LogError("Recorder.flights blocks do not nest")
        self._flights = []
        try:
            yield self
        finally:
            block, self._flights = self._flights, None
            if block and not self._closed:
                self._write_flights(block, viewer)

    def _write_flights(self, block: list, viewer: bool) -> None:
        self._queue_pending()
        slots: list[list[int]] = []
        where: dict[tuple, int] = {}
        for i, f in enumerate(block):
            key = f[6]
            if key is None or key not in where:
                if key is not None:
                    where[key] = len(slots)
                slots.append([i])
            else:
                slots[where[key]].append(i)
        t = begin = self._t_ns
        starts = {}
        widest = 0
        for members in slots:
            for i in members:
                starts[i] = t
            width = max(block[i][5] * block[i][4] for i in members)
            widest = max(widest, width)
            t += width + S.EPISODE_GAP_NS
        if viewer:
            self._write_flight_tables(block, starts)
        w = self._w
        for members in slots:
            t0 = starts[members[0]]
            msgs = [(t0, 0, -1, 0, self._ch_replay, encode_parts([block[i][2] for i in members], ros1=True))]
            for pos, i in enumerate(members):
                ep, info, _parts, rows, dt_ns, _steps, _slot, _ctx = block[i]
                msgs.append((t0, 1, pos, 0, self._episode_channel(info.kind, info.plant, info.strategy, info.layer),
                             self._info_json(info, ep, t0)))
                if rows is not None:
                    ch, tab = rows
                    times = (t0 + np.arange(tab.shape[0], dtype=np.int64) * dt_ns).tolist()
                    msgs += [(tk, 2, pos, k, ch, tab[k].tobytes()) for k, tk in enumerate(times)]
            if viewer and block[members[0]][6] is not None:
                msgs += self._clock(block, members, t0)
            msgs.sort(key=lambda m: m[:4])
            w.add_messages([(m[4], m[0], m[5]) for m in msgs])
            w.flush()
        self._t_ns = t
        if viewer:
            # the end of a flight log's flights: at least twice its widest task after its start, so
            # that no topic holds more than half of the log's time (a viewer warns of a topic above 60
            # messages per second of the log; a 100 Hz flight over the whole log would be one)
            self._t_ns = max(t, begin + 2 * widest)
            self.event("flights_done", {"flights": len(block), "tasks": len(slots)})

    def _clock(self, block: list, members: list[int], t0: int) -> list[tuple]:
        """A task's clock messages (the steps of its longest flight with a series), as
        _write_flights sorts them (after the series rows of the same log time)."""
        flown = [i for i in members if block[i][3] is not None]
        if not flown:
            return []
        longest = max(flown, key=lambda i: block[i][3][1].shape[0])
        ep, info, _parts, (_ch, tab), dt_ns, _steps, _slot, _ctx = block[longest]
        key = (info.kind, info.plant, S.flight_level(info.extra))
        ch = self._clocks.get(key)
        if ch is None:
            if self._sid_clock is None:
                self._sid_clock = self._w.register_schema(S.SCHEMA_CLOCK, S.SCHEMA_ENCODING_ROS1, S.CLOCK_DEFINITION)
            ch = self._clocks[key] = self._w.register_channel(
                self._unique_topic(S.clock_topic(*key)), S.ENCODING_ROS1, self._sid_clock,
                {"kind": info.kind, "plant": info.plant, "task": str(S.series_task(info.extra)),
                 "units": json.dumps({"task": "", "t": "s"})})
        rows = np.ascontiguousarray(tab[:, 1:3])  # task, t
        times = (t0 + np.arange(rows.shape[0], dtype=np.int64) * dt_ns).tolist()
        return [(tk, 3, 0, k, ch, rows[k].tobytes()) for k, tk in enumerate(times)]

    def _write_flight_tables(self, block: list, starts: dict) -> None:
        """One flight table message per (kind, plant) of the block, at its first log time."""
        tables: dict[tuple[str, str], list] = {}
        for i, (ep, info, *_rest) in enumerate(block):
            extra = info.extra or {}
            row = {"episode": ep, "task": S.series_task(extra), "strategy": info.strategy, "layer": info.layer,
                   "stage": info.stage, "termination": str(info.termination), "length": int(info.length),
                   "t_start_ns": starts[i]}
            if "signal" in extra:
                row["signal"] = str(extra["signal"])
            score = extra.get("score", info.return_)
            if isinstance(score, (int, float)) and math.isfinite(score):
                row["score"] = float(score)
            tables.setdefault((info.kind, info.plant), []).append(row)
        t = self._t_ns
        msgs = []
        for (kind, plant), rows in tables.items():
            ch = self._flight_tables.get((kind, plant))
            if ch is None:
                if self._sid_flights is None:
                    self._sid_flights = self._w.register_schema(S.SCHEMA_FLIGHTS, S.SCHEMA_ENCODING_JSON,
                                                                S.FLIGHTS_JSON_SCHEMA)
                ch = self._flight_tables[(kind, plant)] = self._w.register_channel(
                    self._unique_topic(S.flights_topic(kind, plant)), S.ENCODING_JSON, self._sid_flights,
                    {"kind": kind, "plant": plant})
            msgs.append((ch, t, dumps({"kind": kind, "plant": plant, "flights": rows})))
        self._w.add_messages(msgs)

    def event(self, kind: str, data: dict | None = None, flush: bool = True) -> None:
        """A run event (stage start, dynamics change...) at the current sim time, after the
        episodes recorded so far; ``flush=False`` leaves it for the next flush (the next episode,
        attachment or close). A top-level value that is not a finite number (or None) is left out."""
        self._guard()
        self._queue_pending()
        body = finite_members({"kind": kind, "episode": self._episode, "sim_time_s": self._sim_s(self._t_ns),
                               **(data or {})})
        self._w.add_messages([(self._ch_event, self._t_ns, dumps(body))])
        if self._batch_depth == 0 and flush:
            self._write_pending()

    def event_json(self, kind: str, fields: str, flush: bool = True) -> None:
        """:meth:`event` with the data given as JSON object members already rendered
        (``'"a":1,"b":"x"'``, finite numbers only): for events at every evaluation."""
        self._guard()
        self._queue_pending()
        body = (f'{{"kind":"{kind}","episode":{self._episode},"sim_time_s":{self._sim_s(self._t_ns)!r}'
                f'{"," if fields else ""}{fields}}}').encode()
        self._w.add_messages([(self._ch_event, self._t_ns, body)])
        if self._batch_depth == 0 and flush:
            self._write_pending()

    def attach(self, name: str, data: bytes | dict, media_type: str = S.ATTACHMENT_MEDIA_NPZ,
               compressed: bool = True) -> None:
        """An attachment (Q-table, policy: a dict of arrays is stored as npz bytes, deflated
        unless ``compressed=False``) at the current log time, created now (wall clock)."""
        self._guard()
        if isinstance(data, dict):
            data = npz_bytes(data, compressed)
        self._write_pending()
        self._w.add_attachment(create_time=time.time_ns(), log_time=self._t_ns, name=name, media_type=media_type,
                               data=data)
        self._w.flush()
