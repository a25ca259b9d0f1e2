"""f16rl's MCAP writer: an indexed MCAP file, one chunk per flush, written with mcap's
public record classes.

Every record goes through ``mcap.records`` (Header, Schema, Channel, Metadata, Attachment,
Chunk, DataEnd, Statistics, ChunkIndex, AttachmentIndex, MetadataIndex, SummaryOffset,
Footer) and ``mcap.data_stream.RecordBuilder``; nothing of ``mcap.writer.Writer``'s private
state is touched. Two kinds of bulk content are packed by numpy/struct instead of one
Python object per item: the Message records inside a chunk's data (the chunk's opaque
payload, :data:`MSG_HEAD` + data each) and the (log time, offset) entries of a
MessageIndex record, which is then framed by the RecordBuilder. The layout is the one
mcap's own Writer writes (and the one ``@mcap/core``'s ``McapIndexedReader``, Foxglove's
reader, needs)::

    magic, Header
    Schema, Channel (each before its channel's first message), Metadata, Attachment,
    Chunk followed by one MessageIndex per channel in it, ...
    DataEnd (CRC of the data section)
    summary: Schema*, Channel*, Statistics, ChunkIndex*, AttachmentIndex*, MetadataIndex*,
             SummaryOffset*
    Footer (CRC of the summary), magic

Why not ``mcap.writer.Writer``: it builds a Message object per message (~5 us each, a
100 Hz series row costs ~0.1 us here) and compresses every chunk with
``zstandard.compress`` (level 3, a new context per call); f16rl writes one chunk per
episode or trainer batch, so that per-flush cost was most of the logging budget
(benchmarks/bench_recording.py). This writer reuses one level-:data:`ZSTD_LEVEL` context
with small match tables, and stores near-random chunks uncompressed (MCAP compression "",
which every reader reads): an exploring agent's actions (~4.6 bits per byte) shrink by only a
third under zstd, at half the cost of a training flush (:data:`STORE_RATIO`).

Crash safety: a chunk and its message indexes are written in one ``write`` at
:meth:`LogWriter.flush`, then the stream is flushed, so a run killed at any moment leaves
a file whose every complete chunk a stream reader (and ``f16rl logs recover``) reads.
"""

from __future__ import annotations

import struct
import zlib
from collections import defaultdict

import numpy as np
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (Attachment, AttachmentIndex, Channel, Chunk, ChunkIndex, DataEnd, Footer, Header, Metadata,
                          MetadataIndex, Schema, Statistics, SummaryOffset)

#: MCAP's magic, at both ends of the file
MAGIC = b"\x89MCAP0\r\n"
#: MCAP Message record head: opcode, record length, channel id, sequence, log time, publish time
MSG_HEAD = struct.Struct("<BQHIQQ")
#: bytes of a Message record besides its data (the opcode and length included)
MSG_OVERHEAD = MSG_HEAD.size
#: MessageIndex record body head: channel id, byte length of the entries
_INDEX_HEAD = struct.Struct("<HI")
#: bytes of a MessageIndex record besides its entries, of a Chunk record besides its compression name and data
_INDEX_FIXED = 9 + _INDEX_HEAD.size
_CHUNK_FIXED = 9 + 8 + 8 + 8 + 4 + 4 + 8
#: a training-batch chunk that zstd leaves above this share of its size is near-random (an
#: exploring agent's actions: ~4.6 bits per byte): the next training chunks are stored
#: uncompressed (MCAP compression ""), which halves the cost of a training flush, and every
#: PROBE_EVERY-th is compressed again to see whether the content has become compressible
STORE_RATIO = 0.5
STORE_MIN_BYTES = 4096
PROBE_EVERY = 16
#: zstd level of the chunks: level 1 is within a few per cent of level 3 on these records
#: (float64 rows, small-integer actions) at ~1.5x the speed
ZSTD_LEVEL = 1


class _ChannelIndex:
    """The (log time, offset in the chunk's uncompressed data) entries of one channel in the open chunk."""

    __slots__ = ("times", "offsets", "segments", "arrays")

    def __init__(self) -> None:
        self.times: list[int] = []
        self.offsets: list[int] = []
        #: (base offset, log times, offsets from base) of packed blocks
        self.segments: list[tuple[int, list[int], list[int]]] = []
        self.arrays: list[tuple[np.ndarray, np.ndarray]] = []

    def entries(self) -> bytes:
        """The MessageIndex record's entries: u64 log time, u64 offset, in file (= log-time) order."""
        times, offsets = self.times, self.offsets
        if self.segments:
            if not times and len(self.segments) == 1:
                base, times, offsets = self.segments[0]
                if base:
                    offsets = [base + x for x in offsets]
            else:
                times, offsets = list(times), list(offsets)
                for base, t, o in self.segments:
                    times += t
                    offsets += [base + x for x in o] if base else o
        if not self.arrays:
            n = len(times)
            flat = [0] * (2 * n)
            flat[0::2] = times
            flat[1::2] = offsets
            return _entries_struct(n).pack(*flat)
        parts = list(self.arrays)
        if times:
            parts.append((np.array(times, np.int64), np.array(offsets, np.int64)))
        t = np.concatenate([p[0] for p in parts])
        o = np.concatenate([p[1] for p in parts])
        order = np.argsort(o, kind="stable")  # in the order they are in the chunk
        out = np.empty((t.size, 2), "<u8")
        out[:, 0] = t[order]
        out[:, 1] = o[order]
        return out.tobytes()


_ENTRIES: dict[int, struct.Struct] = {}


def _entries_struct(n: int) -> struct.Struct:
    """The packer of n MessageIndex entries (cached: a trainer batch has a handful of sizes)."""
    st = _ENTRIES.get(n)
    if st is None:
        st = struct.Struct(f"<{2 * n}Q")
        if len(_ENTRIES) < 256:
            _ENTRIES[n] = st
    return st


class LogWriter:
    """An indexed MCAP file on ``stream`` (a binary file object), written as the module says.

    The record methods mirror ``mcap.writer.Writer`` (``register_schema``, ``register_channel``,
    ``add_metadata``, ``add_attachment``, ``add_message``, ``flush``, ``finish``); messages
    collect in the open chunk until :meth:`flush`. Fast paths for f16rl's bulk records:
    :meth:`add_messages`, :meth:`add_packed` (Message records already packed) and
    :meth:`add_rows` (one message per row of a float64 table).
    """

    def __init__(self, stream, *, profile: str = "", library: str = "f16rl", zstd_level: int = ZSTD_LEVEL,
                 data_crc: bool = True) -> None:
        self._stream = stream
        self._rb = RecordBuilder()
        # level 1 with smaller match tables than its default for these (<= 1 MB) chunks: a
        # chunk's tables are set up again every flush
        self._zc = zstandard.ZstdCompressor(compression_params=zstandard.ZstdCompressionParameters.from_level(
            zstd_level, window_log=17, hash_log=12, chain_log=12, write_checksum=True))
        self._store_left = 0
        self._data_crc = 0 if data_crc else None
        self._offset = 0  # bytes written to the stream
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._chunk_indexes: list[tuple] = []  # ChunkIndex fields of every chunk written
        self._attachment_indexes: list[AttachmentIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._counts: defaultdict[int, int] = defaultdict(int)
        self._n_messages = 0
        self._n_chunks = 0
        self._t_first: int | None = None
        self._t_last = 0
        self._finished = False
        # the open chunk
        self._parts: list[bytes] = []
        self._size = 0
        self._index: dict[int, _ChannelIndex] = {}
        self._n = 0
        self._c_min: int | None = None
        self._c_max = 0
        self._write(MAGIC)
        Header(profile=profile, library=library).write(self._rb)
        self._write_records()

    # -- output ---------------------------------------------------------------------
    def _write(self, data: bytes) -> None:
        self._stream.write(data)
        self._offset += len(data)
        if self._data_crc is not None:
            self._data_crc = zlib.crc32(data, self._data_crc)

    def _write_records(self) -> None:
        """Whatever the record builder holds, to the stream."""
        if self._rb.count:
            self._write(self._rb.end())

    # -- records outside chunks -----------------------------------------------------
    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        sid = len(self._schemas) + 1
        schema = Schema(id=sid, name=name, encoding=encoding, data=bytes(data))
        self._schemas[sid] = schema
        schema.write(self._rb)  # written before the next chunk or record
        return sid

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata: dict[str, str] | None = None) -> int:
        cid = len(self._channels) + 1
        channel = Channel(id=cid, topic=topic, message_encoding=message_encoding, schema_id=schema_id,
                          metadata=dict(metadata or {}))
        self._channels[cid] = channel
        channel.write(self._rb)
        return cid

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self._write_records()
        offset = self._offset
        Metadata(name=name, metadata=dict(data)).write(self._rb)
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=self._rb.count, name=name))
        self._write_records()

    def add_attachment(self, create_time: int, log_time: int, name: str, media_type: str, data: bytes) -> None:
        """An attachment, after the open chunk (flushed first, so that the file stays in time order)."""
        self.flush_chunk()
        self._write_records()
        offset = self._offset
        Attachment(create_time=create_time, log_time=log_time, name=name, media_type=media_type,
                   data=data).write(self._rb)
        self._attachment_indexes.append(AttachmentIndex(
            offset=offset, length=self._rb.count, log_time=log_time, create_time=create_time, data_size=len(data),
            name=name, media_type=media_type))
        self._write_records()

    # -- messages -------------------------------------------------------------------
    @property
    def pending(self) -> int:
        """Messages in the open chunk."""
        return self._n

    def _span(self, t_min: int, t_max: int) -> None:
        if self._c_min is None or t_min < self._c_min:
            self._c_min = t_min
        if t_max > self._c_max:
            self._c_max = t_max

    def _entry(self, ch: int) -> _ChannelIndex:
        idx = self._index.get(ch)
        if idx is None:
            idx = self._index[ch] = _ChannelIndex()
        return idx

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int | None = None,
                    sequence: int = 0) -> None:
        pub = log_time if publish_time is None else publish_time
        rec = MSG_HEAD.pack(Opcode.MESSAGE, MSG_OVERHEAD - 9 + len(data), channel_id, sequence, log_time, pub) + data
        idx = self._entry(channel_id)
        idx.times.append(log_time)
        idx.offsets.append(self._size)
        self._parts.append(rec)
        self._size += len(rec)
        self._n += 1
        self._span(log_time, log_time)

    def add_messages(self, msgs: list[tuple[int, int, bytes]]) -> None:
        """``(channel id, log time, data)`` messages (publish time = log time), in this order."""
        if not msgs:
            return
        pack, head = MSG_HEAD.pack, MSG_OVERHEAD - 9
        off = self._size
        t_min = t_max = msgs[0][1]
        recs = []
        for ch, t, d in msgs:
            recs.append(pack(5, head + len(d), ch, 0, t, t))
            recs.append(d)
            idx = self._index.get(ch) or self._entry(ch)
            idx.times.append(t)
            idx.offsets.append(off)
            off += MSG_OVERHEAD + len(d)
            if t < t_min:
                t_min = t
            elif t > t_max:
                t_max = t
        self._parts.append(b"".join(recs))
        self._size = off
        self._n += len(msgs)
        self._span(t_min, t_max)

    def add_packed(self, parts: list[bytes], size: int, index: dict[int, tuple[list[int], list[int]]], n: int,
                   t_min: int, t_max: int) -> None:
        """``n`` message records already packed (:data:`MSG_HEAD` + data each, publish time = log
        time), as ``parts`` of ``size`` bytes in all; ``index``: channel id -> (log times, offsets
        of its records from the start of the first part)."""
        base = self._size
        for ch, (times, offsets) in index.items():
            (self._index.get(ch) or self._entry(ch)).segments.append((base, times, offsets))
        self._parts += parts
        self._size = base + size
        self._n += n
        self._span(t_min, t_max)

    def add_rows(self, ch: int, times: np.ndarray, table: np.ndarray) -> None:
        """One message per row of ``table`` (float64 columns) at ``times``, built with numpy in one block."""
        n, k = table.shape
        if n == 0:
            return
        rec = np.empty(n, dtype=np.dtype([("op", "u1"), ("len", "<u8"), ("ch", "<u2"), ("seq", "<u4"),
                                           ("log", "<u8"), ("pub", "<u8"), ("row", "<f8", (k,))]))
        rec["op"] = Opcode.MESSAGE
        rec["len"] = MSG_OVERHEAD - 9 + 8 * k
        rec["ch"] = ch
        rec["seq"] = 0
        rec["log"] = times
        rec["pub"] = times
        rec["row"] = table
        times = np.asarray(times, np.int64)
        self._entry(ch).arrays.append((times, self._size + np.arange(n, dtype=np.int64) * rec.itemsize))
        self._parts.append(rec.tobytes())
        self._size += rec.nbytes
        self._n += n
        self._span(int(times[0]), int(times[-1]))

    def _compress(self, data: bytes, may_store: bool) -> tuple[str, bytes]:
        """(compression, chunk data): zstd; or, with ``may_store``, for a chunk after one (also
        ``may_store``) that zstd left above :data:`STORE_RATIO` of its size (near-random bytes:
        an exploring agent's actions), the bytes stored as they are, with a zstd probe every
        :data:`PROBE_EVERY` of these chunks."""
        if may_store and self._store_left > 0:
            self._store_left -= 1
            return "", data
        compressed = self._zc.compress(data)
        if may_store:
            random = len(compressed) > STORE_RATIO * len(data) and len(data) >= STORE_MIN_BYTES
            self._store_left = PROBE_EVERY - 1 if random else 0
        return "zstd", compressed

    def flush_chunk(self, may_store: bool = False) -> None:
        """Write the open chunk and its message indexes (nothing when it is empty), with the
        schemas and channels registered before it; ``may_store``: the chunk may be stored
        uncompressed when its kind compresses badly (:meth:`_compress`: the recorder's training
        batches; a series always compresses well)."""
        if not self._n:
            self._write_records()
            return
        parts = self._parts
        data = b"".join(parts) if len(parts) > 1 else parts[0]
        compression, payload = self._compress(data, may_store)
        rb = self._rb
        start = self._offset + rb.count  # schemas/channels registered since the last write come first
        c_min, c_max = self._c_min, self._c_max
        # a zstd frame carries its own checksum (XXH64 of the content, computed while compressing and
        # checked by every decompressor): no MCAP CRC for it, which would read the data once more
        # (~15 % of compressing it here); a stored chunk has the CRC
        crc = zlib.crc32(data) if compression == "" else 0
        Chunk(compression=compression, data=payload, message_start_time=c_min, message_end_time=c_max,
              uncompressed_crc=crc, uncompressed_size=len(data)).write(rb)
        chunk_length = _CHUNK_FIXED + len(compression) + len(payload)
        at = start + chunk_length
        offsets = {}
        counts = self._counts
        for ch, idx in self._index.items():
            entries = idx.entries()
            offsets[ch] = at
            rb.start_record(Opcode.MESSAGE_INDEX)  # MessageIndex: channel id, u32-prefixed entries
            rb.write(_INDEX_HEAD.pack(ch, len(entries)))
            rb.write(entries)
            rb.finish_record()
            at += _INDEX_FIXED + len(entries)
            counts[ch] += len(entries) >> 4
        # the ChunkIndex record, built at finish() (an object per flush costs more than the rest here)
        self._chunk_indexes.append((c_min, c_max, start, chunk_length, offsets, at - start - chunk_length,
                                    compression, len(payload), len(data)))
        self._write(rb.end())
        self._n_chunks += 1
        self._n_messages += self._n
        if self._t_first is None or c_min < self._t_first:
            self._t_first = c_min
        if c_max > self._t_last:
            self._t_last = c_max
        self._parts = []
        self._size = 0
        self._index = {}
        self._n = 0
        self._c_min = None
        self._c_max = 0

    def flush(self, may_store: bool = False) -> None:
        """The open chunk (:meth:`flush_chunk`) and every record so far to the stream, and the
        stream flushed (to the OS: what a SIGKILL cannot take back)."""
        self.flush_chunk(may_store)
        self._stream.flush()

    # -- end ------------------------------------------------------------------------
    def finish(self) -> None:
        """The open chunk, DataEnd, the summary section and the footer. Does not close the stream."""
        if self._finished:
            return
        self.flush_chunk()
        DataEnd(data_section_crc=self._data_crc or 0).write(self._rb)
        self._write_records()
        summary_start = self._offset
        rb = RecordBuilder()
        groups: list[SummaryOffset] = []

        def group(opcode, records) -> None:
            begin = rb.count
            for r in records:
                r.write(rb)
            if rb.count > begin:
                groups.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + begin,
                                            group_length=rb.count - begin))

        group(Opcode.SCHEMA, self._schemas.values())
        group(Opcode.CHANNEL, self._channels.values())
        group(Opcode.STATISTICS, [Statistics(
            message_count=self._n_messages, schema_count=len(self._schemas), channel_count=len(self._channels),
            attachment_count=len(self._attachment_indexes), metadata_count=len(self._metadata_indexes),
            chunk_count=self._n_chunks, message_start_time=self._t_first or 0, message_end_time=self._t_last,
            channel_message_counts=dict(self._counts))])
        group(Opcode.CHUNK_INDEX, (ChunkIndex(
            message_start_time=t0, message_end_time=t1, chunk_start_offset=start, chunk_length=length,
            message_index_offsets=offsets, message_index_length=index_length, compression=compression,
            compressed_size=csize, uncompressed_size=usize)
            for t0, t1, start, length, offsets, index_length, compression, csize, usize in self._chunk_indexes))
        group(Opcode.ATTACHMENT_INDEX, self._attachment_indexes)
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        summary_offset_start = summary_start + rb.count
        for g in groups:
            g.write(rb)
        summary = rb.end()
        footer_head = struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, summary_start, summary_offset_start)
        crc = zlib.crc32(footer_head, zlib.crc32(summary))
        self._data_crc = None  # the summary is not part of the data section
        self._write(summary)
        Footer(summary_start=summary_start, summary_offset_start=summary_offset_start, summary_crc=crc).write(self._rb)
        self._write_records()
        self._write(MAGIC)
        self._stream.flush()
        self._finished = True
