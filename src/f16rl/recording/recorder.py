"""The one recording path of every f16rl run: ``Recorder`` writes logs/<run-id>/run.mcap.

The file is written as a stream of zstd-compressed chunks, one per flush, and flushed
after every episode, or after every batch of episodes that completed together (a bulk
delivery of the compiled trainer), so a run killed at any moment leaves every completed
episode readable by MCAP's stream reader and by ``f16rl logs recover`` (see chunks.py). A clean close
(also on an exception or Ctrl-C, through the context manager) writes the summary and index.

Log and publish times are simulation time in ns: episodes are laid back to back on one
axis, starting at 0, with :data:`~f16rl.recording.schemas.EPISODE_GAP_NS` between them.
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
import zipfile
from importlib import metadata as _md
from pathlib import Path

import numpy as np
from mcap.writer import CompressionType, Writer

from f16rl.errors import LogError
from f16rl.recording import records as _records
from f16rl.recording.chunks import ChunkWriter
from f16rl.recording import schemas as S
from f16rl.recording.records import (REPLAY_ROW_DTYPE, EpisodeInfo, ReplayContext, ReplayRecord, dumps, encode_parts,
                                     episode_parts)

_ZERO_X0 = np.zeros(9)
_BATCH_HEAD = struct.Struct("<I")
#: a records.REPLAY_ROW_DTYPE row with x0 = 0 (the trim): 72 pad bytes are zeros
_ROW_TRIM = struct.Struct("<QIIIIBI72x")
assert _ROW_TRIM.size == REPLAY_ROW_DTYPE.itemsize

#: MCAP Message record head: opcode, record length, channel id, sequence, log time, publish time
_MSG_HEAD = struct.Struct("<BQHIQQ")

_PACKAGES = ("f16rl", "numpy", "numba", "jsbsim", "mcap", "scipy", "gymnasium", "control")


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
            k += 1
            run_id = f"{base}-{k}"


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


class Recorder:
    """Context manager writing one run's MCAP log.

    ``run_meta`` is stored as metadata; its keys ``run_id``, ``config`` (dict of sections),
    ``trim_digest`` (or ``trim_path``, digested here) and ``git_revision`` are recognised,
    every other value is stored as text (JSON for non-strings).
    """

    @classmethod
    def for_run(cls, what: str, seed: int, run_meta: dict | None = None, root: str | os.PathLike = "logs",
                **kwargs) -> "Recorder":
        """The recorder of a new run: ``<root>/<run id>/run.mcap`` with a run id from :func:`make_run_id`."""
        run_id, run_dir = new_run_dir(what, seed, root)
        return cls(run_dir / "run.mcap", {**(run_meta or {}), "run_id": run_id, "seed": int(seed)}, **kwargs)

    def __init__(self, path: str | os.PathLike, run_meta: dict | None = None, *, chunked: bool = False,
                 compression: CompressionType = CompressionType.ZSTD, chunk_size: int = 4 << 20):
        self.path = Path(path)
        meta = dict(run_meta or {})
        self.run_id = str(meta.pop("run_id", self.path.parent.name or self.path.stem))
        self._batch_depth = 0
        self._closed = False
        self._episode = 0
        self._t_ns = 0
        self._contexts: list[ReplayContext] = []
        self._ctx_by_id: dict[int, tuple[ReplayContext, int]] = {}
        self._series_channels: dict[tuple[str, ...], int] = {}
        self._series_topics: set[str] = set()
        self._pending: list[tuple] = []  # records.episode_parts of the episodes not yet written
        self._pending_infos: list[tuple[int, int, bytes]] = []
        self._pending_t_ns = 0
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            self._file = open(self.path, "wb")
        except OSError as exc:
            raise LogError(f"cannot write log {self.path}: {exc.strerror}") from None
        # mcap's Writer stays unchunked (schemas, channels, metadata, attachments, summary);
        # every message goes into f16rl's own compressed chunk, one per flush (chunks.py:
        # ~5x cheaper per flush than the Writer's chunking). ``chunked=True`` uses the Writer's
        # own chunking instead (slower, kept as a reference path for tests).
        # The data-section CRC (checked by the reader at DataEnd) catches corrupted bytes.
        self._w = Writer(self._file, chunk_size=chunk_size, compression=compression, use_chunking=chunked,
                         enable_data_crcs=True)
        self._info_prefix: dict[tuple, str] = {}
        self._info_tmpl: dict[tuple, str] = {}
        self._chunked = bool(chunked)
        self._cw = None if chunked else ChunkWriter(self._w)
        self._w.start(profile=S.PROFILE, library=f"f16rl {package_versions()['f16rl']}")
        self._ch_episode = self._channel(S.TOPIC_EPISODE, S.SCHEMA_EPISODE, S.SCHEMA_ENCODING_JSON,
                                         S.EPISODE_JSON_SCHEMA, S.ENCODING_JSON)
        self._ch_context = self._channel(S.TOPIC_CONTEXT, S.SCHEMA_CONTEXT, S.SCHEMA_ENCODING_JSON,
                                         S.CONTEXT_JSON_SCHEMA, S.ENCODING_JSON)
        self._ch_event = self._channel(S.TOPIC_EVENT, S.SCHEMA_EVENT, S.SCHEMA_ENCODING_JSON,
                                       S.EVENT_JSON_SCHEMA, S.ENCODING_JSON)
        self._ch_replay = self._channel(S.TOPIC_REPLAY, S.SCHEMA_REPLAY, S.SCHEMA_ENCODING_REPLAY,
                                        (_records.__doc__ or "").encode(), S.ENCODING_REPLAY)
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
        if self._cw is not None:
            self._cw.index_into_writer()
        self._w.finish()
        self._file.close()
        self._closed = True

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def episodes_written(self) -> int:
        return self._episode

    def _guard(self) -> None:
        if self._closed:
            raise LogError(f"recorder for {self.path} is already closed")

    def _channel(self, topic, schema_name, schema_encoding, schema, encoding) -> int:
        sid = self._w.register_schema(schema_name, schema_encoding, schema)
        return self._w.register_channel(topic, encoding, sid)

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
        """Replay batch first, then the infos of its episodes, then one flush: a reader (and
        recover) counts an episode only when its info is there, and then its replay is too."""
        self._queue_pending()
        if self._cw is not None:
            self._cw.flush()
            self._file.flush()  # to the OS: what a SIGKILL cannot take back
        else:
            self._w.flush()

    def _queue_pending(self) -> None:
        """The pending episodes' replay batch and infos into the next chunk (no flush)."""
        msgs = []
        if self._pending:
            msgs.append((self._ch_replay, self._pending_t_ns, encode_parts(self._pending)))
            self._pending = []
        msgs.extend(self._pending_infos)
        self._pending_infos = []
        self._emit(msgs)

    def _emit(self, msgs: list[tuple[int, int, bytes]]) -> None:
        """Messages queued for the next chunk (or handed to mcap's chunking writer)."""
        if not msgs:
            return
        if self._cw is None:
            for ch, t, data in msgs:
                self._w.add_message(ch, t, data, t)
            return
        self._cw.add_many(msgs)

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
            self._emit([(self._ch_context, self._t_ns, ctx.to_json(cid))])
        self._ctx_by_id[id(ctx)] = (ctx, cid)
        return cid

    def episode(self, info: EpisodeInfo, replay: ReplayRecord,
                series: dict[str, np.ndarray] | None = None) -> int:
        """Record one finished episode; returns its index in the run (what ``replay --episode`` takes)."""
        self._guard()
        if info.kind not in S.EPISODE_KINDS:
            raise ValueError(f"episode kind {info.kind!r} is not one of {S.EPISODE_KINDS}")
        ep = self._episode
        t0 = self._t_ns
        cid = self._context_id(replay.context)
        if not self._pending:
            self._pending_t_ns = t0
        self._pending.append(episode_parts(ep, cid, replay))
        dt_ns = int(round(replay.context.dt_s * 1e9))
        if series is not None:
            self._series(ep, t0, dt_ns, replay.context.layers, series)
        self._pending_infos.append((self._ch_episode, t0, self._info_json(info, ep, t0)))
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
        prefix = self._info_prefix.get(key)
        if prefix is None:
            kind, stage, strategy, layer, plant, seed = key
            prefix = self._info_prefix[key] = dumps(
                {"run_id": self.run_id, "kind": kind, "stage": stage, "strategy": strategy, "layer": layer,
                 "plant": plant, "seed": int(seed)}).decode()[:-1]
        info = (f'{prefix},"episode":{ep},"samples":{samples},"length":{n},'
                f'"return":{repr(ret) if math.isfinite(ret) else "null"},"termination":"{termination}",'
                f'"t_start_ns":{t0},"exploration":{{}},"extra":{extra_json}}}').encode()
        self._episode = ep + 1
        self._t_ns = t0 + max(n, 1) * self._dt_ns_of(ctx) + S.EPISODE_GAP_NS
        if not self._pending:
            self._pending_t_ns = t0
        self._pending.append(rep)
        self._pending_infos.append((self._ch_episode, t0, info))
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
        the trim (zeros). Per episode only three small Python calls run (row pack, info
        template, message head): numpy's per-call overhead is larger than that for batches
        of a few episodes."""
        self._guard()
        k = len(lengths)
        if k == 0:
            return self._episode
        hit = self._ctx_by_id.get(id(ctx))
        cid = hit[1] if hit is not None and hit[0] is ctx else self._context_id(ctx)
        n_layers = len(ctx.layers)
        if len(actions) != n_layers * sum(lengths) or len(ref_values) != 8 * sum(ref_runs) \
                or len(ref_starts) != 4 * sum(ref_runs):
            raise ValueError("bulk_episodes: actions or reference runs do not match the lengths")
        self._queue_pending()  # episodes queued before these stay before them
        ep0 = self._episode
        t = t0 = self._t_ns
        dt_ns = self._dt_ns_of(ctx)
        gap = S.EPISODE_GAP_NS
        tmpl = self._info_template(key)
        if not all(map(math.isfinite, returns)):
            tmpl = tmpl.replace('"return":%r', '"return":%s')
            returns = [repr(r) if math.isfinite(r) else "null" for r in returns]
        pack_row, pack_msg, ch_e = _ROW_TRIM.pack, _MSG_HEAD.pack, self._ch_episode
        rows, infos = [_BATCH_HEAD.pack(k)], []
        ep = ep0
        for n, smp, ret, term, extra, runs in zip(lengths, samples, returns, terminations, extras, ref_runs):
            rows.append(pack_row(ep, cid, n, runs, 0, n_layers, n + 1))
            body = (tmpl % (ep, smp, n, ret, term, t, extra)).encode()
            infos.append(pack_msg(5, 22 + len(body), ch_e, 0, t, t))
            infos.append(body)
            t_last = t
            t += (n if n > 1 else 1) * dt_ns + gap
            ep += 1
        rows += (ref_values, ref_starts, actions)
        replay = b"".join(rows)
        self._episode = ep
        self._t_ns = t
        ch_r = self._ch_replay
        if self._cw is None:
            self._emit([(ch_r, t0, replay)] + [(ch_e, int(_MSG_HEAD.unpack_from(h)[4]), b)
                                               for h, b in zip(infos[::2], infos[1::2])])
        else:
            infos.append(pack_msg(5, 22 + len(replay), ch_r, 0, t0, t0))
            infos.append(replay)
            self._cw.add_block(b"".join(infos), {ch_r: 1, ch_e: k}, k + 1, t0, t_last)
        if self._batch_depth == 0:
            self._write_pending()
        return ep0

    def _info_template(self, key: tuple) -> str:
        """The %-template of a compact episode info: the fields fixed over a stage rendered once
        (json.dumps of a dict per episode was the largest per-episode cost)."""
        tmpl = self._info_tmpl.get(key)
        if tmpl is None:
            kind, stage, strategy, layer, plant, seed = key
            prefix = dumps({"run_id": self.run_id, "kind": kind, "stage": stage, "strategy": strategy,
                            "layer": layer, "plant": plant, "seed": int(seed)}).decode()[:-1].replace("%", "%%")
            tmpl = self._info_tmpl[key] = (prefix + ',"episode":%d,"samples":%d,"length":%d,"return":%r,'
                                           '"termination":"%s","t_start_ns":%d,"exploration":{},"extra":%s}')
        return tmpl

    def _dt_ns_of(self, ctx: ReplayContext) -> int:
        return round(ctx.dt_s * 1e9)

    def _info_json(self, info: EpisodeInfo, ep: int, t0: int) -> bytes:
        """``info.to_json`` with the fields that stay fixed over a stage rendered once (JSON is
        the largest per-episode cost otherwise); the bytes decode to the same object."""
        key = (info.kind, info.stage, info.strategy, info.layer, info.plant, int(info.seed))
        prefix = self._info_prefix.get(key)
        if prefix is None:
            prefix = self._info_prefix[key] = dumps(
                {"run_id": self.run_id, "kind": info.kind, "stage": info.stage, "strategy": info.strategy,
                 "layer": info.layer, "plant": info.plant, "seed": int(info.seed)}).decode()[:-1]
        ret = float(info.return_)
        return (f'{prefix},"episode":{ep},"samples":{int(info.samples)},"length":{int(info.length)},'
                f'"return":{repr(ret) if math.isfinite(ret) else "null"},'
                f'"termination":{json.dumps(str(info.termination))},"t_start_ns":{t0},'
                f'"exploration":{dumps(info.exploration).decode() if info.exploration else "{}"},'
                f'"extra":{dumps(info.extra).decode() if info.extra else "{}"}}}').encode()

    def _series(self, ep: int, t0: int, dt_ns: int, layers: tuple[str, ...], series: dict) -> None:
        cols = {S.field_name(k): np.asarray(v, dtype=np.float64) for k, v in series.items()}
        n = len(next(iter(cols.values()))) if cols else 0
        cols.pop("episode", None)
        t_s = cols.pop("t", None)
        if t_s is None:
            t_s = (np.arange(n) + 1) * (dt_ns / 1e9)
        names = ("episode", "t", *cols)
        table = np.empty((n, len(names)), dtype="<f8")
        table[:, 0] = ep
        table[:, 1] = t_s
        for j, v in enumerate(cols.values(), start=2):
            if v.shape != (n,):
                raise ValueError(f"series column {names[j]!r} has shape {v.shape}, expected ({n},)")
            table[:, j] = v
        ch = self._series_channels.get(names)
        if ch is None:
            topic = S.TOPIC_SERIES_PREFIX + "_".join(S.field_name(x) for x in layers)
            base, k = topic, 1
            while topic in self._series_topics:
                topic, k = f"{base}_{k}", k + 1
            self._series_topics.add(topic)
            ch = self._channel(topic, S.SCHEMA_SERIES_PREFIX + topic[len(S.TOPIC_SERIES_PREFIX):],
                               S.SCHEMA_ENCODING_ROS1, S.ros1_float64_schema(names), S.ENCODING_ROS1)
            self._series_channels[names] = ch
        # row k is step k, at time k dt from the episode's start (the state the controller saw)
        times = t0 + np.arange(n, dtype=np.int64) * dt_ns
        self._add_rows(ch, times, table)

    def _add_rows(self, ch: int, times: np.ndarray, table: np.ndarray) -> None:
        """One message per row, built with numpy in one block into the pending chunk (~0.1 us
        per row against ~5 us through ``add_message``, bench_recording.py)."""
        if self._cw is None:
            for t, row in zip(times.tolist(), table):
                self._w.add_message(ch, t, row.tobytes(), t)
            return
        self._cw.add_rows(ch, times, table)

    def event(self, kind: str, data: dict | None = None, flush: bool = True) -> None:
        """A run event (stage start, dynamics change...) at the current sim time;
        ``flush=False`` leaves it for the next flush (the next episode, attachment or close)."""
        self._guard()
        body = {"kind": kind, "episode": self._episode, **(data or {})}
        self._emit([(self._ch_event, self._t_ns, dumps(body))])
        if self._batch_depth == 0 and flush:
            self._write_pending()

    def event_json(self, kind: str, fields: str, flush: bool = True) -> None:
        """:meth:`event` with the data given as JSON object members already rendered
        (``'"a":1,"b":"x"'``, finite numbers only): for events at every evaluation."""
        self._guard()
        body = f'{{"kind":"{kind}","episode":{self._episode}{"," if fields else ""}{fields}}}'.encode()
        self._emit([(self._ch_event, self._t_ns, body)])
        if self._batch_depth == 0 and flush:
            self._write_pending()

    def attach(self, name: str, data: bytes | dict, media_type: str = S.ATTACHMENT_MEDIA_NPZ,
               compressed: bool = True) -> None:
        """An attachment (Q-table, policy: a dict of arrays is stored as npz bytes, deflated
        unless ``compressed=False``)."""
        self._guard()
        if isinstance(data, dict):
            data = npz_bytes(data, compressed)
        self._write_pending()
        self._w.add_attachment(create_time=0, log_time=self._t_ns, name=name, media_type=media_type, data=data)
        self._w.flush()
