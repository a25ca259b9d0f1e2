"""Adversarial cases of `f16rl logs info|recover`, `f16rl paper --no-log` and `f16rl adapt --list`:

- recover says what a killed log lost at its tail, from the log's own records (the unfinished
  chunk's readable start, an event's episode count), not only the damaged records it skipped;
- logs info reads an indexed log by its summary section and index (never message by message),
  and says so when a file has none and is read whole;
- paper --no-log writes no MCAP log (tables, figures, report as always) and resumes;
- adapt --list --scenarios / --costs on an empty, a deeply nested or a broken file: one line, exit 2.
"""

from __future__ import annotations

import io
import json
import shutil
import signal
import struct
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from mcap.data_stream import ReadDataStream
from mcap.records import Chunk, Message
from mcap.stream_reader import breakup_chunk

import f16rl.cli as cli
from f16rl.errors import LogError
from f16rl.plants import make_plant
from f16rl.recording import Recorder, info, open_log, reader, recover
from f16rl.recording import synthetic as syn

MODEL = syn.demo_model()
FIXTURE_2_1 = Path(__file__).parent / "data" / "format-2.1.mcap"


@pytest.fixture
def commands(monkeypatch):
    """The CLI with only the sub-commands a test names (others may be mid-work)."""
    def use(*names):
        monkeypatch.setattr(cli, "COMMANDS", {n: f"f16rl.cli.{n}" for n in names})
    return use


def run(capsys, *argv):
    status = cli.main([str(a) for a in argv])
    out = capsys.readouterr()
    return status, out.out, out.err


def one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def _episode(plant, ctx, rng, kind, i, steps=300, stage="demo/h_gamma"):
    return syn.episode(plant, ctx, kind, 0, i * steps, syn.step_reference(steps, rng, hold_steps=100),
                       explore=0.0 if kind == "evaluation" else 0.2, rng=rng, stage=stage)


def write_log(path: Path, n_single: int, batch: int = 0, batch_steps: int = 1500, event_after: bool = False,
              attach: bool = True) -> Path:
    """``n_single`` episodes of one chunk each (every third an evaluation with its series, the
    others training), then ``batch`` evaluation episodes of ``batch_steps`` steps flushed as one
    chunk, then (``event_after``) an event in a chunk of its own, an attachment, the close."""
    ctx = syn.context(MODEL, {"input_delay_steps": 0})
    plant = make_plant("linear", trim=MODEL, input_delay_steps=0)
    rng = np.random.default_rng(11)
    with Recorder(path, {"run_id": "adversarial"}) as rec:
        for i in range(n_single):
            kind = "evaluation" if i % 3 == 2 else "training"
            rec.episode(*_episode(plant, ctx, rng, kind, i, stage="demo/a" if i < 3 else "demo/b"))
        if batch:
            with rec.batch():
                for i in range(batch):
                    rec.episode(*_episode(plant, ctx, rng, "evaluation", n_single + i, batch_steps, "demo/c"))
        if event_after:
            rec.event("stage_done", {"stage": "demo/c"})
        if attach:
            rec.attach("policy/demo.npz", syn.policy_arrays())
    return path


def chunks(path: Path) -> list[tuple[int, int, list[int]]]:
    """(offset, record length, episode numbers of its episode infos) of every chunk, in file order."""
    data = path.read_bytes()
    out, pos = [], 8
    while pos + 9 <= len(data):
        op, ln = struct.unpack_from("<BQ", data, pos)
        if op == 0x06:
            chunk = Chunk.read(ReadDataStream(io.BytesIO(data[pos + 9:pos + 9 + ln])))
            eps = [json.loads(r.data)["episode"] for r in breakup_chunk(chunk)
                   if isinstance(r, Message) and b'"t_start_ns"' in r.data]
            out.append((pos, ln, eps))
        if op == 0x02:  # footer
            break
        pos += 9 + ln
    return out


def after_last_chunk(path: Path) -> int:
    """Where a writer killed right after its last chunk (and its message indexes) stops."""
    data = path.read_bytes()
    pos, end = 8, None
    while pos + 9 <= len(data):
        op, ln = struct.unpack_from("<BQ", data, pos)
        if op == 0x06:
            end = None
        elif op != 0x07 and end is None:
            end = pos
        if op == 0x0F:
            break
        pos += 9 + ln
    return end


def data_end(path: Path) -> int:
    """The offset of the DataEnd record: where a writer killed before closing stops."""
    data = path.read_bytes()
    pos = 8
    while pos + 9 <= len(data):
        op, ln = struct.unpack_from("<BQ", data, pos)
        if op == 0x0F:
            return pos
        pos += 9 + ln
    raise AssertionError("no DataEnd")


# ---- (a) recover names the lost tail ----------------------------------------------------------

def test_recover_names_the_tail_episodes_of_a_log_killed_mid_chunk(tmp_path, capsys, commands):
    """A killed writer leaves its last chunk cut short: recover said only how many episodes it
    kept; it names the ones lost, read from the unfinished chunk's replay record (written first)."""
    commands("logs")
    full = write_log(tmp_path / "full.mcap", 4, batch=2)
    off, ln, eps = [c for c in chunks(full) if c[2]][-1]
    assert eps == [4, 5]  # the batch: one chunk
    killed = tmp_path / "killed.mcap"
    killed.write_bytes(full.read_bytes()[: off + 9 + int(ln * 0.9)])
    res = recover(killed, tmp_path / "fixed.mcap")
    assert [i["episode"] for i in open_log(res.path).infos] == [0, 1, 2, 3]
    assert res.tail == [4, 5]
    text = res.describe()
    assert "lost the tail: episodes 4..5 (the log ends mid-record: a Chunk record cut short" in text, text
    status, out, err = run(capsys, "logs", "recover", killed, "-o", tmp_path / "fixed2.mcap")
    assert status == 0 and "lost the tail: episodes 4..5" in out, err
    status, out, _ = run(capsys, "logs", "info", tmp_path / "fixed2.mcap", "--json")
    assert status == 0 and "episodes 4..5" in json.loads(out)["recovered"]["lost_tail"]
    status, out, _ = run(capsys, "logs", "info", tmp_path / "fixed2.mcap")
    assert "lost the tail: episodes 4..5" in out


def test_recover_names_the_episodes_of_a_damaged_last_chunk_by_the_event_after_it(tmp_path):
    """The reported case: "skipped 1 damaged record(s)" and nothing about the episodes, because
    they came after the last kept one. An event that survived counts the episodes before it."""
    full = write_log(tmp_path / "full.mcap", 6, event_after=True, attach=False)
    off, ln, eps = [c for c in chunks(full) if c[2]][-1]
    assert eps == [5]
    b = bytearray(full.read_bytes()[: after_last_chunk(full)])  # killed before it closed
    b[off + 9 + ln // 2] ^= 0xFF  # and its last episode chunk damaged
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(b))
    res = recover(bad, tmp_path / "fixed.mcap")
    text = res.describe()
    assert "skipped 1 damaged record(s)" in text
    assert res.tail == [5]
    assert "lost the tail: episode 5 (an event that survived counts 6 episodes before it)" in text, text


def test_a_tail_that_is_no_record_is_the_lost_tail_not_a_skipped_record(tmp_path):
    """Bytes that are no record at the end (a zero-filled tail): said as the tail lost, where
    recover said "skipped 1 damaged record(s)" and nothing about what was lost."""
    full = write_log(tmp_path / "full.mcap", 6, attach=False)
    off, ln, _ = [c for c in chunks(full) if c[2]][-1]
    b = bytearray(full.read_bytes()[: off + 9 + ln // 2])
    b[off:] = bytes(len(b) - off)
    bad = tmp_path / "zeros.mcap"
    bad.write_bytes(bytes(b))
    res = recover(bad, tmp_path / "fixed.mcap")
    text = res.describe()
    assert res.episodes == 5 and "skipped" not in text, text
    assert f"lost the tail: episodes not numbered by any surviving record, if any (its last {len(b) - off} bytes, " \
           f"from byte {off}, are no readable record)" in text, text


def test_a_log_cut_in_its_index_or_summary_lost_nothing(tmp_path):
    full = write_log(tmp_path / "full.mcap", 5)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(full.read_bytes()[:-300])  # inside the summary section
    res = recover(cut, tmp_path / "fixed.mcap")
    assert res.episodes == 5 and res.tail == [] and "lost" not in res.describe()


def test_an_interrupted_log_reads_interrupted_in_logs_info(tmp_path, capsys, commands):
    commands("logs")
    path = tmp_path / "run.mcap"
    ctx = syn.context(MODEL, {"input_delay_steps": 0})
    plant = make_plant("linear", trim=MODEL, input_delay_steps=0)
    with pytest.raises(KeyboardInterrupt):
        with Recorder(path, {"run_id": "stopped"}) as rec:
            rec.episode(*_episode(plant, ctx, np.random.default_rng(1), "training", 0))
            raise KeyboardInterrupt
    status, out, _ = run(capsys, "logs", "info", path, "--json")
    assert status == 0 and json.loads(out)["status"] == "interrupted"


def test_a_validate_run_whose_ctrl_c_a_finalizer_swallowed_is_not_logged_complete(tiny_paper_run, tmp_path, capsys,
                                                                                 monkeypatch, commands):
    commands("validate", "logs")
    from f16rl import interrupts
    from f16rl.experiments.envelope import study as E

    fly_pair = E.fly_pair

    def swallowed(*args, **kwargs):  # what Python leaves when tqdm.__del__ swallowed the KeyboardInterrupt
        interrupts.request(signal.SIGINT)
        return fly_pair(*args, **kwargs)

    monkeypatch.setattr(E, "fly_pair", swallowed)
    out = tmp_path / "out"
    status = cli.main(["validate", "--from", str(tiny_paper_run.run_dir), "--controllers", "classical",
                       "--altitudes-ft", "10000,15000", "--speeds-fps", "500", "--scales", "none", "--tasks", "3",
                       "--out", str(out), "--no-progress"])
    assert status == 130
    capsys.readouterr()
    (log,) = out.glob("*/run.mcap")
    status, doc, _ = run(capsys, "logs", "info", log, "--json")
    assert json.loads(doc)["status"] == "interrupted"


# ---- (b) logs info by the summary and index ----------------------------------------------------

def _full_read(monkeypatch, path) -> dict:
    """info.summary as it was: every record read (the summary reader made to find no summary)."""
    with monkeypatch.context() as m:
        def none(_path):
            raise reader.NoSummary("test")
        m.setattr(info, "read_summary", none)
        return info.summary(path)


def _forbid_full_reads(monkeypatch):
    def refuse(*_a, **_k):
        raise AssertionError("logs info read the file record by record")
    for name in ("open_log", "iter_records", "_salvage", "StreamReader", "breakup_chunk"):
        monkeypatch.setattr(reader, name, refuse)
    monkeypatch.setattr(info, "open_log", refuse)


def test_logs_info_reads_the_summary_and_index_not_every_message(tmp_path, capsys, monkeypatch, commands):
    commands("logs")
    path = write_log(tmp_path / "logs" / "r" / "run.mcap", 7, batch=2, batch_steps=400, event_after=True)
    expected = _full_read(monkeypatch, path)
    assert expected["read"].startswith("every record")
    _forbid_full_reads(monkeypatch)
    status, out, err = run(capsys, "logs", "info", path, "--json")
    assert status == 0 and err == "", err
    doc = json.loads(out)
    assert doc["read"] == "summary and index"
    assert {k: v for k, v in doc.items() if k != "read"} == \
        json.loads(json.dumps({k: v for k, v in expected.items() if k != "read"}))
    assert doc["episodes"] == 9 and doc["events"] == {"stage_done": 1}
    assert [s["stage"] for s in doc["stages"]] == ["demo/a", "demo/b", "demo/c"]
    assert doc["attachments"][0]["name"] == "policy/demo.npz" and doc["attachments"][0]["bytes"] > 0
    status, out, _ = run(capsys, "logs", "info", path.parent)  # the folder, as text: no "read" line
    assert status == 0 and "episodes   9 in 3 stage(s)" in out and "\nread " not in out


def test_logs_info_by_the_index_equals_the_full_read_on_a_recovered_log(tmp_path, monkeypatch):
    full = write_log(tmp_path / "full.mcap", 8)
    killed = tmp_path / "killed.mcap"
    killed.write_bytes(full.read_bytes()[: data_end(full)])
    fixed, n = recover(killed, tmp_path / "fixed.mcap")  # written by mcap's own Writer
    expected = _full_read(monkeypatch, fixed)
    got = info.summary(fixed)
    assert got["read"] == "summary and index" and got["episodes"] == n == 8
    assert {k: v for k, v in got.items() if k != "read"} == {k: v for k, v in expected.items() if k != "read"}


def test_logs_info_holds_one_chunk_not_the_series_in_memory(tmp_path, monkeypatch):
    """The read of a log of many series rows peaks at a small part of what a full read holds."""
    path = tmp_path / "big.mcap"
    ctx = syn.context(MODEL, {"input_delay_steps": 0})
    plant = make_plant("linear", trim=MODEL, input_delay_steps=0)
    rng = np.random.default_rng(3)
    with Recorder(path, {"run_id": "big"}) as rec:
        for i in range(24):
            rec.episode(*_episode(plant, ctx, rng, "evaluation", i, 2000))
    peaks = []
    for read in (lambda: reader.read_summary(path), lambda: open_log(path)):
        tracemalloc.start()
        read()
        peaks.append(tracemalloc.get_traced_memory()[1])
        tracemalloc.stop()
    assert peaks[0] < 0.2 * peaks[1], peaks
    s = reader.read_summary(path)
    rows = sum(i["length"] for i in open_log(path).infos)
    assert s.episodes == 24 and sum(n for t, n in s.message_counts.items() if t.endswith("/series")) == rows > 24_000


def test_a_log_without_message_indexes_is_read_whole_and_info_says_so(tmp_path, capsys, commands):
    commands("logs")
    old = tmp_path / "run.mcap"
    shutil.copy(FIXTURE_2_1, old)
    with pytest.raises(reader.NoSummary, match="no message indexes"):
        reader.read_summary(old)
    status, out, _ = run(capsys, "logs", "info", old)
    assert status == 0 and "read       every record (its chunks have no message indexes" in out
    status, out, _ = run(capsys, "logs", "info", old, "--json")
    assert json.loads(out)["read"].startswith("every record") and json.loads(out)["episodes"] == 4


@pytest.mark.parametrize("where", ["summary", "chunk"])
def test_a_damaged_summary_or_chunk_info_reads_is_one_line_corrupt(tmp_path, capsys, commands, where):
    commands("logs")
    path = write_log(tmp_path / "run.mcap", 5)
    b = bytearray(path.read_bytes())
    if where == "summary":
        at = data_end(path) + 40  # a record of the summary section: its CRC no longer checks
    else:
        off, ln, _ = [c for c in chunks(path) if c[2]][2]
        at = off + 9 + ln // 2
    b[at] ^= 0xFF
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(b))
    with pytest.raises(LogError):
        reader.read_summary(bad)
    status, out, err = run(capsys, "logs", "info", bad)
    line = one_line(err)
    assert status == 2 and out == "" and "corrupt" in line and "f16rl logs recover" in line


def test_a_killed_log_info_is_one_line_naming_recover(tmp_path, capsys, commands):
    commands("logs")
    full = write_log(tmp_path / "full.mcap", 5)
    killed = tmp_path / "killed.mcap"
    killed.write_bytes(full.read_bytes()[: data_end(full)])
    with pytest.raises(reader.NoSummary):
        reader.read_summary(killed)
    status, out, err = run(capsys, "logs", "info", killed)
    assert status == 2 and out == "" and "truncated" in one_line(err) and "logs recover" in err


# ---- (c) paper --no-log -------------------------------------------------------------------------

TINY_SETTINGS = """\
runs_per_layer = 1
strategies = ["hrl"]
validation_plants = ["linear"]
validation_tasks = [3]
heldout_tasks = [7]

[max_samples]
hrl = 12_000
"""


@pytest.fixture
def tiny_settings(tmp_path) -> Path:
    path = tmp_path / "tiny.toml"
    path.write_text(TINY_SETTINGS)
    return path


def test_paper_no_log_writes_no_mcap_and_resumes_without_one(tmp_path, capsys, commands, tiny_settings):
    commands("paper")
    out = tmp_path / "runs"
    status, doc, err = run(capsys, "paper", "--settings", tiny_settings, "--out", out, "--no-log", "--no-progress",
                           "--json")
    assert status == 0, err
    doc = json.loads(doc)
    (run_dir,) = [p for p in out.iterdir() if p.is_dir()]
    assert doc["files"]["logs"] == [] and not list(out.rglob("*.mcap"))
    report = (run_dir / "report.md").read_text()
    assert ".mcap" not in report and "run.mcap" not in report
    assert "wrote no MCAP log (`f16rl paper --no-log`)" in report and "MCAP log(s): ." not in report
    assert (run_dir / "table7.csv").is_file() and list(run_dir.glob("*.png"))
    # stopped before its validation stage and report: --resume finishes it, still without a log
    (run_dir / "report.md").unlink()
    validation = list((run_dir / "stages").glob("validation*"))
    assert validation
    for p in validation:
        p.unlink()
    status, printed, err = run(capsys, "paper", "--out", out, "--resume", run_dir.name, "--no-log", "--no-progress")
    assert status == 0, err
    assert printed.strip() == str(run_dir / "report.md") and (run_dir / "report.md").is_file()
    assert "validation/linear:" in err and "finished earlier" in err
    assert not list(out.rglob("*.mcap"))


@pytest.mark.parametrize("flags", [["--seeds", "2"], ["--parallel", "stages"]])
def test_paper_no_log_with_dask_tasks_is_one_line_exit_2_and_writes_nothing(tmp_path, capsys, commands,
                                                                         tiny_settings, flags):
    commands("paper")
    out = tmp_path / "runs"
    status, printed, err = run(capsys, "paper", "--settings", tiny_settings, "--out", out, "--no-log", *flags)
    assert status == 2 and printed == "" and "--no-log" in one_line(err)
    assert not out.exists()


# ---- (d) adapt --list --scenarios / --costs --------------------------------------------------

@pytest.mark.parametrize("content", ["", "# no scenario here\n", "scenario = []\n"])
def test_adapt_list_of_a_file_without_scenarios_is_one_line_exit_2(tmp_path, capsys, commands, content):
    commands("adapt")
    path = tmp_path / "scenarios.toml"
    path.write_text(content)
    status, out, err = run(capsys, "adapt", "--list", "--scenarios", path)
    assert status == 2 and out == "" and "holds no scenario" in one_line(err) and str(path) in err
    status, out, err = run(capsys, "adapt", "--list", "--scenarios", path, "--json")
    assert status == 2 and out == "" and "holds no scenario" in one_line(err)


@pytest.mark.parametrize("content", [
    "a = " + "[" * 100_000 + "]" * 100_000 + "\n",
    "scenario = " + "[" * 100_000 + "]" * 100_000 + "\n",
    "a = " + "{b = " * 20_000 + "1" + "}" * 20_000 + "\n",
    "[" + ".".join(["t"] * 50_000) + "]\nx = 1\n",
    "[[scenario]]\nname = \"x\"\nchanges = " + "[" * 5_000 + "]" * 5_000 + "\n",
])
def test_adapt_deeply_nested_scenarios_file_is_one_line_exit_2(tmp_path, capsys, commands, content):
    commands("adapt")
    path = tmp_path / "deep.toml"
    path.write_text(content)
    for argv in (["--list"], ["--from", tmp_path, "--scenario", "x"]):
        status, out, err = run(capsys, "adapt", *argv, "--scenarios", path)
        assert status == 2 and out == "" and "RecursionError" not in err
        assert "deep" in one_line(err)


@pytest.mark.parametrize("content, needle", [
    ("[" * 100_000 + "]" * 100_000, "too deep"),
    ('{"scenarios": {"heavy": {"cost_pct": {"hrl": "x"}}}}', "cost_pct"),
    ('{"scenarios": {"heavy": {"cost_pct": [1]}}}', "cost_pct"),
    ('{"scenarios": {"a": {"cost_pct": {"hrl": ' + "1" * 5000 + "}}}}", "not a readable calibration file"),
])
def test_adapt_list_with_a_broken_costs_file_is_one_line_exit_2(tmp_path, capsys, commands, content, needle):
    commands("adapt")
    path = tmp_path / "costs.json"
    path.write_text(content)
    status, out, err = run(capsys, "adapt", "--list", "--costs", path)
    assert status == 2 and out == "" and needle in one_line(err)


def test_adapt_list_costs_that_is_not_a_regular_file_is_one_line_exit_2():
    """/dev/zero was read to its end (all memory): in a child with its address space capped, so
    that a regression fails here instead of taking the machine's memory."""
    import resource
    import subprocess
    import sys

    def cap():
        resource.setrlimit(resource.RLIMIT_AS, (6 << 30, 6 << 30))

    child = subprocess.run([sys.executable, "-m", "f16rl", "adapt", "--list", "--costs", "/dev/zero"],
                           capture_output=True, text=True, timeout=300, preexec_fn=cap)
    assert child.returncode == 2 and child.stdout == "" and "not a regular file" in one_line(child.stderr)
