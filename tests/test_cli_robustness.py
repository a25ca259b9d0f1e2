"""Issue 9, CLI and run lifecycle: bad input is one line and exit 2 before anything is written;
resume is confined, locked and strict; interrupts and full disks stop cleanly."""

from __future__ import annotations

import errno
import fcntl
import gc
import json
import os
import shutil
import signal
import sys
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from f16rl.cli import main
from f16rl.errors import ConfigError
from f16rl.experiments.common.runs import LOCK_FILE
from f16rl.experiments.paper import protocol as paper
from f16rl.model.trimfile import default_trim_path
from f16rl.recording.recorder import file_digest

TINY = paper.PaperSettings(runs_per_layer=1, strategies=("hrl",), max_samples={"hrl": 12_000},
                           validation_plants=("linear",), validation_tasks=(3,), name="paper-cli", heldout_tasks=(7,))
DEFAULT_TOML = resources.files("f16rl").joinpath("data/learning_default.toml").read_text()


def _one_line_error(capsys, *needles: str) -> str:
    # progress lines ("[paper] run ... in ...") may come first; the error is one line
    err = [line for line in capsys.readouterr().err.strip().splitlines() if not line.startswith("[paper] ")]
    assert len(err) == 1, err
    assert "Traceback" not in err[0]
    for n in needles:
        assert n in err[0], err[0]
    return err[0]


def _tree(path: Path) -> dict[str, bytes]:
    return {str(p.relative_to(path)): p.read_bytes() for p in sorted(path.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def done_run(tmp_path_factory) -> paper.PaperRun:
    """A finished tiny run (one run per layer, 12000 samples each, task 3 on the linear plant)."""
    run = paper.prepare_run(tmp_path_factory.mktemp("done"), seed=5, settings=TINY)
    return paper.execute(run, progress=False)


@pytest.fixture
def run_copy(done_run, tmp_path) -> Path:
    """A copy of the finished run under tmp_path/out (its folder)."""
    dst = tmp_path / "out" / done_run.run_id
    shutil.copytree(done_run.run_dir, dst)
    return dst


# -- 1. --runs bounded like the settings loader -------------------------------------------

@pytest.mark.parametrize("runs", ["1000000000", "101", "0", "-3"])
def test_runs_bound_is_the_settings_bound(tmp_path, capsys, runs):
    assert main(["paper", "--runs", runs, "--out", str(tmp_path / "o")]) == 2
    _one_line_error(capsys, "--runs", "[1, 100]")
    assert not (tmp_path / "o").exists()


def test_what_a_run_accepts_its_resume_accepts(tmp_path):
    from dataclasses import replace

    run = paper.prepare_run(tmp_path, seed=1, settings=replace(TINY, runs_per_layer=100))
    assert paper.prepare_run(tmp_path, resume=run.run_id).settings.runs_per_layer == 100
    with pytest.raises(ConfigError, match=r"\[1, 100\]"):
        paper.prepare_run(tmp_path / "b", settings=replace(TINY, runs_per_layer=101))
    with pytest.raises(ConfigError, match="validation task 99"):  # found before the folder, not after training
        paper.prepare_run(tmp_path / "b", settings=replace(TINY, validation_tasks=(99,)))
    assert not (tmp_path / "b").exists()


# -- 2. config numbers bounded, tables required, files read robustly ----------------------

_Q_TASK = "[tasks.q_delta_e]\ntimescale_s = 1.05\nepisode_s = 20.0\n"


@pytest.mark.parametrize("edit, needle", [
    (("episode_s = 20.0", "episode_s = 0.001"),  # hung
     "[tasks.q_delta_e] episode_s: expected a number in [1.0, 600.0]"),
    (("episode_s = 20.0", "episode_s = inf"), "[tasks.q_delta_e] episode_s: expected"),
    (("episode_s = 20.0", "episode_s = 1e9"), "[tasks.q_delta_e] episode_s: expected"),
    (("timescale_s = 1.05", "timescale_s = inf"), "[tasks.q_delta_e] timescale_s: expected"),
    (("timescale_s = 1.05", "timescale_s = 1e9"), "[tasks.q_delta_e] timescale_s: expected"),
    (("trace_capacity = 64", "trace_capacity = 1000000000"),
     "[training] trace_capacity: expected an integer in [1, 10000], got 1000000000"),
    (("domain = 250.0      # m", "domain = 1e308"),
     "[discretisation.h] domain: expected a number in (0.0, 10000.0], got 1e+308"),
    (("lambda_alpha = 0.001", "lambda_alpha = inf"), "] lambda_alpha: expected a number in [0.0, 1.0], got inf"),
    (("max_samples = 0 ", "max_samples = 100000000000000000 "),
     "[training] max_samples: expected an integer in [0, 10000000000]"),
    ((_Q_TASK, ""), "c.toml: [tasks] q_delta_e: missing"),
    (("[agents.frl25.flat]", "[agents.frl25.flatx]"), "[agents.frl25] flatx: unknown key; allowed: flat"),
])
def test_bad_config_numbers_and_tables_exit_2_before_any_folder(tmp_path, capsys, edit, needle):
    old, new = edit
    assert old in DEFAULT_TOML
    cfg = tmp_path / "c.toml"
    cfg.write_text(DEFAULT_TOML.replace(old, new, 1))
    assert main(["paper", "--config", str(cfg), "--out", str(tmp_path / "o")]) == 2
    _one_line_error(capsys, needle)
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("content, needle", [
    ("h = 1\n".encode("utf-16"), "not UTF-8"),
    (bytes(range(256)) * 4, "not UTF-8"),
    (b"\x00\x00\x00binary\x00", "not valid TOML"),
    (b"x" * (1 << 20 | 1), "larger than"),
])
def test_unreadable_config_file_exit_2(tmp_path, capsys, content, needle):
    cfg = tmp_path / "c.toml"
    cfg.write_bytes(content)
    assert main(["paper", "--config", str(cfg), "--out", str(tmp_path / "o")]) == 2
    _one_line_error(capsys, needle)
    assert main(["paper", "--config", str(tmp_path), "--out", str(tmp_path / "o")]) == 2  # a folder
    _one_line_error(capsys, "not a regular file")
    assert not (tmp_path / "o").exists()


# -- 3. --resume: confined to --out, strict about flags, locked, finished runs untouched ---

def test_resume_takes_a_run_id_inside_out(tmp_path, capsys):
    other = paper.prepare_run(tmp_path / "elsewhere", seed=1, settings=TINY)
    before = _tree(tmp_path)
    out = tmp_path / "out"
    for rid in ("", "../elsewhere/" + other.run_id, str(other.run_dir.resolve()), ".", "..", ".hidden"):
        assert main(["paper", "--out", str(out), "--resume", rid]) == 2, rid
        _one_line_error(capsys, "run id")
    assert _tree(tmp_path) == before and not out.exists()  # no new run, nothing written outside --out


def test_resume_refuses_flags_that_change_the_run(tmp_path, capsys):
    run = paper.prepare_run(tmp_path, seed=7, settings=TINY)
    cfg = tmp_path / "c.toml"
    cfg.write_text(DEFAULT_TOML.replace("episode_s = 20.0", "episode_s = 10.0", 1))
    before = _tree(tmp_path)
    for flags, needle in ((["--seed", "3"], "--seed 3"), (["--runs", "2"], "--runs 2"),
                          (["--config", str(cfg)], "--config"), (["--quick"], "--quick"),
                          (["--seed", "7", "--runs", "5"], "--runs 5")):
        assert main(["paper", "--out", str(tmp_path), "--resume", run.run_id] + flags) == 2, flags
        _one_line_error(capsys, needle, "keeps the run's own settings")
    assert _tree(tmp_path) == before


def test_second_process_on_a_run_exits_2(tmp_path, capsys):
    run = paper.prepare_run(tmp_path, seed=7, settings=TINY)
    fd = os.open(run.run_dir / LOCK_FILE, os.O_RDWR | os.O_CREAT)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # as another f16rl process holding the run
        assert main(["paper", "--out", str(tmp_path), "--resume", run.run_id, "--no-progress"]) == 2
        _one_line_error(capsys, f"run {run.run_id} is in use by another f16rl process")
    finally:
        os.close(fd)
    assert sorted(p.name for p in run.run_dir.iterdir()) == [LOCK_FILE, paper.RUN_FILE]


def test_resuming_a_finished_run_says_complete_and_writes_nothing(run_copy, capsys):
    before = _tree(run_copy)
    for _ in range(2):
        assert main(["paper", "--out", str(run_copy.parent), "--resume", run_copy.name, "--seed", "5",
                     "--runs", "1"]) == 0  # the run's own values are accepted
        out, err = capsys.readouterr()
        assert "is complete" in err and out.strip() == str(run_copy / "report.md")
    assert _tree(run_copy) == before
    assert not list(run_copy.glob("run.resume*.mcap"))


def test_resume_with_all_stages_done_writes_no_empty_log_and_removes_stale_temp_files(run_copy):
    (run_copy / "report.md").unlink()
    # what SIGKILL leaves behind in the middle of atomic writes (fileio, qtable_io, figures)
    stale = [run_copy / ".report.md.k2j4h1_x.tmp", run_copy / ".fig6_visits_q_err.ab12cd34.png",
             run_copy / "stages" / ".hrl__q_delta_e__run0.json.zz9y8x7w.tmp",
             run_copy / "stages" / "hrl__q_delta_e__run0.npzq1w2e3r4.tmp"]
    for p in stale:
        p.write_bytes(b"half")
    resumed = paper.execute(paper.prepare_run(run_copy.parent, resume=run_copy.name), progress=False)
    assert len(resumed.resumed_stages) == 4
    assert (run_copy / "report.md").exists()
    assert not any(p.exists() for p in stale)
    assert not list(run_copy.glob("run.resume*.mcap"))  # nothing ran: no (empty) log


# -- 4. damaged run.json and stage files, binary scenarios ---------------------------------

@pytest.mark.parametrize("content", [b"[]", b"null", b'{"settings": 5, "config": {}, "seed": 0, "plant": "linear"}',
                                     b"\xff\xfe\x00binary", b"{"])
def test_damaged_run_json_exit_2(tmp_path, capsys, content):
    run = paper.prepare_run(tmp_path, seed=7, settings=TINY)
    (run.run_dir / paper.RUN_FILE).write_bytes(content)
    assert main(["paper", "--out", str(tmp_path), "--resume", run.run_id]) == 2
    _one_line_error(capsys, "run.json")


@pytest.mark.parametrize("content", [b"{", b"[]", b'{"name": 3}', b"\x89PNG\x00\xff"])
def test_damaged_stage_record_exit_2_in_resume_and_adapt(run_copy, capsys, content):
    (run_copy / "report.md").unlink()
    (run_copy / "stages" / "hrl__gamma_q__run0.json").write_bytes(content)
    assert main(["paper", "--out", str(run_copy.parent), "--resume", run_copy.name, "--no-progress"]) == 2
    _one_line_error(capsys, "hrl__gamma_q__run0.json")
    assert main(["adapt", "--from", str(run_copy), "--scenario", "elevator-half", "--out",
                 str(run_copy.parent / "adapt")]) == 2
    _one_line_error(capsys, "hrl__gamma_q__run0.json")
    assert not (run_copy.parent / "adapt").exists()


@pytest.mark.parametrize("content", [bytes(range(256)), b"scenario = 5\n", b"scenario = [1]\n"])
def test_bad_scenarios_file_exit_2(tmp_path, capsys, content):
    f = tmp_path / "s.toml"
    f.write_bytes(content)
    assert main(["adapt", "--list", "--scenarios", str(f)]) == 2
    _one_line_error(capsys, "s.toml")


# -- 5. a full disk ------------------------------------------------------------------------

def _enospc(*a, **k):
    raise OSError(errno.ENOSPC, "No space left on device")  # as write(2) raises it: no filename


@pytest.mark.parametrize("err, needle", [
    (OSError(errno.ENOSPC, "No space left on device"), "no space left on device while writing the outputs"),
    (OSError(errno.EIO, "Input/output error"), "Input/output error while writing the outputs"),
    (PermissionError(errno.EACCES, "Permission denied", "/x/out.mcap"), "cannot use /x/out.mcap: Permission denied"),
])
def test_every_oserror_is_one_line_exit_2(capsys, monkeypatch, err, needle):
    import importlib

    recover = importlib.import_module("f16rl.recording.recover")

    def fail(*a, **k):
        raise err

    monkeypatch.setattr(recover, "recover", fail)
    assert main(["logs", "recover", "run.mcap"]) == 2
    _one_line_error(capsys, needle)


def test_full_disk_is_one_line_exit_2(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(paper, "write_json_atomic", _enospc)
    assert main(["paper", "--out", str(tmp_path / "o")]) == 2
    _one_line_error(capsys, "no space left on device while writing")
    assert not any((tmp_path / "o").iterdir())  # no run folder without its run.json


def test_full_disk_during_a_run_says_how_to_resume(tmp_path, capsys, monkeypatch):
    run = paper.prepare_run(tmp_path, seed=7, settings=TINY)
    monkeypatch.setattr(paper, "execute", _enospc)  # e.g. the MCAP log's next chunk
    assert main(["paper", "--out", str(tmp_path), "--resume", run.run_id]) == 2
    _one_line_error(capsys, "no space left on device", f"--resume {run.run_id}")


def test_atomic_write_on_a_full_disk_names_the_file_and_leaves_no_temp(tmp_path, monkeypatch):
    from f16rl import fileio

    class FullDisk:
        def __init__(self, fd, mode):
            os.close(fd)

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return False

        write = staticmethod(_enospc)

    monkeypatch.setattr(fileio.os, "fdopen", FullDisk)
    with pytest.raises(OSError) as info:
        fileio.write_text_atomic(tmp_path / "report.md", "x")
    assert info.value.errno == errno.ENOSPC and info.value.filename == str(tmp_path / "report.md")
    assert list(tmp_path.iterdir()) == []


# -- 6. SIGTERM, an interrupt swallowed by a finalizer ------------------------------------

def test_sigterm_stops_cleanly_with_143_and_a_resume_hint(tmp_path, capsys, monkeypatch):
    from f16rl.recording import open_log

    monkeypatch.setattr(paper, "load_settings", lambda quick=False: TINY)
    train = paper._train_stage

    def train_then_term(*a, **k):
        st = train(*a, **k)
        os.kill(os.getpid(), signal.SIGTERM)  # `timeout` / `kill` during the run
        return st

    monkeypatch.setattr(paper, "_train_stage", train_then_term)
    handler = signal.getsignal(signal.SIGTERM)
    assert main(["paper", "--out", str(tmp_path), "--no-progress"]) == 143
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.count("interrupted") == 1 and "--resume" in err
    (run_dir,) = tmp_path.iterdir()
    assert [p.name for p in (run_dir / "stages").glob("*.json")] == ["hrl__q_delta_e__run0.json"]
    log = open_log(run_dir / "run.mcap")  # closed validly, indexed
    assert log.end["status"] == "interrupted" and not log.truncated
    assert signal.getsignal(signal.SIGTERM) is handler  # handlers restored


class _SignalInFinalizer:
    """An object whose finalizer gets the Ctrl-C: CPython drops a KeyboardInterrupt raised
    inside ``__del__`` ("Exception ignored in ...")."""

    def __del__(self):
        os.kill(os.getpid(), signal.SIGINT)
        for _ in range(1000):  # the handler runs here, inside the finalizer
            pass


def test_interrupt_swallowed_by_a_finalizer_is_not_lost(tmp_path, monkeypatch):
    from f16rl import interrupts

    ignored = []
    monkeypatch.setattr(sys, "unraisablehook", lambda u: ignored.append(u.exc_type))
    done = []

    def collect_garbage_in_the_first_stage(name):
        done.append(name)
        if len(done) == 1:
            obj = _SignalInFinalizer()
            del obj
            gc.collect()

    run = paper.prepare_run(tmp_path, seed=7, settings=TINY)
    with interrupts.handling(), pytest.raises(KeyboardInterrupt):
        paper.execute(run, progress=False, record=False, on_stage_done=collect_garbage_in_the_first_stage)
    assert ignored and issubclass(ignored[0], KeyboardInterrupt)  # the finalizer swallowed it...
    assert done == ["hrl/q_delta_e/run0"]  # ...and the run still stopped at the next safe point
    assert not (run.run_dir / "report.md").exists()


# -- 7. trim: names, overwrites, the digest a run used -------------------------------------

@pytest.mark.parametrize("name", ["a\nb", "x\x01y", ".hidden", "a" * 101, "a/b", "", "a b", "..", "é"])
def test_trim_name_is_a_plain_file_name(tmp_path, capsys, name):
    assert main(["trim", "--name", name, "--out-dir", str(tmp_path)]) == 2
    _one_line_error(capsys, "--name")
    assert not any(tmp_path.iterdir())


def test_trim_refuses_to_overwrite_another_condition(tmp_path, capsys, monkeypatch):
    target = tmp_path / "f16_h15000ft_v500fps.json"
    shutil.copy(default_trim_path(), target)
    before = target.read_bytes()
    assert main(["trim", "--altitude-ft", "20000", "--name", target.stem, "--out-dir", str(tmp_path)]) == 2
    _one_line_error(capsys, "holds the trim at h = 15000 ft", "--force")
    (tmp_path / "junk.json").write_text("{}")
    assert main(["trim", "--name", "junk", "--out-dir", str(tmp_path)]) == 2
    _one_line_error(capsys, "not an f16rl trim file")
    assert target.read_bytes() == before

    from f16rl.aircraft import operating

    class Trimmed(Exception):
        pass

    def trimmed(cond):
        raise Trimmed(cond)

    monkeypatch.setattr(operating, "operating_point", trimmed)
    with pytest.raises(Trimmed):  # --force (or the file's own condition) gets past the check
        main(["trim", "--altitude-ft", "20000", "--name", target.stem, "--out-dir", str(tmp_path), "--force"])
    with pytest.raises(Trimmed):
        main(["trim", "--name", target.stem, "--out-dir", str(tmp_path)])


def test_run_records_the_trim_digest(done_run):
    from f16rl.recording import open_log

    digest = paper.trim_digest()
    assert digest.startswith("model-sha256:")
    assert json.loads((done_run.run_dir / "run.json").read_text())["trim_digest"] == digest
    assert open_log(done_run.run_dir / "run.mcap").run["trim_digest"] == digest
    head = (done_run.run_dir / "report.md").read_text().splitlines()[:8]  # after the protocol lines
    assert any(digest in line for line in head)


def test_trim_digest_covers_the_model_not_the_digits_lapack_picks(tmp_path):
    """Issue 25 item 10: regenerated on another CPU, the eigenmodes' last digits move; the
    digest (and so every run's resume) must not, while any change of A, B or the trim must."""

    data = json.loads(default_trim_path().read_text())
    base = paper.trim_digest()
    modes = json.loads(json.dumps(data))
    modes["modes"][0]["eigenvalue_re"] = np.nextafter(modes["modes"][0]["eigenvalue_re"], 0.0)
    modes["meta"] = dict(modes.get("meta", {}), note="regenerated elsewhere")
    (tmp_path / "modes.json").write_text(json.dumps(modes))
    assert paper.trim_digest(tmp_path / "modes.json") == base
    a = json.loads(json.dumps(data))
    a["linear_model"]["A"][6][3] = np.nextafter(a["linear_model"]["A"][6][3], 1.0)  # one ulp
    (tmp_path / "a.json").write_text(json.dumps(a))
    assert paper.trim_digest(tmp_path / "a.json") != base
    t = json.loads(json.dumps(data))
    t["trim_point"]["alpha_rad"] = np.nextafter(t["trim_point"]["alpha_rad"], 1.0)
    (tmp_path / "t.json").write_text(json.dumps(t))
    assert paper.trim_digest(tmp_path / "t.json") != base
    # runs made before the digest changed recorded the file's sha256: still theirs
    assert paper.trim_unchanged(file_digest(default_trim_path()))
    assert not paper.trim_unchanged("sha256:" + "0" * 64)
    assert paper.trim_unchanged(base) and not paper.trim_unchanged("model-sha256:" + "0" * 64)


def test_resume_refuses_a_changed_trim_file(run_copy, capsys):
    meta = json.loads((run_copy / "run.json").read_text())
    meta["trim_digest"] = "sha256:" + "0" * 64
    (run_copy / "run.json").write_text(json.dumps(meta))
    (run_copy / "report.md").unlink()
    assert main(["paper", "--out", str(run_copy.parent), "--resume", run_copy.name]) == 2
    _one_line_error(capsys, "trim")


# -- 8. compare bounds ---------------------------------------------------------------------

@pytest.mark.parametrize("flags, needle", [
    (["--duration-s", "1e9"], "--duration-s"), (["--duration-s", "inf"], "--duration-s"),
    (["--delay-steps", "100000000"], "--delay-steps"), (["--delay-steps", "1001"], "[0, 1000]"),
    (["--amplitude-deg", "1e300"], "--amplitude-deg"), (["--start-s", "nan"], "--start-s"),
])
def test_compare_bounds(tmp_path, capsys, flags, needle):
    assert main(["compare", "--no-plot", "--out", str(tmp_path / "o")] + flags) == 2
    _one_line_error(capsys, needle)
    assert not (tmp_path / "o").exists()


def test_a_negative_number_with_an_exponent_is_a_value_not_an_option(tmp_path, capsys):
    """Issue 25 item 24: argparse read `--mass-change-lb -1e6` as a flag, so the value was
    'missing'; it is a value, and the range check says what is wrong with it."""
    from f16rl.cli import main

    assert main(["trim", "--mass-change-lb", "-1e6", "--out-dir", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "--mass-change-lb must be within" in err and "expected one argument" not in err
    assert list(tmp_path.iterdir()) == []
