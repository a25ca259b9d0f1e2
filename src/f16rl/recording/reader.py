"""Reading an f16rl MCAP log: ``open_log(path)`` -> :class:`RunLog`, records by kind, episode lookup.

The reader streams the whole file with MCAP's ``StreamReader`` (CRCs checked), so the same
code reads an indexed file and, with ``allow_truncated=True``, the stream left by a killed
run. Every error of the mcap package's family becomes a one-line :class:`LogError`.
"""

from __future__ import annotations

import json
import os
import struct
from collections import Counter, defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from mcap.exceptions import McapError
from mcap.records import Attachment, Channel, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from f16rl.errors import LogError
from f16rl.recording import schemas as S
from f16rl.recording.records import DecodedReplay, ReplayBatch, ReplayContext

try:  # decompression errors are not McapErrors
    from zstandard import ZstdError as _ZstdError
except ImportError:  # pragma: no cover
    _ZstdError = ValueError

#: what the mcap package raises on bad bytes (CRCValidationError is a ValueError)
MCAP_ERRORS = (McapError, struct.error, OSError, EOFError, ValueError, KeyError, IndexError,
               UnicodeDecodeError, _ZstdError, RuntimeError, MemoryError)


@dataclass
class LoggedAttachment:
    name: str
    media_type: str
    log_time_ns: int
    data: bytes

    def arrays(self) -> dict[str, np.ndarray]:
        import io
        try:
            from f16rl.recording.recorder import unpack_sparse

            with np.load(io.BytesIO(self.data), allow_pickle=False) as z:
                return unpack_sparse({k[:-4] if k.endswith(".npy") else k: z[k] for k in z.files})
        except (ValueError, OSError) as exc:
            raise LogError(f"attachment {self.name!r} is not a readable npz ({exc})") from None


@dataclass
class LoggedEpisode:
    info: dict
    context: ReplayContext
    replay: DecodedReplay
    series: dict[str, np.ndarray] | None


@dataclass
class RunLog:
    path: Path
    run: dict = field(default_factory=dict)  # METADATA_RUN
    config: dict = field(default_factory=dict)
    end: dict | None = None  # METADATA_END: None if the run did not close cleanly
    recovered: dict | None = None
    truncated: bool = False  # the file ends without a footer (killed run)
    infos: list[dict] = field(default_factory=list)  # /episode records, in order
    contexts: dict[int, ReplayContext] = field(default_factory=dict)
    events: list[dict] = field(default_factory=list)
    attachments: list[LoggedAttachment] = field(default_factory=list)
    message_counts: Counter = field(default_factory=Counter)  # topic -> messages
    time_span_ns: tuple[int, int] | None = None
    _replay_at: dict[int, tuple[ReplayBatch, int]] = field(default_factory=dict, repr=False)
    _series: dict[int, list[tuple[int, bytes]]] = field(default_factory=lambda: defaultdict(list), repr=False)
    _series_columns: dict[int, tuple[str, ...]] = field(default_factory=dict, repr=False)

    @property
    def run_id(self) -> str:
        return self.run.get("run_id", "?")

    def counts(self) -> dict[tuple[str, str], int]:
        """Episodes per (stage, kind)."""
        return dict(Counter((i["stage"], i["kind"]) for i in self.infos))

    def attachment(self, name: str) -> LoggedAttachment:
        for a in self.attachments:
            if a.name == name:
                return a
        raise LogError(f"{self.path}: no attachment named {name!r}")

    def episode(self, n: int) -> LoggedEpisode:
        if not 0 <= n < len(self.infos) or self.infos[n]["episode"] != n or n not in self._replay_at:
            have = f"0..{len(self.infos) - 1}" if self.infos else "none"
            raise LogError(f"episode {n} is not in {self.path} (episodes: {have})")
        batch, i = self._replay_at[n]
        rep = batch.decode(i)
        if rep.context_id not in self.contexts:
            raise LogError(f"{self.path}: episode {n} refers to missing context {rep.context_id}")
        return LoggedEpisode(self.infos[n], self.contexts[rep.context_id], rep, self.series(n))

    def series(self, n: int) -> dict[str, np.ndarray] | None:
        msgs = self._series.get(n)
        if not msgs:
            return None
        ch = msgs[0][0]
        cols = self._series_columns[ch]
        table = np.frombuffer(b"".join(d for _, d in msgs), dtype="<f8").reshape(-1, len(cols))
        return {c: table[:, j].copy() for j, c in enumerate(cols)}


def _json(data: bytes, what: str) -> dict:
    try:
        return json.loads(data)
    except ValueError:
        raise LogError(f"corrupt {what} record (not JSON)") from None


def iter_records(path: Path, allow_truncated: bool):
    """Yield the file's records; a truncated tail ends the iteration (or raises)."""
    with open(path, "rb") as f:
        reader = StreamReader(f, validate_crcs=True)
        it = reader.records
        while True:
            try:
                rec = next(it)
            except StopIteration:
                return
            except MCAP_ERRORS as exc:
                name = type(exc).__name__
                if name in ("InvalidMagic",):
                    raise LogError(f"{path} is not an MCAP file") from None
                if name == "CRCValidationError":
                    raise LogError(f"{path} is corrupt (CRC mismatch)") from None
                # a killed writer leaves a record cut short (EndOfFile); a length beyond any
                # real record means the bytes themselves are damaged
                cut_short = name in ("EndOfFile", "EOFError", "error")
                if allow_truncated and (cut_short or name == "RecordLengthLimitExceeded"):
                    yield None  # marks where the salvage stops
                    return
                if cut_short:
                    raise LogError(f"{path} is truncated (killed run?): salvage it with "
                                   f"`f16rl logs recover {path}`") from None
                raise LogError(f"{path} is corrupt ({name}: {str(exc)[:80]})") from None
            yield rec


def _check_path(path: Path) -> None:
    if not path.exists():
        raise LogError(f"no such log: {path}")
    if path.is_dir():
        cand = path / "run.mcap"
        if not cand.exists():
            raise LogError(f"{path} is a folder without run.mcap")
    elif os.path.getsize(path) == 0:
        raise LogError(f"{path} is empty")


def open_log(path: str | os.PathLike, *, allow_truncated: bool = False) -> RunLog:
    """Read a whole log (a run folder is accepted for its run.mcap)."""
    path = Path(path)
    _check_path(path)
    if path.is_dir():
        path = path / "run.mcap"
    log = RunLog(path=path)
    schemas: dict[int, Schema] = {}
    topics: dict[int, str] = {}
    t_min, t_max = None, None
    footer = False
    series_topic = {}
    replay_version: dict[int, int] = {}
    for rec in iter_records(path, allow_truncated):
        if rec is None:
            log.truncated = True
            break
        if isinstance(rec, Message):
            topic = topics.get(rec.channel_id)
            if topic is None:
                raise LogError(f"{path} is corrupt (message on unknown channel {rec.channel_id})")
            log.message_counts[topic] += 1
            t_min = rec.log_time if t_min is None else min(t_min, rec.log_time)
            t_max = rec.log_time if t_max is None else max(t_max, rec.log_time)
            if topic == S.TOPIC_EPISODE:
                log.infos.append(_json(rec.data, "episode"))
            elif topic == S.TOPIC_REPLAY:
                batch = ReplayBatch(rec.data, replay_version.get(rec.channel_id, 1))
                for i, ep in enumerate(batch.episodes.tolist()):
                    log._replay_at[ep] = (batch, i)
            elif rec.channel_id in series_topic:
                # column 0 is the episode number (float64), by the recorder's layout
                ep = int(np.frombuffer(rec.data, "<f8", 1)[0]) if len(rec.data) >= 8 else -1
                log._series[ep].append((rec.channel_id, rec.data))
            elif topic == S.TOPIC_CONTEXT:
                try:
                    cid, ctx = ReplayContext.from_json(rec.data)
                except (ValueError, KeyError, TypeError):
                    raise LogError(f"{path} is corrupt (bad context record)") from None
                log.contexts[cid] = ctx
            elif topic == S.TOPIC_EVENT:
                log.events.append(_json(rec.data, "event"))
        elif isinstance(rec, Schema):
            schemas[rec.id] = rec
        elif isinstance(rec, Channel):
            topics[rec.id] = rec.topic
            if rec.topic == S.TOPIC_REPLAY:
                if rec.message_encoding not in S.REPLAY_ENCODINGS:
                    raise LogError(f"{path} has replay records in encoding {rec.message_encoding!r}, this "
                                   f"f16rl reads {', '.join(S.REPLAY_ENCODINGS)}")
                replay_version[rec.id] = S.REPLAY_ENCODINGS[rec.message_encoding]
            if rec.topic.startswith(S.TOPIC_SERIES_PREFIX) and rec.schema_id in schemas:
                cols = tuple(line.split()[1] for line in schemas[rec.schema_id].data.decode().splitlines()
                             if line.strip())
                log._series_columns[rec.id] = cols
                series_topic[rec.id] = rec.topic
        elif isinstance(rec, Metadata):
            if rec.name == S.METADATA_RUN:
                log.run = dict(rec.metadata)
            elif rec.name == S.METADATA_CONFIG:
                log.config = dict(rec.metadata)
            elif rec.name == S.METADATA_END:
                log.end = dict(rec.metadata)
            elif rec.name == S.METADATA_RECOVERED:
                log.recovered = dict(rec.metadata)
        elif isinstance(rec, Attachment):
            log.attachments.append(LoggedAttachment(rec.name, rec.media_type, rec.log_time, rec.data))
        elif isinstance(rec, Footer):
            footer = True
        elif isinstance(rec, Header):
            pass
    if not footer and not log.truncated:
        log.truncated = True
    if not log.run:
        raise LogError(f"{path} is an MCAP file but not an f16rl log (no {S.METADATA_RUN} metadata)")
    version = log.run.get("format_version", "")
    if version.split(".")[0] not in S.READ_MAJORS:
        raise LogError(f"{path} has log format {version or '?'}, this f16rl reads "
                       f"{', '.join(m + '.x' for m in S.READ_MAJORS)}")
    # an episode counts once its info and its replay record are in (a killed run may have cut
    # between them); replay records without info are dropped the same way
    log.infos = sorted((i for i in log.infos if i.get("episode") in log._replay_at), key=lambda i: i["episode"])
    log.time_span_ns = None if t_min is None else (t_min, t_max)
    return log
