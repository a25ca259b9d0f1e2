"""Salvage the log of a killed or damaged run into a valid, indexed MCAP file.

A writer killed mid-run leaves a file without summary or footer that ``make_reader``
refuses. Because the recorder flushes after every episode (one chunk per flush), reading
the file up to its first damaged or cut-short record yields every completed episode before
it; past a damaged record the salvaging reader (reader.py, ``allow_truncated=True``)
resynchronises on MCAP's framing and keeps the intact episodes after it too. They are
written again, with the schemas, channels, metadata and attachments that survived, into a
fresh file that has an index. Messages of an episode whose info, replay record, context or
series did not survive whole (killed mid-episode, or in a damaged chunk) are dropped.

What was lost is said from the log's own records: the damaged records skipped and the episode
numbers missing between kept ones (holes), and the tail: the record the file ends in (a killed
writer's unfinished chunk, or bytes that are no record at all) and the episodes that the records
say were there after the last kept one (infos or replay rows that survived without the rest of
their episode, the readable prefix of the unfinished chunk, whose replay record a flush writes
first, the episode count of an event, which counts the episodes recorded before it, and of a
closing record, when one survived).
"""

from __future__ import annotations

import json
import os
import struct
from pathlib import Path

import numpy as np
from mcap.opcode import Opcode
from mcap.records import Attachment, Channel, Message, Metadata, Schema
from mcap.writer import CompressionType, Writer

from f16rl.errors import LogError
from f16rl.fileio import NotARegularFile, check_target, replace_into
from f16rl.recording import schemas as S
from f16rl.recording.reader import (ROLE_EPISODE, ROLE_REPLAY, ROLE_SERIES, Damaged, RunLog, Tail, _check_path,
                                    channel_role, episode_ranges, iter_records, open_log, series_row_episode)
from f16rl.recording.records import ReplayBatch


def default_output(src: Path) -> Path:
    """``run.mcap`` -> ``run.recovered.mcap`` in the same folder (what ``-o`` defaults to)."""
    return src.with_name(src.stem + ".recovered.mcap")


class Recovered(tuple):
    """``(path, episodes)``, with what was lost: ``damaged`` [(byte offset, reason)], ``lost``
    (episode numbers below the last kept one that were not kept, when records were damaged),
    ``tail`` (episode numbers after the last kept one that the log's records name) and
    ``tail_note`` (how the tail was lost, None when the file ends where it should)."""

    def __new__(cls, path: Path, episodes: int, damaged: list, lost: list[int], tail: list[int] | None = None,
                tail_note: str | None = None, tail_offset: int | None = None):
        self = super().__new__(cls, (path, episodes))
        self.path, self.episodes, self.damaged, self.lost = path, episodes, damaged, lost
        self.tail, self.tail_note, self._tail_offset = list(tail or []), tail_note, tail_offset
        return self

    def describe(self) -> str:
        text = f"recovered {self.episodes} complete episodes into {self.path}"
        holes = [d for d in self.damaged if d[0] != self._tail_offset]  # the tail is said below
        if holes:
            off, why = holes[0]
            text += (f"; skipped {len(holes)} damaged record(s), the first at byte {off} ({why})")
            if self.lost:
                text += f", losing episodes {episode_ranges([{'episode': e} for e in self.lost])}"
        if self.tail_note:
            text += f"; lost the tail: {self.tail_note}"
        return text


def _record_words(tail: Tail) -> str:
    """How the file ends, in words: the unfinished record, or the bytes that are none."""
    if tail.damaged:
        return f"its last {tail.available} bytes, from byte {tail.offset}, are no readable record"
    name = tail.record_name
    what = f"an {name}" if name[0] in "AEIOU" else f"a {name}"
    if tail.length is None:
        return f"the log ends mid-record: {tail.available} bytes of {what} record's head, at byte {tail.offset}"
    if tail.opcode == Opcode.ATTACHMENT and len(tail.body) >= 20:
        (n,) = struct.unpack_from("<I", tail.body, 16)
        if len(tail.body) >= 20 + n:
            what += f" ({bytes(tail.body[20:20 + n]).decode('utf-8', 'replace')!r})"
    return (f"the log ends mid-record: {what} record cut short, {tail.available} of its {9 + tail.length} "
            f"bytes in the file")


#: records whose loss loses something: episodes (a chunk, a message outside chunks), an attachment,
#: a metadata record (the others, message indexes and the summary, are written anew)
_HOLDING = (Opcode.CHUNK, Opcode.MESSAGE, Opcode.ATTACHMENT, Opcode.METADATA)
_KNOWN = frozenset(int(op) for op in Opcode)


def _lost_tail(log: RunLog, done: set[int]) -> tuple[list[int], str | None]:
    """The episodes after the last kept one that the log's own records name, and the words for
    the lost tail (None: nothing of the file's end is lost and no record names a later episode).
    Named by: records of an episode that survived without the rest of it (an info without its
    replay record...), the readable prefix of the record the file ends in, and the episode counts
    of the records that survived (an event counts the episodes recorded before it, the closing
    record all of them)."""
    top = max(done, default=-1)
    partial = {e for e in log.seen_episodes if e > top}
    named = partial | {e for e in log.tail_episodes if e > top}
    declared = None
    if log.end is not None:
        try:
            declared = int(log.end.get("episodes", ""))
        except ValueError:
            declared = None
    if declared is not None and declared > top + 1:
        named |= set(range(top + 1, declared))
    # an event (stage start and end, every evaluation) counts the episodes recorded before it
    counted = max((e["episode"] for e in log.events if isinstance(e.get("episode"), int)), default=None)
    if counted is not None and counted > top + 1:
        named |= set(range(top + 1, counted))
    tail = log.tail
    if tail is not None and not tail.damaged and tail.opcode in _KNOWN and tail.opcode not in _HOLDING:
        tail = None  # a record of the index or summary, which the recovered file has anew: nothing lost
    if tail is None and not named:
        return [], None
    how = [_record_words(tail)] if tail is not None else []
    if partial:
        how.append(f"records of episode{'s' if len(partial) > 1 else ''} "
                   f"{episode_ranges([{'episode': e} for e in partial])} survived without the rest")
    if declared is not None and declared > top + 1:
        how.append(f"its closing record counts {declared} episodes")
    if counted is not None and counted > top + 1:
        how.append(f"an event that survived counts {counted} episodes before it")
    how = "; ".join(how)
    more = log.tail_more_episodes
    if named:
        eps = episode_ranges([{"episode": e} for e in named])
        also = f" and {more} more its replay record declares" if more else ""
        return sorted(named), f"episode{'s' if len(named) + more > 1 else ''} {eps}{also} ({how})"
    if more:
        return [], f"{more} episode(s) its replay record declares ({how})"
    if tail.opcode in (Opcode.CHUNK, Opcode.MESSAGE):
        return [], f"episodes not numbered by any surviving record ({how})"
    if tail.damaged or tail.opcode not in _KNOWN:
        return [], f"episodes not numbered by any surviving record, if any ({how})"
    return [], f"no episode ({how})"


def _salvaged(path: Path) -> RunLog:
    return open_log(path, allow_truncated=True)


def recover(src: str | os.PathLike, dst: str | os.PathLike | None = None) -> Recovered:
    """Write the salvaged log to ``dst`` (default :func:`default_output`); returns
    ``(dst, episodes)`` (a :class:`Recovered`)."""
    src = _check_path(Path(src))
    dst = Path(dst) if dst is not None else default_output(src)
    if dst.resolve() == src.resolve():
        raise LogError("recover needs an output file other than its input")
    try:
        check_target(dst)  # a device node or FIFO is refused, never replaced by the log
    except NotARegularFile as exc:
        raise LogError(str(exc)) from None
    log = _salvaged(src)
    done = {int(i["episode"]) for i in log.infos}
    # episodes whose records partly survived (replay without info, info past damage without its
    # context or series...) are dropped message by message below
    filter_infos = bool(log.damaged) or bool(set(log._replay_at) - done)
    tmp = dst.with_name(dst.name + ".tmp")
    schema_map: dict[int, int] = {}
    schema_name: dict[int, str] = {}
    channel_map: dict[int, int] = {}
    role_of: dict[int, str | None] = {}
    replay_version: dict[int, int] = {}
    truncated = False
    dst.parent.mkdir(parents=True, exist_ok=True)
    try:
        with open(tmp, "wb") as f:
            w = Writer(f, compression=CompressionType.ZSTD)
            w.start(profile=S.PROFILE, library="f16rl logs recover")
            for rec in iter_records(src, allow_truncated=True):
                if rec is None:
                    truncated = True
                    break
                if isinstance(rec, Damaged):
                    continue
                if isinstance(rec, Schema) and rec.id not in schema_map:
                    schema_map[rec.id] = w.register_schema(rec.name, rec.encoding, rec.data)
                    schema_name[rec.id] = rec.name
                elif isinstance(rec, Channel) and rec.id not in channel_map:
                    channel_map[rec.id] = w.register_channel(
                        rec.topic, rec.message_encoding, schema_map.get(rec.schema_id, 0), dict(rec.metadata))
                    role_of[rec.id] = channel_role(rec.topic, schema_name.get(rec.schema_id))
                    if role_of[rec.id] == ROLE_REPLAY:
                        replay_version[rec.id] = S.REPLAY_ENCODINGS.get(rec.message_encoding, 0)
                elif isinstance(rec, Message):
                    if rec.channel_id not in channel_map:
                        continue  # its channel record was damaged
                    data = _keep(log, rec, role_of.get(rec.channel_id), done, filter_infos,
                                 replay_version.get(rec.channel_id, 0))
                    if data is not None:
                        w.add_message(channel_map[rec.channel_id], rec.log_time, data, rec.publish_time,
                                      rec.sequence)
                elif isinstance(rec, Metadata):
                    w.add_metadata(rec.name, dict(rec.metadata))
                elif isinstance(rec, Attachment):
                    w.add_attachment(rec.create_time, rec.log_time, rec.name, rec.media_type, rec.data)
            top = max(done, default=-1)
            lost = sorted(set(range(top + 1)) - done)
            tail, tail_note = _lost_tail(log, done)
            meta = {"source": str(src), "episodes": str(len(done)), "source_truncated": str(truncated).lower()}
            if log.damaged:
                meta["damaged_records"] = json.dumps([[int(o), r] for o, r in log.damaged])
                meta["lost_episodes"] = episode_ranges([{"episode": e} for e in lost])
            if tail_note:
                meta["lost_tail"] = tail_note
            w.add_metadata(S.METADATA_RECOVERED, meta)
            w.finish()
        replace_into(tmp, dst)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return Recovered(dst, len(done), list(log.damaged), lost if log.damaged else [], tail, tail_note,
                     log.tail.offset if log.tail is not None and log.tail.damaged else None)


def _keep(log: RunLog, rec: Message, role: str | None, done: set[int], filter_infos: bool,
          replay_version: int) -> bytes | None:
    if role == ROLE_REPLAY:
        batch = ReplayBatch(rec.data, replay_version)
        return batch.subset(np.isin(batch.episodes, np.fromiter(done, np.uint64, len(done))))
    if role == ROLE_SERIES:
        return rec.data if series_row_episode(log, rec.channel_id, rec.log_time, rec.data) in done else None
    if role == ROLE_EPISODE and filter_infos:
        try:
            ep = int(json.loads(rec.data)["episode"])
        except (ValueError, KeyError, TypeError):
            return None
        return rec.data if ep in done else None
    return rec.data
