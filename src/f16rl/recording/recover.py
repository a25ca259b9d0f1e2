"""Salvage the log of a killed run into a valid, indexed MCAP file.

A writer killed mid-run leaves a file without summary or footer that ``make_reader``
refuses. Because the recorder flushes after every episode, streaming the file up to its
first damaged record yields every completed episode; they are written again, with the
schemas, channels, metadata and attachments, into a fresh file that has an index.
Messages of an episode whose info record did not make it (killed mid-episode) are dropped.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from mcap.records import Attachment, Channel, Message, Metadata, Schema
from mcap.writer import CompressionType, Writer

from f16rl.errors import LogError
from f16rl.recording import schemas as S
from f16rl.recording.reader import _check_path, iter_records, open_log
from f16rl.recording.records import ReplayBatch


def _complete_episodes(path: Path) -> set[int]:
    log = open_log(path, allow_truncated=True)
    return {int(i["episode"]) for i in log.infos}


def recover(src: str | os.PathLike, dst: str | os.PathLike | None = None) -> tuple[Path, int]:
    """Write the salvaged log to ``dst`` (default ``<src stem>.recovered.mcap``); returns (dst, episodes)."""
    src = Path(src)
    _check_path(src)
    if src.is_dir():
        src = src / "run.mcap"
    dst = Path(dst) if dst is not None else src.with_name(src.stem + ".recovered.mcap")
    if dst.resolve() == src.resolve():
        raise LogError("recover needs an output file other than its input")
    done = _complete_episodes(src)
    tmp = dst.with_name(dst.name + ".tmp")
    schema_map: dict[int, int] = {}
    channel_map: dict[int, int] = {}
    topic_of: dict[int, str] = {}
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
                if isinstance(rec, Schema) and rec.id not in schema_map:
                    schema_map[rec.id] = w.register_schema(rec.name, rec.encoding, rec.data)
                elif isinstance(rec, Channel) and rec.id not in channel_map:
                    channel_map[rec.id] = w.register_channel(
                        rec.topic, rec.message_encoding, schema_map.get(rec.schema_id, 0), dict(rec.metadata))
                    topic_of[rec.id] = rec.topic
                    if rec.topic == S.TOPIC_REPLAY:
                        replay_version[rec.id] = S.REPLAY_ENCODINGS.get(rec.message_encoding, 0)
                elif isinstance(rec, Message):
                    data = _keep(rec, topic_of.get(rec.channel_id, ""), done, replay_version.get(rec.channel_id, 0))
                    if data is not None:
                        w.add_message(channel_map[rec.channel_id], rec.log_time, data, rec.publish_time,
                                      rec.sequence)
                elif isinstance(rec, Metadata):
                    w.add_metadata(rec.name, dict(rec.metadata))
                elif isinstance(rec, Attachment):
                    w.add_attachment(rec.create_time, rec.log_time, rec.name, rec.media_type, rec.data)
            w.add_metadata(S.METADATA_RECOVERED, {"source": str(src), "episodes": str(len(done)),
                                                 "source_truncated": str(truncated).lower()})
            w.finish()
        os.replace(tmp, dst)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return dst, len(done)


def _keep(rec: Message, topic: str, done: set[int], replay_version: int) -> bytes | None:
    if topic == S.TOPIC_REPLAY:
        batch = ReplayBatch(rec.data, replay_version)
        return batch.subset(np.isin(batch.episodes, np.fromiter(done, np.uint64, len(done))))
    if topic.startswith(S.TOPIC_SERIES_PREFIX):
        ep = int(np.frombuffer(rec.data, "<f8", 1)[0]) if len(rec.data) >= 8 else -1
        return rec.data if ep in done else None
    return rec.data
