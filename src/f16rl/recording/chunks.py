"""One zstd-compressed MCAP chunk per flush, written beside mcap's own Writer.

mcap's Writer compresses a chunk with ``zstandard.compress`` (a new level-3 context per
call) and builds a Python object per message: ~120 us for a flush of six training
episodes here, against ~25 us for the same bytes built as one block and compressed with a
reused level-1 context (same size within 10 %; benchmarks/bench_recording.py). So the
Recorder keeps mcap's Writer unchunked for schemas, channels, metadata, attachments and
the summary, and every message goes into a Chunk record assembled here, written through
the Writer's own record buffer (its data-section CRC and statistics stay right) and
listed in its chunk index (so ``make_reader`` finds every message). Chunks carry no
message indexes: readers then scan the (small) chunk, which the MCAP spec allows.

Crash safety is unchanged by chunking: a chunk is written whole at each flush, so a
killed run's file ends at the last complete chunk, which StreamReader and ``f16rl logs
recover`` read up to.
"""

from __future__ import annotations

import struct
import zlib
from collections import Counter

import numpy as np
import zstandard
from mcap.records import ChunkIndex

from f16rl.errors import LogError

#: MCAP Message record head: opcode, record length, channel id, sequence, log time, publish time
MSG_HEAD = struct.Struct("<BQHIQQ")
#: zstd level of the chunks: level 1 is within a few per cent of level 3 on these records
#: (float64 rows, small-integer actions) at ~1.5x the speed
ZSTD_LEVEL = 1
#: MCAP Chunk record head: opcode, record length, message start/end time, uncompressed size
#: and CRC, compression (u32-prefixed "zstd"), compressed length; the data follow
_CHUNK_HEAD = struct.Struct("<BQQQQII4sQ")


class ChunkWriter:
    """Collects message records and writes them as one compressed chunk on :meth:`flush`."""

    def __init__(self, writer) -> None:
        self._w = writer
        try:
            writer._Writer__data_section_crc  # noqa: B018 - checked here, updated by flush
            self._rb = writer._Writer__record_builder
            self._st = writer._Writer__statistics
            self._flush_writer = writer._Writer__flush
            self._indices = writer._Writer__chunk_indices
            self._stream = writer._Writer__stream
        except AttributeError:  # pragma: no cover - another mcap writer layout
            raise LogError("this mcap package's Writer lacks the internals f16rl writes chunks through "
                           "(tested with mcap 1.6): pin mcap==1.6.*") from None
        self._zc = zstandard.ZstdCompressor(level=ZSTD_LEVEL)
        self._index: list[tuple[int, int, int, int, int, int]] = []
        self._parts: list[bytes] = []
        self._counts: Counter = Counter()
        self._n = 0
        self._t_min: int | None = None
        self._t_max = 0

    def index_into_writer(self) -> None:
        """Hand the chunks written so far to the Writer's chunk index (before its finish())."""
        for t0, t1, offset, length, csize, usize in self._index:
            self._indices.append(ChunkIndex(
                message_start_time=t0, message_end_time=t1, chunk_start_offset=offset, chunk_length=length,
                message_index_offsets={}, message_index_length=0, compression="zstd", compressed_size=csize,
                uncompressed_size=usize))
        self._index = []

    @property
    def pending(self) -> int:
        """Messages waiting for the next flush."""
        return self._n

    def _times(self, t_min: int, t_max: int) -> None:
        self._t_min = t_min if self._t_min is None else min(self._t_min, t_min)
        self._t_max = max(self._t_max, t_max)

    def add(self, ch: int, t_ns: int, data: bytes) -> None:
        self._parts.append(MSG_HEAD.pack(0x05, 22 + len(data), ch, 0, t_ns, t_ns) + data)
        self._counts[ch] += 1
        self._n += 1
        self._times(t_ns, t_ns)

    def add_many(self, msgs: list[tuple[int, int, bytes]]) -> None:
        if not msgs:
            return
        pack = MSG_HEAD.pack
        self._parts.append(b"".join(pack(0x05, 22 + len(d), ch, 0, t, t) + d for ch, t, d in msgs))
        for ch, t, _ in msgs:
            self._counts[ch] += 1
        self._n += len(msgs)
        ts = [t for _, t, _ in msgs]
        self._times(min(ts), max(ts))

    def add_block(self, records: bytes, counts: dict[int, int], n: int, t_min: int, t_max: int) -> None:
        """Message records already built (MSG_HEAD + data each): ``counts`` per channel, ``n`` in all."""
        self._parts.append(records)
        for ch, c in counts.items():
            self._counts[ch] += c
        self._n += n
        self._times(t_min, t_max)

    def add_rows(self, ch: int, times: np.ndarray, table: np.ndarray) -> None:
        """One message per row of ``table`` (float64 columns), built with numpy in one block."""
        n, k = table.shape
        if n == 0:
            return
        rec = np.empty(n, dtype=np.dtype([("op", "u1"), ("len", "<u8"), ("ch", "<u2"), ("seq", "<u4"),
                                           ("log", "<u8"), ("pub", "<u8"), ("row", "<f8", (k,))]))
        rec["op"] = 0x05
        rec["len"] = 2 + 4 + 8 + 8 + 8 * k
        rec["ch"] = ch
        rec["seq"] = 0
        rec["log"] = times
        rec["pub"] = times
        rec["row"] = table
        self._parts.append(rec.tobytes())
        self._counts[ch] += n
        self._n += n
        self._times(int(times.min()), int(times.max()))

    def flush(self) -> None:
        """Write the pending messages as one chunk (nothing when none are pending); the caller
        flushes the file. The Chunk record is packed here in one go and written straight to the
        stream, the Writer's data-section CRC updated as its own record path would (building it
        through mcap's record objects cost ~3x more per flush)."""
        if not self._n:
            return
        records = b"".join(self._parts)
        data = self._zc.compress(records)
        head = _CHUNK_HEAD.pack(0x06, 44 + len(data), self._t_min, self._t_max, len(records), zlib.crc32(records),
                                4, b"zstd", len(data))
        if self._rb.count:
            self._flush_writer()  # schemas/channels the Writer buffered go first
        offset = self._stream.tell()
        self._stream.write(head)
        self._stream.write(data)
        w = self._w
        w._Writer__data_section_crc = zlib.crc32(data, zlib.crc32(head, w._Writer__data_section_crc))
        # the Writer's chunk index entry, built as a record object only at close (index_into)
        self._index.append((self._t_min, self._t_max, offset, len(head) + len(data), len(data), len(records)))
        st = self._st
        st.message_start_time = self._t_min if st.message_count == 0 else min(st.message_start_time, self._t_min)
        st.message_end_time = max(st.message_end_time, self._t_max)
        st.message_count += self._n
        st.chunk_count += 1
        for ch, c in self._counts.items():
            st.channel_message_counts[ch] += c
        self._parts = []
        self._counts = Counter()
        self._n = 0
        self._t_min = None
        self._t_max = 0
