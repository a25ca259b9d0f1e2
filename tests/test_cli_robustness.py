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

import pytest

from f16rl.cli import main
from f16rl.errors import ConfigError
from f16rl.experiments import paper
from f16rl.model.trimfile import default_trim_path
from f16rl.recording.recorder import file_digest

TINY = paper.PaperSettings(runs_per_layer=1, strategies=("hrl",), max_samples={"hrl": 12_000},
                           validation_plants=("linear",), validation_tasks=(3,), name="paper-cli")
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


# -- 2. config numbers bounded, tables required, files read robustly ----------------------

_Q_TASK = "[tasks.q_delta_e]\ntimescale_s = 1.05\nepisode_s = 20.0\n"


@pytest.mark.parametrize("edit, needle", [
    (("episode_s = 20.0", "episode_s = 0.001"), "tasks.q_delta_e.episode_s"),  # hung
    (("episode_s = 20.0", "episode_s = inf"), "tasks.q_delta_e.episode_s"),
    (("episode_s = 20.0", "episode_s = 1e9"), "tasks.q_delta_e.episode_s"),
    (("timescale_s = 1.05", "timescale_s = inf"), "tasks.q_delta_e.timescale_s"),
    (("timescale_s = 1.05", "timescale_s = 1e9"), "tasks.q_delta_e.timescale_s"),
    (("trace_capacity = 64", "trace_capacity = 1000000000"), "training.trace_capacity"),
    (("domain = 250.0      # m", "domain = 1e308"), "discretisation.h.domain"),
    (("lambda_alpha = 0.001", "lambda_alpha = inf"), "lambda_alpha"),
    (("max_samples = 3000000", "max_samples = 100000000000000000"), "training.max_samples"),
    ((_Q_TASK, ""), "missing key tasks.q_delta_e"),
    (("[agents.frl25.flat]", "[agents.frl25.flatx]"), "agents.frl25"),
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
