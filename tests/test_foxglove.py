"""Every kind of f16rl log opens in Foxglove (issue 14): a paper, a compare and an adapt log (and
a synthetic one) checked record by record, and read by Foxglove's own TypeScript reader.

- the raw records: every chunk is followed by a MessageIndex for each channel in it, whose
  entries point at that channel's messages, and the summary's chunk index names them;
- every JSON message validates against its channel's JSON schema, and the schemas are ones
  Foxglove's JSON-schema reader takes (one type per field, objects with properties);
- log times: ns since the Unix epoch (the run's start + sim time), non-decreasing in the file;
- ``@mcap/core``'s ``McapIndexedReader`` (what Foxglove reads an indexed file with), installed
  with npm into a temporary folder once per session, reads and decodes every message (slow;
  skipped only when node/npm are absent or the npm registry cannot be reached).
"""

from __future__ import annotations

import io
import json
import math
import shutil
import struct
import subprocess
import zlib
from pathlib import Path

import lz4.frame
import numpy as np
import pytest
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Chunk

from f16rl.cli import main
from f16rl.recording import schemas as S

MAGIC = b"\x89MCAP0\r\n"
OP_MESSAGE, OP_CHUNK, OP_MESSAGE_INDEX, OP_FOOTER = 0x05, 0x06, 0x07, 0x02
#: Foxglove refuses a file whose messages span more than ~94 days
MAX_SPAN_NS = 90 * 86400 * 10**9


# -- the logs -----------------------------------------------------------------------

@pytest.fixture(scope="module")
def paper_log(tiny_paper_run) -> Path:
    return tiny_paper_run.run_dir / "run.mcap"


@pytest.fixture(scope="module")
def paper_flight_log(tiny_paper_run) -> Path:
    """The paper run's flight log of its validation on the linear plant (the series are there:
    run.mcap keeps their digests only)."""
    return tiny_paper_run.run_dir / "validation_linear.mcap"


@pytest.fixture(scope="module")
def compare_log(tmp_path_factory) -> Path:
    pytest.importorskip("f16rl.plants.jsbsim")
    out = tmp_path_factory.mktemp("compare")
    assert main(["compare", "--signal", "doublet", "--duration-s", "4", "--out", str(out), "--json"]) == 0
    (path,) = out.glob("*/run.mcap")
    return path


@pytest.fixture(scope="module")
def adapt_log(tiny_paper_run, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("adapt")
    assert main(["adapt", "--from", str(tiny_paper_run.run_dir), "--scenario", "elevator-half",
                 "--layers", "q_delta_e", "--max-samples", "24000", "--fresh-max-samples", "0",
                 "--round-samples", "24000", "--out", str(out)]) == 0
    (path,) = out.glob("*/run.mcap")
    return path


@pytest.fixture(scope="module")
def synthetic_log(tmp_path_factory) -> Path:
    from f16rl.plants import make_plant
    from f16rl.recording import Recorder
    from f16rl.recording import synthetic as syn

    model = syn.demo_model()
    ctx = syn.context(model, {"input_delay_steps": 1})
    plant = make_plant("linear", trim=model, input_delay_steps=1)
    rng = np.random.default_rng(3)
    path = tmp_path_factory.mktemp("synthetic") / "run.mcap"
    with Recorder(path, {"run_id": "synthetic"}) as rec:
        rec.event("stage_start", {"stage": "demo/h_gamma", "score": float("nan")})  # NaN: left out
        with rec.batch():
            for i in range(3):
                rec.episode(*syn.episode(plant, ctx, "training", 1, i * 200, syn.step_reference(200, rng), 0.2, rng))
        for kind in ("evaluation", "validation"):
            rec.episode(*syn.episode(plant, ctx, kind, 1, 600, syn.step_reference(250, rng)))
        rec.attach("policy/demo.npz", syn.policy_arrays())
    return path


@pytest.fixture(scope="module")
def options_log(tmp_path_factory) -> Path:
    """A logged HRL+options training of the gamma layer: its batches compress (the options hold
    their actions), so they are LZ4 chunks; with its evaluation tables and evaluation flights."""
    from f16rl.learning.config import default_config
    from f16rl.learning.problem import build_problem
    from f16rl.learning.trainer import train
    from f16rl.model.trimfile import load_trim
    from f16rl.recording import Recorder
    from f16rl.replay.training_log import TrainingLog

    cfg, model = default_config(), load_trim().linear_model
    p0 = build_problem(cfg, "q_delta_e", "hrl", model)  # a frozen q layer: a proportional stand-in table
    lower = {"q_delta_e": np.abs(p0.act_vals[None, :] + 0.8 * np.linspace(-10, 10, p0.n_states)[:, None]).argmin(1)}
    path = tmp_path_factory.mktemp("options") / "run.mcap"
    with Recorder(path, {"run_id": "options"}) as rec:
        tl = TrainingLog(rec, task="gamma_q", strategy="hrl_options", config=cfg, seed=2, model=model,
                         lower_policies=lower)
        res = train("gamma_q", "hrl_options", cfg, seed=2, model=model, lower_policies=lower, max_samples=20000,
                    on_episodes=tl.on_episodes, on_evaluation=tl.on_evaluation, evaluation_tables=True)
        tl.finish(res)
    return path


@pytest.fixture(scope="module")
def validate_log(tiny_paper_run, tmp_path_factory) -> Path:
    """`f16rl validate` on the tiny run: one trim point, one task, no sweep (JSBSim and linear flights)."""
    out = tmp_path_factory.mktemp("validate")
    assert main(["validate", "--from", str(tiny_paper_run.run_dir), "--controllers", "hrl,classical",
                 "--altitudes-ft", "15000", "--speeds-fps", "500", "--scales", "none", "--tasks", "3",
                 "--out", str(out), "--no-progress"]) == 0
    (path,) = out.glob("*/run.mcap")
    return path


@pytest.fixture(scope="module")
def jsbsim_training_log(tmp_path_factory) -> Path:
    """A logged q-delta_e training on JSBSim (f16rl paper --train-plant jsbsim's stages): plant-stepper
    training episodes, the best policy's evaluation flights on JSBSim with their series."""
    from f16rl.learning.config import default_config
    from f16rl.learning.trainer import train
    from f16rl.model.trimfile import load_trim
    from f16rl.recording import Recorder
    from f16rl.replay.training_log import TrainingLog

    cfg, model = default_config(), load_trim().linear_model
    path = tmp_path_factory.mktemp("jsbtrain") / "run.mcap"
    with Recorder(path, {"run_id": "jsbtrain"}) as rec:
        tl = TrainingLog(rec, task="q_delta_e", strategy="hrl", config=cfg, seed=4, model=model, plant="jsbsim")
        res = train("q_delta_e", "hrl", cfg, seed=4, model=model, plant="jsbsim", max_samples=13000,
                    on_episodes=tl.on_episodes, on_evaluation=tl.on_evaluation, evaluation_tables=True)
        tl.finish(res)
    return path


LOGS = ["synthetic_log", "paper_log", "paper_flight_log", "adapt_log", "compare_log", "options_log", "validate_log",
        "jsbsim_training_log"]


@pytest.fixture(params=LOGS)
def log_path(request) -> Path:
    return request.getfixturevalue(request.param)


# -- raw records --------------------------------------------------------------------

def _records(data: bytes, pos: int, end: int):
    """(offset, opcode, body) of the records in data[pos:end]."""
    while pos < end:
        op, length = struct.unpack_from("<BQ", data, pos)
        yield pos, op, data[pos + 9:pos + 9 + length]
        pos += 9 + length


def _chunk_messages(body: bytes) -> dict[int, tuple[int, int, bytes]]:
    """offset in the uncompressed chunk -> (channel id, log time, data) of each of its messages."""
    chunk = Chunk.read(ReadDataStream(io.BytesIO(body)))
    assert chunk.compression in ("", "zstd", "lz4")
    if chunk.compression == "zstd":
        raw = zstandard.ZstdDecompressor().decompress(chunk.data, max_output_size=chunk.uncompressed_size)
    else:  # LZ4 frames: the training batches
        raw = lz4.frame.decompress(chunk.data) if chunk.compression == "lz4" else chunk.data
    assert len(raw) == chunk.uncompressed_size
    if chunk.uncompressed_crc == 0:  # f16rl's zstd chunks: the zstd frame's own checksum instead
        assert chunk.compression == "zstd" and chunk.data[:4] == b"\x28\xb5\x2f\xfd" and chunk.data[4] & 0x04
    else:
        assert chunk.uncompressed_crc == zlib.crc32(raw)
    out = {}
    for off, op, rec in _records(raw, 0, len(raw)):
        if op == OP_MESSAGE:
            ch, _seq, t, pub = struct.unpack_from("<HIQQ", rec, 0)
            assert pub == t
            out[off] = (ch, t, rec[22:])
    return out


@pytest.mark.parametrize("compression, size", [("", 16000), ("lz4", 3000), ("zstd", 0), ("zstd", 70000)])
def test_the_chunk_head_is_what_mcaps_own_chunk_record_writes(compression, size):
    from mcap.data_stream import RecordBuilder

    from f16rl.recording.mcapfile import chunk_head

    data = bytes(range(256)) * (size // 256) + b"x" * (size % 256)
    t0, t1, usize, crc = 1797307644167000000, 1797307644167000000 + 2**40, 3 * size + 1, 0xDEADBEEF
    rb = RecordBuilder()
    Chunk(compression=compression, data=data, message_start_time=t0, message_end_time=t1, uncompressed_crc=crc,
          uncompressed_size=usize).write(rb)
    assert chunk_head(t0, t1, usize, crc, compression, len(data)) + data == rb.end()


class Walked:
    """A log parsed record by record with struct and numpy only (what the tests check against)."""

    def __init__(self, path: Path) -> None:
        data = path.read_bytes()
        assert data[:8] == MAGIC and data[-8:] == MAGIC
        recs = list(_records(data, 8, len(data) - 8))
        assert recs[-1][1] == OP_FOOTER
        self.chunks = {}  # offset -> (messages, {channel: (index offset, entries (n, 2))}, index bytes)
        self.messages = []  # (channel, log time, data) in file order
        for i, (off, op, body) in enumerate(recs):
            if op != OP_CHUNK:
                continue
            msgs = _chunk_messages(body)
            indexes, length = {}, 0
            for ioff, iop, ibody in recs[i + 1:]:
                if iop != OP_MESSAGE_INDEX:
                    break
                ch, n_bytes = struct.unpack_from("<HI", ibody, 0)
                assert n_bytes == len(ibody) - 6 and ch not in indexes
                indexes[ch] = (ioff, np.frombuffer(ibody, "<u8", offset=6).reshape(-1, 2))
                length += 9 + len(ibody)
            self.chunks[off] = (msgs, indexes, length)
            self.messages += [msgs[o] for o in sorted(msgs)]
        with open(path, "rb") as f:
            reader = make_reader(f)
            self.summary = reader.get_summary()
            self.metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}


_WALKED: dict[Path, Walked] = {}


def walked(path: Path) -> Walked:
    if path not in _WALKED:
        _WALKED[path] = Walked(path)
    return _WALKED[path]


def test_every_chunk_is_followed_by_a_message_index_for_each_of_its_channels(log_path):
    w = walked(log_path)
    assert w.chunks
    data = log_path.read_bytes()
    for off in w.chunks:  # integrity of every chunk: a CRC (stored and LZ4 ones) or the zstd frame's checksum
        (clen,) = struct.unpack_from("<I", data, off + 9 + 28)
        crc = struct.unpack_from("<I", data, off + 9 + 24)[0]
        assert (crc == 0) == (data[off + 9 + 32:off + 9 + 32 + clen] == b"zstd")
    for off, (msgs, indexes, _) in w.chunks.items():
        channels = {ch for ch, _, _ in msgs.values()}
        assert msgs and set(indexes) == channels, f"chunk at {off}: indexes for {set(indexes)}, channels {channels}"
        for ch, (_, entries) in indexes.items():
            mine = sorted(o for o, (c, _, _) in msgs.items() if c == ch)
            assert entries[:, 1].tolist() == mine  # every message of the channel, in file order
            assert entries[:, 0].tolist() == [msgs[o][1] for o in mine]  # at its log time
    summary = w.summary
    assert summary.statistics.chunk_count == len(w.chunks) == len(summary.chunk_indexes)
    for ci in summary.chunk_indexes:
        _, indexes, length = w.chunks[ci.chunk_start_offset]
        assert ci.message_index_offsets == {ch: o for ch, (o, _) in indexes.items()}
        assert ci.message_index_length == length
        assert (ci.message_start_time, ci.message_end_time) == (
            min(t for _, t, _ in w.chunks[ci.chunk_start_offset][0].values()),
            max(t for _, t, _ in w.chunks[ci.chunk_start_offset][0].values()))
    # the summary's counts are the messages in the file
    assert summary.statistics.message_count == len(w.messages)
    counts = {}
    for ch, _, _ in w.messages:
        counts[ch] = counts.get(ch, 0) + 1
    assert summary.statistics.channel_message_counts == counts


# -- JSON messages and their schemas --------------------------------------------------

def _is(value, t: str) -> bool:
    if t == "integer":
        return isinstance(value, int) and not isinstance(value, bool)
    if t == "number":
        return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    return isinstance(value, {"object": dict, "array": list, "string": str, "boolean": bool,
                              "null": type(None)}[t])


def validate(value, schema: dict, path: str = "$") -> list[str]:
    """What of JSON Schema these schemas use: type (one or a list), enum, minimum, properties,
    required, additionalProperties (bool or schema), items. Returns the violations."""
    t = schema.get("type")
    if t is not None and not any(_is(value, x) for x in ([t] if isinstance(t, str) else t)):
        return [f"{path}: {value!r} is not of type {t}"]
    errors = []
    if "enum" in schema and value not in schema["enum"]:
        errors.append(f"{path}: {value!r} not in {schema['enum']}")
    if "minimum" in schema and _is(value, "number") and value < schema["minimum"]:
        errors.append(f"{path}: {value!r} < {schema['minimum']}")
    if isinstance(value, dict):
        props = schema.get("properties", {})
        errors += [f"{path}: {r!r} missing" for r in schema.get("required", []) if r not in value]
        extra = schema.get("additionalProperties", True)
        for k, v in value.items():
            if k in props:
                errors += validate(v, props[k], f"{path}.{k}")
            elif extra is False:
                errors.append(f"{path}: unexpected {k!r}")
            elif isinstance(extra, dict):
                errors += validate(v, extra, f"{path}.{k}")
    if isinstance(value, list) and "items" in schema:
        for i, v in enumerate(value):
            errors += validate(v, schema["items"], f"{path}[{i}]")
    return errors


def foxglove_problems(schema: dict, path: str = "$") -> list[str]:
    """What Foxglove's JSON-schema reader refuses (it builds a message definition from the
    schema): a field without one plain type, an object without properties, an array whose items
    are not scalars or objects."""
    if schema.get("type") != "object" or not isinstance(schema.get("properties"), dict):
        return [f"{path}: not an object with properties"]
    out = []
    for name, field in schema["properties"].items():
        t = field.get("type")
        if t == "object":
            out += foxglove_problems(field, f"{path}.{name}")
        elif t == "array":
            item = field.get("items", {})
            if item.get("type") == "object":
                out += foxglove_problems(item, f"{path}.{name}[]")
            elif item.get("type") not in ("boolean", "string", "number", "integer"):
                out.append(f"{path}.{name}: array items of type {item.get('type')!r}")
        elif t not in ("boolean", "string", "number", "integer"):
            out.append(f"{path}.{name}: type {t!r}")
    return out


def _no_constant(c):
    raise AssertionError(f"non-finite number {c} in a JSON message")


def _chunk_kinds(path: Path) -> set[bytes]:
    data = path.read_bytes()
    kinds = set()
    for off in walked(path).chunks:
        (clen,) = struct.unpack_from("<I", data, off + 9 + 28)
        kinds.add(data[off + 9 + 32:off + 9 + 32 + clen])
    return kinds


def test_the_logs_have_every_kind_of_chunk(paper_log, options_log):
    """Stored (near-random training actions), LZ4 (training batches that compress: options) and
    zstd (series and records): the readers tested here read all three."""
    assert _chunk_kinds(paper_log) == {b"", b"zstd"}
    assert b"lz4" in _chunk_kinds(options_log)


def test_a_damaged_lz4_chunk_is_refused_and_recover_skips_only_it(options_log, tmp_path):
    from f16rl.errors import LogError
    from f16rl.recording import open_log, recover

    data = bytearray(options_log.read_bytes())
    lz4_chunks = [off for off in walked(options_log).chunks
                  if data[off + 9 + 32:off + 9 + 32 + struct.unpack_from("<I", data, off + 9 + 28)[0]] == b"lz4"]
    off = lz4_chunks[len(lz4_chunks) // 2]
    (length,) = struct.unpack_from("<Q", data, off + 1)
    data[off + 9 + length - 40] ^= 0xFF  # a byte of its compressed actions
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    with pytest.raises(LogError, match="corrupt"):
        open_log(bad)
    out, _ = recover(bad, tmp_path / "recovered.mcap")
    lost = {i["episode"] for i in open_log(options_log).infos} - {i["episode"] for i in open_log(out).infos}
    topics = {c.id: c.topic for c in walked(options_log).summary.channels.values()}
    in_chunk = {json.loads(d)["episode"] for ch, _, d in walked(options_log).chunks[off][0].values()
                if topics[ch].endswith("/episodes")}
    assert lost == in_chunk and lost  # exactly the damaged chunk's episodes


def test_every_json_message_validates_against_its_channels_schema(log_path):
    w = walked(log_path)
    channels, schemas = w.summary.channels, w.summary.schemas
    declared = {sc.name: json.loads(sc.data) for sc in schemas.values() if sc.encoding == "jsonschema"}
    # a flight log adds its flight table's (f16rl.Flights)
    assert set(declared) - {S.SCHEMA_FLIGHTS} == {S.SCHEMA_EPISODE, S.SCHEMA_CONTEXT, S.SCHEMA_EVENT}
    problems = {name: foxglove_problems(sch) for name, sch in declared.items()}
    assert not any(problems.values()), problems
    assert all(sch["properties"] and sch["required"] for sch in declared.values())
    by_channel = {ch.id: declared[schemas[ch.schema_id].name] for ch in channels.values()
                  if ch.message_encoding == "json"}
    n = 0
    for ch, _, data in w.messages:
        sch = by_channel.get(ch)
        if sch is None:
            continue
        errors = validate(json.loads(data, parse_constant=_no_constant), sch)
        assert not errors, (channels[ch].topic, errors[:3])
        n += 1
    assert n >= 2


def test_series_definitions_carry_units_and_each_column_once(log_path):
    summary = walked(log_path).summary
    ros1 = [c for c in summary.channels.values() if c.message_encoding == "ros1"]
    series = [c for c in ros1 if c.topic.endswith("/series")]
    if not series:  # a paper run's run.mcap: every flight's series only as its digest (flight logs hold them)
        infos = [json.loads(d) for ch, _, d in walked(log_path).messages
                 if summary.channels[ch].topic.endswith("/episodes")]
        flown = [i for i in infos if i["kind"] in ("evaluation", "validation")]
        assert flown and all(i["extra"]["series"]["sha256"].startswith("sha256:") for i in flown)
        return
    for c in ros1:  # every ros1 channel: a series, a flight log's clock, or the replay batches
        assert c.topic == S.TOPIC_REPLAY or c.topic.endswith(("/series", "/clock")), c.topic
        assert c.topic == S.TOPIC_REPLAY or c.topic.split("/")[1] in S.EPISODE_KINDS
    assert {summary.schemas[c.schema_id].data for c in ros1 if c.topic == S.TOPIC_REPLAY} <= {S.REPLAY_DEFINITION}
    for c in series:
        text = summary.schemas[c.schema_id].data.decode()
        cols = S.definition_columns(text)
        # each row names its flight (episode, task: format 3.2), then t and the rest, each once
        assert cols[:3] == ("episode", "task", "t") and len(set(cols)) == len(cols) and "option" not in cols
        units = json.loads(c.metadata["units"])
        assert set(units) == set(cols) and units["t"] == "s" and units["h"] == "m"
        fields = [ln for ln in text.splitlines() if ln and not ln.startswith("#")]
        assert all(ln.startswith("float64 ") and "[" in ln.split("#", 1)[1] for ln in fields)


def test_topics_say_what_they_hold(log_path):
    w = walked(log_path)
    topics = {c.topic for c in w.summary.channels.values()}
    assert {S.TOPIC_CONTEXT, S.TOPIC_REPLAY, S.TOPIC_EVENT} <= topics
    for t in topics - {S.TOPIC_CONTEXT, S.TOPIC_REPLAY, S.TOPIC_EVENT}:
        kind, plant, *_rest, what = t.split("/")[1:]
        assert kind in S.EPISODE_KINDS and plant in ("linear", "jsbsim"), t
        assert what in ("episodes", "series") or (what in ("clock", "flights") and "flight_log" in w.metadata[
            S.METADATA_RUN]), t  # a flight log's per-task clocks and its flight table


def test_log_times_are_epoch_ns_in_file_order(log_path):
    w = walked(log_path)
    origin = int(w.metadata[S.METADATA_RUN]["log_time_origin_ns"])
    assert 1.7e18 < origin < 4e18  # after 2023, ns since the Unix epoch
    t = np.array([x for _, x, _ in w.messages], dtype=np.int64)
    assert np.all(np.diff(t) >= 0), "log times go back in the file"
    assert t[0] >= origin and t[-1] - t[0] < MAX_SPAN_NS
    stats = w.summary.statistics
    assert (stats.message_start_time, stats.message_end_time) == (t[0], t[-1])
    # and the simulated time is in the messages: t_start_ns = origin + sim_time_s, t = k dt in a series
    info_channels = {c.id for c in w.summary.channels.values() if c.topic.endswith("/episodes")}
    infos = [json.loads(d) for ch, _, d in w.messages if ch in info_channels]
    assert infos and all(abs(i["t_start_ns"] - origin - i["sim_time_s"] * 1e9) < 1e3 for i in infos)
    starts = {i["t_start_ns"] for i in infos}
    series = {c.id for c in w.summary.channels.values() if c.topic.endswith("/series")}
    for ch, x, d in w.messages:
        if ch in series and x in starts:
            assert np.frombuffer(d, "<f8", 1, 16)[0] == 0.0  # an episode's first row: t (after episode, task) = 0


# -- Foxglove's reader --------------------------------------------------------------

PACKAGE_JSON = {
    "name": "f16rl-foxglove-reader", "private": True, "type": "module",
    "dependencies": {"@mcap/core": "2.2.2", "@mcap/support": "1.1.0", "@foxglove/rosmsg": "5.0.5",
                     "@foxglove/rosmsg-serialization": "2.0.4"},
}
READ_MJS = r"""
// Read an MCAP file the way Foxglove does (McapIndexedReader, used when a file has a summary),
// decode every ros1 and json message; print one JSON line of counts, or the error (exit 1).
import { McapIndexedReader } from "@mcap/core";
import { loadDecompressHandlers } from "@mcap/support";
import { parse } from "@foxglove/rosmsg";
import { MessageReader } from "@foxglove/rosmsg-serialization";
import { open } from "node:fs/promises";
const fh = await open(process.argv[2], "r");
const readable = {
  size: async () => BigInt((await fh.stat()).size),
  read: async (offset, length) => {
    const b = new Uint8Array(Number(length));
    await fh.read(b, 0, Number(length), Number(offset));
    return b;
  },
};
try {
  const reader = await McapIndexedReader.Initialize({ readable, decompressHandlers: await loadDecompressHandlers() });
  const td = new TextDecoder();
  const readers = new Map();
  for (const [id, ch] of reader.channelsById) {
    const sc = reader.schemasById.get(ch.schemaId);
    if (ch.messageEncoding === "ros1" && sc?.encoding === "ros1msg") {
      readers.set(id, new MessageReader(parse(td.decode(sc.data), { ros2: false })));
    }
  }
  let n = 0, ros = 0, js = 0;
  for await (const m of reader.readMessages()) {
    n++;
    const r = readers.get(m.channelId);
    if (r) { r.readMessage(m.data); ros++; }
    else if (reader.channelsById.get(m.channelId).messageEncoding === "json") { JSON.parse(td.decode(m.data)); js++; }
  }
  console.log(JSON.stringify({ ok: true, messages: n, ros1: ros, json: js, chunks: reader.chunkIndexes.length }));
} catch (e) {
  console.log(JSON.stringify({ ok: false, error: String(e).slice(0, 300) }));
  process.exit(1);
}
"""
#: npm's words for "the registry cannot be reached"
OFFLINE = ("ENOTFOUND", "EAI_AGAIN", "ECONNREFUSED", "ECONNRESET", "ETIMEDOUT", "ENETUNREACH", "EHOSTUNREACH",
           "network", "offline", "getaddrinfo", "socket hang up")


@pytest.fixture(scope="session")
def foxglove_reader(tmp_path_factory):
    """``read(path) -> dict``: Foxglove's TypeScript reader, installed once per session."""
    node, npm = shutil.which("node"), shutil.which("npm")
    if node is None or npm is None:
        pytest.skip("node/npm are not installed: Foxglove's TypeScript MCAP reader (@mcap/core) cannot run")
    folder = tmp_path_factory.mktemp("foxglove-reader")
    (folder / "package.json").write_text(json.dumps(PACKAGE_JSON, indent=1))
    (folder / "read.mjs").write_text(READ_MJS)
    try:
        r = subprocess.run([npm, "install", "--no-audit", "--no-fund", "--loglevel=error"], cwd=folder,
                           capture_output=True, text=True, timeout=900)
    except subprocess.TimeoutExpired:
        pytest.skip("npm install timed out after 900 s: the npm registry is not reachable from here")
    if r.returncode != 0:
        err = (r.stderr or r.stdout).strip()
        why = [ln for ln in err.splitlines() if any(w.lower() in ln.lower() for w in OFFLINE)]
        if why:
            pytest.skip(f"the npm registry is not reachable, Foxglove's reader cannot be installed: {why[0][:200]}")
        pytest.fail(f"npm install of @mcap/core failed: {err[-500:]}")

    def read(path: Path) -> dict:
        out = subprocess.run([node, str(folder / "read.mjs"), str(path)], capture_output=True, text=True, timeout=600)
        lines = out.stdout.strip().splitlines()
        assert lines, f"the reader printed nothing: {out.stderr[-500:]}"
        return json.loads(lines[-1])

    return read


def _our_counts(path: Path) -> dict:
    """Messages in the file by our own record walk, and how many of them are ros1 and json."""
    w = walked(path) if path in _WALKED else Walked(path)
    enc = {c.id: c.message_encoding for c in w.summary.channels.values()}
    counts = {"messages": len(w.messages), "ros1": 0, "json": 0}
    for ch, _, _ in w.messages:
        if enc[ch] in ("ros1", "json"):
            counts[enc[ch]] += 1
    return counts


@pytest.mark.slow
def test_foxglove_indexed_reader_reads_and_decodes_every_message(foxglove_reader, log_path):
    got = foxglove_reader(log_path)
    assert got.get("ok"), got
    ours = _our_counts(log_path)
    assert {k: got[k] for k in ours} == ours
    assert got["chunks"] > 0


@pytest.mark.slow
def test_foxglove_reads_a_recovered_log_and_an_old_format_one_after_recover(foxglove_reader, synthetic_log,
                                                                              tmp_path):
    from f16rl.recording import recover

    out, _ = recover(synthetic_log, tmp_path / "recovered.mcap")
    got = foxglove_reader(out)
    assert got.get("ok") and got["messages"] == _our_counts(out)["messages"], got
    old = Path(__file__).parent / "data" / "format-2.1.mcap"
    assert not foxglove_reader(old).get("ok")  # what issue 14 found: chunks without message indexes
    fixed, _ = recover(old, tmp_path / "old-recovered.mcap")  # logs recover rewrites it with indexes
    got = foxglove_reader(fixed)
    assert got.get("ok") and got["messages"] == _our_counts(fixed)["messages"], got


# -- the shipped layout ---------------------------------------------------------------

LAYOUT = Path(__file__).resolve().parents[1] / "docs" / "foxglove-layout.json"


def _layout_paths() -> tuple[list[str], list[str]]:
    """(the message paths of the layout's plots, the topics of its tables and raw-message panels)."""
    cfg = json.loads(LAYOUT.read_text())["configById"]
    paths = [p["value"] for c in cfg.values() for p in c.get("paths", [])]
    topics = [c["topicPath"] for c in cfg.values() if "topicPath" in c]
    return paths, topics


def test_the_layout_plots_fields_that_the_logs_have(paper_log):
    from f16rl.recording import synthetic as syn
    from f16rl.recording.series import build_series

    layout = json.loads(LAYOUT.read_text())
    assert layout["layout"] in layout["configById"]
    ctx = syn.context(syn.demo_model())  # the h -> gamma -> q -> delta_e hierarchy a validation flight flies
    n = 3
    columns = set(build_series(ctx, np.zeros((n + 1, 9)), np.zeros((n, 2)), np.zeros(n + 1),
                               np.zeros((3, n), np.uint8)))
    fields = {"series": columns | {"episode", "task"}, "episodes": set(S.EPISODE_SCHEMA["properties"]),
              "event": set(S.EVENT_SCHEMA["properties"]), "clock": {"t"}}
    paths, topics = _layout_paths()
    assert len(paths) > 20 and topics
    for path in paths:
        topic, field = path.split("{")[0].split(".")[0], path.rsplit(".", 1)[1]
        what = "event" if topic == S.TOPIC_EVENT else topic.rsplit("/", 1)[1]
        assert field in fields[what], path
    # the Learning tab's topics are in a paper run's run.mcap (the flight tabs' topics are in the flight
    # logs they name: tests/test_viewer_logs.py checks every tab against a quick run's files)
    log_topics = {c.topic for c in walked(paper_log).summary.channels.values()}
    wanted = {p.split("{")[0].split(".")[0] for p in paths if p.startswith(S.TOPIC_EVENT)}
    wanted |= {t for t in topics if t.count("/") == 1}
    assert {S.TOPIC_EVENT, S.TOPIC_CONTEXT} <= wanted <= log_topics, wanted - log_topics


# -- the pendulum study's log (its own format: the format-agnostic checks) ----------------

def test_pendulum_log_is_indexed_and_in_time_order(pendulum_log):
    from f16rl.experiments.pendulum import log as PL

    test_every_chunk_is_followed_by_a_message_index_for_each_of_its_channels(pendulum_log)
    w = walked(pendulum_log)
    t = np.array([x for _, x, _ in w.messages], dtype=np.int64)
    assert np.all(np.diff(t) >= 0) and t[-1] - t[0] < MAX_SPAN_NS and t[0] > 1.7e18
    (rows_ch,) = [c for c in w.summary.channels.values() if c.topic == PL.TOPIC_EPISODES]
    cols = S.definition_columns(w.summary.schemas[rows_ch.schema_id].data)
    assert cols == PL.EPISODE_COLUMNS
    rows = np.array([np.frombuffer(d, "<f8") for ch, _, d in w.messages if ch == rows_ch.id])
    assert rows.shape[1] == len(cols) and np.array_equal(rows[:, 0], np.arange(rows.shape[0]))


@pytest.mark.slow
def test_foxglove_reads_the_pendulum_log(foxglove_reader, pendulum_log):
    test_foxglove_indexed_reader_reads_and_decodes_every_message(foxglove_reader, pendulum_log)
