"""The adversarial review's families (issue 25) as a matrix that keeps them from coming back:
every command that writes, against every kind of output path that cannot take its output, and
every command that reads a file, against every kind of file that is not what it expects.

The rule each case checks is the CLI's one rule for bad input: one line on stderr, exit status
2, no traceback, no hang, and nothing made or changed. The cases run in-process (``main``) under
an alarm, so a hang fails in seconds instead of stalling CI; the module runs in well under two
minutes. The single defects keep their own tests beside the code they fixed (grep "Issue 25").
"""

from __future__ import annotations

import os
import signal
import stat
from pathlib import Path

import pytest

from f16rl.cli import main

HANG_S = 60  # far above any check's cost; a case that reaches it has started the work or hangs

TINY_SETTINGS = """runs_per_layer = 1
strategies = ["hrl"]
validation_plants = ["linear"]
validation_tasks = [3]
heldout_tasks = [7]
[max_samples]
hrl = 12000
"""


class _Hang(Exception):
    pass


def _run(argv: list[str], capsys) -> tuple[int, str]:
    def hang(signum, frame):
        raise _Hang(f"{' '.join(argv)} still running after {HANG_S} s")

    old = signal.signal(signal.SIGALRM, hang)
    signal.alarm(HANG_S)
    try:
        code = main(argv)
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
    return code, capsys.readouterr().err


def _one_line_exit_2(code: int, err: str, argv: list[str]) -> None:
    lines = err.strip().splitlines()
    assert code == 2, (argv, code, err[-2000:])
    assert len(lines) == 1 and "Traceback" not in err, (argv, err[-2000:])


def _snapshot(root: Path) -> dict[str, tuple]:
    """Every path under root with its kind, size and mtime (links not followed)."""
    out = {}
    for p in sorted(root.rglob("*")):
        s = os.lstat(p)
        out[p.relative_to(root).as_posix()] = (stat.S_IFMT(s.st_mode), s.st_size, s.st_mtime_ns)
    return out


# -- inputs the commands need (small, made once) -------------------------------------------

@pytest.fixture(scope="module")
def inputs(tmp_path_factory, tiny_paper_run):
    root = tmp_path_factory.mktemp("adv-inputs")
    settings = root / "tiny.toml"
    settings.write_text(TINY_SETTINGS)
    log = tiny_paper_run.run_dir / "run.mcap"
    return {"settings": str(settings), "run": str(tiny_paper_run.run_dir), "log": str(log)}


# -- family 1: output paths that cannot take the output -------------------------------------

def _hazard(kind: str, root: Path) -> str:
    """A path of ``kind`` under ``root``: where a command is told to write, and cannot."""
    if kind == "dangling-link":  # a share that is not mounted (item 1)
        p = root / "dangling"
        p.symlink_to(root / "nowhere")
        return str(p)
    if kind == "under-a-link-to-nothing":
        p = root / "dangling"
        p.symlink_to(root / "nowhere")
        return str(p / "sub")
    if kind == "a-file-as-folder":
        p = root / "afile"
        p.write_text("keep me")
        return str(p)
    if kind == "under-a-file":
        p = root / "afile"
        p.write_text("keep me")
        return str(p / "x")
    if kind == "a-fifo":  # a device node or pipe renamed over would become a file (item 3)
        p = root / "fifo"
        os.mkfifo(p)
        return str(p)
    if kind == "a-folder-as-file":
        p = root / "adir"
        p.mkdir()
        return str(p)
    raise AssertionError(kind)


FOLDER_HAZARDS = ("dangling-link", "under-a-link-to-nothing", "a-file-as-folder", "under-a-file")
FILE_HAZARDS = ("a-fifo", "a-folder-as-file", "under-a-file", "under-a-link-to-nothing")

#: (command line with {out} for the output path, which kind of output it takes)
WRITERS = [
    (["paper", "--settings", "{settings}", "--no-jsbsim", "--out", "{out}"], "folder"),
    (["pendulum", "--quick", "--out", "{out}"], "folder"),
    (["compare", "--no-plot", "--out", "{out}"], "folder"),
    (["validate", "--from", "{run}", "--scales", "none", "--out", "{out}"], "folder"),
    (["trim", "--out-dir", "{out}"], "folder"),
    (["design", "--out", "{out}"], "file"),
    (["compare", "--plot", "{out}"], "file"),
    (["replay", "{log}", "--episode", "0", "--csv", "{out}"], "file"),
    (["replay", "{log}", "--episode", "0", "--plot", "{out}"], "file"),
    (["logs", "recover", "{log}", "-o", "{out}"], "file"),
    (["adapt", "--calibrate", "--out", "{out}"], "file"),
]

WRITER_CASES = [pytest.param(argv, hz, id=f"{'-'.join(a for a in argv[:2] if not a.startswith('{'))}"
                                         f"{'+' + argv[-2] if argv[-2].startswith('-') else ''}:{hz}")
                for argv, kind in WRITERS for hz in (FOLDER_HAZARDS if kind == "folder" else FILE_HAZARDS)]


@pytest.mark.parametrize("argv, hazard", WRITER_CASES)
def test_an_output_path_that_cannot_take_the_output_is_one_line_and_nothing_changes(
        tmp_path, capsys, inputs, argv, hazard):
    out = _hazard(hazard, tmp_path)
    before = _snapshot(tmp_path)
    args = [a.format(out=out, **inputs) for a in argv]
    code, err = _run(args, capsys)
    _one_line_exit_2(code, err, args)
    assert ".tmp" not in err  # the user's path is named, not a hidden temporary one
    assert _snapshot(tmp_path) == before, "the command made or changed something before failing"


# -- family 2: input files that are not what the reader expects -----------------------------

def _bad_input(kind: str, root: Path) -> str:
    p = root / f"input-{kind}"
    if kind == "deeply-nested":  # RecursionError in the parsers (item 13)
        p.write_text("a = " + "[" * 100_000 + "]" * 100_000 + "\n")
    elif kind == "not-utf8":  # item 11
        p.write_bytes(b"\xff\xfe name = \x80\x81\n")
    elif kind == "empty":
        p.write_text("")
    elif kind == "a-fifo":  # would hang a reader that opens it (item 12)
        os.mkfifo(p)
    elif kind == "a-folder":
        p.mkdir()
    elif kind == "missing":
        pass
    elif kind == "dev-zero":  # endless: a reader without a size limit fills memory (item 12)
        return "/dev/zero"
    else:
        raise AssertionError(kind)
    return str(p)


BAD_INPUTS = ("deeply-nested", "not-utf8", "a-fifo", "a-folder", "missing", "dev-zero")

#: command lines with {bad} for the file; "empty" is bad for some readers only (listed apart)
READERS = [
    ["paper", "--settings", "{bad}", "--out", "{out}"],
    ["paper", "--config", "{bad}", "--settings", "{settings}", "--out", "{out}"],
    ["pendulum", "--config", "{bad}", "--out", "{out}"],
    ["adapt", "--list", "--scenarios", "{bad}"],
    ["compare", "--trim", "{bad}", "--no-plot", "--out", "{out}"],
    ["design", "--trim", "{bad}", "--out", "{out}/c.toml"],
    ["validate", "--from", "{bad}", "--out", "{out}"],
    ["replay", "{bad}", "--episode", "0"],
    ["logs", "info", "{bad}"],
]

READER_CASES = [pytest.param(argv, kind, id=f"{argv[0]}{'+' + argv[1] if argv[1].startswith('-') else ''}:{kind}")
                for argv in READERS for kind in BAD_INPUTS]
#: an empty file is valid TOML (all defaults) for the settings and config readers; for these it
#: holds nothing they can use
EMPTY_CASES = [pytest.param(argv, "empty", id=f"{argv[0]}{'+' + argv[-2] if argv[-2].startswith('-') else ''}:empty")
               for argv in READERS if {"--scenarios", "--trim", "--from"} & set(argv) or argv[0] in ("replay", "logs")]


@pytest.mark.parametrize("argv, kind", READER_CASES + EMPTY_CASES)
def test_an_input_file_that_is_not_what_the_reader_expects_is_one_line_and_nothing_is_made(
        tmp_path, capsys, inputs, argv, kind):
    bad = _bad_input(kind, tmp_path)
    out = tmp_path / "out"
    before = _snapshot(tmp_path)
    args = [a.format(bad=bad, out=out, **inputs) for a in argv]
    code, err = _run(args, capsys)
    _one_line_exit_2(code, err, args)
    assert not out.exists() and _snapshot(tmp_path) == before
