"""Recorder -> MCAP: every record kind read back with the plain mcap package, crash safety
with a real SIGKILL, recovery, and one-line errors on bad files."""

from __future__ import annotations

import json
import os
import signal
import struct
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from mcap.records import Message

from f16rl.errors import LogError
from f16rl.plants import make_plant
from f16rl.recording import schemas as S
from f16rl.recording import synthetic as syn
from f16rl.recording.reader import open_log
from f16rl.recording.recorder import Recorder, make_run_id
from f16rl.recording.records import EpisodeInfo, ReplayRecord
from f16rl.recording.recover import recover

MODEL = syn.demo_model()
CTX = syn.context(MODEL, {"input_delay_steps": 1})
N_STEPS = 400


def _plant():
    return make_plant("linear", trim=MODEL, input_delay_steps=1)


def write_log(path: Path, n_train: int = 3, n_eval: int = 2, batch: bool = False) -> list:
    """A small run: training episodes (maybe in one batch), then evaluation episodes with series."""
    plant = _plant()
    rng = np.random.default_rng(7)
    played = []
    with Recorder(path, {"run_id": "test-run", "config": {"bins": 25}, "trim_digest": "demo"}) as rec:
        rec.event("stage_start", {"stage": "demo/h_gamma"})
        eps = []
        for i in range(n_train):
            ref = syn.step_reference(N_STEPS, rng, hold_steps=100)
            eps.append(syn.episode(plant, CTX, "training", 3, i * N_STEPS, ref, explore=0.2, rng=rng))
        if batch:
            with rec.batch():
                for e in eps:
                    played.append((rec.episode(*e), e))
        else:
            for e in eps:
                played.append((rec.episode(*e), e))
        for i in range(n_eval):
            e = syn.episode(plant, CTX, "evaluation", 3, n_train * N_STEPS, syn.step_reference(N_STEPS, rng))
            played.append((rec.episode(*e), e))
        rec.attach("policy/demo.npz", syn.policy_arrays())
    return played


ORIGIN = 1_790_000_000_000_000_000  # a fixed log-time origin (ns since the epoch), for byte comparisons


def is_info(schema) -> bool:
    return schema is not None and schema.name == S.SCHEMA_EPISODE


def plain_records(path: Path):
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        msgs = [(schema, channel, message) for schema, channel, message in reader.iter_messages(log_time_order=False)]
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        atts = list(reader.iter_attachments())
    return summary, msgs, meta, atts


def _decode_replay_by_hand(d: bytes, played) -> int:
    """Check one replay batch (format 3.2: ros1 layout of f16rl/ReplayBatch, schemas.REPLAY_DEFINITION)
    against the played episodes, with struct and numpy only: the v2 columns, each variable-length
    one after its u32 element count."""
    (count,) = struct.unpack_from("<I", d, 0)
    row = struct.Struct("<QIIIIBI9d")
    heads = [row.unpack_from(d, 4 + i * row.size) for i in range(count)]
    off = 4 + count * row.size
    runs = [h[3] for h in heads]

    def counted(n_expected):
        nonlocal off
        (n,) = struct.unpack_from("<I", d, off)
        assert n == n_expected  # ros1's array count is the column's length the rows imply
        off += 4

    counted(sum(runs))
    values = np.frombuffer(d, "<f8", sum(runs), off)
    off += 8 * sum(runs)
    counted(sum(runs))
    starts = np.frombuffer(d, "<u4", sum(runs), off)
    off += 4 * sum(runs)
    counted(sum(h[5] * h[2] for h in heads))
    r0 = 0
    for ep, cid, n, n_runs, n_extra, n_layers, ref_len, *x0 in heads:
        acts = np.frombuffer(d, np.uint8, n_layers * n, off).reshape(n_layers, n)
        off += n_layers * n
        info, rec, _ = played[ep][1]
        assert n == info.length and n_layers == 3 and ref_len == n + 1 and cid == 0
        np.testing.assert_array_equal(acts, rec.actions)
        np.testing.assert_array_equal(x0, rec.x0)
        v, st = values[r0:r0 + n_runs], starts[r0:r0 + n_runs]
        r0 += n_runs
        ref = np.repeat(v, np.diff(np.append(st, ref_len)))
        assert ref.tobytes() == np.asarray(rec.reference).tobytes()
    counted(sum(h[4] for h in heads))
    off += sum(h[4] for h in heads)  # extras
    assert off == len(d)
    return count


def test_every_record_kind_reads_back_with_the_plain_mcap_reader(tmp_path):
    import time

    path = tmp_path / "run" / "run.mcap"
    before = time.time_ns()
    played = write_log(path, batch=True)
    summary, msgs, meta, atts = plain_records(path)
    assert summary is not None and summary.statistics.message_count == len(msgs)
    by_topic = {}
    for schema, channel, message in msgs:
        by_topic.setdefault(channel.topic, []).append((schema, channel, message))
    # episode info: JSON, one per played episode, strictly finite, on a topic per kind of flight
    assert {t for t, v in by_topic.items() if is_info(v[0][0])} == {
        "/training/linear/hrl/h_gamma/episodes", "/evaluation/linear/hrl/h_gamma/episodes"}
    infos = sorted((json.loads(m.data, parse_constant=lambda c: pytest.fail(f"non-finite {c} in JSON"))
                    for sc, _, m in msgs if is_info(sc)), key=lambda i: i["episode"])
    assert [i["episode"] for i in infos] == [n for n, _ in played]
    for i, (_, (info, _, _)) in zip(infos, played):
        assert i["return"] == info.return_ and i["length"] == info.length and i["run_id"] == "test-run"
        assert i["exploration"]["alpha_mean"] is None  # NaN went into a free-form field, null came out
        assert {"stage", "strategy", "layer", "plant", "seed", "samples", "termination", "kind"} <= set(i)
    assert all(sc.encoding == "jsonschema" and json.loads(sc.data)["properties"] for sc, _, _ in msgs
               if sc.encoding == "jsonschema")
    # log times: the run's start (metadata) plus sim time, ns since the Unix epoch
    origin = int(meta[S.METADATA_RUN]["log_time_origin_ns"])
    assert before - 1_000_000 <= origin <= time.time_ns()
    assert [i["t_start_ns"] for i in infos] == [origin + round(i["sim_time_s"] * 1e9) for i in infos]
    assert infos[0]["sim_time_s"] == 0.0 and summary.statistics.message_start_time == origin
    # replay records: decode the documented columnar layout (records.py, ros1 form of v2) by hand
    raw = b"".join(m.data for _, _, m in by_topic[S.TOPIC_REPLAY])
    sc, ch, _ = by_topic[S.TOPIC_REPLAY][0]
    assert ch.message_encoding == S.ENCODING_REPLAY == "ros1" and sc.encoding == "ros1msg"
    assert sc.data == S.REPLAY_DEFINITION
    seen = 0
    for _, _, m in by_topic[S.TOPIC_REPLAY]:
        seen += _decode_replay_by_hand(m.data, played)
    assert seen == len(played) and raw
    assert len(by_topic[S.TOPIC_REPLAY]) == 1 + 2  # the three batched training episodes share one
    # context: JSON with the action tables, exact
    ctx = json.loads(by_topic[S.TOPIC_CONTEXT][0][2].data)
    assert ctx["action_values"][2] == {"layer": "q_delta_e", "values": list(CTX.action_values[2])}
    assert ctx["layers"] == list(CTX.layers)
    # series: ros1 float64 rows with units, epoch stamps, only for evaluation episodes
    topic = "/evaluation/linear/hrl/h_gamma/series"
    schema, channel, _ = by_topic[topic][0]
    assert schema.encoding == "ros1msg" and channel.message_encoding == "ros1"
    cols = list(S.definition_columns(schema.data))
    assert cols == ["episode", "task", "t", *("h theta V alpha q gamma gamma_dot T delta_e".split()), "h_ref", "h_err",
                    "gamma_ref", "gamma_err", "q_ref", "q_err", "delta_e_cmd", "reward"]  # each once, no option
    fields = [ln for ln in schema.data.decode().splitlines() if not ln.startswith("#")]
    assert all(ln.startswith("float64 ") and "  # " in ln and "[" in ln for ln in fields)
    assert "# altitude, deviation from trim [m]" in schema.data.decode()
    units = json.loads(channel.metadata["units"])
    assert units["h"] == "m" and units["gamma_ref"] == "deg" and units["delta_e_cmd"] == "deg" and units["t"] == "s"
    rows = np.array([np.frombuffer(m.data, "<f8") for _, _, m in by_topic[topic]])
    stamps = np.array([m.log_time for _, _, m in by_topic[topic]])
    evals = [(n, e) for n, e in played if e[0].kind == "evaluation"]
    assert rows.shape == (sum(e[0].length for _, e in evals), len(cols))
    for n, (info, _, series) in evals:  # an episode's rows: its info's t_start_ns + k * 10 ms
        t0 = infos[n]["t_start_ns"]
        mine = (stamps >= t0) & (stamps < t0 + info.length * 10_000_000)
        assert mine.sum() == info.length and np.all(np.diff(stamps[mine]) == 10_000_000)
        np.testing.assert_array_equal(rows[mine][:, cols.index("h_ref")], series["h_ref"])
        t = rows[mine][:, cols.index("t")]
        np.testing.assert_array_equal(t, np.arange(info.length) * 0.01)  # t: sim time in the episode
        assert np.all(rows[mine][:, cols.index("episode")] == n)  # each row names its episode
        assert np.all(rows[mine][:, cols.index("task")] == 0)  # 0: no validation task, no evaluation signal
    assert all(m.publish_time == m.log_time for _, _, m in by_topic[topic])
    # every message in log-time order in the file
    with open(path, "rb") as f:
        times = [r.log_time for r in StreamReader(f).records if isinstance(r, Message)]
    assert len(times) == len(msgs) and times == sorted(times)
    # metadata and attachments
    run = meta[S.METADATA_RUN]
    assert run["format_version"] == S.FORMAT_VERSION and run["run_id"] == "test-run" and run["trim_digest"] == "demo"
    assert "numpy" in json.loads(run["package_versions"]) and run["git_revision"]
    assert json.loads(meta[S.METADATA_CONFIG]["bins"]) == 25
    assert meta[S.METADATA_END] == {"status": "complete", "episodes": str(len(played))}
    (att,) = atts
    assert att.name == "policy/demo.npz" and att.log_time > infos[-1]["t_start_ns"] and att.create_time >= before
    import io
    with np.load(io.BytesIO(att.data)) as z:
        np.testing.assert_array_equal(z["q_delta_e/policy"], syn.tables()["q_delta_e"][1])


def test_own_reader_matches_and_batches_keep_per_episode_lookup(tmp_path):
    path = tmp_path / "run.mcap"
    played = write_log(path, n_train=4, batch=True)
    _, msgs, _, _ = plain_records(path)
    # the four batched training episodes share one replay message
    assert sum(c.topic == S.TOPIC_REPLAY for _, c, _ in msgs) == 1 + 2
    log = open_log(path)
    assert log.counts() == {("demo/h_gamma", "training"): 4, ("demo/h_gamma", "evaluation"): 2}
    assert len(log.infos) == len(played) and not log.truncated and log.end["status"] == "complete"
    for n, (info, rec, series) in played:
        ep = log.episode(n)
        np.testing.assert_array_equal(ep.replay.actions, rec.actions)
        assert ep.context == CTX and ep.info["return"] == info.return_
        assert (ep.series is None) == (series is None)
        if series is not None:
            for k, v in series.items():
                assert ep.series[k].tobytes() == np.asarray(v, np.float64).tobytes(), k
    assert log.events[0]["kind"] == "stage_start"


def test_reference_encoding_is_exact_for_any_signal(tmp_path):
    rng = np.random.default_rng(1)
    ref = np.concatenate([rng.normal(size=50), np.full(30, 2.5), [np.nan, np.inf, -0.0, 0.0]])
    acts = rng.integers(0, 25, (3, ref.size - 1)).astype(np.uint8)
    info = EpisodeInfo("validation", "s", "HRL", "h_gamma", "linear", 0, 0, ref.size - 1, float("-inf"))
    with Recorder(tmp_path / "r.mcap", {}) as rec:
        rec.episode(info, ReplayRecord(CTX, np.arange(9.0), acts, reference=ref))
        rec.episode(info, ReplayRecord(CTX, np.zeros(9), acts[:, :0], reference=None, reference_params={"amp": 1.0}))
    log = open_log(tmp_path / "r.mcap")
    got = log.episode(0).replay
    assert got.reference.tobytes() == ref.tobytes() and got.x0.tobytes() == np.arange(9.0).tobytes()
    assert "return" not in log.infos[0]  # -inf: left out (the schema types it as a number)
    e1 = log.episode(1).replay
    assert e1.reference is None and e1.extra["reference_params"] == {"amp": 1.0} and e1.actions.shape == (3, 0)


def test_lifecycle_guard_and_status_on_error(tmp_path):
    path = tmp_path / "r.mcap"
    plant = _plant()
    e = syn.episode(plant, CTX, "training", 0, 0, syn.step_reference(50, np.random.default_rng(0)))
    with pytest.raises(RuntimeError):
        with Recorder(path, {}) as rec:
            rec.episode(*e)
            raise RuntimeError("boom")
    assert rec.closed
    with pytest.raises(LogError, match="closed"):
        rec.episode(*e)
    log = open_log(path)  # still a complete, indexed file with the finished episode
    assert log.end["status"] == "error: RuntimeError" and len(log.infos) == 1
    with pytest.raises(ValueError, match="kind"):
        with Recorder(tmp_path / "k.mcap", {}) as rec2:
            rec2.episode(EpisodeInfo("warmup", "s", "HRL", "l", "linear", 0, 0, 0, 0.0), e[1])


def test_run_id_encodes_what_seed_and_utc_time():
    import datetime as dt

    t = dt.datetime(2026, 1, 2, 3, 4, 5, tzinfo=dt.timezone.utc)
    assert make_run_id("paper quick/HRL", 42, t) == "paper-quick-HRL_s42_20260102T030405Z"


CHILD = textwrap.dedent("""
    import sys, numpy as np
    from f16rl.plants import make_plant
    from f16rl.recording import synthetic as syn
    from f16rl.recording.recorder import Recorder
    m = syn.demo_model(); ctx = syn.context(m, {"input_delay_steps": 1})
    plant = make_plant("linear", trim=m, input_delay_steps=1)
    rng = np.random.default_rng(0)
    rec = Recorder(sys.argv[1], {"run_id": "killed"})
    i = 0
    while True:
        kind = "evaluation" if i % 3 == 2 else "training"
        rec.episode(*syn.episode(plant, ctx, kind, 0, i * 300, syn.step_reference(300, rng, hold_steps=100),
                                 explore=0.1, rng=rng))
        print(i, flush=True)
        i += 1
""")


def test_sigkill_leaves_every_completed_episode_readable_and_recoverable(tmp_path):
    path = tmp_path / "run.mcap"
    proc = subprocess.Popen([sys.executable, "-c", CHILD, str(path)], stdout=subprocess.PIPE, text=True)
    try:
        reported = -1
        while reported < 7:
            line = proc.stdout.readline()
            assert line, "writer died before it was killed"
            reported = int(line)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    from f16rl.recording.reader import MCAP_ERRORS

    with open(path, "rb") as f:  # no summary or footer: the indexed reader refuses the file
        with pytest.raises(MCAP_ERRORS):
            make_reader(f).get_summary()
    with pytest.raises(LogError, match="truncated"):
        open_log(path)
    # the plain stream reader reads every completed episode (up to the truncated tail)
    infos = []
    with open(path, "rb") as f:
        try:
            for rec in StreamReader(f).records:
                if isinstance(rec, Message) and b'"kind"' in rec.data and b'"t_start_ns"' in rec.data:
                    infos.append(json.loads(rec.data))
        except Exception:  # the killed tail
            pass
    assert len(infos) >= reported + 1
    assert [i["episode"] for i in infos] == list(range(len(infos)))
    out, n = recover(path, tmp_path / "fixed.mcap")
    assert n == len(infos)
    summary, msgs, meta, _ = plain_records(out)
    assert summary is not None and meta[S.METADATA_RECOVERED]["episodes"] == str(n)
    assert sum(is_info(sc) for sc, _, _ in msgs) == n
    log = open_log(out)
    from f16rl.replay.episode import replay_episode

    for k in (0, n - 1):
        r = replay_episode(log, k)
        assert r.ok, r.mismatches


def _valid(tmp_path) -> Path:
    path = tmp_path / "ok.mcap"
    write_log(path, n_train=1, n_eval=1)
    return path


@pytest.mark.parametrize("case", ["missing", "empty", "truncated", "corrupt", "not_mcap", "text", "folder",
                                  "version", "not_f16rl"])
def test_bad_files_give_one_line_log_errors(tmp_path, case):
    good = _valid(tmp_path)
    data = good.read_bytes()
    bad = tmp_path / "bad.mcap"
    if case == "missing":
        bad = tmp_path / "nope.mcap"
    elif case == "empty":
        bad.write_bytes(b"")
    elif case == "truncated":
        bad.write_bytes(data[: len(data) // 2])
    elif case == "corrupt":
        b = bytearray(data)
        mid = len(b) // 3
        b[mid:mid + 64] = bytes(64)
        bad.write_bytes(bytes(b))
    elif case == "not_mcap":
        bad.write_bytes(os.urandom(4096))
    elif case == "text":
        bad.write_text("hello, this is not a log\n" * 20)
    elif case == "folder":
        bad = tmp_path / "empty_dir"
        bad.mkdir()
    elif case in ("version", "not_f16rl"):
        from mcap.writer import Writer

        with open(bad, "wb") as f:
            w = Writer(f)
            w.start()
            if case == "version":
                w.add_metadata(S.METADATA_RUN, {"format_version": "99.0", "run_id": "future"})
            w.finish()
    with pytest.raises(LogError) as exc:
        open_log(bad)
    msg = str(exc.value)
    assert "\n" not in msg and len(msg) < 300
    if case == "version":
        assert "99.0" in msg
    if case == "truncated":
        assert "recover" in msg


def test_recover_refuses_to_overwrite_its_input(tmp_path):
    good = _valid(tmp_path)
    with pytest.raises(LogError):
        recover(good, good)


def test_for_run_names_the_folder_by_run_id_and_digests_the_trim_file(tmp_path):
    trim = tmp_path / "trim.json"
    trim.write_text('{"a": 1}')
    with Recorder.for_run("paper quick", 3, {"trim_path": trim}, root=tmp_path / "logs") as rec:
        pass
    (path,) = (tmp_path / "logs").glob("*/run.mcap")
    assert path.parent.name == rec.run_id and rec.run_id.startswith("paper-quick_s3_")
    log = open_log(path)
    import hashlib

    assert log.run["trim_digest"] == "sha256:" + hashlib.sha256(trim.read_bytes()).hexdigest()
    assert log.run["seed"] == "3" and log.infos == []


def test_bulk_series_rows_equal_the_writers_own_messages(tmp_path):
    plant = _plant()
    e = syn.episode(plant, CTX, "validation", 0, 0, syn.step_reference(300, np.random.default_rng(4)))
    rows = {}
    for ref in (False, True):  # the reference goes through mcap's own Writer, message by message
        path = tmp_path / f"c{ref}.mcap"
        with Recorder(path, {}, reference_writer=ref, log_time_origin_ns=ORIGIN) as rec:
            rec.episode(*e)
        summary, msgs, _, _ = plain_records(path)
        rows[ref] = [(c.topic, m.log_time, m.publish_time, m.data) for _, c, m in msgs]
        series = [r for r in rows[ref] if r[0].endswith("/series")]
        assert summary.statistics.message_count == len(msgs) and len(series) == 300
        series_channel = [c.id for _, c, _ in msgs if c.topic.endswith("/series")][0]
        assert summary.statistics.channel_message_counts[series_channel] == 300
    assert rows[False] == rows[True]


@pytest.mark.parametrize("task,strategy,cap,bulk", [("q_delta_e", "hrl", 24000, True),
                                                    ("q_delta_e", "hrl", 24000, False),
                                                    ("gamma_q", "hrl_options", 5000, True),
                                                    ("flat", "frl97711", 12000, True)])
def test_trainer_episodes_are_all_logged_and_replay_bitwise(tmp_path, task, strategy, cap, bulk):
    from f16rl.learning.config import default_config
    from f16rl.learning.problem import build_problem
    from f16rl.learning.trainer import train
    from f16rl.model.trimfile import load_trim
    from f16rl.replay.training_log import TrainingLog
    from f16rl.replay.episode import check_policy, replay_episode

    cfg = default_config()
    model = load_trim().linear_model
    lower = None
    if task == "gamma_q":  # a frozen bottom layer: the stand-in proportional table of the controller module
        p0 = build_problem(cfg, "q_delta_e", "hrl", model)
        lower = {"q_delta_e": np.abs(p0.act_vals[None, :] + 0.8 * np.linspace(-10, 10, p0.n_states)[:, None]).argmin(1)}
    path = tmp_path / "train.mcap"
    with Recorder(path, {"run_id": "train-test"}) as rec:
        tl = TrainingLog(rec, task=task, strategy=strategy, config=cfg, seed=2, model=model, lower_policies=lower)
        kw = dict(on_episodes=tl.on_episodes, evaluation_tables=True) if bulk else dict(on_episode=tl.on_episode)
        res = train(task, strategy, cfg, seed=2, model=model, lower_policies=lower, max_samples=cap,
                    on_evaluation=tl.on_evaluation, **kw)
        evals = tl.finish(res)
    log = open_log(path)
    with open(path, "rb") as f:  # the plain reader sees every episode too
        plain = sum(1 for sc, _, _ in make_reader(f).iter_messages(log_time_order=False) if is_info(sc))
    assert plain == len(log.infos)
    kinds = [i["kind"] for i in log.infos]
    assert kinds.count("training") == res.episodes and kinds.count("evaluation") == 4
    assert sum(i["length"] for i in log.infos if i["kind"] == "training") == res.steps
    assert [i["samples"] for i in log.infos if i["kind"] == "training"][-1] == res.samples
    assert len([e for e in log.events if e["kind"] == "evaluation"]) == len(res.curve)
    best = log.attachment(f"{tl.stage}/best_policy.npz").arrays()
    assert np.array_equal(best["q"], res.best_q)
    for n in range(len(log.infos)):
        r = replay_episode(log, n)
        assert r.ok and r.checks["termination"], (n, r.mismatches)
    for n in evals.values():
        r = replay_episode(log, n)
        assert r.checks["return"] and {k for k in r.checks if k.startswith("series.")} == \
            {f"series.{c}" for c in log.episode(n).series} and len(log.episode(n).series) >= 14
        assert check_policy(log, r) == r.u.shape[0]
    if bulk:  # the greedy policy (and the small Q-table) of every evaluation point, in stacks
        ev = [e for e in log.events if e["kind"] == "evaluation"]
        pols, qs = [], []
        for name in dict.fromkeys(e["tables"] for e in ev):
            arr = log.attachment(name).arrays()
            pols.extend(arr["policy"])
            qs.extend(arr.get("q", []))
        assert len(pols) == len(res.curve) and np.array_equal(pols[-1], res.final_policy)
        assert [int(e["tables_index"]) for e in ev] == list(range(len(ev)))  # fewer than 64: one stack
        if task != "flat":
            assert len(qs) == len(res.curve) and np.array_equal(qs[-1], res.final_q)


def test_compact_episode_writes_what_episode_writes(tmp_path):
    rng = np.random.default_rng(9)
    acts = rng.integers(0, 25, (3, 700)).astype(np.uint8)
    amps, starts = rng.uniform(-50, 50, 3), np.array([0, 300, 600], np.uint32)
    payload = {}
    for how in ("episode", "compact"):
        with Recorder(tmp_path / f"{how}.mcap", {"run_id": "same"}, log_time_origin_ns=ORIGIN) as rec:
            if how == "episode":
                info = EpisodeInfo("training", "st", "HRL", "h_gamma", "linear", 4, 7000, 700, -12.5,
                                   extra={"stage_episode": 3})
                rec.episode(info, ReplayRecord(CTX, np.zeros(9), acts, reference_runs=(amps, starts, 701)))
            else:
                rec.compact_episode(CTX, ("training", "st", "HRL", "h_gamma", "linear", 4), 7000, -12.5, "NONE",
                                    '{"stage_episode":3}', acts, amps, starts, 701)
        _, msgs, _, _ = plain_records(tmp_path / f"{how}.mcap")
        payload[how] = [(c.topic, m.log_time, m.data) for _, c, m in msgs]
    assert payload["episode"] == payload["compact"]


def test_kernel_envelope_agrees_with_the_linear_plants_termination():
    """The training kernels end episodes as LinearPlant does: same reason on states around every limit."""
    from f16rl.learning import kernels as K
    from f16rl.learning.problem import plant_par
    from f16rl.model.trimfile import load_trim
    from f16rl.plants.base import Limits
    from f16rl.plants.linear import termination_of

    model, lim = load_trim().linear_model, Limits()
    pp = plant_par(model, lim)
    rng = np.random.default_rng(3)
    x = rng.normal(0.0, 1.0, (20000, 9)) * np.array([50, 5, 30, 10, 20, 30, 40, 1000, 5])
    x[::7, 3] = lim.alpha_max_deg - model.alpha_trim_deg + rng.normal(0, 1e-9, x[::7].shape[0])
    x[1::7, 6] = ((lim.nz_max_g - 1.0) * 9.80665 / (model.V_trim_mps * np.pi / 180)
                  + rng.normal(0, 1e-6, x[1::7].shape[0]))
    x[2::7, 2] = lim.v_min_mps - model.V_trim_mps + rng.normal(0, 1e-9, x[2::7].shape[0])
    x[3::97, 4] = np.nan
    codes = [K._envelope_call(row, pp) for row in x]
    assert codes == [int(termination_of(row, model, lim)) for row in x]
    assert len(set(codes)) >= 4  # several reasons were exercised


def _as_format_1(src: Path, dst: Path) -> None:
    """Rewrite a log as format 1.1 wrote it: row-wise v1 replay batches, v1 channel encoding."""
    from mcap.records import Attachment, Channel, Metadata, Schema
    from mcap.writer import Writer

    from f16rl.recording.records import ReplayBatch, encode_batch, encode_episode

    log = open_log(src)
    chans = {}
    with open(src, "rb") as f, open(dst, "wb") as g:
        w = Writer(g)
        w.start()
        for rec in StreamReader(f).records:
            if isinstance(rec, Schema):
                w.register_schema(rec.name, rec.encoding.replace("v2", "v1"), rec.data)
            elif isinstance(rec, Channel):
                chans[rec.id] = rec.topic
                w.register_channel(rec.topic, rec.message_encoding.replace("v2", "v1"), rec.schema_id)
            elif isinstance(rec, Message):
                data = rec.data
                if chans[rec.channel_id] == S.TOPIC_REPLAY:
                    b = ReplayBatch(data, 2)
                    parts = []
                    for i in range(len(b)):
                        d = b.decode(i)
                        ctx = log.contexts[d.context_id]
                        parts.append(encode_episode(d.episode, d.context_id, ReplayRecord(ctx, d.x0, d.actions,
                                                    reference=d.reference)))
                    data = encode_batch(parts)
                w.add_message(rec.channel_id, rec.log_time, data, rec.publish_time)
            elif isinstance(rec, Metadata):
                meta = dict(rec.metadata)
                if rec.name == S.METADATA_RUN:
                    meta["format_version"] = "1.1"
                w.add_metadata(rec.name, meta)
            elif isinstance(rec, Attachment):
                w.add_attachment(rec.create_time, rec.log_time, rec.name, rec.media_type, rec.data)
        w.finish()


FIXTURE_2_1 = Path(__file__).parent / "data" / "format-2.1.mcap"


def test_format_1_logs_still_read_replay_and_recover(tmp_path, recorder_blas):
    from conftest import assert_replays
    from f16rl.replay.episode import replay_episode

    old = tmp_path / "v1.mcap"
    _as_format_1(FIXTURE_2_1, old)  # format 2.1's layout, with row-wise v1 replay batches
    with open(old, "rb") as f:
        assert {c.message_encoding for _, c, _ in make_reader(f).iter_messages() if c.topic == S.TOPIC_REPLAY} \
            == {"f16rl-replay-v1"}
    log = open_log(old)
    ref = open_log(FIXTURE_2_1)
    assert log.run["format_version"] == "1.1" and len(log.infos) == len(ref.infos) == 4
    for n in range(len(ref.infos)):
        ep = log.episode(n)
        np.testing.assert_array_equal(ep.replay.actions, ref.episode(n).replay.actions)
        assert_replays(replay_episode(log, n), log, recorder_blas)
    out, n = recover(old, tmp_path / "v1.recovered.mcap")
    assert n == len(ref.infos) and len(open_log(out).infos) == n


def test_replay_batch_subset_keeps_the_chosen_episodes_bit_for_bit():
    from f16rl.recording.records import ReplayBatch, encode_parts, episode_parts

    rng = np.random.default_rng(4)
    recs = []
    for i, n in enumerate((5, 0, 17, 9)):
        ref = rng.normal(size=n + 1)
        recs.append(ReplayRecord(CTX, rng.normal(size=9), rng.integers(0, 25, (3, n)).astype(np.uint8),
                                 reference=ref, rng={"seed": i}))
    data = encode_parts([episode_parts(10 + i, 0, r) for i, r in enumerate(recs)])
    b = ReplayBatch(data, 2)
    assert b.episodes.tolist() == [10, 11, 12, 13]
    sub = ReplayBatch(b.subset(np.array([True, False, True, True])), 2)
    assert sub.episodes.tolist() == [10, 12, 13]
    for j, i in enumerate((0, 2, 3)):
        d = sub.decode(j)
        assert d.x0.tobytes() == recs[i].x0.tobytes() and d.reference.tobytes() == recs[i].reference.tobytes()
        np.testing.assert_array_equal(d.actions, recs[i].actions)
        assert d.extra == {"rng": {"seed": i}}
    assert b.subset(np.zeros(4, bool)) is None
    with pytest.raises(LogError, match="corrupt replay"):
        ReplayBatch(data[:-1], 2)


def test_bulk_episodes_write_what_episode_writes(tmp_path):
    """A trainer batch of unequal episodes through TrainingLog.on_episodes: the same infos and
    replay records as one Recorder.episode per episode."""
    from f16rl.learning.learner import EpisodeBatch

    rng = np.random.default_rng(5)
    steps = np.array([700, 350, 700])
    acts = rng.integers(0, 25, (3, 3, 700)).astype(np.uint8)  # levels bottom first
    amps = rng.uniform(-50, 50, (3, 8))
    batch = EpisodeBatch(4, 2, 100, steps, np.array([0, 1, 0]), np.array([700, 350, 700]),
                         np.array([800, 1150, 1850]), np.array([-1.5, np.nan, -2.25]), amps, acts)
    from f16rl.replay.training_log import TrainingLog

    got = {}
    for how in ("bulk", "episode"):
        with Recorder(tmp_path / f"{how}.mcap", {"run_id": "same"}, log_time_origin_ns=ORIGIN) as rec:
            tl = TrainingLog.__new__(TrainingLog)
            tl.rec, tl.context, tl._key = rec, CTX, ("training", "st", "HRL", "h_gamma", "linear", 2)
            tl._starts = np.arange(9, dtype=np.uint32) * np.uint32(100)
            tl._tiles, tl.recorder_episodes, tl.episodes, tl._batch = {}, [], 0, None
            if how == "bulk":
                tl.on_episodes(batch)
                tl.on_episodes(EpisodeBatch(7, 2, 100, steps[:2] * 0 + 700, np.zeros(2, np.int64), steps[:2] * 0 + 700,
                                            np.array([2550, 3250]), np.array([-3.0, -4.0]), amps[:2], acts[:2]))
            else:
                for i, (n, term, ret, smp, total) in enumerate([(700, 0, -1.5, 700, 800), (350, 1, np.nan, 350, 1150),
                                                                 (700, 0, -2.25, 700, 1850), (700, 0, -3.0, 700, 2550),
                                                                 (700, 0, -4.0, 700, 3250)]):
                    b = i if i < 3 else i - 3
                    info = EpisodeInfo("training", "st", "HRL", "h_gamma", "linear", 2, total, n, ret,
                                       termination=("NONE", "ALPHA_LIMIT")[term],
                                       extra={"stage_episode": 4 + i, "episode_samples": smp})
                    seg = n // 100 + 1
                    rec.episode(info, ReplayRecord(CTX, np.zeros(9), np.ascontiguousarray(acts[b, ::-1, :n]),
                                                   reference_runs=(amps[b, :seg], tl._starts[:seg], n + 1)))
        log = open_log(tmp_path / f"{how}.mcap")
        _, msgs, _, _ = plain_records(tmp_path / f"{how}.mcap")
        got[how] = ([json.loads(m.data) for sc, _, m in msgs if is_info(sc)],
                    [(log.episode(n).replay.actions.tobytes(), log.episode(n).replay.reference.tobytes())
                     for n in range(len(log.infos))])
        if how == "bulk":
            assert sum(c.topic == S.TOPIC_REPLAY for _, c, _ in msgs) == 2  # one message per batch
    assert len(got["bulk"][0]) == 5 and got["bulk"] == got["episode"]
    assert "return" not in got["bulk"][0][1]  # NaN went in: left out (the schema types it as a number)


def test_runs_started_in_the_same_second_never_share_a_folder(tmp_path):
    from f16rl.recording import new_run_dir

    ids = [new_run_dir("same", 0, tmp_path)[0] for _ in range(3)]
    assert len(set(ids)) == 3 and all((tmp_path / i).is_dir() for i in ids)
    recs = [Recorder.for_run("same", 0, {}, root=tmp_path) for _ in range(2)]
    for r in recs:
        r.close()
    assert recs[0].path != recs[1].path and all(r.path.exists() for r in recs)


@pytest.mark.parametrize("k,nan", [(20, False), (24, True)])
def test_large_bulk_batches_write_what_episode_writes(tmp_path, k, nan):
    """A batch of many unequal episodes (an options stage's kernel call), packed together
    (recorder._bulk_parts), against one Recorder.episode per episode: same infos, replay
    records, log times and message order."""
    from f16rl.learning.learner import EpisodeBatch
    from f16rl.replay.training_log import TrainingLog

    rng = np.random.default_rng(k)
    steps = rng.integers(1, 700, k)
    steps[3] = 1
    acts = rng.integers(0, 25, (k, 3, 700)).astype(np.uint8)
    amps = rng.uniform(-50, 50, (k, 8))
    rets = rng.normal(-100, 10, k)
    if nan:
        rets[[0, 5]] = np.nan
    term = rng.integers(0, 2, k)
    samples = rng.integers(1, 700, k)
    total = np.cumsum(samples) + 1000
    batch = EpisodeBatch(9, 2, 100, steps, term, samples, total, rets, amps, acts)
    got = {}
    for how in ("bulk", "episode"):
        path = tmp_path / f"{how}.mcap"
        with Recorder(path, {"run_id": "same"}, log_time_origin_ns=ORIGIN) as rec:
            tl = TrainingLog.__new__(TrainingLog)
            tl.rec, tl.context, tl._key = rec, CTX, ("training", "st", "HRL+options", "gamma_q", "linear", 2)
            tl._starts = np.arange(9, dtype=np.uint32) * np.uint32(100)
            tl._tiles, tl.recorder_episodes, tl.episodes, tl._batch = {}, [], 0, None
            if how == "bulk":
                tl.on_episodes(batch)
            else:
                with rec.batch():
                    for i in range(k):
                        n = int(steps[i])
                        info = EpisodeInfo("training", "st", "HRL+options", "gamma_q", "linear", 2, int(total[i]), n,
                                           float(rets[i]), termination=("NONE", "ALPHA_LIMIT")[term[i]],
                                           extra={"stage_episode": 9 + i, "episode_samples": int(samples[i])})
                        seg = n // 100 + 1
                        rec.episode(info, ReplayRecord(CTX, np.zeros(9), np.ascontiguousarray(acts[i, ::-1, :n]),
                                                       reference_runs=(amps[i, :seg], tl._starts[:seg], n + 1)))
        _, msgs, _, _ = plain_records(path)
        with open(path, "rb") as f:
            order = [(r.channel_id, r.log_time) for r in StreamReader(f).records if isinstance(r, Message)]
        log = open_log(path)
        got[how] = ([(json.loads(m.data), m.log_time) for sc, _, m in msgs if is_info(sc)], order,
                    [(log.episode(n).replay.actions.tobytes(), log.episode(n).replay.reference.tobytes())
                     for n in range(k)])
    assert len(got["bulk"][0]) == k and got["bulk"] == got["episode"]
    assert ("return" in got["bulk"][0][0][0]) is not nan
