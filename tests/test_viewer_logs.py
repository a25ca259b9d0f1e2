"""Logs a viewer shows (issue 24 item 2, log format 3.2; docs/viewer.md).

- a flights block lays flight k of every controller at one log time (the tasks back to back),
  writes the file in log-time order and replays bit for bit;
- every series row names its episode and task; one series schema per layer stack, the facts of a
  channel's flights in its metadata;
- every channel is in an encoding a viewer decodes (MCAP's well-known ones), every ros1 message
  decodes by its definition to its last byte (the replay batches too), and no topic of a flight
  log is above the 60 messages per second of the log at which Lichtblick raises an alert;
- a flight log's tables are at its first log time; its clocks carry a task's longest flight;
- the paper writes validation_<plant>.mcap and evaluation.mcap beside run.mcap, and every topic
  and stage the shipped layout names is in the quick log its tab names;
- older logs (format 3.1: tests/data/format-3.1.mcap; 2.1 is tests/test_recording_compat.py's)
  still read and replay bit for bit, and the replay batch's old and new forms read alike.
  format-3.1.mcap was written by f16rl at commit a9fa2f5 (format 3.1) with the demo closed loop of
  f16rl.recording.synthetic (log time origin 1.79e18 ns): 3 batched training episodes, 1 evaluation
  and 2 validation episodes with series, a stage_start and a stage_done event, a policy attachment;
- the pendulum log: every channel decodes (ros1), its test flights have a per-step series.
"""

from __future__ import annotations

import json
import re
import struct
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from mcap.records import Message

from f16rl.plants import make_plant
from f16rl.recording import Recorder, open_log
from f16rl.recording import schemas as S
from f16rl.recording import synthetic as syn
from f16rl.recording.records import ReplayBatch, ReplayRecord, encode_parts, episode_parts
from f16rl.replay import replay_episode

DATA = Path(__file__).parent / "data"
LAYOUT = Path(__file__).resolve().parents[1] / "docs" / "foxglove-layout.json"
MODEL = syn.demo_model()
CTX = syn.context(MODEL, {"input_delay_steps": 1})
#: Lichtblick's "High frequency topics detected" alert: a topic above this many messages per
#: second of the log (its message count over the log's duration, for an indexed file)
VIEWER_FREQUENCY_LIMIT = 60


# -- a minimal ros1 decoder: what a viewer does with a ros1msg definition ---------------------

_PRIM = {"float64": "<d", "float32": "<f", "uint8": "<B", "int8": "<b", "uint16": "<H", "int16": "<h",
         "uint32": "<I", "int32": "<i", "uint64": "<Q", "int64": "<q", "bool": "<?"}


def ros1_types(definition: bytes | str) -> dict[str, list[tuple[str, str, int | None]]]:
    """{type name ("" for the root): [(field type, field name, array length: None scalar, -1 variable)]}."""
    text = definition.decode() if isinstance(definition, bytes) else definition
    types, name = {"": []}, ""
    for line in text.splitlines():
        if line.startswith("=="):
            continue
        if line.startswith("MSG:"):
            name = line.split()[1]
            types[name] = []
            continue
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        typ, field = line.split()[:2]
        m = re.fullmatch(r"(.+)\[(\d*)\]", typ)
        n = None if m is None else (int(m.group(2)) if m.group(2) else -1)
        types[name].append((m.group(1) if m else typ, field, n))
    return types


def ros1_decode(types: dict, data: bytes, root: str = "") -> dict:
    """Decode ``data`` by ``types``; every byte must be used."""
    def one(typ, pos):
        if typ in _PRIM:
            st = struct.Struct(_PRIM[typ])
            return st.unpack_from(data, pos)[0], pos + st.size
        if typ == "string":
            (n,) = struct.unpack_from("<I", data, pos)
            return data[pos + 4:pos + 4 + n].decode(), pos + 4 + n
        return msg(typ, pos)

    def msg(typ, pos):
        out = {}
        for ftype, field, n in types[typ]:
            if n is None:
                out[field], pos = one(ftype, pos)
                continue
            if n < 0:
                (n,) = struct.unpack_from("<I", data, pos)
                pos += 4
            if ftype in _PRIM:
                dt = np.dtype(_PRIM[ftype])
                out[field] = np.frombuffer(data, dt, n, pos)
                pos += n * dt.itemsize
            else:
                items = []
                for _ in range(n):
                    v, pos = one(ftype, pos)
                    items.append(v)
                out[field] = items
        return out, pos

    value, end = msg(root, 0)
    assert end == len(data), f"{len(data) - end} bytes the definition does not cover"
    return value


def walk(path: Path):
    """(summary, [(schema, channel, message)] in file order)."""
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        msgs = list(reader.iter_messages(log_time_order=False))
    return summary, msgs


#: walks of the quick run's logs, shared by the two tests that read them whole (each is a
#: million rows; cleared when the module's tests end)
_WALKS: dict[Path, tuple] = {}


def walk_once(path: Path):
    """:func:`walk`, once per path for this module's tests."""
    if path not in _WALKS:
        _WALKS[path] = walk(path)
    return _WALKS[path]


@pytest.fixture(scope="module", autouse=True)
def _forget_walks():
    yield
    _WALKS.clear()


def in_file_order(path: Path) -> list[int]:
    with open(path, "rb") as f:
        return [r.log_time for r in StreamReader(f).records if isinstance(r, Message)]


def _fixed_size(types: dict) -> int | None:
    """The byte size of every message of a ros1 type of scalar primitives only (a series row, a
    clock tick), None for one with arrays or sub-messages."""
    fields = types[""]
    if len(types) > 1 or any(n is not None or typ not in _PRIM for typ, _, n in fields):
        return None
    return sum(struct.calcsize(_PRIM[typ]) for typ, _, _ in fields)


def check_viewer_log(path: Path, flight_log: bool, decode_rows: bool = True) -> dict:
    """The viewer's view of a log: well-known encodings, every ros1 message decodes to its last
    byte, every JSON message parses; for a flight log no topic above the viewer's frequency limit.
    Returns {topic: [decoded messages]} of its ros1 channels. ``decode_rows`` False: a message of a
    fixed-size type (a row of scalars: it decodes to its last byte exactly when it has the type's
    size) is checked by its size, and only each channel's first and last are decoded and returned
    (a quick run's flight logs hold about a million such rows)."""
    summary, msgs = walk(path) if decode_rows else walk_once(path)
    for ch in summary.channels.values():
        assert ch.message_encoding in S.WELL_KNOWN_ENCODINGS, (ch.topic, ch.message_encoding)
        sc = summary.schemas.get(ch.schema_id)
        assert sc is not None and sc.encoding in ("ros1msg", "jsonschema"), ch.topic
    types = {sid: ros1_types(sc.data) for sid, sc in summary.schemas.items() if sc.encoding == "ros1msg"}
    size = {sid: (None if decode_rows else _fixed_size(t)) for sid, t in types.items()}
    decoded: dict[str, list] = {}
    last: dict[str, bytes] = {}
    for sc, ch, m in msgs:
        if ch.message_encoding == "ros1":
            if size[sc.id] is None or ch.topic not in decoded:
                decoded.setdefault(ch.topic, []).append(ros1_decode(types[sc.id], m.data))
            else:
                assert len(m.data) == size[sc.id], (ch.topic, len(m.data))
                last[ch.topic] = m.data
        else:
            json.loads(m.data)
    for topic, data in last.items():  # each fixed-size channel's last message, decoded too
        sc = summary.schemas[next(c.schema_id for c in summary.channels.values() if c.topic == topic)]
        decoded[topic].append(ros1_decode(types[sc.id], data))
    if flight_log:
        st = summary.statistics
        duration = (st.message_end_time - st.message_start_time) / 1e9
        for cid, n in st.channel_message_counts.items():
            assert n / duration <= VIEWER_FREQUENCY_LIMIT, (summary.channels[cid].topic, n / duration)
    return decoded


# -- a synthetic flight log ---------------------------------------------------------------------

#: steps of the synthetic flights: (controller, task) -> steps
LENGTHS = {("HRL", 3): 120, ("HRL", 7): 150, ("HRL+options", 3): 90, ("HRL+options", 7): 60}


def _flights(rec, rng, plant):
    """Two controllers x two tasks, recorded controller by controller (as the paper flies them):
    {(controller, task): (episode, steps)}."""
    eps = {}
    for (label, task), steps in LENGTHS.items():
        info, r, s = syn.episode(plant, CTX, "validation", 1, 0, syn.step_reference(steps, rng))
        assert info.length == steps
        info = replace(info, strategy=label, stage=f"validation/linear/{label}",
                       extra={"task": task, "score": -1.0 * task})
        eps[(label, task)] = (rec.episode(info, r, s), steps)
    return eps


@pytest.fixture(scope="module")
def flight_log(tmp_path_factory):
    plant = make_plant("linear", trim=MODEL, input_delay_steps=1)
    rng = np.random.default_rng(5)
    path = tmp_path_factory.mktemp("flights") / "validation_linear.mcap"
    with Recorder(path, {"run_id": "flights"}, log_time_origin_ns=1_790_000_000_000_000_000) as rec:
        with rec.flights(viewer=True):
            eps = _flights(rec, rng, plant)
    return path, eps


def test_flight_k_of_every_controller_starts_at_one_log_time_and_the_tasks_follow(flight_log):
    path, eps = flight_log
    log = open_log(path)
    starts = {(i["strategy"], i["extra"]["task"]): i["t_start_ns"] for i in log.infos}
    origin = log.log_time_origin_ns
    assert starts[("HRL", 3)] == starts[("HRL+options", 3)] == origin
    # task 7 after task 3's longest flight (120 steps of 10 ms) and the gap
    assert starts[("HRL", 7)] == starts[("HRL+options", 7)] == origin + 120 * 10_000_000 + S.EPISODE_GAP_NS
    times = in_file_order(path)
    assert times == sorted(times)  # written task by task in log-time order
    for n in range(len(log.infos)):
        r = replay_episode(log, n)
        assert r.ok and sum(k.startswith("series.") for k in r.checks) == 18, r.mismatches


def test_every_series_row_names_its_episode_and_task(flight_log):
    path, eps = flight_log
    summary, msgs = walk(path)
    rows = {}
    for sc, ch, m in msgs:
        if ch.topic.endswith("/series"):
            cols = S.definition_columns(sc.data)
            assert cols[:3] == S.SERIES_LEAD
            row = np.frombuffer(m.data, "<f8")
            rows.setdefault(ch.topic, []).append(row)
            assert json.loads(ch.metadata["units"])["t"] == "s"
    assert len(rows) == 4  # one topic per controller and task
    for (label, task), (ep, steps) in eps.items():
        topic = S.series_topic("validation", "linear", label, "h_gamma", f"task{task:02d}")
        table = np.array(rows[topic])
        assert table.shape[0] == steps and np.all(table[:, 0] == ep) and np.all(table[:, 1] == task)
        np.testing.assert_array_equal(table[:, 2], np.arange(steps) * 0.01)
    # the reader drops the lead columns: a 3.2 series reads as a 3.1 one
    log = open_log(path)
    assert list(log.episode(0).series)[:2] == ["t", "h"]


def test_one_series_schema_per_layer_stack_and_the_flight_facts_in_channel_metadata(flight_log):
    summary, _ = walk(flight_log[0])
    series = [c for c in summary.channels.values() if c.topic.endswith("/series")]
    assert len({c.schema_id for c in series}) == 1
    assert summary.schemas[series[0].schema_id].name == S.SCHEMA_SERIES_PREFIX + "h_gamma_gamma_q_q_delta_e"
    for c in series:
        meta = c.metadata
        assert meta["kind"] == "validation" and meta["plant"] == "linear" and meta["layer"] == "h_gamma"
        assert meta["strategy"] in ("HRL", "HRL+options") and meta["task"] in ("3", "7")
        assert f"/task{int(meta['task']):02d}/" in c.topic


def test_a_flight_logs_tables_are_there_when_it_opens_and_its_clocks_span_each_task(flight_log):
    path, eps = flight_log
    summary, msgs = walk(path)
    decoded = check_viewer_log(path, flight_log=True)
    tables = [(m, json.loads(m.data)) for sc, ch, m in msgs if ch.topic == S.flights_topic("validation", "linear")]
    assert len(tables) == 1 and tables[0][0].log_time == summary.statistics.message_start_time
    table = tables[0][1]
    assert {(f["strategy"], f["task"]): f["episode"] for f in table["flights"]} == \
        {k: ep for k, (ep, _) in eps.items()}
    assert all("score" in f and f["termination"] for f in table["flights"])
    for task, longest in ((3, 120), (7, 150)):
        clock = decoded[S.clock_topic("validation", "linear", f"task{task:02d}")]
        assert len(clock) == longest and all(c["task"] == task for c in clock)
        np.testing.assert_array_equal([c["t"] for c in clock], np.arange(longest) * 0.01)
    # the replay batches decode by their ros1 definition, rows and counts (one per task)
    batches = decoded[S.TOPIC_REPLAY]
    assert sorted(int(e["episode"]) for b in batches for e in b["episodes"]) == sorted(ep for ep, _ in eps.values())


def test_a_flights_block_outside_a_flight_log_adds_no_viewer_topics(tmp_path):
    plant = make_plant("linear", trim=MODEL, input_delay_steps=1)
    path = tmp_path / "run.mcap"
    with Recorder(path, {"run_id": "run"}) as rec:
        with rec.flights():
            _flights(rec, np.random.default_rng(1), plant)
    summary, _ = walk(path)
    assert not [c for c in summary.channels.values() if c.topic.endswith(("/flights", "/clock"))]
    assert in_file_order(path) == sorted(in_file_order(path))


# -- the replay batch: its ros1 form and the bare form of 3.0-3.1 -----------------------------

def test_the_replay_batch_reads_in_both_forms_and_its_subset_keeps_the_form():
    rng = np.random.default_rng(4)
    recs = [ReplayRecord(CTX, rng.normal(size=9), rng.integers(0, 25, (3, n)).astype(np.uint8),
                         reference=rng.normal(size=n + 1), rng={"seed": i}) for i, n in enumerate((5, 0, 17))]
    parts = [episode_parts(10 + i, 0, r) for i, r in enumerate(recs)]
    bare, ros1 = encode_parts(parts), encode_parts(parts, ros1=True)
    assert len(ros1) == len(bare) + 16
    decoded = ros1_decode(ros1_types(S.REPLAY_DEFINITION), ros1)  # what a viewer reads
    assert [int(e["episode"]) for e in decoded["episodes"]] == [10, 11, 12]
    assert bytes(decoded["actions"]) == b"".join(p[3] for p in parts)
    for data in (bare, ros1):
        b = ReplayBatch(data, S.REPLAY_ENCODINGS["ros1" if data is ros1 else "f16rl-replay-v2"])
        assert b.ros1 == (data is ros1)
        for i, r in enumerate(recs):
            d = b.decode(i)
            assert d.x0.tobytes() == r.x0.tobytes() and d.reference.tobytes() == r.reference.tobytes()
            np.testing.assert_array_equal(d.actions, r.actions)
        sub = b.subset(np.array([True, False, True]))
        assert ReplayBatch(sub, 2).ros1 == (data is ros1) and ReplayBatch(sub, 2).episodes.tolist() == [10, 12]
    bad = bytearray(ros1)
    bad[4 + 3 * 101] ^= 1  # the first count
    with pytest.raises(Exception, match="corrupt replay"):
        ReplayBatch(bytes(bad), 2)


# -- older formats --------------------------------------------------------------------------

def test_a_format_3_1_log_still_reads_and_replays_bit_for_bit():
    log = open_log(DATA / "format-3.1.mcap")
    assert log.run["format_version"] == "3.1"
    assert log.counts() == {("demo/h_gamma", "training"): 3, ("demo/h_gamma", "evaluation"): 1,
                            ("demo/h_gamma", "validation"): 2}
    for n in range(len(log.infos)):
        r = replay_episode(log, n)
        assert r.ok, r.mismatches
        if log.infos[n]["kind"] != "training":
            assert list(log.episode(n).series)[0] == "t" and sum(k.startswith("series.") for k in r.checks) == 18


# -- the paper: flight logs beside run.mcap, and the shipped layout on a quick log -------------

@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    """A quick paper run of the README's main command's strategies (HRL, HRL+options and their
    hybrids; 2 runs per layer, small budgets), validated on both plants on every task: what the
    shipped layout's tabs show."""
    pytest.importorskip("f16rl.plants.jsbsim")
    from f16rl.experiments.paper import protocol as paper

    strategies = ("hrl", "hrl_options", "hybrid", "hybrid_options")
    settings = paper.PaperSettings(runs_per_layer=2, strategies=strategies,
                                   max_samples={s: 24_000 for s in strategies},
                                   validation_plants=("linear", "jsbsim"), name="viewer-test")
    run = paper.prepare_run(tmp_path_factory.mktemp("quick"), seed=3, settings=settings)
    return paper.execute(run, progress=False)


@pytest.mark.slow
@pytest.mark.jsbsim
def test_the_paper_writes_flight_logs_in_which_every_controllers_flight_k_starts_together(quick_run):
    from f16rl.recording.series import series_digest

    d = quick_run.run_dir
    run_log = open_log(d / "run.mcap")
    opened = {}
    for name in ("validation_linear.mcap", "validation_jsbsim.mcap", "evaluation.mcap"):
        log = opened[name] = open_log(d / name)
        assert log.run["run_id"] == quick_run.run_id and log.run["format_version"] == S.FORMAT_VERSION
        starts: dict = {}
        for i in log.infos:
            extra = i["extra"]
            starts.setdefault(extra.get("task") or extra.get("signal"), set()).add(i["t_start_ns"])
        assert all(len(v) == 1 for v in starts.values()), starts
        assert len(starts) == (4 if name == "evaluation.mcap" else 12)
        controllers = {i["strategy"] for i in log.infos}
        learned = {"HRL", "HRL+options", "hybrid HRL", "hybrid HRL+options"}
        assert controllers == (learned | ({"classical"} if name != "evaluation.mcap" else set()))
        check_viewer_log(d / name, flight_log=True, decode_rows=False)
        for n in (0, len(log.infos) - 1):
            assert replay_episode(log, n).ok
    # the same validation flights as run.mcap's (whose flight k also start together)
    flights = opened["validation_linear.mcap"]
    ours = [i for i in run_log.infos if i["kind"] == "validation" and i["plant"] == "linear"]
    assert [(i["strategy"], i["extra"]["task"], i["return"]) for i in ours] == \
        [(i["strategy"], i["extra"]["task"], i["return"]) for i in flights.infos]
    for task in {i["extra"]["task"] for i in ours}:
        assert len({i["t_start_ns"] for i in ours if i["extra"]["task"] == task}) == 1
    # the evaluation flights: bit for bit those at the end of the best stages in run.mcap
    ev = opened["evaluation.mcap"]
    for i in ev.infos:
        twin = [j for j in run_log.infos if j["kind"] == "evaluation" and j["stage"] == i["stage"]
                and j["extra"]["signal"] == i["extra"]["signal"]]
        assert len(twin) == 1 and twin[0]["return"] == i["return"]
        # the flight table's score is the signal's Eq. 10 score, as the stage's evaluation of that policy
        st = quick_run.stages[i["stage"]]
        (point,) = [p for p in st.curve if p["samples"] == st.samples_to_best]
        k = ("doublet", "3211", "ramp", "sine").index(i["extra"]["signal"])
        assert i["extra"]["score"] == point["signal_scores"][k]
        # run.mcap keeps the digest of the series (format 3.2), the flight log the series themselves
        a, digest = ev.episode(i["episode"]).series, twin[0]["extra"]["series"]
        assert series_digest(digest["columns"], [a[c] for c in digest["columns"]]) == digest["sha256"]


def _tab_paths() -> list[tuple[str, list[str], list[str]]]:
    """(the log a tab names, its message paths, its panels' topics) of every tab of the layout."""
    layout = json.loads(LAYOUT.read_text())
    cfg = layout["configById"]
    out = []

    def panels(node):
        if isinstance(node, str):
            return [node]
        return panels(node["first"]) + panels(node["second"])

    for tab in cfg[layout["layout"]]["tabs"]:
        file = re.search(r"\((\S+\.mcap)\)", tab["title"]).group(1)
        paths, topics = [], []
        for p in panels(tab["layout"]):
            c = cfg[p]
            paths += [x["value"] for x in c.get("paths", [])] + ([c["xAxisPath"]["value"]] if "xAxisPath" in c else [])
            if "topicPath" in c:
                topics.append(c["topicPath"])
        out.append((file, paths, topics))
    return out


def _topic_of(path: str) -> str:
    """The topic of a message path (topics have no "." or "{")."""
    return re.match(r"[^{.]+", path).group(0)


@pytest.mark.slow
@pytest.mark.jsbsim
def test_every_topic_field_and_stage_of_the_shipped_layout_is_in_the_quick_log_its_tab_names(quick_run):
    d = quick_run.run_dir
    tabs = _tab_paths()
    assert len(tabs) == 4 and all(paths for _, paths, _ in tabs)
    for file, paths, topics in tabs:
        summary, msgs = walk_once(d / file)
        have = {c.topic: c for c in summary.channels.values()}
        fields = {t: set(S.definition_columns(summary.schemas[c.schema_id].data)) if c.message_encoding == "ros1"
                  else None for t, c in have.items()}
        stages = {json.loads(m.data).get("stage") for sc, ch, m in msgs if ch.topic == S.TOPIC_EVENT}
        for path in paths + topics:
            topic = _topic_of(path)
            assert topic in have, (file, path)
            field = path.rsplit(".", 1)[1] if "." in path[len(topic):] else None
            if fields[topic] is not None and field is not None:
                assert field in fields[topic], (file, path)
            for stage in re.findall(r'stage=="([^"]+)"', path):
                assert stage in stages, (file, path)


# -- the pendulum log -----------------------------------------------------------------------

@pytest.mark.slow
def test_the_pendulum_log_decodes_in_a_viewer_with_per_step_series_of_its_test_flights(pendulum_log):
    from f16rl.experiments.pendulum import log as PL

    path = pendulum_log
    decoded = check_viewer_log(path, flight_log=False)
    assert set(decoded) == {PL.TOPIC_TRAINING, PL.TOPIC_TEST, PL.TOPIC_EPISODES, PL.TOPIC_SERIES}
    summary, msgs = walk(path)
    assert in_file_order(path) == sorted(in_file_order(path))
    # a training/test message: its ros1 fields are the arrays its header lists
    for m in decoded[PL.TOPIC_TEST] + decoded[PL.TOPIC_TRAINING]:
        head = json.loads(m["header"])
        for name, _dt, shape in head["arrays"]:
            assert m[name].size == int(np.prod(shape))
    series = decoded[PL.TOPIC_SERIES]
    tests = [json.loads(m["header"]) for m in decoded[PL.TOPIC_TEST]]
    assert len(series) == sum(min(t["n"], PL.SERIES_SEEDS) for t in tests) * 200
    first = tests[-1]  # the last test set's first episode: its series rows, flown again
    rows = [r for r in series if r["episode"] == first["episode_first"]]
    assert len(rows) == 200 and [r["t"] for r in rows[:3]] == [0.0, 0.05, 0.1]
    r = PL.replay_episode(path, first["episode_first"])  # the replay re-flies it: the same angles
    np.testing.assert_allclose([x["theta"] for x in rows], r.theta[:200], rtol=0, atol=1e-12)
    _kind, _meta, _head, arrays = PL._find(path, first["episode_first"])
    np.testing.assert_array_equal([x["option"] for x in rows], arrays["action"][0])


def test_the_shipped_layout_is_what_its_generator_writes():
    import importlib.util

    spec = importlib.util.spec_from_file_location("foxglove_layout", LAYOUT.with_name("foxglove_layout.py"))
    gen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gen)
    assert json.loads(gen.text()) == json.loads(LAYOUT.read_text())
    tabs = [t["title"] for t in gen.layout()["configById"][gen.layout()["layout"]]["tabs"]]
    assert [re.search(r"\((\S+)\)", t).group(1) for t in tabs] == \
        ["validation_linear.mcap", "validation_jsbsim.mcap", "evaluation.mcap", "run.mcap"]
