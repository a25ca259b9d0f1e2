"""Reading an f16rl MCAP log: ``open_log(path)`` -> :class:`RunLog`, records by kind, episode lookup.

The reader streams the whole file with MCAP's ``StreamReader`` (CRCs checked), so the same
code reads an indexed file and the stream left by a killed run. Every error of the mcap
package's family becomes a one-line :class:`LogError`. It reads every format in
``schemas.READ_MAJORS``: record kinds are told apart by schema name; a format-3 series row
belongs to the episode whose time window (``t_start_ns`` .. + length steps) holds its log
time, a format 1-2 row names its episode in column 0, and format 1-2 series columns are
renamed to format 3's (:func:`f16rl.recording.series.legacy_names`).

``allow_truncated=True`` (what ``f16rl logs recover`` reads with) salvages instead: the file
is walked record by record on MCAP's framing (opcode, length); a record cut short at the
end is where the salvage stops, and a damaged record (CRC mismatch, undecodable chunk,
unknown opcode, impossible length) is skipped: when its framing is intact the walk goes on
after it, otherwise it resynchronises at the next chunk or attachment whose CRC checks (for a
format-3 zstd chunk: the checksum of its zstd frame). An
episode is kept only when its info, replay record and context all survived, and its series,
if any, is complete (:attr:`RunLog.damaged` lists what was skipped).
"""

from __future__ import annotations

import io
import json
import mmap
import os
import struct
import zlib
from collections import Counter, defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from mcap.exceptions import McapError
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap import records as _mr
from mcap.records import Attachment, Channel, Chunk, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk

from f16rl.errors import LogError
from f16rl.recording import schemas as S
from f16rl.recording.records import DecodedReplay, ReplayBatch, ReplayContext
from f16rl.recording.series import legacy_names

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

    @property
    def size(self) -> int:
        return len(self.data)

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


#: record kinds (channel roles), by schema name
ROLE_EPISODE, ROLE_CONTEXT, ROLE_EVENT, ROLE_REPLAY, ROLE_SERIES = "episode", "context", "event", "replay", "series"
_ROLES = {S.SCHEMA_EPISODE: ROLE_EPISODE, S.SCHEMA_CONTEXT: ROLE_CONTEXT, S.SCHEMA_EVENT: ROLE_EVENT,
          S.SCHEMA_REPLAY: ROLE_REPLAY}
#: by topic, for a channel whose schema record was lost (salvage) or has another name
_LEGACY_ROLES = {S.LEGACY_TOPIC_EPISODE: ROLE_EPISODE, S.TOPIC_CONTEXT: ROLE_CONTEXT, S.TOPIC_EVENT: ROLE_EVENT,
                 S.TOPIC_REPLAY: ROLE_REPLAY}


def channel_role(topic: str, schema_name: str | None) -> str | None:
    """What a channel holds (ROLE_*), from its schema name, else its topic; None: not f16rl's."""
    if schema_name in _ROLES:
        return _ROLES[schema_name]
    if schema_name is not None and schema_name.startswith(S.SCHEMA_SERIES_PREFIX):
        return ROLE_SERIES
    if topic in _LEGACY_ROLES:
        return _LEGACY_ROLES[topic]
    if topic.startswith(S.LEGACY_TOPIC_SERIES_PREFIX) or topic.endswith(S.TOPIC_SERIES_SUFFIX):
        return ROLE_SERIES
    if topic.endswith(S.TOPIC_EPISODES_SUFFIX):
        return ROLE_EPISODE
    return None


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
    #: topic -> what it holds (ROLE_EPISODE, ROLE_SERIES, ...)
    topic_roles: dict[str, str] = field(default_factory=dict)
    #: (first, last) message log time [ns]: since the Unix epoch from format 3 on, sim time before
    time_span_ns: tuple[int, int] | None = None
    #: records skipped as damaged by a salvaging read (allow_truncated=True): (byte offset, reason)
    damaged: list[tuple[int, str]] = field(default_factory=list)
    #: a salvaging read that stopped before the file's end: where and how (:class:`Tail`)
    tail: Tail | None = None
    #: episode numbers any surviving record names (infos, replay rows), kept or not (salvage)
    seen_episodes: set[int] = field(default_factory=set)
    #: episode numbers the cut-short or unreadable tail names (its readable prefix), and how many
    #: more episodes its replay record declares than the prefix holds rows of
    tail_episodes: set[int] = field(default_factory=set)
    tail_more_episodes: int = 0
    _replay_at: dict[int, tuple[ReplayBatch, int]] = field(default_factory=dict, repr=False)
    #: format 1-2: episode -> [(channel, row bytes)]
    _series: dict[int, list[tuple[int, bytes]]] = field(default_factory=lambda: defaultdict(list), repr=False)
    _series_columns: dict[int, tuple[str, ...]] = field(default_factory=dict, repr=False)
    #: format 3: channel -> ([log times], [row bytes]) in file order; episode -> (channel, first, end row)
    _rows: dict[int, tuple[list[int], list[bytes]]] = field(default_factory=dict, repr=False)
    _series_at: dict[int, tuple[int, int, int]] = field(default_factory=dict, repr=False)
    _training_index: dict | None = field(default=None, repr=False)

    @property
    def run_id(self) -> str:
        return self.run.get("run_id", "?")

    @property
    def format_major(self) -> int:
        try:
            return int(str(self.run.get("format_version", S.FORMAT_VERSION)).split(".")[0])
        except ValueError:
            return int(S.FORMAT_MAJOR)

    @property
    def format_version(self) -> tuple[int, int]:
        """(major, minor) of the log's format; the current one when the run record has none."""
        text = str(self.run.get("format_version", S.FORMAT_VERSION))
        try:
            major, _, minor = text.partition(".")
            return int(major), int(minor or 0)
        except ValueError:
            return tuple(int(v) for v in S.FORMAT_VERSION.split("."))

    @property
    def log_time_origin_ns(self) -> int:
        """Log time of the run's simulated time 0 (ns since the Unix epoch; 0 before format 3)."""
        try:
            return int(self.run.get("log_time_origin_ns", 0))
        except ValueError:
            return 0

    @property
    def series_topics(self) -> list[str]:
        return [t for t, r in self.topic_roles.items() if r == ROLE_SERIES]

    def counts(self) -> dict[tuple[str, str], int]:
        """Episodes per (stage, kind)."""
        return dict(Counter((i["stage"], i["kind"]) for i in self.infos))

    def training_info(self, stage: str, stage_episode: int) -> dict | None:
        """The info of training episode number ``stage_episode`` of ``stage`` (its
        ``extra.stage_episode``) in this log, None if it is not here (indexed on first use)."""
        if self._training_index is None:
            self._training_index = {(i.get("stage"), (i.get("extra") or {}).get("stage_episode")): i
                                    for i in self.infos if i.get("kind") == "training"}
        return self._training_index.get((stage, stage_episode))

    def attachment(self, name: str) -> LoggedAttachment:
        for a in self.attachments:
            if a.name == name:
                return a
        raise LogError(f"{self.path}: no attachment named {name!r}")

    def info(self, n: int) -> dict:
        """The info of episode number ``n`` (a recovered log may have gaps in the numbering)."""
        if 0 <= n < len(self.infos) and self.infos[n].get("episode") == n:
            return self.infos[n]
        at = {i.get("episode"): i for i in self.infos}.get(n)
        if at is None or n not in self._replay_at:
            raise LogError(f"episode {n} is not in {self.path} (episodes: {episode_ranges(self.infos)})")
        return at

    def episode(self, n: int) -> LoggedEpisode:
        info = self.info(n)
        if n not in self._replay_at:
            raise LogError(f"episode {n} is not in {self.path} (episodes: {episode_ranges(self.infos)})")
        batch, i = self._replay_at[n]
        rep = batch.decode(i)
        if rep.context_id not in self.contexts:
            raise LogError(f"{self.path}: episode {n} refers to missing context {rep.context_id}")
        ctx = self.contexts[rep.context_id]
        return LoggedEpisode(info, ctx, rep, self.series(n, ctx))

    def series(self, n: int, context: ReplayContext | None = None) -> dict[str, np.ndarray] | None:
        """Episode ``n``'s series columns by their format-3 names (format 1-2 columns are renamed
        when ``context``, the episode's, is given; without it they keep their logged names)."""
        at = self._series_at.get(n)
        if at is not None:
            ch, lo, hi = at
            data = b"".join(self._rows[ch][1][lo:hi])
        else:
            msgs = self._series.get(n)
            if not msgs:
                return None
            ch = msgs[0][0]
            data = b"".join(d for _, d in msgs)
        cols = self._series_columns[ch]
        table = np.frombuffer(data, dtype="<f8").reshape(-1, len(cols))
        names = legacy_names(context, cols) if context is not None and cols and cols[0] == "episode" else \
            {c: c for c in cols}
        return {names[c]: table[:, j].copy() for j, c in enumerate(cols) if names[c] is not None}

    def _episode_window(self, info: dict, at: tuple | None = None) -> tuple[int, int]:
        """[first, end) log times of an episode's steps."""
        t0 = int(info.get("t_start_ns", 0))
        dt_ns = 10_000_000
        at = at or self._replay_at.get(info.get("episode"))
        if at is not None:
            ctx = self.contexts.get(int(at[0].rows[at[1]]["context_id"]))
            if ctx is not None:
                dt_ns = int(round(ctx.dt_s * 1e9))
        return t0, t0 + max(int(info.get("length", 0)), 1) * dt_ns


def episode_ranges(infos) -> str:
    """``0..9, 12..20``: the episode numbers of ``infos`` as ranges ("none" when empty)."""
    nums = sorted(int(i["episode"]) for i in infos)
    if not nums:
        return "none"
    out, a, b = [], nums[0], nums[0]
    for k in nums[1:]:
        if k != b + 1:
            out.append((a, b))
            a = k
        b = k
    out.append((a, b))
    return ", ".join(f"{x}" if x == y else f"{x}..{y}" for x, y in out)


def _json(data: bytes, what: str) -> dict:
    try:
        return json.loads(data)
    except ValueError:
        raise LogError(f"corrupt {what} record (not JSON)") from None


MAGIC = b"\x89MCAP0\r\n"


class _ReadFailure(LogError):
    """A strict read stopped: ``kind`` "truncated" (cut short) or "corrupt"; open_log words it."""

    def __init__(self, kind: str, detail: str) -> None:
        super().__init__(detail)
        self.kind, self.detail = kind, detail


@dataclass(frozen=True)
class Damaged:
    """Yielded by a salvaging :func:`iter_records` in place of a damaged record."""

    offset: int
    reason: str


@dataclass(frozen=True)
class Tail:
    """Where a salvaging read stopped before the file's end: the record at byte ``offset``
    (``opcode``, its declared body ``length``; None when its head is cut or unreadable), of
    which ``available`` bytes (head included) are in the file; ``body``: those bytes of its body
    (a cut-short record's prefix; empty when the head itself is unreadable); ``damaged``: the
    bytes are not a record at all (an unreadable head, damage no later record follows)."""

    offset: int
    opcode: int | None
    length: int | None
    available: int
    body: bytes = b""
    damaged: bool = False

    @property
    def record_name(self) -> str:
        return _OPS[self.opcode].__name__ if self.opcode in _OPS else "record"


def iter_records(path: Path, allow_truncated: bool, tail: list | None = None):
    """Yield the file's records. Strict (``allow_truncated=False``): any damage raises. Salvaging:
    a :class:`Damaged` marker for each skipped record, ``None`` where a cut-short tail ends it
    (and, when ``tail`` is a list, a :class:`Tail` appended to it just before, saying where)."""
    if allow_truncated:
        yield from _salvage(path, tail if tail is not None else [])
        return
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
                if name == "InvalidMagic":
                    raise _ReadFailure("corrupt", "its closing MCAP magic is damaged") from None
                if name == "CRCValidationError":
                    raise _ReadFailure("corrupt", "CRC mismatch") from None
                # a killed writer leaves a record cut short (EndOfFile); a length beyond any
                # real record means the bytes themselves are damaged
                if name in ("EndOfFile", "EOFError", "error"):
                    raise _ReadFailure("truncated", name) from None
                raise _ReadFailure("corrupt", f"{name}: {str(exc)[:80]}") from None
            yield rec


# -- salvage: MCAP's framing walked by hand ----------------------------------------

_OPS = {int(op): getattr(_mr, "".join(w.capitalize() for w in op.name.split("_"))) for op in Opcode}
#: no f16rl record comes near this (chunks are one flush, attachments a Q-table)
_MAX_RECORD = 4 << 30
_CHUNK_FIXED = struct.Struct("<QQQII")  # start, end, uncompressed size, CRC, compression length


def _parse(op: int, body: bytes) -> list:
    """The records of one top-level record (a chunk's messages, schemas and channels); raises
    on any inconsistency (MCAP_ERRORS)."""
    stream = ReadDataStream(io.BytesIO(body))
    if op == Opcode.MESSAGE:
        return [Message.read(stream, len(body))]
    if op == Opcode.CHUNK:
        _chunk_fields(body)
        chunk = Chunk.read(stream)
        if chunk.uncompressed_size > _MAX_RECORD:
            raise ValueError("impossible uncompressed size")
        return breakup_chunk(chunk, validate_crc=True)
    if op == Opcode.ATTACHMENT:
        _attachment_fields(body)
        (crc,) = struct.unpack_from("<I", body, len(body) - 4)
        if crc != 0 and zlib.crc32(body[:-4]) != crc:  # 0: written without a CRC
            raise ValueError("attachment CRC mismatch")
    rec = _OPS[op].read(stream)
    if stream.count > len(body):
        raise ValueError("record longer than its frame")
    return [rec]


def _chunk_fields(body: bytes) -> None:
    """Check a chunk's fixed fields against its frame length (cheap, before decompressing)."""
    if len(body) < _CHUNK_FIXED.size + 8:
        raise ValueError("chunk too short")
    _t0, _t1, usize, crc, clen = _CHUNK_FIXED.unpack_from(body, 0)
    if clen not in (0, 3, 4) or bytes(body[32:32 + clen]) not in (b"", b"lz4", b"zstd"):
        raise ValueError("chunk compression field damaged")
    (dlen,) = struct.unpack_from("<Q", body, 32 + clen)
    if 32 + clen + 8 + dlen != len(body) or usize > _MAX_RECORD:
        raise ValueError("chunk lengths do not add up")


_ZSTD_FRAME = b"\x28\xb5\x2f\xfd"


def _zstd_checksummed(body: bytes) -> bool:
    """A chunk body (fields checked) whose data is one zstd frame with a content checksum: format 3
    writes those with no MCAP CRC (the frame's XXH64, checked by the decompressor, takes its place)."""
    (clen,) = struct.unpack_from("<I", body, 28)
    data = 32 + clen + 8
    return (bytes(body[32:32 + clen]) == b"zstd" and bytes(body[data:data + 4]) == _ZSTD_FRAME
            and len(body) > data + 4 and bool(body[data + 4] & 0x04))


def _attachment_fields(body: bytes) -> None:
    """Check an attachment's length fields against its frame length."""
    try:
        off = 16
        (nl,) = struct.unpack_from("<I", body, off)
        off += 4 + nl
        (ml,) = struct.unpack_from("<I", body, off)
        off += 4 + ml
        (dl,) = struct.unpack_from("<Q", body, off)
    except struct.error:
        raise ValueError("attachment too short") from None
    if off + 8 + dl + 4 != len(body):
        raise ValueError("attachment lengths do not add up")


def _resync(mm, start: int, size: int) -> int | None:
    """The offset of the next chunk or attachment from ``start`` whose CRC checks, or None."""
    q = start
    while q < size:
        hits = [i for i in (mm.find(b"\x06", q), mm.find(b"\x09", q)) if i >= 0]
        if not hits:
            return None
        c = min(hits)
        if c + 9 <= size:
            op = mm[c]
            (ln,) = struct.unpack_from("<Q", mm, c + 1)
            if c + 9 + ln <= size and ln <= _MAX_RECORD:
                body = mm[c + 9:c + 9 + ln]
                try:
                    if op == Opcode.CHUNK:
                        _chunk_fields(body)
                        if struct.unpack_from("<I", body, 24)[0] != 0 or _zstd_checksummed(body):
                            _parse(op, body)  # a CRC, or the zstd frame's checksum, to check
                            return c
                    elif len(body) >= 4 and struct.unpack_from("<I", body, len(body) - 4)[0] != 0:
                        _parse(op, body)
                        return c
                except MCAP_ERRORS:
                    pass
        q = c + 1
    return None


def _salvage(path: Path, tail: list):
    size = os.path.getsize(path)
    with open(path, "rb") as f, mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as mm:
        if size < len(MAGIC) or mm[:len(MAGIC)] != MAGIC:
            raise LogError(f"{path} is not an MCAP file")
        pos = len(MAGIC)
        while pos < size:
            if pos + 9 > size:
                tail.append(Tail(pos, mm[pos], None, size - pos))
                yield None  # cut short inside a record head
                return
            op = mm[pos]
            (ln,) = struct.unpack_from("<Q", mm, pos + 1)
            end = pos + 9 + ln
            if op not in _OPS or end > size or ln > _MAX_RECORD:
                nxt = _resync(mm, pos + 1, size)
                if nxt is None:
                    if op in _OPS and end > size:
                        tail.append(Tail(pos, op, ln, size - pos, bytes(mm[pos + 9:size])))
                        yield None  # the record a killed writer was writing
                    else:
                        tail.append(Tail(pos, None, None, size - pos, damaged=True))
                        yield Damaged(pos, f"unreadable record head (opcode 0x{op:02x})")
                        yield None
                    return
                yield Damaged(pos, f"record head damaged (opcode 0x{op:02x}, length {ln})")
                pos = nxt
                continue
            try:
                recs = _parse(op, mm[pos + 9:end])
            except MCAP_ERRORS as exc:
                name = type(exc).__name__
                reason = ("CRC mismatch" if name == "CRCValidationError" else
                          str(exc)[:80] if isinstance(exc, ValueError) and str(exc) else name)
                yield Damaged(pos, f"{_OPS[op].__name__} record damaged ({reason})")
                if op == Opcode.CHUNK or op == Opcode.ATTACHMENT:
                    try:  # the frame itself may be intact: then the next record starts at its end
                        (_chunk_fields if op == Opcode.CHUNK else _attachment_fields)(mm[pos + 9:end])
                        nxt = end
                    except MCAP_ERRORS:
                        nxt = _resync(mm, pos + 1, size)
                else:
                    nxt = _resync(mm, pos + 1, size)
                if nxt is None:
                    tail.append(Tail(pos, op, ln, size - pos, damaged=True))
                    yield None
                    return
                pos = nxt
                continue
            yield from recs
            pos = end
            if op == Opcode.FOOTER:
                return


def cut_short(path: str | os.PathLike) -> bool:
    """The file does not end with MCAP's closing magic: a killed writer's (or one too short to
    hold both magics). False if it cannot be read (the reader says why)."""
    try:
        with open(path, "rb") as fh:
            fh.seek(0, os.SEEK_END)
            if fh.tell() <= 2 * len(MAGIC):
                return True
            fh.seek(-len(MAGIC), os.SEEK_END)
            return fh.read() != MAGIC
    except OSError:
        return False


def _check_path(path: Path) -> Path:
    """The log file ``path`` names (its run.mcap for a folder), checked to be an MCAP file at all:
    a file too short for, or without, MCAP's magic is "not an MCAP file" for every command."""
    if not path.exists():
        raise LogError(f"no such log: {path}")
    if path.is_dir():
        cand = path / "run.mcap"
        if not cand.exists():
            raise LogError(f"{path} is a folder without run.mcap")
        path = cand
    size = os.path.getsize(path)
    if size == 0:
        raise LogError(f"{path} is empty")
    with open(path, "rb") as f:
        head = f.read(len(MAGIC))
    if head != MAGIC:
        short = f" ({size} byte{'s' if size != 1 else ''}, shorter than MCAP's magic)" if size < len(MAGIC) else ""
        raise LogError(f"{path} is not an MCAP file{short}")
    return path


def _not_f16rl(path: Path) -> LogError:
    return LogError(f"{path} is an MCAP file but not an f16rl log (no {S.METADATA_RUN} metadata)")


def open_log(path: str | os.PathLike, *, allow_truncated: bool = False) -> RunLog:
    """Read a whole log (a run folder is accepted for its run.mcap); ``allow_truncated``
    salvages a killed or damaged file (module docstring) instead of refusing it."""
    path = _check_path(Path(path))
    log = RunLog(path=path)
    try:
        _read_into(log, allow_truncated)
    except _ReadFailure as exc:
        if not log.run:  # no f16rl metadata before the damage: recover would find none either
            raise _not_f16rl(path) from None
        if exc.kind == "truncated":
            raise LogError(f"{path} is truncated (killed run?): salvage it with "
                           f"`f16rl logs recover {path}`") from None
        raise LogError(f"{path} is corrupt ({exc.detail}): `f16rl logs recover {path}` keeps every episode "
                       "in its intact records") from None
    return log


# -- the summary section: what `f16rl logs info` reads of an indexed file --------------

@dataclass(frozen=True)
class IndexedAttachment:
    """An attachment as the summary's attachment index describes it (its data not read)."""

    name: str
    media_type: str
    log_time_ns: int
    size: int


@dataclass
class StageCounts:
    """One stage of a log: its episodes per kind, the largest sample count an info of it names,
    the plants they flew on (``f16rl logs info``'s stage table)."""

    stage: str
    episodes: Counter = field(default_factory=Counter)
    samples: int = 0
    plants: set = field(default_factory=set)


def _name(v) -> str:
    return v if isinstance(v, str) else json.dumps(v)


def info_fields(info: dict) -> tuple:
    """(stage, kind, samples, plant) of an episode info, what :func:`stage_table` counts."""
    return (_name(info.get("stage", "?")), _name(info.get("kind", "?")), info.get("samples", 0),
            _name(info.get("plant", "?")))


def stage_table(rows) -> list[StageCounts]:
    """The stages of ``rows`` (:func:`info_fields` of episode infos in episode order), in the
    order they first appear."""
    out: dict[str, StageCounts] = {}
    for stage, kind, samples, plant in rows:
        st = out.get(stage)
        if st is None:
            st = out[stage] = StageCounts(stage)
        st.episodes[kind] += 1
        if isinstance(samples, (int, float)) and samples > st.samples:
            st.samples = samples
        st.plants.add(plant)
    return list(out.values())


@dataclass
class LogSummary:
    """What an indexed log's summary section and index say, with the few records read through
    them (:func:`read_summary`): the run's metadata records, the episodes (counted once their
    info and replay record are in, as :func:`open_log` counts them) by stage and kind, the events
    by kind; no series rows, replay data or attachment data are read."""

    path: Path
    run: dict = field(default_factory=dict)
    config: dict = field(default_factory=dict)
    end: dict | None = None
    recovered: dict | None = None
    episodes: int = 0
    stages: list[StageCounts] = field(default_factory=list)
    event_kinds: Counter = field(default_factory=Counter)
    attachments: list[IndexedAttachment] = field(default_factory=list)
    message_counts: Counter = field(default_factory=Counter)
    topic_roles: dict[str, str] = field(default_factory=dict)
    time_span_ns: tuple[int, int] | None = None
    #: chunks of the file, and those read (the ones holding an episode info, replay record or event)
    chunks: int = 0
    chunks_read: int = 0

    run_id = RunLog.run_id
    log_time_origin_ns = RunLog.log_time_origin_ns
    series_topics = RunLog.series_topics


class NoSummary(Exception):
    """The file has no summary section or index to read it by (``reason`` says which): a
    killed writer's file, or a format before 3 (chunks without message indexes)."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


_FOOTER = struct.Struct("<BQQQI")  # opcode, record length, summary start, summary offset start, summary CRC
_SUMMARY_OPS = (Opcode.SCHEMA, Opcode.CHANNEL, Opcode.STATISTICS, Opcode.ATTACHMENT_INDEX, Opcode.METADATA_INDEX)
_CHUNK_INDEX_HEAD = struct.Struct("<QQQQI")  # start and end time, chunk offset and length, offsets map length
_MESSAGE_INDEX_HEAD = struct.Struct("<BQHI")  # opcode, record length, channel id, byte length of the entries
_MESSAGE_HEAD = struct.Struct("<BQH")  # a Message record's opcode, length, channel id (then 28 bytes to its data)
_METADATA_ATTR = {S.METADATA_RUN: "run", S.METADATA_CONFIG: "config", S.METADATA_END: "end",
                  S.METADATA_RECOVERED: "recovered"}
_JSON = json.JSONDecoder()


@dataclass(frozen=True)
class _ChunkIndex:
    chunk_start_offset: int
    chunk_length: int
    message_index_offsets: dict[int, int]
    message_index_length: int
    compression: str
    compressed_size: int
    uncompressed_size: int


class _RawChunkIndex(bytes):
    """A ChunkIndex record's body, unparsed; ``offset``: the chunk's (its third field)."""

    @property
    def offset(self) -> int:
        return struct.unpack_from("<Q", self, 16)[0]


def _chunk_index(body: bytes) -> _ChunkIndex:
    """A ChunkIndex record's body (struct, not mcap's record reader: a long log has ~30000)."""
    _t0, _t1, start, length, n = _CHUNK_INDEX_HEAD.unpack_from(body, 0)
    at = _CHUNK_INDEX_HEAD.size
    if n % 10:
        raise ValueError("chunk index offsets of a broken length")
    pairs = struct.unpack_from("<" + "HQ" * (n // 10), body, at)
    at += n
    index_length, clen = struct.unpack_from("<QI", body, at)
    at += 12
    compression = bytes(body[at:at + clen]).decode()
    csize, usize = struct.unpack_from("<QQ", body, at + clen)
    return _ChunkIndex(start, length, dict(zip(pairs[0::2], pairs[1::2])), index_length, compression, csize, usize)


def read_summary(path: str | os.PathLike) -> LogSummary:
    """What ``f16rl logs info`` needs of a log, from the file's summary section (statistics,
    schemas and channels, chunk, attachment and metadata indexes) and the few records read
    through it: the metadata records, and in each chunk that holds any (its chunk index says)
    the episode infos, replay records and events, at the offsets its message indexes give. No
    series row or attachment data is decoded; memory is one chunk at a time. The chunks read
    are checked (CRC or zstd checksum, lengths against the index), so damage there is reported
    as :func:`open_log` reports it; damage in a chunk of series rows only is not seen (``f16rl
    replay`` and ``f16rl logs recover`` read every byte).

    Raises :class:`NoSummary` for a file without a summary or message indexes (a killed run's,
    formats before 3: :func:`open_log` reads those whole), :class:`LogError` for a damaged
    summary or chunk, or a file that is not an f16rl log."""
    path = _check_path(Path(path))
    with open(path, "rb") as f:
        return _read_summary(path, f)


def _corrupt(path: Path, detail: str) -> LogError:
    return LogError(f"{path} is corrupt ({detail}): `f16rl logs recover {path}` keeps every episode "
                    "in its intact records")


def _summary_records(path: Path, f) -> list:
    """The summary section's records (its footer found, its CRC checked), chunk indexes as
    :class:`_ChunkIndex`."""
    size = os.fstat(f.fileno()).st_size
    if size < 2 * len(MAGIC) + _FOOTER.size:
        raise NoSummary("too short for a footer")
    footer_at = size - len(MAGIC) - _FOOTER.size
    f.seek(footer_at)
    end = f.read(_FOOTER.size + len(MAGIC))
    if end[-len(MAGIC):] != MAGIC:
        raise NoSummary("it does not end with MCAP's closing magic")
    op, ln, start, _offsets, crc = _FOOTER.unpack_from(end)
    if op != Opcode.FOOTER or ln != _FOOTER.size - 9:
        raise NoSummary("it has no footer")
    if start == 0:
        raise NoSummary("it has no summary section")
    if not len(MAGIC) <= start <= footer_at:
        raise _corrupt(path, "its footer points outside the file")
    f.seek(start)
    data = f.read(footer_at - start)
    if crc and zlib.crc32(end[:_FOOTER.size - 4], zlib.crc32(data)) != crc:
        raise _corrupt(path, "summary CRC mismatch")
    data = memoryview(data)
    out, pos = [], 0
    try:
        while pos < len(data):
            op, ln = struct.unpack_from("<BQ", data, pos)
            body = data[pos + 9:pos + 9 + ln]
            if len(body) != ln:
                raise ValueError("record longer than the summary")
            if op == Opcode.CHUNK_INDEX:  # parsed one at a time when read (a long log has ~30000)
                if ln < _CHUNK_INDEX_HEAD.size:
                    raise ValueError("chunk index too short")
                out.append(_RawChunkIndex(body))
            elif op in _SUMMARY_OPS:
                out.append(_OPS[op].read(ReadDataStream(io.BytesIO(body))))
            pos += 9 + ln
    except MCAP_ERRORS as exc:
        raise _corrupt(path, f"summary unreadable: {type(exc).__name__}") from None
    return out


def _read_at(f, offset: int, length: int) -> bytes:
    f.seek(offset)
    data = f.read(length)
    if len(data) != length:
        raise ValueError("an index points past the end of the file")
    return data


_ZSTD = None


def _chunk_data(buf: bytes, ci: _ChunkIndex) -> bytes:
    """The uncompressed data of the Chunk record at the start of ``buf``, checked against its
    chunk index ``ci``, its CRC or its zstd frame's checksum (ValueError on any mismatch)."""
    global _ZSTD
    op, ln = struct.unpack_from("<BQ", buf, 0)
    if op != Opcode.CHUNK or 9 + ln != ci.chunk_length:
        raise ValueError("chunk record does not match its index")
    body = memoryview(buf)[9:9 + ln]
    _chunk_fields(body)
    _t0, _t1, usize, crc, clen = _CHUNK_FIXED.unpack_from(body, 0)
    compression = bytes(body[32:32 + clen]).decode()
    payload = body[32 + clen + 8:]
    if compression != ci.compression or len(payload) != ci.compressed_size or usize != ci.uncompressed_size:
        raise ValueError("chunk record does not match its index")
    if compression == "":
        data = payload
    elif compression == "zstd":
        if _ZSTD is None:
            import zstandard

            _ZSTD = zstandard.ZstdDecompressor()
        data = _ZSTD.decompress(payload, max_output_size=usize)
    elif compression == "lz4":
        import lz4.frame

        data = lz4.frame.decompress(payload)
    else:
        raise ValueError(f"unknown chunk compression {compression!r}")
    if len(data) != usize:
        raise ValueError("chunk data of another size than its header says")
    if crc and zlib.crc32(data) != crc:
        raise ValueError("CRC mismatch")
    return data


def _replay_episodes(data, version: int) -> np.ndarray:
    """The episode numbers of a replay record (a v2 batch's row table, without the rest parsed)."""
    if version != 2:
        return np.asarray(ReplayBatch(bytes(data), version).episodes, np.uint64)
    from f16rl.recording.records import REPLAY_ROW_DTYPE

    (count,) = struct.unpack_from("<I", data, 0)
    if 4 + count * REPLAY_ROW_DTYPE.itemsize > len(data):
        raise ValueError("replay record shorter than its row table")
    return np.frombuffer(data, REPLAY_ROW_DTYPE, count, 4)["episode"].astype(np.uint64)


def _json_records(msgs: list, what: str) -> list[dict]:
    """Each message's JSON object, decoded in one pass (a JSON array of them)."""
    if not msgs:
        return []
    try:
        out = _JSON.decode("[" + b",".join(msgs).decode("utf-8") + "]")
    except ValueError:
        out = [_json(bytes(m), what) for m in msgs]  # (names the bad record)
    if len(out) != len(msgs) or not all(isinstance(d, dict) for d in out):
        raise LogError(f"corrupt {what} record (not a JSON object)")
    return out


def _read_summary(path: Path, f) -> LogSummary:
    recs = _summary_records(path, f)
    schemas = {r.id: r for r in recs if isinstance(r, Schema)}
    channels = {r.id: r for r in recs if isinstance(r, Channel)}
    stats = next((r for r in recs if isinstance(r, _mr.Statistics)), None)
    chunk_indexes = sorted((r for r in recs if isinstance(r, _RawChunkIndex)), key=lambda c: c.offset)
    if stats is None:
        raise NoSummary("its summary has no statistics")
    if stats.chunk_count != len(chunk_indexes):
        raise NoSummary("its summary indexes only some of its chunks")
    out = LogSummary(path=path, chunks=len(chunk_indexes))
    try:
        for mi in (r for r in recs if isinstance(r, _mr.MetadataIndex) and r.name in _METADATA_ATTR):
            body = _read_at(f, mi.offset, mi.length)
            if body[0] != Opcode.METADATA:
                raise ValueError("metadata index points at another record")
            meta = Metadata.read(ReadDataStream(io.BytesIO(body[9:])))
            setattr(out, _METADATA_ATTR[meta.name], dict(meta.metadata))  # the last of each name, as open_log
    except MCAP_ERRORS as exc:
        raise _corrupt(path, f"metadata record: {str(exc)[:60] or type(exc).__name__}") from None
    if not out.run:
        raise _not_f16rl(path)
    version = out.run.get("format_version", "")
    if version.split(".")[0] not in S.READ_MAJORS:
        raise LogError(f"{path} has log format {version or '?'}, this f16rl reads "
                       f"{', '.join(m + '.x' for m in S.READ_MAJORS)}")
    roles: dict[int, str | None] = {}
    replay_version: dict[int, int] = {}
    for cid, ch in sorted(channels.items()):
        schema = schemas.get(ch.schema_id)
        role = roles[cid] = channel_role(ch.topic, schema.name if schema is not None else None)
        if role is not None:
            out.topic_roles.setdefault(ch.topic, role)
        if role == ROLE_REPLAY:
            if ch.message_encoding not in S.REPLAY_ENCODINGS:  # open_log decides (and words) what it reads
                raise NoSummary(f"its replay records are in encoding {ch.message_encoding!r}")
            replay_version[cid] = S.REPLAY_ENCODINGS[ch.message_encoding]
    counts = dict(stats.channel_message_counts)
    if stats.message_count and not counts:
        raise NoSummary("its statistics count no messages per channel")
    for cid, n in counts.items():
        if cid in channels:
            out.message_counts[channels[cid].topic] += n
    if stats.message_count:
        out.time_span_ns = (stats.message_start_time, stats.message_end_time)
    out.attachments = [IndexedAttachment(a.name, a.media_type, a.log_time, a.data_size)
                       for a in sorted((r for r in recs if isinstance(r, _mr.AttachmentIndex)), key=lambda a: a.offset)]
    wanted = {cid for cid, r in roles.items() if r in (ROLE_EPISODE, ROLE_REPLAY, ROLE_EVENT)}
    if any(counts.get(cid, 0) for cid in wanted) and not any(struct.unpack_from("<I", ci, 32)[0]
                                                             for ci in chunk_indexes):
        raise NoSummary("its chunks have no message indexes (a format before 3)")
    found: Counter = Counter()
    replayed: list = []  # the episode numbers of every replay record (arrays)
    rows: list[tuple] = []  # (episode, (stage, kind, plant), samples) of every info
    keys: dict[tuple, tuple] = {}  # one tuple object per (stage, kind, plant)
    for raw in chunk_indexes:
        try:
            ci = _chunk_index(raw)
        except MCAP_ERRORS as exc:
            raise _corrupt(path, f"summary unreadable: chunk index ({type(exc).__name__})") from None
        here = [cid for cid in ci.message_index_offsets if cid in wanted]
        if not here:
            continue
        try:
            buf = _read_at(f, ci.chunk_start_offset, ci.chunk_length + ci.message_index_length)
            data = _chunk_data(buf, ci)
            size = len(data)
            infos, events = [], []
            for cid in here:
                at = ci.message_index_offsets[cid] - ci.chunk_start_offset
                op, ln, ch, n = _MESSAGE_INDEX_HEAD.unpack_from(buf, at)
                if op != Opcode.MESSAGE_INDEX or ch != cid or ln != 6 + n or n % 16:
                    raise ValueError("message index does not match its chunk index")
                offs = np.frombuffer(buf, "<u8", n // 8, at + _MESSAGE_INDEX_HEAD.size)[1::2].tolist()
                found[cid] += len(offs)
                role = roles[cid]
                into = infos if role == ROLE_EPISODE else events if role == ROLE_EVENT else None
                for off in offs:
                    mop, mln, mch = _MESSAGE_HEAD.unpack_from(data, off)
                    if mop != Opcode.MESSAGE or mch != cid or mln < 22 or off + 9 + mln > size:
                        raise ValueError("message index points at another record")
                    if into is not None:
                        into.append(data[off + 31:off + 9 + mln])
                    else:
                        replayed.append(_replay_episodes(data[off + 31:off + 9 + mln], replay_version[cid]))
            for i in _json_records(infos, "episode"):
                ep = i.get("episode")
                if isinstance(ep, int):  # (an info without its number is no episode, as open_log reads it)
                    stage, kind, samples, plant = info_fields(i)
                    key = (stage, kind, plant)
                    rows.append((ep, keys.setdefault(key, key), samples))
            out.event_kinds.update(_name(e.get("kind", "?")) for e in _json_records(events, "event"))
        except MCAP_ERRORS as exc:
            raise _corrupt(path, f"chunk at byte {ci.chunk_start_offset}: {str(exc)[:60] or type(exc).__name__}") \
                from None
        out.chunks_read += 1
    if any(found[cid] != counts.get(cid, 0) for cid in wanted):
        raise NoSummary("its message indexes and its statistics count different records")
    # as open_log: an episode counts once its info and its replay record are in
    replayed = set(np.unique(np.concatenate(replayed)).tolist()) if replayed else set()
    kept = sorted((r for r in rows if r[0] in replayed), key=lambda r: r[0])
    out.episodes = len(kept)
    out.stages = stage_table((k[0], k[1], samples, k[2]) for _, k, samples in kept)
    return out


def _read_into(log: RunLog, allow_truncated: bool) -> None:
    path = log.path
    schemas: dict[int, Schema] = {}
    topics: dict[int, str] = {}
    roles: dict[int, str | None] = {}
    t_min, t_max = None, None
    footer = False
    replay_version: dict[int, int] = {}
    lost: set[int] = set()  # episodes with a message on a channel lost to damage (salvage, formats 1-2)
    lost_times: list[int] = []  # log times of such messages (format 3: the episode's window holds them)
    tail: list[Tail] = []
    for rec in iter_records(path, allow_truncated, tail):
        if rec is None:
            log.truncated = True
            log.tail = tail[-1] if tail else None
            break
        if isinstance(rec, Damaged):
            log.damaged.append((rec.offset, rec.reason))
            continue
        if isinstance(rec, Message):
            ch = rec.channel_id
            role = roles.get(ch, False)
            if role is False:
                if allow_truncated:  # its channel record was damaged
                    lost_times.append(rec.log_time)
                    if log.format_major < 3 and len(rec.data) >= 16 and len(rec.data) % 8 == 0:
                        lost.add(int(np.frombuffer(rec.data, "<f8", 1)[0]))  # a series row names its episode
                    continue
                raise LogError(f"{path} is corrupt (message on unknown channel {ch})")
            log.message_counts[topics[ch]] += 1
            t = rec.log_time
            if t_min is None or t < t_min:
                t_min = t
            if t_max is None or t > t_max:
                t_max = t
            if role == ROLE_EPISODE:
                log.infos.append(_json(rec.data, "episode"))
            elif role == ROLE_REPLAY:
                batch = ReplayBatch(rec.data, replay_version.get(ch, 1))
                for i, ep in enumerate(batch.episodes.tolist()):
                    log._replay_at[ep] = (batch, i)
            elif role == ROLE_SERIES:
                rows = log._rows.get(ch)
                if rows is not None:  # format 3: by log time
                    rows[0].append(t)
                    rows[1].append(rec.data)
                elif ch in log._series_columns:
                    # formats 1-2: column 0 is the episode number (float64), by the recorder's layout
                    ep = int(np.frombuffer(rec.data, "<f8", 1)[0]) if len(rec.data) >= 8 else -1
                    log._series[ep].append((ch, rec.data))
            elif role == ROLE_CONTEXT:
                try:
                    cid, ctx = ReplayContext.from_json(rec.data)
                except (ValueError, KeyError, TypeError):
                    raise LogError(f"{path} is corrupt (bad context record)") from None
                log.contexts[cid] = ctx
            elif role == ROLE_EVENT:
                log.events.append(_json(rec.data, "event"))
        elif isinstance(rec, Schema):
            schemas.setdefault(rec.id, rec)
        elif isinstance(rec, Channel):
            if rec.id in topics:  # the summary section repeats the channels
                continue
            topics[rec.id] = rec.topic
            schema = schemas.get(rec.schema_id)
            role = channel_role(rec.topic, schema.name if schema is not None else None)
            roles[rec.id] = role
            if role is not None:
                log.topic_roles.setdefault(rec.topic, role)
            if role == ROLE_REPLAY:
                if rec.message_encoding not in S.REPLAY_ENCODINGS:
                    raise LogError(f"{path} has replay records in encoding {rec.message_encoding!r}, this "
                                   f"f16rl reads {', '.join(S.REPLAY_ENCODINGS)}")
                replay_version[rec.id] = S.REPLAY_ENCODINGS[rec.message_encoding]
            if role == ROLE_SERIES and schema is not None:
                cols = S.definition_columns(schema.data)
                log._series_columns[rec.id] = cols
                if cols and cols[0] != "episode":
                    log._rows[rec.id] = ([], [])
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
        raise _not_f16rl(path)
    version = log.run.get("format_version", "")
    if version.split(".")[0] not in S.READ_MAJORS:
        raise LogError(f"{path} has log format {version or '?'}, this f16rl reads "
                       f"{', '.join(m + '.x' for m in S.READ_MAJORS)}")
    _assign_rows(log)
    log.seen_episodes = {int(i["episode"]) for i in log.infos if isinstance(i.get("episode"), int)}
    log.seen_episodes |= set(log._replay_at)
    if log.tail is not None and log.tail.body:
        log.tail_episodes, log.tail_more_episodes = _tail_episodes(log.tail, roles, replay_version)
    if lost_times and log.format_major >= 3:
        lost |= _episodes_at(log, lost_times)
    # an episode counts once its info and its replay record are in (a killed run may have cut
    # between them); replay records without info are dropped the same way
    keep = log._replay_at
    if log.damaged or lost:  # and, past damage, once its context and whole series survived too
        keep = {ep: at for ep, at in keep.items() if ep not in lost and _complete(log, ep, at)}
    log.infos = sorted((i for i in log.infos if i.get("episode") in keep), key=lambda i: i["episode"])
    log.time_span_ns = None if t_min is None else (t_min, t_max)


def _chunk_prefix(body: bytes) -> bytes:
    """The uncompressed bytes a cut-short Chunk record's ``body`` (its prefix in the file) still
    gives: its data stored as is, or what a streaming decompressor makes of the compressed prefix
    (b"" when not even the chunk's fixed fields are there)."""
    if len(body) < _CHUNK_FIXED.size:
        return b""
    (clen,) = struct.unpack_from("<I", body, 28)
    start = 32 + clen + 8
    if clen not in (0, 3, 4) or len(body) <= start:
        return b""
    compression, data = bytes(body[32:32 + clen]), body[start:]
    try:
        if compression == b"":
            return bytes(data)
        if compression == b"zstd":
            import zstandard

            return zstandard.ZstdDecompressor().decompressobj().decompress(data)
        if compression == b"lz4":
            import lz4.frame

            return lz4.frame.LZ4FrameDecompressor().decompress(data)
    except MCAP_ERRORS:
        pass
    return b""


def _tail_episodes(tail: Tail, roles: dict[int, str | None], replay_version: dict[int, int]) -> tuple[set[int], int]:
    """The episode numbers the readable prefix of a cut-short record names (its episode infos and
    the rows of its replay record, which a flush writes first), and how many more episodes that
    replay record declares than the prefix holds rows of: what the log itself says was lost in
    its last, unfinished record."""
    from f16rl.recording.records import _BATCH_HEAD, REPLAY_ROW_DTYPE

    if tail.opcode == Opcode.CHUNK:
        data = _chunk_prefix(tail.body)
    elif tail.opcode == Opcode.MESSAGE:
        data = bytes([Opcode.MESSAGE]) + struct.pack("<Q", tail.length or 0) + tail.body
    else:
        return set(), 0
    eps: set[int] = set()
    more = 0
    pos, head = 0, struct.Struct("<BQHIQQ")  # a Message record: opcode, length, channel, sequence, times
    while pos + head.size <= len(data):
        op, ln, ch, _seq, _t, _pub = head.unpack_from(data, pos)
        if op != Opcode.MESSAGE or ln < head.size - 9:
            break
        end = pos + 9 + ln
        body = data[pos + head.size:min(end, len(data))]
        role = roles.get(ch)
        if role == ROLE_EPISODE and end <= len(data):
            try:
                ep = json.loads(body).get("episode")
            except (ValueError, AttributeError):
                ep = None
            if isinstance(ep, int):
                eps.add(ep)
        elif role == ROLE_REPLAY and replay_version.get(ch) == 2 and len(body) >= _BATCH_HEAD.size:
            (count,) = _BATCH_HEAD.unpack_from(body, 0)
            rows = min(count, (len(body) - _BATCH_HEAD.size) // REPLAY_ROW_DTYPE.itemsize)
            got = np.frombuffer(body, REPLAY_ROW_DTYPE, rows, _BATCH_HEAD.size)["episode"]
            eps.update(int(e) for e in got)
            more = max(more, count - rows)
        pos = end
    return eps, more


def _windows(log: RunLog) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """Start and end log times of every episode with an info, sorted, and their numbers."""
    wins = sorted((log._episode_window(i) + (int(i["episode"]),)) for i in log.infos if "episode" in i)
    return (np.array([w[0] for w in wins], np.int64), np.array([w[1] for w in wins], np.int64),
            [w[2] for w in wins])


def _assign_rows(log: RunLog) -> None:
    """Format 3: each series channel's rows to the episode whose window holds their log times."""
    if not log._rows:
        return
    starts, ends, eps = _windows(log)
    for ch, (times, _) in log._rows.items():
        if not times:
            continue
        t = np.asarray(times, np.int64)
        if np.any(np.diff(t) < 0):
            raise LogError(f"{log.path} is corrupt (series rows out of time order)")
        lo = np.searchsorted(t, starts, "left")
        hi = np.searchsorted(t, ends, "left")
        for k in np.flatnonzero(hi > lo).tolist():
            log._series_at[eps[k]] = (ch, int(lo[k]), int(hi[k]))


def _episodes_at(log: RunLog, times: list[int]) -> set[int]:
    """The episodes whose windows hold any of ``times``."""
    starts, ends, eps = _windows(log)
    if not eps:
        return set()
    t = np.asarray(times, np.int64)
    k = np.searchsorted(starts, t, "right") - 1
    ok = (k >= 0) & (t < ends[np.maximum(k, 0)])
    return {eps[i] for i in k[ok].tolist()}


def _complete(log: RunLog, ep: int, at: tuple[ReplayBatch, int]) -> bool:
    batch, i = at
    row = batch.rows[i]
    if int(row["context_id"]) not in log.contexts:
        return False
    got = log._series_at.get(ep)
    if got is not None:
        return got[2] - got[1] == int(row["length"])
    msgs = log._series.get(ep)
    if not msgs:
        return True
    cols = log._series_columns.get(msgs[0][0])
    if cols is None:
        return False
    rows = sum(len(d) for _, d in msgs) // (8 * len(cols))
    return rows == int(row["length"])


def series_row_episode(log: RunLog, channel_id: int, log_time: int, data: bytes) -> int | None:
    """The episode a series row (on ``channel_id`` of ``log``'s file) belongs to, or None."""
    cols = log._series_columns.get(channel_id)
    if cols and cols[0] == "episode":
        return int(np.frombuffer(data, "<f8", 1)[0]) if len(data) >= 8 else None
    win = getattr(log, "_win_cache", None)
    if win is None:
        win = log._win_cache = _windows(log)
    starts, ends, eps = win
    k = int(np.searchsorted(starts, log_time, "right")) - 1
    return eps[k] if k >= 0 and log_time < ends[k] else None
